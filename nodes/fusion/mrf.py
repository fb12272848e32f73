"""Neighbour search of the MRF altitude-smoothness factors (thesis 3.2.2)."""

from __future__ import annotations

import numpy as np


def row_neighbours(xy_nodes: np.ndarray, ids: np.ndarray, xy: np.ndarray, k: int, radius_m: float,
                   min_gap: int, max_rows: int) -> list[tuple[int, float]]:
    """Spatially nearest node of each other pass (adjacent rows) around node ``k`` at ``xy``.

    Candidates are the nodes ``ids`` (positions ``xy_nodes``) within ``radius_m`` and at least
    ``min_gap`` nodes earlier in the sequence; candidates whose ids are more than ``min_gap``
    apart belong to different passes. Returns up to ``max_rows`` ``(id, distance)``, nearest first.
    """
    if len(ids) == 0:
        return []
    d = np.hypot(xy_nodes[:, 0] - xy[0], xy_nodes[:, 1] - xy[1])
    mask = (d < radius_m) & (k - ids >= min_gap)
    if not np.any(mask):
        return []
    cand, dist = ids[mask], d[mask]
    order = np.argsort(cand)
    cand, dist = cand[order], dist[order]
    runs = np.split(np.arange(len(cand)), np.nonzero(np.diff(cand) > min_gap)[0] + 1)
    best = [(int(cand[r[np.argmin(dist[r])]]), float(dist[r].min())) for r in runs]
    best.sort(key=lambda item: item[1])
    return best[:max_rows]
