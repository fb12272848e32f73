"""Crop-row prior (agronomic, not in the thesis): carrots grow in one row crossing the image.

The row is a line fitted to the crop-probability mass by weighted principal component
analysis; crop vs weed is then re-weighted by the pixel's distance to that line with the
likelihood ratio of two zero-mean Gaussians, one for crop distances and one for weed
distances, both fitted on training labels only. Vegetation vs soil is left unchanged.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Row:
    """A crop row: a point on the line and the line's unit normal, in (x, y) pixels."""

    centre: np.ndarray
    normal: np.ndarray
    elongation: float   # RMS spread along the line / across it

    def distance(self, shape: tuple[int, int]) -> np.ndarray:
        """Perpendicular distance of every pixel of an image of ``shape`` to the line (pixels)."""
        nx, ny = (float(v) for v in self.normal)
        cx, cy = (float(v) for v in self.centre)
        dx = (np.arange(shape[1], dtype=np.float32) - cx) * nx
        dy = (np.arange(shape[0], dtype=np.float32) - cy) * ny
        return np.abs(dy[:, None] + dx[None, :])


@dataclass(frozen=True)
class RowBand:
    """Distance spreads (pixels of the full image) of crop and weed pixels around the row."""

    sigma_crop: float
    sigma_weed: float
    min_elongation: float = 2.0   # a row is only trusted when the crop mass is this elongated

    def __post_init__(self) -> None:
        if not 0 < self.sigma_crop < self.sigma_weed:
            raise ValueError(f"need 0 < sigma_crop < sigma_weed, got {self.sigma_crop}, {self.sigma_weed}")

    def log_ratio(self, distance: np.ndarray) -> np.ndarray:
        """log N(d; 0, sigma_crop) - log N(d; 0, sigma_weed): crop-vs-weed evidence of a distance."""
        d2 = np.square(distance, dtype=np.float32)
        return (np.log(self.sigma_weed / self.sigma_crop)
                - 0.5 * d2 * (1 / self.sigma_crop**2 - 1 / self.sigma_weed**2)).astype(np.float32)


def fit_row(weight: np.ndarray) -> Row | None:
    """Row line through a non-negative H x W weight map (crop probability or crop mask) by
    weighted PCA: centre = weighted mean, direction = principal axis. None without mass."""
    weight = np.asarray(weight, dtype=np.float64)
    if weight.ndim != 2 or not np.all(np.isfinite(weight)) or np.any(weight < 0):
        raise ValueError("fit_row needs a finite, non-negative H x W weight map")
    total = weight.sum()
    ys, xs = np.nonzero(weight)
    if ys.size < 3 or total <= 0:
        return None
    w = weight[ys, xs] / total
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    centre = w @ pts
    rel = pts - centre
    cov = (rel * w[:, None]).T @ rel
    values, vectors = np.linalg.eigh(cov)           # ascending: normal first, direction second
    across, along = np.sqrt(np.maximum(values, 1e-12))
    return Row(centre, vectors[:, 0], float(along / across))


def fit_band(label_images: Iterable[np.ndarray], step: int = 4) -> RowBand:
    """Crop and weed distance spreads from H x W training label images (0 soil, 1 crop, 2 weed):
    each image's row is fitted to its labelled crop pixels (every ``step``-th pixel), the
    spreads are the RMS distances of all crop resp. weed pixels, pooled over the images."""
    sums, counts = np.zeros(2), np.zeros(2)
    for labels in label_images:
        lab = labels[::step, ::step]
        row = fit_row((lab == 1).astype(np.float64))
        if row is None:
            continue
        d = row.distance(lab.shape) * step
        for k, cls in enumerate((1, 2)):
            sums[k] += np.square(d[lab == cls], dtype=np.float64).sum()
            counts[k] += (lab == cls).sum()
    if np.any(counts == 0):
        raise ValueError("fit_band needs labelled crop and weed pixels")
    sigma_crop, sigma_weed = np.sqrt(sums / counts)
    return RowBand(float(sigma_crop), float(sigma_weed))


def row_prior(probs: np.ndarray, band: RowBand, stride: int) -> tuple[np.ndarray, bool]:
    """Class probabilities 3 x h x w (soil, crop, weed; 1/``stride`` of the full image) with
    crop vs weed re-weighted by the distance to the row fitted to the crop probability.

    p'(crop) = v * p(crop) r / (p(crop) r + p(weed)), v = p(crop) + p(weed), r = the band's
    likelihood ratio; soil is unchanged. Returns the probabilities unchanged and False when
    no elongated row is found (too little crop mass, or a blob rather than a row).
    """
    crop, weed = probs[1], probs[2]
    row = fit_row(np.where(crop > 0.5, crop, 0.0))
    if row is None or row.elongation < band.min_elongation:
        return probs, False
    ratio = np.exp(band.log_ratio(row.distance(crop.shape) * stride))
    veg = crop + weed
    new_crop = veg * crop * ratio / np.maximum(crop * ratio + weed, 1e-12)
    return np.stack([probs[0], new_crop, veg - new_crop]).astype(probs.dtype), True
