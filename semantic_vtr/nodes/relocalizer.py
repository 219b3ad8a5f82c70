"""``relocalizer``: the live repeat semantic map against the teach map, a 4-DoF similarity (a
thin adapter around :class:`~semantic_vtr.core.engine.LocalizationStage`).

Subscribes ``slam/keyframes`` (the repeat keyframes, for the view check: a fix is refused when
too many teach objects it puts in view were not seen), ``slam/pose`` (PoseStamped in
``slam_map``) and ``semantic_map`` (the mapper's live repeat map, JSON, transient-local).
Publishes ``vtr/relocalization`` (JSON: state, reason, transform, matches, inliers, residual,
confidence; transient-local) on each live map, ``vtr/pose`` (the camera pose in ``teach_map``,
stamped with the SLAM pose stamp; only while RELOCALISED: placed with the newest estimate from a
live map of an earlier frame), and, latched at start-up: ``vtr/teach_path`` (nav_msgs/Path of the
teach keyframes), ``vtr/teach_objects`` (geometry_msgs/PoseArray of the teach map's object
positions in ``teach_map``: the follower passes them) and ``vtr/teach_scale`` (std_msgs/Float64,
metres per teach-map unit; when the teach map has one).
"""
from __future__ import annotations

from typing import Any

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Float64, String

from semantic_vtr import conversions as cv
from semantic_vtr.core.engine import LocalizationStage, LocalizationStageConfig
from semantic_vtr.core.relocalization import RelocalizationResult, RelocState
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.errors import ConfigError, ConversionError, SchemaError
from semantic_vtr.nodes.common import (declare_config, GuardedCallbacks, latched_qos,
                                       reliable_qos, run_node)

__all__ = ['RelocalizerNode', 'main']


class RelocalizerNode(GuardedCallbacks, Node):
    """Thin adapter around :class:`~semantic_vtr.core.engine.LocalizationStage`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('relocalizer', **kwargs)
        self.config: LocalizationStageConfig = declare_config(self, LocalizationStageConfig,
                                                              self._on_config)
        if not self.config.teach_map:
            raise ConfigError('parameter teach_map is empty: give the teach-map file')
        self.teach_map = TeachMap.load(self.config.teach_map)
        self.stage = LocalizationStage(self.teach_map, self.config)
        frame = self.config.teach_frame_id
        self.pub_result = self.create_publisher(String, 'vtr/relocalization', latched_qos())
        self.pub_pose = self.create_publisher(PoseStamped, 'vtr/pose', reliable_qos())
        self.pub_path = self.create_publisher(Path, 'vtr/teach_path', latched_qos())
        self.pub_scale = self.create_publisher(Float64, 'vtr/teach_scale', latched_qos())
        self.pub_objects = self.create_publisher(PoseArray, 'vtr/teach_objects', latched_qos())
        # the keyframes before a live map of the same frame (one wait with both: this order)
        group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(Path, 'slam/keyframes', self._on_keyframes, latched_qos(),
                                 callback_group=group)
        self.create_subscription(PoseStamped, 'slam/pose', self._on_pose, reliable_qos(),
                                 callback_group=group)
        self.create_subscription(String, 'semantic_map', self._on_map, latched_qos(),
                                 callback_group=group)
        kf = self.teach_map.keyframes
        if self.teach_map.metric_scale:
            self.pub_scale.publish(Float64(data=float(self.teach_map.metric_scale)))
        self.pub_path.publish(cv.keyframes_to_path(
            self.teach_map.keyframe_positions, [k.orientation_xyzw for k in kf],
            [k.stamp_ns for k in kf], frame))
        self.pub_objects.publish(cv.points_to_pose_array(
            np.array([o.position for o in self.teach_map.objects]).reshape(-1, 3), frame))
        self.get_logger().info(f'teach map {self.config.teach_map}: '
                               f'{len(self.teach_map.objects)} objects, {len(kf)} keyframes; '
                               f'method {self.config.method}')

    @property
    def result(self) -> RelocalizationResult | None:
        return self.stage.result

    def _on_config(self, config: LocalizationStageConfig) -> None:
        self.config = config
        self.stage.set_config(config)

    def _on_map(self, msg: String) -> None:
        try:
            live = cv.msg_to_semantic_map(msg)
        except SchemaError as err:
            self.get_logger().error(f'dropped a semantic map: {err}', throttle_duration_sec=2.0)
            return
        result = self.stage.on_map(live)
        if self.stage.warning:
            self.get_logger().error(self.stage.warning, throttle_duration_sec=5.0)
        self.pub_result.publish(String(data=result.to_message(live.stamp_ns).to_json()))
        if result.state != RelocState.RELOCALISED:
            self.get_logger().info(f'{result.state.value}: {result.reason}',
                                   throttle_duration_sec=2.0)

    def _on_keyframes(self, msg: Path) -> None:
        try:
            self.stage.set_keyframes(np.array([cv.pose_to_matrix(p.pose) for p in msg.poses]
                                              ).reshape(-1, 4, 4))
        except ConversionError as err:
            self.get_logger().error(f'dropped slam/keyframes: {err}', throttle_duration_sec=2.0)

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            T = cv.pose_to_matrix(msg.pose)
        except ConversionError as err:
            self.get_logger().error(f'dropped a SLAM pose: {err}', throttle_duration_sec=2.0)
            return
        stamp = cv.stamp_to_ns(msg.header.stamp)
        T_teach = self.stage.locate(T, stamp)
        if T_teach is not None:
            self.pub_pose.publish(cv.pose_stamped(T_teach, stamp, self.config.teach_frame_id))


def main(args: list[str] | None = None) -> None:
    run_node(RelocalizerNode, args)


if __name__ == '__main__':
    main()
