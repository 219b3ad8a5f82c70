"""The semantic mapper: detections lifted to 3D with the SLAM front-end's tracked points, fused
over frames into object landmarks.

Two ways of lifting a box (``lifting``):

* ``paper`` -- the published rule: boxes touching the image border are dropped; the tracked
  points inside the box that project closest to its upper-middle point (x = box centre,
  y = box top), within a pixel threshold, are averaged. With ``fusion: paper`` the first
  position of a label is kept and later observations within the distance threshold are ignored
  (unique labels only, as the paper's map).
* ``robust`` (default) -- the points inside the (slightly shrunk) box, a depth-consistency test
  that rejects background points seen through the box (the nearest depth cluster is kept), the
  median of the kept points (none where they agree on no depth); and, on a ground robot, the
  *ground contact*: the floor plane
  (fitted every frame to the tracked points well below the horizon, filtered; near horizontal
  in the gravity-aligned map), and the ray through the middle of the box's
  bottom edge meets it where the object stands. That depth bounds the object's: points farther
  than it are background (the wall behind a chair, seen through it), and an object whose points
  are clearly nearer stands on something (a TV on a cabinet) and keeps its point estimate.
  Observations are associated to landmarks by label + 3D distance relative to the scene depth
  + reprojection into the box (several instances per label), promoted after N sightings, culled
  when seen once or inconsistent, and fused by their uncertainty: a ground contact's range
  error grows with the square of the range (a pixel of box bottom is 0.13 m at 4 m for a 0.45 m
  camera with fy 265), its bearing's only linearly, so each sighting pulls along its ray with
  the weight of its range and across it with that of its bearing (:func:`fuse`, robust to
  outliers): sightings from several places meet where their bearings cross, and a near view
  outweighs many far ones (the paper fusion keeps the first position).

Distances are in map units; the gate is relative to the median depth of the tracked points (a
map statistic), so the mapper works at any monocular scale.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import logging
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.params import param
from semantic_vtr.core.schemas import Detection, DetectionArray, MapObject

__all__ = ['MapperConfig', 'Observation', 'Landmark', 'SemanticMapper', 'StampSync',
           'lift_paper', 'lift_robust', 'observation_information', 'fuse']

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class MapperConfig:
    lifting: str = field(default='robust', metadata=param(
        "How a box becomes a 3D position: the ground contact and the box's points, or the "
        "paper's points near the box's upper middle.", choices=('robust', 'paper')))
    fusion: str = field(default='robust', metadata=param(
        "How sightings become landmarks: by label, distance and box, or the paper's by label "
        'and distance.', choices=('robust', 'paper')))
    unique_labels_only: bool = field(default=False, metadata=param(
        "Keep one object per label nearby (the paper's policy)."))
    min_score: float = 0.3
    paper_pixel_threshold: float = 30.0  # [px] around the upper-middle point
    box_shrink: float = 0.1  # each side, as a fraction of the box size
    min_points: int = 3
    depth_cluster_ratio: float = 1.15  # a depth gap of this ratio separates object and background
    centre_depth_factor: float = 0.0  # move the centre behind the visible front: x min(w, h)
    upper_fraction: float = 0.7  # use the points in the upper part of the box
    gate_rel: float = 0.35  # association gate / median scene depth
    promote_after: int = field(default=3, metadata=param(
        'Sightings before an object is mapped.', '', (1, 100), live=True))
    cull_after_frames: int = 40  # a landmark seen fewer than promote_after times by then goes
    max_spread_rel: float = 0.3  # spread / median scene depth above this: inconsistent
    max_observations: int = 60
    # a landmark seen this many times fewer than a landmark of its label within 2 gates is its
    # shadow (the same object lifted from a few bad frames) and is left out of the map; 0: off
    shadow_ratio: float = 8.0
    max_detections_per_frame: int = 50
    # ground contact (robust lifting): the floor from the tracked points below the horizon
    ground_contact: bool = True
    floor_rows_below_px: float = 40.0  # points this far below the principal point: floor candidates
    floor_min_points: int = 15
    floor_max_iqr_rel: float = 0.15  # floor heights must agree within this fraction (IQR / median)
    min_contact_rows_px: float = 8.0  # box bottom at least this far below the horizon
    # no ground contact beyond the range where its error (box_edge_px / its rows below the
    # horizon) reaches this fraction of the range: 10 % is 10.6 camera heights for fy 265 (4.8 m
    # for a 0.45 m camera), nor a sighting from tracked points beyond that range (triangulated
    # from the short baselines of a search, far points are no better; off until the floor is
    # known)
    max_range_error_rel: float = 0.1
    elevated_ratio: float = 0.85  # points nearer than this x the contact depth: object not on floor
    contact_centre_factor: float = 0.5  # centre behind the front contact: x min(box w, h) [map]
    # fusion (robust): each sighting weighted by its own uncertainty, along its ray (range) and
    # across it (bearing); a landmark is their robust information-weighted mean
    box_edge_px: float = field(default=2.5, metadata=param(
        "One standard deviation of a detected box's edge: the ground contact's range error grows "
        "with it as range^2 / (camera height x focal length), the bearing's as range / focal "
        'length.', 'px', (0.1, 50.0)))
    # the object's own extent, x min(box w, h): how far its centre may lie behind the front the
    # range found (the contact's centre offset is a guess at the object's depth), and beside
    # the ray through the box's centre (small: a box is centred on the object)
    shape_sigma_along_rel: float = 0.25
    shape_sigma_across_rel: float = 0.05
    point_depth_sigma_rel: float = 0.1  # range error of a depth from tracked points: x range
    fusion_outlier_sigmas: float = 2.0  # Cauchy scale of the fusion's residuals [std devs]


@dataclass(frozen=True)
class Observation:
    label: str
    class_id: int
    position: NDArray[np.float64]  # map frame
    n_points: int
    stamp_ns: int
    score: float
    box: tuple[float, float, float, float]
    # information along and across the ray (:func:`observation_information`); None: unweighted
    information: NDArray[np.float64] | None = None


@dataclass
class Landmark:
    id: int
    label: str
    class_id: int
    positions: deque[NDArray[np.float64]] = field(default_factory=lambda: deque(maxlen=60))
    count: int = 0
    first_frame: int = 0
    last_frame: int = 0
    frames: set[int] = field(default_factory=set)
    # per position, its sighting's information (a, b, ray): kept while every one has it
    informations: list[NDArray[np.float64]] = field(default_factory=list)
    outlier_sigmas: float = 2.0
    # the fused position, computed once per change (add, absorb): the mapper asks for it for
    # every pair of landmarks on every frame
    _estimate: NDArray[np.float64] | None = field(default=None, repr=False, compare=False)

    def add(self, position: NDArray[np.float64],
            information: NDArray[np.float64] | None = None) -> None:
        """One sighting; once ``positions`` is full, weighted sightings replace the least
        informative one (a near view is not pushed out by later far ones), unweighted ones the
        oldest."""
        weighted = information is not None and self.weighted
        full = self.positions.maxlen is not None and len(self.positions) == self.positions.maxlen
        if weighted and full:
            worst = int(np.argmin([i[1] for i in self.informations]))
            if self.informations[worst][1] >= information[1]:
                return
            del self.positions[worst]
            del self.informations[worst]
        self.positions.append(position)
        if weighted:
            self.informations.append(information)
        else:
            self.informations.clear()
        self._estimate = None

    def absorb(self, other: Landmark) -> None:
        """``other`` (the same object) becomes part of this landmark."""
        both = self.weighted and other.weighted
        for k, p in enumerate(other.positions):
            self.add(p, other.informations[k] if both else None)
        self.count += other.count
        self.frames |= other.frames
        self.first_frame = min(self.first_frame, other.first_frame)
        self._estimate = None

    @property
    def weighted(self) -> bool:
        """Every sighting so far came with its information."""
        return len(self.informations) == len(self.positions)

    @property
    def estimate(self) -> NDArray[np.float64]:
        if self._estimate is None:
            p = np.array(self.positions)
            if self.informations and self.weighted:
                self._estimate = fuse(p, np.array(self.informations), self.outlier_sigmas)
            else:
                self._estimate = np.median(p, axis=0)
        return self._estimate

    @property
    def spread(self) -> float:
        p = np.array(self.positions)
        return float(np.sqrt(((p - self.estimate) ** 2).sum(axis=1).mean())) \
            if len(p) > 1 else 0.0


def observation_information(det: Detection, position: NDArray[np.float64], n_points: int,
                            T_cam_map: NDArray[np.float64], camera: PinholeCamera,
                            camera_height: float | None, cfg: MapperConfig
                            ) -> NDArray[np.float64] | None:
    """How much a lifted sighting says, along its ray and across it: ``(a, b, rx, ry, rz)``
    with ``a`` = 1 / sigma_across^2, ``b`` = 1 / sigma_along^2 (map units^-2) and ``r`` the
    ray's unit vector (map frame). From the ground contact (``n_points`` 0) a box edge of
    ``box_edge_px`` moves the range by range^2 / (camera height x fy) of it: the error grows
    with the square of the range (0.13 m a pixel at 4 m for a 0.45 m camera and fy 265);
    from tracked points by ``point_depth_sigma_rel`` of it; both plus the object's own extent
    (the centre's offset from the box's ray). None where it cannot be told (no depth)."""
    pc = T_cam_map[:3, :3] @ position + T_cam_map[:3, 3]
    d = float(np.linalg.norm(pc))
    if not d > 0 or not np.isfinite(d):
        return None
    x1, y1, x2, y2 = det.bbox.corners
    size = min((x2 - x1) / camera.fx, (y2 - y1) / camera.fy) * d  # the box's smaller side
    if n_points == 0 and camera_height is not None and camera_height > 0:
        along = cfg.box_edge_px * d * d / (camera_height * camera.fy)
    else:
        along = cfg.point_depth_sigma_rel * d
    across = cfg.box_edge_px * d / camera.fx
    ray = T_cam_map[:3, :3].T @ (pc / d)
    return np.array([1.0 / (across ** 2 + (cfg.shape_sigma_across_rel * size) ** 2),
                     1.0 / (along ** 2 + (cfg.shape_sigma_along_rel * size) ** 2), *ray])


def fuse(positions: NDArray[np.float64], informations: NDArray[np.float64],
         outlier_sigmas: float = 2.0, iterations: int = 4) -> NDArray[np.float64]:
    """The robust information-weighted mean of sightings ``(K, 3)`` with their
    :func:`observation_information` ``(K, 5)``: each pulls along its ray with its range's
    weight and across it with its bearing's, so that sightings from several directions meet
    where their bearings cross (a range bias of the ground contact cancels out); Cauchy
    weights on the Mahalanobis residuals (scale ``outlier_sigmas``), from the median."""
    a, b, r = informations[:, 0], informations[:, 1], informations[:, 2:5]
    # per sighting W = a I + (b - a) r r^T
    W = a[:, None, None] * np.eye(3) + (b - a)[:, None, None] * r[:, :, None] * r[:, None, :]
    p = np.median(positions, axis=0)
    for _ in range(iterations):
        e = positions - p
        m2 = np.einsum('ki,kij,kj->k', e, W, e)
        w = 1.0 / (1.0 + m2 / outlier_sigmas ** 2)
        H = np.einsum('k,kij->ij', w, W)
        g = np.einsum('k,kij,kj->i', w, W, positions)
        try:
            p = np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            break
    return p


def _plane_normal(points: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The unit normal (z >= 0) of the least-squares plane through ``points`` (K, 3), None
    when they lie on a line."""
    _, sv, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    if sv[1] < 1e-9:
        return None
    return vt[2] if vt[2, 2] > 0 else -vt[2]


