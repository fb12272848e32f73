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
    array in, full-resolution labels out), after ``warmup`` untimed runs on the first image:
    wall clock (``ms_per_image_p50``) and this process's CPU time (``cpu_ms_per_image_p50``,
    which a busy machine inflates much less; with one torch thread it is the idle wall time).
    With ``blobs`` also ``blob_ma`` and ``blob_map`` (``metrics.blob_scores``).
    """
    cm = np.zeros((3, 3), np.int64)
    times, cpu_times, outcomes, n = [], [], [], 0
    for sample in samples:
        if n == 0:
            for _ in range(warmup):
                model.segment(sample.image)
        t0, c0 = time.perf_counter(), time.process_time()
        result = model.segment(sample.image)
        times.append(time.perf_counter() - t0)
        cpu_times.append(time.process_time() - c0)
        cm += confusion(sample.labels, result.labels)
        if blobs:
            outcomes += blob_outcomes(sample.labels, result.labels, result.score)
        n += 1
    if n == 0:
        raise ValueError("no images to evaluate")
    out = {"images": n, **scores(cm), "ms_per_image_p50": float(np.median(times) * 1000),
           "cpu_ms_per_image_p50": float(np.median(cpu_times) * 1000),
           "confusion": cm.tolist()}
    if blobs:
        out.update(blob_scores(outcomes))
    return out


def _counts(truth: np.ndarray, pred: np.ndarray) -> np.ndarray:
    return np.array([(truth & pred).sum(), pred.sum(), truth.sum()], dtype=np.int64)


def _detection(c: np.ndarray) -> dict:
    tp, predicted, actual = (float(v) for v in c)
    union = predicted + actual - tp
    return {"precision": tp / predicted if predicted else float("nan"),
            "recall": tp / actual if actual else float("nan"),
            "iou": tp / union if union else float("nan")}


def vegetation_table(model: BlobSegmenter, samples: Iterable[Sample], thresholds: list[float]) -> dict:
    """Vegetation detection (thesis Table 2.2): NDVI at each threshold, sNet alone, NDVI + sNet.

    Precision, recall and IoU of the vegetation pixels (crop or weed), pooled over images,
    at full resolution (sNet masks upsampled from its 1/snet_factor grid).
    """
    import torch
    from torch.nn import functional as F

    from nodes.segmentation.segmenters import band_index, to_tensor, upsample_nearest
    from nodes.segmentation.vegetation import ndvi

    counts: dict[str, np.ndarray] = {}
    n = 0
    for s in samples:
        truth = s.labels > 0
        index = ndvi(s.image[..., band_index(s.layout, "r")], s.image[..., band_index(s.layout, "nir")])
        masks = {f"ndvi>{t:g}": index > t for t in thresholds}
        with torch.inference_mode():
            x = F.avg_pool2d(to_tensor(s.image), model.params.snet_factor, ceil_mode=True)
            half = model.snet.patch_size // 2
            logits = model.snet.dense(F.pad(x, (half,) * 4, mode="replicate"))[0]
            snet_only = (logits[1] > logits[0]).numpy()
            both = model.vegetation(s.image, x)
        f = model.params.snet_factor
        masks["snet"] = upsample_nearest(snet_only, f, truth.shape)
        masks[f"ndvi>{model.params.ndvi_threshold:.3g}+snet"] = upsample_nearest(both, f, truth.shape) & (
            index > model.params.ndvi_threshold)
        for name, mask in masks.items():
            counts[name] = counts.get(name, 0) + _counts(truth, mask)
        n += 1
    if n == 0:
        raise ValueError("no images to evaluate")
    return {"images": n, "methods": {name: _detection(c) for name, c in counts.items()}}
