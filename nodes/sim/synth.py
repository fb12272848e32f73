"""Synthetic labelled crop/weed datasets (thesis 2.3): random field scenes rendered by ``render``.

Each sample is its own scene, drawn from a seeded generator keyed by (dataset seed, index),
so any sample can be regenerated alone and the same seed always gives the same bytes.
On-disk format (docs/sim-render.md): ``DIR/NNNNN_rgb.png`` (RGB), ``DIR/NNNNN_nir.png``
(8-bit NIR), ``DIR/NNNNN_labels.png`` (8-bit class ids 0 soil, 1 crop, 2 weed),
``DIR/NNNNN_rnir.png`` (CWFID-style false colour R, NIR, R; with ``--channels rnir``) and
``DIR/index.json``.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from scipy import ndimage

from nodes.sim.plants import PlantInstance, species_look
from nodes.sim.render import CameraIntrinsics, Light, RenderedImage, render_camera
from nodes.sim.soil import SoilLook

CHANNELS = ("rgbnir", "rnir", "rgb")
# weed species and their shares per crop (CWFID's carrot field is rich in chamomile-like
# finely divided weeds and small broad-leaved seedlings)
WEED_MIX: dict[str, dict[str, float]] = {
    "carrot": {"sugar_beet": 0.35, "matricaria": 0.3, "capsella": 0.2, "grass": 0.1, "galium": 0.05},
    "sugar_beet": {"capsella": 0.35, "matricaria": 0.25, "galium": 0.2, "grass": 0.2},
}


@dataclass(frozen=True)
class SynthConfig:
    """What a synthetic dataset looks like (defaults: CWFID-like carrot images from the BoniRob)."""

    crop: str = "carrot"
    channels: str = "rgbnir"
    width: int = 1296
    height: int = 966
    camera_height_m: tuple[float, float] = (0.42, 0.5)  # range of the camera height above the soil
    plant_spacing_m: tuple[float, float] = (0.04, 0.08)  # in-row spacing of the crop
    missing: float = 0.25  # probability that a crop position is empty
    crop_growth: tuple[float, float] = (0.15, 0.55)
    weeds_per_m2: tuple[float, float] = (25.0, 120.0)
    weed_growth: tuple[float, float] = (0.2, 0.7)

    def __post_init__(self) -> None:
        if self.crop not in WEED_MIX:
            raise ValueError(f"unknown crop {self.crop!r}; choose from {sorted(WEED_MIX)}")
        if self.channels not in CHANNELS:
            raise ValueError(f"unknown channels {self.channels!r}; choose from {CHANNELS}")
        if self.width < 16 or self.height < 16:
            raise ValueError(f"image size must be at least 16x16, got {self.width}x{self.height}")
        if not 0.0 <= self.missing < 1.0:
            raise ValueError(f"missing must be in [0, 1), got {self.missing}")

    def intrinsics(self) -> CameraIntrinsics:
        """The JAI AD-130 intrinsics scaled to the requested size (same field of view)."""
        base = CameraIntrinsics()
        sx, sy = self.width / base.width, self.height / base.height
        return CameraIntrinsics(self.width, self.height, base.fx * sx, base.fy * sy, base.cx * sx, base.cy * sy)


@dataclass(frozen=True)
class Scene:
    """One random scene: plants, camera pose and the looks of light and soil."""

    plants: list[PlantInstance]
    pose: tuple[float, float, float, float]
    light: Light
    soil: SoilLook
    soil_seed: int


def sample_scene(config: SynthConfig, seed: int, index: int) -> Scene:
    """The scene of sample ``index`` of the dataset ``seed``: a crop row along the image's vertical axis.

    The camera looks down at height ``camera_height_m`` with the row (map +x) running down the
    image (yaw ≈ 90°), the row offset sideways at random; crop plants every ``plant_spacing_m``
    with jitter and missing plants; weeds uniformly plus in clusters.
    """
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, int(index)])
    h = rng.uniform(*config.camera_height_m)
    k = config.intrinsics()
    half_x = 0.5 * k.height * h / k.fy + 0.05  # image rows run along map x
    half_y = 0.5 * k.width * h / k.fx + 0.05
    cx, cy = rng.uniform(-100.0, 100.0, 2)
    row_y = cy + rng.uniform(-0.3, 0.3) * (half_y - 0.05)
    plants: list[PlantInstance] = []
    spacing = rng.uniform(*config.plant_spacing_m)
    growth = rng.uniform(*config.crop_growth)
    xs = np.arange(cx - half_x + rng.uniform(0.0, spacing), cx + half_x, spacing)
    for x in xs:
        if rng.random() < config.missing:
            continue
        plants.append(PlantInstance(
            config.crop, float(x + rng.normal(0.0, spacing * 0.15)), float(row_y + rng.normal(0.0, 0.008)),
            float(np.clip(growth + rng.normal(0.0, 0.08), 0.0, 1.0)), float(rng.uniform(0, 2 * np.pi)),
            int(rng.integers(2**31)), species_look(config.crop).is_crop))
    mix = WEED_MIX[config.crop]
    names = list(mix)
    area = 4.0 * half_x * half_y
    n_weeds = rng.poisson(rng.uniform(*config.weeds_per_m2) * area)
    centres = rng.uniform([cx - half_x, cy - half_y], [cx + half_x, cy + half_y], (max(1, n_weeds // 4), 2))
    for _ in range(n_weeds):
        if rng.random() < 0.5:  # clustered around a patch centre
            x, y = centres[rng.integers(len(centres))] + rng.normal(0.0, 0.03, 2)
        else:
            x, y = rng.uniform(cx - half_x, cx + half_x), rng.uniform(cy - half_y, cy + half_y)
        species = names[rng.choice(len(names), p=np.array(list(mix.values())) / sum(mix.values()))]
        growth = rng.uniform(*config.weed_growth) * (0.15 if species == "sugar_beet" else 1.0)  # CWFID-sized seedlings
        plants.append(PlantInstance(species, float(x), float(y), float(growth),
                                    float(rng.uniform(0, 2 * np.pi)), int(rng.integers(2**31)), False))
    light = Light(sun_azimuth=float(rng.uniform(0, 2 * np.pi)), sun_elevation=float(rng.uniform(0.6, 1.4)),
                  intensity=float(rng.uniform(0.85, 1.15)), shadow_strength=float(rng.uniform(0.1, 0.45)))
    soil = replace(SoilLook(), moisture=float(rng.uniform(0.1, 0.7)),
                   clod_relief=float(rng.uniform(1.0, 2.2)), stone_fraction=float(rng.uniform(0.0, 0.015)))
    pose = (float(cx), float(cy), float(h), float(np.pi / 2 + rng.normal(0.0, 0.08)))
    return Scene(plants, pose, light, soil, int(rng.integers(2**31)))


def render_sample(config: SynthConfig, seed: int, index: int) -> RenderedImage:
    """Render sample ``index`` of dataset ``seed`` (deterministic)."""
    scene = sample_scene(config, seed, index)
    return render_camera(scene.plants, scene.pose, config.intrinsics(), soil_seed=scene.soil_seed,
                         light=scene.light, soil=scene.soil, noise_seed=scene.soil_seed + 1)


def false_colour(red: np.ndarray, nir: np.ndarray) -> np.ndarray:
    """CWFID-style false colour: ch0 = ch2 = red, ch1 = NIR."""
    return np.stack([red, nir, red], axis=-1)


def encode_png(array: np.ndarray) -> bytes:
    """8-bit grey (HxW) or RGB (HxWx3) PNG with the 'Up' row filter and fast zlib level 1.

    Twice as fast as Pillow's encoder on noisy camera images (measured in docs/sim-render.md);
    any PNG reader (Pillow, libpng) decodes it.
    """
    if array.dtype != np.uint8 or array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] != 3):
        raise ValueError(f"encode_png: need HxW or HxWx3 uint8, got {array.dtype} {array.shape}")
    h, w = array.shape[:2]
    rows = np.ascontiguousarray(array).reshape(h, -1)
    filtered = np.empty((h, rows.shape[1] + 1), np.uint8)
    filtered[:, 0] = 2  # filter type Up: each byte minus the byte above it (mod 256)
    filtered[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=filtered[1:, 1:])

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    header = struct.pack(">IIBBBBB", w, h, 8, 0 if array.ndim == 2 else 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(filtered.tobytes(), 1))
            + chunk(b"IEND", b""))


def sample_files(config: SynthConfig, seed: int, index: int) -> dict[str, bytes]:
    """PNG bytes of sample ``index``: file name -> content, per ``config.channels``."""
    img = render_sample(config, seed, index)
    name = f"{index:05d}"
    files = {f"{name}_labels.png": encode_png(img.labels), f"{name}_rgb.png": encode_png(img.rgb)}
    if config.channels in ("rgbnir", "rnir"):
        files[f"{name}_nir.png"] = encode_png(img.nir)
    if config.channels == "rnir":
        files[f"{name}_rnir.png"] = encode_png(false_colour(img.rgb[..., 0], img.nir))
    return files


def write_index(out: Path, config: SynthConfig, seed: int, n: int) -> None:
    """``DIR/index.json``: the generator config, seed and the sample names."""
    index = {"format": "agrigraph-synth/1", "seed": seed, "config": asdict(config),
             "classes": {"0": "soil", "1": "crop", "2": "weed"},
             "samples": [f"{i:05d}" for i in range(n)]}
    (out / "index.json").write_text(json.dumps(index, indent=2, sort_keys=True) + "\n")


CLASS_MASKS = {"soil": (0,), "crop": (1,), "weed": (2,), "vegetation": (1, 2)}


class ImageStatistics:
    """Pixel statistics pooled over many images, per class: R, NIR and NDVI mean/std/median,
    class share, and the pixel areas of connected plant components (the scale of plants)."""

    def __init__(self) -> None:
        self.images = 0
        self.pixels = 0
        self.sums = {k: np.zeros(7) for k in CLASS_MASKS}  # n, r, r², nir, nir², ndvi, ndvi²
        self.ndvi_hist = {k: np.zeros(200) for k in CLASS_MASKS}
        self.areas: dict[str, list[int]] = {"crop": [], "weed": []}

    def add(self, red: np.ndarray, nir: np.ndarray, labels: np.ndarray) -> None:
        """Pool one image (red and NIR uint8 planes, class-id labels)."""
        if red.shape != nir.shape or red.shape != labels.shape:
            raise ValueError(f"red {red.shape}, nir {nir.shape}, labels {labels.shape} must be the same size")
        r = red.astype(np.float64)
        n = nir.astype(np.float64)
        ndvi = (n - r) / np.maximum(n + r, 1.0)
        self.images += 1
        self.pixels += labels.size
        for name, classes in CLASS_MASKS.items():
            m = np.isin(labels, classes)
            rv, nv, dv = r[m], n[m], ndvi[m]
            self.sums[name] += [m.sum(), rv.sum(), (rv**2).sum(), nv.sum(), (nv**2).sum(), dv.sum(), (dv**2).sum()]
            self.ndvi_hist[name] += np.histogram(dv, bins=200, range=(-1.0, 1.0))[0]
        for name, value in (("crop", 1), ("weed", 2)):
            comp, count = ndimage.label(labels == value, structure=np.ones((3, 3)))  # 8-connected
            if count:
                sizes = np.bincount(comp.ravel())[1:]
                self.areas[name] += [int(v) for v in sizes[sizes >= 50]]

    def summary(self) -> dict:
        """JSON-ready table: per class share, r/nir/ndvi mean and std, ndvi median; component areas."""
        out: dict = {"images": self.images}
        for name, s in self.sums.items():
            cnt = s[0]
            if cnt == 0:
                continue
            mean = s[1::2] / cnt
            std = np.sqrt(np.maximum(s[2::2] / cnt - mean**2, 0.0))
            cdf = np.cumsum(self.ndvi_hist[name]) / max(self.ndvi_hist[name].sum(), 1.0)
            out[name] = {"share": round(cnt / self.pixels, 4), "r_mean": round(mean[0], 1), "r_std": round(std[0], 1),
                         "nir_mean": round(mean[1], 1), "nir_std": round(std[1], 1),
                         "ndvi_mean": round(mean[2], 3), "ndvi_std": round(std[2], 3),
                         "ndvi_median": round(-1.0 + 0.01 * (int(np.searchsorted(cdf, 0.5)) + 0.5), 3)}
        for name, sizes in self.areas.items():
            if sizes:
                p = np.percentile(sizes, [10, 50, 90])
                out[f"{name}_component_px"] = {"count": len(sizes), "p10": int(p[0]), "p50": int(p[1]),
                                               "p90": int(p[2])}
        return out
