"""``slam_frontend``: monocular SLAM on camera images (a thin adapter around
:class:`~semantic_vtr.core.engine.SlamStage`).

Subscribes ``camera/camera_info`` (intrinsics; or the ``fx`` ... parameters), ``odom`` (the
wheel odometry, interpolated at each image's stamp: metric scale, and over a long loss the
dead-reckoned pose from which the map goes on) and ``camera/image_raw`` (any supported
encoding) or ``camera/image_raw/compressed``.
Per image it publishes ``slam/pose`` (PoseStamped of the camera optical frame in ``slam_map``,
stamped with the image stamp) and ``slam/tracked_points`` (PointCloud2 x y z u v id: the map
points matched in that image) while it has a pose; ``slam/tracking`` (std_msgs/Bool: TRACKING or
RELOCALISED); ``slam/free_ahead`` (sensor_msgs/Range in the camera frame: how far the robot could
drive straight on before SLAM's points that are not the floor, NaN when unknown);
``slam/feature_balance`` (std_msgs/Float64: (left - right) / all of the tracked features);
``slam/status`` (diagnostic_msgs/DiagnosticArray for people: the state, inliers, latency,
drops). Latched: ``slam/keyframes`` (nav_msgs/Path, on each new keyframe once it is adjusted: the
keyframe's bundle adjustment runs once the frame's pose is out, by default in a thread of its own
while the next frames are tracked -- ``keyframe_adjustment``), ``slam/scale``
(std_msgs/Float64, metres per map unit, when it changes) and ``slam/map_id`` (std_msgs/UInt32:
+1 each time a new map is started after a long loss, so that consumers drop what they built in
the old frame).

Bad input (an unsupported encoding, a frame out of order or a duplicated stamp, missing or
unusable camera_info, an image of another size than camera_info's) is dropped with a status
message; a blank or blurred frame makes tracking LOST and the map is kept for relocalisation.
"""
from __future__ import annotations

import math
from typing import Any

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2, Range
from std_msgs.msg import Bool, Float64, UInt32

from semantic_vtr import conversions as cv
from semantic_vtr.core.engine import SlamStage, SlamStageConfig, SlamStep
from semantic_vtr.errors import ConversionError
from semantic_vtr.nodes.common import (declare_config, GuardedCallbacks, latched_qos,
                                       odometry_callback, reliable_qos, run_node, sensor_qos,
                                       subscribe_image)

__all__ = ['SlamFrontendNode', 'main']

FREE_AHEAD_FOV_RAD = math.radians(30.0)  # the corridor free_ahead_m looks along (+-15 deg)
FREE_AHEAD_MAX_M = 20.0


