"""Windowed bundle adjustment: keyframe poses and map points, scipy least_squares (sparse)."""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation

__all__ = ['bundle_adjust']


def bundle_adjust(K: NDArray[np.float64], poses_cw: list[NDArray[np.float64]],
                  fixed: list[bool], points: NDArray[np.float64], obs_kf: NDArray[np.int64],
                  obs_pt: NDArray[np.int64], obs_uv: NDArray[np.float64], max_nfev: int = 15,
                  huber_px: float = 2.0, baselines: NDArray[np.float64] | None = None,
                  baseline_weight_px: float = 0.0
                  ) -> tuple[list[NDArray[np.float64]], NDArray[np.float64], NDArray[np.float64]]:
    """Refine world->camera poses (4x4) and points ``(P, 3)`` from observations.

    Args:
        K: intrinsics.
        poses_cw: one 4x4 world->camera transform per keyframe of the window.
        fixed: which poses stay fixed (gauge).
        points: initial points.
        obs_kf, obs_pt, obs_uv: per observation: keyframe index, point index, pixel.
        baselines: optional ``(B, 3)`` rows ``(i, j, d)``: the camera centres of keyframes i and
            j should be ``d`` apart (wheel odometry over the map's metric scale); each adds a
            residual ``baseline_weight_px * (|c_i - c_j| / d - 1)``, which holds the scale of
            monocular SLAM where rotation-heavy motion lets it drift.

    Returns:
        Refined poses, refined points and the final per-observation reprojection error [px].
    """
    n_kf = len(poses_cw)
    free = [i for i in range(n_kf) if not fixed[i]]
    rv0 = [Rotation.from_matrix(T[:3, :3]).as_rotvec() for T in poses_cw]
    x0 = np.concatenate([np.concatenate([rv0[k], poses_cw[k][:3, 3]]) for k in free] +
                        [points.reshape(-1)]) if free else points.reshape(-1).copy()
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    fixed_R = {k: poses_cw[k][:3, :3] for k in range(n_kf) if fixed[k]}
    fixed_t = {k: poses_cw[k][:3, 3] for k in range(n_kf) if fixed[k]}
    n_pose = 6 * len(free)

    def unpack(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                NDArray[np.float64]]:
        Rs = np.empty((n_kf, 3, 3))
        ts = np.empty((n_kf, 3))
        if free:
            p = x[:n_pose].reshape(-1, 6)
            Rf = Rotation.from_rotvec(p[:, :3]).as_matrix()
            for j, k in enumerate(free):
                Rs[k], ts[k] = Rf[j], p[j, 3:]
        for k in fixed_R:
            Rs[k], ts[k] = fixed_R[k], fixed_t[k]
        return Rs, ts, x[n_pose:].reshape(-1, 3)

    bl = np.zeros((0, 3)) if baselines is None or baseline_weight_px <= 0 else \
        np.asarray(baselines, dtype=np.float64).reshape(-1, 3)
    bi, bj, bd = bl[:, 0].astype(np.int64), bl[:, 1].astype(np.int64), bl[:, 2]

    def reprojection(Rs: NDArray[np.float64], ts: NDArray[np.float64],
                     X: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per observation: projected minus observed pixel ``(N, 2)``."""
        pc = np.einsum('nij,nj->ni', Rs[obs_kf], X[obs_pt]) + ts[obs_kf]
        z = np.maximum(pc[:, 2], 1e-6)
        r = np.empty((len(obs_kf), 2))
        r[:, 0] = fx * pc[:, 0] / z + cx - obs_uv[:, 0]
        r[:, 1] = fy * pc[:, 1] / z + cy - obs_uv[:, 1]
        return r

    def residuals(x: NDArray[np.float64]) -> NDArray[np.float64]:
        Rs, ts, X = unpack(x)
        r = reprojection(Rs, ts, X)
        if not len(bl):
            return r.reshape(-1)
        # the Huber loss on the reprojections only, by hand (least_squares would apply it to
        # the baseline terms too and treat a large one as an outlier)
        e = np.linalg.norm(r, axis=1)
        big = e > huber_px
        r[big] *= np.sqrt((2.0 * huber_px * e[big] - huber_px ** 2))[:, None] / e[big, None]
        c = -np.einsum('nji,nj->ni', Rs, ts)  # camera centres
        rb = baseline_weight_px * (np.linalg.norm(c[bi] - c[bj], axis=1) / bd - 1.0)
        return np.concatenate([r.reshape(-1), rb])

    m = 2 * len(obs_kf) + len(bl)
    A = lil_matrix((m, len(x0)), dtype=np.int8)
    for row, (i, j) in enumerate(zip(bi, bj)):
        for k in (i, j):
            if k in free:
                A[2 * len(obs_kf) + row, 6 * free.index(k):6 * free.index(k) + 6] = 1
    rows = np.arange(len(obs_kf))
    for j, k in enumerate(free):
        sel = rows[obs_kf == k]
        for c in range(6):
            A[2 * sel, 6 * j + c] = 1
            A[2 * sel + 1, 6 * j + c] = 1
    for c in range(3):
        A[2 * rows, n_pose + 3 * obs_pt + c] = 1
        A[2 * rows + 1, n_pose + 3 * obs_pt + c] = 1
    res = least_squares(residuals, x0, jac_sparsity=A, method='trf',
                        loss='linear' if len(bl) else 'huber', f_scale=huber_px,
                        max_nfev=max_nfev, x_scale='jac')
    Rs, ts, X = unpack(res.x)
    out = []
    for k in range(n_kf):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rs[k], ts[k]
        out.append(T)
    err = np.linalg.norm(reprojection(Rs, ts, X), axis=1)  # plain, not robustified
    return out, X, err
