"""Closed-loop repeat in the simulator, in one process: camera -> SLAM + detector -> mapper ->
relocaliser -> follower -> the simulated Kobuki. No ROS; the same core classes as the nodes."""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.detector import Detector
from semantic_vtr.core.follower import (base_pose_from_camera, FollowerConfig, FollowerState,
                                        GoalFollower, TaughtPath)
from semantic_vtr.core.geometry import matrix_from_quat, wrap_angle, yaw_from_quat
from semantic_vtr.core.image_relocalization import ImageRelocalizer
from semantic_vtr.core.mapper import SemanticMapper
from semantic_vtr.core.relocalization import (ObjectSet, Relocalizer, RobustConfig,
                                              with_scale_prior)
from semantic_vtr.core.slam import MonoSlam, SlamState, free_ahead_m
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.simulator import Simulator
from semantic_vtr.sim.world import SimWorld

__all__ = ['RepeatResult', 'SYSTEMS', 'taught_path_of', 'route_goals', 'run_repeat',
           'SemanticLocaliser', 'OdometryLocaliser', 'ImageLocaliser']


@dataclass
class RepeatResult:
    start: tuple[float, float, float]
    direction: str
    final_state: str
    reason: str
    end_pose: tuple[float, float, float]
    goal_pose: tuple[float, float, float]
    end_error_m: float
    heading_error_deg: float
    duration_s: float
    relocalised_after_s: float | None
    repeat_objects: int = 0
    relocalisation: str = ''
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)
    # the base pose the follower was given at each step (teach_map frame), None when it had none
    estimates: list[tuple[float, float, float] | None] = field(default_factory=list)
    frame_ms: list[float] = field(default_factory=list)
    contacts: int = 0  # times the base touched a wall, a prop or an object (the simulator's)
    closest_m: dict[str, float] = field(default_factory=dict)  # wall, prop, object [m]

    def to_dict(self) -> dict[str, Any]:
        return {'start': [round(v, 3) for v in self.start], 'direction': self.direction,
                'final_state': self.final_state, 'reason': self.reason,
                'end_error_m': round(self.end_error_m, 3),
                'heading_error_deg': round(self.heading_error_deg, 2),
                'duration_s': round(self.duration_s, 1),
                'relocalised_after_s': None if self.relocalised_after_s is None else
                round(self.relocalised_after_s, 1),
                'median_frame_ms': round(float(np.median(self.frame_ms)), 1) if self.frame_ms
                else None, 'repeat_objects': self.repeat_objects,
                'relocalisation': self.relocalisation, 'contacts': self.contacts,
                **{f'closest_{k}_m': round(v, 3) for k, v in self.closest_m.items()}}


CAMERA_FORWARD_M = 0.10  # the optical centre ahead of base_link (path_follower's default)


def _teach_units(teach: TeachMap, metres: float, unknown: float) -> float:
    """``metres`` in teach-map units (``unknown`` when the map has no metric scale)."""
    return metres / teach.metric_scale if teach.metric_scale else unknown


def taught_path_of(teach: TeachMap, camera_forward_m: float = CAMERA_FORWARD_M) -> TaughtPath:
    fwd = _teach_units(teach, camera_forward_m, 0.0)
    poses = []
    for k in teach.keyframes:
        T = np.eye(4)
        T[:3, :3] = matrix_from_quat(k.orientation_xyzw)
        T[:3, 3] = k.position
        poses.append(base_pose_from_camera(T, fwd))
    return TaughtPath(np.array([p[:2] for p in poses]), np.array([p[2] for p in poses]),
                      teach.metric_scale)


def route_goals(true_poses: list[Any]) -> dict[str, tuple[float, float, float]]:
    """Where the route ends in the world, per direction, from the teach run's ground-truth
    poses (PoseStamped, in time order): forward at the teach end, backward at the teach start
    facing the other way (a robot returning home)."""
    def pose_of(m: Any, turn: float = 0.0) -> tuple[float, float, float]:
        q = m.pose.orientation
        return (m.pose.position.x, m.pose.position.y,
                yaw_from_quat([q.x, q.y, q.z, q.w]) + turn)
    return {'forward': pose_of(true_poses[-1]), 'backward': pose_of(true_poses[0], math.pi)}


class _OdometryDelta:
    """A base pose in the teach map carried along by wheel odometry from a fix."""

    def __init__(self, fix: tuple[float, float, float], odom: tuple[float, float, float],
                 units_per_m: float) -> None:
        self.fix, self.odom0, self.upm = fix, odom, units_per_m

    def pose(self, odom: tuple[float, float, float]) -> tuple[float, float, float]:
        (x0, y0, a0), (ox0, oy0, oa0) = self.fix, self.odom0
        dx, dy = odom[0] - ox0, odom[1] - oy0
        c, s = math.cos(-oa0), math.sin(-oa0)
        lx, ly = c * dx - s * dy, s * dx + c * dy  # in the robot frame at the fix
        c, s = math.cos(a0), math.sin(a0)
        return (x0 + self.upm * (c * lx - s * ly), y0 + self.upm * (s * lx + c * ly),
                float(wrap_angle(a0 + odom[2] - oa0)))