class SlamFrontendNode(GuardedCallbacks, Node):
    """Thin adapter around :class:`~semantic_vtr.core.engine.SlamStage`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('slam_frontend', **kwargs)
        self.config: SlamStageConfig = declare_config(self, SlamStageConfig)
        self.stage = SlamStage(self.config)
        if self.stage.camera is not None:
            self._log_camera()
        self.last: SlamStep | None = None
        self._scale_sent: float | None = None
        self.pub_pose = self.create_publisher(PoseStamped, 'slam/pose', reliable_qos())
        self.pub_points = self.create_publisher(PointCloud2, 'slam/tracked_points',
                                                reliable_qos())
        self.pub_tracking = self.create_publisher(Bool, 'slam/tracking', reliable_qos())
        self.pub_free = self.create_publisher(Range, 'slam/free_ahead', reliable_qos())
        self.pub_balance = self.create_publisher(Float64, 'slam/feature_balance',
                                                 reliable_qos())
        self.pub_kf = self.create_publisher(Path, 'slam/keyframes', latched_qos())
        self.pub_scale = self.create_publisher(Float64, 'slam/scale', latched_qos())
        self.pub_map_id = self.create_publisher(UInt32, 'slam/map_id', latched_qos())
        self.pub_status = self.create_publisher(DiagnosticArray, 'slam/status', reliable_qos())
        self.pub_map_id.publish(UInt32(data=0))
        # the camera and the odometry before the image (one wait with all three: this order)
        group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(CameraInfo, 'camera/camera_info', self._on_info, sensor_qos(),
                                 callback_group=group)
        self.create_subscription(Odometry, 'odom', odometry_callback(self, self.stage.on_odometry),
                                 reliable_qos(50), callback_group=group)
        image_qos = sensor_qos(self.config.image_queue_depth)
        subscribe_image(self, self.config.image_transport, self._on_image, image_qos, group)

    @property
    def frames(self) -> int:
        return self.stage.frames

    @property
    def dropped(self) -> int:
        return self.stage.dropped

    def _log_camera(self) -> None:
        c = self.stage.camera
        assert c is not None
        self.get_logger().info(f'camera {c.width}x{c.height} fx {c.fx:.1f}')

    # ------------------------------------------------------------------ inputs
    def _on_info(self, msg: CameraInfo) -> None:
        try:
            if self.stage.set_camera(cv.camera_info_to_camera(msg)):
                self._log_camera()
        except ConversionError as err:
            self._status(DiagnosticStatus.ERROR, 'CAMERA_INFO', f'unusable camera_info: {err}',
                         msg.header.stamp)

    def _on_image(self, msg: Image | CompressedImage) -> None:
        stamp = cv.stamp_to_ns(msg.header.stamp)
        state = self.stage.state.value
        try:
            bgr = cv.any_image_to_bgr(msg)
        except ConversionError as err:
            self.stage.dropped += 1
            self._status(DiagnosticStatus.ERROR, state, f'image dropped: {err}',
                         msg.header.stamp)
            return
        why = self.stage.refuse(stamp, bgr.shape[1], bgr.shape[0])
        if why is not None:
            self._status(DiagnosticStatus.WARN, state, f'image dropped: {why}',
                         msg.header.stamp)
            return
        step = self.stage.process(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), stamp)
        self.last = step
        self._publish(step, msg.header.frame_id)
        keyframes = self.stage.finish()  # a keyframe's bundle adjustment, after the pose
        if keyframes is not None:
            self.pub_kf.publish(cv.keyframes_to_path(
                [k.position for k in keyframes], [k.orientation_xyzw for k in keyframes],
                [k.stamp_ns for k in keyframes], self.config.map_frame_id, stamp))

    # ------------------------------------------------------------------ outputs
    def _publish(self, step: SlamStep, camera_frame: str) -> None:
        out, frame_id = step.frame, self.config.map_frame_id
        if step.new_map:
            self.pub_map_id.publish(UInt32(data=step.map_id))
            self._scale_sent = None
        if step.metric_scale and step.metric_scale != self._scale_sent:
            self._scale_sent = step.metric_scale
            self.pub_scale.publish(Float64(data=float(step.metric_scale)))
        if out.T_map_cam is not None:
            self.pub_pose.publish(cv.pose_stamped(out.T_map_cam, out.stamp_ns, frame_id))
            self.pub_points.publish(cv.tracked_points_to_cloud(
                out.points_xyz, out.points_uv, out.point_ids, out.stamp_ns, frame_id))
        self.pub_tracking.publish(Bool(data=step.tracking))
        self.pub_free.publish(Range(
            header=cv.make_header(out.stamp_ns, camera_frame), radiation_type=Range.INFRARED,
            field_of_view=FREE_AHEAD_FOV_RAD, min_range=0.0, max_range=FREE_AHEAD_MAX_M,
            range=math.nan if step.free_ahead_m is None else step.free_ahead_m))
        self.pub_balance.publish(Float64(data=float(step.feature_balance)))
        level = DiagnosticStatus.OK if step.tracking else DiagnosticStatus.WARN
        self._status(level, out.state.value, out.message, cv.ns_to_stamp(out.stamp_ns), step)

    def _status(self, level: bytes | int, state: str, message: str, stamp: Any,
                step: SlamStep | None = None) -> None:
        """``slam/status``: for people (the graph's data travels on the typed topics)."""
        st = self.stage
        values = [KeyValue(key='state', value=state),
                  KeyValue(key='frames', value=str(st.frames)),
                  KeyValue(key='dropped', value=str(st.dropped))]
        if step is not None:
            out = step.frame
            values += [KeyValue(key='inliers', value=str(out.inliers)),
                       KeyValue(key='latency_ms', value=f'{out.latency_ms:.2f}'),
                       KeyValue(key='keyframe', value=str(out.keyframe).lower()),
                       KeyValue(key='map_id', value=str(step.map_id)),
                       KeyValue(key='feature_balance', value=f'{step.feature_balance:.3f}')]
            if step.free_ahead_m is not None:
                values.append(KeyValue(key='free_ahead_m', value=f'{step.free_ahead_m:.3f}'))
            if step.metric_scale:
                values.append(KeyValue(key='metric_scale_m_per_unit',
                                       value=f'{step.metric_scale:.6f}'))
        lvl = bytes([level]) if isinstance(level, int) else level
        status = DiagnosticStatus(level=lvl, name='slam_frontend', message=f'{state}: {message}',
                                  hardware_id='camera', values=values)
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = stamp
        self.pub_status.publish(arr)
        if lvl != DiagnosticStatus.OK:
            self.get_logger().warning(f'{state}: {message}', throttle_duration_sec=2.0)


def main(args: list[str] | None = None) -> None:
    run_node(SlamFrontendNode, args)


if __name__ == '__main__':
    main()
