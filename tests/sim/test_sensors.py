"""Sensor noise statistics: measured errors within 20 % of the configured models over long runs."""

from __future__ import annotations

import numpy as np
import pytest

from nodes.sim.rover import FlatTerrain, Rover, RoverState
from nodes.sim.sensors import (
    STATUS_FIX,
    STATUS_GBAS_FIX,
    STATUS_SBAS_FIX,
    GnssConfig,
    GnssReceiver,
    ImuConfig,
    ImuModel,
    SensorSuite,
    SensorSuiteConfig,
    VisualOdometry,
    VisualOdometryConfig,
    WheelOdometry,
    WheelOdometryConfig,
    antenna_position,
    gauss_markov_step,
    gnss_error_run,
)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def gnss_errors(config: GnssConfig, hours: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    err, status = gnss_error_run(config, hours * 3600, seed)
    return err, status, np.arange(len(err)) / config.rate_hz


def rmse(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


def test_rtk_rmse_matches_thesis_table_3_1() -> None:
    config = GnssConfig(mode="rtk", rate_hz=1.0)
    err, status, _ = gnss_errors(config, hours=3.0)
    assert config.expected_rmse_3d_m == pytest.approx(0.13, rel=0.05)
    assert rmse(err) == pytest.approx(0.13, rel=0.2)
    fixed = status == STATUS_GBAS_FIX
    assert set(np.unique(status)) == {STATUS_GBAS_FIX, STATUS_SBAS_FIX}
    assert fixed.mean() == pytest.approx(0.75, abs=0.1)                  # 24 s fix / 8 s float
    assert rmse(err[fixed]) == pytest.approx(config.fix.rmse_3d_m, rel=0.2)    # few cm
    assert rmse(err[fixed]) < 0.05
    assert rmse(err[~fixed]) == pytest.approx(config.float_.rmse_3d_m, rel=0.2)


def test_ppp_rmse_metre_level_vertical_slow_bias() -> None:
    config = GnssConfig(mode="ppp", rate_hz=1.0)
    err, status, _ = gnss_errors(config, hours=3.0, seed=1)
    assert np.all(status == STATUS_FIX)
    assert rmse(err) == pytest.approx(1.7, rel=0.2)
    horizontal = float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))))
    vertical = float(np.sqrt(np.mean(err[:, 2] ** 2)))
    assert 0.2 < horizontal < 0.8 and 1.0 < vertical < 2.5                # decimetres h, metre-level v
    # slowly varying: errors 10 s apart are strongly correlated (tau = 60 s)
    lag = 10
    corr = np.corrcoef(err[:-lag, 2], err[lag:, 2])[0, 1]
    assert corr == pytest.approx(np.exp(-lag / config.ppp.tau_s), abs=0.1)


def test_reported_covariance_matches_the_regime() -> None:
    receiver = GnssReceiver(GnssConfig(mode="rtk"), rng(3))
    fix = receiver.measure(RoverState(t=0.0))
    assert fix.status == STATUS_GBAS_FIX
    np.testing.assert_allclose(fix.sigma, receiver.config.fix.sigma)


def test_outage_degrades_rtk_to_ppp_like_errors_in_the_window() -> None:
    config = GnssConfig(mode="rtk", rate_hz=1.0, outage=(600.0, 1200.0))
    err, status, t = gnss_errors(config, hours=0.5, seed=2)
    inside = (t >= 600) & (t < 1200)
    assert np.all(status[inside] == STATUS_FIX) and not np.any(status[~inside] == STATUS_FIX)
    assert rmse(err[inside]) > 0.5 and rmse(err[~inside]) < 0.3
    with pytest.raises(ValueError, match="outage"):
        GnssConfig(mode="ppp", outage=(1.0, 2.0))


