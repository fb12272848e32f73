"""Crop-vs-weed decision bias of a pixel model, fitted on its training images.

The class-weighted loss (``train.class_weights``) shifts the net's crop logit up; the
bias added to the crop logit at inference is chosen on the *training* images to maximise
their pooled mIoU (a grid search over the full inference path).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from nodes.segmentation.datasets import Sample
from nodes.segmentation.metrics import confusion, scores
from nodes.segmentation.segmenters import PixelSegmenter

BIAS_GRID = tuple(float(b) for b in np.round(np.arange(-1.5, 0.51, 0.25), 2))


def fit_crop_bias(model: PixelSegmenter, samples: list[Sample],
                  grid: Iterable[float] = BIAS_GRID) -> tuple[float, dict[float, float]]:
    """The crop-logit bias of ``grid`` with the best pooled mIoU of ``model`` on ``samples``
    (ties: the smallest |bias|), and the mIoU of every grid value."""
    grid = [float(b) for b in grid]
    if not grid or not samples:
        raise ValueError("fit_crop_bias needs bias values and labelled images")
    miou = {}
    for b in grid:
        trial = PixelSegmenter(model.net, model.layout, model.ndvi_gate, model.vote, model.row_band, b)
        cm = sum(confusion(s.labels, trial.segment(s.image).labels) for s in samples)
        miou[b] = scores(cm)["miou"]
    return max(grid, key=lambda b: (miou[b], -abs(b))), miou