class SemanticLocaliser:
    """This project's localisation (and, with ``method='paper'``, the paper's): monocular SLAM
    + detector + semantic mapper, the repeat map relocalised against the teach map's objects."""

    def __init__(self, sim: Simulator, teach: TeachMap, detector: Detector, method: str,
                 every: int = 5) -> None:
        self.teach, self.detector, self.every = teach, detector, every
        self.camera_height_m = sim.scenario.camera.height_m
        self.slam = MonoSlam(sim.camera)
        self.mapper = SemanticMapper(sim.camera)
        self.reloc = Relocalizer(ObjectSet.from_objects(teach.objects), method,
                                 RobustConfig(min_inliers=4, inlier_threshold_rel=0.10),
                                 camera=sim.camera, teach_m_per_unit=teach.metric_scale)
        self.fwd_units = _teach_units(teach, CAMERA_FORWARD_M, 0.0)
        self.result = None
        self.k = 0
        self.map_id = 0
        self.free_ahead_m: float | None = None  # how far it could drive on (the search)
        self.feature_balance: float | None = None  # where SLAM's image features are (left +)

    @property
    def status(self) -> str:
        r = self.result
        return '' if r is None else f'{r.state.value}: {r.reason}'

    @property
    def objects(self) -> int:
        return len(self.mapper.objects())

    def step(self, image_bgr: NDArray[np.uint8], stamp_ns: int,
             odom: tuple[float, float, float]) -> tuple[tuple[float, float, float] | None,
                                                        bool, bool]:
        """(pose in the teach map, relocalised, SLAM tracking)."""
        out = self.slam.process(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY), stamp_ns, odom)
        self.k += 1
        self.free_ahead_m = free_ahead_m(out, self.slam.metric_scale, self.camera_height_m)
        self.feature_balance = out.feature_balance
        pose = None
        if out.map_id != self.map_id:  # SLAM started a new map: the repeat map starts again
            self.map_id = out.map_id
            self.mapper.reset()
            self.reloc.reset()
            self.result = None
        if out.T_map_cam is not None:
            dets = self.detector.detect(image_bgr, stamp_ns)
            self.mapper.update(out.T_map_cam, out.points_xyz, out.points_uv, dets)
            if self.k % self.every == 0:
                self._relocalise()
            r = self.result
            if r is not None and r.ok and r.transform is not None:
                pose = base_pose_from_camera(r.transform.apply_pose(out.T_map_cam),
                                             self.fwd_units)
        ok = self.result is not None and self.result.ok
        return pose, ok, self.slam.state in (SlamState.TRACKING, SlamState.RELOCALISED)

    def _relocalise(self) -> None:
        # metres per unit of both maps known: the repeat -> teach scale is known. The repeat's
        # from wheel odometry once SLAM has estimated it, until then from the camera's known
        # height above the floor plane
        live_scale, source = self.mapper.live_scale(self.slam.metric_scale,
                                                    self.camera_height_m)
        self.reloc.config = with_scale_prior(self.reloc.config, live_scale, source,
                                             self.teach.metric_scale)
        keyframes = np.array([T for _, T in self.slam.keyframe_poses_map]).reshape(-1, 4, 4)
        self.result = self.reloc.update(ObjectSet.from_objects(self.mapper.objects()),
                                        keyframes)


class OdometryLocaliser:
    """Odometry-only VTR: assume the repeat starts where the route starts in this direction
    (the teach start forward, the teach end backward) and dead-reckon from there."""

    def __init__(self, teach: TeachMap, direction: str) -> None:
        path = taught_path_of(teach)
        i = 0 if direction == 'forward' else -1
        upm = _teach_units(teach, 1.0, 1.0)
        self.track = _OdometryDelta((float(path.xy[i, 0]), float(path.xy[i, 1]),
                                     float(path.heading[i])), (0.0, 0.0, 0.0), upm)
        self.status, self.objects = 'assumed at the start of the route', 0
        self.free_ahead_m = self.feature_balance = None

    def step(self, image_bgr: NDArray[np.uint8], stamp_ns: int,
             odom: tuple[float, float, float]) -> tuple[tuple[float, float, float] | None,
                                                        bool, bool]:
        return self.track.pose(odom), True, True