def _inside(uv: NDArray[np.float64], box: tuple[float, float, float, float]) -> NDArray[np.bool_]:
    x1, y1, x2, y2 = box
    return (uv[:, 0] >= x1) & (uv[:, 0] <= x2) & (uv[:, 1] >= y1) & (uv[:, 1] <= y2)


def lift_paper(det: Detection, xyz: NDArray[np.float64], uv: NDArray[np.float64],
               cfg: MapperConfig) -> NDArray[np.float64] | None:
    """The paper's lifting: mean of the points inside the box near its upper-middle point."""
    if det.truncated:
        return None
    box = det.bbox.corners
    inside = _inside(uv, box)
    if not inside.any():
        return None
    top_mid = np.array([det.bbox.center_x, box[1]])
    d = np.linalg.norm(uv[inside] - top_mid, axis=1)
    near = d <= cfg.paper_pixel_threshold
    if not near.any():
        return None
    return xyz[inside][near].mean(axis=0)


def ground_contact_depth(det: Detection, T_cam_map: NDArray[np.float64],
                         floor: NDArray[np.float64], camera: PinholeCamera,
                         min_rows_px: float = 8.0) -> float | None:
    """Depth (camera z, map units) at which the ray through the middle of the box's bottom edge
    meets the floor plane ``floor`` = (n, o) with n . X + o = 0 (map frame, n up); None when that
    ray does not point down at the floor by at least ``min_rows_px`` rows."""
    K = camera.K
    x1, _, x2, y2 = det.bbox.corners
    ray_cam = np.array([(0.5 * (x1 + x2) - K[0, 2]) / K[0, 0], (y2 - K[1, 2]) / K[1, 1], 1.0])
    R_map_cam = T_cam_map[:3, :3].T
    centre = -R_map_cam @ T_cam_map[:3, 3]
    n, o = np.asarray(floor[:3]), float(floor[3])
    height = float(n @ centre + o)  # the camera above the floor
    down = -float(n @ (R_map_cam @ ray_cam))  # towards the floor per unit of depth
    if not height > 0 or down * K[1, 1] < min_rows_px:
        return None
    return height / down


