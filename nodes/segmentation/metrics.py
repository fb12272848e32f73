"""Segmentation metrics: confusion matrix, IoU, accuracies, vegetation detection, blob-wise scores."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from nodes.segmentation import CLASS_NAMES


def confusion(truth: np.ndarray, pred: np.ndarray, n: int = 3) -> np.ndarray:
    """n x n matrix, rows = true class, columns = predicted class (pixel counts)."""
    if truth.shape != pred.shape:
        raise ValueError(f"truth {truth.shape} and prediction {pred.shape} differ in shape")
    t, p = truth.astype(np.int64).ravel(), pred.astype(np.int64).ravel()
    if t.size and (t.max() >= n or p.max() >= n or t.min() < 0 or p.min() < 0):
        raise ValueError(f"labels must lie in 0..{n - 1}")
    return np.bincount(t * n + p, minlength=n * n).reshape(n, n)


def _ratio(num: float, den: float) -> float:
    return float(num / den) if den else float("nan")


def scores(cm: np.ndarray) -> dict:
    """IoU per class, mIoU, global and per-class accuracy, vegetation precision/recall from a 3x3 confusion."""
    tp = np.diag(cm).astype(float)
    iou = {name: _ratio(tp[i], cm[i].sum() + cm[:, i].sum() - tp[i]) for i, name in enumerate(CLASS_NAMES)}
    acc = {name: _ratio(tp[i], cm[i].sum()) for i, name in enumerate(CLASS_NAMES)}
    veg_tp = cm[1:, 1:].sum()
    return {
        "iou": iou,
        "miou": float(np.nanmean(list(iou.values()))),
        "global_accuracy": _ratio(tp.sum(), cm.sum()),
        "class_accuracy": acc,
        "vegetation_precision": _ratio(veg_tp, cm[:, 1:].sum()),
        "vegetation_recall": _ratio(veg_tp, cm[1:].sum()),
    }


def blob_outcomes(truth: np.ndarray, pred: np.ndarray, score: np.ndarray) -> list[tuple[int, int, float]]:
    """(true class, predicted class, score of the predicted class) of every predicted plant blob.

    A blob is a connected region of predicted vegetation with one predicted class; its true
    class is the majority ground-truth label of its pixels (soil when mostly soil).
    """
    out = []
    for cls in (1, 2):
        blobs, n = ndimage.label(pred == cls)
        if n == 0:
            continue
        idx = np.arange(1, n + 1)
        counts = np.stack([ndimage.sum_labels(truth == c, blobs, idx) for c in range(3)], axis=1)
        mean_score = ndimage.mean(score, blobs, idx)
        out += [(int(np.argmax(c)), cls, float(s)) for c, s in zip(counts, mean_score, strict=True)]
    return out


def average_precision(relevant: np.ndarray, score: np.ndarray, n_relevant: int) -> float:
    """Area under the precision-recall curve of items ranked by ``score`` (VOC-style, all points)."""
    if n_relevant == 0:
        return float("nan")
    order = np.argsort(-score, kind="stable")
    hits = relevant[order].astype(float)
    precision = np.cumsum(hits) / np.arange(1, hits.size + 1)
    return float((precision * hits).sum() / n_relevant)


def blob_scores(outcomes: list[tuple[int, int, float]]) -> dict:
    """``blob_ma``: mean over crop/weed of the fraction of true-class blobs labelled right;
    ``blob_map``: mean over crop/weed of the average precision of blobs ranked by score."""
    if not outcomes:
        return {"blob_ma": float("nan"), "blob_map": float("nan"), "blobs": 0}
    arr = np.array(outcomes, dtype=float)
    truth, pred, score = arr[:, 0].astype(int), arr[:, 1].astype(int), arr[:, 2]
    ma, ap = [], []
    for cls in (1, 2):
        ma.append(_ratio(((truth == cls) & (pred == cls)).sum(), (truth == cls).sum()))
        mine = pred == cls
        ap.append(average_precision(truth[mine] == cls, score[mine], int((truth == cls).sum())))
    return {"blob_ma": float(np.nanmean(ma)), "blob_map": float(np.nanmean(ap)), "blobs": len(outcomes)}