def test_antenna_lever_arm_follows_the_attitude() -> None:
    state = RoverState(x=1.0, y=2.0, z=3.0, yaw=np.pi / 2, pitch=0.0, roll=0.1)
    p = antenna_position(state, np.array([0.0, 0.0, 1.6]))
    np.testing.assert_allclose(p, [1.0 + 1.6 * np.sin(0.1), 2.0, 3.0 + 1.6 * np.cos(0.1)], atol=1e-12)


def straight_run(seconds: float, speed: float = 0.6, dt: float = 0.05) -> list[RoverState]:
    rover = Rover(FlatTerrain())
    return [rover.step(dt, speed, 0.0) for _ in range(round(seconds / dt))]


def test_wheel_odometry_scale_bias_slip_and_heading_drift() -> None:
    config = WheelOdometryConfig()
    odom = WheelOdometry(config, rng(4))
    states = straight_run(400.0)
    out = [odom.measure(s) for s in states]
    true_dist = states[-1].x - states[0].x
    xy = np.array([[o.x, o.y] for o in out])
    dist = np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1))
    expected = (1 + config.scale_bias) * (1 + config.slip_mean)
    assert dist / true_dist == pytest.approx(expected, abs=0.005)
    # steering bias -> yaw rate v tan(b) / L: a few degrees of heading drift over the run
    expected_yaw = true_dist * expected * np.tan(config.steer_bias_rad) / config.wheelbase_m
    assert out[-1].yaw == pytest.approx(expected_yaw, rel=0.2)
    assert out[-1].pose_var[0] > out[10].pose_var[0] > 0
    with pytest.raises(ValueError, match="time must advance"):
        odom.measure(states[-1])


def test_visual_odometry_small_drift_poor_z_and_failures() -> None:
    config = VisualOdometryConfig(failure_rate_hz=0.1, failure_mean_s=1.0)   # more episodes per minute
    vo = VisualOdometry(config, rng(5))
    rover = Rover(FlatTerrain())
    states = [rover.step(0.1, 0.6, 0.02 * np.sin(0.01 * k)) for k in range(6000)]   # 10 min at 10 Hz
    out = [vo.measure(s) for s in states]
    failed = np.array([o.failed for o in out])
    # failure episodes start at 0.1 Hz and last 1 s on average: ~10 % of the frames
    assert failed.mean() == pytest.approx(config.failure_rate_hz * config.failure_mean_s, rel=0.3)
    episodes = np.sum(np.diff(failed.astype(int)) == 1)
    assert episodes == pytest.approx(600 * config.failure_rate_hz, rel=0.25)
    good = ~failed[20:]                                                    # after the 1.2 s acceleration
    deltas = np.array([o.delta[:3, 3] for o in out[20:]])
    step = 0.06   # 0.6 m/s at 10 Hz, along x on flat ground
    rel_xy = np.abs(deltas[good, 0] - step * (1 + config.scale_bias)) / step
    assert np.sqrt(np.mean(rel_xy**2)) == pytest.approx(
        config.trans_noise_rel + config.trans_noise_m / step, rel=0.2)
    z_err = np.std(deltas[good, 2])
    xy_err = np.std(deltas[good, 1])
    assert z_err > 3 * xy_err                                              # poor z
    bad = np.abs(deltas[~good, 0] - step)
    assert np.median(bad) > 10 * np.median(rel_xy * step)                  # failed frames are far off


def test_imu_roll_pitch_errors_and_specific_force() -> None:
    config = ImuConfig(rate_hz=1.0)
    imu = ImuModel(config, rng(6))
    states = [RoverState(t=float(k), roll=0.05, pitch=-0.08, yaw=0.5) for k in range(4 * 3600)]
    out = [imu.measure(s) for s in states]
    err = np.array([[o.roll - o.true_roll, o.pitch - o.true_pitch] for o in out])
    expected = np.hypot(config.tilt_noise_rad, config.tilt_bias_rad)
    assert np.sqrt(np.mean(err**2)) == pytest.approx(expected, rel=0.2)
    assert out[0].orientation_var[2] >= 1e6                                 # yaw not to be trusted
    force = np.mean([o.linear_acceleration for o in out[2:]], axis=0)
    g = 9.80665
    np.testing.assert_allclose(force, [-g * np.sin(-0.08), g * np.cos(-0.08) * np.sin(0.05),
                                       g * np.cos(-0.08) * np.cos(0.05)], atol=0.01)


