"""Evaluation of a segmenter on labelled samples: pixel metrics, blob metrics, time per image."""

from __future__ import annotations

import time
from collections.abc import Iterable

import numpy as np

from nodes.segmentation.datasets import Sample
from nodes.segmentation.metrics import blob_outcomes, blob_scores, confusion, scores
from nodes.segmentation.segmenters import BlobSegmenter, PixelSegmenter


def evaluate(model: PixelSegmenter | BlobSegmenter, samples: Iterable[Sample], blobs: bool = False,
             warmup: int = 1) -> dict:
    """Metrics over ``samples`` (see ``metrics.scores``) plus ``images`` and ``ms_per_image_p50``.

    Time is the median over images of ``model.segment`` on the decoded full image (uint8
    array in, full-resolution labels out), after ``warmup`` untimed runs on the first image.
    With ``blobs`` also ``blob_ma`` and ``blob_map`` (``metrics.blob_scores``).
    """
    cm = np.zeros((3, 3), np.int64)
    times, outcomes, n = [], [], 0
    for sample in samples:
        if n == 0:
            for _ in range(warmup):
                model.segment(sample.image)
        t0 = time.perf_counter()
        result = model.segment(sample.image)
        times.append(time.perf_counter() - t0)
        cm += confusion(sample.labels, result.labels)
        if blobs:
            outcomes += blob_outcomes(sample.labels, result.labels, result.score)
        n += 1
    if n == 0:
        raise ValueError("no images to evaluate")
    out = {"images": n, **scores(cm), "ms_per_image_p50": float(np.median(times) * 1000),
           "confusion": cm.tolist()}
    if blobs:
        out.update(blob_scores(outcomes))
    return out
