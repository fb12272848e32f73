"""Blob-wise majority voting (thesis Algorithm 1)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def blob_vote(vegetation: np.ndarray, probs: np.ndarray, min_area: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Label every connected vegetation blob with the majority class of its pixels.

    ``vegetation``: H x W bool; ``probs``: 3 x H x W class probabilities (soil, crop, weed)
    of the pixels. Each pixel votes for its most probable class; the blob takes the class
    with most votes (ties go to the lower class id) and, as score, the mean probability of
    that class over the blob. Blobs smaller than ``min_area`` pixels become soil.
    Returns (labels H x W uint8, score H x W float32; 0 on soil).  # thesis Algorithm 1
    """
    if probs.ndim != 3 or probs.shape[0] != 3 or probs.shape[1:] != vegetation.shape:
        raise ValueError(f"probs must be 3 x {vegetation.shape}, got {probs.shape}")
    blobs, n = ndimage.label(vegetation)
    labels = np.zeros(vegetation.shape, np.uint8)
    score = np.zeros(vegetation.shape, np.float32)
    if n == 0:
        return labels, score
    ids = blobs[vegetation]                       # only vegetation pixels vote
    pixel_probs = probs[:, vegetation]            # 3 x V
    votes = pixel_probs.argmax(axis=0)
    counts = np.bincount(ids * 3 + votes, minlength=3 * (n + 1)).reshape(n + 1, 3)[1:]
    winner = counts.argmax(axis=1)
    area = counts.sum(axis=1)
    winner[area < min_area] = 0
    prob_sum = np.bincount(ids, weights=pixel_probs[winner[ids - 1], np.arange(ids.size)], minlength=n + 1)[1:]
    lut = np.concatenate([[0], winner]).astype(np.uint8)
    slut = np.concatenate([[0.0], np.where(winner > 0, prob_sum / np.maximum(area, 1), 0.0)]).astype(np.float32)
    return lut[blobs], slut[blobs]
