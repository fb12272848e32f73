"""Interpolation of sensor streams at node stamps and node triggering by travelled distance."""

from __future__ import annotations

import numpy as np

from nodes.fusion.geometry import quat_slerp


def bracket(times: np.ndarray, t: float, max_gap_s: float) -> tuple[int, float] | None:
    """Index ``i`` and weight ``w`` so that ``t`` lies between samples ``i`` and ``i+1`` at fraction ``w``.

    None when ``t`` is outside the samples or the bracketing samples are more than ``max_gap_s`` apart.
    """
    n = len(times)
    if n == 0 or t < times[0] or t > times[-1]:
        return None
    i = int(np.searchsorted(times, t, side="right")) - 1
    if times[i] == t:
        return i, 0.0
    if i >= n - 1:
        return (n - 2, 1.0) if n >= 2 else (0, 0.0)
    gap = times[i + 1] - times[i]
    if gap > max_gap_s:
        return None
    return i, float((t - times[i]) / gap) if gap > 0 else 0.0


def lerp(values: np.ndarray, i: int, w: float) -> np.ndarray:
    """Linear interpolation between rows ``i`` and ``i+1`` of ``values``."""
    if w == 0.0 or len(values) == 1:
        return np.array(values[i], dtype=float)
    return (1.0 - w) * values[i] + w * values[i + 1]


def lerp_angle(angles: np.ndarray, i: int, w: float) -> float:
    """Interpolation of an angle through the shortest way."""
    if w == 0.0 or len(angles) == 1:
        return float(angles[i])
    d = np.arctan2(np.sin(angles[i + 1] - angles[i]), np.cos(angles[i + 1] - angles[i]))
    return float(angles[i] + w * d)


def slerp(quats: np.ndarray, i: int, w: float) -> np.ndarray:
    """Spherical interpolation between quaternions ``i`` and ``i+1`` (x, y, z, w order)."""
    if w == 0.0 or len(quats) == 1:
        return np.array(quats[i], dtype=float)
    return quat_slerp(quats[i], quats[i + 1], w)


class DistanceTrigger:
    """Fires every ``spacing_m`` of wheel-odometry path length (thesis 3.2.1: a node every 0.3 m)."""

    def __init__(self, spacing_m: float) -> None:
        if not spacing_m > 0:
            raise ValueError(f"node spacing must be > 0 m, got {spacing_m!r}")
        self.spacing_m = spacing_m
        self._last_xy: np.ndarray | None = None
        self._since = 0.0

    def update(self, xy: np.ndarray) -> bool:
        """Feed one odometry position; True when a node is due at this sample."""
        xy = np.asarray(xy, dtype=float)
        if self._last_xy is None:
            self._last_xy = xy
            return True
        self._since += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy
        if self._since >= self.spacing_m:
            self._since %= self.spacing_m   # keep the overshoot: nodes stay on the 0.3 m grid of travel
            return True
        return False
