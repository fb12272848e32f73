"""Leaves from a kinematic vein chain (thesis 2.3): joint rotations with random bending -> outline.

A leaf's midrib is a serial chain of ``n`` rigid links. Each joint applies, in
Denavit–Hartenberg fashion, a rotation about the leaf normal (in-plane bending ``theta_i``)
and a rotation about the lateral axis (out-of-plane curl ``phi_i``), then a translation of
one link length along the new x axis. The outline is the chain offset to both sides by a
species width profile. Compound (pinnate) leaves put small chain leaflets along a rachis chain.
Everything is batched: ``K`` chains with the same number of links are built in one go.
Coordinates are plant-local metres: origin at the stem, z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Leaf:
    """One drawable leaf part: a closed outline plus its midrib chain (plant-local, metres)."""

    outline: np.ndarray  # (M, 3) polygon vertices x, y, z
    chain: np.ndarray  # (N, 3) midrib joint positions from base to tip
    half_width: np.ndarray  # (N,) half width at each joint [m]


def vein_chains(
    length: np.ndarray, n_links: int, heading: np.ndarray, elevation: np.ndarray, bend_std: float,
    curl: np.ndarray, rng: np.random.Generator, origin: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (K, n_links+1, 3) and in-plane unit tangents (K, n_links+1, 2) of K bent midribs.

    Joint transform T_i = T_{i-1} · Rz(theta_i) · Ry(-phi_i) · Tx(l)  (DH-style chain, thesis 2.3),
    theta_i = heading + sum of N(0, bend_std) random bends, phi_i = elevation - i·curl (the droop),
    l = length / n_links. Per-chain arguments broadcast to K; ``origin`` (K, 3) moves the bases.
    """
    length, heading, elevation, curl = np.broadcast_arrays(
        np.atleast_1d(np.asarray(length, float)), np.atleast_1d(np.asarray(heading, float)),
        np.atleast_1d(np.asarray(elevation, float)), np.atleast_1d(np.asarray(curl, float)))
    if n_links < 1 or not np.all(np.isfinite(length)) or np.any(length <= 0.0):
        raise ValueError(f"vein_chains: need n_links >= 1 and finite lengths > 0, got {n_links!r}, {length!r}")
    k = len(length)
    bends = np.cumsum(rng.normal(0.0, bend_std, (k, n_links - 1)), axis=1)
    theta = heading[:, None] + np.concatenate([np.zeros((k, 1)), bends], axis=1)  # (K, n)
    phi = elevation[:, None] - curl[:, None] * np.arange(n_links)
    steps = np.stack([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), np.sin(phi)], axis=-1)
    steps *= (length / n_links)[:, None, None]
    points = np.concatenate([np.zeros((k, 1, 3)), np.cumsum(steps, axis=1)], axis=1)
    if origin is not None:
        points += np.asarray(origin, float).reshape(k, 1, 3)
    points[..., 2] = np.maximum(points[..., 2], 0.0)  # a drooping tip rests on the soil
    tangent = np.concatenate([theta, theta[:, -1:]], axis=1)
    return points, np.stack([np.cos(tangent), np.sin(tangent)], axis=-1)


def width_profile(s: np.ndarray, kind: str, lobes: int = 0, lobe_depth: float = 0.0) -> np.ndarray:
    """Relative half width along the normalized midrib position ``s`` in [0, 1] for a blade ``kind``."""
    s = np.clip(s, 0.0, 1.0)
    if kind == "ovate":  # sugar beet blade, broad cotyledons: widest below the middle
        w = np.sin(np.pi * s**0.75)
    elif kind == "spatulate":  # capsella rosette leaf: narrow petiole, wide tip
        w = np.sin(np.pi * s**1.6)
    elif kind == "linear":  # grass blade, carrot segment: parallel sides, pointed tip
        w = np.clip((1.0 - s) * 6.0, 0.0, 1.0) * np.clip(s * 10.0 + 0.4, 0.0, 1.0)
    elif kind == "lanceolate":  # galium whorl leaf
        w = np.sin(np.pi * s**0.9) ** 0.8
    else:
        raise ValueError(f"width_profile: unknown blade kind {kind!r}")
    if lobes > 0:
        w = w * (1.0 - lobe_depth * 0.5 * (1.0 - np.cos(2.0 * np.pi * lobes * s)))
    return w