def lift_robust(det: Detection, xyz: NDArray[np.float64], uv: NDArray[np.float64],
                T_cam_map: NDArray[np.float64], cfg: MapperConfig, camera: PinholeCamera,
                floor: NDArray[np.float64] | None = None
                ) -> tuple[NDArray[np.float64], int] | None:
    """Points inside the shrunk box, the nearest depth cluster (background seen through the box
    rejected), its median depth, and the object centre on the box-centre ray behind it; with
    the ``floor`` plane (n . X + o = 0, map frame) the ground contact bounds that depth (module
    docstring).

    Returns the position and the number of points used (0: from the ground contact alone)."""
    if det.truncated:
        return None
    contact = None
    if cfg.ground_contact and floor is not None:
        contact = ground_contact_depth(det, T_cam_map, floor, camera, max(
            cfg.min_contact_rows_px, cfg.box_edge_px / cfg.max_range_error_rel))
    front, n = _front_depth(det, xyz, uv, T_cam_map, cfg, cfg.box_shrink, cfg.upper_fraction)
    if contact is not None and (front is None or front > cfg.elevated_ratio * contact):
        front, n = contact, 0  # on the floor: its points, if any, are no nearer than its foot
    if front is None:
        # no ground contact (a TV on the wall) and too few points in the shrunk upper box (a
        # screen has no texture): the points of the whole box, its frame and the wall around it
        front, n = _front_depth(det, xyz, uv, T_cam_map, cfg, shrink=0.0, upper=1.0)
    if front is None:
        return None
    x1, y1, x2, y2 = det.bbox.corners
    K = camera.K
    w_m = (x2 - x1) * front / K[0, 0]
    h_m = (y2 - y1) * front / K[1, 1]
    factor = cfg.contact_centre_factor if n == 0 else cfg.centre_depth_factor
    d = front + factor * min(w_m, h_m)
    ray = np.array([(det.bbox.center_x - K[0, 2]) / K[0, 0],
                    (det.bbox.center_y - K[1, 2]) / K[1, 1], 1.0]) * d
    T_map_cam = np.linalg.inv(T_cam_map)
    return T_map_cam[:3, :3] @ ray + T_map_cam[:3, 3], n


