"""Coherent point drift, affine variant (Myronenko & Song 2010), vectorized; the refinement of thesis 4.2.3."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from nodes.merging.affine import apply, fit_affine


@dataclass
class CpdResult:
    matrix: np.ndarray  # 4x4, moving -> fixed
    sigma2: float
    iterations: int


def cpd_affine(fixed: np.ndarray, moving: np.ndarray, init: np.ndarray | None = None, w: float = 0.2,
               max_iter: int = 40, tol: float = 1e-4, sigma2: float | None = None,
               fit: Callable[..., np.ndarray] = fit_affine) -> CpdResult:
    """Register ``moving`` (M, 3) onto ``fixed`` (N, 3) by EM on a Gaussian mixture.

    E-step: posteriors P[m, n] of moving point m explaining fixed point n, with a uniform outlier
    component of weight ``w``. M-step: the transform minimizing sum P[m, n] |x_n - T(y_m)|^2, which is
    the weighted affine fit of y_m to the virtual targets sum_n P[m, n] x_n / P1[m] with weights P1[m];
    ``fit`` gives the transform family (the 2.5D affine of eq. 4.4 by default).
    """
    fixed = np.asarray(fixed, dtype=np.float64)
    moving = np.asarray(moving, dtype=np.float64)
    if len(fixed) < 3 or len(moving) < 3:
        raise ValueError(f"CPD needs at least 3 points per cloud, got {len(fixed)} fixed, {len(moving)} moving")
    matrix = np.eye(4) if init is None else np.asarray(init, dtype=np.float64).copy()
    # work about the fixed centroid: float32 distances of map coordinates (tens of metres) lose mm
    shift = np.eye(4)
    shift[:3, 3] = fixed.mean(axis=0)
    fixed, moving = fixed - shift[:3, 3], moving - shift[:3, 3]
    matrix = np.linalg.inv(shift) @ matrix @ shift
    x = torch.from_numpy(fixed).float()
    n, m, d = len(fixed), len(moving), 3
    ty = torch.from_numpy(apply(matrix, moving)).float()
    if sigma2 is None:
        sigma2 = float(torch.cdist(x, ty).pow(2).mean()) / d
    iterations = 0
    while iterations < max_iter:
        iterations += 1
        d2 = torch.cdist(ty, x).pow_(2)  # (M, N)
        const = (2 * np.pi * sigma2) ** (d / 2) * w / (1 - w) * m / n
        p = torch.exp((-d2 / (2 * sigma2)).clamp_(min=-80.0))  # clamped: denormals are very slow
        p /= p.sum(dim=0, keepdim=True) + const
        p1 = p.sum(dim=1)
        np_ = float(p1.sum())
        keep = p1 > 1e-9
        if int(keep.sum()) < 3:
            raise ValueError(f"CPD: {int(keep.sum())} moving points have any fixed point within reach "
                             f"(sigma {np.sqrt(sigma2):.3f} m): the clouds do not overlap from this start")
        px = p @ x  # (M, 3)
        virtual = px[keep] / p1[keep, None]
        matrix = fit(moving[keep.numpy()], virtual.double().numpy(), p1[keep].double().numpy())
        ty = torch.from_numpy(apply(matrix, moving)).float()
        # sum P |x - T(y)|^2 = sum_n P^T1_n |x_n|^2 - 2 sum_m T(y_m).(P x)_m + sum_m P1_m |T(y_m)|^2
        pt1, px, tyd, xd = p.sum(dim=0).double(), px.double(), ty.double(), x.double()
        total = (pt1 * (xd * xd).sum(1)).sum() - 2 * (tyd * px).sum() + (p1.double() * (tyd * tyd).sum(1)).sum()
        new_sigma2 = max(float(total) / (np_ * d), 1e-8)
        if abs(sigma2 - new_sigma2) < tol * sigma2:
            sigma2 = new_sigma2
            break
        sigma2 = new_sigma2
    return CpdResult(shift @ matrix @ np.linalg.inv(shift), sigma2, iterations)
