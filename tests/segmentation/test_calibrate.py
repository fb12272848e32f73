"""Decision biases fitted on training images (``calibrate.fit_bias``) and the logits/decide split."""

import numpy as np
import pytest
import torch

from nodes.segmentation.calibrate import fit_bias
from nodes.segmentation.datasets import Sample
from nodes.segmentation.pixelnet import PixelNet
from nodes.segmentation.segmenters import PixelSegmenter


def _net_and_image() -> tuple[PixelSegmenter, np.ndarray, torch.Tensor]:
    torch.manual_seed(0)
    seg = PixelSegmenter(PixelNet(2, width=4), "rnir")
    image = np.random.default_rng(1).integers(0, 255, (64, 64, 2), dtype=np.uint8)
    return seg, image, seg.logits(image)[0]


def _truth(logits: torch.Tensor, crop: float, weed: float) -> np.ndarray:
    """The net's own full-resolution labels with the crop / weed logits shifted by ``crop`` / ``weed``."""
    shifted = logits.clone()
    shifted[1] += crop
    shifted[2] += weed
    return shifted.argmax(0).numpy().astype(np.uint8).repeat(2, 0).repeat(2, 1)


def test_fit_crop_bias_alone_picks_the_best_training_bias():
    seg, image, logits = _net_and_image()
    truth = _truth(logits, -0.5, 0.0)   # bias -0.5 reproduces it exactly
    (bias, weed), miou = fit_bias(seg, [Sample("x", image, truth, "rnir")], crop_grid=[0.0, -0.5, -3.0])
    assert (bias, weed) == (-0.5, 0.0) and miou[-0.5, 0.0] == pytest.approx(1.0)
    assert set(miou) == {(0.0, 0.0), (-0.5, 0.0), (-3.0, 0.0)} and miou[0.0, 0.0] < 1.0
    with pytest.raises(ValueError, match="finite"):
        PixelSegmenter(seg.net, "rnir", crop_bias=float("nan"))
    with pytest.raises(ValueError, match="finite"):
        PixelSegmenter(seg.net, "rnir", weed_bias=float("inf"))
    with pytest.raises(ValueError, match="labelled images"):
        fit_bias(seg, [])
    with pytest.raises(ValueError, match="bias values"):
        fit_bias(seg, [Sample("x", image, truth, "rnir")], weed_grid=[])


def test_fit_bias_2d_recovers_known_crop_and_weed_offsets():
    seg, image, logits = _net_and_image()
    spread = float(logits.std())
    crop, weed = -0.5 * spread, 0.75 * spread
    truth = _truth(logits, crop, weed)
    grid_c, grid_w = [0.0, crop, 2 * crop], [0.0, weed, -weed]
    (c, w), miou = fit_bias(seg, [Sample("x", image, truth, "rnir")], grid_c, grid_w)
    assert (c, w) == (pytest.approx(crop), pytest.approx(weed)) and miou[c, w] == pytest.approx(1.0)
    assert len(miou) == 9 and sorted(miou.values())[-2] < 1.0   # only the true pair is exact
    # the crop-only fit cannot reproduce the weed shift
    (_, w0), miou0 = fit_bias(seg, [Sample("x", image, truth, "rnir")], grid_c)
    assert w0 == 0.0 and max(miou0.values()) < 1.0


def test_decide_leaves_the_logits_unchanged_and_equals_segment():
    seg, image, _ = _net_and_image()
    seg.crop_bias, seg.weed_bias = -0.25, 0.5
    logits = seg.logits(image)
    before = logits.clone()
    decided = seg.decide(image, logits)
    assert torch.equal(logits, before)
    assert np.array_equal(decided.labels, seg.segment(image).labels)
    biased = before[0] + torch.tensor([0.0, -0.25, 0.5])[:, None, None]
    expect = biased.argmax(0).numpy().repeat(2, 0).repeat(2, 1)
    assert np.array_equal(decided.labels, expect)
