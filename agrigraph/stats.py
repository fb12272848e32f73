"""Handler timing statistics kept by every node (p50/p99 over a sliding window)."""

from __future__ import annotations

from collections import deque

import numpy as np


class HandlerStats:
    """Per-handler durations over the last ``window`` calls, plus totals."""

    def __init__(self, window: int = 2048) -> None:
        self._window = window
        self._samples: dict[str, deque[int]] = {}
        self._calls: dict[str, int] = {}

    def add(self, handler: str, duration_ns: int) -> None:
        """Record one call of ``handler`` that took ``duration_ns``."""
        self._samples.setdefault(handler, deque(maxlen=self._window)).append(duration_ns)
        self._calls[handler] = self._calls.get(handler, 0) + 1

    def summary(self) -> dict[str, dict[str, float]]:
        """``{handler: {calls, p50_ms, p99_ms, max_ms}}``."""
        out = {}
        for name, samples in self._samples.items():
            arr = np.asarray(samples, dtype=np.float64) * 1e-6
            out[name] = {"calls": self._calls[name], "p50_ms": float(np.percentile(arr, 50)),
                         "p99_ms": float(np.percentile(arr, 99)), "max_ms": float(arr.max())}
        return out
