"""Plant shapes: vein chains, species, growth, determinism, bad input; and the noise they sit on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nodes.sim.leaves import pinnate_leaves, simple_leaves, vein_chains, width_profile
from nodes.sim.noise import fractal_noise
from nodes.sim.plants import SPECIES, PlantInstance, plant_leaves, plant_radius, plant_reflectance


def _plant(species: str, growth: float = 0.5, seed: int = 1) -> PlantInstance:
    return PlantInstance(species, 0.0, 0.0, growth, 0.0, seed, SPECIES[species].is_crop)


def _extent(plant: PlantInstance) -> float:
    pts = np.concatenate([p.outline for p in plant_leaves(plant)])
    return float(np.hypot(pts[:, 0] - plant.x, pts[:, 1] - plant.y).max())


def _area(plant: PlantInstance) -> float:
    """Sum of the parts' shoelace areas in the ground plane [m²]."""
    total = 0.0
    for p in plant_leaves(plant):
        x, y = p.outline[:, 0], p.outline[:, 1]
        total += 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    return total


def test_plant_instance_fields_are_the_contract() -> None:
    names = [f.name for f in dataclasses.fields(PlantInstance)]
    assert names == ["species", "x", "y", "growth", "yaw", "seed", "is_crop"]


def test_straight_chain_has_the_requested_length_and_heading() -> None:
    rng = np.random.default_rng(0)
    pts, tangents = vein_chains(np.array([0.1]), 8, np.array([0.5]), np.array([0.0]), 0.0, np.array([0.0]), rng)
    assert pts.shape == (1, 9, 3) and tangents.shape == (1, 9, 2)
    assert np.allclose(pts[0, -1, :2], 0.1 * np.array([np.cos(0.5), np.sin(0.5)]))
    assert np.allclose(np.linalg.norm(np.diff(pts[0], axis=0), axis=1), 0.1 / 8)


def test_bent_chain_keeps_link_lengths_and_droops_to_the_soil() -> None:
    rng = np.random.default_rng(3)
    pts, _ = vein_chains(np.full(5, 0.08), 10, np.zeros(5), np.full(5, 0.6), 0.2, np.full(5, 0.15), rng)
    links = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    assert np.all(links <= 0.008 + 1e-12) and np.all(links > 0.004)
    assert np.all(pts[..., 2] >= 0.0)
    assert pts[:, 3, 2].min() > 0.0  # rises first ...
    assert np.all(pts[:, -1, 2] < pts[:, 4, 2])  # ... then the curl brings the tip down


def test_width_profiles_are_zero_at_the_tip_and_positive_inside() -> None:
    s = np.linspace(0, 1, 21)
    for kind in ("ovate", "spatulate", "linear", "lanceolate"):
        w = width_profile(s, kind)
        assert w[-1] == pytest.approx(0.0, abs=1e-9)
        assert np.all(w[5:15] > 0.2)
    lobed = width_profile(s, "spatulate", lobes=3, lobe_depth=0.5)
    assert np.all(lobed <= width_profile(s, "spatulate") + 1e-12)
    with pytest.raises(ValueError, match="unknown blade kind"):
        width_profile(s, "heart")


def test_pinnate_leaf_has_leaflets_attached_to_its_rachis() -> None:
    rng = np.random.default_rng(1)
    parts = pinnate_leaves(0.05, 0.02, 0.003, 0.0, 0.4, 0.05, 0.05, rng, pairs=4)
    assert len(parts) == 1 + 2 * 4 - 1  # rachis + pairs, one terminal leaflet
    rachis = parts[0].chain
    for leaflet in parts[1:]:
        assert np.min(np.linalg.norm(rachis - leaflet.chain[0], axis=1)) < 1e-9
    twice = pinnate_leaves(0.05, 0.02, 0.003, 0.0, 0.4, 0.05, 0.05, rng, pairs=4, order=2)
    assert len(twice) > 4 * len(parts)


def test_simple_leaves_batch_matches_width() -> None:
    leaves = simple_leaves(np.full(3, 0.04), 0.01, "ovate", np.array([0.0, 2.0, 4.0]), 0.0, 0.0, 0.0,
                           np.random.default_rng(0))
    assert len(leaves) == 3
    assert max(float(lf.half_width.max()) for lf in leaves) == pytest.approx(0.005, rel=0.05)


@pytest.mark.parametrize("species", sorted(SPECIES))
def test_growth_stage_makes_plants_bigger(species: str) -> None:
    small, big = _plant(species, 0.15), _plant(species, 0.85)
    assert _extent(big) > 1.5 * _extent(small)
    assert _area(big) > 2.0 * _area(small)
    assert _extent(big) <= plant_radius(big)


def test_species_differ_in_shape() -> None:
    beet, carrot, grass, galium = (_plant(s, 0.6) for s in ("sugar_beet", "carrot", "grass", "galium"))
    # compound carrot leaves have many small parts, a beet few large blades
    assert len(plant_leaves(carrot)) > 5 * len(plant_leaves(beet))
    assert _area(beet) / len(plant_leaves(beet)) > 10 * _area(carrot) / len(plant_leaves(carrot))
    # grass blades are long and thin: low area for their extent
    assert _area(grass) / _extent(grass) ** 2 < 0.5 * _area(beet) / _extent(beet) ** 2
    # galium whorls: 6-8 leaves per node
    assert len(plant_leaves(galium)) >= 6 * 2


