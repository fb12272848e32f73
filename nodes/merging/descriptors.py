"""Dense per-cell descriptors: DAISY-like on the ExG channel, FPFH on the height channel (thesis 4.2.3)."""

from __future__ import annotations

import numpy as np
import open3d as o3d
from scipy import ndimage


def _unit(d: np.ndarray, eps: float = 1e-3) -> np.ndarray:
    """Rows scaled to unit L2 norm; rows with norm below ``eps`` are scaled by 1/eps (stay small)."""
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return d / np.maximum(n, eps)


def _shift(a: np.ndarray, di: int, dj: int) -> np.ndarray:
    """out[..., i, j] = a[..., i + di, j + dj], zero outside."""
    out = np.zeros_like(a)
    h, w = a.shape[-2:]
    si, ti = (slice(di, h), slice(0, h - di)) if di >= 0 else (slice(0, h + di), slice(-di, h))
    sj, tj = (slice(dj, w), slice(0, w - dj)) if dj >= 0 else (slice(0, w + dj), slice(-dj, w))
    out[..., ti, tj] = a[..., si, sj]
    return out


def daisy(image: np.ndarray, radius: float = 4.0, rings: int = 2, per_ring: int = 8,
          orientations: int = 8) -> np.ndarray:
    """DAISY-like descriptor per cell of ``image`` (H, W) -> (H, W, orientations * (1 + rings * per_ring)).

    Rectified directional derivatives max(0, d image / d o) for each orientation o, smoothed by a
    Gaussian growing with the ring radius, sampled at the centre and on ``rings`` concentric rings
    of ``per_ring`` points; every histogram and the whole vector are L2 normalized (Tola et al.).
    Invariant to an affine change of ``image`` intensity with positive gain (up to the noise floor).
    """
    image = np.asarray(image, dtype=np.float32)
    gy, gx = np.gradient(ndimage.gaussian_filter(image, 1.0))
    scale = max(float(np.percentile(np.hypot(gx, gy), 99)), 1e-9)
    theta = 2 * np.pi * np.arange(orientations) / orientations
    directional = np.cos(theta)[:, None, None] * gx + np.sin(theta)[:, None, None] * gy
    maps = (np.maximum(0.0, directional) / scale).astype(np.float32)
    parts = [_unit(np.moveaxis(ndimage.gaussian_filter(maps, (0, radius / (2 * rings), radius / (2 * rings))), 0, -1))]
    for r in range(1, rings + 1):
        rad = radius * r / rings
        sm = ndimage.gaussian_filter(maps, (0, rad / 2, rad / 2))
        for k in range(per_ring):
            phi = 2 * np.pi * k / per_ring
            di, dj = round(rad * np.sin(phi)), round(rad * np.cos(phi))
            parts.append(_unit(np.moveaxis(_shift(sm, di, dj), 0, -1)))
    return _unit(np.concatenate(parts, axis=-1)).astype(np.float32)


def fpfh_height(height: np.ndarray, valid: np.ndarray, cell: float, radius_cells: float = 3.0) -> np.ndarray:
    """FPFH (open3d) of the height surface: cell centres lifted by ``height`` -> (H, W, 33), zero if invalid.

    Invariant to translation and rotation of the surface; normals point up (+z).
    """
    h, w = height.shape
    ii, jj = np.nonzero(valid)
    out = np.zeros((h, w, 33), dtype=np.float32)
    if len(ii) < 8:
        return out
    pts = np.column_stack([jj * cell, ii * cell, height[ii, jj]]).astype(np.float32)
    pcd = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts))
    pcd.estimate_normals(max_nn=24, radius=2.5 * cell)
    pcd.orient_normals_to_align_with_direction(o3d.core.Tensor([0.0, 0.0, 1.0], o3d.core.float32))
    feat = o3d.t.pipelines.registration.compute_fpfh_feature(pcd, max_nn=32, radius=radius_cells * cell)
    out[ii, jj] = _unit(feat.numpy())
    return out
