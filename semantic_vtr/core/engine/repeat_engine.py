"""The repeat graph's stages driven synchronously: the odometry as it is sampled, one camera
frame at a time, then the control steps until the next frame, in the order the DDS graph runs
them in lockstep (SLAM; the pose put in the teach map; the detector; the mapper; the
relocaliser on a due live map; the follower's inputs; the follower at each control tick). The
in-process closed loop (``pipeline/repeat.py``) is this engine and a simulator; the nodes wrap
the same stages, with the same configs, loaded from the same ``config/<node>.yaml``."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.detector import Detector
from semantic_vtr.core.engine.following_stage import FollowingStage, FollowingStageConfig
from semantic_vtr.core.engine.localization_stage import (LocalizationStage,
                                                         LocalizationStageConfig)
from semantic_vtr.core.engine.mapping_stage import MappingStage, MappingStageConfig
from semantic_vtr.core.engine.slam_stage import SlamStage, SlamStageConfig, SlamStep
from semantic_vtr.core.follower import Command
from semantic_vtr.core.geometry import pose_as_sent
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.relocalization import RelocalizationResult
from semantic_vtr.core.schemas import SemanticMapMessage
from semantic_vtr.core.teach_map import Keyframe, TeachMap

__all__ = ['REPEAT_SYSTEMS', 'RepeatConfigs', 'repeat_configs', 'keyframe_matrices',
           'RepeatEngine']

# the systems the repeat graph runs: this project's, and the paper's (its relocalisation and
# its rotate-then-drive controller; the same SLAM, detector, mapper and search)
REPEAT_SYSTEMS = {'semantic_vtr': ('robust', 'pursuit'), 'paper': ('paper', 'paper')}


@dataclass(frozen=True)
class RepeatConfigs:
    """The configs of the repeat graph's stages (the nodes' parameters)."""

    slam: SlamStageConfig = field(default_factory=SlamStageConfig)
    mapping: MappingStageConfig = field(default_factory=MappingStageConfig)
    localization: LocalizationStageConfig = field(default_factory=LocalizationStageConfig)
    following: FollowingStageConfig = field(default_factory=FollowingStageConfig)


def repeat_configs(base: RepeatConfigs, system: str = 'semantic_vtr',
                   direction: str = 'forward', mount: CameraMount | None = None
                   ) -> RepeatConfigs:
    """``base`` for one repeat: the system's relocalisation method and controller, the
    direction, and (a simulator's, a robot's) camera mount for every stage that uses it."""
    if system not in REPEAT_SYSTEMS:
        raise ValueError(f'unknown system {system!r}; choose from {sorted(REPEAT_SYSTEMS)}')
    method, controller = REPEAT_SYSTEMS[system]
    m = mount or base.following.mount
    return RepeatConfigs(
        slam=replace(base.slam, slam=replace(base.slam.slam, mount=m)),
        mapping=replace(base.mapping, mount=m, mode='repeat'),
        localization=replace(base.localization, method=method),
        following=replace(base.following, mount=m, follower=replace(
            base.following.follower, direction=direction, controller=controller)))


def keyframe_matrices(keyframes: tuple[Keyframe, ...]) -> NDArray[np.float64]:
    """``(K, 4, 4)`` camera poses of teach keyframes."""
    return np.array([k.matrix for k in keyframes]).reshape(-1, 4, 4)


class RepeatEngine:
    """A repeat against ``teach``: call :meth:`on_odometry` for each odometry sample,
    :meth:`on_frame` for each camera frame and :meth:`step` at each control tick."""

    def __init__(self, teach: TeachMap, detector: Detector, camera: PinholeCamera,
                 configs: RepeatConfigs | None = None) -> None:
        cfg = configs or RepeatConfigs()
        self.detector = detector
        # a frame's work, a keyframe's included, is done before the next (synchronous)
        self.slam = SlamStage(replace(cfg.slam, keyframe_adjustment='inline'), camera)
        self.mapping = MappingStage(cfg.mapping, camera)
        self.localization = LocalizationStage(
            teach, replace(cfg.localization, map_relocalisation='inline'))
        self.following = FollowingStage(cfg.following)
        # what the relocalizer latches for the follower: the teach scale, route and objects
        self.following.set_teach_scale(teach.metric_scale)
        route = keyframe_matrices(teach.keyframes)
        self.following.set_route(route)
        self.following.set_objects(np.array([o.position[:2] for o in teach.objects]))
        covered = self.localization.relocalisable_keyframes()
        self.following.set_trip_targets(None if covered is None else route[covered])
        self.result: RelocalizationResult | None = None
        self.live: SemanticMapMessage | None = None  # the live map it was made from
        self.last: SlamStep | None = None

    def on_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> None:
        """A wheel-odometry sample, for SLAM (at each image's instant) and the follower (its
        pose carried to each control step), as both nodes subscribe ``odom``."""
        self.slam.on_odometry(stamp_ns, x, y, yaw)
        self.following.on_odometry(stamp_ns, x, y, yaw)

    def on_frame(self, stamp_ns: int, image_bgr: NDArray[np.uint8], bumper: int = 0
                 ) -> SlamStep | None:
        """One camera frame (and the bumper presses since the last; the odometry up to its
        instant given first); None if SLAM refused it."""
        self.following.on_bumper(bumper)
        h, w = image_bgr.shape[:2]
        if self.slam.refuse(stamp_ns, w, h) is not None:
            return None
        step = self.slam.process(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY), stamp_ns)
        self.last = step
        f = self.following
        f.on_tracking(step.tracking)
        f.on_free_ahead(step.free_ahead_m)
        f.on_feature_balance(step.feature_balance)
        if self.mapping.new_map(step.map_id):
            self.result = None
        self.localization.new_map(step.map_id)  # as the relocalizer node hears slam/map_id
        keyframes = self.slam.finish()  # as slam_frontend publishes them after the pose
        if keyframes is not None:
            self.mapping.set_keyframes(keyframes)
            self.localization.set_keyframes(keyframe_matrices(keyframes))
        self.mapping.set_metric_scale(step.metric_scale)
        if step.frame.T_map_cam is None:
            return step
        # poses are handed on as a pose message carries them (slam/pose, vtr/pose)
        T = pose_as_sent(step.frame.T_map_cam)
        T_teach = self.localization.locate(T, stamp_ns)
        if T_teach is not None:
            f.on_pose(pose_as_sent(T_teach), stamp_ns / 1e9)
        else:  # as the relocalizer publishes vtr/pose_hypothesis
            T_hyp = self.localization.locate_hypothesis(T, stamp_ns)
            if T_hyp is not None:
                f.on_hypothesis(pose_as_sent(T_hyp), stamp_ns / 1e9)
        live = self.mapping.update(stamp_ns, T, step.frame.points_xyz, step.frame.points_uv,
                                   self.detector.detect(image_bgr, stamp_ns))
        if live is not None:
            self.live = live
            self.result = self.localization.on_map(live)
            f.on_relocalization(self.result.state.value, self.result.confidence)
        return step

    def step(self, now_s: float) -> Command:
        """One control step at ``now_s`` (the clock of the frames' stamps)."""
        return self.following.step(now_s)

    @property
    def status(self) -> str:
        r = self.result
        return '' if r is None else f'{r.state.value}: {r.reason}'

    @property
    def objects(self) -> int:
        return 0 if self.mapping.mapper is None else len(self.mapping.mapper.objects())
