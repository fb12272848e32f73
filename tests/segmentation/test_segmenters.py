"""The blob pipeline end to end in its three modes, and the weights round trip."""

import numpy as np
import pytest
import torch

from nodes.segmentation.patchnets import cnet, snet
from nodes.segmentation.pixelnet import PixelNet
from nodes.segmentation.segmenters import BlobParams, BlobSegmenter, PixelSegmenter, load, save


def _image(h=70, w=90):
    rng = np.random.default_rng(0)
    img = np.zeros((h, w, 2), np.uint8)
    img[..., 0] = rng.integers(60, 80, (h, w))
    img[..., 1] = img[..., 0]
    img[20:40, 30:60] = (30, 200)                      # a plant: NDVI 0.74
    return img


@pytest.mark.parametrize("mode", ["blob", "grid", "dense"])
def test_blob_modes_shapes_and_ndvi_gate(mode):
    torch.manual_seed(0)
    seg = BlobSegmenter(snet(2), cnet(2), "rnir", BlobParams(ndvi_threshold=0.3, min_area=1), mode)
    result = seg.segment(_image())
    assert result.labels.shape == (70, 90) and result.labels.dtype == np.uint8
    assert result.labels[:15].max() == 0               # soil (NDVI 0) is never a plant
    assert set(np.unique(result.labels)) <= {0, 1, 2}


def test_blob_pipeline_needs_nir():
    with pytest.raises(ValueError, match="red and NIR"):
        BlobSegmenter(snet(3), cnet(3), "rgb", BlobParams())
    with pytest.raises(ValueError, match="mode"):
        BlobSegmenter(snet(2), cnet(2), "rnir", BlobParams(), mode="voting")


def test_save_load_round_trip(tmp_path):
    torch.manual_seed(1)
    pix = PixelSegmenter(PixelNet(2, width=4), "rnir", ndvi_gate=0.25)
    blob = BlobSegmenter(snet(2), cnet(2), "rnir", BlobParams(ndvi_threshold=0.15))
    for model, name in ((pix, "p.pt"), (blob, "b.pt")):
        save(tmp_path / name, model, {"command": "x"})
        again = load(tmp_path / name)
        np.testing.assert_array_equal(again.segment(_image()).labels, model.segment(_image()).labels)
    assert load(tmp_path / "p.pt").ndvi_gate == 0.25
    assert load(tmp_path / "b.pt").params.ndvi_threshold == 0.15


def test_sparse_cnet_equals_full_grid_on_vegetation():
    torch.manual_seed(2)
    seg = BlobSegmenter(snet(2), cnet(2), "rnir", BlobParams(), "blob")
    image = _image(130, 150)
    near = np.zeros((65, 75), bool)
    near[10:20, 15:40] = True
    near[60, 3] = True
    with torch.no_grad():
        full = seg.cnet_probs(image, near.shape)[0].numpy()
        sparse = seg.cnet_probs(image, near.shape, near)[0].numpy()
    np.testing.assert_allclose(sparse[:, near], full[:, near], atol=1e-5)
    assert np.abs(sparse[:, ~near] - full[:, ~near]).max() > 1e-3   # elsewhere it really was skipped


def test_grid_at_equals_grid():
    torch.manual_seed(3)
    net = cnet(2).eval()
    x = torch.rand(1, 2, 61 + 4 * 6, 61 + 4 * 9)
    with torch.no_grad():
        grid = net.grid(x)[0]
        rows, cols = torch.tensor([0, 3, 6, 2]), torch.tensor([0, 9, 1, 5])
        torch.testing.assert_close(net.grid_at(x, rows, cols), grid[:, rows, cols].T, atol=1e-5, rtol=1e-4)


def test_ndvi_table_equals_the_float_formula():
    from nodes.segmentation.segmenters import ndvi_gate_mask, ndvi_table

    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (31, 17, 2), dtype=np.uint8)
    red, nir = image[..., 0].astype(np.float64), image[..., 1].astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        ref = (nir - red) / (nir + red) > 0.2
    np.testing.assert_array_equal(ndvi_gate_mask(image, "rnir", ndvi_table(0.2)), ref)


class _FixedLogits(torch.nn.Module):
    """Stands in for a PixelNet: fixed half-resolution logits (isolates the voting step)."""

    in_channels, out_stride = 2, 2

    def __init__(self, classes: np.ndarray) -> None:
        super().__init__()
        self.logits = torch.nn.functional.one_hot(torch.from_numpy(classes).long(), 3).permute(2, 0, 1)[None] * 5.0

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.logits


def test_pixel_vote_makes_each_blob_one_class(tmp_path):
    image = _image()                                   # plant at rows 20:40, cols 30:60
    image[50:60, 10:20] = (30, 200)                    # a second plant
    classes = np.zeros((35, 45), np.int64)
    classes[10:20, 15:30] = 1                          # plant 1: crop ...
    classes[10:13, 15:20] = 2                          # ... with a few weed pixels
    classes[25:30, 5:10] = 2                           # plant 2: weed ...
    classes[25, 5] = 1                                 # ... one crop pixel
    net = _FixedLogits(classes)
    before = PixelSegmenter(net, "rnir", ndvi_gate=0.3).segment(image)
    after = PixelSegmenter(net, "rnir", ndvi_gate=0.3, vote=True).segment(image)
    assert set(np.unique(before.labels[20:40, 30:60])) == {1, 2}      # mixed before voting
    np.testing.assert_array_equal(after.labels > 0, before.labels > 0)  # voting changes classes, not extent
    assert (after.labels[20:40, 30:60] == 1).all() and (after.labels[50:60, 10:20] == 2).all()
    assert after.score[25, 35] == pytest.approx(before.score[30, 40] * (1 - 15 / 150), rel=0.05)


def test_vote_is_stored_with_the_weights(tmp_path):
    voted = PixelSegmenter(PixelNet(2, width=4), "rnir", ndvi_gate=0.3, vote=True)
    save(tmp_path / "v.pt", voted, {"command": "x"})
    assert load(tmp_path / "v.pt").vote and not load(tmp_path / "v.pt", vote=False).vote