def outlines_from_chains(points: np.ndarray, tangents: np.ndarray, half_width: np.ndarray) -> np.ndarray:
    """Closed outlines (K, 2N, 3): each chain offset by ±half_width (K, N) along its in-plane normal."""
    normal = np.concatenate([-tangents[..., 1:2], tangents[..., 0:1], np.zeros((*tangents.shape[:-1], 1))], axis=-1)
    left = points + normal * half_width[..., None]
    right = points - normal * half_width[..., None]
    return np.concatenate([left, right[:, ::-1]], axis=1)


def _as_leaves(outlines: np.ndarray, points: np.ndarray, half: np.ndarray) -> list[Leaf]:
    return [Leaf(o, c, h) for o, c, h in zip(outlines, points, half, strict=True)]


def simple_leaves(
    length: np.ndarray, width: np.ndarray, kind: str, heading: np.ndarray, elevation: np.ndarray,
    bend_std: float, curl: np.ndarray, rng: np.random.Generator, *, n_links: int = 10, lobes: int = 0,
    lobe_depth: float = 0.0, origin: np.ndarray | None = None,
) -> list[Leaf]:
    """K single blades of ``length`` and maximal ``width`` [m] grown from ``origin`` (default the stem)."""
    points, tangents = vein_chains(length, n_links, heading, elevation, bend_std, curl, rng, origin)
    s = np.linspace(0.0, 1.0, n_links + 1)
    half = 0.5 * np.broadcast_to(np.atleast_1d(width), (len(points),))[:, None] * width_profile(s, kind, lobes,
                                                                                                lobe_depth)
    return _as_leaves(outlines_from_chains(points, tangents, half), points, half)


def pinnate_leaves(
    length: np.ndarray, leaflet_length: np.ndarray, leaflet_width: np.ndarray, heading: np.ndarray,
    elevation: float, bend_std: float, curl: float, rng: np.random.Generator, *, pairs: int = 5,
    rachis_width: np.ndarray | float = 0.0012, leaflet_angle: float = 0.9, order: int = 1,
    origin: np.ndarray | None = None, blade: str = "linear",
) -> list[Leaf]:
    """K compound leaves: rachis chains with ``pairs`` leaflet pairs (carrot, chamomile-like weeds).

    Leaflets shrink towards the tip, the last joint carries one terminal leaflet. With
    ``order=2`` every leaflet is itself pinnate (the feathery, finely divided look). The
    last-order segments have the width profile ``blade`` (``linear`` needles, ``spatulate``
    wedge-shaped lobes as in carrot and parsley).
    """
    length, leaflet_length, leaflet_width, heading, rachis_width = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(v, float)) for v in (length, leaflet_length, leaflet_width, heading,
                                                          rachis_width)))
    k = len(length)
    n_links = max(pairs + 1, 4)
    points, tangents = vein_chains(length, n_links, heading, elevation, bend_std, curl, rng, origin)
    s = np.linspace(0.0, 1.0, n_links + 1)
    half = 0.5 * np.maximum(rachis_width[:, None] * np.clip(1.2 - s, 0.6, 1.0), 0.0007)  # stays above 3 pixels
    parts = _as_leaves(outlines_from_chains(points, tangents, half), points, half)
    joints = np.linspace(1, n_links, pairs).round().astype(int)
    # leaflets: (rachis, pair, side); the pair on the last joint is a single terminal leaflet
    rachis, pair, side = (a.ravel() for a in np.meshgrid(np.arange(k), np.arange(pairs), (-1.0, 1.0), indexing="ij"))
    terminal = joints[pair] == n_links
    keep = ~(terminal & (side > 0))
    rachis, pair, side, terminal = rachis[keep], pair[keep], side[keep], terminal[keep]
    j = joints[pair]
    scale = 1.0 - 0.55 * pair / max(pairs - 1, 1)
    tangent = tangents[rachis, j]
    angle = np.where(terminal, 0.0, side * (leaflet_angle + rng.normal(0.0, 0.15, len(pair))))
    head = np.arctan2(tangent[:, 1], tangent[:, 0]) + angle
    sub_len = leaflet_length[rachis] * scale * rng.uniform(0.8, 1.2, len(pair))
    base = points[rachis, j]
    if order >= 2:
        parts += pinnate_leaves(sub_len, sub_len * 0.45, leaflet_width[rachis] * 0.6, head, elevation * 0.5,
                                bend_std, curl * 0.5, rng, pairs=3, rachis_width=rachis_width[rachis] * 0.6,
                                leaflet_angle=leaflet_angle, order=order - 1, origin=base, blade=blade)
    else:
        parts += simple_leaves(sub_len, leaflet_width[rachis] * scale**0.5, blade, head, elevation * 0.3,
                               bend_std, curl * 0.3, rng, n_links=4, origin=base)
    return parts
