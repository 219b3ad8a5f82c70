"""Trajectory metrics: Sim(3)-aligned ATE (as evo's APE with -as), TUM-format files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import quat_from_matrix, umeyama_alignment
from semantic_vtr.core.teach_map import atomic_write_text

__all__ = ['ate_sim3', 'write_tum', 'path_length']


def path_length(xyz: NDArray[np.floating]) -> float:
    p = np.asarray(xyz, dtype=np.float64)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def ate_sim3(estimate: NDArray[np.floating], truth: NDArray[np.floating]
             ) -> tuple[float, float, NDArray[np.float64]]:
    """RMSE of the positions after the best similarity alignment; also the scale (truth units
    per estimate unit) and the aligned estimate.

    >>> t = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.]])
    >>> rmse, s, _ = ate_sim3(t * 0.5, t)
    >>> round(rmse, 9), round(s, 6)
    (0.0, 2.0)
    """
    e = np.asarray(estimate, dtype=np.float64)
    g = np.asarray(truth, dtype=np.float64)
    s, R, t = umeyama_alignment(e, g, with_scale=True)
    aligned = s * e @ R.T + t
    return float(np.sqrt(((aligned - g) ** 2).sum(axis=1).mean())), s, aligned


def write_tum(path: str | Path, stamps_ns: list[int], poses: list[NDArray[np.float64]]) -> Path:
    """``timestamp tx ty tz qx qy qz qw`` per line (TUM RGB-D format), written atomically
    (MapFormatError when it cannot be)."""
    lines = []
    for t, T in zip(stamps_ns, poses):
        q = quat_from_matrix(T[:3, :3])
        lines.append(f'{t / 1e9:.9f} {T[0, 3]:.6f} {T[1, 3]:.6f} {T[2, 3]:.6f} '
                     f'{q[0]:.7f} {q[1]:.7f} {q[2]:.7f} {q[3]:.7f}')
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(p, '\n'.join(lines) + '\n')  # a full disk keeps an older file
