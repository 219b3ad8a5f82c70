"""The graph's outputs as the standard ROS messages that RViz, Foxglove, Nav2 and evo read:
``tf2_msgs/TFMessage`` for ``/tf`` and ``/tf_static``, ``PoseWithCovarianceStamped``, metric
``nav_msgs/Path``, per-class ``MarkerArray`` with labels, and ``vision_msgs`` detections
(Detection2DArray of the detector, Detection3DArray of the map's objects).

The JSON topics (``detections``, ``semantic_map``, ``vtr/relocalization``) stay: they carry
what these messages have no field for, and the nodes read them.
"""
from __future__ import annotations

import zlib

from geometry_msgs.msg import (Point, PoseStamped, PoseWithCovariance,
                               PoseWithCovarianceStamped, Quaternion, Transform,
                               TransformStamped, Vector3)
from nav_msgs.msg import Path
import numpy as np
from numpy.typing import NDArray
from std_msgs.msg import ColorRGBA
from tf2_msgs.msg import TFMessage
from vision_msgs.msg import (BoundingBox2D, BoundingBox3D, Detection2D, Detection2DArray,
                             Detection3D, Detection3DArray, ObjectHypothesis,
                             ObjectHypothesisWithPose)
from visualization_msgs.msg import Marker, MarkerArray

from semantic_vtr.conversions import make_header, matrix_to_pose
from semantic_vtr.core.frames import camera_in_base, planar_matrix
from semantic_vtr.core.geometry import matrix_from_quat, quat_from_matrix
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.schemas import DetectionArray

__all__ = ['transform_stamped', 'transform_matrix', 'tf_message', 'planar_tf',
           'camera_tf_static', 'pose_with_covariance', 'metric_path',
           'class_colour', 'object_markers', 'detections_2d', 'objects_3d']

# matplotlib's tab10 (colour-blind friendly, distinct on a dark or light background)
PALETTE = ((0.12, 0.47, 0.71), (1.00, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
           (0.58, 0.40, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.50, 0.50, 0.50),
           (0.74, 0.74, 0.13), (0.09, 0.75, 0.81))


def transform_stamped(T: NDArray[np.floating], stamp_ns: int, parent: str, child: str
                      ) -> TransformStamped:
    """A 4x4 ``parent -> child`` transform (the child's pose in the parent)."""
    T = np.asarray(T, dtype=np.float64)
    q = quat_from_matrix(T[:3, :3])
    return TransformStamped(
        header=make_header(stamp_ns, parent), child_frame_id=child,
        transform=Transform(translation=Vector3(x=float(T[0, 3]), y=float(T[1, 3]),
                                                z=float(T[2, 3])),
                            rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                w=float(q[3]))))


def transform_matrix(t: TransformStamped) -> NDArray[np.float64]:
    """The 4x4 matrix of a TransformStamped (the inverse of :func:`transform_stamped`)."""
    q, p = t.transform.rotation, t.transform.translation
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat([q.x, q.y, q.z, q.w])
    T[:3, 3] = (p.x, p.y, p.z)
    return T


def tf_message(*transforms: TransformStamped) -> TFMessage:
    return TFMessage(transforms=list(transforms))


def planar_tf(x: float, y: float, yaw: float, stamp_ns: int, parent: str, child: str
              ) -> TFMessage:
    """``parent -> child`` of a planar pose (``odom -> base_link`` of an odometry pose)."""
    return tf_message(transform_stamped(planar_matrix(x, y, yaw), stamp_ns, parent, child))


def camera_tf_static(mount: CameraMount, stamp_ns: int = 0, base_frame: str = 'base_link',
                     camera_frame: str = 'camera_optical_frame') -> TFMessage:
    """``base_link -> camera_optical_frame`` of a camera mount (for ``/tf_static``)."""
    return tf_message(transform_stamped(camera_in_base(mount), stamp_ns, base_frame,
                                        camera_frame))


def pose_with_covariance(T: NDArray[np.floating], covariance: list[float], stamp_ns: int,
                         frame_id: str) -> PoseWithCovarianceStamped:
    return PoseWithCovarianceStamped(
        header=make_header(stamp_ns, frame_id),
        pose=PoseWithCovariance(pose=matrix_to_pose(T),
                                covariance=[float(c) for c in covariance]))


