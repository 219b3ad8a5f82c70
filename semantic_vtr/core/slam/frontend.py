"""Monocular SLAM front-end: KLT tracking, two-view initialisation, PnP tracking, keyframes,
triangulation, windowed bundle adjustment, culling, relocalisation after tracking loss, and
with wheel odometry a bridge over a longer loss: the pose is dead-reckoned from the last
tracked one and a new two-view initialisation is placed there, in the same map and scale (a
new segment of keyframes), so that what was built before (the objects) stays valid; and an
initialisation from the odometry's relative pose when the homography explains the image motion
(the slow turning arc of a repeat's search).

Internally poses are world->camera transforms ``T_cw`` in the first camera's optical frame
(``c0``). Outputs are expressed in ``slam_map``: gravity aligned (z up, x along the first
camera's forward direction, origin at the first camera centre), using the configured camera
pitch (a level camera on a ground robot: pitch 0). The scale is arbitrary (median scene depth of
the initialisation = 1) until wheel odometry gives metres per map unit.
"""
from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
import enum
import logging
import math
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.geometry import camera_position_from_base, wrap_angle
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.params import group, param
from semantic_vtr.core.slam.bundle import bundle_adjust

__all__ = ['SlamState', 'SlamConfig', 'SlamFrame', 'MonoSlam', 'T_map_c0', 'free_ahead_m']

LOG = logging.getLogger(__name__)


class SlamState(str, enum.Enum):
    INITIALISING = 'INITIALISING'
    TRACKING = 'TRACKING'
    LOST = 'LOST'
    RELOCALISED = 'RELOCALISED'


@dataclass(frozen=True)
class SlamConfig:
    """Front-end settings (``slam_frontend`` parameters)."""

    max_features: int = field(default=500, metadata=param('Tracked features.', '',
                                                          (50, 5000)))
    min_feature_distance_px: int = 12
    feature_quality: float = 0.005
    klt_window_px: int = 21
    klt_levels: int = 3
    klt_fb_max_px: float = 1.0  # forward-backward consistency
    init_min_parallax_px: float = 14.0  # median flow from the reference frame
    init_min_points: int = 60
    init_max_frames: int = 60  # give the reference frame up after this many frames
    init_min_parallax_deg: float = 1.0
    homography_ratio: float = 0.45  # prefer H above this score share (ORB-SLAM rule)
    pnp_reprojection_px: float = 3.0
    min_tracking_inliers: int = 20
    keyframe_max_frames: int = 12
    keyframe_min_ratio: float = 0.65  # tracked map points vs the last keyframe
    keyframe_translation_rel: float = 0.08  # baseline / median depth
    keyframe_rotation_deg: float = 12.0
    triangulation_min_parallax_deg: float = 1.0
    max_reprojection_px: float = 2.5
    ba_window: int = 7
    ba_fixed: int = 2
    ba_iterations: int = 10  # Levenberg-Marquardt iterations per keyframe
    # with wheel odometry: keyframe baselines held to the odometry distance over the metric
    # scale in the bundle adjustment (a 10 % scale error costs this x 0.1 px); 0: off
    odometry_baseline_weight_px: float = 20.0
    odometry_min_baseline_m: float = 0.1
    # the camera on the base: the optical centre ahead of the odometry frame's origin
    # (base_link; with an odometry heading the scale is measured on the camera's own path, on
    # an arc it is longer) and its pitch (the map's gravity alignment)
    mount: CameraMount = field(default_factory=CameraMount, metadata=group())
    lost_frames_before_reset: int = 50
    # with a metric scale and the odometry heading: after this many lost frames the map is
    # not started anew but continued from the dead-reckoned pose (0: never); a search arc
    # that turns to a blank wall otherwise loses every object the repeat map held
    odometry_bridge_after_frames: int = field(default=20, metadata=param(
        'Lost this many frames with odometry: continue the map from the dead-reckoned pose '
        'instead of starting a new one (0: never).', 'frames', (0, 100000)))
    # with a metric scale and the odometry heading: over the last odometry_check_m of the
    # wheels' travel (or odometry_check_turn_rad of turning) the keyframes must have moved as
    # the wheels say, within odometry_check_tol_m + odometry_check_rel of the distance and
    # odometry_check_tol_rad + odometry_check_rel of the turn; else the map is continued from
    # the odometry (a bridge from the last keyframe that agreed). A segment whose depths were
    # wrong tracked on steadily -- steps a third of the wheels' -- and the relocalised pose
    # drifted 0.9 m in 7 s (generated world 4); healthy tracking agrees to < 1 deg and a few
    # mm a keyframe. 0: no check.
    odometry_check_m: float = 0.3
    odometry_check_turn_rad: float = math.radians(30.0)
    odometry_check_tol_m: float = 0.04
    odometry_check_tol_rad: float = math.radians(4.0)
    odometry_check_rel: float = 0.15
    relocalisation_keyframes: int = 30
    # a pose from PnP must be plausible for a camera on a ground robot: the inlier points in
    # front of it, the camera level like the keyframes (it turns about the vertical only), near
    # the map (relocalisation) and not jumping (tracking); EPnP can return a degenerate pose
    # with many "inliers" far away
    max_tilt_change_deg: float = 15.0
    max_relocalisation_distance_rel: float = 3.0  # x median scene depth from a keyframe
    max_step_rel: float = 0.5  # translation per frame while tracking, x median scene depth
    undistort: bool = True  # remap images of a camera with distortion coefficients


@dataclass
class SlamFrame:
    """The front-end's answer for one image."""

    stamp_ns: int
    state: SlamState
    T_map_cam: NDArray[np.float64] | None  # camera optical frame in slam_map (4x4)
    points_xyz: NDArray[np.float64]  # tracked map points in slam_map (N, 3)
    points_uv: NDArray[np.float64]  # their pixels in this image (N, 2)
    point_ids: NDArray[np.int64]  # (N,)
    inliers: int = 0
    keyframe: bool = False
    message: str = ''
    latency_ms: float = 0.0
    map_id: int = 0  # which map the pose is in: +1 each time the front-end starts a new one
    # (left - right) / all of the image features it tracks in this image, in [-1, 1]: where
    # the texture is (a search that turns toward it keeps SLAM tracking); 0 without features
    feature_balance: float = 0.0


