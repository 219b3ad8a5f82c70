"""Message conversions: images, compressed images, camera info, tracked-point clouds, JSON."""
from __future__ import annotations

import json

import numpy as np
import pytest
from sensor_msgs.msg import CompressedImage, Image, PointCloud2, PointField
from std_msgs.msg import String

from semantic_vtr import conversions as cv
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.schemas import (BoundingBox, Detection, DetectionArray, MapObject,
                                       SemanticMapMessage)
from semantic_vtr.errors import ConversionError, SchemaError

RNG = np.random.default_rng(7)


def sample(encoding: str, h: int = 5, w: int = 7) -> np.ndarray:
    dtype, ch = cv.IMAGE_ENCODINGS[encoding]
    shape = (h, w) if ch == 1 else (h, w, ch)
    if dtype == np.float32:
        return RNG.normal(size=shape).astype(np.float32)
    info = np.iinfo(dtype)
    return RNG.integers(info.min, info.max, size=shape, endpoint=True).astype(dtype)


ENCODINGS = ['rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8', 'mono16', '16UC1', '32FC1']


@pytest.mark.parametrize('encoding', ENCODINGS)
def test_image_roundtrip(encoding):
    arr = sample(encoding)
    msg = cv.numpy_to_image(arr, encoding, stamp_ns=1_500_000_123, frame_id='cam')
    assert msg.header.stamp.sec == 1 and msg.header.stamp.nanosec == 500_000_123
    back = cv.image_to_numpy(msg)
    assert back.dtype == arr.dtype and back.shape == arr.shape
    np.testing.assert_array_equal(back, arr)


@pytest.mark.parametrize('encoding', ENCODINGS)
def test_image_step_padding_and_big_endian(encoding):
    arr = sample(encoding, 4, 6)
    dtype, ch = cv.IMAGE_ENCODINGS[encoding]
    row = 6 * ch * dtype.itemsize
    pad = 8
    big = dtype.itemsize > 1
    src = arr.astype(dtype.newbyteorder('>' if big else '<'))
    raw = b''.join(np.ascontiguousarray(src[r]).tobytes() + b'\xab' * pad for r in range(4))
    msg = Image(height=4, width=6, encoding=encoding, is_bigendian=int(big), step=row + pad)
    msg.data = raw
    np.testing.assert_array_equal(cv.image_to_numpy(msg), arr)


def test_image_errors():
    arr = sample('rgb8')
    msg = cv.numpy_to_image(arr, 'rgb8')
    bad = Image(height=msg.height, width=msg.width, encoding='yuv422', step=msg.step)
    bad.data = bytes(msg.data)
    with pytest.raises(ConversionError, match='unsupported image encoding'):
        cv.image_to_numpy(bad)
    short_step = Image(height=msg.height, width=msg.width, encoding='rgb8', step=msg.step - 1)
    short_step.data = bytes(msg.data)
    with pytest.raises(ConversionError, match='step'):
        cv.image_to_numpy(short_step)
    truncated = Image(height=msg.height, width=msg.width, encoding='rgb8', step=msg.step)
    truncated.data = bytes(msg.data)[:-5]
    with pytest.raises(ConversionError, match='expected'):
        cv.image_to_numpy(truncated)
    with pytest.raises(ConversionError, match='channel'):
        cv.numpy_to_image(np.zeros((4, 4), np.uint8), 'rgb8')
    with pytest.raises(ConversionError, match='dtype'):
        cv.numpy_to_image(np.zeros((4, 4), np.float64), 'mono8')


def test_colour_helpers():
    rgb = sample('rgb8')
    bgr = cv.image_to_bgr(cv.numpy_to_image(rgb, 'rgb8'))
    np.testing.assert_array_equal(bgr, rgb[:, :, ::-1])
    gray = cv.image_to_gray(cv.numpy_to_image(rgb[:, :, 0].copy(), 'mono8'))
    np.testing.assert_array_equal(gray, rgb[:, :, 0])


