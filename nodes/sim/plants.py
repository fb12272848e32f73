"""Plant instances of the field world (the geometry and look of each species live here too)."""

from __future__ import annotations

from dataclasses import dataclass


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
