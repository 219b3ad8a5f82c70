"""Malformed messages of every type the nodes subscribe, generated (none committed): what a
buggy driver, a wrong remap, a hand-typed ``ros2 topic pub`` or an attacker can put on a topic.

:func:`malformed` gives ``(name, message)`` pairs for a message class; every one of them must be
dropped (or taken as the fail-safe value it stands for) without the node failing.
"""
from __future__ import annotations

from collections.abc import Callable, Iterator
import json
import math
from typing import Any

from builtin_interfaces.msg import Time
import cv2
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2, PointField, Range
from std_msgs.msg import Bool, Float64, String, UInt8, UInt32

__all__ = ['malformed', 'NUMBERS', 'json_documents']

INF, NAN = math.inf, math.nan
# the float values that break arithmetic, orderings and allocations
NUMBERS = (NAN, INF, -INF, 1e308, -1e308, 0.0, -1.0, 5e-324)


def _stamp(sec: int = 1, nanosec: int = 0) -> Time:
    return Time(sec=sec, nanosec=nanosec)


STAMPS = (_stamp(0, 0), _stamp(2 ** 31 - 1, 999_999_999), _stamp(-2 ** 31, 0), _stamp(1, 5))


def _pose(x: float = 0.0, q: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = x, x, x
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    return p


QUATERNIONS = ((0.0, 0.0, 0.0, 0.0), (NAN, 0.0, 0.0, 1.0), (1e308, 1e308, 0.0, 0.0),
               (0.0, 0.0, 3.0, 4.0), (INF, 0.0, 0.0, 1.0))


def _poses() -> Iterator[tuple[str, Pose]]:
    for v in NUMBERS:
        yield f'position {v}', _pose(v)
    for q in QUATERNIONS:
        yield f'quaternion {q}', _pose(0.0, q)


# -------------------------------------------------------------------------------- JSON
def _nested(depth: int) -> str:
    return '[' * depth + ']' * depth


def json_documents(schema: str, huge: bool = False) -> Iterator[tuple[str, str]]:
    """Text that is not a valid ``schema`` document: broken JSON, hostile JSON, and valid JSON
    with each field of the right name but the wrong kind (``huge``: also a 17 MiB one)."""
    yield 'empty', ''
    yield 'not JSON', '{"schema": '
    yield 'binary', '\x00\x01\x02\xff'
    yield 'a list', '[]'
    yield 'a number', '5'
    yield 'null', 'null'
    yield 'deeply nested list', _nested(100_000)
    yield 'deeply nested object', '{"a":' * 50_000 + '1' + '}' * 50_000
    yield '5000-digit integer', '{"schema": ' + '9' * 5000 + '}'
    yield 'NaN literal', '{"schema": NaN}'
    yield 'lone surrogate', '{"schema": "\\ud800"}'
    yield 'no schema', '{}'
    yield 'other schema', json.dumps({'schema': 'x/y', 'version': 1})
    yield 'future version', json.dumps({'schema': schema, 'version': 99})
    if huge:
        yield 'huge', '{"schema": "' + 'x' * (17 * 1024 * 1024) + '"}'
    head = {'sec': 1, 'nanosec': 0}
    base: dict[str, Any] = {'schema': schema, 'version': 1,
                            'header': {'stamp': head, 'frame_id': 'slam_map'}}
    odd = (None, True, -1, 10 ** 4000, 1e400, 'x', '\ud800', [], [5], [[1]], {}, {'a': 1},
           [None] * 3)
    for key in ('header', 'objects', 'detections', 'image', 'state', 'scale', 'yaw_rad',
                'translation', 'matches', 'metric_scale', 'keyframe_spacing', 'extras',
                'inliers', 'confidence', 'reason'):
        for v in odd:
            doc = dict(base, **{key: v})
            yield f'{key}={_short(v)}', _dumps(doc)
    for v in odd:
        doc = dict(base, header={'stamp': {'sec': v, 'nanosec': 0}, 'frame_id': 'm'})
        yield f'header.stamp.sec={_short(v)}', _dumps(doc)
    for key in ('slam_map_id', 'scale_source', 'scene_depth'):
        for v in odd:
            yield f'extras.{key}={_short(v)}', _dumps(dict(base, objects=[], extras={key: v}))
    for v in odd:
        obj = {'id': v, 'label': v, 'class_id': v, 'position': v, 'observations': v,
               'spread': v}
        yield f'object of {_short(v)}', _dumps(dict(base, objects=[obj], extras={}))
        det = {'class_id': v, 'label': v, 'score': v, 'bbox': v, 'truncated': v}
        yield f'detection of {_short(v)}', _dumps(dict(base, image={'width': 640, 'height': 360},
                                                       detections=[det]))
    many = [{'id': i, 'label': 'chair', 'class_id': 56, 'position': [i, 0.0, 0.0]}
            for i in range(20_000)]
    yield '20000 objects', _dumps(dict(base, objects=many, extras={}))
    reloc = dict(base, state='RELOCALISED', scale=1.0, yaw_rad=0.0, translation=[0, 0, 0])
    for v in odd:
        yield f'RELOCALISED matches={_short(v)}', _dumps(dict(reloc, matches=v))
        yield f'RELOCALISED scale={_short(v)}', _dumps(dict(reloc, scale=v))


def _short(v: Any) -> str:
    text = repr(v) if not isinstance(v, int) or abs(v) < 10 ** 20 else f'<{len(str(v))} digits>'
    return text if len(text) < 30 else text[:27] + '...'


def _dumps(doc: Any) -> str:
    return json.dumps(doc, allow_nan=True, ensure_ascii=True)


# -------------------------------------------------------------------------------- images
def _image(w: int, h: int, encoding: str = 'bgr8', step: int | None = None,
           data: bytes | None = None) -> Image:
    msg = Image(width=w, height=h, encoding=encoding, is_bigendian=0)
    msg.step = (w * 3) if step is None else step
    msg.data = bytes(msg.step * h) if data is None else data
    msg.header.frame_id = 'camera'
    return msg


def _images() -> Iterator[tuple[str, Image]]:
    yield '10000x2 bgr8', _image(10000, 2)
    yield '2x10000 bgr8', _image(2, 10000)
    yield '1x1 bgr8', _image(1, 1)
    yield '0x0', _image(0, 0, data=b'')
    yield 'data too short', _image(640, 360, data=bytes(100))
    yield 'step too small', _image(640, 360, step=10, data=bytes(10 * 360))
    yield 'claims 100000x100000', _image(100_000, 100_000, step=300_000, data=bytes(300))
    yield 'unknown encoding', _image(64, 48, encoding='yuv422_weird')
    yield 'empty encoding', _image(64, 48, encoding='')
    yield 'mono16', _image(64, 48, encoding='mono16', step=128)
    msg = _image(64, 48, encoding='mono16', step=128)
    msg.is_bigendian = 1
    yield 'big-endian mono16', msg
    f = np.full((48, 64), np.nan, np.float32)
    yield '32FC1 of NaN', _image(64, 48, encoding='32FC1', step=256, data=f.tobytes())
    for stamp in STAMPS:
        msg = _image(64, 48)
        msg.header.stamp = stamp
        yield f'stamp {stamp.sec}.{stamp.nanosec}', msg


def _compressed() -> Iterator[tuple[str, CompressedImage]]:
    def make(data: bytes, fmt: str = 'jpeg') -> CompressedImage:
        m = CompressedImage(format=fmt)
        m.data = data
        return m
    ok, jpg = cv2.imencode('.jpg', np.zeros((48, 64, 3), np.uint8))
    ok, strip = cv2.imencode('.png', np.zeros((2, 4000, 3), np.uint8))
    yield 'empty', make(b'')
    yield 'garbage', make(bytes(range(256)) * 4)
    yield 'truncated jpeg', make(jpg.tobytes()[:50])
    yield 'tiff format', make(jpg.tobytes(), 'tiff')
    yield '2x4000 png strip', make(strip.tobytes(), 'png')
    png = bytearray(b'\x89PNG\r\n\x1a\n' + b'\x00\x00\x00\rIHDR')
    png += (200_000).to_bytes(4, 'big') + (200_000).to_bytes(4, 'big') + b'\x08\x02\x00\x00\x00'
    yield 'png claiming 200000x200000', make(bytes(png) + bytes(64), 'png')
    big = bytearray(jpg.tobytes())
    i = 2
    while big[i + 1] not in (0xC0, 0xC2):  # the start of frame: claim 60000x60000
        i += 2 + int.from_bytes(big[i + 2:i + 4], 'big')
    big[i + 5:i + 9] = (60000).to_bytes(2, 'big') + (60000).to_bytes(2, 'big')
    yield 'jpeg claiming 60000x60000', make(bytes(big))


def _camera_infos() -> Iterator[tuple[str, CameraInfo]]:
    def make(w: int, h: int, k: list[float], d: list[float] | None = None,
             model: str = 'plumb_bob') -> CameraInfo:
        m = CameraInfo(width=w, height=h, distortion_model=model)
        m.k = k
        m.d = d or []
        return m
    good = [264.5, 0.0, 319.5, 0.0, 264.5, 179.5, 0.0, 0.0, 1.0]
    yield 'zero size', make(0, 0, good)
    yield 'zero focal', make(640, 360, [0.0] * 9)
    for v in NUMBERS:
        yield f'focal {v}', make(640, 360, [v, 0.0, 319.5, 0.0, v, 179.5, 0.0, 0.0, 1.0])
        yield f'principal point {v}', make(640, 360, [264.5, 0.0, v, 0.0, 264.5, v, 0, 0, 1.0])
        yield f'distortion {v}', make(640, 360, good, [v] * 5)
    yield '100000x100000', make(100_000, 100_000, good)
    yield '300 distortion terms', make(640, 360, good, [0.1] * 300)
    yield 'unknown model', make(640, 360, good, [0.1] * 5, 'made_up')
    yield 'rational model, 3 terms', make(640, 360, good, [0.1] * 3, 'rational_polynomial')


# -------------------------------------------------------------------------------- the rest
def _odometry() -> Iterator[tuple[str, Odometry]]:
    for name, pose in _poses():
        m = Odometry()
        m.pose.pose = pose
        m.header.stamp = _stamp(1)
        yield name, m
    for stamp in STAMPS:
        m = Odometry()
        m.header.stamp = stamp
        yield f'stamp {stamp.sec}.{stamp.nanosec}', m


def _pose_stamped() -> Iterator[tuple[str, PoseStamped]]:
    for name, pose in _poses():
        m = PoseStamped(pose=pose)
        m.header.stamp = _stamp(1)
        yield name, m
    for stamp in STAMPS:
        m = PoseStamped(pose=_pose())
        m.header.stamp = stamp
        yield f'stamp {stamp.sec}.{stamp.nanosec}', m


def _paths() -> Iterator[tuple[str, Path]]:
    yield 'empty', Path()
    yield 'one pose', Path(poses=[PoseStamped(pose=_pose())])
    yield 'all at one place', Path(poses=[PoseStamped(pose=_pose()) for _ in range(10)])
    for name, pose in _poses():
        yield f'poses of {name}', Path(poses=[PoseStamped(pose=pose) for _ in range(5)])
    yield '20000 poses', Path(poses=[PoseStamped(pose=_pose(0.01 * i)) for i in range(20_000)])


def _pose_arrays() -> Iterator[tuple[str, PoseArray]]:
    yield 'empty', PoseArray()
    for name, pose in _poses():
        yield name, PoseArray(poses=[pose] * 3)


def _clouds() -> Iterator[tuple[str, PointCloud2]]:
    def make(fields: list[PointField], point_step: int, n: int, data: bytes,
             height: int = 1) -> PointCloud2:
        m = PointCloud2(height=height, width=n, fields=fields, point_step=point_step,
                        row_step=point_step * n, is_dense=False)
        m.data = data
        return m
    xyz = [PointField(name=c, offset=4 * i, datatype=PointField.FLOAT32, count=1)
           for i, c in enumerate('xyz')]
    uv = [PointField(name=c, offset=12 + 4 * i, datatype=PointField.FLOAT32, count=1)
          for i, c in enumerate('uv')]
    yield 'no fields', make([], 20, 10, bytes(200))
    yield 'xyz only', make(xyz, 12, 10, bytes(120))
    yield 'data too short', make(xyz + uv, 20, 1000, bytes(20))
    yield 'point_step 0', make(xyz + uv, 0, 10, bytes(200))
    yield 'claims 4e9 points', make(xyz + uv, 20, 2 ** 31, bytes(200), height=2)
    yield 'offsets past the point', make(
        [PointField(name='x', offset=1000, datatype=PointField.FLOAT32, count=1)], 20, 10,
        bytes(200))
    yield 'float64 fields', make([PointField(name=c, offset=8 * i, datatype=PointField.FLOAT64,
                                             count=1) for i, c in enumerate('xyzuv')], 40, 5,
                                 bytes(200))
    for v in NUMBERS[:3]:
        yield f'points of {v}', make(xyz + uv, 20, 10, np.full((10, 5), v, np.float32).tobytes())


def _floats() -> Iterator[tuple[str, Float64]]:
    for v in NUMBERS:
        yield f'{v}', Float64(data=v)


def _ranges() -> Iterator[tuple[str, Range]]:
    for v in NUMBERS:
        yield f'range {v}', Range(range=v, min_range=0.0, max_range=10.0)
        yield f'limits {v}', Range(range=1.0, min_range=v, max_range=v)


def _twists() -> Iterator[tuple[str, Twist]]:
    for v in NUMBERS:
        t = Twist()
        t.linear.x, t.angular.z = v, v
        yield f'{v}', t


def _strings() -> Iterator[tuple[str, String]]:
    for schema in ('semantic_vtr/detections', 'semantic_vtr/semantic_map',
                   'semantic_vtr/relocalization'):
        for name, text in json_documents(schema):
            yield f'{schema.split("/")[1]}: {name}', String(data=text)


_GENERATORS: dict[type, Callable[[], Iterator[tuple[str, Any]]]] = {
    String: _strings, Image: _images, CompressedImage: _compressed,
    CameraInfo: _camera_infos, Odometry: _odometry, PoseStamped: _pose_stamped, Path: _paths,
    PoseArray: _pose_arrays, PointCloud2: _clouds, Float64: _floats, Range: _ranges,
    Twist: _twists,
    Bool: lambda: iter([('true', Bool(data=True)), ('false', Bool(data=False))]),
    UInt8: lambda: iter([(f'{v}', UInt8(data=v)) for v in (0, 7, 8, 255)]),
    UInt32: lambda: iter([(f'{v}', UInt32(data=v)) for v in (0, 1, 2 ** 32 - 1)]),
}


def malformed(msg_type: type) -> list[tuple[str, Any]]:
    """The malformed (and extreme) messages of ``msg_type``; KeyError for a type not covered."""
    return list(_GENERATORS[msg_type]())