def test_same_seed_same_plant_other_seed_other_plant() -> None:
    a = plant_leaves(_plant("carrot", 0.5, seed=7))
    b = plant_leaves(PlantInstance("carrot", 0.0, 0.0, 0.5, 0.0, 7, True))
    c = plant_leaves(_plant("carrot", 0.5, seed=8))
    assert all(np.array_equal(p.outline, q.outline) for p, q in zip(a, b, strict=True))
    assert len(a) != len(c) or not all(np.array_equal(p.outline, q.outline) for p, q in zip(a, c, strict=True))


def test_yaw_and_position_move_the_plant_rigidly() -> None:
    base = plant_leaves(PlantInstance("capsella", 0.0, 0.0, 0.5, 0.0, 3, False))
    moved = plant_leaves(PlantInstance("capsella", 1.0, -2.0, 0.5, np.pi / 2, 3, False))
    for p, q in zip(base, moved, strict=True):
        rotated = np.stack([-p.outline[:, 1] + 1.0, p.outline[:, 0] - 2.0, p.outline[:, 2]], axis=1)
        assert np.allclose(rotated, q.outline)


def test_vegetation_reflectance_is_red_dark_nir_bright() -> None:
    for species in SPECIES:
        for seed in range(5):
            r, g, _b, nir = plant_reflectance(_plant(species, seed=seed))
            assert 0.02 < r < 0.12 and 0.25 < nir < 0.7 and g > r
            assert (nir - r) / (nir + r) > 0.4  # NDVI of healthy (~0.8) to stressed (~0.5) leaves


@pytest.mark.parametrize("bad", [
    PlantInstance("rose", 0.0, 0.0, 0.5, 0.0, 1, False),
    PlantInstance("carrot", float("nan"), 0.0, 0.5, 0.0, 1, True),
    PlantInstance("carrot", 0.0, 0.0, 1.5, 0.0, 1, True),
    PlantInstance("carrot", 0.0, 0.0, -0.1, 0.0, 1, True),
    PlantInstance("carrot", 0.0, 0.0, 0.5, float("inf"), 1, True),
    PlantInstance("carrot", "0", 0.0, 0.5, 0.0, 1, True),  # type: ignore[arg-type]
])
def test_bad_plants_raise_clear_errors(bad: PlantInstance) -> None:
    with pytest.raises(ValueError, match=r"species|finite|growth"):
        plant_leaves(bad)


def test_numpy_scalars_are_valid_plant_values() -> None:
    plant = PlantInstance("carrot", np.float32(0.1), np.int64(2), np.float64(0.4), np.float32(1.0), 3, True)
    assert len(plant_leaves(plant)) > 3


def test_vein_chain_rejects_bad_lengths() -> None:
    rng = np.random.default_rng(0)
    for length in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="lengths"):
            vein_chains(np.array([length]), 4, 0.0, 0.0, 0.1, 0.0, rng)


# --- noise -----------------------------------------------------------------------------------


def test_fractal_noise_is_seeded_bounded_and_smooth() -> None:
    x, y = np.meshgrid(np.linspace(0, 5, 300), np.linspace(0, 3, 200))
    a = fractal_noise(x, y, seed=4, scale=0.5, octaves=4)
    assert a.shape == (200, 300)
    assert np.array_equal(a, fractal_noise(x, y, seed=4, scale=0.5, octaves=4))
    assert not np.allclose(a, fractal_noise(x, y, seed=5, scale=0.5, octaves=4))
    assert -1.0 <= a.min() < -0.3 and 0.3 < a.max() <= 1.0
    assert 0.1 < a.std() < 0.4
    single = fractal_noise(x, y, seed=4, scale=0.5, octaves=1)
    assert np.abs(np.diff(single, axis=1)).max() < 0.2  # 1/60 of a wavelength per step: continuous


def test_fractal_noise_scale_sets_the_feature_size() -> None:
    x = np.linspace(0, 20, 4000)
    coarse = fractal_noise(x, 0.0, seed=1, scale=2.0, octaves=1)
    fine = fractal_noise(x, 0.0, seed=1, scale=0.2, octaves=1)
    crossings = [int(np.count_nonzero(np.diff(np.sign(v)))) for v in (coarse, fine)]
    assert crossings[1] > 5 * crossings[0]


def test_fractal_noise_bad_input() -> None:
    with pytest.raises(ValueError, match="NaN"):
        fractal_noise(np.array([0.0, np.nan]), 0.0, seed=0, scale=1.0)
    with pytest.raises(ValueError, match="scale"):
        fractal_noise(0.0, 0.0, seed=0, scale=0.0)
    with pytest.raises(ValueError, match="octaves"):
        fractal_noise(0.0, 0.0, seed=0, scale=1.0, octaves=0)


@settings(max_examples=30, deadline=None)
@given(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.integers(0, 2**40))
def test_fractal_noise_any_finite_point_is_in_range(x: float, y: float, seed: int) -> None:
    v = fractal_noise(x, y, seed=seed, scale=0.7, octaves=3)
    assert v.shape == () and -1.0 <= float(v) <= 1.0


def test_every_field_crop_layout_has_a_plant_model() -> None:
    from nodes.sim.field import SPECIES as FIELD_SPECIES
    from nodes.sim.field import Field, FieldConfig
    from nodes.sim.plants import SPECIES
    from nodes.sim.render import render_ortho

    assert set(FIELD_SPECIES) <= set(SPECIES)
    for crop in ("soybean", "wheat"):
        plants = Field(FieldConfig(seed=1, crop=crop, weed_density_per_m2=0.0)).plants_in(10, 12, 0, 2)
        _, _, labels, height = render_ortho(plants, (10, 12, 0, 2), 0.01, soil_seed=1)
        assert 0.02 < (labels == 1).mean() < 0.5 and (labels == 2).sum() == 0
        assert height.max() > 0