def free_ahead_m(frame: SlamFrame, metric_scale: float | None,
                 camera_height_m: float | None = None, obstacle_min_height_m: float = 0.15,
                 half_width_m: float = 0.3, half_angle_rad: float = math.radians(15.0),
                 percentile: float = 20.0) -> float | None:
    """How far the robot could drive straight on [m]: a low percentile of the depths of the
    tracked points ahead that are not the floor, within a corridor ``half_width_m`` wide near
    the camera and ``half_angle_rad`` wide far from it. Not the floor: with the camera's height
    above the floor known, higher than ``obstacle_min_height_m`` above it (a laptop or a bottle
    on the floor counts); else within ``obstacle_min_height_m`` below the camera. None without
    a pose, a metric scale or 5 such points (a blank wall)."""
    floor_below_m = camera_height_m - obstacle_min_height_m \
        if camera_height_m and camera_height_m > 2.0 * obstacle_min_height_m \
        else obstacle_min_height_m
    if not metric_scale or frame.T_map_cam is None or len(frame.points_xyz) < 5:
        return None
    rel = (frame.points_xyz - frame.T_map_cam[:3, 3]) * metric_scale
    z = rel @ frame.T_map_cam[:3, 2]
    x = rel @ frame.T_map_cam[:3, 0]
    keep = (z > 0) & (rel[:, 2] >= -floor_below_m) & \
        (np.abs(x) < np.maximum(half_width_m, z * math.tan(half_angle_rad)))
    return float(np.percentile(z[keep], percentile)) if keep.sum() >= 5 else None


def T_map_c0(pitch_rad: float) -> NDArray[np.float64]:  # noqa: N802
    """slam_map <- first camera optical frame (x fwd, y left, z up <- x right, y down, z fwd)."""
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    T = np.eye(4)
    T[:3, :3] = pitch @ R
    return T


@dataclass
class _Keyframe:
    index: int
    stamp_ns: int
    T_cw: NDArray[np.float64]
    obs_ids: NDArray[np.int64]
    obs_uv: NDArray[np.float64]
    kp_uv: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    kp_ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    descriptors: NDArray[np.uint8] | None = None
    odom_xy: tuple[float, float] | None = None
    base_odom: tuple[float, float, float] | None = None  # the base (x, y, yaw) then


@dataclass
class _PendingAdjustment:
    """A keyframe's bundle adjustment under way: its window, the map points it refines and
    the frames tracked since it started (on the map as it was)."""

    window: list[_Keyframe]
    point_ids: NDArray[np.int64]  # the map points it refines
    obs_point: NDArray[np.int64]  # per observation, its point's index in point_ids
    result: Future  # of bundle_adjust's (poses, points, per-observation errors)
    frames: int = 0


def _inv(T: NDArray[np.float64]) -> NDArray[np.float64]:
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def _floor_heading(M_map_cam: NDArray[np.float64]) -> float:
    """The camera's optical axis on the floor: its heading in ``slam_map`` (z up)."""
    return math.atan2(M_map_cam[1, 2], M_map_cam[0, 2])


def _moved(T_a: NDArray[np.float64], odom_a: tuple[float, float, float],
           odom_b: tuple[float, float, float], metres_per_unit: float,
           T_map_c0: NDArray[np.float64], camera_forward_m: float) -> NDArray[np.float64]:
    """``T_cw`` of camera b: camera a (``T_a``, in the c0 frame) moved as the base moved
    from odometry pose a to b (the camera turns about the map's vertical with the base; its
    optical centre is ``camera_forward_m`` ahead of the base)."""
    pa = np.array(camera_position_from_base(odom_a, camera_forward_m))
    pb = np.array(camera_position_from_base(odom_b, camera_forward_m))
    c, s = math.cos(odom_a[2]), math.sin(odom_a[2])
    d = np.array([c * (pb[0] - pa[0]) + s * (pb[1] - pa[1]),  # forward, left at a [m]
                  -s * (pb[0] - pa[0]) + c * (pb[1] - pa[1])])
    turn = float(wrap_angle(odom_b[2] - odom_a[2]))
    M = T_map_c0 @ _inv(T_a)  # camera a in slam_map (z up)
    heading = _floor_heading(M)
    ch, sh = math.cos(heading), math.sin(heading)
    ct, st = math.cos(turn), math.sin(turn)
    M_b = np.eye(4)
    M_b[:3, :3] = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]]) @ M[:3, :3]
    M_b[:3, 3] = M[:3, 3]
    M_b[:2, 3] += np.array([[ch, -sh], [sh, ch]]) @ d / metres_per_unit
    return _inv(M_b) @ T_map_c0


