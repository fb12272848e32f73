"""Recordings open in independent readers: rosbags' rosbag2 reader, @mcap/core + a separate CDR decoder."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from agrigraph import msgs
from agrigraph.record import McapWriter
from tests.core.test_record import _mixed

JS = Path(__file__).resolve().parents[1] / "interop" / "js"


@pytest.fixture(scope="module", params=["zstd", "lz4"])
def recording(request, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("interop") / f"mixed_{request.param}.mcap"
    with McapWriter(path, compression=request.param, chunk_size=32 * 1024) as w:
        for i in range(400):
            topic, m = _mixed(i)
            w.write(topic, m, 1_000_000_000 + i * 1_000_000)
    return path


def test_rosbags_reads_the_recording_as_ros2_messages(recording: Path) -> None:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)  # rosbags' own store, not ours
    with Reader(recording) as reader:
        assert reader.message_count == 400
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/gps/fix": "sensor_msgs/msg/NavSatFix", "/cam/image": "sensor_msgs/msg/Image",
            "/field/dem": "grid_map_msgs/msg/GridMap", "/weeds": "agrigraph_msgs/msg/CropWeedDetections"}
        for conn in reader.connections:  # the schema text in the file is enough to decode our own types
            if conn.msgtype not in store.types:
                from rosbags.typesys import get_types_from_msg
                store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        fixes = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()
                 if c.topic == "/gps/fix"]
        weeds = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()
                 if c.topic == "/weeds"]
    assert [round(f.latitude * 1e6) for f in fixes] == list(range(0, 400, 4))
    assert [w.detections[0].area_px for w in weeds] == list(range(3, 400, 4))


def _node_read(path: Path) -> dict:
    if shutil.which("node") is None:
        pytest.skip("Node.js is not installed: the independent MCAP reader runs on it")
    if not (JS / "node_modules" / "@mcap" / "core").exists():
        pytest.skip("npm packages missing: run `npm ci --prefix tests/interop/js` (scripts/setup.sh does)")
    out = subprocess.run(["node", str(JS / "read_mcap.js"), str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.splitlines()[-1])


def test_mcap_core_and_foxglove_cdr_decoder_read_the_recording(recording: Path) -> None:
    result = _node_read(recording)
    assert result["profile"] == "ros2"
    topics = result["topics"]
    assert {t: v["count"] for t, v in topics.items()} == {"/gps/fix": 100, "/cam/image": 100, "/field/dem": 100,
                                                          "/weeds": 100}
    assert all(v["schemaEncoding"] == "ros2msg" and v["messageEncoding"] == "cdr" for v in topics.values())
    last_fix = topics["/gps/fix"]["last"]
    assert last_fix["latitude"] == pytest.approx(396e-6)
    assert last_fix["position_covariance"] == [396.0] * 9
    assert last_fix["header"] == {"stamp": {"sec": 1, "nanosec": 396_000_000}, "frame_id": "gps"}
    assert topics["/cam/image"]["first"]["data"] == [1] * 16
    dem = topics["/field/dem"]["last"]
    assert dem["layers"] == ["elevation"] and dem["data"][0]["data"] == [398.0] * 6
    assert dem["info"]["pose"]["orientation"]["w"] == 1.0
    weed = topics["/weeds"]["last"]["detections"][0]
    assert (weed["label"], weed["u"], weed["area_px"]) == (2, 399.0, 399)


def test_foxglove_decodes_what_the_bus_sends(tmp_path: Path) -> None:
    """One message as it goes over the wire (not via the recorder) decoded by the independent decoder."""
    odom = msgs.new("nav_msgs/msg/Odometry", header=msgs.header(5_000_000_123, "odom"), child_frame_id="base_link",
                    pose=msgs.new("geometry_msgs/msg/PoseWithCovariance", covariance=np.arange(36, dtype=np.float64)))
    path = tmp_path / "one.mcap"
    with McapWriter(path) as w:
        w.write_cdr("/odom", "nav_msgs/msg/Odometry", msgs.serialize(odom), 1)
    msg = _node_read(path)["topics"]["/odom"]["first"]
    assert msg["child_frame_id"] == "base_link"
    assert msg["header"]["stamp"] == {"sec": 5, "nanosec": 123}
    assert msg["pose"]["covariance"] == list(range(16))  # the reader prints the first 16 items
