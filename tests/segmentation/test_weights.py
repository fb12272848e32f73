"""The shipped weights load and beat the trivial all-soil baseline on a real CWFID image."""

import numpy as np
import pytest

from nodes.segmentation import MODEL_NAMES
from nodes.segmentation.datasets import load_cwfid, shared_data_dir
from nodes.segmentation.metrics import confusion, scores
from nodes.segmentation.segmenters import WEIGHTS_DIR, load, meta


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_weights_are_small_and_documented(name):
    path = WEIGHTS_DIR / f"{name}.pt"
    assert path.is_file(), f"shipped weights {path} missing"
    assert path.stat().st_size < 2_000_000
    assert meta(name)["command"].startswith("agrigraph train segmentation")


@pytest.fixture(scope="module")
def cwfid_sample():
    root = shared_data_dir() / "cwfid"
    if not (root / "images").is_dir():
        pytest.skip(f"CWFID data not found at {root} (set AGRIGRAPH_DATA)")
    return load_cwfid(root, ids=["045"])[0]


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_shipped_model_beats_all_soil(name, cwfid_sample):
    result = load(name).segment(cwfid_sample.image)
    got = scores(confusion(cwfid_sample.labels, result.labels))
    baseline = scores(confusion(cwfid_sample.labels, np.zeros_like(cwfid_sample.labels)))
    assert got["miou"] > baseline["miou"] + 0.2
    assert got["iou"]["crop"] > 0.1 and got["iou"]["weed"] > 0.2   # both plant classes found, not just soil
