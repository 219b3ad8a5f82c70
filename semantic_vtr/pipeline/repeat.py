"""Closed-loop repeat in the simulator, in one process: the repeat graph's stages
(:class:`~semantic_vtr.core.engine.RepeatEngine`: SLAM + detector -> mapper -> relocaliser ->
follower, with the nodes' configs from ``config/<node>.yaml``) driven by the simulated Kobuki,
one camera frame and then the control ticks until the next. No ROS, the DDS graph's order and
rules (``bench repeat --graph`` runs the nodes). Two baselines share the follower stage: odometry
only, and image-feature relocalisation."""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import time
from typing import Any, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.detector import Detector
from semantic_vtr.core.engine import (FollowingStage, FollowingStageConfig,
                                      LocalizationStageConfig, MappingStageConfig,
                                      RepeatConfigs, repeat_configs, RepeatEngine,
                                      SlamStageConfig, taught_path)
from semantic_vtr.core.engine.repeat_engine import keyframe_matrices
from semantic_vtr.core.follower import Command, FollowerState
from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.core.image_relocalization import ImageRelocalizer
from semantic_vtr.core.mount import base_pose_from_camera, units_of
from semantic_vtr.core.odometry import carry
from semantic_vtr.core.params import node_config
from semantic_vtr.core.relocalization import RelocalizationResult
from semantic_vtr.core.schemas import MapObject, SemanticMapMessage
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.simulator import SensorFrame, Simulator
from semantic_vtr.sim.world import SimWorld

__all__ = ['RepeatResult', 'RelocalisationEvent', 'SYSTEMS', 'NEAR_START_M', 'run_repeat',
           'closed_loop_frame', 'node_configs', 'OdometryLocaliser', 'ImageLocaliser']


@dataclass(frozen=True)
class RelocalisationEvent:
    """One relocalisation of a repeat (``run_repeat(trace=True)``): when, what it said, the
    SLAM camera pose of the frame whose live map it relocalised (None without one) and the
    base's true pose at that frame (world); and what it was given -- the live map and the
    repeat keyframes of the view check -- to replay it (:mod:`~semantic_vtr.bench.
    reloc_record`)."""

    t_s: float  # since the repeat's start
    result: RelocalizationResult
    T_slam_cam: NDArray[np.float64] | None
    true_pose: tuple[float, float, float]
    map_id: int = 0  # the SLAM map the pose is in (+1 at each new map)
    live: SemanticMapMessage | None = None
    keyframes: NDArray[np.float64] | None = None  # (K, 4, 4) repeat camera poses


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
    graph: dict[str, Any] | None = None  # the node graph's figures (bench repeat --graph --rtf)
    # contacts that began beyond NEAR_START_M of the start (a start is only checked free of the
    # base: the first blind arc may graze what stands beside it)
    contacts_away_from_start: int = 0
    relocalisations: list[RelocalisationEvent] = field(default_factory=list)  # trace=True
    # trace=True: the repeat's live map at the end (SLAM map repeat_map_id's frame)
    repeat_map: tuple[MapObject, ...] = ()
    repeat_map_id: int = 0
    # trace=True: the relocaliser's parameters in the run (to replay its relocalisations)
    localization: LocalizationStageConfig | None = None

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
                'contacts_away_from_start': self.contacts_away_from_start,
                **{f'closest_{k}_m': round(v, 3) for k, v in self.closest_m.items()}}


def node_configs() -> RepeatConfigs:
    """The repeat graph's configs as the nodes get them from ``config/<node>.yaml``."""
    return RepeatConfigs(
        slam=node_config(SlamStageConfig, 'slam_frontend'),
        mapping=node_config(MappingStageConfig, 'semantic_mapper'),
        localization=node_config(LocalizationStageConfig, 'relocalizer'),
        following=node_config(FollowingStageConfig, 'path_follower'))


class _OdometryDelta:
    """A base pose in the teach map carried along by wheel odometry from a fix."""

    def __init__(self, fix: tuple[float, float, float], odom: tuple[float, float, float],
                 units_per_m: float) -> None:
        self.fix, self.odom0, self.upm = fix, odom, units_per_m

    def pose(self, odom: tuple[float, float, float]) -> tuple[float, float, float]:
        return carry(self.fix, self.odom0, odom, self.upm)


class _Baseline(Protocol):
    status: str
    objects: int

    def pose(self, image_bgr: NDArray[np.uint8], stamp_ns: int,
             odom: tuple[float, float, float]) -> tuple[float, float, float] | None: ...


