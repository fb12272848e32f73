"""Frames <-> messages: numbers, integrity, bad input counted (never raised), watchdog."""

import math
from collections import Counter

import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agrigraph import msgs
from drivers.can import ROVER_DBC, ROVER_MAPPING, TRACTOR_MAPPING
from drivers.can.mapping import load_mapping
from drivers.can.translate import CommandEncoder, DeadReckoning, FrameDecoder

MAPPING = load_mapping(ROVER_MAPPING)
DB = cantools.database.load_file(str(ROVER_DBC))
REJECTS = {"unknown_id", "own_frames", "bad_length", "decode_error", "bad_checksum", "counter_repeat",
           "out_of_range"}


def twist(v: float, w: float):
    msg = msgs.new("geometry_msgs/msg/TwistStamped")
    msg.twist.linear.x, msg.twist.angular.z = v, w
    return msg


class Rover:
    """Frames as the rover firmware would seal them (independent of the decoder)."""

    def __init__(self):
        self.counter = Counter()

    def frame(self, name: str, **values):
        prot = MAPPING.protections.get(name)
        message = DB.get_message_by_name(name)
        if prot is None:
            return message.frame_id, message.encode(values)
        data = prot.seal(values, self.counter[name])
        self.counter[name] += 1
        return message.frame_id, data


def decoder():
    counts = Counter()
    return FrameDecoder(MAPPING, lambda name: counts.update([name])), counts


def feed(dec, frame_id, data, stamp=1, extended=False):
    return dec.decode(frame_id, extended, data, stamp)


