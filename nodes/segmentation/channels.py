"""Input channel layouts: which image bands a model reads, and how to build them."""

from __future__ import annotations

import numpy as np

# Layout name -> band names, in the order the networks see them.
LAYOUTS: dict[str, tuple[str, ...]] = {
    "rnir": ("r", "nir"),
    "rgbnir": ("r", "g", "b", "nir"),
    "rgb": ("r", "g", "b"),
}


def check_layout(layout: str) -> tuple[str, ...]:
    """The band names of ``layout``; raises ValueError naming the known layouts."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown channel layout {layout!r}; known: {sorted(LAYOUTS)}")
    return LAYOUTS[layout]


def compose(rgb: np.ndarray | None, nir: np.ndarray | None, layout: str) -> np.ndarray:
    """Stack an RGB (HxWx3 uint8) and a NIR (HxW uint8) image into the HxWxC bands of ``layout``.

    Only the bands the layout needs must be given (``rnir`` needs R, which may come from an
    RGB image, and NIR). Raises ValueError on a missing band or mismatched sizes.
    """
    bands = check_layout(layout)
    planes = []
    for band in bands:
        if band == "nir":
            if nir is None:
                raise ValueError(f"layout {layout!r} needs a NIR image")
            planes.append(np.asarray(nir))
        else:
            if rgb is None:
                raise ValueError(f"layout {layout!r} needs an RGB image")
            planes.append(np.asarray(rgb)[..., "rgb".index(band)])
    shapes = {p.shape for p in planes}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise ValueError(f"bands of layout {layout!r} must be equal-sized 2-D planes, got {sorted(shapes)}")
    return np.stack(planes, axis=-1).astype(np.uint8, copy=False)

