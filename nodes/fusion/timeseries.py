"""Interpolation of sensor streams at node stamps and node triggering by travelled distance."""

from __future__ import annotations

import numpy as np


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
