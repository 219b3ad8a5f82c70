"""``relocalizer``: the live repeat semantic map against the teach map, a 4-DoF similarity (a
thin adapter around :class:`~semantic_vtr.core.engine.LocalizationStage`).

Subscribes ``slam/keyframes`` (the repeat keyframes, for the view check: a fix is refused when
too many teach objects it puts in view were not seen), ``slam/map_id`` (std_msgs/UInt32,
latched: a new one voids the estimates so far, no pose is placed until a live map of the new
SLAM map is relocalised, and ``vtr/relocalization`` says NOT_RELOCALISED at once, stamped with
the newest input stamp: the node reads no clock),
``slam/pose`` (PoseStamped in ``slam_map``) and ``semantic_map`` (the mapper's live repeat map,
JSON, transient-local). A live map is relocalised in a thread of its own by default
(``map_relocalisation``): the poses that arrive meanwhile are placed at once, with the estimate
before it, instead of waiting for it.
Publishes ``vtr/relocalization`` (JSON: state, reason, transform, matches, inliers, residual,
confidence; transient-local) on each live map, ``vtr/pose`` (the camera pose in ``teach_map``,
stamped with the SLAM pose stamp; only while RELOCALISED: placed with the newest estimate from a
live map of an earlier frame), ``vtr/pose_hypothesis`` (the same, while the newest estimate is
short of a fix but a search hypothesis: ``hypothesis_min_inliers``; only the search uses it),
and, latched at start-up: ``vtr/teach_path`` (nav_msgs/Path of the
teach keyframes), ``vtr/teach_path_relocalisable`` (those of them around which the teach map
holds objects enough for a fix with the thresholds set, :func:`~semantic_vtr.core.coverage.
route_coverage`: the search's trips go there; again when the thresholds change),
``vtr/teach_objects`` (geometry_msgs/PoseArray of the teach map's object
positions in ``teach_map``: the follower passes them) and ``vtr/teach_scale`` (std_msgs/Float64,
metres per teach-map unit; when the teach map has one).

In metres, REP-105 (:mod:`semantic_vtr.core.frames`; when the teach map has a metric scale):
``/tf`` ``map -> odom`` (from the relocalised base pose and the wheel odometry at its instant,
stamped ``transform_tolerance_s`` ahead) and ``map -> slam_map`` while relocalised, and, with
``publish_odom_tf``, ``odom -> base_link`` from ``odom`` (``publish_camera_tf``: the static
``base_link -> camera_optical_frame`` of the camera mount); ``vtr/base_pose``
(PoseWithCovarianceStamped of ``base_link`` in ``map``, the covariance from the relocalisation's
predicted errors), latched ``vtr/route`` (nav_msgs/Path of the taught ``base_link`` poses in
``map``: Nav2's ``FollowPath`` input), ``vtr/objects`` (vision_msgs/Detection3DArray of the
teach objects in ``map``) and ``vtr/map_markers`` (MarkerArray: the teach objects, namespace
``teach``, and the live map's objects where the newest estimate puts them, ``live``; a colour
per class, a text label each).
"""
from __future__ import annotations

from typing import Any, Sequence

from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Float64, String, UInt32
from tf2_msgs.msg import TFMessage
from vision_msgs.msg import Detection3DArray
from visualization_msgs.msg import MarkerArray

