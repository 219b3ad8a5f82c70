"""``relocalizer``: the live repeat semantic map against the teach map (4-DoF similarity).

Subscribes ``semantic_map`` (the mapper's live repeat map, JSON, transient-local),
``slam/pose`` (PoseStamped in ``slam_map``) and ``slam/keyframes`` (the repeat keyframes, for the
view check: a fix is refused when too many teach objects it puts in view were not seen).
Publishes ``vtr/relocalization`` (JSON: state, reason, transform, matches, inliers, residual,
confidence; transient-local), ``vtr/pose`` (the camera pose in ``teach_map``, stamped with the
SLAM pose stamp; only while RELOCALISED), ``vtr/teach_path`` (nav_msgs/Path of the teach
keyframes, transient-local), ``vtr/teach_objects`` (geometry_msgs/PoseArray of the teach map's
object positions in ``teach_map``, transient-local: the follower passes them) and
``vtr/teach_scale`` (std_msgs/Float64, metres per teach-map unit, transient-local; when the
teach map has one).

Re-estimates on every new map (continuous relocalisation, the previous estimate as a prior).
The repeat -> teach scale is expected from both maps' metres per unit (the live map says
whether its scale came from odometry or the floor plane, which sets the tolerance); a new
``slam_map_id`` in the live map (SLAM started a new map) drops the prior.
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
from semantic_vtr.core.relocalization import (ObjectSet, RelocalizationResult, Relocalizer,
                                              RelocState, RobustConfig, SCALE_SOURCES,
                                              with_scale_prior)
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.errors import ConfigError, ConversionError, SchemaError
from semantic_vtr.nodes.common import declare, latched_qos, reliable_qos, run_node

__all__ = ['RelocalizerNode', 'main']


class RelocalizerNode(Node):
    """Thin wrapper around :class:`~semantic_vtr.core.relocalization.Relocalizer`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('relocalizer', **kwargs)
        path = declare(self, 'teach_map', '', 'Teach-map file (required).')
        method = declare(self, 'method', 'robust', "'robust' (default) or 'paper' (baseline).")
        cfg = RobustConfig(
            inlier_threshold_rel=declare(self, 'inlier_threshold_rel', 0.10,
                                         'Inlier distance / teach-map size [-].',
                                         float_range=(0.001, 1.0)),
            min_inliers=declare(self, 'min_inliers', 4, 'Objects that must agree.',
                                int_range=(2, 100)),
            min_labels=declare(self, 'min_labels', 2,
                               'Distinct labels among the agreeing objects.',
                               int_range=(1, 100)),
            max_hypotheses=declare(self, 'max_hypotheses', 600,
                                   'Hypothesis budget (exhaustive below it).',
                                   int_range=(10, 100000)))
        self.map_frame = declare(self, 'teach_frame_id', 'teach_map', 'Frame of vtr/pose.')
        if not path:
            raise ConfigError('parameter teach_map is empty: give the teach-map file')
        if method not in ('robust', 'paper'):
            raise ConfigError(f"parameter method must be 'robust' or 'paper', got {method!r}")
        self.teach_map = TeachMap.load(path)
        # the view check (negative evidence) needs the camera, the teach map's metric scale
        # and the repeat keyframes (slam/keyframes)
        self.core = Relocalizer(ObjectSet.from_objects(self.teach_map.objects), method, cfg,
                                camera=self.teach_map.camera,
                                teach_m_per_unit=self.teach_map.metric_scale)
        self.keyframes: np.ndarray | None = None
        self.result: RelocalizationResult | None = None
        self.slam_map_id = 0
        self.pub_result = self.create_publisher(String, 'vtr/relocalization', latched_qos())
        self.pub_pose = self.create_publisher(PoseStamped, 'vtr/pose', reliable_qos())
        self.pub_path = self.create_publisher(Path, 'vtr/teach_path', latched_qos())
        self.pub_scale = self.create_publisher(Float64, 'vtr/teach_scale', latched_qos())
        self.pub_objects = self.create_publisher(PoseArray, 'vtr/teach_objects', latched_qos())
        group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(String, 'semantic_map', self._on_map, latched_qos(),
                                 callback_group=group)
        self.create_subscription(PoseStamped, 'slam/pose', self._on_pose, reliable_qos())
        self.create_subscription(Path, 'slam/keyframes', self._on_keyframes, latched_qos(),
                                 callback_group=group)
        kf = self.teach_map.keyframes
        if self.teach_map.metric_scale:
            self.pub_scale.publish(Float64(data=float(self.teach_map.metric_scale)))
        self.pub_path.publish(cv.keyframes_to_path(
            self.teach_map.keyframe_positions, [k.orientation_xyzw for k in kf],
            [k.stamp_ns for k in kf], self.map_frame))
        self.pub_objects.publish(cv.points_to_pose_array(
            np.array([o.position for o in self.teach_map.objects]), self.map_frame))
        self.get_logger().info(f'teach map {path}: {len(self.teach_map.objects)} objects, '
                               f'{len(kf)} keyframes; method {method}')

    def _on_map(self, msg: String) -> None:
        try:
            live = cv.msg_to_semantic_map(msg)
        except SchemaError as err:
            self.get_logger().error(f'dropped a semantic map: {err}', throttle_duration_sec=2.0)
            return
        map_id = live.extras.get('slam_map_id', 0)
        if map_id != self.slam_map_id:  # the repeat map was started anew: the prior is void
            self.slam_map_id = map_id
            self.core.reset()
            self.result = None
            self.keyframes = None  # the old map's; the new ones come on slam/keyframes
        source, live_scale = live.extras.get('scale_source') or 'odometry', live.metric_scale
        if source not in SCALE_SOURCES:
            self.get_logger().error(f'unknown scale_source {source!r} in the semantic map: '
                                    'no scale prior', throttle_duration_sec=5.0)
            source, live_scale = 'odometry', None
        self.core.config = with_scale_prior(self.core.config, live_scale, source,
                                            self.teach_map.metric_scale)
        result = self.core.update(ObjectSet.from_objects(live.objects), self.keyframes)
        self.result = result
        self.pub_result.publish(String(data=result.to_message(live.stamp_ns).to_json()))
        if result.state != RelocState.RELOCALISED:
            self.get_logger().info(f'{result.state.value}: {result.reason}',
                                   throttle_duration_sec=2.0)

    def _on_keyframes(self, msg: Path) -> None:
        try:
            self.keyframes = np.array([cv.pose_to_matrix(p.pose) for p in msg.poses]
                                      ).reshape(-1, 4, 4)
        except ConversionError as err:
            self.get_logger().error(f'dropped slam/keyframes: {err}', throttle_duration_sec=2.0)

    def _on_pose(self, msg: PoseStamped) -> None:
        if self.result is None or not self.result.ok or self.result.transform is None:
            return
        try:
            T = cv.pose_to_matrix(msg.pose)
        except ConversionError as err:
            self.get_logger().error(f'dropped a SLAM pose: {err}', throttle_duration_sec=2.0)
            return
        T_teach = self.result.transform.apply_pose(T)
        self.pub_pose.publish(cv.pose_stamped(T_teach, cv.stamp_to_ns(msg.header.stamp),
                                              self.map_frame))


def main(args: list[str] | None = None) -> None:
    run_node(RelocalizerNode, args)


if __name__ == '__main__':
    main()
