"""Training-time augmentation: random scaled crops, flips, 90-degree rotations, brightness."""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F


def random_crop(image: np.ndarray, labels: np.ndarray, size: int, rng: np.random.Generator,
                scale: tuple[float, float] = (0.8, 1.25),
                around: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A ``size`` x ``size`` crop at a random zoom in ``scale`` (image bilinear, labels nearest);
    with ``around`` = (row, col) the crop window is a random one of those that contain that pixel."""
    zoom = float(rng.uniform(*scale))
    src = min(round(size / zoom), *image.shape[:2])
    if around is None:
        y = int(rng.integers(0, image.shape[0] - src + 1))
        x = int(rng.integers(0, image.shape[1] - src + 1))
    else:
        y, x = (int(rng.integers(max(0, c - src + 1), min(c, n - src) + 1))
                for c, n in zip(around, image.shape[:2], strict=True))
    img = torch.from_numpy(np.ascontiguousarray(image[y:y + src, x:x + src])).permute(2, 0, 1)[None].float()
    lab = torch.from_numpy(np.ascontiguousarray(labels[y:y + src, x:x + src]))[None, None].float()
    img = F.interpolate(img, size=(size, size), mode="bilinear", align_corners=False)[0]
    lab = F.interpolate(lab, size=(size, size), mode="nearest")[0, 0]
    return img.permute(1, 2, 0).numpy(), lab.numpy().astype(np.uint8)


def flip_rotate(image: np.ndarray, labels: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random horizontal flip and rotation by a multiple of 90 degrees, applied to both."""
    k = int(rng.integers(0, 4))
    image, labels = np.rot90(image, k), np.rot90(labels, k)
    if rng.random() < 0.5:
        image, labels = image[:, ::-1], labels[:, ::-1]
    return np.ascontiguousarray(image), np.ascontiguousarray(labels)


def brightness(image: np.ndarray, rng: np.random.Generator, spread: float = 0.2,
               band_spread: float = 0.05) -> np.ndarray:
    """Scale all bands by one random gain (``spread``) and each band by its own (``band_spread``):
    illumination and sensor-response changes."""
    gain = rng.uniform(1 - spread, 1 + spread) * rng.uniform(1 - band_spread, 1 + band_spread, image.shape[-1])
    return np.clip(image.astype(np.float32) * gain, 0, 255)


def augmented_crop(image: np.ndarray, labels: np.ndarray, size: int, rng: np.random.Generator,
                   band_spread: float = 0.05, around: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """All augmentations in sequence: float32 HxWxC in [0, 255] and uint8 labels (``around``: see
    ``random_crop``)."""
    img, lab = random_crop(image, labels, size, rng, around=around)
    img, lab = flip_rotate(img, lab, rng)
    return brightness(img, rng, band_spread=band_spread), lab