def test_compressed_roundtrip():
    img = np.zeros((48, 64, 3), np.uint8)
    img[:, :32] = (10, 200, 30)
    png = cv.numpy_to_compressed(img, 'png', stamp_ns=42)
    assert 'png' in png.format and png.header.stamp.nanosec == 42
    np.testing.assert_array_equal(cv.compressed_to_numpy(png), img)
    jpg = cv.numpy_to_compressed(img, 'jpeg', jpeg_quality=95)
    assert np.abs(cv.compressed_to_numpy(jpg).astype(int) - img).mean() < 3.0
    gray16 = (RNG.integers(0, 65535, (10, 12))).astype(np.uint16)
    np.testing.assert_array_equal(cv.compressed_to_numpy(cv.numpy_to_compressed(gray16, 'png')),
                                  gray16)


def test_compressed_errors():
    with pytest.raises(ConversionError, match='cannot decode'):
        msg = CompressedImage(format='jpeg')
        msg.data = b'not a jpeg at all'
        cv.compressed_to_numpy(msg)
    with pytest.raises(ConversionError, match='no data'):
        cv.compressed_to_numpy(CompressedImage(format='png'))
    with pytest.raises(ConversionError, match='unsupported'):
        msg = CompressedImage(format='theora')
        msg.data = b'x'
        cv.compressed_to_numpy(msg)


def test_camera_info_roundtrip():
    cam = PinholeCamera(640, 360, 264.5, 265.0, 321.0, 179.5, 'plumb_bob',
                        (0.01, -0.02, 0.0, 0.0, 0.001))
    info = cv.camera_to_camera_info(cam, 5, 'camera_optical_frame')
    assert info.header.frame_id == 'camera_optical_frame'
    assert cv.camera_info_to_camera(info) == cam
    info.k = [0.0] * 9
    with pytest.raises(ConversionError, match='focal length'):
        cv.camera_info_to_camera(info)


def test_tracked_points_roundtrip():
    xyz = RNG.normal(size=(50, 3))
    uv = RNG.uniform(0, 640, size=(50, 2))
    ids = np.arange(50) * 7
    msg = cv.tracked_points_to_cloud(xyz, uv, ids, 99, 'slam_map')
    assert [f.name for f in msg.fields] == ['x', 'y', 'z', 'u', 'v', 'id']
    xyz2, uv2, ids2 = cv.cloud_to_tracked_points(msg)
    np.testing.assert_allclose(xyz2, xyz, atol=1e-6)
    np.testing.assert_allclose(uv2, uv, atol=1e-4)
    np.testing.assert_array_equal(ids2, ids)
    empty = cv.tracked_points_to_cloud(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0, int))
    assert cv.cloud_to_tracked_points(empty)[0].shape == (0, 3)


def test_tracked_points_foreign_layout():
    """Another producer's layout: padded points, float64 xyz, big-endian, two rows."""
    n = 6
    dtype = np.dtype({'names': ['x', 'y', 'z', 'u', 'v', 'id'],
                      'formats': ['>f8', '>f8', '>f8', '>f4', '>f4', '>u4'],
                      'offsets': [0, 8, 16, 28, 32, 40], 'itemsize': 48})
    rec = np.zeros(n, dtype=dtype)
    rec['x'] = np.arange(n)
    rec['y'] = 2 * np.arange(n)
    rec['z'] = 1.5
    rec['u'], rec['v'], rec['id'] = 10.0, 20.0, np.arange(n) + 100
    rec['x'][2] = np.nan  # a non-finite point is dropped
    msg = PointCloud2(height=2, width=3, is_bigendian=True, point_step=48, row_step=48 * 3 + 4)
    types = [PointField.FLOAT64] * 3 + [PointField.FLOAT32] * 2 + [PointField.UINT32]
    msg.fields = [PointField(name=nm, offset=o, datatype=t, count=1)
                  for nm, o, t in zip(dtype.names, [0, 8, 16, 28, 32, 40], types)]
    raw = rec.tobytes()
    msg.data = raw[:144] + b'pad!' + raw[144:] + b'pad!'
    xyz, uv, ids = cv.cloud_to_tracked_points(msg)
    assert ids.tolist() == [100, 101, 103, 104, 105]
    np.testing.assert_allclose(xyz[:, 1], [0, 2, 6, 8, 10])
    msg.fields = msg.fields[:3]
    with pytest.raises(ConversionError, match='lacks field'):
        cv.cloud_to_tracked_points(msg)


