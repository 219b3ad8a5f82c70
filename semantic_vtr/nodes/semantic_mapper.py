"""``semantic_mapper``: detections + SLAM tracked points -> 3D object landmarks (a thin adapter
around :class:`~semantic_vtr.core.engine.MappingStage`).

Subscribes ``slam/map_id`` (a new one: the SLAM map was started anew, the objects are dropped),
``camera/camera_info``, ``slam/keyframes`` (the trajectory), ``slam/scale`` and then
``slam/pose``, ``slam/tracked_points`` and ``detections``, matched by image stamp in a bounded
buffer. Publishes ``semantic_map`` (JSON, transient-local), ``semantic_map/objects``
(vision_msgs/Detection3DArray of the same objects, ``id`` their map id, ``class_id`` the label)
and ``semantic_map/markers`` (visualization_msgs/MarkerArray: a sphere in its class colour and
a label per object, :func:`~semantic_vtr.standard_msgs.object_markers`), all in ``slam_map``,
SLAM units, every ``publish_hz``-th of a second of image stamps. In teach mode (``mode:
teach``) the teach map is written atomically to ``map_path`` on the ``~/save_map`` service
(std_srvs/Trigger) and on shutdown, and every ``checkpoint_s`` of image stamps while mapping
(``metadata.complete: false``: a killed run leaves the map up to its last checkpoint; the next
teach run says what it finds there).
"""
from __future__ import annotations

import os
from typing import Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, PointCloud2
from std_msgs.msg import Float64, String, UInt32
from std_srvs.srv import Trigger
from vision_msgs.msg import Detection3DArray
from visualization_msgs.msg import MarkerArray

from semantic_vtr import conversions as cv, standard_msgs as sm
from semantic_vtr.core.coverage import coverage_warning
from semantic_vtr.core.engine import MappingStage, MappingStageConfig
from semantic_vtr.core.mapper import StampSync
from semantic_vtr.core.schemas import SemanticMapMessage
from semantic_vtr.core.teach_map import Keyframe, TeachMap
from semantic_vtr.errors import ConversionError, MapFormatError, SchemaError
from semantic_vtr.nodes.common import (declare_config, GuardedCallbacks, latched_qos,
                                       reliable_qos, run_node, sensor_qos)

__all__ = ['SemanticMapperNode', 'main']


