"""Small rigid-body helpers: quaternions (x, y, z, w order, as ROS), yaw, SE(3)/Sim(3) alignment."""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    'quat_from_matrix', 'matrix_from_quat', 'yaw_from_quat', 'quat_from_yaw', 'wrap_angle',
    'umeyama_alignment', 'transform_points', 'camera_position_from_base', 'pose_as_sent',
]


def wrap_angle(angle_rad: float | NDArray[np.floating]) -> NDArray[np.float64] | float:
    """Wrap angles to ``[-pi, pi)``.

    >>> round(float(wrap_angle(3 * math.pi / 2)), 6)
    -1.570796
    """
    wrapped = (np.asarray(angle_rad, dtype=np.float64) + math.pi) % (2.0 * math.pi) - math.pi
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def matrix_from_quat(q_xyzw: NDArray[np.floating] | list[float]) -> NDArray[np.float64]:
    """3x3 rotation matrix from a unit quaternion ``(x, y, z, w)`` (normalised here)."""
    x, y, z, w = (float(v) for v in q_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f'invalid quaternion {q_xyzw!r}')
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_matrix(rot: NDArray[np.floating]) -> NDArray[np.float64]:
    """Unit quaternion ``(x, y, z, w)`` with w >= 0 from a 3x3 rotation matrix.

    >>> quat_from_matrix(np.eye(3)).tolist()
    [0.0, 0.0, 0.0, 1.0]
    """
    m = np.asarray(rot, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    qa = np.array(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[3] < 0 else qa


def quat_from_yaw(yaw_rad: float) -> NDArray[np.float64]:
    """Quaternion ``(x, y, z, w)`` of a rotation about +z."""
    return np.array([0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)])


def pose_as_sent(T: NDArray[np.floating]) -> NDArray[np.float64]:
    """The 4x4 pose a consumer of a ``geometry_msgs/Pose`` made from ``T`` gets back: the
    rotation through its unit quaternion (equal to ``T`` to a few ulp). The in-process pipeline
    hands poses on through this, so that it computes bit for bit what the node graph does."""
    T = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = matrix_from_quat(quat_from_matrix(T[:3, :3]))
    out[:3, 3] = T[:3, 3]
    return out


def yaw_from_quat(q_xyzw: NDArray[np.floating] | list[float]) -> float:
    """Heading about +z [rad] of a quaternion ``(x, y, z, w)``."""
    x, y, z, w = (float(v) for v in q_xyzw)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def camera_position_from_base(pose: tuple[float, ...], forward_m: float) -> tuple[float, float]:
    """The ``(x, y)`` of a camera ``forward_m`` ahead of a base at ``(x, y, yaw)``."""
    x, y, yaw = pose[0], pose[1], pose[2]
    return x + forward_m * math.cos(yaw), y + forward_m * math.sin(yaw)


def transform_points(T: NDArray[np.floating], points: NDArray[np.floating]) -> NDArray[np.float64]:
    """Apply a 4x4 (or 3x3 in 2D) homogeneous transform to points ``(N, D)``."""
    T = np.asarray(T, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    d = T.shape[0] - 1
    return pts[:, :d] @ T[:d, :d].T + T[:d, d]


def umeyama_alignment(src: NDArray[np.floating], dst: NDArray[np.floating],
                      with_scale: bool = True) -> tuple[float, NDArray[np.float64],
                                                         NDArray[np.float64]]:
    """Least-squares similarity ``dst ~ s * R @ src + t`` (Umeyama 1991).

    Args:
        src: points ``(N, D)``.
        dst: corresponding points ``(N, D)``.
        with_scale: estimate the scale (Sim(D)) or keep it 1 (SE(D)).

    Returns:
        ``(s, R, t)`` with ``R`` of shape ``(D, D)`` and ``t`` of shape ``(D,)``.

    >>> p = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    >>> s, R, t = umeyama_alignment(p, 2 * p + 1)
    >>> round(s, 6), np.allclose(R, np.eye(3)), t.round(6).tolist()
    (2.0, True, [1.0, 1.0, 1.0])
    """
    x = np.asarray(src, dtype=np.float64)
    y = np.asarray(dst, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2 or x.shape[0] < 2:
        raise ValueError(f'umeyama needs two (N>=2, D) arrays of equal shape, got {x.shape} {y.shape}')
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    var_x = float((xc ** 2).sum() / x.shape[0])
    cov = yc.T @ xc / x.shape[0]
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(x.shape[1])
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[-1, -1] = -1.0
    rot = u @ sign @ vt
    scale = float(np.trace(np.diag(d) @ sign) / var_x) if with_scale and var_x > 0 else 1.0
    trans = my - scale * rot @ mx
    return scale, rot, trans
