"""ROS message <-> numpy / core dataclass conversions: the only place where the two meet.

Every function raises :class:`~semantic_vtr.errors.ConversionError` (or
:class:`~semantic_vtr.errors.SchemaError` for JSON payloads) with a message that says what is
wrong; nodes catch these, log them and drop the message.
"""
from __future__ import annotations

import math
from typing import Any

from builtin_interfaces.msg import Time
import cv2
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion
import numpy as np
from nav_msgs.msg import Path
from numpy.typing import NDArray
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2, PointField
from std_msgs.msg import Header, String

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.geometry import matrix_from_quat, quat_from_matrix, yaw_from_quat
from semantic_vtr.core.image_header import claimed_size, HEADER_BYTES, MAX_IMAGE_PIXELS
from semantic_vtr.core.schemas import DetectionArray, SemanticMapMessage
from semantic_vtr.errors import ConversionError

__all__ = [
    'IMAGE_ENCODINGS', 'stamp_to_ns', 'ns_to_stamp', 'make_header',
    'image_to_numpy', 'numpy_to_image', 'image_to_bgr', 'image_to_gray',
    'compressed_to_numpy', 'numpy_to_compressed', 'any_image_to_bgr',
    'camera_info_to_camera', 'camera_to_camera_info',
    'tracked_points_to_cloud', 'cloud_to_tracked_points',
    'detections_to_msg', 'msg_to_detections', 'semantic_map_to_msg', 'msg_to_semantic_map',
    'pose_to_matrix', 'planar_pose', 'matrix_to_pose', 'pose_stamped', 'keyframes_to_path',
    'points_to_pose_array', 'pose_array_to_points',
]

# encoding -> (numpy dtype, channels)
IMAGE_ENCODINGS: dict[str, tuple[np.dtype[Any], int]] = {
    'rgb8': (np.dtype(np.uint8), 3),
    'bgr8': (np.dtype(np.uint8), 3),
    'rgba8': (np.dtype(np.uint8), 4),
    'bgra8': (np.dtype(np.uint8), 4),
    'mono8': (np.dtype(np.uint8), 1),
    '8UC1': (np.dtype(np.uint8), 1),
    '8UC3': (np.dtype(np.uint8), 3),
    'mono16': (np.dtype(np.uint16), 1),
    '16UC1': (np.dtype(np.uint16), 1),
    '32FC1': (np.dtype(np.float32), 1),
}



# ------------------------------------------------------------------------------------ time
def stamp_to_ns(stamp: Time) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    """Integer nanoseconds -> ``builtin_interfaces/Time``."""
    if stamp_ns < 0:
        raise ConversionError(f'negative stamp {stamp_ns}')
    return Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))


def make_header(stamp_ns: int, frame_id: str) -> Header:
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


# ------------------------------------------------------------------------------------ images
def image_to_numpy(msg: Image) -> NDArray[Any]:
    """``sensor_msgs/Image`` -> array ``(H, W)`` or ``(H, W, C)`` in the message's encoding.

    Honours ``step`` (row padding) and ``is_bigendian``; the result is a native-endian copy.
    """
    enc = msg.encoding
    if enc not in IMAGE_ENCODINGS:
        raise ConversionError(f'unsupported image encoding {enc!r} '
                              f'(supported: {", ".join(sorted(IMAGE_ENCODINGS))})')
    dtype, channels = IMAGE_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h <= 0 or w <= 0:
        raise ConversionError(f'empty image {w}x{h}')
    if h * w > MAX_IMAGE_PIXELS:
        raise ConversionError(f'image too large {w}x{h}')
    row_bytes = w * channels * dtype.itemsize
    if step < row_bytes:
        raise ConversionError(f'step {step} is smaller than a row of {w} px x {channels} ch x '
                              f'{dtype.itemsize} B = {row_bytes} B')
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size < step * (h - 1) + row_bytes:
        raise ConversionError(f'image data has {buf.size} B, expected {step * h} B '
                              f'({h} rows of step {step})')
    if step % dtype.itemsize:
        raise ConversionError(f'step {step} is not a multiple of the pixel size {dtype.itemsize}')
    rows = np.lib.stride_tricks.as_strided(buf, shape=(h, row_bytes), strides=(step, 1))
    src_dtype = dtype.newbyteorder('>' if msg.is_bigendian else '<') if dtype.itemsize > 1 \
        else dtype
    arr = np.ascontiguousarray(rows).view(src_dtype).reshape(h, w, channels)
    arr = arr.astype(dtype, copy=False) if src_dtype != dtype else arr
    return arr[:, :, 0] if channels == 1 else arr


