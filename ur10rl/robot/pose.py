"""UR pose vectors: [x, y, z, rx, ry, rz] with the rotation as a rotation vector (axis * angle), as RTDE's
``actual_TCP_pose`` and URScript's ``p[...]`` write them. numpy only (used by the stand-in server too).
"""

from __future__ import annotations

import numpy as np

__all__ = ["matrix_from_pose", "pose_from_matrix"]


def pose_from_matrix(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) homogeneous transforms -> (..., 6) pose vectors (m, rad), angle in [0, pi]."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    out = np.empty((*T.shape[:-2], 6))
    out[..., :3] = T[..., :3, 3]
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    skew = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    sin = np.sin(angle)
    # regular case: axis from the skew part; angle -> 0 uses the first-order limit (skew / 2)
    factor = np.where(sin > 1e-6, angle / np.maximum(2.0 * sin, 1e-300), 0.5)
    rotvec = skew * factor[..., None]
    # near pi the skew part vanishes: take the axis from the symmetric part,
    # (R + R^T) / 2 = cos I + (1 - cos) a a^T
    near_pi = cos < -0.999
    if np.any(near_pi):
        c = cos[..., None, None]
        S = ((R + np.swapaxes(R, -1, -2)) / 2.0 - c * np.eye(3)) / (1.0 - c)
        diag = np.clip(np.diagonal(S, axis1=-2, axis2=-1), 0.0, None)
        k = np.argmax(diag, axis=-1)
        col = np.take_along_axis(S, k[..., None, None].repeat(3, -1), -2)[..., 0, :]
        axis = col / np.sqrt(np.maximum(np.take_along_axis(diag, k[..., None], -1), 1e-300))
        # fix the sign with the (small) skew part so that the axis is continuous in R
        sign = np.where((axis * skew).sum(-1) < 0.0, -1.0, 1.0)
        rotvec = np.where(near_pi[..., None], axis * (sign * angle)[..., None], rotvec)
    out[..., 3:] = rotvec
    return out


def matrix_from_pose(pose: np.ndarray) -> np.ndarray:
    """(..., 6) pose vectors -> (..., 4, 4) homogeneous transforms (Rodrigues' formula)."""
    pose = np.asarray(pose, dtype=np.float64)
    rv = pose[..., 3:]
    angle = np.linalg.norm(rv, axis=-1)
    axis = rv / np.where(angle > 1e-12, angle, 1.0)[..., None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    R = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    T = np.zeros((*pose.shape[:-1], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = pose[..., :3]
    T[..., 3, 3] = 1.0
    return T