def _front_depth(det: Detection, xyz: NDArray[np.float64], uv: NDArray[np.float64],
                 T_cam_map: NDArray[np.float64], cfg: MapperConfig, shrink: float, upper: float
                 ) -> tuple[float | None, int]:
    """Median depth of the nearest depth cluster of the points in the box shrunk by ``shrink``
    of its size on each side, down to ``upper`` of its height."""
    x1, y1, x2, y2 = det.bbox.corners
    sx, sy = shrink * (x2 - x1), shrink * (y2 - y1)
    # the upper part of the box: its bottom holds the floor in front of and under the object
    bottom = y1 + upper * (y2 - y1)
    inside = _inside(uv, (x1 + sx, y1 + sy, x2 - sx, min(y2 - sy, bottom)))
    if inside.sum() < cfg.min_points:
        return None, 0
    depth = xyz[inside] @ T_cam_map[2, :3] + T_cam_map[2, 3]
    depth = depth[depth > 0]
    if len(depth) < cfg.min_points:
        return None, 0
    # the nearest depth cluster of at least min_points points: the sorted depths split at
    # every large relative gap (background seen through a chair's back is behind it; a
    # point or two in front of it, or points that agree on no depth -- triangulated on the
    # short baseline of a turn on the spot -- make no cluster: no depth from the points)
    d = np.sort(depth)
    gaps = np.flatnonzero(d[1:] / np.maximum(d[:-1], 1e-12) > cfg.depth_cluster_ratio) + 1
    edges = np.concatenate([[0], gaps, [len(d)]])
    for lo, hi in zip(edges[:-1], edges[1:]):
        if hi - lo >= cfg.min_points:
            return float(np.median(d[lo:hi])), int(hi - lo)
    return None, 0