class SemanticMapperNode(GuardedCallbacks, Node):
    """Thin adapter around :class:`~semantic_vtr.core.engine.MappingStage`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('semantic_mapper', **kwargs)
        self.config: MappingStageConfig = declare_config(self, MappingStageConfig,
                                                         self._on_config)
        self.stage = MappingStage(self.config)
        self.sync = StampSync()
        self.dropped = 0
        group = MutuallyExclusiveCallbackGroup()
        self.pub_map = self.create_publisher(String, 'semantic_map', latched_qos())
        self.pub_markers = self.create_publisher(MarkerArray, 'semantic_map/markers',
                                                 latched_qos())
        self.pub_objects = self.create_publisher(Detection3DArray, 'semantic_map/objects',
                                                 latched_qos())
        # what a frame's update depends on first (one wait with all of them: this order)
        self.create_subscription(UInt32, 'slam/map_id', self._on_map_id, latched_qos(),
                                 callback_group=group)
        self.create_subscription(CameraInfo, 'camera/camera_info', self._on_info, sensor_qos(),
                                 callback_group=group)
        self.create_subscription(Path, 'slam/keyframes', self._on_keyframes, latched_qos(),
                                 callback_group=group)
        self.create_subscription(Float64, 'slam/scale', self._on_scale, latched_qos(),
                                 callback_group=group)
        self.create_subscription(PoseStamped, 'slam/pose', self._on_pose, reliable_qos(30),
                                 callback_group=group)
        self.create_subscription(PointCloud2, 'slam/tracked_points', self._on_points,
                                 reliable_qos(30), callback_group=group)
        self.create_subscription(String, 'detections', self._on_detections, reliable_qos(30),
                                 callback_group=group)
        self.create_service(Trigger, '~/save_map', self._on_save, callback_group=group)
        if self.config.mode == 'teach':
            self._report_existing()

    @property
    def core(self) -> Any:
        return self.stage.mapper

    def _on_config(self, config: MappingStageConfig) -> None:
        self.config = config
        self.stage.set_config(config)

    # ------------------------------------------------------------------ inputs
    def _on_info(self, msg: CameraInfo) -> None:
        if self.stage.camera is not None:
            return
        try:
            self.stage.set_camera(cv.camera_info_to_camera(msg))
        except ConversionError as err:
            self.get_logger().error(f'unusable camera_info: {err}', throttle_duration_sec=5.0)

    def _on_map_id(self, msg: UInt32) -> None:
        if self.stage.new_map(int(msg.data)):
            self.sync = StampSync()
            self.get_logger().warning(f'SLAM started map {msg.data}: the objects so far are '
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
        self._push('detections', dets.stamp_ns, dets)

    def _on_keyframes(self, msg: Path) -> None:
        kfs = []
        for p in msg.poses:
            q, t = p.pose.orientation, p.pose.position
            kfs.append(Keyframe(cv.stamp_to_ns(p.header.stamp), (t.x, t.y, t.z),
                                (q.x, q.y, q.z, q.w)))
        self.stage.set_keyframes(tuple(kfs))

    def _on_scale(self, msg: Float64) -> None:
        self.stage.set_metric_scale(float(msg.data))

    def _push(self, kind: str, stamp_ns: int, payload: object) -> None:
        matched = self.sync.push(kind, stamp_ns, payload)
        if matched is None:
            return
        stamp, parts = matched
        xyz, uv = parts['points']  # type: ignore[misc]
        live = self.stage.update(stamp, parts['pose'], xyz, uv,  # type: ignore[arg-type]
                                 parts['detections'])  # type: ignore[arg-type]
        if live is not None:
            self.publish(live)
        if self.stage.checkpoint_due(stamp):
            self._checkpoint()

    # ------------------------------------------------------------------ outputs
    def publish(self, live: SemanticMapMessage | None = None) -> None:
        """The live map (now, unless given) and its markers."""
        if live is None:
            live = self.stage.live_map(self.sync.newest)
        live.extras['expired'] = dict(self.sync.expired)
        self.pub_map.publish(cv.semantic_map_to_msg(live))
        scene = float(live.extras.get('scene_depth', 1.0))
        objects = live.objects
        ids, labels = [o.id for o in objects], [o.label for o in objects]
        xyz = np.array([o.position for o in objects]).reshape(-1, 3)
        self.pub_markers.publish(sm.object_markers(ids, labels, xyz, live.stamp_ns,
                                                   live.frame_id, 'objects', size=0.1 * scene))
        self.pub_objects.publish(sm.objects_3d(ids, labels, xyz, live.stamp_ns, live.frame_id,
                                               size=0.1 * scene))

    def teach_map(self, complete: bool = True) -> TeachMap:
        """The teach map so far (``complete``: False for a checkpoint of a run going on)."""
        return self.stage.teach_map({'sync_expired': dict(self.sync.expired),
                                     'complete': complete})

    def save(self, complete: bool = True) -> str:
        m = self.teach_map(complete)
        path = m.save(self.config.map_path)
        if complete:
            warning = coverage_warning(m)  # the relocaliser's defaults (relocalizer.yaml's)
            if warning:
                self.get_logger().warning(warning)
        return f'wrote {path}: {len(m.objects)} objects, {len(m.keyframes)} keyframes'

    def _checkpoint(self) -> None:
        try:
            self.get_logger().debug(self.save(complete=False))
        except MapFormatError as err:  # (a map of no keyframes yet, a full disk: the next)
            self.get_logger().warning(f'teach-map checkpoint not written: {err}',
                                      throttle_duration_sec=30.0)

    def _report_existing(self) -> None:
        """Teach mode: say what ``map_path`` holds before this run replaces it."""
        path = self.config.map_path
        if not os.path.exists(path):
            return
        try:
            old = TeachMap.load(path)
        except MapFormatError as err:
            self.get_logger().warning(f'{path} holds no readable teach map ({err}): replaced')
            return
        what = f'{len(old.objects)} objects, {len(old.keyframes)} keyframes'
        if old.metadata.get('complete') is False:
            self.get_logger().warning(
                f'{path} holds the checkpoint of a teach run that did not finish ({what}): '
                'this run replaces it at its first checkpoint; copy it away to keep it')
        else:
            self.get_logger().info(f'{path} holds a teach map ({what}): this run replaces it')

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
        if self.config.mode == 'teach' and self.stage.mapper is not None:
            try:
                self.get_logger().info(self.save())
            except MapFormatError as err:
                self.get_logger().error(f'could not save the teach map on shutdown: {err}')
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(SemanticMapperNode, args)


if __name__ == '__main__':
    main()
