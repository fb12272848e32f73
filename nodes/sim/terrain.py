"""Smooth procedural terrain of the field world: tilt + Gaussian hills + fractal gradient noise.

    z(x, y) = a_x x + a_y y + sum_k h_k exp(-|p - c_k|^2 / (2 s_k^2)) + A n(x, y)

with ``n`` the seeded Perlin octave sum of ``nodes.sim.noise``. The shape is rescaled so the
peak-to-peak relief over the field rectangle equals ``relief_m`` and z(0, 0) = 0 (the datum
altitude is the ground altitude at the map origin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nodes.sim.noise import fractal_noise

_GRADIENT_STEP_M = 0.05  # central-difference step for the noise part of the gradient
_RELIEF_GRID = 101  # samples per side used to measure the relief over the field


@dataclass(frozen=True)
class TerrainParams:
    """Shape parameters of the terrain (all lengths in metres)."""

    seed: int
    size_m: tuple[float, float]  # field rectangle [0, Lx] x [0, Ly]
    relief_m: float  # peak-to-peak height over the field
    hills: int = 4  # number of Gaussian hills/hollows
    noise_scale_m: float = 80.0  # wavelength of the first noise octave
    noise_octaves: int = 2
    tilt_weight: float = 0.35  # share of the relief given by the plane tilt (before rescaling)


class Terrain:
    """Vectorized smooth height field ``z = height(x, y)`` in the map frame (ENU, metres)."""

    def __init__(self, params: TerrainParams) -> None:
        lx, ly = params.size_m
        if not (lx > 0 and ly > 0) or not np.isfinite(params.relief_m) or params.relief_m < 0:
            raise ValueError(f"Terrain: need positive size and relief >= 0, got {params}")
        self.params = params
        rng = np.random.default_rng([int(params.seed) & 0xFFFFFFFF, 0x7E44])
        diag = float(np.hypot(lx, ly))
        tilt_dir = rng.uniform(0.0, 2.0 * np.pi)
        self._tilt = params.tilt_weight * np.array([np.cos(tilt_dir), np.sin(tilt_dir)]) / diag
        self._hill_c = np.column_stack([rng.uniform(-0.1 * lx, 1.1 * lx, params.hills),
                                        rng.uniform(-0.1 * ly, 1.1 * ly, params.hills)])
        self._hill_s = rng.uniform(0.15, 0.35, params.hills) * diag
        self._hill_h = rng.uniform(0.3, 1.0, params.hills) * rng.choice([-1.0, 1.0], params.hills)
        self._noise_seed = int(rng.integers(0, 2**31 - 1))
        self._scale = 1.0
        self._offset = 0.0
        gx, gy = np.meshgrid(np.linspace(0.0, lx, _RELIEF_GRID), np.linspace(0.0, ly, _RELIEF_GRID))
        shape = self._shape(gx, gy)
        span = float(shape.max() - shape.min())
        self._scale = params.relief_m / span if span > 0 else 0.0
        self._offset = -float(self._shape(np.zeros(1), np.zeros(1))[0])

    def _shape(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The unscaled terrain shape."""
        tilt = self._tilt[0] * x + self._tilt[1] * y
        dx = x[..., None] - self._hill_c[:, 0]
        dy = y[..., None] - self._hill_c[:, 1]
        hills = np.sum(self._hill_h * np.exp(-(dx * dx + dy * dy) / (2.0 * self._hill_s**2)), axis=-1)
        noise = fractal_noise(x, y, seed=self._noise_seed, scale=self.params.noise_scale_m,
                              octaves=self.params.noise_octaves)
        return tilt + hills + 0.6 * noise

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Terrain height z [m] at map positions (broadcastable arrays); raises on NaN/inf input."""
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
            raise ValueError("Terrain.height: coordinates contain NaN or inf")
        return self._scale * (self._shape(xa, ya) + self._offset)

    def gradient(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Terrain slope (dz/dx, dz/dy) at map positions, by central differences of ``height``."""
        h = _GRADIENT_STEP_M
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
        dzdx = (self.height(xa + h, ya) - self.height(xa - h, ya)) / (2.0 * h)
        dzdy = (self.height(xa, ya + h) - self.height(xa, ya - h)) / (2.0 * h)
        return dzdx, dzdy
