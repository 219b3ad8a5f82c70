"""Negative evidence for a relocalisation: the teach objects that a candidate transform says the
repeat camera must have seen, and which of them the repeat map does not hold.

The teach map only holds objects that the detector found during the teach run, so a teach
object that was in view and in range of several repeat keyframes but is missing from the repeat
map speaks against the transform (a moved object, an occlusion or a miss of the detector can
explain one or two; a wrong transform, e.g. a layout matched the wrong way round, leaves most of
them unexplained).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera

__all__ = ['ViewCheck', 'sightings', 'check_views']


@dataclass(frozen=True)
class ViewCheck:
    expected: tuple[int, ...]  # indices of teach objects in view of enough repeat keyframes
    missed: tuple[int, ...]  # ... of those, the ones with no repeat object of their label near

    @property
    def missed_fraction(self) -> float:
        return len(self.missed) / len(self.expected) if self.expected else 0.0


def sightings(points: NDArray[np.float64], T_map_cams: NDArray[np.float64],
              camera: PinholeCamera, min_depth: float, max_depth: float,
              margin: float = 0.1) -> NDArray[np.int64]:
    """For each point ``(N, 3)``: in how many of the camera poses ``(K, 4, 4)`` (optical frame
    in the map) it projects inside the image (shrunk by ``margin`` of its size on each side) at
    a depth within ``[min_depth, max_depth]`` (map units)."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(T_map_cams, dtype=np.float64).reshape(-1, 4, 4)
    if not len(P) or not len(T):
        return np.zeros(len(P), np.int64)
    R = T[:, :3, :3]
    t = T[:, :3, 3]
    pc = np.einsum('kji,knj->kni', R, P[None, :, :] - t[:, None, :])  # R^T (p - t)
    z = pc[..., 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        u = camera.fx * pc[..., 0] / z + camera.cx
        v = camera.fy * pc[..., 1] / z + camera.cy
    mx, my = margin * camera.width, margin * camera.height
    ok = (z > min_depth) & (z < max_depth) & (u > mx) & (u < camera.width - mx) & \
        (v > my) & (v < camera.height - my)
    return ok.sum(axis=0).astype(np.int64)


def check_views(teach_xyz: NDArray[np.float64], teach_labels: list[str],
                repeat_xyz_in_teach: NDArray[np.float64], repeat_labels: list[str],
                cams_in_teach: NDArray[np.float64], camera: PinholeCamera,
                min_depth: float, max_depth: float, radius: float,
                min_views: int = 3) -> ViewCheck:
    """Which teach objects the repeat keyframes (``cams_in_teach``, mapped into the teach
    frame by the candidate transform, like the repeat objects) should have seen, and which of
    those have no repeat object of the same label within ``radius`` (teach units)."""
    n = sightings(teach_xyz, cams_in_teach, camera, min_depth, max_depth)
    expected = [i for i in range(len(teach_labels)) if n[i] >= min_views]
    rep = np.asarray(repeat_xyz_in_teach, dtype=np.float64).reshape(-1, 3)
    missed = []
    for i in expected:
        same = [j for j, lbl in enumerate(repeat_labels) if lbl == teach_labels[i]]
        d = np.linalg.norm(rep[same, :2] - teach_xyz[i, :2], axis=1) if same else np.array([])
        if not len(d) or d.min() > radius:
            missed.append(i)
    return ViewCheck(tuple(expected), tuple(missed))
