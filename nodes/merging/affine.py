"""Affine transform with anisotropic scale between two map clouds (thesis eq. 4.4) and its error metrics."""

from __future__ import annotations

import numpy as np


def apply(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map (N, 3) points through a 4x4 affine ``matrix``."""
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def fit_affine(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted least-squares affine F with F(src) ~ dst; 4x4 (eq. 4.4).

    The planar part is a full 2D affine (rotation, anisotropic scale, shear, translation); the height
    follows z' = z + g . (x, y) + dz (terrain tilt and offset, no vertical scale).
    Exact on noiseless correspondences of that model; needs >= 3 non-collinear points.
    """
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"src and dst must both be (N, 3), got {src.shape} and {dst.shape}")
    if len(src) < 3:
        raise ValueError(f"an affine fit needs at least 3 correspondences, got {len(src)}")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    sw = np.sqrt(w)[:, None]
    design = np.column_stack([src[:, 0], src[:, 1], np.ones(len(src))]) * sw
    if np.linalg.matrix_rank(design, tol=1e-9 * max(1.0, np.abs(design).max())) < 3:
        raise ValueError("correspondences are collinear: the affine transform is not determined")
    rhs = np.column_stack([dst[:, 0], dst[:, 1], dst[:, 2] - src[:, 2]]) * sw
    coef, *_ = np.linalg.lstsq(design, rhs, rcond=None)  # (3, 3): rows x, y, 1
    matrix = np.eye(4)
    matrix[0, [0, 1, 3]] = coef[:, 0]
    matrix[1, [0, 1, 3]] = coef[:, 1]
    matrix[2, [0, 1, 3]] = coef[:, 2]
    matrix[2, 2] = 1.0
    return matrix


def planar(x: float, y: float, yaw: float, sx: float = 1.0, sy: float = 1.0) -> np.ndarray:
    """4x4 affine: scale (sx, sy) along the source axes, rotate by ``yaw``, translate by (x, y)."""
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = np.array([[c, -s], [s, c]]) @ np.diag([sx, sy])
    m[:2, 3] = (x, y)
    return m


def polar_2d(linear: np.ndarray) -> tuple[float, np.ndarray]:
    """Polar decomposition A = R(yaw) S of a 2x2 map: (yaw, principal scales of S)."""
    u, sv, vt = np.linalg.svd(linear)
    rot = u @ vt
    if np.linalg.det(rot) < 0:
        raise ValueError("the planar map mirrors: not a registration")
    return float(np.arctan2(rot[1, 0], rot[0, 0])), sv


def registration_errors(estimate: np.ndarray, truth: np.ndarray, centre: np.ndarray) -> dict[str, float]:
    """Errors of ``estimate`` against ``truth`` (both 4x4 UGV -> UAV), thesis eq. 4.5-4.6.

    E = truth^-1 . estimate maps the UGV cloud onto itself; translation error is |E(c) - c| at the
    UGV centroid ``c`` (x, y), rotation error the |yaw| of E's polar rotation, scale error the largest
    |principal scale - 1|.
    """
    err = np.linalg.inv(truth) @ estimate
    c = np.array([centre[0], centre[1], 0.0])
    moved = err[:3, :3] @ c + err[:3, 3]
    yaw, scales = polar_2d(err[:2, :2])
    return {"translation_m": float(np.hypot(*(moved - c)[:2])), "rotation_rad": abs(yaw),
            "scale": float(np.max(np.abs(scales - 1.0)))}
