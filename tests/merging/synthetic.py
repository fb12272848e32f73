"""Small synthetic crop fields and UAV/UGV cloud pairs with a known transform (test fixtures only)."""

from __future__ import annotations

import numpy as np

from nodes.merging.affine import apply


def field_colour_height(xy: np.ndarray, seed: int = 0, extent: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """RGB (0..255) and height of a crop field (rows along +x, 0.5 m apart, plants 0.25 m) at ``xy``."""
    rng = np.random.default_rng(seed)
    xs = np.arange(-extent, extent, 0.25)
    ys = np.arange(-extent, extent, 0.5)
    px, py = np.meshgrid(xs, ys)
    keep = rng.random(px.shape) > 0.15
    cx = (px + rng.normal(0, 0.03, px.shape))[keep]
    cy = (py + rng.normal(0, 0.03, px.shape))[keep]
    cr = rng.uniform(0.05, 0.12, cx.shape)
    nweeds = int(0.6 * (2 * extent) ** 2)
    cx = np.concatenate([cx, rng.uniform(-extent, extent, nweeds)])
    cy = np.concatenate([cy, rng.uniform(-extent, extent, nweeds)])
    cr = np.concatenate([cr, rng.uniform(0.02, 0.06, nweeds)])
    from scipy.spatial import cKDTree

    tree = cKDTree(np.column_stack([cx, cy]))
    dist, idx = tree.query(xy[:, :2])
    inside = np.clip(1.0 - (dist / cr[idx]) ** 2, 0.0, 1.0)
    soil = np.array([120.0, 90.0, 60.0]) * (1 + 0.15 * np.sin(3.1 * xy[:, :1]) * np.cos(2.3 * xy[:, 1:2]))
    plant = np.array([50.0, 150.0, 40.0])
    rgb = np.where(inside[:, None] > 0, plant, soil)
    height = 0.2 * np.sin(xy[:, 0] / 4.0) + 0.1 * np.cos(xy[:, 1] / 3.0) + 0.12 * inside * (cr[idx] / 0.12)
    return rgb, height


def cloud(rect: tuple[float, float, float, float], density: float, seed: int,
          field_seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Uniformly sampled coloured cloud over ``rect`` with ``density`` points per m²."""
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = rect
    n = int(density * (xmax - xmin) * (ymax - ymin))
    xy = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    rgb, z = field_colour_height(xy, field_seed)
    return np.column_stack([xy, z]), rgb


def pair(offset=(0.0, 0.0), yaw=0.0, scale=0.0, scale_dir=0.0, seed=1, ugv_half=1.5, uav_half=8.0,
         uav_density=2500.0, ugv_density=8000.0):
    """(uav_xyz, uav_rgb, ugv_xyz, ugv_rgb, truth): the UGV cloud is distorted by the inverse of ``truth``."""
    uav_xyz, uav_rgb = cloud((-uav_half, -uav_half, uav_half, uav_half), uav_density, seed + 100)
    ugv_true, ugv_rgb = cloud((-ugv_half, -ugv_half, ugv_half, ugv_half), ugv_density, seed + 200)
    c, s = np.cos(scale_dir), np.sin(scale_dir)
    d = np.array([[c, -s], [s, c]])
    distort = np.eye(4)
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    distort[:2, :2] = rot @ d @ np.diag([1 + scale, 1.0]) @ d.T
    distort[:2, 3] = offset
    truth = np.linalg.inv(distort)
    return uav_xyz, uav_rgb, apply(distort, ugv_true), ugv_rgb, truth