def test_suite_is_deterministic_per_seed_and_streams_are_independent() -> None:
    states = straight_run(20.0)

    def run(seed: int) -> np.ndarray:
        suite = SensorSuite(SensorSuiteConfig(), seed)
        vals = []
        for k, s in enumerate(states):
            vals.append(suite.imu.measure(s).roll)
            if k % 2 == 0:
                vals.extend(suite.gnss.measure(s).position)
        return np.array(vals)

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.allclose(run(7), run(8))
    # the GNSS stream does not depend on whether the IMU was sampled
    a, b = SensorSuite(SensorSuiteConfig(), 9), SensorSuite(SensorSuiteConfig(), 9)
    for s in states[:50]:
        a.imu.measure(s)
    np.testing.assert_array_equal(a.gnss.measure(states[60]).position, b.gnss.measure(states[60]).position)


def test_gauss_markov_is_stationary_with_sigma() -> None:
    r, x, xs = rng(10), np.zeros(2000), []
    for _ in range(400):
        x = gauss_markov_step(x, 1.0, 0.7, 20.0, r)
        xs.append(x.copy())
    assert np.std(np.array(xs[100:])) == pytest.approx(0.7, rel=0.05)


def truth_msg(stamp_ns: int, state: RoverState) -> object:
    from nodes.sim.ugv_sim import ground_truth_message

    return ground_truth_message(state, stamp_ns)


def test_sensors_node_samples_each_sensor_at_its_rate_from_the_pose_stream() -> None:
    from agrigraph.testing import NodeHarness
    from nodes.sim.field import Field, FieldConfig
    from nodes.sim.rover import SampledTerrain
    from nodes.sim.sensors_node import RoverSensors

    world = Field(FieldConfig(seed=2))
    rover = Rover(SampledTerrain(world, (0.0, 60.0, 0.0, 30.0)), x=5.0, y=float(world.rows[3]))
    h = NodeHarness(RoverSensors, params={"seed": 1, "field_seed": 2, "lidar_hz": 0.2, "wheel_odom": True})
    start = h.clock.now_ns()
    for _ in range(200):                                      # 10 s of truth at 20 Hz
        state = rover.step(0.05, 0.6, 0.0)
        h.clock.set(start + round(state.t * 1e9))
        assert h.feed("ground_truth", truth_msg(h.clock.now_ns(), state))
    out = {name: len(v) for name, v in h.outputs.items()}
    assert out["gps_fix"] == pytest.approx(100, abs=1) and out["visual_odom"] == pytest.approx(100, abs=1)
    assert out["imu"] == pytest.approx(200, abs=1) and out["wheel_odom"] == pytest.approx(200, abs=1)
    assert out["lidar_points"] == 2 and out["tf_static"] == 1
    # speed recovered from the poses feeds the wheel odometry: ~0.6 m/s times scale and slip
    assert h.outputs["wheel_odom"][-1].twist.twist.linear.x == pytest.approx(0.6 * 1.035, abs=0.05)
    fix = h.outputs["gps_fix"][-1]
    enu = world.frame.to_enu(fix.latitude, fix.longitude, fix.altitude)
    assert np.hypot(enu[0] - rover.state.x - 0.7, enu[1] - rover.state.y) < 0.5
    # bad input is counted and skipped, never raised
    bad = truth_msg(h.clock.now_ns() + 10**8, rover.state)
    bad.pose.position.x = float("nan")
    assert h.feed("ground_truth", bad)
    assert h.feed("ground_truth", truth_msg(h.clock.now_ns(), rover.state))      # same stamp again
    counters = h.status()["counters"]
    assert counters["bad_pose"] == 1 and counters["stale_stamp"] == 1 and counters["handler_errors"] == 0