class ImageLocaliser:
    """Image-feature relocalisation against the teach keyframes (ORB + PnP, as ORB-SLAM), the
    pose carried by odometry between fixes for at most ``hold_s``."""

    def __init__(self, teach: TeachMap, image_reloc: ImageRelocalizer, every: int = 2,
                 hold_s: float = 3.0) -> None:
        self.image_reloc, self.every, self.hold_ns = image_reloc, every, int(hold_s * 1e9)
        self.fwd_units = _teach_units(teach, CAMERA_FORWARD_M, 0.0)
        self.upm = _teach_units(teach, 1.0, 1.0)
        self.track: _OdometryDelta | None = None
        self.fix_ns = 0
        self.k = 0
        self.fixes = 0
        self.status, self.objects = 'no image fix yet', 0
        self.free_ahead_m = self.feature_balance = None

    def step(self, image_bgr: NDArray[np.uint8], stamp_ns: int,
             odom: tuple[float, float, float]) -> tuple[tuple[float, float, float] | None,
                                                        bool, bool]:
        self.k += 1
        if self.k % self.every == 0:
            T, n = self.image_reloc.locate(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY))
            if T is not None:
                self.track = _OdometryDelta(base_pose_from_camera(T, self.fwd_units), odom,
                                            self.upm)
                self.fix_ns = stamp_ns
                self.fixes += 1
                self.status = f'image fix with {n} PnP inliers ({self.fixes} fixes)'
        if self.track is None or stamp_ns - self.fix_ns > self.hold_ns:
            return None, False, True
        return self.track.pose(odom), True, True


SYSTEMS = ('semantic_vtr', 'paper', 'odometry', 'orb_images')


def run_repeat(scenario: Scenario, teach: TeachMap, detector: Detector,
               start: tuple[float, float, float], goal_pose: tuple[float, float, float],
               direction: str = 'forward', controller: str = 'pursuit',
               reloc_method: str = 'robust', max_time_s: float = 150.0, seed: int = 0,
               world: SimWorld | None = None, reloc_every: int = 5, system: str | None = None,
               image_reloc: ImageRelocalizer | None = None) -> RepeatResult:
    """Repeat the taught route from ``start`` (world) and score the end against ``goal_pose``
    (the world pose where the route ends in this direction).

    ``system`` picks a whole system (overriding ``controller`` and ``reloc_method``):
    ``semantic_vtr`` (robust relocalisation, pursuit controller), ``paper`` (the paper's
    relocalisation and controller), ``odometry`` (odometry only, from the route's start) or
    ``orb_images`` (image-feature relocalisation; needs ``image_reloc``).
    """
    if system == 'paper':
        controller, reloc_method = 'paper', 'paper'
    elif system in ('semantic_vtr', 'odometry', 'orb_images'):
        controller, reloc_method = 'pursuit', 'robust'
    elif system is not None:
        raise ValueError(f'unknown system {system!r}; choose from {SYSTEMS}')
    sim = Simulator(scenario, start=start, seed=seed, ground_truth=False, world=world)
    if world is not None:
        for i, o in enumerate(scenario.objects):
            world.move_object(i, o.x, o.y, o.yaw_rad)
    loc: Any
    if system == 'odometry':
        loc = OdometryLocaliser(teach, direction)
    elif system == 'orb_images':
        if image_reloc is None:
            raise ValueError('the orb_images system needs an ImageRelocalizer')
        loc = ImageLocaliser(teach, image_reloc)
    else:
        loc = SemanticLocaliser(sim, teach, detector, reloc_method, reloc_every)
    follower = GoalFollower(taught_path_of(teach), FollowerConfig(
        direction=direction, controller=controller),
        np.array([o.position[:2] for o in teach.objects]).reshape(-1, 2))
    reloc_t = None
    traj, frame_ms = [], []
    estimates: list[tuple[float, float, float] | None] = []
    t0 = sim.time_s
    state = FollowerState.WAITING
    reason = ''
    while sim.time_s - t0 < max_time_s:
        frame = sim.advance_to_next_frame()
        a = time.perf_counter()
        o = sim.odom
        pose, relocalised, slam_ok = loc.step(frame.image_bgr, frame.stamp_ns,
                                              (o.x, o.y, o.yaw))
        if relocalised and reloc_t is None:
            reloc_t = sim.time_s - t0
        cmd = follower.step(sim.time_s, pose, sim.time_s if pose else None,
                            relocalised and pose is not None, slam_ok,
                            free_ahead_m=loc.free_ahead_m,
                            feature_balance=loc.feature_balance, bumper=frame.bumper)
        sim.command(cmd.linear_mps, cmd.angular_rps)
        frame_ms.append((time.perf_counter() - a) * 1e3)
        s = sim.state
        traj.append((s.x, s.y, s.yaw))
        estimates.append(pose)
        state, reason = cmd.state, cmd.reason
        if state in (FollowerState.ARRIVED, FollowerState.GAVE_UP):
            break
    s = sim.state
    closest = {} if sim.footprints is None else \
        sim.footprints.closest(np.array([p[:2] for p in traj]))
    if world is None:
        sim.close()
    return RepeatResult(start, direction, state.value, reason, (s.x, s.y, s.yaw), goal_pose,
                        math.hypot(s.x - goal_pose[0], s.y - goal_pose[1]),
                        abs(math.degrees(float(wrap_angle(s.yaw - goal_pose[2])))),
                        sim.time_s - t0, reloc_t, loc.objects, loc.status, traj, estimates,
                        frame_ms, sim.contact_events, closest)
