"""Mapping files: the shipped ones load; every malformed one fails at load naming file, key and problem."""

from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.can import ROVER_DBC, ROVER_MAPPING, TRACTOR_MAPPING
from drivers.can.dbc import CanConfigError
from drivers.can.mapping import load_mapping
from drivers.can.node import CanDriver

PORTS = {name: port.typename for name, port in {**CanDriver.inputs, **CanDriver.outputs}.items()}


def test_shipped_mappings_load_against_the_driver_ports():
    rover = load_mapping(ROVER_MAPPING, PORTS)
    assert set(rover.outputs) == {"odom", "joint_states", "battery", "diagnostics"}
    assert set(rover.inputs) == {"cmd_vel", "estop"}
    assert rover.inputs["cmd_vel"].watchdog_s == 0.25
    assert set(rover.protections) == {"MotionCommand", "EStopCommand", "SystemStatus", "MotionFeedback",
                                      "OdometryFeedback"}
    odom = rover.outputs["odom"]
    assert odom.constants["pose.covariance"].reshape(6, 6)[5, 5] == 0.0025
    tractor = load_mapping(TRACTOR_MAPPING, PORTS)
    assert tractor.outputs["odom"].trigger == "WheelBasedSpeedAndDistance" and not tractor.inputs


def _base() -> dict:
    return yaml.load(ROVER_MAPPING.read_text(), Loader=yaml.CSafeLoader)


def _edit(fn):
    data = _base()
    fn(data)
    return data


CASES = [
    (lambda d: d.update(extra=1), "top level: unknown key"),
    (lambda d: d.pop("dbc"), "missing key"),
    (lambda d: d.update(dbc="missing.dbc"), "DBC file not found"),
    (lambda d: d["outputs"]["odom"].update(trigger="NoSuchFrame"), "outputs.odom.trigger: no message 'NoSuchFrame'"),
    (lambda d: d["outputs"]["odom"]["fields"].update({"twist.twist.linear.x": "MotionFeedback.Speed"}),
     "message MotionFeedback has no signal 'Speed'"),
    (lambda d: d["outputs"]["odom"]["fields"].update({"twist.twist.linar.x": "MotionFeedback.LinearVelocity"}),
     "has no field 'linar'"),
    (lambda d: d["outputs"]["odom"]["fields"].update({"twist.twist.linear.x": "LinearVelocity"}),
     "expected 'Message.Signal'"),
    (lambda d: d["outputs"]["odom"].update(type="nav_msgs/msg/Path"), "port 'odom' carries nav_msgs/msg/Odometry"),
    (lambda d: d["outputs"]["odom"].update(type="nav_msgs/msg/Nope"), "unknown message type"),
    (lambda d: d["outputs"].update(wheels=d["outputs"]["odom"]), "the driver has no port 'wheels'"),
    (lambda d: d["outputs"]["joint_states"]["fields"].update(velocity="WheelSpeedFeedback.WheelSpeedFL"),
     "an array field takes a list"),
    (lambda d: d["outputs"]["odom"]["set"].update({"pose.covariance": {"diagonal": [1, 2]}}), "needs 6 numbers"),
    (lambda d: d["outputs"]["battery"]["fields"].update(percentage={"signal": "BatteryStatus.StateOfCharge",
                                                                   "scale": "x"}), "expected a finite number"),
    (lambda d: d["outputs"]["diagnostics"]["status"]["level"]["map"].update(Broken=0), "has no choice 'Broken'"),
    (lambda d: d["outputs"]["diagnostics"]["status"]["level"]["map"].update(Normal=7), "level must be"),
    (lambda d: d["outputs"]["diagnostics"].pop("status"), "needs a 'status' block"),
    (lambda d: d["inputs"]["cmd_vel"]["signals"].pop("AngularVelocity"), "not mapped: ['AngularVelocity']"),
    (lambda d: d["inputs"]["cmd_vel"].pop("safe"), "inputs.cmd_vel.safe: expected a mapping"),
    (lambda d: d["inputs"]["cmd_vel"].update(watchdog_s=-1), "must be > 0"),
    (lambda d: d["inputs"]["cmd_vel"]["signals"].update(LinearVelocity="header.frame_id"), "not a numeric scalar"),
    (lambda d: d["integrity"].update(algorithm="crc32"), "unknown algorithm 'crc32'"),
    (lambda d: d["integrity"]["messages"].append("WheelSpeedFeedback"), "has no counter signal"),
    (lambda d: d["outputs"]["odom"]["fields"].update({"twist.twist.linear.y": "MotionCommand.LinearVelocity"}),
     "which this driver sends"),
]


@pytest.mark.parametrize("edit, problem", CASES, ids=[c[1][:40] for c in CASES])
def test_malformed_mapping_is_a_clear_error(tmp_path: Path, edit, problem):
    path = tmp_path / "mapping.yaml"
    (tmp_path / "rover.dbc").write_text(ROVER_DBC.read_text())
    path.write_text(yaml.safe_dump(_edit(edit)))
    with pytest.raises(CanConfigError) as info:
        load_mapping(path, PORTS)
    assert problem in str(info.value)
    assert str(tmp_path) in str(info.value)


@pytest.mark.parametrize("text, problem", [
    ("dbc: [unclosed", "not valid YAML"),
    ("- a list", "top level must be a mapping"),
    ("dbc: rover.dbc\n", "neither outputs nor inputs"),
])
def test_broken_mapping_files(tmp_path: Path, text, problem):
    (tmp_path / "rover.dbc").write_text(ROVER_DBC.read_text())
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(CanConfigError, match=problem):
        load_mapping(path)


def test_missing_mapping_file(tmp_path: Path):
    with pytest.raises(CanConfigError, match="mapping file not found"):
        load_mapping(tmp_path / "none.yaml")


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _paths(value, (*prefix, i))


JUNK = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner,
                                                                                 max_size=3), max_leaves=6)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from([p for p in _paths(_base()) if p]), junk=JUNK)
def test_any_corrupted_value_is_a_config_error_never_a_crash(tmp_path, path, junk):
    data = _base()
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = junk
    if not (tmp_path / "rover.dbc").exists():  # written once: the parsed DBC is cached by mtime
        (tmp_path / "rover.dbc").write_text(ROVER_DBC.read_text())
    mapping = tmp_path / "fuzz.yaml"
    mapping.write_text(yaml.dump(data, Dumper=yaml.CSafeDumper))
    try:
        load_mapping(mapping, PORTS)
    except CanConfigError as exc:
        assert str(mapping) in str(exc)
