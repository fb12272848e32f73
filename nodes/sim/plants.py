"""Plant instances of the field world and the geometry and look of each species.

A plant is a multi-layer radial arrangement of leaves (thesis 2.3): ``layers`` rings of
``leaves per layer`` leaves, each ring rotated against the previous one, sizes set by the
species and the growth stage. Leaves come from the kinematic vein chain in ``leaves``.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from nodes.sim.leaves import Leaf, pinnate_leaves, simple_leaves


@dataclass(frozen=True)
class PlantInstance:
    """One plant placed in the world (map frame, ENU, metres)."""

    species: str  # "sugar_beet", "carrot", "capsella", "galium", "grass", ...
    x: float  # stem position [m]
    y: float
    growth: float  # growth stage in [0, 1]
    yaw: float  # rotation about +z [rad]
    seed: int  # per-plant seed for its random shape
    is_crop: bool


@dataclass(frozen=True)
class SpeciesLook:
    """Shape and reflectance parameters of one species."""

    leaf_length: tuple[float, float]  # leaf length [m] at growth 0 and growth 1
    leaves: tuple[int, int]  # leaves per plant at growth 0 and growth 1
    layers: int  # rings of the radial arrangement
    reflectance: tuple[float, float, float, float]  # healthy R, G, B, NIR reflectance
    is_crop: bool


SPECIES: dict[str, SpeciesLook] = {
    "sugar_beet": SpeciesLook((0.012, 0.14), (2, 12), 3, (0.055, 0.16, 0.045, 0.48), True),
    "carrot": SpeciesLook((0.008, 0.045), (3, 8), 2, (0.04, 0.15, 0.04, 0.44), True),
    "soybean": SpeciesLook((0.015, 0.08), (3, 15), 2, (0.05, 0.17, 0.05, 0.5), True),
    "wheat": SpeciesLook((0.03, 0.18), (2, 8), 1, (0.06, 0.16, 0.05, 0.45), True),
    "capsella": SpeciesLook((0.008, 0.06), (4, 14), 2, (0.06, 0.16, 0.05, 0.5), False),
    "galium": SpeciesLook((0.004, 0.018), (2, 5), 1, (0.06, 0.15, 0.05, 0.46), False),
    "grass": SpeciesLook((0.02, 0.14), (1, 5), 1, (0.07, 0.15, 0.05, 0.42), False),
    "matricaria": SpeciesLook((0.015, 0.09), (3, 9), 2, (0.06, 0.16, 0.05, 0.5), False),
}


def species_look(species: str) -> SpeciesLook:
    """The look of ``species``; a clear error for an unknown name."""
    try:
        return SPECIES[species]
    except KeyError:
        raise ValueError(f"unknown plant species {species!r}; known: {sorted(SPECIES)}") from None


def check_plant(plant: PlantInstance) -> None:
    """Raise ValueError for an unknown species or a non-finite / out-of-range pose or growth."""
    values = (plant.x, plant.y, plant.growth, plant.yaw)
    if not all(isinstance(v, numbers.Real) and np.isfinite(v) for v in values):
        raise ValueError(f"plant has a non-finite or non-numeric pose/growth: {plant}")
    if not 0.0 <= plant.growth <= 1.0:
        raise ValueError(f"plant growth must be in [0, 1], got {plant.growth}")
    species_look(plant.species)


def _leaves(species: str, length: np.ndarray, heading: np.ndarray, growth: float, rng: np.random.Generator
            ) -> list[Leaf]:
    """The leaf parts of K leaves of ``species`` in one batch (plant-local, before the plant's yaw)."""
    k = len(length)
    if species == "sugar_beet":
        return simple_leaves(length, length * rng.uniform(0.5, 0.65, k), "ovate", heading,
                             rng.uniform(0.35, 0.8, k), 0.06, rng.uniform(0.04, 0.1, k), rng)
    if species == "carrot":  # compact, parsley-like compound leaves with wedge-shaped lobes (CWFID);
        if growth < 0.12:  # the first (cotyledon) leaves are simple
            return simple_leaves(length, length * 0.12, "linear", heading, 0.5, 0.08, 0.08, rng, n_links=6)
        return pinnate_leaves(length, length * 0.5, length * rng.uniform(0.2, 0.3, k), heading,
                              float(rng.uniform(0.3, 0.6)), 0.12, 0.06, rng, pairs=int(rng.integers(2, 5)),
                              rachis_width=np.maximum(0.0008, length * 0.025), leaflet_angle=rng.uniform(0.7, 1.1),
                              order=2 if growth > 0.25 else 1, blade="spatulate")
    if species == "soybean":  # trifoliate: leaflets in threes around each petiole direction
        spread = np.repeat(heading[::3], 3)[:k] + np.tile([-0.45, 0.0, 0.45], k)[:k]
        return simple_leaves(length, length * rng.uniform(0.5, 0.6, k), "ovate", spread,
                             rng.uniform(0.2, 0.5, k), 0.05, rng.uniform(0.03, 0.08, k), rng)
    if species == "wheat":  # upright tillers of long narrow blades
        return simple_leaves(length, length * rng.uniform(0.04, 0.06, k), "linear", heading,
                             rng.uniform(0.8, 1.3, k), 0.08, rng.uniform(0.05, 0.12, k), rng, n_links=12)
    if species == "matricaria":  # chamomile-like weed: sprawling, from needle-like to feathery segments
        return pinnate_leaves(length, length * 0.45, length * rng.uniform(0.03, 0.08, k), heading, 0.25, 0.25,
                              0.05, rng, pairs=int(rng.integers(3, 7)), rachis_width=length * 0.03,
                              leaflet_angle=0.8, order=2 if growth > 0.35 else 1)
    if species == "capsella":  # rosette; young leaves are entire, later ones lobed
        lobes = 0 if growth < 0.3 else int(rng.integers(2, 5))
        return simple_leaves(length, length * rng.uniform(0.3, 0.45, k), "spatulate", heading,
                             rng.uniform(0.05, 0.25, k), 0.08, 0.03, rng, lobes=lobes, lobe_depth=0.45)
    if species == "galium":  # shoots: a stem with whorls of 6-8 narrow leaves at its nodes
        return [part for size, head in zip(length, heading, strict=True) for part in _galium_shoot(size, head, rng)]
    if species == "grass":
        return simple_leaves(length, length * rng.uniform(0.03, 0.05, k), "linear", heading,
                             rng.uniform(0.5, 1.0, k), 0.1, rng.uniform(0.1, 0.2, k), rng, n_links=12)
    raise ValueError(f"no leaf model for species {species!r}")


def _galium_shoot(leaf_len: float, heading: float, rng: np.random.Generator) -> list[Leaf]:
    """A Galium shoot: a thin stem chain with a whorl of narrow leaves at each node."""
    nodes = int(rng.integers(2, 4))
    stem = simple_leaves(leaf_len * 1.1 * nodes, max(0.0008, leaf_len * 0.1), "linear", heading, 0.3, 0.15,
                         0.05, rng, n_links=nodes * 2)
    parts = list(stem)
    for k in range(1, nodes + 1):
        count = int(rng.integers(6, 9))
        size = leaf_len * (1.0 - 0.3 * (k - 1) / nodes)
        headings = rng.uniform(0.0, 2.0 * np.pi) + 2.0 * np.pi * np.arange(count) / count
        parts += simple_leaves(np.full(count, size), size * 0.28, "lanceolate", headings, 0.2, 0.05, 0.05, rng,
                               n_links=5, origin=np.repeat(stem[0].chain[2 * k][None], count, axis=0))
    return parts


@lru_cache(maxsize=4096)
def plant_leaves(plant: PlantInstance) -> tuple[Leaf, ...]:
    """All leaf parts of ``plant`` in the map frame (x, y, z above the stem base), seeded by ``plant.seed``.

    Leaves are ordered bottom layer first, so drawing them in order paints upper layers on top.
    """
    check_plant(plant)
    look = species_look(plant.species)
    rng = np.random.default_rng([int(plant.seed) & 0xFFFFFFFF, 7])
    g = float(plant.growth)
    count = round(look.leaves[0] + (look.leaves[1] - look.leaves[0]) * g)
    base_len = look.leaf_length[0] + (look.leaf_length[1] - look.leaf_length[0]) * g
    per_layer = max(1, int(np.ceil(count / look.layers)))
    golden = np.pi * (3.0 - np.sqrt(5.0))
    i = np.arange(count)
    layer = i // per_layer
    # outer (older) layers are longer; inner layers rotated by the golden angle
    sizes = base_len * (1.0 - 0.22 * layer) * rng.uniform(0.85, 1.15, count)
    headings = 2.0 * np.pi * (i % per_layer) / per_layer + layer * golden + rng.normal(0.0, 0.2, count)
    parts = _leaves(plant.species, sizes, headings, g, rng)
    c, s = np.cos(plant.yaw), np.sin(plant.yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    offset = np.array([plant.x, plant.y, 0.0])
    # one matrix product for all parts, sliced back into per-part views
    outline_all = np.concatenate([p.outline for p in parts]) @ rot.T + offset
    chain_all = np.concatenate([p.chain for p in parts]) @ rot.T + offset
    o_end = np.cumsum([len(p.outline) for p in parts]).tolist()
    c_end = np.cumsum([len(p.chain) for p in parts]).tolist()
    outlines = [outline_all[a:b] for a, b in zip([0, *o_end[:-1]], o_end, strict=True)]
    chains = [chain_all[a:b] for a, b in zip([0, *c_end[:-1]], c_end, strict=True)]
    return tuple(Leaf(o, c, p.half_width) for o, c, p in zip(outlines, chains, parts, strict=True))


def plant_reflectance(plant: PlantInstance) -> np.ndarray:
    """R, G, B, NIR reflectance of ``plant``: the species' healthy values modulated by a seeded vigour.

    Stressed or shaded plants (low vigour) reflect less NIR and more red (the red-edge weakens).
    """
    look = species_look(plant.species)
    vigour = np.random.default_rng([int(plant.seed) & 0xFFFFFFFF, 11]).uniform(0.65, 1.15)
    r, g, b, nir = look.reflectance
    return np.array([r * (1.0 + 1.5 * (1.0 - vigour)), g * (0.8 + 0.2 * vigour), b, nir * vigour])


def plant_radius(plant: PlantInstance) -> float:
    """An upper bound of the plant's horizontal extent from its stem [m] (for culling)."""
    look = species_look(plant.species)
    length = look.leaf_length[0] + (look.leaf_length[1] - look.leaf_length[0]) * float(plant.growth)
    return 1.4 * length * (4.0 if plant.species == "galium" else 1.0)
