"""Windowed bundle adjustment: Levenberg-Marquardt, analytic Jacobians, the Schur complement.

The unknowns are the free keyframe poses (a left perturbation ``(w, v)`` of each world->camera
transform: ``R <- Exp(w) R``, ``t <- Exp(w) t + v``) and the map points. Each step solves the
normal equations with the points eliminated (the reduced camera system is at most ``6 x window``
square), so one iteration costs a few milliseconds of vectorised numpy for thousands of
observations. The Huber loss on the reprojections is applied as iteratively reweighted least
squares; the wheel-odometry baseline terms are plain least squares.

The solve runs with one BLAS thread: the matrices are small, and OpenBLAS's worker threads, left
spinning after each call, slowed the KLT tracking of the following frames by 20-40 % on two cores.
"""
from __future__ import annotations

import contextlib
import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = ['bundle_adjust']

_MIN_DEPTH = 1e-6


@functools.lru_cache(maxsize=1)
def _threadpools() -> Any:
    """The process's thread pools, found once (finding them walks every loaded library: 5-10 ms
    a keyframe in a busy graph); None without threadpoolctl."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # a declared dependency; without it BLAS keeps its own threads
        return None
    return ThreadpoolController()


def _one_blas_thread() -> Any:
    pools = _threadpools()
    return contextlib.nullcontext() if pools is None else pools.limit(limits=1,
                                                                        user_api='blas')


def _sum_at(index: NDArray[np.int64], values: NDArray[np.float64], n: int
            ) -> NDArray[np.float64]:
    """``out[i] = sum of values[k] where index[k] == i``, ``out`` of shape ``(n,) +
    values.shape[1:]``: ``np.add.at`` on zeros, the same sums in the same order (one
    ``bincount``, a third of its time). With no values, zeros (``bincount`` of nothing is
    integer, whatever its weights: a free keyframe that sees no point, after a bridge on the
    odometry, then failed the step's ``+=`` of its baselines)."""
    k = int(np.prod(values.shape[1:], dtype=np.int64))
    flat = (np.asarray(index, dtype=np.int64)[:, None] * k + np.arange(k)).ravel()
    out = np.bincount(flat, weights=values.reshape(-1), minlength=n * k)
    return out.astype(np.float64, copy=False).reshape((n,) + values.shape[1:])


def _skew(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(N, 3)`` vectors -> ``(N, 3, 3)`` cross-product matrices."""
    S = np.zeros(p.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -p[..., 2], p[..., 1]
    S[..., 1, 0], S[..., 1, 2] = p[..., 2], -p[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -p[..., 1], p[..., 0]
    return S


class _Problem:
    """Residuals, robust weights and Jacobian blocks of one window."""

    def __init__(self, K: NDArray[np.float64], obs_kf: NDArray[np.int64],
                 obs_pt: NDArray[np.int64], obs_uv: NDArray[np.float64], huber_px: float,
                 baselines: NDArray[np.float64], baseline_weight_px: float) -> None:
        self.fx, self.fy, self.cx, self.cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        self.kf, self.pt, self.uv = obs_kf, obs_pt, obs_uv
        self.huber = huber_px
        self.bi = baselines[:, 0].astype(np.int64)
        self.bj = baselines[:, 1].astype(np.int64)
        self.bd = baselines[:, 2]
        self.bw = baseline_weight_px

    def camera_points(self, Rs: NDArray[np.float64], ts: NDArray[np.float64],
                      X: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.einsum('nij,nj->ni', Rs[self.kf], X[self.pt]) + ts[self.kf]

    def reprojection(self, pc: NDArray[np.float64]) -> NDArray[np.float64]:
        """Projected minus observed pixel ``(N, 2)``."""
        z = np.maximum(pc[:, 2], _MIN_DEPTH)
        return np.column_stack([self.fx * pc[:, 0] / z + self.cx - self.uv[:, 0],
                                self.fy * pc[:, 1] / z + self.cy - self.uv[:, 1]])

    def baseline(self, Rs: NDArray[np.float64], ts: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Baseline residuals and the unit vectors ``c_i - c_j``."""
        c = -np.einsum('nji,nj->ni', Rs, ts)  # camera centres
        diff = c[self.bi] - c[self.bj]
        length = np.maximum(np.linalg.norm(diff, axis=1), 1e-12)
        return self.bw * (length / self.bd - 1.0), diff / length[:, None]

    def cost(self, Rs: NDArray[np.float64], ts: NDArray[np.float64],
             X: NDArray[np.float64]) -> float:
        e = np.linalg.norm(self.reprojection(self.camera_points(Rs, ts, X)), axis=1)
        h = self.huber
        rho = np.where(e <= h, e * e, 2.0 * h * e - h * h)
        total = float(rho.sum())
        if len(self.bi):
            rb, _ = self.baseline(Rs, ts)
            total += float(rb @ rb)
        return total


def _unpack(Rs: NDArray[np.float64], ts: NDArray[np.float64], free: NDArray[np.int64],
            dpose: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Apply the left perturbations ``dpose (F, 6)`` to the free poses."""
    Rs, ts = Rs.copy(), ts.copy()
    dR = Rotation.from_rotvec(dpose[:, :3]).as_matrix()
    Rs[free] = dR @ Rs[free]
    ts[free] = np.einsum('nij,nj->ni', dR, ts[free]) + dpose[:, 3:]
    return Rs, ts


def bundle_adjust(K: NDArray[np.float64], poses_cw: list[NDArray[np.float64]],
                  fixed: list[bool], points: NDArray[np.float64], obs_kf: NDArray[np.int64],
                  obs_pt: NDArray[np.int64], obs_uv: NDArray[np.float64],
                  max_iterations: int = 10, huber_px: float = 2.0,
                  baselines: NDArray[np.float64] | None = None,
                  baseline_weight_px: float = 0.0
                  ) -> tuple[list[NDArray[np.float64]], NDArray[np.float64], NDArray[np.float64]]:
    """Refine world->camera poses (4x4) and points ``(P, 3)`` from observations.

    Args:
        K: intrinsics.
        poses_cw: one 4x4 world->camera transform per keyframe of the window.
        fixed: which poses stay fixed (gauge; two fixed poses also fix the scale).
        points: initial points.
        obs_kf, obs_pt, obs_uv: per observation: keyframe index, point index, pixel.
        max_iterations: Levenberg-Marquardt iterations (a rejected step counts as one).
        huber_px: the Huber loss's threshold on the reprojection error.
        baselines: optional ``(B, 3)`` rows ``(i, j, d)``: the camera centres of keyframes i and
            j should be ``d`` apart (wheel odometry over the map's metric scale); each adds a
            residual ``baseline_weight_px * (|c_i - c_j| / d - 1)``, which holds the scale of
            monocular SLAM where rotation-heavy motion lets it drift.

    Returns:
        Refined poses, refined points and the final per-observation reprojection error [px].
    """
    n_kf = len(poses_cw)
    Rs = np.array([T[:3, :3] for T in poses_cw], dtype=np.float64)
    ts = np.array([T[:3, 3] for T in poses_cw], dtype=np.float64)
    X = np.asarray(points, dtype=np.float64).reshape(-1, 3).copy()
    obs_kf = np.asarray(obs_kf, dtype=np.int64)
    obs_pt = np.asarray(obs_pt, dtype=np.int64)
    obs_uv = np.asarray(obs_uv, dtype=np.float64)
    bl = np.zeros((0, 3)) if baselines is None or baseline_weight_px <= 0 else \
        np.asarray(baselines, dtype=np.float64).reshape(-1, 3)
    prob = _Problem(K, obs_kf, obs_pt, obs_uv, huber_px, bl, baseline_weight_px)
    free = np.array([k for k in range(n_kf) if not fixed[k]], dtype=np.int64)
    slot = np.full(n_kf, -1, dtype=np.int64)
    slot[free] = np.arange(len(free))
    with _one_blas_thread():
        Rs, ts, X = _solve(prob, Rs, ts, X, free, slot, max_iterations)
    out = []
    for k in range(n_kf):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rs[k], ts[k]
        out.append(T)
    err = np.linalg.norm(prob.reprojection(prob.camera_points(Rs, ts, X)), axis=1)
    return out, X, err


def _solve(prob: _Problem, Rs: NDArray[np.float64], ts: NDArray[np.float64],
           X: NDArray[np.float64], free: NDArray[np.int64], slot: NDArray[np.int64],
           max_iterations: int
           ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The Levenberg-Marquardt iterations."""
    n_free, n_pt = len(free), len(X)
    if n_pt == 0 or not len(prob.kf):
        return Rs, ts, X
    cost = prob.cost(Rs, ts, X)
    lam = 1e-3
    for _ in range(max_iterations):
        step = _lm_step(prob, Rs, ts, X, slot, n_free, lam)
        if step is None:
            break
        dpose, dX = step
        Rs_new, ts_new = _unpack(Rs, ts, free, dpose) if n_free else (Rs, ts)
        X_new = X + dX
        new_cost = prob.cost(Rs_new, ts_new, X_new)
        if np.isfinite(new_cost) and new_cost < cost:
            converged = cost - new_cost < 1e-6 * cost
            Rs, ts, X, cost = Rs_new, ts_new, X_new, new_cost
            lam = max(lam / 3.0, 1e-7)
            if converged:
                break
        else:
            lam *= 8.0
            if lam > 1e6:
                break
    return Rs, ts, X


def _lm_step(prob: _Problem, Rs: NDArray[np.float64], ts: NDArray[np.float64],
             X: NDArray[np.float64], slot: NDArray[np.int64], n_free: int, lam: float
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """One damped Gauss-Newton step ``(dpose (F, 6), dX (P, 3))`` by the Schur complement."""
    n_pt = len(X)
    pc = prob.camera_points(Rs, ts, X)
    r = prob.reprojection(pc)
    e = np.linalg.norm(r, axis=1)
    w = np.where(e <= prob.huber, 1.0, prob.huber / np.maximum(e, 1e-12))
    w[pc[:, 2] <= _MIN_DEPTH] = 0.0  # behind the camera: no gradient
    z = np.maximum(pc[:, 2], _MIN_DEPTH)
    # d(pixel)/d(camera point), (N, 2, 3)
    Jp = np.zeros((len(pc), 2, 3))
    Jp[:, 0, 0] = prob.fx / z
    Jp[:, 0, 2] = -prob.fx * pc[:, 0] / (z * z)
    Jp[:, 1, 1] = prob.fy / z
    Jp[:, 1, 2] = -prob.fy * pc[:, 1] / (z * z)
    J_pt = Jp @ Rs[prob.kf]  # (N, 2, 3)
    # pose perturbation: d(pc) = -[pc]x dw + dv
    J_pose = np.concatenate([-Jp @ _skew(pc), Jp], axis=2)  # (N, 2, 6)
    wJ_pt = J_pt * w[:, None, None]
    # point blocks
    H_ll = _sum_at(prob.pt, np.einsum('nai,naj->nij', wJ_pt, J_pt), n_pt)
    g_l = _sum_at(prob.pt, np.einsum('nai,na->ni', wJ_pt, r), n_pt)
    H_ll += (lam * np.einsum('pii->pi', H_ll) + 1e-9)[:, :, None] * np.eye(3)
    try:
        H_ll_inv = np.linalg.inv(H_ll)
    except np.linalg.LinAlgError:
        return None
    if n_free == 0:
        return np.zeros((0, 6)), -np.einsum('pij,pj->pi', H_ll_inv, g_l)
    s = slot[prob.kf]
    on = s >= 0  # observations from free keyframes
    wJ_pose = J_pose[on] * w[on, None, None]
    H_pp = _sum_at(s[on], np.einsum('nai,naj->nij', wJ_pose, J_pose[on]), n_free)
    g_p = _sum_at(s[on], np.einsum('nai,na->ni', wJ_pose, r[on]), n_free)
    # pose-point coupling, one (6, 3) block per observation (a keyframe sees a point once)
    H_pl = np.einsum('nai,naj->nij', wJ_pose, J_pt[on])  # (M, 6, 3)
    H = np.zeros((n_free, 6, n_free, 6))
    H[np.arange(n_free), :, np.arange(n_free), :] = H_pp
    if len(prob.bi):
        rb, u = prob.baseline(Rs, ts)
        # d(c)/d(v) = -R^T (to first order; the rotation part does not move the centre)
        Jb = np.zeros((len(rb), n_free, 6))
        for idx, sign in ((prob.bi, 1.0), (prob.bj, -1.0)):
            sl = slot[idx]
            ok = sl >= 0
            # d rb / d v = bw / d * sign * u^T (-R^T) = -sign * bw / d * (R u)^T
            Ru = np.einsum('nij,nj->ni', Rs[idx[ok]], u[ok])
            Jb[np.flatnonzero(ok), sl[ok], 3:] += (-sign * prob.bw / prob.bd[ok])[:, None] * Ru
        Jb = Jb.reshape(len(rb), -1)
        H += (Jb.T @ Jb).reshape(n_free, 6, n_free, 6)
        g_p += (Jb.T @ rb).reshape(n_free, 6)
    H = H.reshape(6 * n_free, 6 * n_free)
    H[np.diag_indices_from(H)] += lam * np.maximum(np.diag(H), 1e-9)
    # Schur complement: S = H_pp - sum_p H_pl H_ll^-1 H_lp over pairs of observations of p
    pts = prob.pt[on]
    dense = np.zeros((n_pt, n_free, 6, 3))
    dense[pts, s[on]] = H_pl
    dense = dense.reshape(n_pt, 6 * n_free, 3)
    Y = dense @ H_ll_inv  # (P, 6F, 3)
    S = H - np.einsum('pai,pbi->ab', Y, dense, optimize=True)
    b = -g_p.reshape(-1) + np.einsum('pai,pi->a', Y, g_l, optimize=True)
    try:
        dp = np.linalg.solve(S, b)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(dp)):
        return None
    # back-substitution: dX_p = H_ll^-1 (-g_l - H_lp dp)
    rhs = -g_l - np.einsum('pai,a->pi', dense, dp)
    dX = np.einsum('pij,pj->pi', H_ll_inv, rhs)
    return dp.reshape(n_free, 6), dX
