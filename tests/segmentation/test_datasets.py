"""Data sets on disk: CWFID labels and channels, folds, the agrigraph synthetic format."""

import numpy as np
import pytest
from PIL import Image

from nodes.segmentation.datasets import cwfid_image, cwfid_labels, folds, load_agrigraph
from nodes.segmentation.train import CropSampler, downscale


def test_cwfid_labels_and_channels():
    ann = np.zeros((2, 3, 3), np.uint8)
    ann[0, 0] = (0, 255, 0)
    ann[1, 2] = (255, 0, 0)
    ann[0, 1] = (255, 255, 0)                      # not a class colour: soil
    assert cwfid_labels(ann).tolist() == [[1, 0, 0], [0, 0, 2]]
    raw = np.dstack([np.full((2, 2), 10), np.full((2, 2), 99), np.full((2, 2), 10)]).astype(np.uint8)
    assert cwfid_image(raw, "rnir")[0, 0].tolist() == [10, 99]
    with pytest.raises(ValueError, match="only R and NIR"):
        cwfid_image(raw, "rgbnir")


def test_folds_partition_ids():
    ids = [f"{i:03d}" for i in range(10)]
    parts = folds(ids, 4, seed=3)
    tests = [t for _, t in parts]
    assert sorted(i for t in tests for i in t) == ids
    for train, test in parts:
        assert not set(train) & set(test) and sorted(train + test) == ids
    assert folds(ids, 4, seed=3) == parts
    with pytest.raises(ValueError, match="folds"):
        folds(ids, 11, 0)


def test_agrigraph_format(tmp_path):
    rng = np.random.default_rng(1)
    labels = rng.integers(0, 3, (8, 10)).astype(np.uint8)
    Image.fromarray(rng.integers(0, 255, (8, 10, 3)).astype(np.uint8)).save(tmp_path / "00000_rgb.png")
    Image.fromarray(rng.integers(0, 255, (8, 10)).astype(np.uint8)).save(tmp_path / "00000_nir.png")
    Image.fromarray(labels).save(tmp_path / "00000_labels.png")
    (s,) = load_agrigraph(tmp_path, "rnir")
    assert s.name == "00000" and s.image.shape == (8, 10, 2)
    np.testing.assert_array_equal(s.labels, labels)
    assert load_agrigraph(tmp_path, "rgbnir")[0].image.shape == (8, 10, 4)
    Image.fromarray(np.full((8, 10), 7, np.uint8)).save(tmp_path / "00001_labels.png")
    with pytest.raises(ValueError, match=r"values 0\.\.2"):
        load_agrigraph(tmp_path, "rgb", ids=["00001"])


def test_sim_renderer_output_loads(tmp_path):
    synth = pytest.importorskip("nodes.sim.synth")
    cfg = synth.SynthConfig(channels="rnir", width=96, height=72)
    for name, data in synth.sample_files(cfg, 1, 0).items():
        (tmp_path / name).write_bytes(data)
    (s,) = load_agrigraph(tmp_path, "rnir")
    assert s.image.shape == (72, 96, 2) and set(np.unique(s.labels)) <= {0, 1, 2}


def test_sampler_mix_and_downscale():
    from nodes.segmentation.datasets import Sample

    a = [Sample("a", np.zeros((40, 40, 2), np.uint8), np.zeros((40, 40), np.uint8), "rnir")]
    b = [Sample("b", np.full((40, 40, 2), 200, np.uint8), np.full((40, 40), 2, np.uint8), "rnir")]
    small = downscale(b, 2)[0]
    assert small.image.shape == (20, 20, 2) and small.labels.shape == (20, 20)
    sampler = CropSampler([a, b], [0.0, 1.0], np.random.default_rng(0))
    x, y = sampler.batch(3, 16)
    assert x.shape == (3, 2, 16, 16) and (y == 2).all()     # weight 0 never draws source a
    with pytest.raises(ValueError, match="mix"):
        CropSampler([a, b], [-1.0, 1.0], np.random.default_rng(0))


def test_unlabelled_vegetation_is_ignored_in_training():
    import numpy as np

    from nodes.segmentation.datasets import Sample
    from nodes.segmentation.losses import IGNORE
    from nodes.segmentation.train import ignore_unlabelled_vegetation

    image = np.zeros((2, 3, 2), np.uint8)
    image[..., 0], image[..., 1] = 60, 60                  # NDVI 0: soil
    image[0, 1], image[1, 2] = (30, 200), (30, 200)          # two plant pixels (NDVI 0.74) ...
    labels = np.zeros((2, 3), np.uint8)
    labels[1, 2] = 2                                         # ... one annotated as weed
    out = ignore_unlabelled_vegetation([Sample("x", image, labels, "rnir")], 0.3)[0]
    assert out.labels.tolist() == [[0, IGNORE, 0], [0, 0, 2]]
    assert labels[0, 1] == 0                                 # the input is not modified


def test_focused_crops_contain_a_crop_pixel():
    from nodes.segmentation.augment import random_crop
    from nodes.segmentation.datasets import Sample

    labels = np.zeros((60, 80), np.uint8)
    labels[2:5, 75:78] = 1                                   # one 3x3 crop plant, near a corner
    image = np.zeros((60, 80, 2), np.uint8)
    rng = np.random.default_rng(0)
    for _ in range(50):                                      # the window always contains the pixel
        _, lab = random_crop(image, labels, 16, rng, scale=(1.0, 1.0), around=(3, 77))
        assert lab.sum() >= 1
    focused = CropSampler([[Sample("a", image, labels, "rnir")]], [1.0], np.random.default_rng(0), focus=1.0)
    plain = CropSampler([[Sample("a", image, labels, "rnir")]], [1.0], np.random.default_rng(0))
    hits = [sum(int((s.batch(1, 16)[1] == 1).any()) for _ in range(100)) for s in (focused, plain)]
    assert hits[0] >= 90 and hits[1] <= 15, hits   # a zoomed-out crop may resample the edge pixel away
    soil_only = [Sample("b", image, np.zeros_like(labels), "rnir")]   # no crop pixel: a crop anywhere
    assert CropSampler([soil_only], [1.0], np.random.default_rng(0), focus=1.0).batch(2, 16)[0].shape == (2, 2, 16, 16)
