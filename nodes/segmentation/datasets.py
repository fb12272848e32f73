"""Labelled image sets on disk: CWFID (real, R+NIR) and agrigraph's synthetic format.

A sample is an HxWxC uint8 image in a channel layout (see ``channels``) and an HxW uint8
label image (0 soil, 1 crop, 2 weed).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from nodes.segmentation.channels import check_layout, compose

CWFID_CROP_RGB = (0, 255, 0)
CWFID_WEED_RGB = (255, 0, 0)


@dataclass
class Sample:
    """One labelled image."""

    name: str
    image: np.ndarray   # H x W x C, bands of ``layout`` (uint8 as read; float32 once downscaled)
    labels: np.ndarray  # H x W uint8, 0 soil / 1 crop / 2 weed
    layout: str


def shared_data_dir() -> Path:
    """The shared data folder: $AGRIGRAPH_DATA, else ../shared/data next to the repository."""
    env = os.environ.get("AGRIGRAPH_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / ".." / "shared" / "data"


def _read(path: Path) -> np.ndarray:
    if not path.is_file():
        raise FileNotFoundError(f"missing file {path}")
    with Image.open(path) as img:
        return np.asarray(img)


def cwfid_ids(root: Path) -> list[str]:
    """Image ids (``002``, ...) of a CWFID folder (``images/NNN_image.png``)."""
    ids = sorted(p.name.split("_")[0] for p in (Path(root) / "images").glob("*_image.png"))
    if not ids:
        raise FileNotFoundError(f"{root} holds no CWFID images (expected images/NNN_image.png)")
    return ids


def cwfid_labels(annotation: np.ndarray) -> np.ndarray:
    """Class ids from a CWFID annotation image: green crop, red weed, anything else soil."""
    rgb = annotation[..., :3]
    labels = np.zeros(rgb.shape[:2], np.uint8)
    labels[np.all(rgb == CWFID_CROP_RGB, axis=-1)] = 1
    labels[np.all(rgb == CWFID_WEED_RGB, axis=-1)] = 2
    return labels


def cwfid_image(raw: np.ndarray, layout: str) -> np.ndarray:
    """CWFID false colour (ch0 = ch2 = red, ch1 = NIR) to ``layout``; only R+NIR layouts exist there."""
    if layout != "rnir":
        raise ValueError(f"CWFID images carry only R and NIR; layout {layout!r} cannot be built (use 'rnir')")
    if raw.ndim != 3 or raw.shape[2] < 2:
        raise ValueError(f"CWFID image must be H x W x 3, got {raw.shape}")
    return np.ascontiguousarray(raw[..., :2])


def load_cwfid(root: Path, layout: str = "rnir", ids: list[str] | None = None) -> list[Sample]:
    """CWFID samples (all ids of the folder, or ``ids``)."""
    root = Path(root)
    out = []
    for i in ids if ids is not None else cwfid_ids(root):
        image = cwfid_image(_read(root / "images" / f"{i}_image.png"), layout)
        labels = cwfid_labels(_read(root / "annotations" / f"{i}_annotation.png"))
        out.append(Sample(i, image, labels, layout))
    return out


def agrigraph_ids(root: Path) -> list[str]:
    """Sample names of a synthetic set written by ``agrigraph data synth`` (``*_labels.png``)."""
    ids = sorted(p.name[: -len("_labels.png")] for p in Path(root).rglob("*_labels.png"))
    if not ids:
        raise FileNotFoundError(f"{root} holds no agrigraph samples (expected NAME_labels.png files)")
    return ids


def load_agrigraph(root: Path, layout: str = "rnir", ids: list[str] | None = None) -> list[Sample]:
    """Samples of agrigraph's on-disk format (docs/sim-render.md): NAME_rgb.png, NAME_nir.png, NAME_labels.png."""
    root = Path(root)
    check_layout(layout)
    index = {p.name[: -len("_labels.png")]: p.parent for p in root.rglob("*_labels.png")}
    out = []
    for name in ids if ids is not None else agrigraph_ids(root):
        folder = index.get(name)
        if folder is None:
            raise FileNotFoundError(f"{root} has no sample {name!r}")
        rgb_path, nir_path = folder / f"{name}_rgb.png", folder / f"{name}_nir.png"
        rgb = _read(rgb_path) if rgb_path.exists() else None
        nir = _read(nir_path) if nir_path.exists() else None
        labels = _read(folder / f"{name}_labels.png")
        if labels.ndim != 2 or labels.max(initial=0) > 2:
            raise ValueError(f"{name}: labels must be one channel with values 0..2")
        out.append(Sample(name, compose(rgb, nir, layout), labels.astype(np.uint8), layout))
    return out


def load(root: Path, fmt: str, layout: str = "rnir", ids: list[str] | None = None) -> list[Sample]:
    """Samples of a folder in ``fmt`` (``cwfid`` or ``agrigraph``)."""
    if fmt == "cwfid":
        return load_cwfid(root, layout, ids)
    if fmt == "agrigraph":
        return load_agrigraph(root, layout, ids)
    raise ValueError(f"unknown data format {fmt!r}; expected 'cwfid' or 'agrigraph'")


def detect_format(root: Path) -> str:
    """``cwfid`` when ``root/images/*_image.png`` exist, else ``agrigraph``."""
    return "cwfid" if any((Path(root) / "images").glob("*_image.png")) else "agrigraph"


def folds(ids: list[str], k: int, seed: int) -> list[tuple[list[str], list[str]]]:
    """k-fold split of ``ids`` (shuffled with ``seed``): a list of (train ids, test ids)."""
    if not 2 <= k <= len(ids):
        raise ValueError(f"need 2 <= k <= {len(ids)} folds, got {k}")
    order = list(np.random.default_rng(seed).permutation(sorted(ids)))
    parts = [sorted(order[i::k]) for i in range(k)]
    return [(sorted(set(ids) - set(p)), p) for p in parts]

