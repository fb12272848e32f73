"""Map of accumulated LiDAR points (one point per voxel) from the localized scans."""

from __future__ import annotations

import gtsam
import numpy as np


class VoxelMap:
    """Points in the map frame, thinned to the first point that falls in each voxel."""

    def __init__(self, voxel_m: float) -> None:
        if not voxel_m > 0:
            raise ValueError(f"voxel size must be > 0, got {voxel_m!r}")
        self.voxel_m = voxel_m
        self._cells: dict[tuple[int, int, int], np.ndarray] = {}

    def __len__(self) -> int:
        return len(self._cells)

    def add(self, points_base: np.ndarray, pose: gtsam.Pose3) -> int:
        """Add a scan (base_link points) seen from ``pose``; returns the number of new voxels."""
        pts = np.asarray(points_base, float) @ pose.rotation().matrix().T + pose.translation()
        keys = np.floor(pts / self.voxel_m).astype(np.int64)
        _, first = np.unique(keys, axis=0, return_index=True)
        before = len(self._cells)
        for i in first:
            self._cells.setdefault(tuple(keys[i]), pts[i])
        return len(self._cells) - before

    def points(self) -> np.ndarray:
        """(N, 3) map points."""
        return np.array(list(self._cells.values())).reshape(-1, 3)
