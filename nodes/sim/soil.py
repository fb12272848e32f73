"""Soil look: textures blended by fractal noise, clod micro-relief, moisture, stones (world-fixed).

Everything is a function of map coordinates (x, y) and a seed, so overlapping images of the
same field show the same soil. Returns reflectance per band (R, G, B, NIR) and a micro-relief
shading factor for a given sun direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri

from nodes.sim.noise import fractal_noise


@dataclass(frozen=True)
class SoilLook:
    """Parameters of the soil model (reflectances are dry-soil values in R, G, B, NIR)."""

    dark: tuple[float, float, float, float] = (0.15, 0.13, 0.1, 0.19)  # humus-rich texture
    light: tuple[float, float, float, float] = (0.33, 0.25, 0.18, 0.29)  # silty / dry crust texture
    moisture: float = 0.35  # mean wetness in [0, 1]; wet soil is darker, NIR drops less than visible
    clod_scale_m: float = 0.035  # size of clods
    clod_relief: float = 1.5  # slope gain of the clod relief (stronger = harsher shading)
    stone_fraction: float = 0.015  # share of the ground covered by pebbles
    stone: tuple[float, float, float, float] = (0.55, 0.5, 0.5, 0.45)

    def __post_init__(self) -> None:
        if not 0.0 <= self.moisture <= 1.0:
            raise ValueError(f"SoilLook.moisture must be in [0, 1], got {self.moisture}")
        if not 0.0 <= self.stone_fraction < 0.5:
            raise ValueError(f"SoilLook.stone_fraction must be in [0, 0.5), got {self.stone_fraction}")


def upsample(coarse: np.ndarray, shape: tuple[int, int], step: int) -> np.ndarray:
    """Bilinear upsampling of a 2D grid sampled at every ``step``-th row/column to ``shape`` (float32).

    ``coarse`` must cover the target: (hc - 1) * step >= shape[0] - 1, likewise for columns.
    Returns a C-contiguous array (callers may write through ``out.ravel()``).
    """
    hc, wc = coarse.shape
    if (hc - 1) * step < shape[0] - 1 or (wc - 1) * step < shape[1] - 1 or hc < 2 or wc < 2:
        raise ValueError(f"upsample: a {hc}x{wc} grid at step {step} does not cover {shape[0]}x{shape[1]}")
    return upsample_padded(np.pad(coarse, ((0, 1), (0, 1)), mode="edge"), shape, step)


def upsample_padded(padded: np.ndarray, shape: tuple[int, int], step: int) -> np.ndarray:
    """``upsample`` of a grid that already carries one extra (edge) row and column at its end."""
    return upsample_rows(upsample_columns(padded, shape[1], step), 0, shape[0], step)


def upsample_columns(padded: np.ndarray, width: int, step: int) -> np.ndarray:
    """First half of ``upsample_padded``: interpolate along rows to ``width`` columns (rows stay coarse)."""
    wc = padded.shape[1] - 1
    if (wc - 1) * step < width - 1:
        raise ValueError(f"upsample: {wc} columns at step {step} do not cover {width}")
    out = np.empty((padded.shape[0], width), np.float32)
    for j in range(step):
        n = len(range(j, width, step))
        f = np.float32(j / step)
        np.multiply(padded[:, :n], 1 - f, out=out[:, j::step])
        out[:, j::step] += f * padded[:, 1 : n + 1]
    return out


def upsample_rows(columns: np.ndarray, lo: int, hi: int, step: int) -> np.ndarray:
    """Second half: fine rows ``lo..hi-1`` from a column-interpolated grid (with its extra last row).

    Whole rows are blended, so the writes are contiguous; returns a C-contiguous array.
    """
    out = np.empty((max(hi - lo, 0), columns.shape[1]), np.float32)
    for j in range(step):
        first = lo + (j - lo) % step  # the first row >= lo with row % step == j
        if first >= hi:
            continue
        k = first // step
        n = len(range(first, hi, step))
        if k + n >= columns.shape[0]:
            raise ValueError(f"upsample: {columns.shape[0]} rows at step {step} do not cover row {hi - 1}")
        f = np.float32(j / step)
        target = out[first - lo :: step]
        np.multiply(columns[k : k + n], 1 - f, out=target)
        target += f * columns[k + 1 : k + 1 + n]
    return out


def _large_scale(x: np.ndarray, y: np.ndarray, seed: int, field_seed: int, scale: float, octaves: int
                 ) -> np.ndarray:
    """A smooth noise field; on big 2D grids evaluated every 4th sample and interpolated (same look)."""
    if x.ndim == 2 and min(x.shape) > 16:
        sub = fractal_noise(x[::4, ::4], y[::4, ::4], seed=seed + field_seed, scale=scale, octaves=octaves)
        pad = np.pad(sub, ((0, 1), (0, 1)), mode="edge")  # so the grid covers the last rows/cols
        return upsample(pad.astype(np.float32), x.shape, 4)
    return fractal_noise(x, y, seed=seed + field_seed, scale=scale, octaves=octaves)


def soil_reflectance(x: np.ndarray, y: np.ndarray, *, seed: int, look: SoilLook) -> np.ndarray:
    """Soil reflectance (..., 4) in R, G, B, NIR at map coordinates ``(x, y)``.

    Two textures blended by noise, darkened by a noise moisture field (water absorbs more in
    the visible than in NIR), with pebbles where a high-frequency noise exceeds a threshold.
    """
    blend = 0.5 + 0.5 * _large_scale(x, y, seed, 0, 0.25, 2) * 1.8
    blend = np.clip(blend, 0.0, 1.0)[..., None]
    refl = np.asarray(look.dark) * (1.0 - blend) + np.asarray(look.light) * blend
    wet = np.clip(look.moisture + 0.6 * _large_scale(x, y, seed, 1, 0.6, 1), 0.0, 1.0)
    refl = refl * (1.0 - wet[..., None] * np.array([0.45, 0.45, 0.45, 0.3]))
    if look.stone_fraction > 0.0:
        pebble = fractal_noise(x, y, seed=seed + 2, scale=0.006, octaves=1)
        # one Perlin octave is close to normal with std 0.305: a fixed, world-consistent threshold
        threshold = 0.305 * float(ndtri(1.0 - look.stone_fraction))
        stones = np.clip((pebble - threshold) * 25.0, 0.0, 1.0)[..., None]
        refl = refl * (1.0 - stones) + np.asarray(look.stone) * stones
    return refl


def clod_shading(x: np.ndarray, y: np.ndarray, *, seed: int, look: SoilLook, sun_azimuth: float,
                 sun_elevation: float) -> np.ndarray:
    """Lambertian shading of the clod micro-relief (ridged noise) for a sun direction; ~1 on flat soil.

    ``x, y`` is a 2D grid (rows, cols) that is affine in the indices (a nadir camera or an
    ortho map), so the relief slope follows from index differences and the grid's Jacobian.
    """
    ridged = 1.0 - np.abs(fractal_noise(x, y, seed=seed + 3, scale=look.clod_scale_m, octaves=4))
    relief = (ridged**2) * (look.clod_relief * 0.2 * look.clod_scale_m)  # metres
    d_row, d_col = np.gradient(relief)
    jac = np.array([[x[0, 1] - x[0, 0], x[1, 0] - x[0, 0]], [y[0, 1] - y[0, 0], y[1, 0] - y[0, 0]]])
    # grad_pixel = J^T grad_world  ->  grad_world = J^-T grad_pixel
    inv_t = np.linalg.inv(jac).T
    gx = inv_t[0, 0] * d_col + inv_t[0, 1] * d_row
    gy = inv_t[1, 0] * d_col + inv_t[1, 1] * d_row
    sun = np.array([np.cos(sun_elevation) * np.cos(sun_azimuth), np.cos(sun_elevation) * np.sin(sun_azimuth),
                    np.sin(sun_elevation)])
    lambert = (-gx * sun[0] - gy * sun[1] + sun[2]) / np.sqrt(gx**2 + gy**2 + 1.0)
    crevice = 0.35 + 0.65 * ridged  # deep cracks between clods get little sky light
    return np.clip(lambert / max(sun[2], 1e-3), 0.0, 1.6) * crevice