def numpy_to_image(array: NDArray[Any], encoding: str, stamp_ns: int = 0,
                   frame_id: str = '') -> Image:
    """Array -> ``sensor_msgs/Image`` (tight rows, little-endian)."""
    if encoding not in IMAGE_ENCODINGS:
        raise ConversionError(f'unsupported image encoding {encoding!r}')
    dtype, channels = IMAGE_ENCODINGS[encoding]
    arr = np.asarray(array)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] != channels:
        raise ConversionError(f'{encoding} needs {channels} channel(s), got shape {array.shape}')
    if arr.dtype != dtype:
        raise ConversionError(f'{encoding} needs dtype {dtype}, got {arr.dtype}')
    arr = np.ascontiguousarray(arr.astype(dtype.newbyteorder('<'), copy=False))
    h, w = arr.shape[:2]
    msg = Image(header=make_header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
                is_bigendian=0, step=w * channels * dtype.itemsize)
    msg.data = arr.tobytes()
    return msg


def image_to_bgr(msg: Image) -> NDArray[np.uint8]:
    """Any supported colour or 8-bit mono Image -> ``(H, W, 3)`` BGR uint8."""
    arr = image_to_numpy(msg)
    enc = msg.encoding
    if enc in ('bgr8', '8UC3'):
        return arr
    if enc == 'rgb8':
        return cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    if enc == 'rgba8':
        return cv2.cvtColor(arr, cv2.COLOR_RGBA2BGR)
    if enc == 'bgra8':
        return cv2.cvtColor(arr, cv2.COLOR_BGRA2BGR)
    if enc in ('mono8', '8UC1'):
        return cv2.cvtColor(arr, cv2.COLOR_GRAY2BGR)
    if enc in ('mono16', '16UC1'):
        return cv2.cvtColor((arr >> 8).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    raise ConversionError(f'cannot convert encoding {enc!r} to a colour image')


def image_to_gray(msg: Image) -> NDArray[np.uint8]:
    """Any supported 8/16-bit Image -> ``(H, W)`` uint8 gray."""
    arr = image_to_numpy(msg)
    if arr.ndim == 2:
        if arr.dtype == np.uint8:
            return arr
        if arr.dtype == np.uint16:
            return (arr >> 8).astype(np.uint8)
        raise ConversionError(f'cannot convert {msg.encoding!r} to gray')
    return cv2.cvtColor(image_to_bgr(msg), cv2.COLOR_BGR2GRAY)


def compressed_to_numpy(msg: CompressedImage) -> NDArray[Any]:
    """``sensor_msgs/CompressedImage`` (jpeg/png) -> BGR ``(H, W, 3)``, gray or 16-bit array."""
    fmt = (msg.format or '').lower()
    if fmt and not any(k in fmt for k in ('jpeg', 'jpg', 'png')):
        raise ConversionError(f'unsupported compressed format {msg.format!r} (jpeg or png)')
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size == 0:
        raise ConversionError('compressed image has no data')
    claimed = claimed_size(bytes(msg.data[:HEADER_BYTES]))
    if claimed is not None and claimed[0] * claimed[1] > MAX_IMAGE_PIXELS:
        raise ConversionError(f'compressed image claims {claimed[0]}x{claimed[1]} px: too large')
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ConversionError(f'cannot decode compressed image ({buf.size} B, format '
                              f'{msg.format!r})')
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img


def numpy_to_compressed(array: NDArray[Any], fmt: str = 'jpeg', stamp_ns: int = 0,
                        frame_id: str = '', jpeg_quality: int = 90) -> CompressedImage:
    """BGR / gray array -> ``sensor_msgs/CompressedImage`` (``fmt`` is ``jpeg`` or ``png``)."""
    fmt = fmt.lower()
    if fmt not in ('jpeg', 'jpg', 'png'):
        raise ConversionError(f'unsupported compressed format {fmt!r}')
    arr = np.asarray(array)
    ext = '.png' if fmt == 'png' else '.jpg'
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if ext == '.jpg' else []
    ok, enc = cv2.imencode(ext, arr, params)
    if not ok:
        raise ConversionError(f'cannot encode array of shape {arr.shape} as {fmt}')
    colour = 'bgr8' if arr.ndim == 3 else ('mono16' if arr.dtype == np.uint16 else 'mono8')
    msg = CompressedImage(header=make_header(stamp_ns, frame_id),
                          format=f'{colour}; {"png" if ext == ".png" else "jpeg"} compressed '
                                 f'{colour}')
    msg.data = enc.tobytes()
    return msg


def any_image_to_bgr(msg: Image | CompressedImage) -> NDArray[np.uint8]:
    """Image or CompressedImage -> BGR uint8."""
    if isinstance(msg, CompressedImage):
        img = compressed_to_numpy(msg)
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img
    return image_to_bgr(msg)


# ------------------------------------------------------------------------------------ camera
def camera_info_to_camera(msg: CameraInfo) -> PinholeCamera:
    """``sensor_msgs/CameraInfo`` -> :class:`PinholeCamera` (K, D, model, size)."""
    k = [float(v) for v in msg.k]
    if len(k) != 9:
        raise ConversionError(f'CameraInfo.k has {len(k)} values, expected 9')
    if not all(math.isfinite(v) for v in k):
        raise ConversionError('CameraInfo.k has non-finite values')
    if k[0] <= 0.0 or k[4] <= 0.0:
        raise ConversionError(f'CameraInfo has zero or negative focal length (fx={k[0]}, '
                              f'fy={k[4]}): the camera is not calibrated')
    return PinholeCamera(int(msg.width), int(msg.height), k[0], k[4], k[2], k[5],
                         msg.distortion_model or 'plumb_bob', tuple(float(d) for d in msg.d))


def camera_to_camera_info(camera: PinholeCamera, stamp_ns: int = 0,
                          frame_id: str = 'camera_optical_frame') -> CameraInfo:
    """:class:`PinholeCamera` -> ``sensor_msgs/CameraInfo`` (P = [K | 0], R = I)."""
    msg = CameraInfo(header=make_header(stamp_ns, frame_id), width=camera.width,
                     height=camera.height, distortion_model=camera.distortion_model or 'plumb_bob')
    msg.d = [float(d) for d in camera.distortion] or [0.0] * 5
    msg.k = [float(v) for v in camera.K.reshape(-1)]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [camera.fx, 0.0, camera.cx, 0.0, 0.0, camera.fy, camera.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


# ------------------------------------------------------------------------------------ clouds
# float64: the mapper gets the very values SLAM computed (as in the in-process pipeline)
_TRACKED_FIELDS = (('x', PointField.FLOAT64), ('y', PointField.FLOAT64),
                   ('z', PointField.FLOAT64), ('u', PointField.FLOAT64),
                   ('v', PointField.FLOAT64), ('id', PointField.UINT32))
_PF_DTYPES = {PointField.INT8: 'i1', PointField.UINT8: 'u1', PointField.INT16: 'i2',
              PointField.UINT16: 'u2', PointField.INT32: 'i4', PointField.UINT32: 'u4',
              PointField.FLOAT32: 'f4', PointField.FLOAT64: 'f8'}


def tracked_points_to_cloud(points_xyz: NDArray[np.floating], pixels_uv: NDArray[np.floating],
                            ids: NDArray[np.integer], stamp_ns: int = 0,
                            frame_id: str = 'slam_map') -> PointCloud2:
    """Tracked map points -> ``PointCloud2`` with float64 fields ``x y z u v`` and uint32 ``id``
    (unorganised)."""
    xyz = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    uv = np.asarray(pixels_uv, dtype=np.float64).reshape(-1, 2)
    pid = np.asarray(ids).reshape(-1)
    if not (len(xyz) == len(uv) == len(pid)):
        raise ConversionError(f'tracked points: {len(xyz)} xyz, {len(uv)} uv, {len(pid)} ids')
    if len(pid) and (pid.min() < 0 or pid.max() > np.iinfo(np.uint32).max):
        raise ConversionError('tracked point ids must fit in uint32')
    rec = np.empty(len(xyz), dtype=np.dtype([(n, '<f8') for n in 'xyzuv'] + [('id', '<u4')]))
    rec['x'], rec['y'], rec['z'] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rec['u'], rec['v'], rec['id'] = uv[:, 0], uv[:, 1], pid.astype(np.uint32)
    msg = PointCloud2(header=make_header(stamp_ns, frame_id), height=1, width=len(rec),
                      is_bigendian=False, point_step=44, row_step=44 * len(rec), is_dense=True)
    msg.fields = [PointField(name=n, offset=8 * i, datatype=t, count=1)
                  for i, (n, t) in enumerate(_TRACKED_FIELDS)]
    msg.data = rec.tobytes()
    return msg


def cloud_to_tracked_points(msg: PointCloud2) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                       NDArray[np.int64]]:
    """``PointCloud2`` with ``x y z u v id`` -> ``(xyz (N,3), uv (N,2), ids (N,))``.

    Honours field offsets, datatypes, ``point_step``, ``row_step`` and ``is_bigendian``; drops
    points with non-finite coordinates.
    """
    fields = {f.name: f for f in msg.fields}
    missing = [n for n, _ in _TRACKED_FIELDS if n not in fields]
    if missing:
        raise ConversionError(f'PointCloud2 lacks field(s) {missing} (needs x y z u v id)')
    order = '>' if msg.is_bigendian else '<'
    names, formats, offsets = [], [], []
    for name, _ in _TRACKED_FIELDS:
        f = fields[name]
        if f.datatype not in _PF_DTYPES:
            raise ConversionError(f'PointCloud2 field {name!r} has unknown datatype {f.datatype}')
        names.append(name)
        formats.append(order + _PF_DTYPES[f.datatype])
        offsets.append(int(f.offset))
    point_step, width, height = int(msg.point_step), int(msg.width), int(msg.height)
    try:
        dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                          'itemsize': point_step})
    except ValueError as err:
        raise ConversionError(f'PointCloud2 fields do not fit point_step {point_step}: '
                              f'{err}') from err
    row_step = int(msg.row_step)
    if row_step < width * point_step:
        raise ConversionError(f'PointCloud2 row_step {row_step} < width {width} x point_step '
                              f'{point_step}')
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size < row_step * height:
        raise ConversionError(f'PointCloud2 has {buf.size} B of data, expected '
                              f'{row_step * height}')
    rows = [np.frombuffer(buf[r * row_step: r * row_step + width * point_step].tobytes(),
                          dtype=dtype) for r in range(height)]
    rec = np.concatenate(rows) if rows else np.zeros(0, dtype=dtype)
    xyz = np.stack([rec['x'], rec['y'], rec['z']], axis=1).astype(np.float64)
    uv = np.stack([rec['u'], rec['v']], axis=1).astype(np.float64)
    ids = rec['id'].astype(np.int64)
    good = np.isfinite(xyz).all(axis=1) & np.isfinite(uv).all(axis=1)
    return xyz[good], uv[good], ids[good]


