"""Seeded, vectorized 2D gradient (Perlin) noise and its fractal (octave) sum.

Used for soil textures and moisture (the look of the field) and for the terrain relief.
Everything works on arbitrary broadcastable coordinate arrays; no Python loop over points.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

_PERIOD = 256  # lattice period of one octave [cells]
# Eight unit gradient directions (Perlin's improved noise uses a small fixed set).
_GRADIENTS = np.array(
    [[np.cos(a), np.sin(a)] for a in np.arange(8) * (np.pi / 4.0) + np.pi / 8.0], dtype=np.float64
)
_GX = np.ascontiguousarray(_GRADIENTS[:, 0])
_GY = np.ascontiguousarray(_GRADIENTS[:, 1])


@lru_cache(maxsize=256)
def lattice_gradients(seed: int, octave: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded gradient of every lattice cell: flat tables (x * 256 + y) of its x and y components.

    Perlin's hash ``perm[perm[x] + y]`` of a seeded permutation picks one of 8 unit gradients;
    it is tabulated once, so each corner costs two lookups.
    """
    perm = np.random.default_rng([int(seed) & 0xFFFFFFFF, octave]).permutation(_PERIOD)
    cells = np.arange(_PERIOD)
    hashed = np.concatenate([perm, perm])[perm[:, None] + cells[None, :]] & 7
    gx, gy = _GX[hashed].ravel(), _GY[hashed].ravel()
    gx.flags.writeable = False
    gy.flags.writeable = False
    return gx, gy


def _fade(t: np.ndarray) -> np.ndarray:
    """Perlin's quintic smoothstep 6t^5 - 15t^4 + 10t^3."""
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def gradient_noise(x: np.ndarray, y: np.ndarray, gradients: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Single-octave 2D Perlin gradient noise at lattice coordinates ``(x, y)``; roughly in [-1, 1].

    ``gradients`` are the lattice tables of ``lattice_gradients`` (period 256 cells).
    """
    gx, gy = gradients
    x0f = np.floor(x)
    y0f = np.floor(y)
    fx = x - x0f
    fy = y - y0f
    xi = x0f.astype(np.int64) & (_PERIOD - 1)
    yi = y0f.astype(np.int64) & (_PERIOD - 1)
    row0 = xi * _PERIOD
    row1 = ((xi + 1) & (_PERIOD - 1)) * _PERIOD
    yi1 = (yi + 1) & (_PERIOD - 1)

    def corner(index: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
        return gx[index] * dx + gy[index] * dy

    n00 = corner(row0 + yi, fx, fy)
    n10 = corner(row1 + yi, fx - 1.0, fy)
    n01 = corner(row0 + yi1, fx, fy - 1.0)
    n11 = corner(row1 + yi1, fx - 1.0, fy - 1.0)
    u = _fade(fx)
    v = _fade(fy)
    nx0 = n00 + u * (n10 - n00)
    nx1 = n01 + u * (n11 - n01)
    # The extreme of 2D Perlin noise with unit gradients is sqrt(2)/2; rescale to ~[-1, 1].
    return (nx0 + v * (nx1 - nx0)) * np.sqrt(2.0)


def fractal_noise(
    x: np.ndarray | float,
    y: np.ndarray | float,
    *,
    seed: int,
    scale: float,
    octaves: int = 4,
    persistence: float = 0.5,
    lacunarity: float = 2.0,
) -> np.ndarray:
    """Fractal sum of ``octaves`` Perlin octaves at coordinates ``(x, y)`` (any broadcastable shape).

    ``scale`` is the feature size (wavelength of the first octave) in the units of ``x, y``
    (e.g. metres). Octave ``k`` has wavelength ``scale / lacunarity**k`` and amplitude
    ``persistence**k``; the sum is divided by the total amplitude, so the result lies in
    [-1, 1] (typical std ~0.2-0.3). Zero at every lattice point of the first octave is avoided
    by a per-seed offset. Same seed and coordinates give identical values.
    """
    if not np.isfinite(scale) or scale <= 0.0:
        raise ValueError(f"fractal_noise: scale must be a positive finite number, got {scale!r}")
    if int(octaves) != octaves or octaves < 1:
        raise ValueError(f"fractal_noise: octaves must be a positive integer, got {octaves!r}")
    if not (0.0 < persistence <= 1.0) or lacunarity <= 1.0:
        raise ValueError(
            f"fractal_noise: need 0 < persistence <= 1 and lacunarity > 1, got {persistence}, {lacunarity}"
        )
    xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise ValueError("fractal_noise: coordinates contain NaN or inf")
    total = np.zeros(xa.shape, dtype=np.float64)
    amplitude = 1.0
    norm = 0.0
    frequency = 1.0 / float(scale)
    for octave in range(int(octaves)):
        offset = np.random.default_rng([int(seed) & 0xFFFFFFFF, octave, 1]).uniform(0.0, _PERIOD, 2)
        total += amplitude * gradient_noise(xa * frequency + offset[0], ya * frequency + offset[1],
                                            lattice_gradients(int(seed), octave))
        norm += amplitude
        amplitude *= persistence
        frequency *= lacunarity
    return np.clip(total / norm, -1.0, 1.0)