class OdometryLocaliser:
    """Odometry-only VTR: assume the repeat starts where the route starts in this direction
    (the teach start forward, the teach end backward) and dead-reckon from there."""

    def __init__(self, teach: TeachMap, direction: str, config: FollowingStageConfig) -> None:
        path = taught_path(keyframe_matrices(teach.keyframes), teach.metric_scale,
                           config.mount)
        i = 0 if direction == 'forward' else -1
        self.track = _OdometryDelta((float(path.xy[i, 0]), float(path.xy[i, 1]),
                                     float(path.heading[i])), (0.0, 0.0, 0.0),
                                    units_of(1.0, teach.metric_scale, 1.0))
        self.status, self.objects = 'assumed at the start of the route', 0

    def pose(self, image_bgr: NDArray[np.uint8], stamp_ns: int,
             odom: tuple[float, float, float]) -> tuple[float, float, float] | None:
        return self.track.pose(odom)


class ImageLocaliser:
    """Image-feature relocalisation against the teach keyframes (ORB + PnP, as ORB-SLAM), the
    pose carried by odometry between fixes for at most ``hold_s``."""

    def __init__(self, teach: TeachMap, image_reloc: ImageRelocalizer,
                 config: FollowingStageConfig, every: int = 2, hold_s: float = 3.0) -> None:
        self.image_reloc, self.every, self.hold_ns = image_reloc, every, int(hold_s * 1e9)
        self.fwd_units = units_of(config.mount.forward_m, teach.metric_scale)
        self.upm = units_of(1.0, teach.metric_scale, 1.0)
        self.track: _OdometryDelta | None = None
        self.fix_ns = 0
        self.k = 0
        self.fixes = 0
        self.status, self.objects = 'no image fix yet', 0

    def pose(self, image_bgr: NDArray[np.uint8], stamp_ns: int,
             odom: tuple[float, float, float]) -> tuple[float, float, float] | None:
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
            return None
        return self.track.pose(odom)


class _BaselineDriver:
    """A baseline's base poses into the follower stage (it is always 'relocalised' while it
    has a pose)."""

    def __init__(self, baseline: _Baseline, teach: TeachMap, config: FollowingStageConfig
                 ) -> None:
        self.baseline = baseline
        self.following = FollowingStage(config)
        self.following.set_teach_scale(teach.metric_scale)
        self.following.set_route(keyframe_matrices(teach.keyframes))
        self.following.set_objects(np.array([o.position[:2] for o in teach.objects]))

    def on_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> None:
        self.following.on_odometry(stamp_ns, x, y, yaw)

    def on_frame(self, stamp_ns: int, image_bgr: NDArray[np.uint8], bumper: int = 0) -> None:
        f = self.following
        f.on_bumper(bumper)
        odom = self.following.odometry.at(stamp_ns)  # the follower's history: the same samples
        pose = None if odom is None else self.baseline.pose(image_bgr, stamp_ns, odom)
        f.on_relocalization('RELOCALISED' if pose is not None else 'NOT_RELOCALISED')
        if pose is not None:
            f.pose, f.pose_stamp_s = pose, stamp_ns / 1e9

    def step(self, now_s: float) -> Command:
        return self.following.step(now_s)

    @property
    def status(self) -> str:
        return self.baseline.status

    @property
    def objects(self) -> int:
        return self.baseline.objects


SYSTEMS = ('semantic_vtr', 'paper', 'odometry', 'orb_images')
NEAR_START_M = 0.5  # contacts within this of a run's start are counted apart


class Loop(Protocol):
    """What :func:`closed_loop_frame` drives (:class:`RepeatEngine`, a baseline's driver)."""

    def on_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> Any: ...

    def on_frame(self, stamp_ns: int, image_bgr: NDArray[np.uint8], bumper: int = 0
                 ) -> Any: ...

    def step(self, now_s: float) -> Command: ...


def _slam_map_id(loop: Any) -> int:
    """The SLAM map of the loop's last frame (0: none yet, or a baseline, which has no SLAM
    step)."""
    last = getattr(loop, 'last', None)
    return 0 if last is None else int(last.map_id)


def _hand_on_odometry(sim: Simulator, loop: Loop) -> None:
    for sample in sim.pop_odometry():
        loop.on_odometry(sample.stamp_ns, *sample.pose)


def closed_loop_frame(sim: Simulator, loop: Loop, tick_ns: int, period_ns: int,
                      cmd: Command) -> tuple[SensorFrame, Command, int]:
    """One camera frame into ``loop``, then its control ticks (every ``period_ns`` from
    ``tick_ns``) until the next frame, each command driving the simulator on; the odometry is
    handed on as it is sampled, before the frame and before each tick -- the order of the DDS
    graph in lockstep (``bringup/lockstep.py``). The frame is consumed at its own instant,
    where a tick falls (camera and control rates are multiples): that tick acts on its pose, as
    the node does on a new pose at once (``FollowingStage.due``). The frame, the last command
    and the next tick."""
    frame = sim.advance_to_next_frame()
    _hand_on_odometry(sim, loop)
    loop.on_frame(frame.stamp_ns, frame.image_bgr, frame.bumper)
    while tick_ns < sim.next_frame_ns:
        sim.advance_until(tick_ns)
        _hand_on_odometry(sim, loop)
        cmd = loop.step(tick_ns / 1e9)
        sim.command(cmd.linear_mps, cmd.angular_rps)
        tick_ns += period_ns
    return frame, cmd, tick_ns