def make_detections() -> DetectionArray:
    return DetectionArray(
        stamp_ns=3_000_000_007, frame_id='camera_optical_frame', image_width=640,
        image_height=360, model='yolox_nano',
        detections=(Detection(56, 'chair', 0.91, BoundingBox(100.0, 120.0, 40.0, 80.0)),
                    Detection(62, 'tv', 0.55, BoundingBox.from_corners(0, 10, 50, 60), True)))


def test_detections_json_roundtrip():
    dets = make_detections()
    msg = cv.detections_to_msg(dets)
    assert isinstance(msg, String)
    back = cv.msg_to_detections(msg)
    assert back == dets
    assert back.detections[1].bbox.corners == (0.0, 10.0, 50.0, 60.0)


@pytest.mark.parametrize('mutate, field', [
    (lambda d: d.pop('header'), 'header'),
    (lambda d: d['detections'][0].pop('score'), r'detections\[0\]\.score'),
    (lambda d: d['detections'][1]['bbox'].__setitem__('size_x', -3), r'detections\[1\]\.bbox'),
    (lambda d: d['detections'][0].__setitem__('score', 1.7), r'detections\[0\]\.score'),
    (lambda d: d['detections'][0].__setitem__('label', ''), r'detections\[0\]\.label'),
    (lambda d: d.__setitem__('version', 99), 'version'),
    (lambda d: d.__setitem__('schema', 'other'), 'schema'),
    (lambda d: d['header']['stamp'].__setitem__('nanosec', 2_000_000_000), 'nanosec'),
])
def test_detections_json_malformed(mutate, field):
    doc = make_detections().to_dict()
    mutate(doc)
    with pytest.raises(SchemaError, match=field):
        DetectionArray.from_json(json.dumps(doc))


def test_detections_not_json():
    with pytest.raises(SchemaError, match='not valid JSON'):
        cv.msg_to_detections(String(data='{"schema": '))
    with pytest.raises(SchemaError, match='expected an object'):
        cv.msg_to_detections(String(data='[1, 2]'))


def test_semantic_map_json():
    sm = SemanticMapMessage(5, 'slam_map', (MapObject(0, 'chair', 56, (1.0, 2.0, 0.5), 4, 0.1),),
                            metric_scale=None, keyframe_spacing=0.2)
    back = cv.msg_to_semantic_map(cv.semantic_map_to_msg(sm))
    assert back == sm
    doc = sm.to_dict()
    doc['objects'][0]['position'] = [1.0, float('nan'), 0.0]
    with pytest.raises(SchemaError, match=r'objects\[0\]\.position\[1\]'):
        SemanticMapMessage.from_dict(json.loads(json.dumps(doc)))


def test_object_positions_round_trip_through_a_pose_array():
    pts = np.array([[1.0, 2.0, 0.3], [-0.5, 0.0, 1.2], [np.nan, 0.0, 0.0]])
    msg = cv.points_to_pose_array(pts[:2], 'teach_map', 5)
    assert msg.header.frame_id == 'teach_map' and len(msg.poses) == 2
    np.testing.assert_allclose(cv.pose_array_to_points(msg), pts[:2])
    msg.poses[1].position.x = float('nan')  # a bad entry is dropped, not passed on
    np.testing.assert_allclose(cv.pose_array_to_points(msg), pts[:1])
