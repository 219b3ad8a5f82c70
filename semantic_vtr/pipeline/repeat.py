"""Closed-loop repeat in the simulator, in one process: camera -> SLAM + detector -> mapper ->
relocaliser -> follower -> the simulated Kobuki. No ROS; the same core classes as the nodes."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import time
from typing import Any

import cv2
import numpy as np

from semantic_vtr.core.detector import Detector
from semantic_vtr.core.follower import (base_pose_from_camera, FollowerConfig, FollowerState,
                                        GoalFollower, TaughtPath)
from semantic_vtr.core.geometry import matrix_from_quat, wrap_angle, yaw_from_quat
from semantic_vtr.core.mapper import SemanticMapper
from semantic_vtr.core.relocalization import ObjectSet, Relocalizer, RobustConfig
from semantic_vtr.core.slam import MonoSlam, SlamState
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.simulator import Simulator
from semantic_vtr.sim.world import SimWorld

__all__ = ['RepeatResult', 'taught_path_of', 'route_goals', 'run_repeat']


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
                'relocalisation': self.relocalisation}


def taught_path_of(teach: TeachMap, camera_forward_m: float = 0.10) -> TaughtPath:
    fwd = camera_forward_m / teach.metric_scale if teach.metric_scale else 0.0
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


def run_repeat(scenario: Scenario, teach: TeachMap, detector: Detector,
               start: tuple[float, float, float], goal_pose: tuple[float, float, float],
               direction: str = 'forward', controller: str = 'pursuit',
               reloc_method: str = 'robust', max_time_s: float = 150.0, seed: int = 0,
               world: SimWorld | None = None, reloc_every: int = 5) -> RepeatResult:
    """Repeat the taught route from ``start`` (world) and score the end against ``goal_pose``
    (the world pose where the route ends in this direction)."""
    sim = Simulator(scenario, start=start, seed=seed, ground_truth=False, world=world)
    camera_height_m = scenario.camera.height_m
    if world is not None:
        for i, o in enumerate(scenario.objects):
            world.move_object(i, o.x, o.y, o.yaw_rad)
    slam = MonoSlam(sim.camera)
    mapper = SemanticMapper(sim.camera)
    reloc = Relocalizer(ObjectSet.from_objects(teach.objects), reloc_method,
                        RobustConfig(min_inliers=4, inlier_threshold_rel=0.15,
                                     first_fix_margin=1))
    follower = GoalFollower(taught_path_of(teach), FollowerConfig(direction=direction,
                                                                  controller=controller))
    fwd_units = 0.10 / teach.metric_scale if teach.metric_scale else 0.0
    relocalised = False
    reloc_t = None
    result = None
    traj, frame_ms = [], []
    estimates: list[tuple[float, float, float] | None] = []
    k = 0
    t0 = sim.time_s
    state = FollowerState.WAITING
    reason = ''
    while sim.time_s - t0 < max_time_s:
        frame = sim.advance_to_next_frame()
        a = time.perf_counter()
        o = sim.odom
        out = slam.process(cv2.cvtColor(frame.image_bgr, cv2.COLOR_BGR2GRAY), frame.stamp_ns,
                           (o.x, o.y))
        k += 1
        pose = None
        if out.T_map_cam is not None:
            dets = detector.detect(frame.image_bgr, frame.stamp_ns)
            mapper.update(out.T_map_cam, out.points_xyz, out.points_uv, dets)
            if k % reloc_every == 0:
                # metres per unit of both maps known: the repeat -> teach scale is known. The
                # repeat's from wheel odometry once SLAM has estimated it, until then from the
                # camera's known height above the floor plane (at once, but rougher: +-15 %)
                live_scale, tol = slam.metric_scale, 0.2
                if not live_scale:
                    live_scale, tol = mapper.metric_scale(camera_height_m), 0.15
                if teach.metric_scale and live_scale:
                    reloc.config = replace(reloc.config, scale_tolerance=tol,
                                           expected_scale=live_scale / teach.metric_scale)
                result = reloc.update(ObjectSet.from_objects(mapper.objects()))
                relocalised = result.ok
                if relocalised and reloc_t is None:
                    reloc_t = sim.time_s - t0
            if result is not None and result.ok and result.transform is not None:
                pose = base_pose_from_camera(result.transform.apply_pose(out.T_map_cam),
                                            fwd_units)
        slam_ok = slam.state in (SlamState.TRACKING, SlamState.RELOCALISED)
        cmd = follower.step(sim.time_s, pose, sim.time_s if pose else None,
                            relocalised and pose is not None, slam_ok or not relocalised)
        sim.command(cmd.linear_mps, cmd.angular_rps)
        frame_ms.append((time.perf_counter() - a) * 1e3)
        s = sim.state
        traj.append((s.x, s.y, s.yaw))
        estimates.append(pose)
        state, reason = cmd.state, cmd.reason
        if state in (FollowerState.ARRIVED, FollowerState.GAVE_UP):
            break
    s = sim.state
    if world is None:
        sim.close()
    return RepeatResult(start, direction, state.value, reason, (s.x, s.y, s.yaw), goal_pose,
                        math.hypot(s.x - goal_pose[0], s.y - goal_pose[1]),
                        abs(math.degrees(float(wrap_angle(s.yaw - goal_pose[2])))),
                        sim.time_s - t0, reloc_t, len(mapper.objects()),
                        '' if result is None else f'{result.state.value}: {result.reason}',
                        traj, estimates, frame_ms)