# ------------------------------------------------------------------------------------ JSON
def detections_to_msg(detections: DetectionArray) -> String:
    return String(data=detections.to_json())


def msg_to_detections(msg: String) -> DetectionArray:
    """``std_msgs/String`` -> validated :class:`DetectionArray` (raises SchemaError)."""
    return DetectionArray.from_json(msg.data)


def semantic_map_to_msg(semantic_map: SemanticMapMessage) -> String:
    return String(data=semantic_map.to_json())


def msg_to_semantic_map(msg: String) -> SemanticMapMessage:
    return SemanticMapMessage.from_json(msg.data)


# ------------------------------------------------------------------------------------ poses
def pose_to_matrix(pose: Pose) -> NDArray[np.float64]:
    """``geometry_msgs/Pose`` -> 4x4 homogeneous matrix (raises on NaN or a zero quaternion)."""
    p, q = pose.position, pose.orientation
    vals = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
    if not all(math.isfinite(v) for v in vals):
        raise ConversionError('pose has non-finite values')
    T = np.eye(4)
    try:
        T[:3, :3] = matrix_from_quat([q.x, q.y, q.z, q.w])
    except ValueError as err:
        raise ConversionError(str(err)) from err
    T[:3, 3] = [p.x, p.y, p.z]
    return T


