"""Coarse-to-fine PatchMatch flow between two descriptor grids (CPM-style, thesis 4.2.3).

Flows are metric 2D displacements of every source cell centre. At each pyramid level: the coarser
level's flow (or random candidates at the top) initialises, then rounds of neighbourhood propagation
and random search with a shrinking radius keep, per cell, the candidate of lowest matching cost
C = alpha * C_visual + beta * C_geometric.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class DescriptorLevel:
    """One pyramid level of one grid: cell centres (x0 + j*cell, y0 + i*cell)."""

    x0: float
    y0: float
    cell: float
    visual: np.ndarray  # (H, W, Dv) unit descriptors
    geometric: np.ndarray  # (H, W, Dg) unit descriptors
    valid: np.ndarray  # (H, W) bool

    def centres(self) -> np.ndarray:
        h, w = self.valid.shape
        jj, ii = np.meshgrid(np.arange(w), np.arange(h))
        return np.stack([self.x0 + jj * self.cell, self.y0 + ii * self.cell], axis=-1)


BAD_COST = 10.0


def matching_cost(src: DescriptorLevel, dst: DescriptorLevel, flow: np.ndarray,
                  alpha: float = 1.0, beta: float = 0.5) -> np.ndarray:
    """Cost of sending every source cell by ``flow`` (H, W, 2): alpha*|dv_s - dv_t| + beta*|dg_s - dg_t|."""
    target = src.centres() + flow
    h, w = dst.valid.shape
    tj = np.rint((target[..., 0] - dst.x0) / dst.cell).astype(np.int64)
    ti = np.rint((target[..., 1] - dst.y0) / dst.cell).astype(np.int64)
    inside = (ti >= 0) & (tj >= 0) & (ti < h) & (tj < w)
    ti, tj = np.clip(ti, 0, h - 1), np.clip(tj, 0, w - 1)
    cost = alpha * np.linalg.norm(src.visual - dst.visual[ti, tj], axis=-1)
    cost += beta * np.linalg.norm(src.geometric - dst.geometric[ti, tj], axis=-1)
    ok = inside & dst.valid[ti, tj] & src.valid
    return np.where(ok, cost, BAD_COST)


def _improve(src: DescriptorLevel, dst: DescriptorLevel, flow: np.ndarray, cost: np.ndarray,
             candidate: np.ndarray, alpha: float, beta: float) -> None:
    c = matching_cost(src, dst, candidate, alpha, beta)
    better = c < cost
    flow[better] = candidate[better]
    cost[better] = c[better]


def _neighbour(a: np.ndarray, di: int, dj: int) -> np.ndarray:
    """a shifted so each cell sees its (i+di, j+dj) neighbour (edges replicated)."""
    h, w = a.shape[:2]
    ii = np.clip(np.arange(h) + di, 0, h - 1)
    jj = np.clip(np.arange(w) + dj, 0, w - 1)
    return a[ii][:, jj]


def patchmatch(src: DescriptorLevel, dst: DescriptorLevel, flow: np.ndarray, radius: float,
               rng: np.random.Generator, iterations: int = 4, samples: int = 2,
               alpha: float = 1.0, beta: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Refine ``flow`` (H, W, 2) by propagation from the 8 neighbours and random search.

    Random search draws ``samples`` candidates per cell uniformly in a square of half-side r around
    the current flow, r = radius, radius/2, ... down to one cell, every iteration.
    """
    flow = flow.copy()
    cost = matching_cost(src, dst, flow, alpha, beta)
    offsets = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)]
    for _ in range(iterations):
        for di, dj in offsets:
            _improve(src, dst, flow, cost, _neighbour(flow, di, dj), alpha, beta)
        r = radius
        while r >= 0.5 * src.cell:
            for _ in range(samples):
                jitter = rng.uniform(-r, r, size=flow.shape)
                _improve(src, dst, flow, cost, flow + jitter, alpha, beta)
            r *= 0.5
    return flow, cost


def exhaustive_flow(src: DescriptorLevel, dst: DescriptorLevel, alpha: float = 1.0, beta: float = 0.5,
                    block: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """Per source cell, the flow to its cheapest destination cell.

    Brute force over every valid destination cell (the caller bounds the destination map), with
    |a - b|^2 = |a|^2 + |b|^2 - 2 a.b as matrix products.
    """
    shape = src.valid.shape
    centres = src.centres().reshape(-1, 2)
    d_valid = dst.valid
    d_centres = dst.centres()[d_valid]
    dv, dg = dst.visual[d_valid], dst.geometric[d_valid]
    dv2, dg2 = (dv * dv).sum(axis=1), (dg * dg).sum(axis=1)
    sv, sg = src.visual.reshape(len(centres), -1), src.geometric.reshape(len(centres), -1)
    flow = np.zeros((len(centres), 2))
    cost = np.full(len(centres), BAD_COST, dtype=np.float32)
    if len(d_centres) == 0:
        return flow.reshape(*shape, 2), cost.reshape(shape)
    for start in range(0, len(centres), block):
        rows = slice(start, start + block)
        c = np.sqrt(np.maximum((sv[rows] * sv[rows]).sum(1)[:, None] + dv2 - 2 * sv[rows] @ dv.T, 0))
        c *= alpha
        if beta:
            c += beta * np.sqrt(np.maximum((sg[rows] * sg[rows]).sum(1)[:, None] + dg2 - 2 * sg[rows] @ dg.T, 0))
        best = np.argmin(c, axis=1)
        flow[rows] = d_centres[best] - centres[rows]
        cost[rows] = c[np.arange(len(best)), best]
    cost[~src.valid.ravel()] = BAD_COST
    return flow.reshape(*shape, 2), cost.reshape(shape)


def cpm_flow(src: list[DescriptorLevel], dst: list[DescriptorLevel], search: float | None,
             rng: np.random.Generator, alpha: float = 1.0, beta: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Coarse-to-fine flow from pyramids ``src`` and ``dst`` (finest first); returns finest (flow, cost).

    ``search=None``: at the top level every cell first takes its best match in the whole destination
    map (exhaustive, so no basin is missed); a radius: the top level starts from zero flow and
    searches randomly within it. PatchMatch propagation then lets coherent neighbours replace
    outliers; each finer level starts from its parent cell's flow.
    """
    if search is None:
        flow, _ = exhaustive_flow(src[-1], dst[-1], alpha, beta)
        radius = src[-1].cell
    else:
        flow, radius = np.zeros((*src[-1].valid.shape, 2)), search
    flow, cost = patchmatch(src[-1], dst[-1], flow, radius, rng, iterations=4, alpha=alpha, beta=beta)
    for level in range(len(src) - 2, -1, -1):
        fine = src[level]
        h, w = fine.valid.shape
        pi = np.minimum(np.arange(h) // 2, flow.shape[0] - 1)
        pj = np.minimum(np.arange(w) // 2, flow.shape[1] - 1)
        flow, cost = patchmatch(fine, dst[level], flow[pi][:, pj], 2 * fine.cell, rng,
                                iterations=3, alpha=alpha, beta=beta)
    return flow, cost