def metric_path(poses: NDArray[np.floating], stamps_ns: list[int], frame_id: str) -> Path:
    """``nav_msgs/Path`` of 4x4 poses (what Nav2's ``FollowPath`` takes)."""
    msg = Path(header=make_header(int(stamps_ns[-1]) if stamps_ns else 0, frame_id))
    for T, t in zip(np.asarray(poses).reshape(-1, 4, 4), stamps_ns):
        msg.poses.append(PoseStamped(header=make_header(int(t), frame_id),
                                     pose=matrix_to_pose(T)))
    return msg


def class_colour(label: str, alpha: float = 0.9) -> ColorRGBA:
    """The same colour for a class in every view and every run (a hash of its label)."""
    r, g, b = PALETTE[zlib.crc32(label.encode()) % len(PALETTE)]
    return ColorRGBA(r=r, g=g, b=b, a=alpha)


def object_markers(ids: list[int], labels: list[str], positions: NDArray[np.floating],
                   stamp_ns: int, frame_id: str, ns: str, size: float = 0.25,
                   alpha: float = 0.9, clear: bool = True) -> MarkerArray:
    """A sphere in its class's colour and a text label (``label #id``) per object; ``clear``
    first deletes the namespace's old markers (a map that lost objects)."""
    arr = MarkerArray()
    header = make_header(stamp_ns, frame_id)
    if clear:
        arr.markers.append(Marker(header=header, ns=ns, action=Marker.DELETEALL))
    xyz = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    for oid, label, p in zip(ids, labels, xyz):
        colour = class_colour(label, alpha)
        sphere = Marker(header=header, ns=ns, id=2 * int(oid), type=Marker.SPHERE,
                        action=Marker.ADD, color=colour,
                        scale=Vector3(x=size, y=size, z=size))
        sphere.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        sphere.pose.orientation.w = 1.0
        text = Marker(header=header, ns=ns, id=2 * int(oid) + 1, type=Marker.TEXT_VIEW_FACING,
                      action=Marker.ADD, color=ColorRGBA(r=1.0, g=1.0, b=1.0, a=alpha),
                      scale=Vector3(z=0.6 * size), text=f'{label} #{oid}')
        text.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]) + 1.2 * size)
        text.pose.orientation.w = 1.0
        arr.markers.extend((sphere, text))
    return arr


def detections_2d(detections: DetectionArray) -> Detection2DArray:
    """The detector's output as ``vision_msgs/Detection2DArray`` (pixels; ``class_id`` is the
    label, ``id`` the index in the JSON ``detections`` of the same stamp)."""
    header = make_header(detections.stamp_ns, detections.frame_id)
    msg = Detection2DArray(header=header)
    for i, d in enumerate(detections.detections):
        box = BoundingBox2D(size_x=float(d.bbox.size_x), size_y=float(d.bbox.size_y))
        box.center.position.x, box.center.position.y = float(d.bbox.center_x), \
            float(d.bbox.center_y)
        msg.detections.append(Detection2D(
            header=header, bbox=box, id=str(i), results=[ObjectHypothesisWithPose(
                hypothesis=ObjectHypothesis(class_id=d.label, score=float(d.score)))]))
    return msg


def objects_3d(ids: list[int], labels: list[str], positions: NDArray[np.floating],
               stamp_ns: int, frame_id: str, size: float = 0.25,
               scores: list[float] | None = None) -> Detection3DArray:
    """Map objects as ``vision_msgs/Detection3DArray`` (``id``: the object's id in the map)."""
    header = make_header(stamp_ns, frame_id)
    msg = Detection3DArray(header=header)
    xyz = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    for k, (oid, label, p) in enumerate(zip(ids, labels, xyz)):
        box = BoundingBox3D(size=Vector3(x=size, y=size, z=size))
        box.center.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        box.center.orientation.w = 1.0
        hyp = ObjectHypothesisWithPose(hypothesis=ObjectHypothesis(
            class_id=label, score=1.0 if scores is None else float(scores[k])))
        hyp.pose.pose = box.center
        msg.detections.append(Detection3D(header=header, results=[hyp], bbox=box, id=str(oid)))
    return msg
