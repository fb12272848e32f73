import numpy as np
import pytest

from agrigraph import msgs
from agrigraph.testing import NodeHarness
from nodes.merging.affine import registration_errors
from nodes.merging.cloud_msg import CloudFormatError, arrays_to_cloud, cloud_to_arrays
from nodes.merging.node import MapMerger

from .synthetic import pair


@pytest.fixture(scope="module")
def clouds():
    return pair(offset=(0.7, -0.4), yaw=0.05, ugv_half=1.2, uav_half=3.5)


def _xyz_only(xyz):
    fields = [msgs.new("sensor_msgs/msg/PointField", name=n, offset=4 * i, datatype=7, count=1)
              for i, n in enumerate("xyz")]
    data = np.asarray(xyz, dtype=np.float32).view(np.uint8).ravel()
    return msgs.new("sensor_msgs/msg/PointCloud2", header=msgs.header(0, "ugv_map"), height=1, width=len(xyz),
                    fields=fields, point_step=12, row_step=12 * len(xyz), data=data, is_dense=True)


def test_cloud_round_trip_keeps_points_and_colours():
    rng = np.random.default_rng(0)
    xyz, rgb = rng.normal(size=(100, 3)), rng.integers(0, 256, (100, 3)).astype(float)
    back_xyz, back_rgb = cloud_to_arrays(msgs.deserialize(msgs.serialize(arrays_to_cloud(xyz, rgb, 5, "map")),
                                                          "sensor_msgs/msg/PointCloud2"))
    np.testing.assert_allclose(back_xyz, xyz, atol=1e-6)
    np.testing.assert_array_equal(back_rgb, rgb)
    assert cloud_to_arrays(_xyz_only(xyz))[1] is None


def test_truncated_cloud_is_a_clear_error():
    msg = arrays_to_cloud(np.zeros((10, 3)), np.zeros((10, 3)), 0, "map")
    msg.data = msg.data[:50]
    with pytest.raises(CloudFormatError, match="expected 10 points"):
        cloud_to_arrays(msg)


def _harness(clouds, **params):
    uav_xyz, uav_rgb, *_ = clouds
    h = NodeHarness(MapMerger, params={"max_offset_m": 1.5, **params})
    h.feed("uav_map", arrays_to_cloud(uav_xyz, uav_rgb, 1, "map"))
    return h


def test_node_registers_and_publishes_the_merged_cloud(clouds):
    uav_xyz, _, ugv_xyz, ugv_rgb, truth = clouds
    h = _harness(clouds)
    h.feed("ugv_map", arrays_to_cloud(ugv_xyz, ugv_rgb, 2, "ugv_map"))
    (result,) = h.outputs["transform"]
    assert result.success, result.status
    matrix = np.asarray(result.matrix).reshape(4, 4)
    err = registration_errors(matrix, truth, ugv_xyz.mean(axis=0))
    assert err["translation_m"] < 0.05 and err["rotation_rad"] < 0.1 and err["scale"] < 0.025
    assert result.inliers > 100 and result.residual_m < 0.05
    (merged,) = h.outputs["merged"]
    assert merged.width == len(uav_xyz) + len(ugv_xyz)


def _refused(h, msg):
    assert h.feed("ugv_map", msg)
    result = h.outputs["transform"][-1]
    assert not result.success
    assert h.outputs["merged"] == []
    return result.status


def test_node_refuses_bad_clouds_with_a_clear_status(clouds):
    _, _, ugv_xyz, ugv_rgb, _ = clouds
    h = _harness(clouds)
    assert "no colour" in _refused(h, _xyz_only(ugv_xyz))
    assert "need at least" in _refused(h, arrays_to_cloud(ugv_xyz[:50], ugv_rgb[:50], 2, "ugv_map"))
    far = ugv_xyz + np.array([100.0, 0.0, 0.0])
    assert "no overlap" in _refused(h, arrays_to_cloud(far, ugv_rgb, 2, "ugv_map"))
    nan = ugv_xyz.copy()
    nan[:, 0] = np.nan
    assert "finite points" in _refused(h, arrays_to_cloud(nan, ugv_rgb, 2, "ugv_map"))
    garbage = arrays_to_cloud(ugv_xyz, ugv_rgb, 2, "ugv_map")
    garbage.data = garbage.data[:7]
    assert "bytes" in _refused(h, garbage)
    grey = np.full_like(ugv_rgb, 128.0)
    assert "constant" in _refused(h, arrays_to_cloud(ugv_xyz, grey, 2, "ugv_map"))
    assert h.status()["counters"]["refused"] == 6


def test_node_without_uav_map_says_so(clouds):
    _, _, ugv_xyz, ugv_rgb, _ = clouds
    h = NodeHarness(MapMerger)
    assert "no UAV map" in _refused(h, arrays_to_cloud(ugv_xyz, ugv_rgb, 2, "ugv_map"))


def test_node_params_are_validated():
    with pytest.raises(Exception, match="modality"):
        NodeHarness(MapMerger, params={"modality": "lidar"})
