"""Pixel-wise network: output shapes, channel layouts, pooled-input path."""

import numpy as np
import pytest
import torch

from nodes.segmentation.channels import compose
from nodes.segmentation.pixelnet import PixelNet
from nodes.segmentation.segmenters import PixelSegmenter, argmax3


@pytest.mark.parametrize("channels", [2, 3, 4])
def test_output_shape_any_size(channels):
    net = PixelNet(channels, width=4).eval()
    with torch.no_grad():
        assert net(torch.rand(2, channels, 97, 131)).shape == (2, 3, 49, 66)


@pytest.mark.parametrize("depth, factor", [(2, 8), (4, 4), (4, 8)])
def test_depth_and_factor_keep_the_output_shape(depth, factor):
    net = PixelNet(2, width=4, depth=depth, factor=factor).eval()
    assert net.multiple == factor * 2**depth and len(net.down) == depth + 1
    with torch.no_grad():
        assert net(torch.rand(1, 2, 97, 131)).shape == (1, 3, 49, 66)


def test_wrong_channel_count_raises():
    with pytest.raises(ValueError, match="expects N x 2"):
        PixelNet(2, width=4)(torch.rand(1, 3, 64, 64))


def test_forward_equals_forward_pooled():
    net = PixelNet(2, width=4).eval()
    x = torch.rand(1, 2, 128, 192)
    with torch.no_grad():
        torch.testing.assert_close(net(x), net.forward_pooled(torch.nn.functional.avg_pool2d(x, 2)))


def test_argmax3_matches_argmax():
    logits = torch.randn(2, 3, 17, 9)
    assert torch.equal(argmax3(logits).long(), logits.argmax(1))


def test_segmenter_full_resolution_output():
    seg = PixelSegmenter(PixelNet(2, width=4), "rnir")
    image = compose(np.zeros((101, 77, 3), np.uint8), np.full((101, 77), 9, np.uint8), "rnir")
    result = seg.segment(image)
    assert result.labels.shape == (101, 77) and result.labels.dtype == np.uint8
    assert result.score.shape == (101, 77) and np.all((result.score > 0) & (result.score <= 1))
    with pytest.raises(ValueError, match="H x W x 2"):
        seg.segment(np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        seg.segment(np.zeros((10, 10, 2), np.float32))


def test_compose_layouts():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    nir = np.full((2, 3), 200, np.uint8)
    assert compose(rgb, nir, "rnir").tolist() == np.stack([rgb[..., 0], nir], -1).tolist()
    assert compose(rgb, nir, "rgbnir").shape == (2, 3, 4)
    assert compose(rgb, None, "rgb").shape == (2, 3, 3)
    with pytest.raises(ValueError, match="needs a NIR"):
        compose(rgb, None, "rnir")
    with pytest.raises(ValueError, match="equal-sized"):
        compose(rgb, np.zeros((3, 3), np.uint8), "rnir")
    with pytest.raises(ValueError, match="unknown channel layout"):
        compose(rgb, nir, "bgr")
