"""Vegetation detection by the Normalized Difference Vegetation Index (thesis 2.2.1)."""

from __future__ import annotations

import numpy as np


def ndvi(red: np.ndarray, nir: np.ndarray) -> np.ndarray:
    """NDVI = (NIR - R) / (NIR + R) per pixel, float32 in [-1, 1]  # thesis 2.2.1, NDVI

    Pixels with NIR + R == 0 get 0; NaN inputs stay NaN (and are never vegetation).
    """
    red = np.asarray(red, dtype=np.float32)
    nir = np.asarray(nir, dtype=np.float32)
    if red.shape != nir.shape:
        raise ValueError(f"red {red.shape} and nir {nir.shape} differ in shape")
    total = nir + red
    out = np.zeros_like(total)
    np.divide(nir - red, total, out=out, where=total != 0)
    out[np.isnan(total)] = np.nan
    return out


def vegetation_mask(red: np.ndarray, nir: np.ndarray, threshold: float) -> np.ndarray:
    """Boolean vegetation mask: NDVI above ``threshold`` (NaN pixels are soil)."""
    with np.errstate(invalid="ignore"):
        return ndvi(red, nir) > threshold
