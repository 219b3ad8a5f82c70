"""``semantic_mapper``: detections + SLAM tracked points -> 3D object landmarks.

Subscribes ``slam/pose``, ``slam/tracked_points`` and ``detections`` (matched by image stamp in a
bounded buffer), ``slam/keyframes`` (the trajectory), ``slam/scale``, ``camera/camera_info`` and
``slam/status`` (a new ``map_id``: the SLAM map was started anew, the objects are dropped).
Publishes ``semantic_map`` (JSON, transient-local) and ``semantic_map/markers``
(visualization_msgs/MarkerArray: a sphere and a label per object) after every update (at most
``publish_hz``). In teach mode (``mode: teach``) the teach map is written atomically to
``map_path`` on the ``~/save_map`` service (std_srvs/Trigger) and on shutdown.
"""
from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, PointCloud2
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from semantic_vtr import conversions as cv
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.mapper import MapperConfig, SemanticMapper, StampSync
from semantic_vtr.core.schemas import SemanticMapMessage
from semantic_vtr.core.teach_map import Keyframe, TeachMap
from semantic_vtr.errors import ConfigError, ConversionError, MapFormatError, SchemaError
from semantic_vtr.nodes.common import declare, latched_qos, reliable_qos, run_node, sensor_qos

__all__ = ['SemanticMapperNode', 'main']