class MonoSlam:
    """Feed it gray images in time order with :meth:`process`, and :meth:`finish` after each
    frame's pose has gone out.

    ``background``: a keyframe's bundle adjustment runs in a thread of its own while the next
    frames are tracked on the map as it was; its result is applied at the first
    :meth:`finish` after it is done, the current pose moved with the keyframe's correction
    (waited for before the next keyframe, a relocalisation or an initialisation). Without it
    (the default) the adjustment is done in :meth:`finish`, before the next frame: the result
    does not depend on timing."""

    def __init__(self, camera: PinholeCamera, config: SlamConfig | None = None,
                 background: bool = False) -> None:
        self.cfg = config or SlamConfig()
        self._executor = ThreadPoolExecutor(1, thread_name_prefix='slam_ba') \
            if background else None
        self.late_adjustments = 0  # applied after frames were tracked on the map before it
        self.camera = camera
        self.K = camera.K
        self.T_map_c0 = T_map_c0(self.cfg.mount.pitch_rad)
        self._orb = cv2.ORB_create(nfeatures=1000)
        self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self._undistort_maps = None
        if self.cfg.undistort and camera.has_distortion:
            if camera.distortion_model not in ('plumb_bob', 'rational_polynomial'):
                raise ValueError(f'cannot undistort the {camera.distortion_model!r} model')
            self._undistort_maps = cv2.initUndistortRectifyMap(
                self.K, np.asarray(camera.distortion, dtype=np.float64), None, self.K,
                (camera.width, camera.height), cv2.CV_16SC2)
        self.map_id = -1
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Start a new map (a new ``map_id``): poses after it are in another frame."""
        self.map_id += 1
        self.state = SlamState.INITIALISING
        self.prev_gray: NDArray[np.uint8] | None = None
        self.pts = np.zeros((0, 2), np.float32)  # current track positions
        self.mp = np.zeros(0, np.int64)  # map point id per track (-1: none)
        self.kf_of = np.zeros(0, np.int64)  # keyframe where the track started (-1: reference)
        self.uv0 = np.zeros((0, 2), np.float32)  # track position at that keyframe / reference
        self.map_xyz = np.zeros((0, 3))
        self.map_alive = np.zeros(0, bool)
        self.map_nobs = np.zeros(0, np.int64)
        self.keyframes: list[_Keyframe] = []
        self.T_cw = np.eye(4)
        self.velocity = np.eye(4)  # T_cw(k) @ inv(T_cw(k-1))
        self.frames_since_kf = 0
        self.ref_gray: NDArray[np.uint8] | None = None
        self.ref_frames = 0
        self.lost_frames = 0
        self.frame_index = 0
        self.last_kf_tracked = 0
        self.median_depth = 1.0
        self.last_odom: tuple[float, float] | None = None
        self.last_base_odom: tuple[float, float, float] | None = None  # base (x, y, yaw)
        # the last tracked T_cw and the base odometry then: the dead reckoning's anchor
        self._anchor: tuple[NDArray[np.float64], tuple[float, float, float]] | None = None
        self._bridge_ref: NDArray[np.float64] | None = None  # dead-reckoned reference T_cw
        self._bridging = False  # initialising a new segment of this map from odometry
        self._segment_start = 0  # first keyframe of the current segment (the BA window's floor)
        self.bridges = 0
        self.metric_scale: float | None = None
        self._baseline_scale: float | None = None  # the first metric scale, held by the BA
        # a tracked frame that makes a keyframe (its image, stamp) until finish() adds it
        self._pending_keyframe: tuple[NDArray[np.uint8], int] | None = None
        self._adjusting: _PendingAdjustment | None = None  # (one of the old map: dropped)
        self._keyframes_changed = False  # since finish() last said so
        self._note = ''  # what finish() found, for the next frame's message

    # ------------------------------------------------------------------ features
    def _detect(self, gray: NDArray[np.uint8], existing: NDArray[np.float32], n: int
                ) -> NDArray[np.float32]:
        if n <= 0:
            return np.zeros((0, 2), np.float32)
        mask = np.full(gray.shape, 255, np.uint8)
        r = self.cfg.min_feature_distance_px
        for x, y in existing.astype(int):
            cv2.circle(mask, (int(x), int(y)), r, 0, -1)
        corners = cv2.goodFeaturesToTrack(gray, maxCorners=n, qualityLevel=self.cfg.feature_quality,
                                          minDistance=r, mask=mask, blockSize=7)
        return np.zeros((0, 2), np.float32) if corners is None else corners.reshape(-1, 2)

    def _track(self, gray: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """KLT from the previous image with a forward-backward check; updates self.pts."""
        if len(self.pts) == 0 or self.prev_gray is None:
            return np.zeros(0, bool)
        p0 = self.pts.reshape(-1, 1, 2)
        lk = dict(winSize=(self.cfg.klt_window_px, self.cfg.klt_window_px),
                  maxLevel=self.cfg.klt_levels,
                  criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03))
        p1, st, _ = cv2.calcOpticalFlowPyrLK(self.prev_gray, gray, p0, None, **lk)
        pb, st2, _ = cv2.calcOpticalFlowPyrLK(gray, self.prev_gray, p1, None, **lk)
        fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
        h, w = gray.shape
        p1 = p1.reshape(-1, 2)
        ok = (st.reshape(-1) == 1) & (st2.reshape(-1) == 1) & (fb < self.cfg.klt_fb_max_px) & \
            (p1[:, 0] >= 0) & (p1[:, 1] >= 0) & (p1[:, 0] < w) & (p1[:, 1] < h)
        self.pts = p1
        return ok

    def _keep(self, ok: NDArray[np.bool_]) -> None:
        self.pts, self.mp, self.kf_of, self.uv0 = (self.pts[ok], self.mp[ok], self.kf_of[ok],
                                                   self.uv0[ok])

    def _add_tracks(self, new: NDArray[np.float32], kf: int) -> None:
        self.pts = np.vstack([self.pts, new]).astype(np.float32)
        self.mp = np.concatenate([self.mp, np.full(len(new), -1, np.int64)])
        self.kf_of = np.concatenate([self.kf_of, np.full(len(new), kf, np.int64)])
        self.uv0 = np.vstack([self.uv0, new]).astype(np.float32)

    def _new_points(self, xyz: NDArray[np.float64]) -> NDArray[np.int64]:
        start = len(self.map_xyz)
        self.map_xyz = np.vstack([self.map_xyz, xyz])
        self.map_alive = np.concatenate([self.map_alive, np.ones(len(xyz), bool)])
        self.map_nobs = np.concatenate([self.map_nobs, np.full(len(xyz), 2, np.int64)])
        return np.arange(start, start + len(xyz), dtype=np.int64)

    # ------------------------------------------------------------------ geometry helpers
    def _project(self, T_cw: NDArray[np.float64], X: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        pc = X @ T_cw[:3, :3].T + T_cw[:3, 3]
        z = pc[:, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            uv = np.stack([self.K[0, 0] * pc[:, 0] / z + self.K[0, 2],
                           self.K[1, 1] * pc[:, 1] / z + self.K[1, 2]], axis=1)
        return uv, z

    def _triangulate(self, T1: NDArray[np.float64], T2: NDArray[np.float64],
                     uv1: NDArray[np.float64], uv2: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Points from two views with cheirality, parallax and reprojection checks."""
        if len(uv1) == 0:
            return np.zeros((0, 3)), np.zeros(0, bool)
        P1 = self.K @ T1[:3]
        P2 = self.K @ T2[:3]
        Xh = cv2.triangulatePoints(P1, P2, uv1.T.astype(np.float64), uv2.T.astype(np.float64))
        with np.errstate(divide='ignore', invalid='ignore'):
            X = (Xh[:3] / Xh[3]).T
        good = np.isfinite(X).all(axis=1)
        X[~good] = 0.0
        p1, z1 = self._project(T1, X)
        p2, z2 = self._project(T2, X)
        e1 = np.linalg.norm(p1 - uv1, axis=1)
        e2 = np.linalg.norm(p2 - uv2, axis=1)
        c1 = _inv(T1)[:3, 3]
        c2 = _inv(T2)[:3, 3]
        r1, r2 = X - c1, X - c2
        cosang = (r1 * r2).sum(1) / np.maximum(np.linalg.norm(r1, axis=1) *
                                               np.linalg.norm(r2, axis=1), 1e-12)
        par = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
        good &= (z1 > 0) & (z2 > 0) & (e1 < self.cfg.max_reprojection_px) & \
            (e2 < self.cfg.max_reprojection_px) & (par > self.cfg.triangulation_min_parallax_deg)
        good &= (z1 < 50.0 * self.median_depth) & (z2 < 50.0 * self.median_depth)
        return X, good

    # ------------------------------------------------------------------ public
    def process(self, gray: NDArray[np.uint8], stamp_ns: int,
                odom: tuple[float, ...] | None = None) -> SlamFrame:
        """One image (uint8 gray, the camera's size). ``odom``: the wheel odometry at this
        stamp, ``(x, y, yaw)`` of the base or ``(x, y)`` of the camera (for the metric scale)."""
        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f'MonoSlam needs uint8 gray images, got {gray.dtype} {gray.shape}')
        self._keyframe_work()
        if self._adjusting is not None:
            if self.state in (SlamState.TRACKING, SlamState.RELOCALISED):
                self._adjusting.frames += 1  # tracked on the map as it was
            else:  # relocalisation and initialisation use the adjusted map
                self._collect_adjustment(wait=True)
        t0 = time.perf_counter()
        self.frame_index += 1
        # OpenCV's RANSAC draws from the calling thread's generator: seeded per frame, a frame's
        # result depends on the frames before it alone, not on what else ran in that thread
        # (the in-process pipeline, the node's executor thread, a benchmark's earlier runs)
        cv2.setRNGSeed(self.frame_index)
        if self._undistort_maps is not None:  # work on the undistorted image, same K
            gray = cv2.remap(gray, self._undistort_maps[0], self._undistort_maps[1],
                             cv2.INTER_LINEAR)
        if odom is not None and all(math.isfinite(v) for v in odom):
            if len(odom) >= 3:  # the base's pose: the camera is camera_forward_m ahead
                self.last_odom = camera_position_from_base(odom, self.cfg.mount.forward_m)
                self.last_base_odom = (float(odom[0]), float(odom[1]), float(odom[2]))
            else:
                self.last_odom = (float(odom[0]), float(odom[1]))
                self.last_base_odom = None
        else:  # unknown at this instant: nothing of another instant's is used for it
            self.last_odom = self.last_base_odom = None
        if self.state == SlamState.INITIALISING:
            out = self._initialise(gray, stamp_ns)
        elif self.state == SlamState.LOST:
            out = self._relocalise(gray, stamp_ns)
        else:
            out = self._track_frame(gray, stamp_ns)
        self.prev_gray = gray
        if self._note:  # what the last frame's keyframe work found, said with this frame
            out.message, self._note = f'{self._note}; {out.message}', ''
        if len(self.pts):
            left = int(np.count_nonzero(self.pts[:, 0] < self.camera.cx))
            out.feature_balance = (2 * left - len(self.pts)) / len(self.pts)
        out.latency_ms = (time.perf_counter() - t0) * 1e3
        return out

    def _empty(self, stamp_ns: int, msg: str) -> SlamFrame:
        return SlamFrame(stamp_ns, self.state, None, np.zeros((0, 3)), np.zeros((0, 2)),
                         np.zeros(0, np.int64), message=msg, map_id=self.map_id)

    # ------------------------------------------------------------------ initialisation
    def _initialise(self, gray: NDArray[np.uint8], stamp_ns: int) -> SlamFrame:
        cfg = self.cfg
        if self.ref_gray is None or len(self.pts) < cfg.init_min_points or \
                self.ref_frames > cfg.init_max_frames:
            self.ref_gray = gray
            self.ref_stamp = stamp_ns
            self.ref_odom = self.last_odom
            self.ref_base_odom = self.last_base_odom
            if self._bridging:
                self._bridge_ref = self._dead_reckoned()
            self.pts = np.zeros((0, 2), np.float32)
            self.mp = np.zeros(0, np.int64)
            self.kf_of = np.zeros(0, np.int64)
            self.uv0 = np.zeros((0, 2), np.float32)
            self._add_tracks(self._detect(gray, self.pts, cfg.max_features), -1)
            self.ref_frames = 0
            return self._empty(stamp_ns, f'initialising: new reference frame '
                                         f'({len(self.pts)} features)')
        ok = self._track(gray)
        self._keep(ok)
        self.ref_frames += 1
        if len(self.pts) < cfg.init_min_points:
            return self._empty(stamp_ns, f'initialising: only {len(self.pts)} tracks')
        flow = np.linalg.norm(self.pts - self.uv0, axis=1)
        if np.median(flow) < cfg.init_min_parallax_px:
            return self._empty(stamp_ns, f'initialising: parallax {np.median(flow):.1f} px')
        p0, p1 = self.uv0.astype(np.float64), self.pts.astype(np.float64)
        E, emask = cv2.findEssentialMat(p0, p1, self.K, cv2.RANSAC, 0.999, 1.0)
        H, hmask = cv2.findHomography(p0, p1, cv2.RANSAC, 2.0)
        s_e = int(emask.sum()) if emask is not None else 0
        s_h = int(hmask.sum()) if hmask is not None else 0
        baseline_m = math.dist(self.ref_odom, self.last_odom) \
            if self.ref_odom is not None and self.last_odom is not None else 0.0
        bridged = self._bridging
        T1 = np.eye(4)
        if bridged:  # the reference frame where odometry puts it, the baseline as odometry says
            if self._bridge_ref is None or not self.metric_scale:
                return self._empty(stamp_ns, 'initialising (bridged): no dead-reckoned pose '
                                             'of the reference frame')
            if baseline_m < cfg.odometry_min_baseline_m:
                return self._empty(stamp_ns, f'initialising (bridged): odometry baseline '
                                             f'{baseline_m:.2f} m')
            T1 = self._bridge_ref.copy()
        why = ''
        if E is None or E.shape != (3, 3):
            why = 'no essential matrix'
        elif s_h / max(1, s_e + s_h) > cfg.homography_ratio and s_h > 0.9 * s_e:
            why = 'homography explains the motion (rotation or plane)'
        # the relative pose in map units: the map's when bridged, metres for a new map
        metres_per_unit = self.metric_scale if bridged and self.metric_scale else 1.0
        source = 'E'
        # bridged, the relative pose from the wheel odometry too (where the reference frame
        # is came from it): on a search arc the essential matrix of a 0.1 m baseline turned
        # 10 % too far and the segment's depths with it (its steps a third of the odometry's)
        if why or bridged:  # from the odometry, once the camera moved enough
            if self.ref_base_odom is None or self.last_base_odom is None or \
                    baseline_m < cfg.odometry_min_baseline_m:
                return self._empty(stamp_ns, f'initialising: {why or "bridged"}, waiting for '
                                             'parallax')
            rel = _moved(np.eye(4), self.ref_base_odom, self.last_base_odom, metres_per_unit,
                         self.T_map_c0, cfg.mount.forward_m)
            inl = np.ones(len(p0), bool)
            source = 'odometry'
        else:
            n_good, R, t, pmask = cv2.recoverPose(E, p0, p1, self.K, mask=emask.copy())
            rel = np.eye(4)
            rel[:3, :3], rel[:3, 3] = R, t.reshape(3)
            inl = pmask.reshape(-1) > 0
        T2 = rel @ T1
        X, good = self._triangulate(T1, T2, p0, p1)
        good &= inl
        if good.sum() < cfg.init_min_points:
            return self._empty(stamp_ns, f'initialising: only {int(good.sum())} good points')
        if not bridged:  # a new map: unit median depth
            med = float(np.median(X[good, 2]))
            X /= med
            T2[:3, 3] /= med
            if baseline_m >= cfg.odometry_min_baseline_m:
                # a first metric scale from the pair's odometry baseline, until keyframe pairs
                # give one (the search needs it at once to tell how far the walls are)
                self.metric_scale = baseline_m / max(float(np.linalg.norm(
                    _inv(T2)[:3, 3])), 1e-12)
        # the two keyframes (a new map, or a new segment of this one), the points, the tracks
        n = len(self.keyframes)
        self._segment_start = n
        ids = self._new_points(X[good])
        self.keyframes += [
            _Keyframe(n, self.ref_stamp, T1, ids.copy(), p0[good].copy(), odom_xy=self.ref_odom,
                      base_odom=self.ref_base_odom),
            _Keyframe(n + 1, stamp_ns, T2, ids.copy(), p1[good].copy(), odom_xy=self.last_odom,
                      base_odom=self.last_base_odom)]
        self.mp[:] = -1
        self.mp[np.flatnonzero(good)] = ids
        self.kf_of[:] = n + 1
        self.uv0 = self.pts.copy()
        self._keep(good | True)
        self.T_cw = T2
        self.velocity = T2 @ _inv(T1)
        self.velocity[:3, 3] /= max(1, self.ref_frames)
        self.median_depth = 1.0 if not bridged else \
            float(np.median((X[good] @ T1[:3, :3].T + T1[:3, 3])[:, 2]))
        self.state = SlamState.TRACKING
        self._bridging, self._bridge_ref = False, None
        self.frames_since_kf = 0
        self._describe_keyframe(self.keyframes[n], self.ref_gray)
        self._describe_keyframe(self.keyframes[n + 1], gray)
        self._refill(gray, n + 1)
        self.last_kf_tracked = int((self.mp >= 0).sum())
        if bridged:
            self.bridges += 1
        return self._output(stamp_ns, int(good.sum()), True,
                            f'{"bridged on odometry, " if bridged else ""}initialised: '
                            f'{int(good.sum())} points, E inliers {s_e}, H inliers {s_h}, '
                            f'relative pose from {source}')

    # ------------------------------------------------------------------ tracking
    def _pnp(self, uv: NDArray[np.float64], X: NDArray[np.float64], guess: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64] | None, NDArray[np.bool_]]:
        if len(uv) < 6:
            return None, np.zeros(len(uv), bool)
        rvec, _ = cv2.Rodrigues(guess[:3, :3])
        tvec = guess[:3, 3].reshape(3, 1).copy()
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            X.astype(np.float64), uv.astype(np.float64), self.K, None, rvec, tvec,
            useExtrinsicGuess=True, iterationsCount=100,
            reprojectionError=self.cfg.pnp_reprojection_px, confidence=0.999,
            flags=cv2.SOLVEPNP_ITERATIVE)
        mask = np.zeros(len(uv), bool)
        if not ok or inl is None or len(inl) < 6:
            return None, mask
        mask[inl.reshape(-1)] = True
        rvec, tvec = cv2.solvePnPRefineLM(X[mask], uv[mask], self.K, None, rvec, tvec)
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(rvec)[0]
        T[:3, 3] = tvec.reshape(3)
        return T, mask

    def _track_frame(self, gray: NDArray[np.uint8], stamp_ns: int) -> SlamFrame:
        cfg = self.cfg
        ok = self._track(gray)
        self._keep(ok)
        has = self.mp >= 0
        has[has] &= self.map_alive[self.mp[has]]
        self.mp[(self.mp >= 0) & ~has] = -1
        idx = np.flatnonzero(has)
        guess = self.velocity @ self.T_cw
        T, mask = self._pnp(self.pts[idx].astype(np.float64), self.map_xyz[self.mp[idx]], guess)
        why = '' if T is None else self._implausible(
            T, self.map_xyz[self.mp[idx[mask]]], self.T_cw)
        if T is None or mask.sum() < cfg.min_tracking_inliers or why:
            self.state = SlamState.LOST
            self.lost_frames = 0
            return self._empty(stamp_ns, f'tracking lost: {why}' if why else
                               f'tracking lost: {int(mask.sum())} PnP inliers')
        self.mp[idx[~mask]] = -1  # outliers lose their map point, keep the track
        self.velocity = T @ _inv(self.T_cw)
        self.T_cw = T
        self.frames_since_kf += 1
        n_in = int(mask.sum())
        kf = self._need_keyframe(n_in)
        state = self.state
        out = self._output(stamp_ns, n_in, kf, f'tracking: {n_in} inliers')
        if kf:  # the frame's pose goes out first, the keyframe's work follows (finish)
            self._pending_keyframe = (gray, stamp_ns)
        if state == SlamState.RELOCALISED:
            self.state = SlamState.TRACKING
        return out

    def finish(self) -> bool:
        """The work a new keyframe leaves after its frame's pose went out (:meth:`process`):
        its triangulation, new features, the windowed bundle adjustment (in the background
        where so made), the culling, and the check against the wheel odometry -- which, where
        they disagree, continues the map from the odometry (the next frame initialises). True
        if the keyframes changed since the last call (a keyframe added and adjusted). Called by
        :meth:`process` itself where the caller did not, before the next frame."""
        self._keyframe_work()
        changed, self._keyframes_changed = self._keyframes_changed, False
        return changed

    def _keyframe_work(self) -> None:
        """A background adjustment's result applied where done (waited for before a new
        keyframe), then the pending keyframe added."""
        if self._adjusting is not None:
            self._collect_adjustment(wait=self._pending_keyframe is not None)
        if self._pending_keyframe is None:
            return
        gray, stamp_ns = self._pending_keyframe
        self._pending_keyframe = None
        cv2.setRNGSeed(self.frame_index)  # as in process: whatever ran in the thread between
        self._insert_keyframe(gray, stamp_ns)

    def _after_adjustment(self) -> None:
        """What follows a keyframe's bundle adjustment (or its window too small for one)."""
        self._cull()
        pts_c = self.map_xyz[self.mp[self.mp >= 0]] @ self.T_cw[:3, :3].T + self.T_cw[:3, 3]
        if len(pts_c):
            self.median_depth = float(np.median(pts_c[:, 2]))
        self._update_scale()
        self._keyframes_changed = True
        if self.last_base_odom is not None:  # the dead reckoning starts from the adjusted pose
            self._anchor = (self.T_cw.copy(), self.last_base_odom)
        why, agreed = self._disagrees_with_odometry()
        if why and agreed is not None and agreed.base_odom is not None:
            LOG.warning('the map disagrees with the wheel odometry (%s): continuing it '
                        'from the odometry', why)
            self._anchor = (agreed.T_cw.copy(), agreed.base_odom)  # dead reckoned from it
            self._start_bridge()
            self._note = f'tracking lost: {why}, bridging from the wheel odometry'

    def _need_keyframe(self, n_tracked: int) -> bool:
        cfg = self.cfg
        last = self.keyframes[-1]
        rel = self.T_cw @ _inv(last.T_cw)
        baseline = float(np.linalg.norm(rel[:3, 3]))
        angle = math.degrees(math.acos(np.clip((np.trace(rel[:3, :3]) - 1) / 2, -1, 1)))
        return (self.frames_since_kf >= cfg.keyframe_max_frames or
                n_tracked < cfg.keyframe_min_ratio * max(1, self.last_kf_tracked) or
                baseline > cfg.keyframe_translation_rel * self.median_depth or
                angle > cfg.keyframe_rotation_deg) and self.frames_since_kf >= 2

    def _insert_keyframe(self, gray: NDArray[np.uint8], stamp_ns: int) -> None:
        kf_index = len(self.keyframes)
        tracked = np.flatnonzero(self.mp >= 0)
        kf = _Keyframe(kf_index, stamp_ns, self.T_cw.copy(), self.mp[tracked].copy(),
                       self.pts[tracked].astype(np.float64).copy(), odom_xy=self.last_odom,
                       base_odom=self.last_base_odom)
        self.map_nobs[self.mp[tracked]] += 1
        # triangulate tracks without a map point against the keyframe where they started
        cand = np.flatnonzero((self.mp < 0) & (self.kf_of >= 0) & (self.kf_of < kf_index))
        new_ids = []
        for src in np.unique(self.kf_of[cand]):
            sel = cand[self.kf_of[cand] == src]
            T1 = self.keyframes[int(src)].T_cw
            X, good = self._triangulate(T1, self.T_cw, self.uv0[sel].astype(np.float64),
                                        self.pts[sel].astype(np.float64))
            if good.any():
                ids = self._new_points(X[good])
                self.mp[sel[good]] = ids
                k1 = self.keyframes[int(src)]
                k1.obs_ids = np.concatenate([k1.obs_ids, ids])
                k1.obs_uv = np.vstack([k1.obs_uv, self.uv0[sel[good]].astype(np.float64)])
                kf.obs_ids = np.concatenate([kf.obs_ids, ids])
                kf.obs_uv = np.vstack([kf.obs_uv, self.pts[sel[good]].astype(np.float64)])
                new_ids.append(ids)
        # tracks that failed to triangulate for long are restarted from this keyframe
        stale = (self.mp < 0) & (self.kf_of >= 0) & (kf_index - self.kf_of > 6)
        self.kf_of[stale] = kf_index
        self.uv0[stale] = self.pts[stale]
        self.keyframes.append(kf)
        # the keyframe's descriptors and new features need its image and tracks, not the
        # adjustment (which moves poses and points, and culls points nobody tracks)
        self._describe_keyframe(kf, gray)
        self._refill(gray, kf_index)
        self.frames_since_kf = 0
        self.last_kf_tracked = int((self.mp >= 0).sum())
        self._start_adjustment()

    def _refill(self, gray: NDArray[np.uint8], kf_index: int) -> None:
        need = self.cfg.max_features - len(self.pts)
        if need > 20:
            self._add_tracks(self._detect(gray, self.pts, need), kf_index)

    def _start_adjustment(self) -> None:
        """The windowed bundle adjustment of the newest keyframe: in the background thread,
        or here and applied at once."""
        cfg = self.cfg
        # within the current segment: one bridged on odometry shares no points with the last
        window = self.keyframes[max(self._segment_start, len(self.keyframes) - cfg.ba_window):]
        problem = self._adjustment_problem(window) if len(window) >= 3 else None
        if problem is None:
            self._after_adjustment()
            return
        args, point_ids, obs_point = problem
        if self._executor is not None:
            result = self._executor.submit(bundle_adjust, *args, **self._ba_options(window))
        else:
            result = Future()
            result.set_result(bundle_adjust(*args, **self._ba_options(window)))
        self._adjusting = _PendingAdjustment(window, point_ids, obs_point, result)
        if self._executor is None:
            self._collect_adjustment(wait=True)

    def _ba_options(self, window: list[_Keyframe]) -> dict[str, Any]:
        return dict(max_iterations=self.cfg.ba_iterations,
                    baselines=self._odometry_baselines(window),
                    baseline_weight_px=self.cfg.odometry_baseline_weight_px)

    def _adjustment_problem(self, window: list[_Keyframe]
                            ) -> tuple[tuple[Any, ...], NDArray[np.int64],
                                       NDArray[np.int64]] | None:
        """``bundle_adjust``'s arguments for ``window`` (copies: the map may be tracked on
        meanwhile), the ids of the points it refines and each observation's index among
        them; None with too few points."""
        cfg = self.cfg
        kf_ids, pt_ids, uvs = [], [], []
        for j, kf in enumerate(window):
            alive = self.map_alive[kf.obs_ids]
            kf_ids.append(np.full(int(alive.sum()), j))
            pt_ids.append(kf.obs_ids[alive])
            uvs.append(kf.obs_uv[alive])
        obs_kf = np.concatenate(kf_ids)
        obs_pid = np.concatenate(pt_ids)
        obs_uv = np.vstack(uvs)
        uniq, inv = np.unique(obs_pid, return_inverse=True)
        counts = np.bincount(inv)
        keep = counts[inv] >= 2  # points seen in at least two window keyframes
        if keep.sum() < 30:
            return None
        obs_kf, obs_uv = obs_kf[keep], obs_uv[keep]
        uniq2, inv2 = np.unique(obs_pid[keep], return_inverse=True)
        fixed = [j < min(cfg.ba_fixed, len(window) - 1) for j in range(len(window))]
        return (self.K, [k.T_cw.copy() for k in window], fixed, self.map_xyz[uniq2], obs_kf,
                inv2, obs_uv), uniq2, inv2

    def _collect_adjustment(self, wait: bool) -> None:
        """Apply the adjustment under way if it is done (or ``wait`` for it): the window's
        poses and points, the points it could not fit culled, the current pose moved with the
        newest keyframe's correction (frames were tracked on the old map meanwhile)."""
        job = self._adjusting
        if job is None or (not wait and not job.result.done()):
            return
        self._adjusting = None
        poses, X, err = job.result.result()
        window, uniq2 = job.window, job.point_ids
        before = window[-1].T_cw
        for kf, T in zip(window, poses):
            kf.T_cw = T
        self.map_xyz[uniq2] = X
        # points with a large error after BA are culled
        bad = np.zeros(len(uniq2), bool)
        np.logical_or.at(bad, job.obs_point, err > 2.0 * self.cfg.max_reprojection_px)
        self.map_alive[uniq2[bad]] = False
        # the pose of the keyframe's frame, or one tracked since on the old map, corrected
        self.T_cw = window[-1].T_cw.copy() if job.frames == 0 else \
            self.T_cw @ _inv(before) @ window[-1].T_cw
        self.late_adjustments += job.frames > 0
        self._after_adjustment()

    def _odometry_baselines(self, window: list[_Keyframe]) -> NDArray[np.float64] | None:
        """``(i, j, d)`` rows for the window's keyframe pairs of :meth:`_odometry_pairs`: their
        wheel-odometry distance in map units at the map's first metric scale."""
        if not self._baseline_scale or self.cfg.odometry_baseline_weight_px <= 0:
            return None
        rows = [(i, j, d / self._baseline_scale) for i, j, d in self._odometry_pairs(window)]
        return np.array(rows) if rows else None

    def _cull(self) -> None:
        """Points that only two keyframes saw and that nobody tracks any more are dropped."""
        tracked = np.zeros(len(self.map_xyz), bool)
        tracked[self.mp[self.mp >= 0]] = True
        old = np.ones(len(self.map_xyz), bool)
        for kf in self.keyframes[-3:]:
            old[kf.obs_ids] = False
        self.map_alive &= ~(old & ~tracked & (self.map_nobs <= 2))

    def _describe_keyframe(self, kf: _Keyframe, gray: NDArray[np.uint8] | None) -> None:
        """ORB descriptors at the keyframe's map-point observations (for relocalisation)."""
        if gray is None or len(kf.obs_uv) == 0:
            return
        kps = [cv2.KeyPoint(float(u), float(v), 31) for u, v in kf.obs_uv]
        kps, desc = self._orb.compute(gray, kps)
        if desc is None:
            return
        uv = np.array([k.pt for k in kps]).reshape(-1, 2)
        lookup = {(round(u, 2), round(v, 2)): i for i, (u, v) in enumerate(kf.obs_uv)}
        ids = [kf.obs_ids[lookup.get((round(float(u), 2), round(float(v), 2)), 0)]
               for u, v in uv]
        kf.kp_uv, kf.kp_ids, kf.descriptors = uv, np.array(ids, np.int64), desc

    def _implausible(self, T_cw: NDArray[np.float64], X: NDArray[np.float64],
                     previous: NDArray[np.float64] | None) -> str:
        """Why the PnP pose ``T_cw`` with inlier points ``X`` cannot be right ('' if it can):
        non-finite, points behind the camera, the camera tilted away from the keyframes'
        level, too far from the map (``previous`` None: relocalisation) or a jump from
        ``previous`` (tracking)."""
        cfg = self.cfg
        if not np.isfinite(T_cw).all():
            return 'non-finite pose'
        z = X @ T_cw[2, :3] + T_cw[2, 3]
        if len(z) and np.mean(z > 0) < 0.9:
            return f'{100 * np.mean(z <= 0):.0f} % of the points behind the camera'
        if self.keyframes:
            # the camera's y axis (down) in the map: a ground robot keeps it, turning about it
            down = np.array([k.T_cw[1, :3] for k in self.keyframes[-cfg.ba_window:]])
            cos = float(np.clip(np.median(down @ T_cw[1, :3]), -1.0, 1.0))
            tilt = math.degrees(math.acos(cos))
            if tilt > cfg.max_tilt_change_deg:
                return f'camera tilted {tilt:.0f} deg from the keyframes'
        centre = _inv(T_cw)[:3, 3]
        if previous is not None:
            step = float(np.linalg.norm(centre - _inv(previous)[:3, 3]))
            if step > cfg.max_step_rel * self.median_depth:
                return f'a jump of {step / self.median_depth:.2f} x the scene depth'
        elif self.keyframes:
            centres = np.array([_inv(k.T_cw)[:3, 3] for k in self.keyframes])
            near = float(np.min(np.linalg.norm(centres - centre, axis=1)))
            if near > cfg.max_relocalisation_distance_rel * self.median_depth:
                return f'{near / self.median_depth:.1f} x the scene depth from the map'
        return ''

    # ------------------------------------------------------------------ relocalisation
    def _relocalise(self, gray: NDArray[np.uint8], stamp_ns: int) -> SlamFrame:
        cfg = self.cfg
        self.lost_frames += 1
        if 0 < cfg.odometry_bridge_after_frames < self.lost_frames and \
                self._dead_reckoned() is not None:
            LOG.info('lost for %d frames: continuing the map from wheel odometry',
                     self.lost_frames)
            self._start_bridge()
            return self._initialise(gray, stamp_ns)
        if self.lost_frames > cfg.lost_frames_before_reset:
            LOG.warning('lost for %d frames: starting a new map', self.lost_frames)
            self.reset()
            return self._initialise(gray, stamp_ns)
        # the same corners and descriptors as the keyframes: GFTT corners, ORB descriptors
        corners = self._detect(gray, np.zeros((0, 2), np.float32), 3 * cfg.max_features)
        kps, desc = self._orb.compute(gray, [cv2.KeyPoint(float(u), float(v), 31)
                                             for u, v in corners])
        if desc is None or len(kps) < 20:
            return self._empty(stamp_ns, 'lost: too few features to relocalise')
        kp_uv = np.array([k.pt for k in kps])
        guided = self.lost_frames <= 20  # a short dropout: the camera is near its last pose
        predicted = self._dead_reckoned()  # ... or where the wheels say it went
        if predicted is None:
            predicted = self.T_cw
        cand_uv, cand_ids = [], []
        seen: set[int] = set()
        for kf in self.keyframes[-cfg.relocalisation_keyframes:][::-1]:
            if kf.descriptors is None or len(kf.descriptors) < 10:
                continue
            pairs = self._matcher.knnMatch(kf.descriptors, desc, k=2)
            pred, z = (self._project(predicted, self.map_xyz[kf.kp_ids]) if guided
                       else (None, None))
            for p in pairs:
                if len(p) < 2 or p[0].distance >= 0.8 * p[1].distance or p[0].distance > 70:
                    continue
                q = p[0].queryIdx
                pid = int(kf.kp_ids[q])
                if pid in seen or not self.map_alive[pid]:
                    continue
                uv_m = kp_uv[p[0].trainIdx]
                if guided and (z[q] <= 0 or np.linalg.norm(pred[q] - uv_m) > 120.0):
                    continue
                seen.add(pid)
                cand_uv.append(uv_m)
                cand_ids.append(pid)
        if len(cand_ids) < cfg.min_tracking_inliers:
            return self._empty(stamp_ns, f'lost: {len(cand_ids)} descriptor matches')
        uv = np.array(cand_uv, np.float64)
        ids = np.array(cand_ids, np.int64)
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            self.map_xyz[ids], uv, self.K, None, iterationsCount=300,
            reprojectionError=cfg.pnp_reprojection_px + 1.0, confidence=0.999,
            flags=cv2.SOLVEPNP_EPNP)
        if not ok or inl is None or len(inl) < cfg.min_tracking_inliers:
            return self._empty(stamp_ns, 'lost: relocalisation PnP failed')
        inl = inl.reshape(-1)
        T = np.eye(4)
        rvec, tvec = cv2.solvePnPRefineLM(self.map_xyz[ids[inl]], uv[inl], self.K, None, rvec,
                                          tvec)
        T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.reshape(3)
        why = self._implausible(T, self.map_xyz[ids[inl]], None)
        if why:
            return self._empty(stamp_ns, f'lost: relocalisation rejected ({why})')
        # restart the tracks from the matched points (unique ids) plus fresh corners
        _, first = np.unique(ids[inl], return_index=True)
        sel = inl[first]
        self.pts = uv[sel].astype(np.float32)
        self.mp = ids[sel].copy()
        self.kf_of = np.full(len(sel), len(self.keyframes) - 1, np.int64)
        self.uv0 = self.pts.copy()
        self.T_cw = T
        self.velocity = np.eye(4)
        self.state = SlamState.RELOCALISED
        self.frames_since_kf = 0
        self._refill(gray, len(self.keyframes) - 1)
        self.kf_of[self.mp < 0] = -2  # new corners: no keyframe observation yet
        self.last_kf_tracked = len(sel)
        out = self._output(stamp_ns, len(sel), False, f'relocalised: {len(sel)} points')
        self.kf_of[self.kf_of == -2] = len(self.keyframes) - 1
        self.uv0[self.mp < 0] = self.pts[self.mp < 0]
        return out

    # ------------------------------------------------------------------ odometry bridge
    def _dead_reckoned(self) -> NDArray[np.float64] | None:
        """``T_cw`` now: the last tracked pose moved by the wheel odometry since, or None
        without a metric scale, an odometry heading or a tracked pose in this map."""
        if self._anchor is None or not self.metric_scale or self.last_base_odom is None:
            return None
        T_a, odom_a = self._anchor
        return _moved(T_a, odom_a, self.last_base_odom, self.metric_scale, self.T_map_c0,
                      self.cfg.mount.forward_m)

    def _disagrees_with_odometry(self) -> tuple[str, _Keyframe | None]:
        """Why the current segment's newest keyframe is not where the wheel odometry puts it
        from the latest keyframe ``odometry_check_m`` (or ``odometry_check_turn_rad``) of
        travel before it ('' when it agrees or cannot be checked), and that earlier keyframe
        (the last that agreed)."""
        cfg = self.cfg
        seg = self.keyframes[self._segment_start:]
        if cfg.odometry_check_m <= 0 or not self.metric_scale or len(seg) < 2 or \
                seg[-1].base_odom is None:
            return '', None
        b = seg[-1]
        assert b.base_odom is not None
        fwd = cfg.mount.forward_m
        pb = np.array(camera_position_from_base(b.base_odom, fwd))
        for a in reversed(seg[:-1]):
            if a.base_odom is None:
                return '', None
            travel = float(np.linalg.norm(pb - camera_position_from_base(a.base_odom, fwd)))
            turn = abs(float(wrap_angle(b.base_odom[2] - a.base_odom[2])))
            if travel >= cfg.odometry_check_m or turn >= cfg.odometry_check_turn_rad:
                break
        else:
            return '', None
        assert a.base_odom is not None
        expected = self.T_map_c0 @ _inv(_moved(a.T_cw, a.base_odom, b.base_odom,
                                               self.metric_scale, self.T_map_c0, fwd))
        got = self.T_map_c0 @ _inv(b.T_cw)
        off_m = float(np.linalg.norm(got[:2, 3] - expected[:2, 3])) * self.metric_scale
        off_rad = abs(float(wrap_angle(_floor_heading(got) - _floor_heading(expected))))
        if off_m <= cfg.odometry_check_tol_m + cfg.odometry_check_rel * travel and \
                off_rad <= cfg.odometry_check_tol_rad + cfg.odometry_check_rel * turn:
            return '', a
        return (f'{off_m:.2f} m and {math.degrees(off_rad):.1f} deg from where the wheels put '
                f'it after {travel:.2f} m and {math.degrees(turn):.0f} deg'), a

    def _start_bridge(self) -> None:
        """Initialise anew from the dead-reckoned pose, keeping the map, its keyframes and
        its id (their points stay for relocalisation)."""
        self.state = SlamState.INITIALISING
        self._bridging = True
        self.ref_gray = None
        self.pts = np.zeros((0, 2), np.float32)
        self.mp = np.zeros(0, np.int64)
        self.kf_of = np.zeros(0, np.int64)
        self.uv0 = np.zeros((0, 2), np.float32)
        self.lost_frames = 0

    # ------------------------------------------------------------------ outputs
    def _odometry_pairs(self, kfs: list[_Keyframe]) -> list[tuple[int, int, float]]:
        """``(i, j, metres)``: each keyframe with the next one at least
        ``odometry_min_baseline_m`` of wheel odometry away (keyframes come close together
        while the robot turns, and short baselines are noisy)."""
        pairs = []
        for i, a in enumerate(kfs):
            if a.odom_xy is None:
                continue
            for j in range(i + 1, len(kfs)):
                b = kfs[j]
                if b.odom_xy is None:
                    continue
                d = math.dist(a.odom_xy, b.odom_xy)
                if d >= self.cfg.odometry_min_baseline_m:
                    pairs.append((i, j, d))
                    break
        return pairs

    def _update_scale(self) -> None:
        """Metres per map unit from keyframe baselines vs wheel-odometry displacements."""
        ratios = []
        for i, j, d_odom in self._odometry_pairs(self.keyframes):
            d_map = float(np.linalg.norm(_inv(self.keyframes[i].T_cw)[:3, 3] -
                                         _inv(self.keyframes[j].T_cw)[:3, 3]))
            if d_map > 1e-6:
                ratios.append(d_odom / d_map)
        if len(ratios) >= 3:
            self.metric_scale = float(np.median(ratios))
            if self._baseline_scale is None:
                self._baseline_scale = self.metric_scale  # the map's scale when it was young

    def _output(self, stamp_ns: int, inliers: int, keyframe: bool, msg: str) -> SlamFrame:
        if self.last_base_odom is not None:
            self._anchor = (self.T_cw.copy(), self.last_base_odom)
        T_map_cam = self.T_map_c0 @ _inv(self.T_cw)
        sel = np.flatnonzero(self.mp >= 0)
        ids = self.mp[sel]
        alive = self.map_alive[ids]
        sel, ids = sel[alive], ids[alive]
        xyz = self.map_xyz[ids] @ self.T_map_c0[:3, :3].T
        return SlamFrame(stamp_ns, self.state, T_map_cam, xyz, self.pts[sel].astype(np.float64),
                         ids.copy(), inliers, keyframe, msg, map_id=self.map_id)

    @property
    def keyframe_poses_map(self) -> list[tuple[int, NDArray[np.float64]]]:
        """``[(stamp_ns, T_map_cam)]`` of every keyframe."""
        return [(k.stamp_ns, self.T_map_c0 @ _inv(k.T_cw)) for k in self.keyframes]
