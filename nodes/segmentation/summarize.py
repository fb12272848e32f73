"""Unsupervised training-set summarization (thesis 2.2.2, Algorithm 2).

Each image becomes a bag of visual words: cNet features of its vegetation patches,
quantized by k-means into a vocabulary, counted and IDF-weighted. Images are compared by
cosine similarity, and K images are chosen by lazy-greedy maximization of the monotone
submodular coverage F(S) = sum_i max_{j in S} sim(i, j): how well S represents every image.
"""

from __future__ import annotations

import heapq

import numpy as np
import torch
from scipy.cluster.vq import kmeans2
from torch.nn import functional as F

from nodes.segmentation.patchnets import features
from nodes.segmentation.segmenters import BlobSegmenter, band_index, to_tensor
from nodes.segmentation.vegetation import ndvi


@torch.inference_mode()
def patch_features(model: BlobSegmenter, image: np.ndarray) -> np.ndarray:
    """cNet FC1 features (M x D) of the grid patches centred on NDVI vegetation of one image."""
    p = model.params
    x = F.avg_pool2d(to_tensor(image), p.cnet_factor, ceil_mode=True)
    half, s = model.cnet.patch_size // 2, model.cnet.stride
    feats = features(model.cnet, F.pad(x, (half,) * 4, mode="replicate"))[0]
    centres = x[0, :, ::s, ::s][:, : feats.shape[1], : feats.shape[2]].numpy()
    veg = ndvi(centres[band_index(model.layout, "r")], centres[band_index(model.layout, "nir")]) > p.ndvi_threshold
    return feats.permute(1, 2, 0).numpy()[veg]


def vocabulary(feature_sets: list[np.ndarray], words: int, seed: int) -> np.ndarray:
    """k-means centroids (words x D) of all features pooled."""
    data = np.concatenate([f for f in feature_sets if len(f)]).astype(np.float64)
    if len(data) < words:
        raise ValueError(f"{len(data)} features cannot make a {words}-word vocabulary")
    centroids, _ = kmeans2(data, words, seed=np.random.default_rng(seed), minit="++")
    return centroids


def histograms(feature_sets: list[np.ndarray], centroids: np.ndarray) -> np.ndarray:
    """Word counts (images x words): each feature votes for its nearest centroid."""
    out = np.zeros((len(feature_sets), len(centroids)))
    for i, f in enumerate(feature_sets):
        if len(f):
            d = ((f[:, None, :] - centroids[None]) ** 2).sum(-1)
            out[i] = np.bincount(d.argmin(1), minlength=len(centroids))
    return out


def idf_similarity(hist: np.ndarray) -> np.ndarray:
    """Cosine similarity of tf-idf weighted histograms (images x images, in [0, 1])."""
    n = len(hist)
    df = (hist > 0).sum(0)
    idf = np.log((1 + n) / (1 + df)) + 1.0
    tf = hist / np.maximum(hist.sum(1, keepdims=True), 1)
    v = tf * idf
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    return np.clip(v @ v.T, 0.0, 1.0)


def coverage(sim: np.ndarray, chosen: list[int]) -> float:
    """F(S) = sum_i max_{j in S} sim(i, j); 0 for the empty set  # thesis 2.2.2, coverage function"""
    if not chosen:
        return 0.0
    return float(sim[:, chosen].max(axis=1).sum())


def lazy_greedy(sim: np.ndarray, k: int) -> list[int]:
    """K items maximizing ``coverage`` greedily, with lazy gain updates (thesis Algorithm 2).

    Stale marginal gains are upper bounds (submodularity), so an item whose refreshed gain
    still tops the heap is the greedy choice. Ties go to the lower index.
    """
    n = len(sim)
    if not 1 <= k <= n:
        raise ValueError(f"k must be in 1..{n}, got {k}")
    best = np.zeros(n)
    heap = [(-float(sim[:, j].sum()), j) for j in range(n)]
    heapq.heapify(heap)
    chosen: list[int] = []
    total = 0.0
    while len(chosen) < k:
        _, j = heapq.heappop(heap)
        gain = float(np.maximum(best, sim[:, j]).sum() - total)
        if not heap or gain >= -heap[0][0] - 1e-12:
            chosen.append(j)
            best = np.maximum(best, sim[:, j])
            total += gain
        else:
            heapq.heappush(heap, (-gain, j))
    return chosen


def summarize(model: BlobSegmenter, images: list[np.ndarray], k: int, words: int = 64,
              seed: int = 0) -> tuple[list[int], dict]:
    """Indices of the ``k`` images that best summarize ``images``, and diagnostics."""
    feats = [patch_features(model, im) for im in images]
    centroids = vocabulary(feats, words, seed)
    sim = idf_similarity(histograms(feats, centroids))
    chosen = lazy_greedy(sim, k)
    return chosen, {"coverage": coverage(sim, chosen), "coverage_all": coverage(sim, list(range(len(images)))),
                    "words": words}