class SemanticMapper:
    """Fuses per-frame detections into object landmarks (see the module docstring)."""

    def __init__(self, camera: PinholeCamera, config: MapperConfig | None = None,
                 up_in_camera: NDArray[np.float64] | None = None) -> None:
        """``up_in_camera``: the floor's normal in the camera's optical frame, where the camera
        is fixed on a base that stands on the floor (``CameraMount.up_in_camera``): the floor's
        orientation is then the camera's and only its distance is fitted to the points (a plane
        fitted to one frame's few floor points tilts by 0.5-3 deg, and at 10 camera heights a
        degree of tilt moves a ground contact by 17 % of its range). None (a hand-held camera):
        the whole plane is fitted."""
        self.cfg = config or MapperConfig()
        self.up_in_camera = None if up_in_camera is None else \
            np.asarray(up_in_camera, dtype=np.float64) / np.linalg.norm(up_in_camera)
        self._mount_angles: deque[float] = deque(maxlen=50)
        self._mount_warned = False
        if self.cfg.lifting not in ('robust', 'paper') or self.cfg.fusion not in ('robust',
                                                                                  'paper'):
            raise ValueError('lifting and fusion must be robust or paper')
        self.camera = camera
        self.stats = {'frames': 0, 'detections': 0, 'lifted': 0, 'dropped_truncated': 0,
                      'dropped_no_points': 0, 'dropped_far': 0, 'dropped_bad_input': 0,
                      'culled': 0, 'resets': 0}
        self._clear()

    def reset(self) -> None:
        """Forget every landmark and the floor (the SLAM front-end started a new map)."""
        self._clear()
        self.stats['resets'] += 1

    def _clear(self) -> None:
        self.landmarks: list[Landmark] = []
        self._next_id = 0
        self.frame = 0
        self.scene_depth = 1.0
        self.floor: NDArray[np.float64] | None = None  # (nx, ny, nz, o): n.X + o = 0, n up
        self.camera_height: float | None = None  # the camera above that floor [map units]
        self._floor_rejected = 0
        self.last_sightings: list[Observation] = []  # the last frame's (update's answer)

    # ------------------------------------------------------------------ per frame
    def update(self, T_map_cam: NDArray[np.float64], xyz: NDArray[np.float64],
               uv: NDArray[np.float64], detections: DetectionArray) -> list[Observation]:
        """One synchronised frame: camera pose, its tracked points, its detections."""
        cfg = self.cfg
        self.frame += 1
        self.stats['frames'] += 1
        self.last_sightings = []
        T = np.asarray(T_map_cam, dtype=np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            self.stats['dropped_bad_input'] += 1
            LOG.warning('mapper: non-finite camera pose, frame dropped')
            return []
        xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        good = np.isfinite(xyz).all(axis=1) & np.isfinite(uv).all(axis=1)
        if not good.all():
            self.stats['dropped_bad_input'] += int((~good).sum())
        xyz, uv = xyz[good], uv[good]
        T_cam_map = np.linalg.inv(T)
        if len(xyz):
            depth = xyz @ T_cam_map[2, :3] + T_cam_map[2, 3]
            pos = depth[depth > 0]
            if len(pos):
                self.scene_depth = 0.9 * self.scene_depth + 0.1 * float(np.median(pos)) \
                    if self.stats['frames'] > 1 else float(np.median(pos))
            self._update_floor(T, xyz, uv)
        dets = [d for d in detections.detections if d.score >= cfg.min_score]
        if len(dets) > cfg.max_detections_per_frame:
            LOG.warning('mapper: %d detections in one frame, keeping the best %d', len(dets),
                        cfg.max_detections_per_frame)
            self.stats['dropped_bad_input'] += len(dets) - cfg.max_detections_per_frame
            dets = sorted(dets, key=lambda d: -d.score)[:cfg.max_detections_per_frame]
        obs = []
        for d in dets:
            self.stats['detections'] += 1
            if d.bbox.size_x <= 1 or d.bbox.size_y <= 1:
                self.stats['dropped_bad_input'] += 1
                continue
            if d.truncated:
                self.stats['dropped_truncated'] += 1
                continue
            if cfg.lifting == 'paper':
                p = lift_paper(d, xyz, uv, cfg)
                n = 1
            else:
                r = lift_robust(d, xyz, uv, T_cam_map, cfg, self.camera, self.floor)
                p, n = (None, 0) if r is None else r
            if p is None:
                self.stats['dropped_no_points'] += 1
                continue
            if cfg.lifting == 'robust' and n > 0 and self._too_far(p, T):
                self.stats['dropped_far'] += 1
                continue
            self.stats['lifted'] += 1
            info = None if cfg.fusion != 'robust' else observation_information(
                d, p, n, T_cam_map, self.camera, self.camera_height, cfg)
            obs.append(Observation(d.label, d.class_id, p, n, detections.stamp_ns, d.score,
                                   d.bbox.corners, info))
        for o in obs:
            self._associate(o, T_cam_map)
        self._cull()
        self.last_sightings = obs
        return obs

    def max_range(self) -> float | None:
        """The farthest a sighting may be (map units, in the floor plane;
        ``max_range_error_rel``), None while the floor is unknown."""
        if self.camera_height is None or not self.camera_height > 0:
            return None
        cfg = self.cfg
        return cfg.max_range_error_rel * self.camera.fy * self.camera_height / cfg.box_edge_px

    def _too_far(self, position: NDArray[np.float64], T_map_cam: NDArray[np.float64]) -> bool:
        limit = self.max_range()
        return limit is not None and \
            float(np.linalg.norm(position[:2] - T_map_cam[:2, 3])) > limit

    def _update_floor(self, T_map_cam: NDArray[np.float64], xyz: NDArray[np.float64],
                      uv: NDArray[np.float64]) -> None:
        """Track the floor plane (map frame) from the tracked points well below the horizon: a
        least-squares plane through those that agree on one height, accepted when it is near
        horizontal (with ``up_in_camera``: only its distance, :meth:`_floor_below_camera`). A
        slow filter: it follows the slow scale and tilt drift of monocular SLAM, not one
        frame's outliers."""
        cfg = self.cfg
        if not cfg.ground_contact:
            return
        low = uv[:, 1] > self.camera.K[1, 2] + cfg.floor_rows_below_px
        if low.sum() < cfg.floor_min_points:
            return
        pts = xyz[low]
        h = T_map_cam[2, 3] - pts[:, 2]
        # the floor is the lowest surface in view: centre the band on the upper quartile of the
        # heights below the camera, so that seats, shelves and table tops low in the image do
        # not pull it up
        ref = float(np.percentile(h, 75))
        if not ref > 0:
            return
        band = np.abs(h - ref) < cfg.floor_max_iqr_rel * ref
        if band.sum() < cfg.floor_min_points:
            return
        q = pts[band]
        if self.up_in_camera is not None:
            self._floor_below_camera(T_map_cam, q)
            return
        n = _plane_normal(q)
        if n is None or n[2] < math.cos(math.radians(10.0)):
            return
        plane = np.append(n, -float(n @ q.mean(axis=0)))  # n . X + o = 0 on the floor, n up
        height = float(n @ T_map_cam[:3, 3] + plane[3])
        if self._odd_height(height) == 'skip':
            return
        self.floor = plane if self.floor is None else 0.8 * self.floor + 0.2 * plane
        self.floor /= np.linalg.norm(self.floor[:3])
        self.camera_height = float(self.floor[:3] @ T_map_cam[:3, 3] + self.floor[3])

    def _floor_below_camera(self, T_map_cam: NDArray[np.float64], q: NDArray[np.float64]
                            ) -> None:
        """The floor at the camera's orientation (``up_in_camera``), its distance the median
        of the floor points' ``q`` heights below the camera along that normal, filtered as the
        fitted plane's."""
        n = T_map_cam[:3, :3] @ self.up_in_camera
        self._check_mount(n, q)
        centre = T_map_cam[:3, 3]
        height = float(np.median((centre - q) @ n))
        if not height > 0:
            return
        odd = self._odd_height(height)
        if odd == 'skip':
            return
        if odd == 'restart':
            self.camera_height = None
        self.camera_height = height if self.camera_height is None else \
            0.8 * self.camera_height + 0.2 * height
        self.floor = np.append(n, self.camera_height - float(n @ centre))

    def _odd_height(self, height: float) -> str:
        """One frame's camera height against the filtered one: 'skip' (more than 30 % off,
        one frame's odd floor), 'restart' (so for 20 frames in a row: start again) or 'ok'."""
        if self.camera_height is not None and abs(height / self.camera_height - 1.0) > 0.3:
            self._floor_rejected += 1
            if self._floor_rejected < 20:
                return 'skip'
            self._floor_rejected = 0
            return 'restart'
        self._floor_rejected = 0
        return 'ok'

    def _check_mount(self, n: NDArray[np.float64], q: NDArray[np.float64]) -> None:
        """Compare the mount's floor normal with a plane fitted to the floor points: over 50
        frames, a median of more than 5 deg apart (one frame's fit scatters 0.5-3 deg) says the
        mount is wrong (camera_pitch_deg): logged once, kept in ``stats``."""
        fitted = _plane_normal(q)
        if fitted is None:
            return
        self._mount_angles.append(math.degrees(math.acos(min(1.0, abs(float(fitted @ n))))))
        if len(self._mount_angles) == self._mount_angles.maxlen:
            off = float(np.median(self._mount_angles))
            self.stats['floor_vs_mount_deg'] = round(off, 2)
            if off > 5.0 and not self._mount_warned:
                self._mount_warned = True
                LOG.warning('mapper: the floor seen is %.1f deg off the one the camera mount '
                            'gives: check camera_pitch_deg (ground contacts use the mount)', off)

    def metric_scale(self, camera_height_m: float) -> float | None:
        """Metres per map unit near the camera, from its known mounting height above the floor
        and the floor plane (None until the floor has been seen). Local: it follows the scale
        drift of monocular SLAM, unlike a whole-run odometry estimate."""
        if not camera_height_m > 0 or self.camera_height is None or not self.camera_height > 0:
            return None
        return camera_height_m / self.camera_height

    def live_scale(self, odometry_m_per_unit: float | None, camera_height_m: float
                   ) -> tuple[float | None, str]:
        """The map's metres per unit and where they come from: wheel odometry (through SLAM)
        once known, until then the floor (:meth:`metric_scale`)."""
        if odometry_m_per_unit:
            return odometry_m_per_unit, 'odometry'
        return self.metric_scale(camera_height_m), 'floor'

    def _associate(self, o: Observation, T_cam_map: NDArray[np.float64]) -> None:
        cfg = self.cfg
        gate = cfg.gate_rel * self.scene_depth
        best, best_d = None, math.inf
        for lm in self.landmarks:
            if lm.label != o.label:
                continue
            d = float(np.linalg.norm(lm.estimate - o.position))
            limit = gate
            if cfg.fusion == 'robust' and not cfg.unique_labels_only:
                # a landmark that projects into the box may be further away (depth noise)
                pc = T_cam_map[:3, :3] @ lm.estimate + T_cam_map[:3, 3]
                if pc[2] > 0:
                    u, v = self.camera.project(pc[None])[0]
                    x1, y1, x2, y2 = o.box
                    if x1 <= u <= x2 and y1 <= v <= y2:
                        limit = 2.0 * gate
            if cfg.unique_labels_only:
                limit = max(limit, 3.0 * gate)
            if d < limit and d < best_d:
                best, best_d = lm, d
        if best is None:
            lm = Landmark(self._next_id, o.label, o.class_id,
                          deque(maxlen=cfg.max_observations), first_frame=self.frame,
                          outlier_sigmas=cfg.fusion_outlier_sigmas)
            self._next_id += 1
            self.landmarks.append(lm)
            best = lm
        if self.frame not in best.frames:
            best.count += 1
            best.frames.add(self.frame)
        if cfg.fusion == 'paper' and best.positions:
            best.last_frame = self.frame
            return  # the paper keeps the first position of an object
        best.add(o.position, o.information)
        best.last_frame = self.frame

    def _cull(self) -> None:
        cfg = self.cfg
        keep = []
        for lm in self.landmarks:
            young = self.frame - lm.first_frame < cfg.cull_after_frames
            if lm.count < cfg.promote_after and not young:
                self.stats['culled'] += 1
                continue
            if lm.count >= cfg.promote_after and lm.spread > cfg.max_spread_rel * \
                    self.scene_depth * 2.0:
                self.stats['culled'] += 1
                continue
            keep.append(lm)
        self.landmarks = keep
        if cfg.fusion == 'robust':
            self._merge()

    def _merge(self) -> None:
        """Two promoted landmarks of one label that converged onto one place become one."""
        gate = 0.5 * self.cfg.gate_rel * self.scene_depth
        merged = True
        while merged:
            merged = False
            for i, a in enumerate(self.landmarks):
                for b in self.landmarks[i + 1:]:
                    if a.label == b.label and np.linalg.norm(a.estimate - b.estimate) < gate:
                        a.absorb(b)
                        self.landmarks.remove(b)
                        merged = True
                        break
                if merged:
                    break

    # ------------------------------------------------------------------ results
    def objects(self, promoted_only: bool = True) -> tuple[MapObject, ...]:
        cfg = self.cfg
        lms = [(lm, lm.estimate) for lm in self.landmarks
               if not promoted_only or lm.count >= cfg.promote_after]
        if promoted_only and cfg.fusion == 'robust' and cfg.shadow_ratio > 0:
            reach = 2.0 * cfg.gate_rel * self.scene_depth
            lms = [(a, ea) for a, ea in lms if not any(
                b.label == a.label and b.count >= cfg.shadow_ratio * a.count and
                np.linalg.norm(ea - eb) < reach for b, eb in lms)]
        out = []
        for lm, e in lms:
            out.append(MapObject(lm.id, lm.label, lm.class_id, (float(e[0]), float(e[1]),
                                                                 float(e[2])),
                                 lm.count, lm.spread))
        return tuple(out)


class StampSync:
    """Matches pose, tracked points and detections by image stamp (no message_filters here).

    Each stream keeps at most ``depth`` entries; an entry older than ``max_age_ns`` behind the
    newest stamp seen ages out and is counted in ``expired``.
    """

    KINDS = ('pose', 'points', 'detections')

    def __init__(self, depth: int = 30, max_age_ns: int = 3_000_000_000) -> None:
        self.depth = depth
        self.max_age_ns = max_age_ns
        self.buffers: dict[str, dict[int, object]] = {k: {} for k in self.KINDS}
        self.expired = {k: 0 for k in self.KINDS}
        self.matched = 0
        self.newest = 0

    def push(self, kind: str, stamp_ns: int, payload: object) -> tuple[int, dict[str, object]] | None:
        if kind not in self.buffers:
            raise ValueError(f'unknown stream {kind!r}')
        self.newest = max(self.newest, stamp_ns)
        buf = self.buffers[kind]
        buf[stamp_ns] = payload
        self._expire()
        if all(stamp_ns in self.buffers[k] for k in self.KINDS):
            out = {k: self.buffers[k].pop(stamp_ns) for k in self.KINDS}
            self.matched += 1
            return stamp_ns, out
        return None

    def _expire(self) -> None:
        for kind, buf in self.buffers.items():
            for t in [t for t in buf if self.newest - t > self.max_age_ns]:
                del buf[t]
                self.expired[kind] += 1
            while len(buf) > self.depth:
                del buf[min(buf)]
                self.expired[kind] += 1