def run_repeat(scenario: Scenario, teach: TeachMap, detector: Detector,
               start: tuple[float, float, float], goal_pose: tuple[float, float, float],
               direction: str = 'forward', system: str = 'semantic_vtr',
               max_time_s: float = 150.0, seed: int = 0, world: SimWorld | None = None,
               image_reloc: ImageRelocalizer | None = None,
               configs: RepeatConfigs | None = None, trace: bool = False) -> RepeatResult:
    """Repeat the taught route from ``start`` (world) and score the end against ``goal_pose``
    (the world pose where the route ends in this direction).

    ``system``: ``semantic_vtr`` (this project), ``paper`` (the paper's relocalisation and
    controller), ``odometry`` (odometry only, from the route's start) or ``orb_images``
    (image-feature relocalisation; needs ``image_reloc``). ``configs``: the stages' configs
    (default: the nodes' ``config/<node>.yaml``); the scenario's camera mount is applied.
    ``trace``: keep every relocalisation of this project's and the paper's system with the
    frame's SLAM and true poses (:class:`RelocalisationEvent`).
    """
    if system not in SYSTEMS:
        raise ValueError(f'unknown system {system!r}; choose from {SYSTEMS}')
    cfg = repeat_configs(configs or node_configs(),
                         'paper' if system == 'paper' else 'semantic_vtr', direction,
                         scenario.camera.mount)
    sim = Simulator(scenario, start=start, seed=seed, ground_truth=False, world=world)
    loop: Any
    if system == 'odometry':
        loop = _BaselineDriver(OdometryLocaliser(teach, direction, cfg.following), teach,
                               cfg.following)
    elif system == 'orb_images':
        if image_reloc is None:
            raise ValueError('the orb_images system needs an ImageRelocalizer')
        loop = _BaselineDriver(ImageLocaliser(teach, image_reloc, cfg.following), teach,
                               cfg.following)
    else:
        loop = RepeatEngine(teach, detector, sim.camera, cfg)
    tick_ns = int(round(1e9 / cfg.following.control_hz))
    reloc_t = None
    traj, frame_ms = [], []
    estimates: list[tuple[float, float, float] | None] = []
    events: list[RelocalisationEvent] = []
    last_result = None
    t0 = sim.time_s
    cmd = Command(0.0, 0.0, FollowerState.WAITING, '')
    tick = sim.time_ns
    while sim.time_s - t0 < max_time_s:
        a = time.perf_counter()
        frame, cmd, tick = closed_loop_frame(sim, loop, tick, tick_ns, cmd)
        frame_ms.append((time.perf_counter() - a) * 1e3)
        if loop.following.relocalised and reloc_t is None:
            reloc_t = frame.stamp_ns / 1e9 - t0
        s = sim.state
        traj.append((s.x, s.y, s.yaw))
        estimates.append(loop.following.pose)
        result = getattr(loop, 'result', None)
        if trace and result is not None and result is not last_result:
            T = None if loop.last is None else loop.last.frame.T_map_cam
            events.append(RelocalisationEvent(frame.stamp_ns / 1e9 - t0, result,
                                              None if T is None else T.copy(),
                                              frame.true_pose, _slam_map_id(loop),
                                              loop.live, loop.localization.keyframes))
        last_result = result
        if cmd.state in (FollowerState.ARRIVED, FollowerState.GAVE_UP):
            break
    mapper = getattr(getattr(loop, 'mapping', None), 'mapper', None)
    repeat_map = tuple(mapper.objects()) if trace and mapper is not None else ()
    s = sim.state
    closest = {} if sim.footprints is None else \
        sim.footprints.closest(np.array([p[:2] for p in traj]))
    if world is None:
        sim.close()
    return RepeatResult(start, direction, cmd.state.value, cmd.reason, (s.x, s.y, s.yaw),
                        goal_pose, math.hypot(s.x - goal_pose[0], s.y - goal_pose[1]),
                        abs(math.degrees(float(wrap_angle(s.yaw - goal_pose[2])))),
                        sim.time_s - t0, reloc_t, loop.objects, loop.status, traj, estimates,
                        frame_ms, sim.contact_events, closest,
                        contacts_away_from_start=sim.contacts_beyond(start[:2], NEAR_START_M),
                        relocalisations=events, repeat_map=repeat_map,
                        repeat_map_id=_slam_map_id(loop),
                        localization=cfg.localization if trace else None)
