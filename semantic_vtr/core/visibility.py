"""Negative evidence for a relocalisation: the teach objects that a candidate transform says the
repeat camera must have seen, and which of them the repeat map does not hold.

The teach map only holds objects that the detector found during the teach run, so a teach
object that was in view and in range of several repeat keyframes but is missing from the repeat
map speaks against the transform (a moved object, an occlusion or a miss of the detector can
explain one or two; a wrong transform, e.g. a layout matched the wrong way round, leaves most of
them unexplained). Each expected object counts as much as the teach run's detector could be
relied on to find it (:func:`teach_detection_rates`): a false or intermittent find of the teach
run, missing again in the repeat, says little against a transform.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.teach_map import TeachMap

__all__ = ['ViewCheck', 'sightings', 'check_views', 'teach_detection_rates']


@dataclass(frozen=True)
class ViewCheck:
    expected: tuple[int, ...]  # indices of teach objects in view of enough repeat keyframes
    missed: tuple[int, ...]  # ... of those, the ones with no repeat object of their label near
    expected_weight: float = 0.0  # what the expected ones count for, in all (see check_views)
    missed_weight: float = 0.0  # ... the missed ones

    @property
    def missed_fraction(self) -> float:
        """The missed ones' share of the expected, by weight."""
        return self.missed_weight / self.expected_weight if self.expected_weight > 0 else 0.0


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
                min_views: int = 3, weights: NDArray[np.float64] | None = None) -> ViewCheck:
    """Which teach objects the repeat keyframes (``cams_in_teach``, mapped into the teach
    frame by the candidate transform, like the repeat objects) should have seen, and which of
    those have no repeat object of the same label within ``radius`` (teach units); each
    counting ``weights[i]`` (in [0, 1]: how reliably the detector finds it; default 1)."""
    n = sightings(teach_xyz, cams_in_teach, camera, min_depth, max_depth)
    expected = [i for i in range(len(teach_labels)) if n[i] >= min_views]
    rep = np.asarray(repeat_xyz_in_teach, dtype=np.float64).reshape(-1, 3)
    missed = []
    for i in expected:
        same = [j for j, lbl in enumerate(repeat_labels) if lbl == teach_labels[i]]
        d = np.linalg.norm(rep[same, :2] - teach_xyz[i, :2], axis=1) if same else np.array([])
        if not len(d) or d.min() > radius:
            missed.append(i)
    w = np.ones(len(teach_labels)) if weights is None else np.asarray(weights, np.float64)
    return ViewCheck(tuple(expected), tuple(missed), float(w[expected].sum()),
                     float(w[missed].sum()))


def teach_detection_rates(teach: TeachMap, depth_m: tuple[float, float]
                          ) -> NDArray[np.float64] | None:
    """For each teach object: its observations per teach frame that had it in view (in the
    image, ``depth_m`` metres away), the frames estimated from the keyframes that did (each
    standing for the map's frames per keyframe); inf for one that no keyframe had so in view
    (nothing known against it). A real object the detector finds in most such frames comes near
    1 or above (it is also seen from farther); a false or intermittent find, a few observations
    among many views, far below. None where the map does not tell (no camera, metric scale,
    keyframes or frame count)."""
    stats = teach.metadata.get('stats')
    frames = stats.get('frames') if isinstance(stats, dict) else None
    if teach.camera is None or not teach.metric_scale or not teach.keyframes or \
            not isinstance(frames, int) or frames <= 0 or not teach.objects:
        return None
    upm = 1.0 / teach.metric_scale
    views = sightings(np.array([o.position for o in teach.objects]),
                      np.array([k.matrix for k in teach.keyframes]), teach.camera,
                      depth_m[0] * upm, depth_m[1] * upm)
    in_view = views * (frames / len(teach.keyframes))
    observed = np.array([o.observations for o in teach.objects], dtype=np.float64)
    return np.where(views > 0, observed / np.maximum(in_view, 1e-12), np.inf)
