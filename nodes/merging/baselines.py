"""Baseline registrations for the same harness: ICP, CPD alone, FPFH + RANSAC (open3d), RGB-grid pipeline."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import open3d as o3d

from nodes.merging.cpd import cpd_affine
from nodes.merging.pipeline import (
    MergeParams,
    RegistrationError,
    check_cloud,
    crop_near,
    register_clouds,
    subsample,
    vegetation,
)

reg = o3d.pipelines.registration


def _pcd(xyz: np.ndarray, voxel: float) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz)).voxel_down_sample(voxel)


def icp(uav_xyz, uav_rgb, ugv_xyz, ugv_rgb, params: MergeParams) -> np.ndarray:
    """Point-to-point ICP (open3d) from the initial guess, 5 cm voxels, 1 m correspondence gate."""
    uav_xyz, _ = crop_near(*check_cloud("UAV", uav_xyz, uav_rgb, params.min_points), ugv_xyz, params)
    result = reg.registration_icp(_pcd(ugv_xyz, 0.05), _pcd(uav_xyz, 0.05), 1.0, np.eye(4),
                                  reg.TransformationEstimationPointToPoint(),
                                  reg.ICPConvergenceCriteria(max_iteration=60))
    return np.asarray(result.transformation)


CPD_MARGIN_M = 0.3  # CPD alone sees the UAV vegetation within this of the UGV cloud's initial footprint


def cpd_only(uav_xyz, uav_rgb, ugv_xyz, ugv_rgb, params: MergeParams) -> np.ndarray:
    """Affine CPD on the vegetation points alone, from the initial guess (no flow initialization).

    The UAV points are those within CPD_MARGIN_M of the initial UGV footprint (with the whole
    reachable UAV map the mixture is dominated by points the UGV never saw and the scale explodes),
    and the EM starts at the variance of our refinement, (inlier_m / 3)^2: from the data variance
    (CPD's default) the affine EM shrank or stretched the patch by ~35 % even from a 5 cm error.
    """
    uav_xyz, uav_rgb = check_cloud("UAV", uav_xyz, uav_rgb, params.min_points)
    lo, hi = ugv_xyz[:, :2].min(axis=0) - CPD_MARGIN_M, ugv_xyz[:, :2].max(axis=0) + CPD_MARGIN_M
    near = np.all((uav_xyz[:, :2] >= lo) & (uav_xyz[:, :2] <= hi), axis=1)
    rng = np.random.default_rng(params.seed)
    fixed, moving = vegetation(uav_xyz[near], uav_rgb[near], params), vegetation(ugv_xyz, ugv_rgb, params)
    if len(fixed) < 3 or len(moving) < 3:
        raise RegistrationError(f"CPD alone: too little vegetation ({len(moving)} UGV, {len(fixed)} UAV points)")
    n = params.cpd_points
    try:
        return cpd_affine(subsample(fixed, n, rng), subsample(moving, n, rng), init=np.eye(4),
                          sigma2=(params.inlier_m / 3) ** 2).matrix
    except ValueError as exc:
        raise RegistrationError(str(exc)) from None


def fpfh_ransac(uav_xyz, uav_rgb, ugv_xyz, ugv_rgb, params: MergeParams) -> np.ndarray:
    """Global registration: FPFH features + RANSAC (open3d), 10 cm voxels, then point-to-point ICP."""
    uav_xyz, _ = crop_near(*check_cloud("UAV", uav_xyz, uav_rgb, params.min_points), ugv_xyz, params)
    voxel = 0.1
    src, dst = _pcd(ugv_xyz, voxel), _pcd(uav_xyz, voxel)
    feats = []
    for p in (src, dst):
        p.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        feats.append(reg.compute_fpfh_feature(p, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100)))
    result = reg.registration_ransac_based_on_feature_matching(
        src, dst, feats[0], feats[1], True, 1.5 * voxel, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)],
        reg.RANSACConvergenceCriteria(100000, 0.999))
    refined = reg.registration_icp(_pcd(ugv_xyz, 0.05), _pcd(uav_xyz, 0.05), 0.1, result.transformation,
                                   reg.TransformationEstimationPointToPoint(),
                                   reg.ICPConvergenceCriteria(max_iteration=30))
    return np.asarray(refined.transformation)


def rgb_pipeline(uav_xyz, uav_rgb, ugv_xyz, ugv_rgb, params: MergeParams) -> np.ndarray:
    """The full pipeline with DAISY on an RGB grid instead of ExG + height (thesis comparison)."""
    rgb_params = MergeParams(**{**params.__dict__, "modality": "rgb"})
    return register_clouds(uav_xyz, uav_rgb, ugv_xyz, ugv_rgb, params=rgb_params).matrix


BASELINES: dict[str, Callable[..., np.ndarray]] = {
    "icp": icp, "cpd": cpd_only, "fpfh_ransac": fpfh_ransac, "rgb_grid": rgb_pipeline,
}