from semantic_vtr import conversions as cv, standard_msgs as sm
from semantic_vtr.core.engine import LocalizationStage, LocalizationStageConfig
from semantic_vtr.core.relocalization import RelocalizationResult, RelocState
from semantic_vtr.core.teach_map import Keyframe, TeachMap
from semantic_vtr.errors import ConfigError, ConversionError, SchemaError
from semantic_vtr.core.schemas import SemanticMapMessage
from semantic_vtr.nodes.common import (declare_config, GuardedCallbacks, latched_qos,
                                       odometry_callback, reliable_qos, run_node)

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
        self.pub_hypothesis = self.create_publisher(PoseStamped, 'vtr/pose_hypothesis',
                                                    reliable_qos())
        self.pub_path = self.create_publisher(Path, 'vtr/teach_path', latched_qos())
        self.pub_path_relocalisable = self.create_publisher(
            Path, 'vtr/teach_path_relocalisable', latched_qos())
        self.pub_scale = self.create_publisher(Float64, 'vtr/teach_scale', latched_qos())
        self.pub_objects = self.create_publisher(PoseArray, 'vtr/teach_objects', latched_qos())
        self.pub_tf = self.create_publisher(TFMessage, '/tf', reliable_qos(100))
        self.pub_base = self.create_publisher(PoseWithCovarianceStamped, 'vtr/base_pose',
                                              reliable_qos())
        self.pub_route = self.create_publisher(Path, 'vtr/route', latched_qos())
        self.pub_objects_3d = self.create_publisher(Detection3DArray, 'vtr/objects',
                                                    latched_qos())
        self.pub_markers = self.create_publisher(MarkerArray, 'vtr/map_markers', latched_qos())
        if self.config.publish_camera_tf:
            f = self.config.frames
            self.pub_tf_static = self.create_publisher(TFMessage, '/tf_static', latched_qos())
            self.pub_tf_static.publish(sm.camera_tf_static(self.config.mount, 0, f.base_frame,
                                                           f.camera_frame))
        # the keyframes before a live map of the same frame (one wait with both: this order)
        group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(Path, 'slam/keyframes', self._on_keyframes, latched_qos(),
                                 callback_group=group)
        self.create_subscription(UInt32, 'slam/map_id', self._on_map_id, latched_qos(),
                                 callback_group=group)
        self.create_subscription(PoseStamped, 'slam/pose', self._on_pose, reliable_qos(),
                                 callback_group=group)
        self.create_subscription(String, 'semantic_map', self._on_map, latched_qos(),
                                 callback_group=group)
        self.create_subscription(Odometry, 'odom', odometry_callback(self, self._on_odometry),
                                 reliable_qos(50), callback_group=group)
        self._relocalised = self.create_guard_condition(self._on_relocalised,
                                                        callback_group=group)
        # the newest stamp of a pose, live map or odometry sample taken: what a message of
        # the node's own making is stamped with (it reads no clock: off /clock in the bringup)
        self._newest_ns = 0
        kf = self.teach_map.keyframes
        if self.teach_map.metric_scale:
            self.pub_scale.publish(Float64(data=float(self.teach_map.metric_scale)))
        self.pub_path.publish(self._keyframe_path(kf))
        self.pub_objects.publish(cv.points_to_pose_array(
            np.array([o.position for o in self.teach_map.objects]).reshape(-1, 3), frame))
        self._publish_relocalisable()
        self._publish_metric_teach_map()
        self.get_logger().info(f'teach map {self.config.teach_map}: '
                               f'{len(self.teach_map.objects)} objects, {len(kf)} keyframes; '
                               f'method {self.config.method}')

    def _keyframe_path(self, keyframes: Sequence[Keyframe]) -> Path:
        """Teach keyframes as a nav_msgs/Path in ``teach_frame_id``."""
        return cv.keyframes_to_path(
            np.array([k.position for k in keyframes]).reshape(-1, 3),
            np.array([k.orientation_xyzw for k in keyframes]).reshape(-1, 4),
            [k.stamp_ns for k in keyframes], self.config.teach_frame_id)

    def _publish_relocalisable(self) -> None:
        """The teach keyframes from which the teach map can relocalise (with the thresholds
        now set), latched; nothing when that is not known (no metric scale)."""
        covered = self.stage.relocalisable_keyframes()
        if covered is None:
            return
        kf = [self.teach_map.keyframes[i] for i in covered]
        self.pub_path_relocalisable.publish(self._keyframe_path(kf))
        self.get_logger().info(f'relocalisable from {len(kf)} of '
                               f'{len(self.teach_map.keyframes)} teach keyframes')

    def _publish_metric_teach_map(self) -> None:
        """The route, the objects and their markers in ``map`` (metres), latched."""
        metric, frame = self.stage.metric, self.config.frames.map_frame
        if metric is None:
            self.get_logger().warning('the teach map has no metric scale: no /tf, no metric '
                                      'poses, route or objects (only the teach_map topics)')
            return
        kf, objects = self.teach_map.keyframes, self.teach_map.objects
        T_cams = np.array([k.matrix for k in kf]).reshape(-1, 4, 4)
        self.pub_route.publish(sm.metric_path(metric.route(T_cams), [k.stamp_ns for k in kf],
                                              frame))
        ids, labels = [o.id for o in objects], [o.label for o in objects]
        positions = metric.points(np.array([o.position for o in objects]).reshape(-1, 3))
        self.pub_objects_3d.publish(sm.objects_3d(ids, labels, positions, 0, frame))
        self._teach_markers = sm.object_markers(ids, labels, positions, 0, frame, 'teach')
        self.pub_markers.publish(self._teach_markers)

    def _publish_live_markers(self, live: SemanticMapMessage) -> None:
        """The live map's objects through the fix, in metres, as markers beside the teach
        map's."""
        teach_xyz = self.stage.placed_objects(live)
        metric = self.stage.metric
        if metric is None or teach_xyz is None:
            return
        live_markers = sm.object_markers([o.id for o in live.objects],
                                         [o.label for o in live.objects], metric.points(teach_xyz),
                                         live.stamp_ns, self.config.frames.map_frame, 'live',
                                         size=0.15, alpha=0.6)
        arr = MarkerArray(markers=list(self._teach_markers.markers) + list(live_markers.markers))
        self.pub_markers.publish(arr)

    def _on_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """An odometry sample into the stage and, with ``publish_odom_tf``, onto ``/tf``
        (only a sample the stage took: finite and in order)."""
        if not self.stage.on_odometry(stamp_ns, x, y, yaw):
            return False
        self._newest_ns = max(self._newest_ns, stamp_ns)
        if self.config.publish_odom_tf:
            f = self.config.frames
            self.pub_tf.publish(sm.planar_tf(x, y, yaw, stamp_ns, f.odom_frame, f.base_frame))
        return True

    def _publish_fix(self, T_teach: np.ndarray, stamp: int) -> None:
        fix = self.stage.fix(T_teach, stamp)
        if fix is None:
            return
        f = self.config.frames
        self.pub_base.publish(sm.pose_with_covariance(fix.T_map_base, fix.covariance, stamp,
                                                      f.map_frame))
        if not self.config.publish_tf:
            return
        ahead = stamp + int(self.config.transform_tolerance_s * 1e9)
        tfs = [sm.transform_stamped(fix.T_map_slam, stamp, f.map_frame, f.slam_frame)]
        if fix.T_map_odom is not None:
            tfs.append(sm.transform_stamped(fix.T_map_odom, ahead, f.map_frame, f.odom_frame))
        self.pub_tf.publish(sm.tf_message(*tfs))

    @property
    def result(self) -> RelocalizationResult | None:
        return self.stage.result

    def _on_config(self, config: LocalizationStageConfig) -> None:
        robust = self.config.robust
        self.config = config
        self.stage.set_config(config)
        if config.robust != robust:
            self._publish_relocalisable()  # the thresholds decide where a fix is possible

    def _on_map(self, msg: String) -> None:
        try:
            live = cv.msg_to_semantic_map(msg)
        except SchemaError as err:
            self.get_logger().error(f'dropped a semantic map: {err}', throttle_duration_sec=2.0)
            return
        self._newest_ns = max(self._newest_ns, live.stamp_ns)
        if self.config.map_relocalisation == 'inline':
            self._publish_result(live, self.stage.on_map(live))
        else:  # its result in _on_relocalised, the poses placed meanwhile
            self.stage.submit_map(live, self._relocalised.trigger)

    def _on_relocalised(self) -> None:
        """A background relocalisation is done (``map_relocalisation: background``)."""
        for live, result in self.stage.collect():
            self._publish_result(live, result)

    def _publish_result(self, live: SemanticMapMessage, result: RelocalizationResult) -> None:
        if self.stage.warning:
            self.get_logger().error(self.stage.warning, throttle_duration_sec=5.0)
        self.pub_result.publish(String(data=result.to_message(live.stamp_ns).to_json()))
        self._publish_live_markers(live)
        if result.state != RelocState.RELOCALISED:
            self.get_logger().info(f'{result.state.value}: {result.reason}',
                                   throttle_duration_sec=2.0)

    def _on_map_id(self, msg: UInt32) -> None:
        if not self.stage.new_map(int(msg.data)):
            return
        why = f'SLAM started map {msg.data}: relocalising anew (the fix was in the old frame)'
        self.get_logger().warning(why)
        self.pub_result.publish(String(data=RelocalizationResult(
            RelocState.NOT_RELOCALISED, why, method=self.config.method).to_message(
                self._newest_ns).to_json()))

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
        self._newest_ns = max(self._newest_ns, stamp)
        T_teach = self.stage.locate(T, stamp)
        if T_teach is not None:
            self.pub_pose.publish(cv.pose_stamped(T_teach, stamp, self.config.teach_frame_id))
            self._publish_fix(T_teach, stamp)
            return
        T_hyp = self.stage.locate_hypothesis(T, stamp)
        if T_hyp is not None:
            self.pub_hypothesis.publish(cv.pose_stamped(T_hyp, stamp,
                                                        self.config.teach_frame_id))


def main(args: list[str] | None = None) -> None:
    run_node(RelocalizerNode, args)


if __name__ == '__main__':
    main()
