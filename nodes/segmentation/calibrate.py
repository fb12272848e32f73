"""Decision biases of a pixel model (crop and weed logit offsets), fitted on its training images.

The class-weighted loss (``train.class_weights``) shifts the net's plant logits up; the
biases added to the crop and weed logits at inference are chosen on the *training* images
to maximise their pooled mIoU (a grid search over the full inference path; the network
runs once per image, only the decision is repeated per grid point).
"""

from __future__ import annotations

import copy
from collections.abc import Iterable

import numpy as np

from nodes.segmentation.datasets import Sample
from nodes.segmentation.metrics import confusion, scores
from nodes.segmentation.segmenters import PixelSegmenter

BIAS_GRID = tuple(float(b) for b in np.round(np.arange(-1.5, 0.51, 0.25), 2))
WEED_GRID = tuple(float(b) for b in np.round(np.arange(-1.0, 1.01, 0.25), 2))


def fit_bias(model: PixelSegmenter, samples: list[Sample], crop_grid: Iterable[float] = BIAS_GRID,
             weed_grid: Iterable[float] = (0.0,)) -> tuple[tuple[float, float], dict[tuple[float, float], float]]:
    """The (crop, weed) logit biases of ``crop_grid`` x ``weed_grid`` with the best pooled mIoU
    of ``model`` on ``samples`` (ties: the smallest |crop| + |weed|), and the mIoU of every pair.
    The default weed grid (0 only) fits the crop bias alone."""
    crop_grid, weed_grid = [float(b) for b in crop_grid], [float(b) for b in weed_grid]
    if not crop_grid or not weed_grid or not samples:
        raise ValueError("fit_bias needs bias values and labelled images")
    logits = [model.logits(s.image) for s in samples]
    miou = {}
    for c in crop_grid:
        for w in weed_grid:
            trial = copy.copy(model)   # same net, gate table and row band; only the biases differ
            trial.crop_bias, trial.weed_bias = c, w
            cm = sum(confusion(s.labels, trial.decide(s.image, z).labels) for s, z in zip(samples, logits, strict=True))
            miou[c, w] = scores(cm)["miou"]
    return max(miou, key=lambda cw: (miou[cw], -abs(cw[0]) - abs(cw[1]))), miou