class SemanticMapperNode(Node):
    """Thin wrapper around :class:`~semantic_vtr.core.mapper.SemanticMapper`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('semantic_mapper', **kwargs)
        self.mode = declare(self, 'mode', 'repeat', "'teach' (write the teach map) or 'repeat'.")
        self.map_path = declare(self, 'map_path', 'teach_map.json',
                                'Teach-map file written in teach mode.')
        lifting = declare(self, 'lifting', 'robust', "'robust' (default) or 'paper'.")
        unique = declare(self, 'unique_labels_only', False,
                         "Keep one object per label nearby (the paper's policy).")
        promote = declare(self, 'promote_after', 3, 'Sightings before an object is mapped.',
                          int_range=(1, 100))
        self.publish_period_s = 1.0 / declare(self, 'publish_hz', 2.0,
                                              'Maximum rate of semantic_map [Hz].',
                                              float_range=(0.1, 100.0))
        self.frame_id = declare(self, 'map_frame_id', 'slam_map', 'Frame of the map.')
        self.camera_height_m = declare(
            self, 'camera_height_m', 0.0, 'Optical centre above the floor [m]; > 0: the live '
            "map's metric scale from the floor plane until slam/scale arrives.",
            float_range=(0.0, 5.0))
        if self.mode not in ('teach', 'repeat'):
            raise ConfigError(f"parameter mode must be 'teach' or 'repeat', got {self.mode!r}")
        if lifting not in ('robust', 'paper'):
            raise ConfigError(f"parameter lifting must be 'robust' or 'paper', got {lifting!r}")
        self.cfg = MapperConfig(lifting=lifting, fusion=lifting, unique_labels_only=unique,
                                promote_after=promote)
        self.core: SemanticMapper | None = None
        self.camera: PinholeCamera | None = None
        self.sync = StampSync()
        self.keyframes: tuple[Keyframe, ...] = ()
        self.metric_scale: float | None = None
        self.detector_model = ''
        self.detector_classes: set[str] = set()
        self._last_publish = 0.0
        self.dropped = 0
        self.slam_map_id = 0
        group = MutuallyExclusiveCallbackGroup()
        self.pub_map = self.create_publisher(String, 'semantic_map', latched_qos())
        self.pub_markers = self.create_publisher(MarkerArray, 'semantic_map/markers',
                                                 latched_qos())
        self.create_subscription(PoseStamped, 'slam/pose', self._on_pose, reliable_qos(30),
                                 callback_group=group)
        self.create_subscription(PointCloud2, 'slam/tracked_points', self._on_points,
                                 reliable_qos(30), callback_group=group)
        self.create_subscription(String, 'detections', self._on_detections, reliable_qos(30),
                                 callback_group=group)
        self.create_subscription(Path, 'slam/keyframes', self._on_keyframes, latched_qos(),
                                 callback_group=group)
        self.create_subscription(Float64, 'slam/scale', self._on_scale, latched_qos(),
                                 callback_group=group)
        self.create_subscription(CameraInfo, 'camera/camera_info', self._on_info, sensor_qos(),
                                 callback_group=group)
        self.create_subscription(DiagnosticArray, 'slam/status', self._on_slam_status,
                                 reliable_qos(30), callback_group=group)
        self.create_service(Trigger, '~/save_map', self._on_save, callback_group=group)

    # ------------------------------------------------------------------ inputs
    def _on_info(self, msg: CameraInfo) -> None:
        if self.camera is not None:
            return
        try:
            self.camera = cv.camera_info_to_camera(msg)
        except ConversionError as err:
            self.get_logger().error(f'unusable camera_info: {err}', throttle_duration_sec=5.0)
            return
        self.core = SemanticMapper(self.camera, self.cfg)

    def _on_slam_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            value = next((kv.value for kv in status.values if kv.key == 'map_id'), None)
            if value is None or not value.isdigit() or int(value) == self.slam_map_id:
                continue
            self.slam_map_id = int(value)
            self.sync = StampSync()
            self.metric_scale = None
            if self.core is not None:
                self.core.reset()
            self.get_logger().warning(f'SLAM started map {value}: the objects so far are '
                                      'dropped (they are in the old map frame)')

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            T = cv.pose_to_matrix(msg.pose)
        except ConversionError as err:
            self.dropped += 1
            self.get_logger().error(f'dropped a pose: {err}', throttle_duration_sec=2.0)
            return
        self._push('pose', cv.stamp_to_ns(msg.header.stamp), T)

    def _on_points(self, msg: PointCloud2) -> None:
        try:
            xyz, uv, _ = cv.cloud_to_tracked_points(msg)
        except ConversionError as err:
            self.dropped += 1
            self.get_logger().error(f'dropped tracked points: {err}', throttle_duration_sec=2.0)
            return
        self._push('points', cv.stamp_to_ns(msg.header.stamp), (xyz, uv))

    def _on_detections(self, msg: String) -> None:
        try:
            dets = cv.msg_to_detections(msg)
        except SchemaError as err:
            self.dropped += 1
            self.get_logger().error(f'dropped detections: {err}', throttle_duration_sec=2.0)
            return
        self.detector_model = dets.model
        self.detector_classes |= {d.label for d in dets.detections}
        self._push('detections', dets.stamp_ns, dets)

    def _on_keyframes(self, msg: Path) -> None:
        kfs = []
        for p in msg.poses:
            q, t = p.pose.orientation, p.pose.position
            kfs.append(Keyframe(cv.stamp_to_ns(p.header.stamp), (t.x, t.y, t.z),
                                (q.x, q.y, q.z, q.w)))
        self.keyframes = tuple(kfs)

    def _on_scale(self, msg: Float64) -> None:
        if np.isfinite(msg.data) and msg.data > 0:
            self.metric_scale = float(msg.data)

    def _push(self, kind: str, stamp_ns: int, payload: object) -> None:
        matched = self.sync.push(kind, stamp_ns, payload)
        if matched is None or self.core is None:
            return
        stamp, parts = matched
        xyz, uv = parts['points']  # type: ignore[misc]
        self.core.update(parts['pose'], xyz, uv, parts['detections'])  # type: ignore[arg-type]
        now = time.monotonic()
        if now - self._last_publish >= self.publish_period_s:
            self._last_publish = now
            self.publish(stamp)

    # ------------------------------------------------------------------ outputs
    def publish(self, stamp_ns: int) -> None:
        assert self.core is not None
        objs = self.core.objects()
        scale, source = self.core.live_scale(self.metric_scale, self.camera_height_m)
        self.pub_map.publish(cv.semantic_map_to_msg(SemanticMapMessage(
            stamp_ns, self.frame_id, objs, scale,
            extras={'scene_depth': self.core.scene_depth, 'stats': self.core.stats,
                    'expired': self.sync.expired, 'slam_map_id': self.slam_map_id,
                    'scale_source': source if scale else None})))
        arr = MarkerArray()
        arr.markers.append(Marker(action=Marker.DELETEALL))
        for o in objs:
            for kind, shift in ((Marker.SPHERE, 0.0), (Marker.TEXT_VIEW_FACING, 0.25)):
                m = Marker(header=cv.make_header(stamp_ns, self.frame_id), ns='objects',
                           id=2 * o.id + int(kind == Marker.TEXT_VIEW_FACING), type=kind,
                           action=Marker.ADD)
                m.pose.position.x, m.pose.position.y = o.position[0], o.position[1]
                m.pose.position.z = o.position[2] + shift * self.core.scene_depth
                m.pose.orientation.w = 1.0
                s = 0.1 * self.core.scene_depth
                m.scale.x = m.scale.y = m.scale.z = s
                m.color.r, m.color.g, m.color.b, m.color.a = 0.1, 0.7, 0.2, 0.9
                if kind == Marker.TEXT_VIEW_FACING:
                    m.text = f'{o.label} #{o.id}'
                arr.markers.append(m)
        self.pub_markers.publish(arr)

    def teach_map(self) -> TeachMap:
        objs = self.core.objects() if self.core is not None else ()
        return TeachMap(objects=objs, keyframes=self.keyframes, camera=self.camera,
                        detector_model=self.detector_model,
                        detector_classes=tuple(sorted(self.detector_classes)),
                        metric_scale=self.metric_scale,
                        metadata={'lifting': self.cfg.lifting,
                                  'stats': self.core.stats if self.core else {},
                                  'sync_expired': self.sync.expired})

    def save(self) -> str:
        path = self.teach_map().save(self.map_path)
        return f'wrote {path}: {len(self.teach_map().objects)} objects, ' \
               f'{len(self.keyframes)} keyframes'

    def _on_save(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        try:
            response.message = self.save()
            response.success = True
        except MapFormatError as err:
            response.success, response.message = False, str(err)
            self.get_logger().error(f'save_map failed, previous file kept: {err}')
        return response

    def destroy_node(self) -> None:
        if self.mode == 'teach' and self.core is not None:
            try:
                self.get_logger().info(self.save())
            except MapFormatError as err:
                self.get_logger().error(f'could not save the teach map on shutdown: {err}')
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(SemanticMapperNode, args)


if __name__ == '__main__':
    main()
