import numpy as np
import pytest

from nodes.merging.affine import apply
from nodes.merging.flow import cpm_flow, matching_cost
from nodes.merging.pipeline import MergeParams, descriptor_pyramid, grid_map

from .synthetic import pair


@pytest.fixture(scope="module")
def shifted_scaled_pair():
    uav_xyz, uav_rgb, ugv_xyz, ugv_rgb, truth = pair(offset=(1.3, -0.8), scale=0.12, scale_dir=0.3,
                                                     ugv_half=1.2, uav_half=4.0)
    params = MergeParams(max_offset_m=2.5)
    src = descriptor_pyramid(grid_map(ugv_xyz, ugv_rgb, params), params)
    dst = descriptor_pyramid(grid_map(uav_xyz, uav_rgb, params), params)
    return src, dst, truth


def test_flow_recovers_a_shifted_and_scaled_pair(shifted_scaled_pair):
    src, dst, truth = shifted_scaled_pair
    flow, _ = cpm_flow(src, dst, None, np.random.default_rng(0))
    centres = src[0].centres()
    c3 = np.column_stack([centres.reshape(-1, 2), np.zeros(centres[..., 0].size)])
    expected = (apply(truth, c3)[:, :2] - c3[:, :2]).reshape(flow.shape)
    ok = src[0].valid
    err = np.linalg.norm(flow - expected, axis=-1)[ok]
    assert np.median(err) < 0.08  # one cell of the finest flow level
    assert np.mean(err < 0.16) > 0.7  # the rest (patch border cells) is for the voting to drop
    # the right answer is cheaper than a wrong one
    wrong = matching_cost(src[0], dst[0], expected + np.array([0.5, 0.0]))[ok]
    right = matching_cost(src[0], dst[0], expected)[ok]
    assert np.median(right) < np.median(wrong) - 0.1


def test_pyramid_levels_double_the_cell(shifted_scaled_pair):
    src, _, _ = shifted_scaled_pair
    assert [lv.cell for lv in src] == pytest.approx([0.08, 0.16])
    assert src[0].visual.shape[-1] == 136 and src[0].geometric.shape[-1] == 33
