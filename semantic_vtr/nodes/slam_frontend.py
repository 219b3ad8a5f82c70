"""``slam_frontend``: monocular SLAM on camera images.

Subscribes ``camera/image_raw`` (any supported encoding) or ``camera/image_raw/compressed``,
``camera/camera_info`` (intrinsics; or the ``camera_*`` parameters) and optionally ``odom``
(metric scale; and over a long loss the dead-reckoned pose from which the map goes on).
Publishes ``slam/pose`` (PoseStamped of the camera optical frame in
``slam_map``, stamped with the image stamp), ``slam/tracked_points`` (PointCloud2 x y z u v id:
the map points matched in that image), ``slam/keyframes`` (nav_msgs/Path, transient-local),
``slam/status`` (diagnostic_msgs/DiagnosticArray: INITIALISING / TRACKING / LOST /
RELOCALISED, inliers, latency, metric scale, ``free_ahead_m``: how far the robot could drive
straight on before the points ahead that are not the floor,
``map_id``: +1 each time a new map is started after a long loss, so that consumers drop what
they built in the old frame) and
``slam/scale`` (std_msgs/Float64, metres per map unit, once odometry gave one).

Bad input (an unsupported encoding, a frame out of order or a duplicated stamp, missing or
unusable camera_info) is dropped with a status message; a blank or blurred frame makes tracking
LOST and the map is kept for relocalisation. Poses are never NaN.
"""
from __future__ import annotations

import math
from typing import Any

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from std_msgs.msg import Float64

from semantic_vtr import conversions as cv
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.geometry import quat_from_matrix, yaw_from_quat
from semantic_vtr.core.slam import MonoSlam, SlamConfig, SlamFrame, SlamState, free_ahead_m
from semantic_vtr.errors import ConversionError
from semantic_vtr.nodes.common import declare, latched_qos, reliable_qos, run_node, sensor_qos

__all__ = ['SlamFrontendNode', 'main']


