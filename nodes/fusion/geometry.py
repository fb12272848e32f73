"""Small rotation helpers between ROS quaternions (x, y, z, w) and gtsam types."""

from __future__ import annotations

import gtsam
import numpy as np


def quat_slerp(q0: np.ndarray, q1: np.ndarray, w: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (x, y, z, w)."""
    q0 = np.asarray(q0, dtype=float) / np.linalg.norm(q0)
    q1 = np.asarray(q1, dtype=float) / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + w * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - w) * theta) * q0 + np.sin(w * theta) * q1) / np.sin(theta)


def rot3(q: np.ndarray) -> gtsam.Rot3:
    """gtsam rotation of a ROS quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return gtsam.Rot3.Quaternion(w, x, y, z)


def pose3(xyz: np.ndarray, q: np.ndarray) -> gtsam.Pose3:
    """gtsam pose of a position and a ROS quaternion."""
    return gtsam.Pose3(rot3(q), np.asarray(xyz, dtype=float))


def quat_of(r: gtsam.Rot3) -> np.ndarray:
    """ROS quaternion (x, y, z, w) of a gtsam rotation."""
    q = r.toQuaternion()
    return np.array([q.x(), q.y(), q.z(), q.w()])