def test_feedback_frames_become_odometry_joint_states_battery_and_diagnostics():
    dec, counts = decoder()
    rover = Rover()
    assert feed(dec, *rover.frame("OdometryFeedback", Distance=0.0, Heading=0.0)) == []
    assert counts["incomplete"] == 1  # odom also needs MotionFeedback
    feed(dec, *rover.frame("MotionFeedback", LinearVelocity=0.8, AngularVelocity=0.1, SteeringAngle=0.2))
    [(port, odom)] = feed(dec, *rover.frame("OdometryFeedback", Distance=1.0, Heading=0.2), stamp=5_000_000_000)
    assert port == "odom" and msgs.stamp_ns(odom.header.stamp) == 5_000_000_000
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert odom.twist.twist.linear.x == pytest.approx(0.8) and odom.twist.twist.angular.z == pytest.approx(0.1)
    # dead reckoning with the midpoint heading: 1 m at 0.1 rad
    assert odom.pose.pose.position.x == pytest.approx(math.cos(0.1), abs=1e-4)
    assert odom.pose.pose.position.y == pytest.approx(math.sin(0.1), abs=1e-4)
    assert 2 * math.atan2(odom.pose.pose.orientation.z, odom.pose.pose.orientation.w) == pytest.approx(0.2, abs=1e-4)
    feed(dec, *rover.frame("SteeringFeedback", SteeringAngleFL=0.25, SteeringAngleFR=0.2))
    [(port, joints)] = feed(dec, *rover.frame("WheelSpeedFeedback", WheelSpeedFL=0.6, WheelSpeedFR=0.9,
                                              WheelSpeedRL=0.6, WheelSpeedRR=0.9))
    assert port == "joint_states" and joints.name[4] == "steer_fl"
    np.testing.assert_allclose(joints.velocity, [2.0, 3.0, 2.0, 3.0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(joints.position, [0, 0, 0, 0, 0.25, 0.2], atol=1e-6)
    [(port, battery)] = feed(dec, *rover.frame("BatteryStatus", StateOfCharge=87, StateOfHealth=99, Voltage=50.5,
                                               Current=-12.3, Temperature=31.5))
    assert (battery.voltage, battery.current, battery.temperature) == pytest.approx((50.5, -12.3, 31.5))
    assert battery.percentage == pytest.approx(0.87) and battery.present
    [(port, diag)] = feed(dec, *rover.frame("SystemStatus", VehicleState=1, ControlMode=1, BatteryVoltage=50.5,
                                            ErrorCode=4))
    status = diag.status[0]
    assert (status.level, status.message, status.name) == (2, "EStop", "rover/system")
    assert {kv.key: kv.value for kv in status.values} == {
        "VehicleState": "EStop", "ControlMode": "CanCommand", "BatteryVoltage": "50.5 V", "ErrorCode": "4"}
    assert sum(counts[k] for k in REJECTS) == 0


def test_j1939_speed_is_signed_by_the_direction_and_not_available_is_out_of_range():
    counts = Counter()
    dec = FrameDecoder(load_mapping(TRACTOR_MAPPING), lambda n: counts.update([n]))
    message = DB.get_message_by_name("WheelBasedSpeedAndDistance")
    base = dict(WheelBasedMachineDistance=120.5, MaxTimeOfTractorPowerMaintenance=0, KeySwitchState=1,
                StartStopState=0, OperatorDirectionReversed=0)
    frame_id = 0x18FE4800 | 0x1C  # another source address than in the DBC
    [(_, fwd)] = dec.decode(frame_id, True, message.encode({**base, "WheelBasedMachineSpeed": 2.5,
                                                            "WheelBasedMachineDirection": 1}), 1)
    [(_, rev)] = dec.decode(frame_id, True, message.encode({**base, "WheelBasedMachineSpeed": 1.25,
                                                            "WheelBasedMachineDirection": 0}), 2)
    assert fwd.twist.twist.linear.x == pytest.approx(2.5) and rev.twist.twist.linear.x == pytest.approx(-1.25)
    not_available = bytearray(message.encode({**base, "WheelBasedMachineSpeed": 0, "WheelBasedMachineDirection": 1}))
    not_available[0:2] = b"\xff\xff"  # J1939 "not available"
    assert dec.decode(frame_id, True, bytes(not_available), 3) == []
    assert counts["out_of_range"] == 1


def test_bad_frames_are_counted_one_reason_each_and_never_raise():
    dec, counts = decoder()
    rover = Rover()
    fid, good = rover.frame("MotionFeedback", LinearVelocity=0.5, AngularVelocity=0.0, SteeringAngle=0.0)
    assert feed(dec, 0x7FF, b"\x00" * 8) == []
    assert feed(dec, fid, good[:5]) == [] and feed(dec, fid, good + b"\x00") == []
    corrupted = bytearray(good)
    corrupted[0] ^= 0x10
    assert feed(dec, fid, bytes(corrupted)) == []
    feed(dec, fid, good)
    feed(dec, fid, good)  # the same counter again: stale / replayed
    big = DB.get_message_by_name("MotionFeedback")
    raw = bytearray(MAPPING.protections["MotionFeedback"].seal({"LinearVelocity": 0, "AngularVelocity": 0,
                                                                "SteeringAngle": 0}, 5))
    raw[0:2] = (20000).to_bytes(2, "little", signed=True)  # 20 m/s: outside [-3, 3]
    raw[7] = MAPPING.protections["MotionFeedback"].checksum(bytes(raw))
    feed(dec, big.frame_id, bytes(raw))
    assert counts["counter_jump"] == 1  # 1 -> 5 skipped frames
    fid_cmd, cmd = Rover().frame("MotionCommand", LinearVelocity=0.1, AngularVelocity=0.0)
    feed(dec, fid_cmd, cmd)  # our own command echoed by udp_multicast
    assert {k: counts[k] for k in REJECTS} == {
        "unknown_id": 1, "bad_length": 2, "bad_checksum": 1, "counter_repeat": 1, "out_of_range": 1,
        "own_frames": 1, "decode_error": 0}
    assert counts["frames_decoded"] == 1


@settings(max_examples=300, deadline=None)
@given(frame_id=st.one_of(st.sampled_from([m.frame_id for m in DB.messages]), st.integers(0, 0x7FF)),
       extended=st.booleans(), data=st.binary(min_size=0, max_size=64))
def test_garbage_frames_never_raise_and_each_is_accounted_once(frame_id, extended, data):
    dec, counts = decoder()
    out = dec.decode(frame_id, extended, data, 1)
    accounted = sum(counts[k] for k in REJECTS) + counts["frames_decoded"]
    assert accounted == 1
    for _port, message in out:
        msgs.serialize(message)  # whatever got through is a valid message


def test_commands_encode_with_counter_checksum_and_clamp_or_reject_bad_values():
    counts = Counter()
    enc = CommandEncoder(MAPPING, lambda n: counts.update([n]))
    message = DB.get_message_by_name("MotionCommand")
    prot = MAPPING.protections["MotionCommand"]
    frames = [enc.encode("cmd_vel", twist(0.7, -0.3), i) for i in range(18)]
    for i, frame in enumerate(frames):
        values = message.decode(frame.data)
        assert frame.arbitration_id == 0x111 and not frame.is_extended_id
        assert values["LinearVelocity"] == pytest.approx(0.7) and values["AngularVelocity"] == pytest.approx(-0.3)
        assert values["Counter"] == i % 16 and prot.verify(bytes(frame.data), values)
    clamped = message.decode(enc.encode("cmd_vel", twist(9.0, -5.0), 20).data)
    assert (clamped["LinearVelocity"], clamped["AngularVelocity"]) == (1.5, -1.0)
    assert counts["command_clamped"] == 2
    for bad in (twist(math.nan, 0.0), twist(0.0, math.inf), msgs.new("std_msgs/msg/Bool", data=True)):
        assert enc.encode("cmd_vel", bad, 30) is None
    assert counts["bad_command"] == 3
    estop = DB.get_message_by_name("EStopCommand").decode(
        enc.encode("estop", msgs.new("std_msgs/msg/Bool", data=True), 40).data)
    assert (estop["EStopRequest"], estop["ClearFault"]) == (1, 0)


def test_watchdog_sends_safe_zero_when_commands_stop_and_recovers():
    counts = Counter()
    enc = CommandEncoder(MAPPING, lambda n: counts.update([n]))
    message = DB.get_message_by_name("MotionCommand")
    ms = 1_000_000
    sent = {}
    enc.encode("cmd_vel", twist(0.5, 0.1), 0)
    for t in range(0, 1000, 5):  # 5 ms ticks for 1 s, the command arrives only at t = 0
        for frame in enc.tick(t * ms):
            if frame.arbitration_id == 0x111:
                sent[t] = message.decode(frame.data)["LinearVelocity"]
    times = sorted(sent)
    assert np.allclose(np.diff(times), 20)  # resent at the DBC cycle time, 50 Hz
    assert all(sent[t] == pytest.approx(0.5) for t in times if t <= 250)
    assert all(sent[t] == 0.0 for t in times if t > 250)
    assert counts["watchdog_trips"] == 1
    enc.encode("cmd_vel", twist(0.4, 0.0), 1000 * ms)
    assert counts["watchdog_recovered"] == 1
    assert message.decode(enc.tick(1020 * ms)[0].data)["LinearVelocity"] == pytest.approx(0.4)


def test_watchdog_sends_safe_values_before_any_command():
    enc = CommandEncoder(MAPPING)
    [frame] = enc.tick(0)
    assert frame.arbitration_id == 0x111
    assert DB.get_message_by_name("MotionCommand").decode(frame.data)["LinearVelocity"] == 0.0


def test_dead_reckoning_drives_a_circle():
    dr = DeadReckoning()
    radius, n = 2.0, 400
    for k in range(n + 1):  # one full circle: 2 pi r travelled, heading wraps through +-pi
        angle = 2 * math.pi * k / n
        dr.update(radius * angle, (angle + math.pi) % (2 * math.pi) - math.pi)
    assert (dr.x, dr.y) == pytest.approx((0.0, 0.0), abs=1e-3)
