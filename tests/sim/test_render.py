"""Camera and ortho renderers: rasterizer, geometry, labels, NDVI, determinism, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nodes.sim.plants import SPECIES, PlantInstance
from nodes.sim.render import (
    CameraIntrinsics,
    CameraResponse,
    Light,
    rasterize_parts,
    render_camera,
    render_ortho,
)
from nodes.sim.soil import SoilLook, clod_shading, soil_reflectance, upsample

# a 324x242 camera with the JAI field of view: fast to render in tests
SMALL = CameraIntrinsics(324, 242, 2150.03686 / 4, 2150.03686 / 4, 649.2291 / 4, 480.680634 / 4)
CLEAN = CameraResponse(noise_std=0.0, vignetting=0.0, blur=False)
NO_SHADOW = Light(shadow_strength=0.0)


def _scene() -> list[PlantInstance]:
    return [
        PlantInstance("carrot", 0.0, 0.0, 0.5, 0.3, 1, True),
        PlantInstance("sugar_beet", 0.06, 0.05, 0.15, 1.0, 2, False),
        PlantInstance("capsella", -0.07, -0.04, 0.5, 2.0, 3, False),
        PlantInstance("grass", 0.05, -0.06, 0.4, 0.5, 4, False),
    ]


def _ndvi(red: np.ndarray, nir: np.ndarray) -> np.ndarray:
    r, n = red.astype(float), nir.astype(float)
    return (n - r) / np.maximum(n + r, 1.0)


# --- rasterizer ------------------------------------------------------------------------------


def test_square_fills_exactly_the_pixel_centres_inside() -> None:
    square = np.array([[2.5, 1.5], [6.5, 1.5], [6.5, 4.5], [2.5, 4.5]])
    top = rasterize_parts(square, np.array([4]), (8, 10))
    expected = np.zeros((8, 10), bool)
    expected[2:5, 3:7] = True  # rows 2..4 (v in 1.5..4.5), cols 3..6 (u in 2.5..6.5)
    assert np.array_equal(top >= 0, expected)
    # orientation does not matter
    assert np.array_equal(rasterize_parts(square[::-1], np.array([4]), (8, 10)) >= 0, expected)


def test_later_polygons_cover_earlier_ones_and_overlaps_do_not_cancel() -> None:
    a = np.array([[0.5, 0.5], [5.5, 0.5], [5.5, 5.5], [0.5, 5.5]])
    b = a[::-1] + 2.0  # opposite orientation, overlapping a
    top = rasterize_parts(np.concatenate([a, b]), np.array([4, 4]), (10, 10))
    assert top[1, 1] == 0 and top[4, 4] == 1 and top[7, 7] == 1 and top[9, 0] == -1
    assert np.count_nonzero(top >= 0) == 25 + 25 - 9


def test_polygons_outside_or_across_the_border_are_clipped() -> None:
    tri = np.array([[-20.0, -20.0], [5.2, -3.0], [-3.0, 5.2]])
    far = np.array([[50.0, 50.0], [60.0, 50.0], [55.0, 60.0]])
    top = rasterize_parts(np.concatenate([tri, far]), np.array([3, 3]), (6, 6))
    assert top[0, 0] == 0 and top[5, 5] == -1 and not np.any(top == 1)


def test_thin_sliver_and_degenerate_polygons_are_safe() -> None:
    flat = np.array([[1.0, 2.0], [5.0, 2.0], [3.0, 2.0]])  # zero area
    top = rasterize_parts(flat, np.array([3]), (5, 7))
    assert np.all(top == -1)


# --- soil ------------------------------------------------------------------------------------


def test_soil_is_world_fixed_and_moisture_darkens_it() -> None:
    x, y = np.meshgrid(np.linspace(0, 0.4, 60), np.linspace(0, 0.3, 40))
    a = soil_reflectance(x, y, seed=2, look=SoilLook())
    assert a.shape == (40, 60, 4)
    assert np.array_equal(a[10:20, 10:20], soil_reflectance(x, y, seed=2, look=SoilLook())[10:20, 10:20])
    dry = soil_reflectance(x, y, seed=2, look=SoilLook(moisture=0.0, stone_fraction=0.0))
    wet = soil_reflectance(x, y, seed=2, look=SoilLook(moisture=1.0, stone_fraction=0.0))
    assert np.all(wet <= dry + 1e-12) and wet[..., 0].mean() < 0.7 * dry[..., 0].mean()
    # water darkens the visible more than the NIR
    assert wet[..., 3].mean() / dry[..., 3].mean() > wet[..., 0].mean() / dry[..., 0].mean()
    shade = clod_shading(x, y, seed=2, look=SoilLook(), sun_azimuth=0.3, sun_elevation=0.8)
    assert shade.shape == (40, 60) and shade.min() >= 0.0 and 0.4 < shade.mean() < 1.2
    with pytest.raises(ValueError, match="moisture"):
        SoilLook(moisture=1.5)


def test_upsample_is_bilinear_and_checks_coverage() -> None:
    coarse = np.array([[0.0, 4.0], [8.0, 12.0]], np.float32)
    up = upsample(coarse, (5, 5), 4)
    assert up[0, 2] == pytest.approx(2.0) and up[2, 0] == pytest.approx(4.0) and up[4, 4] == pytest.approx(12.0)
    with pytest.raises(ValueError, match="does not cover"):
        upsample(coarse, (9, 5), 4)


# --- camera ----------------------------------------------------------------------------------


def test_camera_geometry_stem_projects_to_the_expected_pixel() -> None:
    k = CameraIntrinsics()
    pose = (1.0, 2.0, 0.5, 0.3)
    stem = (1.04, 1.97)
    plant = PlantInstance("sugar_beet", *stem, 0.3, 0.0, 5, True)
    img = render_camera([plant], pose, k, response=CLEAN)
    d = np.array(stem) - np.array(pose[:2])
    ex = np.array([np.cos(0.3), np.sin(0.3)])
    ey = np.array([np.sin(0.3), -np.cos(0.3)])
    u = k.fx * (d @ ex) / 0.5 + k.cx
    v = k.fy * (d @ ey) / 0.5 + k.cy
    assert img.labels[round(v), round(u)] == 1  # the stem is inside the drawn plant
    rows, cols = np.nonzero(img.labels)
    # the plant's extent is around the stem: size of a 0.3-growth beet at 0.5 m is < 400 px
    assert abs(np.median(cols) - u) < 120 and abs(np.median(rows) - v) < 120
    assert img.labels[0:50, 0:50].max() == 0


def test_yaw_zero_is_x_right_y_up_and_yaw_90_is_x_down() -> None:
    plant = [PlantInstance("capsella", 0.05, 0.0, 0.3, 0.0, 2, False)]
    east = render_camera(plant, (0.0, 0.0, 0.4, 0.0), SMALL, response=CLEAN)
    rows, cols = np.nonzero(east.labels)
    assert cols.mean() > SMALL.cx + 40 and abs(rows.mean() - SMALL.cy) < 20
    south = render_camera(plant, (0.0, 0.0, 0.4, np.pi / 2), SMALL, response=CLEAN)
    rows, cols = np.nonzero(south.labels)
    assert rows.mean() > SMALL.cy + 40 and abs(cols.mean() - SMALL.cx) < 20
    north = render_camera([PlantInstance("capsella", 0.0, 0.05, 0.3, 0.0, 2, False)], (0.0, 0.0, 0.4, 0.0),
                          SMALL, response=CLEAN)
    assert np.nonzero(north.labels)[0].mean() < SMALL.cy - 40


def test_higher_camera_sees_smaller_plants() -> None:
    plant = [PlantInstance("sugar_beet", 0.0, 0.0, 0.3, 0.0, 2, True)]
    low = render_camera(plant, (0.0, 0.0, 0.4, 0.0), SMALL, response=CLEAN)
    high = render_camera(plant, (0.0, 0.0, 0.8, 0.0), SMALL, response=CLEAN)
    ratio = np.count_nonzero(low.labels) / np.count_nonzero(high.labels)
    assert 3.0 < ratio < 5.5  # ~ (0.8 / 0.4)^2, a little more: leaves stand above the soil


def test_labels_are_exactly_the_drawn_vegetation_pixels() -> None:
    pose = (0.0, 0.0, 0.45, 0.2)
    with_plants = render_camera(_scene(), pose, SMALL, soil_seed=3, light=NO_SHADOW, response=CLEAN)
    bare = render_camera([], pose, SMALL, soil_seed=3, light=NO_SHADOW, response=CLEAN)
    changed = np.any(with_plants.rgb != bare.rgb, axis=2) | (with_plants.nir != bare.nir)
    assert np.array_equal(changed, with_plants.labels > 0)
    assert set(np.unique(with_plants.labels)) == {0, 1, 2}
    assert np.all(bare.labels == 0)
    assert np.all(with_plants.canopy_height[with_plants.labels > 0] >= 0.0)
    assert np.all(with_plants.canopy_height[with_plants.labels == 0] == 0.0)


def test_vegetation_has_high_ndvi_and_soil_low() -> None:
    img = render_camera(_scene(), (0.0, 0.0, 0.45, 0.2), SMALL, soil_seed=1)
    ndvi = _ndvi(img.rgb[..., 0], img.nir)
    veg, soil = img.labels > 0, img.labels == 0
    assert np.median(ndvi[veg]) > 0.35
    assert abs(np.median(ndvi[soil])) < 0.12
    assert img.nir[veg].mean() > 1.5 * img.nir[soil].mean()
    assert img.rgb[..., 0][veg].mean() < img.rgb[..., 0][soil].mean()
    assert img.rgb[..., 1][veg].mean() > img.rgb[..., 0][veg].mean()  # leaves are green in RGB
    r, g, b = (img.rgb[..., c][soil].mean() for c in range(3))
    assert r > g > b  # brownish soil


def test_same_inputs_same_bytes_other_seeds_other_bytes() -> None:
    args = (_scene(), (0.1, -0.2, 0.45, 0.7), SMALL)
    a = render_camera(*args, soil_seed=5, noise_seed=9)
    b = render_camera(*args, soil_seed=5, noise_seed=9)
    assert a.rgb.tobytes() == b.rgb.tobytes() and a.nir.tobytes() == b.nir.tobytes()
    assert a.labels.tobytes() == b.labels.tobytes()
    other_noise = render_camera(*args, soil_seed=5, noise_seed=10)
    other_soil = render_camera(*args, soil_seed=6, noise_seed=9)
    assert a.rgb.tobytes() != other_noise.rgb.tobytes()
    assert a.labels.tobytes() == other_noise.labels.tobytes()
    assert np.mean(a.nir[a.labels == 0] != other_soil.nir[a.labels == 0]) > 0.5


def test_full_size_default_frame() -> None:
    img = render_camera(_scene(), (0.0, 0.0, 0.45, 0.0))
    assert img.rgb.shape == (966, 1296, 3) and img.rgb.dtype == np.uint8
    assert img.nir.shape == (966, 1296) and img.labels.shape == (966, 1296)
    # vignetting: the corners of bare soil are darker than the centre
    bare = render_camera([], (0.0, 0.0, 0.45, 0.0), soil_seed=2)
    assert bare.nir[:100, :100].mean() < bare.nir[433:533, 598:698].mean()


@pytest.mark.parametrize("pose", [
    (0.0, float("nan"), 0.5, 0.0), (0.0, 0.0, float("inf"), 0.0), (0.0, 0.0, 0.5), (0.0, 0.0, -0.1, 0.0),
    ("a", 0.0, 0.5, 0.0), (None, 0.0, 0.5, 0.0),
])
def test_bad_poses_raise(pose: tuple) -> None:
    with pytest.raises(ValueError, match="render_camera"):
        render_camera(_scene(), pose, SMALL)


def test_wrong_plant_types_raise() -> None:
    with pytest.raises(TypeError, match="PlantInstance"):
        render_camera([("carrot", 0.0, 0.0)], (0.0, 0.0, 0.5, 0.0), SMALL)  # type: ignore[list-item]
    with pytest.raises(ValueError, match="growth"):
        render_camera([PlantInstance("carrot", 0.0, 0.0, 2.0, 0.0, 1, True)], (0.0, 0.0, 0.5, 0.0), SMALL)
    with pytest.raises(ValueError, match="non-finite"):  # far outside the view: still an error, not a skip
        render_camera([PlantInstance("carrot", float("nan"), 50.0, 0.5, 0.0, 1, True)], (0.0, 0.0, 0.5, 0.0), SMALL)


def test_camera_below_ground_and_bad_intrinsics_raise() -> None:
    with pytest.raises(ValueError, match="above the ground"):
        render_camera([], (0.0, 0.0, 0.5, 0.0), SMALL, ground_z=0.6)
    for bad in ({"width": 0}, {"height": 1}, {"fx": 0.0}, {"cy": float("nan")}):
        with pytest.raises(ValueError, match="CameraIntrinsics"):
            CameraIntrinsics(**bad)


# --- ortho -----------------------------------------------------------------------------------


def test_ortho_rows_run_along_minus_y_and_heights_are_metres() -> None:
    plants = [PlantInstance("sugar_beet", 0.03, 0.08, 0.3, 0.0, 1, True),
              PlantInstance("capsella", 0.08, 0.02, 0.3, 0.0, 2, False)]
    rgb, nir, labels, height = render_ortho(plants, (0.0, 0.1, 0.0, 0.1), 0.001, soil_seed=1)
    assert rgb.shape == (100, 100, 3) and nir.shape == labels.shape == height.shape == (100, 100)
    assert labels[100 - 80 - 1, 30] == 1  # y = 0.08 -> row 19 (row 0 is the +y edge), x = 0.03 -> col 30
    assert 2 in labels[100 - 20 - 4:100 - 20 + 3, 77:84]  # capsella petioles are thin at the stem
    assert height[labels > 0].max() > 0.005 and height[labels > 0].max() < 0.1
    assert np.all(height[labels == 0] == 0.0)
    again = render_ortho(plants, (0.0, 0.1, 0.0, 0.1), 0.001, soil_seed=1)
    assert again[0].tobytes() == rgb.tobytes()


@pytest.mark.parametrize("rect,res", [
    ((0.0, 0.0, 0.0, 1.0), 0.01), ((0.0, 1.0, 0.0, 1.0), 0.0), ((0.0, 1.0, float("nan"), 1.0), 0.01),
    ((1.0, 0.0, 0.0, 1.0), 0.01), ((0.0, 1.0, 0.0, 1.0), 1e-6),
])
def test_ortho_bad_input_raises(rect: tuple, res: float) -> None:
    with pytest.raises(ValueError, match="render_ortho"):
        render_ortho([], rect, res)


TINY = CameraIntrinsics(96, 72, 2150.03686 / 13.5, 2150.03686 / 13.5, 48.0, 36.0)


@settings(max_examples=15, deadline=None)
@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(0.05, 3.0), st.floats(-10, 10),
       st.sampled_from(sorted(SPECIES)), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_any_valid_pose_and_plant_renders_consistent_labels(x: float, y: float, z: float, yaw: float,
                                                            species: str, growth: float, seed: int) -> None:
    plant = PlantInstance(species, 0.0, 0.0, growth, 0.3, seed, SPECIES[species].is_crop)
    img = render_camera([plant], (x, y, z, yaw), TINY, response=CLEAN)
    assert img.rgb.shape == (72, 96, 3) and img.labels.shape == (72, 96)
    assert set(np.unique(img.labels)) <= {0, 1 if plant.is_crop else 2}
    assert np.all(img.canopy_height[img.labels == 0] == 0.0)
