"""Crop-row prior: the line fit on hand-made maps with a known row, the band, the re-weighting."""

import numpy as np
import pytest
import torch

from nodes.segmentation.pixelnet import PixelNet
from nodes.segmentation.rowprior import RowBand, fit_band, fit_row, row_prior
from nodes.segmentation.segmenters import PixelSegmenter, load, save


def _row_map(h=120, w=160, slope=0.5, offset=10.0, half_width=2.0):
    """Crop probability 0.9 within ``half_width`` px (vertically) of y = slope * x + offset."""
    ys, xs = np.mgrid[0:h, 0:w]
    return np.where(np.abs(ys - (slope * xs + offset)) <= half_width, 0.9, 0.0)


def test_fit_row_recovers_a_known_line():
    row = fit_row(_row_map())
    normal = np.array([0.5, -1.0]) / np.hypot(0.5, 1.0)
    assert abs(abs(row.normal @ normal) - 1) < 1e-3
    assert abs(row.centre[1] - (0.5 * row.centre[0] + 10)) < 0.5       # the centre lies on the line
    d = row.distance((120, 160))
    assert d[10, 0] < 0.5 and d[60, 100] < 0.5                            # on the line
    assert abs(d[0, 100] - 60 / np.hypot(0.5, 1.0)) < 0.5                 # 60 px above it
    assert row.elongation > 10


def test_fit_row_bad_input():
    assert fit_row(np.zeros((5, 5))) is None
    for bad in (np.full((4, 4), np.nan), -np.ones((4, 4)), np.ones(4)):
        with pytest.raises(ValueError, match="non-negative"):
            fit_row(bad)


def test_fit_band_spreads():
    labels = np.zeros((200, 200), np.uint8)
    labels[:, 98:103] = 1                        # a vertical row, crop 0..2 px from its axis
    labels[:, 150] = 2                           # weeds 50 px away
    band = fit_band([labels], step=1)
    assert band.sigma_crop == pytest.approx(np.sqrt(2.0), rel=1e-3)   # RMS of 0, 1, 1, 2, 2
    assert band.sigma_weed == pytest.approx(50.0, rel=1e-3)
    with pytest.raises(ValueError, match="crop and weed"):
        fit_band([np.zeros((10, 10), np.uint8)])
    with pytest.raises(ValueError, match="sigma_crop"):
        RowBand(5.0, 2.0)


def test_row_prior_moves_crop_vs_weed_only():
    h, w = 120, 160
    probs = np.zeros((3, h, w), np.float32)
    probs[0] = 1.0
    row = _row_map(h, w) > 0
    probs[:, row] = np.array([0.05, 0.9, 0.05])[:, None]
    probs[:, 12, 0] = (0.1, 0.4, 0.5)           # on the row: weed by a little
    probs[:, 100, 20] = (0.1, 0.6, 0.3)         # ~70 px off the row: crop by a little
    out, used = row_prior(probs, RowBand(4.0, 80.0), stride=1)
    assert used
    assert out[:, 12, 0].argmax() == 1 and out[:, 100, 20].argmax() == 2
    np.testing.assert_allclose(out[0], probs[0])                       # soil untouched
    np.testing.assert_allclose(out.sum(0), probs.sum(0), atol=1e-6)


def test_row_prior_needs_an_elongated_row():
    probs = np.zeros((3, 50, 50), np.float32)
    probs[0] = 1.0
    probs[:, 20:30, 20:30] = np.array([0.0, 0.9, 0.1])[:, None, None]  # a square blob, not a row
    out, used = row_prior(probs, RowBand(4.0, 80.0), stride=1)
    assert not used and out is probs


def test_row_band_stored_and_switchable(tmp_path):
    torch.manual_seed(0)
    seg = PixelSegmenter(PixelNet(2, width=4), "rnir", 0.2, row_band=RowBand(30.0, 200.0))
    save(tmp_path / "r.pt", seg, {})
    assert load(tmp_path / "r.pt").row_band == RowBand(30.0, 200.0)
    assert load(tmp_path / "r.pt", row=False).row_band is None
    save(tmp_path / "n.pt", PixelSegmenter(seg.net, "rnir", 0.2), {})
    with pytest.raises(ValueError, match="row-prior"):
        load(tmp_path / "n.pt", row=True)
    image = np.random.default_rng(0).integers(0, 255, (64, 80, 2), dtype=np.uint8)
    assert load(tmp_path / "r.pt").segment(image).labels.shape == (64, 80)