class SlamFrontendNode(Node):
    """Thin wrapper around :class:`~semantic_vtr.core.slam.MonoSlam`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('slam_frontend', **kwargs)
        self.compressed = declare(self, 'compressed', False,
                                  'Subscribe camera/image_raw/compressed instead of raw.')
        pitch = declare(self, 'camera_pitch_deg', 0.0,
                        'Camera pitch, positive looking down [deg] (level camera: 0).',
                        float_range=(-89.0, 89.0))
        self.map_frame = declare(self, 'map_frame_id', 'slam_map', 'Frame of the outputs.')
        px = (0.0, 1e5)
        self.fallback = [
            declare(self, 'fx', 0.0, 'Focal length x without camera_info [px].', float_range=px),
            declare(self, 'fy', 0.0, 'Focal length y without camera_info [px].', float_range=px),
            declare(self, 'cx', 0.0, 'Principal point x without camera_info [px].',
                    float_range=px),
            declare(self, 'cy', 0.0, 'Principal point y without camera_info [px].',
                    float_range=px)]
        self.fallback_size = [
            declare(self, 'width', 0, 'Image width without camera_info [px].',
                    int_range=(0, 100000)),
            declare(self, 'height', 0, 'Image height without camera_info [px].',
                    int_range=(0, 100000))]
        self.max_features = declare(self, 'max_features', 500, 'Tracked features.',
                                    int_range=(50, 5000))
        forward = declare(self, 'camera_forward_m', 0.10,
                          'Optical centre ahead of the odometry frame (base_link) [m].',
                          float_range=(-5.0, 5.0))
        self.camera_height_m = declare(
            self, 'camera_height_m', 0.0, 'Optical centre above the floor [m]; > 0: what stands '
            '0.15 m above the floor limits free_ahead_m on slam/status (0: what is within 0.15 m '
            'below the camera).', float_range=(0.0, 5.0))
        bridge = declare(self, 'odometry_bridge_after_frames', 20,
                         'Lost this many frames with odometry: continue the map from the '
                         'dead-reckoned pose instead of starting a new one (0: never).',
                         int_range=(0, 100000))
        self.cfg = SlamConfig(camera_pitch_rad=math.radians(pitch),
                              max_features=self.max_features, camera_forward_m=forward,
                              odometry_bridge_after_frames=bridge)
        self.slam: MonoSlam | None = None
        self.camera: PinholeCamera | None = None
        self.last_stamp = -1
        self.odom: tuple[float, float, float] | None = None  # base x, y, yaw
        self.dropped = 0
        self.frames = 0
        self.last: SlamFrame | None = None
        if self.fallback[0] > 0 and self.fallback_size[0] > 0:
            self._set_camera(PinholeCamera(self.fallback_size[0], self.fallback_size[1],
                                           *self.fallback))
        self.pub_pose = self.create_publisher(PoseStamped, 'slam/pose', reliable_qos())
        self.pub_points = self.create_publisher(PointCloud2, 'slam/tracked_points',
                                                reliable_qos())
        self.pub_kf = self.create_publisher(Path, 'slam/keyframes', latched_qos())
        self.pub_status = self.create_publisher(DiagnosticArray, 'slam/status', reliable_qos())
        self.pub_scale = self.create_publisher(Float64, 'slam/scale', latched_qos())
        group = MutuallyExclusiveCallbackGroup()
        if self.compressed:
            self.create_subscription(CompressedImage, 'camera/image_raw/compressed',
                                     self._on_image, sensor_qos(10), callback_group=group)
        else:
            self.create_subscription(Image, 'camera/image_raw', self._on_image, sensor_qos(10),
                                     callback_group=group)
        self.create_subscription(CameraInfo, 'camera/camera_info', self._on_info, sensor_qos(),
                                 callback_group=group)
        self.create_subscription(Odometry, 'odom', self._on_odom, reliable_qos(50),
                                 callback_group=group)

    # ------------------------------------------------------------------ inputs
    def _set_camera(self, camera: PinholeCamera) -> None:
        if self.camera is not None and (camera.width, camera.height, camera.fx) == (
                self.camera.width, self.camera.height, self.camera.fx):
            return
        self.camera = camera
        self.slam = MonoSlam(camera, self.cfg)
        self.get_logger().info(f'camera {camera.width}x{camera.height} fx {camera.fx:.1f}')

    def _on_info(self, msg: CameraInfo) -> None:
        try:
            self._set_camera(cv.camera_info_to_camera(msg))
        except ConversionError as err:
            self._status(DiagnosticStatus.ERROR, 'CAMERA_INFO', f'unusable camera_info: {err}')

    def _on_odom(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        odom = (p.x, p.y, yaw_from_quat([q.x, q.y, q.z, q.w]))
        if all(math.isfinite(v) for v in odom):
            self.odom = odom

    def _on_image(self, msg: Image | CompressedImage) -> None:
        stamp = cv.stamp_to_ns(msg.header.stamp)
        if self.slam is None or self.camera is None:
            self.dropped += 1
            self._status(DiagnosticStatus.WARN, 'NO_CAMERA_INFO',
                         'no camera_info yet (and no fx/fy/cx/cy parameters): image dropped')
            return
        if stamp <= self.last_stamp:
            self.dropped += 1
            self._status(DiagnosticStatus.WARN, self.slam.state.value,
                         f'image out of order or duplicated (stamp {stamp} <= '
                         f'{self.last_stamp}): dropped')
            return
        try:
            bgr = cv.any_image_to_bgr(msg)
        except ConversionError as err:
            self.dropped += 1
            self._status(DiagnosticStatus.ERROR, self.slam.state.value, f'image dropped: {err}')
            return
        if bgr.shape[1] != self.camera.width or bgr.shape[0] != self.camera.height:
            self.dropped += 1
            self._status(DiagnosticStatus.ERROR, self.slam.state.value,
                         f'image {bgr.shape[1]}x{bgr.shape[0]} does not match camera_info '
                         f'{self.camera.width}x{self.camera.height}: dropped')
            return
        self.last_stamp = stamp
        out = self.slam.process(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), stamp, self.odom)
        self.frames += 1
        self.last = out
        self._publish(out, msg.header.frame_id)

    # ------------------------------------------------------------------ outputs
    def _publish(self, out: SlamFrame, camera_frame: str) -> None:
        assert self.slam is not None
        if out.T_map_cam is not None and np.isfinite(out.T_map_cam).all():
            self.pub_pose.publish(cv.pose_stamped(out.T_map_cam, out.stamp_ns, self.map_frame))
            self.pub_points.publish(cv.tracked_points_to_cloud(
                out.points_xyz, out.points_uv, out.point_ids, out.stamp_ns, self.map_frame))
        if out.keyframe:
            kfs = self.slam.keyframe_poses_map
            self.pub_kf.publish(cv.keyframes_to_path(
                np.array([T[:3, 3] for _, T in kfs]),
                np.array([quat_from_matrix(T[:3, :3]) for _, T in kfs]),
                [t for t, _ in kfs], self.map_frame, out.stamp_ns))
            if self.slam.metric_scale:
                self.pub_scale.publish(Float64(data=float(self.slam.metric_scale)))
        level = DiagnosticStatus.OK if out.state in (SlamState.TRACKING, SlamState.RELOCALISED) \
            else DiagnosticStatus.WARN
        self._status(level, out.state.value, out.message, out)

    def _status(self, level: int, state: str, message: str, out: SlamFrame | None = None
                ) -> None:
        values = [KeyValue(key='state', value=state), KeyValue(key='dropped',
                                                               value=str(self.dropped))]
        if out is not None:
            values += [KeyValue(key='inliers', value=str(out.inliers)),
                       KeyValue(key='feature_balance', value=f'{out.feature_balance:.3f}'),
                       KeyValue(key='latency_ms', value=f'{out.latency_ms:.2f}'),
                       KeyValue(key='keyframe', value=str(out.keyframe).lower())]
        if self.slam is not None:
            values.append(KeyValue(key='map_id', value=str(self.slam.map_id)))
        if self.slam is not None and self.slam.metric_scale:
            values.append(KeyValue(key='metric_scale_m_per_unit',
                                   value=f'{self.slam.metric_scale:.6f}'))
            depth = None if out is None else free_ahead_m(out, self.slam.metric_scale,
                                                          self.camera_height_m)
            if depth is not None:  # the follower's search stays off walls and leaves them
                values.append(KeyValue(key='free_ahead_m', value=f'{depth:.3f}'))
        status = DiagnosticStatus(level=bytes([level]) if isinstance(level, int) else level,
                                  name='slam_frontend', message=f'{state}: {message}',
                                  hardware_id='camera', values=values)
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_status.publish(arr)
        if level != DiagnosticStatus.OK:
            self.get_logger().warning(f'{state}: {message}', throttle_duration_sec=2.0)


def main(args: list[str] | None = None) -> None:
    run_node(SlamFrontendNode, args)


if __name__ == '__main__':
    main()