def planar_pose(pose: Pose) -> tuple[float, float, float]:
    """A ground robot's ``(x, y, yaw)`` from a pose (an odometry message's ``pose.pose``, a
    ground-truth pose); not checked: a consumer drops non-finite values."""
    p, q = pose.position, pose.orientation
    return float(p.x), float(p.y), yaw_from_quat([q.x, q.y, q.z, q.w])


def matrix_to_pose(T: NDArray[np.floating]) -> Pose:
    T = np.asarray(T, dtype=np.float64)
    if not np.isfinite(T).all():
        raise ConversionError('transform has non-finite values')
    q = quat_from_matrix(T[:3, :3])
    return Pose(position=Point(x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
                orientation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                       w=float(q[3])))


def pose_stamped(T: NDArray[np.floating], stamp_ns: int, frame_id: str) -> PoseStamped:
    return PoseStamped(header=make_header(stamp_ns, frame_id), pose=matrix_to_pose(T))


def points_to_pose_array(points: NDArray[np.floating], frame_id: str, stamp_ns: int = 0
                         ) -> PoseArray:
    """Positions ``(N, 3)`` -> ``geometry_msgs/PoseArray`` (identity orientations)."""
    msg = PoseArray(header=make_header(stamp_ns, frame_id))
    for p in np.asarray(points, dtype=np.float64).reshape(-1, 3):
        msg.poses.append(Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                              orientation=Quaternion(w=1.0)))
    return msg


def pose_array_to_points(msg: PoseArray) -> NDArray[np.float64]:
    """``geometry_msgs/PoseArray`` -> the finite positions ``(N, 3)`` (others dropped)."""
    pts = np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses],
                   dtype=np.float64).reshape(-1, 3)
    return pts[np.isfinite(pts).all(axis=1)]


def keyframes_to_path(positions: NDArray[np.floating], orientations_xyzw: NDArray[np.floating],
                      stamps_ns: list[int], frame_id: str, stamp_ns: int = 0) -> Path:
    """Keyframe poses -> ``nav_msgs/Path``."""
    msg = Path(header=make_header(stamp_ns, frame_id))
    for p, q, t in zip(np.asarray(positions), np.asarray(orientations_xyzw), stamps_ns):
        ps = PoseStamped(header=make_header(int(t), frame_id))
        ps.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        ps.pose.orientation = Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                         w=float(q[3]))
        msg.poses.append(ps)
    return msg
