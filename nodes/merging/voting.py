"""Flow voting (thesis 4.2.3): the largest set of matches with coherent flow, Hough-style."""

from __future__ import annotations

import numpy as np


def vote_flow(flow: np.ndarray, step: float) -> np.ndarray:
    """Mask of the flows (N, 2) in the most voted Hough cell of side ``step`` and its 8 neighbours.

    Votes are counted per cell of a regular grid over the flow plane; the winner is the cell whose
    3x3 neighbourhood holds the most votes, so a coherent set split by a cell border stays whole.
    """
    flow = np.asarray(flow, dtype=np.float64)
    if flow.ndim != 2 or flow.shape[1] != 2:
        raise ValueError(f"flow must be (N, 2), got {flow.shape}")
    if step <= 0:
        raise ValueError(f"voting step must be positive, got {step}")
    if len(flow) == 0:
        return np.zeros(0, dtype=bool)
    cells = np.floor(flow / step).astype(np.int64)
    lo = cells.min(axis=0) - 1
    idx = cells - lo
    h, w = idx.max(axis=0) + 2
    hist = np.zeros((h, w))
    np.add.at(hist, (idx[:, 0], idx[:, 1]), 1.0)
    padded = np.pad(hist, 1)
    summed = sum(padded[1 + a:1 + a + h, 1 + b:1 + b + w] for a in (-1, 0, 1) for b in (-1, 0, 1))
    best = np.array(np.unravel_index(np.argmax(summed), summed.shape))
    return np.all(np.abs(idx - best) <= 1, axis=1)
