"""LiDAR registration cue (thesis 3.2.2): scans accumulated into a local submap, aligned by ICP (open3d).

Every ``lidar_every`` nodes the scan of node j is registered (point-to-plane ICP) against the
submap of the ``lidar_accumulate`` previous scan nodes, put into the frame of the latest of
them, node i, with the current (odometry/VO driven) estimates. The initial guess is the
estimated relative pose; the factor's information is open3d's alignment information divided
by the point noise variance and thinned to ``INFO_POINTS`` effective points (neighbouring LiDAR
points are far from independent).
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import gtsam
import numpy as np
import open3d as o3d

from nodes.fusion import factors as F

if TYPE_CHECKING:
    from nodes.fusion.estimator import MultiCueEstimator, NodeData

POINT_SIGMA_M = 0.05
INFO_POINTS = 200
MIN_FITNESS = 0.3


def _cloud(points: np.ndarray, voxel: float) -> o3d.geometry.PointCloud:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    pc = pc.voxel_down_sample(voxel)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4 * voxel, max_nn=20))
    return pc


def register(source: np.ndarray, target: np.ndarray, guess: np.ndarray, voxel: float, max_corr: float
             ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """ICP of ``source`` onto ``target`` from the 4x4 ``guess``: (transform, information 6x6, fitness).

    None when the alignment is poor (fitness below MIN_FITNESS).
    """
    src, tgt = _cloud(source, voxel), _cloud(target, voxel)
    if len(src.points) < 20 or len(tgt.points) < 20:
        return None
    result = o3d.pipelines.registration.registration_icp(
        src, tgt, max_corr, guess, o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30))
    if result.fitness < MIN_FITNESS:
        return None
    info = o3d.pipelines.registration.get_information_matrix_from_point_clouds(
        src, tgt, max_corr, result.transformation)
    n = max(len(result.correspondence_set), 1)
    info = np.asarray(info) * min(1.0, INFO_POINTS / n) / POINT_SIGMA_M**2
    return np.asarray(result.transformation), info, float(result.fitness)


class LidarCue:
    """Keeps the recent scan nodes and makes the registration factor of each new scan node."""

    def __init__(self, accumulate: int, voxel_m: float, max_corr_m: float) -> None:
        self.voxel_m, self.max_corr_m = voxel_m, max_corr_m
        self.recent: deque[tuple[int, np.ndarray]] = deque(maxlen=accumulate)

    def factors(self, est: MultiCueEstimator, nd: NodeData, guesses: dict[int, gtsam.Pose3]
                ) -> list[gtsam.BetweenFactorPose3]:
        """The registration factor between the latest earlier scan node and ``nd`` (or none)."""
        out = []
        current = [(k, s) for k, s in self.recent if k not in guesses and k < len(est.nodes)]
        if current:
            i = current[-1][0]
            pose_i = est.pose(i)
            submap = np.vstack([s @ (pose_i.between(est.pose(k)).rotation().matrix().T)
                                + pose_i.between(est.pose(k)).translation() for k, s in current])
            guess = pose_i.between(guesses[nd.k]).matrix()
            found = register(nd.scan, submap, guess, self.voxel_m, self.max_corr_m)
            if found is None:
                est.counters["lidar_rejected"] += 1
            else:
                transform, info, _ = found
                out.append(F.lidar_factor(gtsam.symbol("x", i), gtsam.symbol("x", nd.k),
                                          gtsam.Pose3(transform), info))
        self.recent.append((nd.k, nd.scan))
        return out
