"""Leaves from a kinematic vein chain (thesis 2.3): joint rotations with random bending -> outline.

A leaf's midrib is a serial chain of ``n`` rigid links. Each joint applies, in
Denavit–Hartenberg fashion, a rotation about the leaf normal (in-plane bending ``theta_i``)
and a rotation about the lateral axis (out-of-plane curl ``phi_i``), then a translation of
one link length along the new x axis. The outline is the chain offset to both sides by a
species width profile. Compound (pinnate) leaves put small chain leaflets along a rachis chain.
All coordinates are plant-local metres: origin at the stem, z up.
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


def vein_chain(
    length: float, n_links: int, heading: float, elevation: float, bend_std: float, curl: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (n_links+1, 3) and in-plane unit tangents (n_links+1, 2) of a bent midrib.

    Joint transform T_i = T_{i-1} · Rz(theta_i) · Ry(-phi_i) · Tx(l)  (DH-style chain, thesis 2.3),
    theta_i ~ N(0, bend_std) random bending, phi_i = curl the droop per link, l = length / n_links.
    """
    if not (np.isfinite(length) and length > 0.0) or n_links < 1:
        raise ValueError(f"vein_chain: need length > 0 and n_links >= 1, got {length!r}, {n_links!r}")
    link = length / n_links
    theta = heading + np.concatenate([[0.0], np.cumsum(rng.normal(0.0, bend_std, n_links - 1))])
    phi = elevation - curl * np.arange(n_links)  # pitch of each link above the ground plane
    steps = np.stack([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), np.sin(phi)], axis=1) * link
    points = np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    points[:, 2] = np.maximum(points[:, 2], 0.0)  # a drooping tip rests on the soil
    tangent = np.concatenate([theta, theta[-1:]])
    return points, np.stack([np.cos(tangent), np.sin(tangent)], axis=1)


def width_profile(s: np.ndarray, kind: str, lobes: int = 0, lobe_depth: float = 0.0) -> np.ndarray:
    """Relative half width along the normalized midrib position ``s`` in [0, 1] for a blade ``kind``."""
    if kind == "ovate":  # sugar beet blade, broad cotyledons: widest below the middle
        w = np.sin(np.pi * np.clip(s, 0.0, 1.0) ** 0.75)
    elif kind == "spatulate":  # capsella rosette leaf: narrow petiole, wide tip
        w = np.sin(np.pi * np.clip(s, 0.0, 1.0) ** 1.6)
    elif kind == "linear":  # grass blade, carrot segment: parallel sides, pointed tip
        w = np.clip((1.0 - s) * 6.0, 0.0, 1.0) * np.clip(s * 10.0 + 0.4, 0.0, 1.0)
    elif kind == "lanceolate":  # galium whorl leaf
        w = np.sin(np.pi * np.clip(s, 0.0, 1.0) ** 0.9) ** 0.8
    else:
        raise ValueError(f"width_profile: unknown blade kind {kind!r}")
    if lobes > 0:
        w = w * (1.0 - lobe_depth * 0.5 * (1.0 - np.cos(2.0 * np.pi * lobes * s)))
    return w


def outline_from_chain(points: np.ndarray, tangents: np.ndarray, half_width: np.ndarray) -> np.ndarray:
    """Closed leaf outline: the chain offset by ±half_width along the in-plane normal."""
    normal = np.stack([-tangents[:, 1], tangents[:, 0], np.zeros(len(tangents))], axis=1)
    left = points + normal * half_width[:, None]
    right = points - normal * half_width[:, None]
    return np.vstack([left, right[::-1]])


def simple_leaf(
    length: float, width: float, kind: str, heading: float, elevation: float, bend_std: float, curl: float,
    rng: np.random.Generator, *, n_links: int = 10, lobes: int = 0, lobe_depth: float = 0.0,
    origin: np.ndarray | None = None,
) -> Leaf:
    """A single blade of ``length`` and maximal ``width`` [m] grown from ``origin`` (default the stem)."""
    points, tangents = vein_chain(length, n_links, heading, elevation, bend_std, curl, rng)
    if origin is not None:
        points = points + origin
        points[:, 2] = np.maximum(points[:, 2], 0.0)
    s = np.linspace(0.0, 1.0, n_links + 1)
    half = 0.5 * width * width_profile(s, kind, lobes, lobe_depth)
    return Leaf(outline_from_chain(points, tangents, half), points, half)


def pinnate_leaf(
    length: float, leaflet_length: float, leaflet_width: float, heading: float, elevation: float,
    bend_std: float, curl: float, rng: np.random.Generator, *, pairs: int = 5, rachis_width: float = 0.0012,
    leaflet_angle: float = 0.9, order: int = 1,
) -> list[Leaf]:
    """A compound leaf: a rachis chain with ``pairs`` leaflet pairs (carrot, chamomile-like weeds).

    With ``order=2`` every leaflet is itself pinnate (the feathery, finely divided look).
    Leaflets shrink towards the tip; each is a small vein chain starting at a rachis joint.
    """
    n_links = max(pairs + 1, 4)
    points, tangents = vein_chain(length, n_links, heading, elevation, bend_std, curl, rng)
    s = np.linspace(0.0, 1.0, n_links + 1)
    half = 0.5 * np.maximum(rachis_width * np.clip(1.2 - s, 0.6, 1.0), 0.0005)  # stays above a pixel
    parts = [Leaf(outline_from_chain(points, tangents, half), points, half)]
    joints = np.linspace(1, n_links, pairs).round().astype(int)
    for k, j in enumerate(joints):
        scale = 1.0 - 0.55 * k / max(pairs - 1, 1)
        base_heading = float(np.arctan2(tangents[j, 1], tangents[j, 0]))
        for side in (-1.0, 1.0):
            # the last joint's first leaflet continues the rachis (the terminal leaflet)
            terminal = j == n_links and side < 0
            side_angle = 0.0 if terminal else side * (leaflet_angle + rng.normal(0.0, 0.15))
            sub_len = leaflet_length * scale * rng.uniform(0.8, 1.2)
            if order >= 2:
                parts += _shift(pinnate_leaf(
                    sub_len, sub_len * 0.45, leaflet_width * 0.6, base_heading + side_angle, elevation * 0.5,
                    bend_std, curl * 0.5, rng, pairs=3, rachis_width=rachis_width * 0.6,
                    leaflet_angle=leaflet_angle, order=order - 1,
                ), points[j])
            else:
                parts.append(simple_leaf(
                    sub_len, leaflet_width * scale ** 0.5, "linear", base_heading + side_angle,
                    elevation * 0.3, bend_std, curl * 0.3, rng, n_links=4, origin=points[j],
                ))
            if terminal:
                break
    return parts


def _shift(parts: list[Leaf], origin: np.ndarray) -> list[Leaf]:
    """Move leaf parts so their base sits at ``origin`` (heights stay non-negative)."""
    out = []
    for p in parts:
        outline = p.outline + origin
        chain = p.chain + origin
        outline[:, 2] = np.maximum(outline[:, 2], 0.0)
        chain[:, 2] = np.maximum(chain[:, 2], 0.0)
        out.append(Leaf(outline, chain, p.half_width))
    return out
