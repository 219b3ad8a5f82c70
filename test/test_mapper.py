"""The semantic mapper: lifting, fusion, repeated labels, bad input, real depth, the node."""
from __future__ import annotations

from collections import deque
from dataclasses import replace
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from semantic_vtr import conversions as cv
from semantic_vtr.bench.paths import read_tum_poses
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.mapper import (fuse, Landmark, lift_paper, lift_robust, MapperConfig,
                                      observation_information, SemanticMapper, StampSync)
from semantic_vtr.core.schemas import BoundingBox, Detection, DetectionArray
from semantic_vtr.core.teach_map import TeachMap

CAM = PinholeCamera(640, 360, 264.5, 264.5, 319.5, 179.5)
T_OPT = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0.45], [0, 0, 0, 1.0]])  # z-up map


def camera_at(x, y, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, 0]
    return T @ T_OPT


def observe(T_map_cam, pts, rng=None, noise_px=0.0):
    T_cm = np.linalg.inv(T_map_cam)
    pc = pts @ T_cm[:3, :3].T + T_cm[:3, 3]
    uv = CAM.project(pc)
    ok = np.isfinite(uv).all(1) & (uv[:, 0] > 0) & (uv[:, 0] < 640) & (uv[:, 1] > 0) & \
        (uv[:, 1] < 360)
    if noise_px and rng is not None:
        uv = uv + rng.normal(0, noise_px, uv.shape)
    return pts[ok], uv[ok]


def box_of(T_map_cam, corners, label='chair', cid=56, truncated=False):
    T_cm = np.linalg.inv(T_map_cam)
    uv = CAM.project(corners @ T_cm[:3, :3].T + T_cm[:3, 3])
    x1, y1 = uv.min(0)
    x2, y2 = uv.max(0)
    return Detection(cid, label, 0.9, BoundingBox.from_corners(x1, y1, x2, y2), truncated)


def cube(centre, size, n, rng):
    return centre + rng.uniform(-size / 2, size / 2, (n, 3))


def corners(centre, size):
    return np.array([centre + np.array([sx, sy, sz]) * size / 2 for sx in (-1, 1)
                     for sy in (-1, 1) for sz in (-1, 1)])


def test_robust_lifting_rejects_the_background_seen_through_the_box():
    rng = np.random.default_rng(0)
    T = camera_at(0, 0, 0)
    obj_c = np.array([2.0, 0.0, 0.45])
    obj = cube(obj_c, 0.4, 8, rng)  # few points on the object
    wall = np.c_[np.full(60, 3.5), rng.uniform(-0.3, 0.3, 60), rng.uniform(0.3, 0.7, 60)]
    xyz, uv = observe(T, np.vstack([obj, wall]))
    det = box_of(T, corners(obj_c, 0.4))
    p, n = lift_robust(det, xyz, uv, np.linalg.inv(T), MapperConfig(upper_fraction=1.0), CAM)
    assert n <= 8
    assert np.linalg.norm(p - obj_c) < 0.25  # on the object, not on the wall 1.5 m behind
    naive = xyz[(uv[:, 0] > det.bbox.corners[0]) & (uv[:, 0] < det.bbox.corners[2])].mean(0)
    assert np.linalg.norm(naive - obj_c) > 0.8  # what averaging all points would give


def test_a_textureless_screen_on_the_wall_is_lifted_from_its_frame():
    """A TV on the wall, its bottom edge near the horizon (no ground contact): the tracked
    points are on its frame and the wall around it, none in the shrunk upper box."""
    rng = np.random.default_rng(4)
    T = camera_at(0, 0, 0)
    tv_c = np.array([3.0, 0.0, 0.6])  # 0.8 x 0.5 m screen facing the camera
    frame = np.r_[np.c_[np.full(10, 3.0), rng.uniform(-0.4, 0.4, 10), np.full(10, 0.36)],
                  np.c_[np.full(10, 3.0), np.full(10, 0.39), rng.uniform(0.35, 0.85, 10)],
                  np.c_[np.full(10, 3.0), np.full(10, -0.39), rng.uniform(0.35, 0.85, 10)]]
    xyz, uv = observe(T, frame)
    det = box_of(T, np.array([tv_c + [0, sy * 0.4, sz * 0.25] for sy in (-1, 1)
                              for sz in (-1, 1)]), label='tv', cid=62)
    p, n = lift_robust(det, xyz, uv, np.linalg.inv(T), MapperConfig(), CAM)
    assert n >= 3
    assert abs(p[0] - 3.0) < 0.15 and np.linalg.norm(p[1:] - tv_c[1:]) < 0.1


def floor_points(rng, n=200):
    return np.c_[rng.uniform(0.8, 3.0, n), rng.uniform(-1.0, 1.0, n), np.zeros(n)]


def test_ground_contact_places_a_floor_object_whose_points_are_all_background():
    rng = np.random.default_rng(3)
    T = camera_at(0, 0, 0)
    chair = np.array([2.5, 0.2, 0.25])  # a 0.5 m box standing on the floor, the wall behind it
    wall = np.c_[np.full(80, 3.0), rng.uniform(-0.2, 0.6, 80), rng.uniform(0.1, 0.8, 80)]
    mapper = SemanticMapper(CAM)
    xyz, uv = observe(T, np.vstack([floor_points(rng), wall]))
    det = box_of(T, corners(chair, 0.5))
    dets = DetectionArray(1, 'cam', 640, 360, (det,))
    obs = mapper.update(T, xyz, uv, dets)
    assert mapper.floor is not None
    np.testing.assert_allclose(mapper.floor, [0, 0, 1, 0], atol=1e-6)  # the plane z = 0
    assert mapper.metric_scale(0.45) == pytest.approx(1.0)  # the camera 0.45 units up
    assert mapper.metric_scale(0.0) is None
    (o,) = obs
    assert o.n_points == 0  # from the ground contact: the wall points are behind its foot
    # the front foot is at x = 2.25; the centre is half the object's size behind it
    assert np.linalg.norm(o.position[:2] - chair[:2]) < 0.08
    without = SemanticMapper(CAM, MapperConfig(ground_contact=False))
    (w,) = without.update(T, xyz, uv, dets)
    assert np.linalg.norm(w.position[:2] - chair[:2]) > 0.4  # on the wall, as before


def test_with_the_mount_the_floor_tilts_with_the_camera_and_only_its_distance_is_fitted():
    """Noisy floor points (3 cm of depth noise): a fitted plane tilts, the floor under a camera
    whose mount is known has the camera's up as its normal exactly, at the points' median
    height; a far ground contact then lands where the object stands."""
    from semantic_vtr.core.mount import CameraMount
    rng = np.random.default_rng(7)
    T = camera_at(0, 0, 0)
    floor = floor_points(rng, 40) + np.c_[np.zeros((40, 2)), rng.normal(0, 0.03, 40)]
    xyz, uv = observe(T, floor)
    fitted = SemanticMapper(CAM)
    mounted = SemanticMapper(CAM, up_in_camera=CameraMount().up_in_camera)
    for m in (fitted, mounted):
        m.update(T, xyz, uv, DetectionArray(1, 'cam', 640, 360))
    np.testing.assert_allclose(mounted.floor[:3], [0, 0, 1], atol=1e-12)
    assert mounted.camera_height == pytest.approx(0.45, abs=0.02)
    assert np.degrees(np.arccos(fitted.floor[2])) > 0.2  # one frame's noisy fit tilts
    pitched = CameraMount(pitch_rad=np.radians(20.0)).up_in_camera  # looking down 20 deg
    np.testing.assert_allclose(pitched, [0, -np.cos(np.radians(20)), -np.sin(np.radians(20))])
    wrong = SemanticMapper(CAM, up_in_camera=CameraMount(pitch_rad=np.radians(12)).up_in_camera)
    for k in range(50):  # the mount says 12 deg down, the camera is level: it says so
        wrong.update(T, xyz, uv, DetectionArray(k, 'cam', 640, 360))
    assert wrong.stats['floor_vs_mount_deg'] == pytest.approx(12.0, abs=2.0)
    for k in range(50):
        mounted.update(T, xyz, uv, DetectionArray(k, 'cam', 640, 360))
    assert mounted.stats['floor_vs_mount_deg'] < 5.0


def test_points_that_agree_on_no_depth_give_way_to_the_ground_contact():
    """Three tracked points in a couch's box, 2.0, 2.5 and 3.0 m away (triangulated on the
    short baseline of a turn on the spot, they lie before the couch 3.1 m away): no depth
    cluster, so no depth from them -- the couch is where its box meets the floor, not a
    metre nearer (the points taken for an object standing on something)."""
    rng = np.random.default_rng(5)
    T = camera_at(0, 0, 0)
    couch = np.array([3.5, 0.0, 0.4])  # a 0.8 m box on the floor, its front at x = 3.1
    c = T[:3, 3]
    stray = np.array([c + d / 3.1 * (np.array([3.1, y, 0.6]) - c)
                      for d, y in ((2.0, 0.1), (2.5, -0.1), (3.0, 0.05))])
    xyz, uv = observe(T, np.vstack([floor_points(rng), stray]))
    mapper = SemanticMapper(CAM)
    det = box_of(T, corners(couch, 0.8), 'couch', 57)
    (o,) = mapper.update(T, xyz, uv, DetectionArray(1, 'cam', 640, 360, (det,)))
    assert o.n_points == 0 and np.linalg.norm(o.position[:2] - couch[:2]) < 0.15


def test_ground_contact_keeps_the_points_of_an_object_that_stands_on_something():
    rng = np.random.default_rng(4)
    T = camera_at(0, 0, 0)
    tv = np.array([2.0, 0.0, 0.9])  # on a cabinet: its box bottom ray meets the floor far behind
    pts = cube(tv, 0.3, 30, rng) * [1, 1, 1]
    pts[:, 0] = 1.9  # the screen's front
    xyz, uv = observe(T, np.vstack([floor_points(rng), pts]))
    mapper = SemanticMapper(CAM)
    det = box_of(T, corners(tv, 0.3), 'tv', 62)
    (o,) = mapper.update(T, xyz, uv, DetectionArray(1, 'cam', 640, 360, (det,)))
    assert o.n_points > 10 and abs(o.position[0] - 1.9) < 0.05


def test_a_ground_contact_range_error_grows_with_the_square_of_the_range():
    """One pixel of box bottom moves the contact by range^2 / (camera height x fy): the
    sighting's information along its ray falls with the range's fourth power, across it (its
    bearing) with the square."""
    T = camera_at(0, 0, 0)
    cfg = MapperConfig(shape_sigma_along_rel=0.0, shape_sigma_across_rel=0.0)
    infos = []
    for r in (2.0, 4.0):
        c = np.array([r, 0.0, 0.25])
        info = observation_information(box_of(T, corners(c, 0.5)), c, 0, np.linalg.inv(T),
                                       CAM, 0.45, cfg)
        v = c - [0.0, 0.0, 0.45]  # from the camera
        d = np.linalg.norm(v)
        np.testing.assert_allclose(info[2:], v / d, atol=1e-9)  # the ray
        assert 1 / np.sqrt(info[1]) == pytest.approx(cfg.box_edge_px * d * d / (0.45 * CAM.fy))
        infos.append(info)
    assert infos[0][1] / infos[1][1] == pytest.approx(16.0, rel=0.05)
    assert infos[0][0] / infos[1][0] == pytest.approx(4.0, rel=0.05)
    points = observation_information(box_of(T, corners(np.array([4.0, 0, 0.25]), 0.5)),
                                     np.array([4.0, 0, 0.25]), 12, np.linalg.inv(T), CAM, 0.45,
                                     cfg)
    assert 1 / np.sqrt(points[1]) == pytest.approx(cfg.point_depth_sigma_rel * 4.0, rel=0.01)


def test_sightings_from_two_directions_meet_where_their_bearings_cross():
    """A chair seen from two places, every range 0.3 m too long (a detector's box bottom a
    few pixels high): the median of the sightings is off, the information-weighted fusion
    lands where the bearings cross; a wild sighting does not pull it."""
    chair = np.array([3.0, 0.0, 0.4])
    cams = [np.array([0.0, 0.0, 0.45]), np.array([3.0, -3.0, 0.45])]
    positions, infos = [], []
    for k in range(20):
        c = cams[k % 2]
        ray = (chair - c) / np.linalg.norm(chair - c)
        positions.append(chair + 0.3 * ray)
        infos.append(np.r_[1 / 0.03 ** 2, 1 / 0.3 ** 2, ray])
    positions.append(chair + [2.0, 2.0, 0.0])  # an outlier
    infos.append(np.r_[1 / 0.03 ** 2, 1 / 0.3 ** 2, 1.0, 0.0, 0.0])
    P, W = np.array(positions), np.array(infos)
    assert np.linalg.norm(np.median(P, axis=0)[:2] - chair[:2]) > 0.15
    assert np.linalg.norm(fuse(P, W)[:2] - chair[:2]) < 0.03


def test_a_landmark_keeps_its_most_informative_sightings():
    """Full, a landmark swaps its least informative sighting for a better one and refuses a
    worse one: a near view is not pushed out by the many far ones that follow it."""
    lm = Landmark(0, 'chair', 56, deque(maxlen=3))
    for i, b in enumerate((1.0, 9.0, 4.0)):
        lm.add(np.array([float(i), 0.0, 0.0]), np.array([1.0, b, 1.0, 0.0, 0.0]))
    lm.add(np.array([3.0, 0.0, 0.0]), np.array([1.0, 0.5, 1.0, 0.0, 0.0]))  # worse: refused
    assert [p[0] for p in lm.positions] == [0.0, 1.0, 2.0]
    lm.add(np.array([4.0, 0.0, 0.0]), np.array([1.0, 16.0, 1.0, 0.0, 0.0]))  # replaces b = 1
    assert sorted(p[0] for p in lm.positions) == [1.0, 2.0, 4.0]
    assert len(lm.informations) == 3
    lm.add(np.array([5.0, 0.0, 0.0]))  # an unweighted sighting: the median of the newest
    assert not lm.informations and len(lm.positions) == 3


def test_paper_lifting_uses_the_upper_middle_point():
    rng = np.random.default_rng(1)
    T = camera_at(0, 0, 0)
    c = np.array([2.0, 0.0, 0.45])
    top = np.array([[2.0, 0.0, 0.64], [2.0, 0.02, 0.63]])
    low = cube(c - [0, 0, 0.1], 0.2, 10, rng)
    xyz, uv = observe(T, np.vstack([top, low]))
    det = box_of(T, corners(c, 0.4))
    p = lift_paper(det, xyz, uv, MapperConfig(paper_pixel_threshold=15))
    np.testing.assert_allclose(p, top.mean(0), atol=1e-9)
    assert lift_paper(box_of(T, corners(c, 0.4), truncated=True), xyz, uv, MapperConfig()) \
        is None


def run_frames(mapper, objects, poses, rng, extra_dets=()):
    for k, T in enumerate(poses):
        pts, dets = [], []
        for label, centre in objects:
            pts.append(cube(centre, 0.35, 25, rng))
        xyz, uv = observe(T, np.vstack(pts), rng, noise_px=0.5)
        for label, centre in objects:
            d = box_of(T, corners(centre, 0.4), label)
            x1, y1, x2, y2 = d.bbox.corners
            if x1 > 2 and y1 > 2 and x2 < 638 and y2 < 358:
                dets.append(d)
        dets += list(extra_dets) if k == 0 else []
        mapper.update(T, xyz, uv, DetectionArray(k, 'cam', 640, 360, tuple(dets)))


def test_fusion_keeps_repeated_labels_apart():
    rng = np.random.default_rng(2)
    objects = [('chair', np.array([3.0, -1.0, 0.4])), ('chair', np.array([3.0, 1.0, 0.4])),
               ('tv', np.array([3.5, 0.0, 0.8]))]
    poses = [camera_at(0.1 * k, 0.02 * k, 0.0) for k in range(12)]
    mapper = SemanticMapper(CAM)
    ghost = Detection(39, 'bottle', 0.9, BoundingBox.from_corners(300, 150, 340, 200))
    run_frames(mapper, objects, poses, rng, extra_dets=[ghost])
    objs = mapper.objects()
    assert sorted(o.label for o in objs) == ['chair', 'chair', 'tv']
    for label, centre in objects:
        best = min(np.linalg.norm(np.array(o.position) - centre) for o in objs
                   if o.label == label)
        assert best < 0.2
    assert all(o.observations >= 3 for o in objs)
    unique = SemanticMapper(CAM, MapperConfig(unique_labels_only=True, gate_rel=0.8))
    run_frames(unique, objects, poses, np.random.default_rng(2))
    assert [o.label for o in unique.objects()].count('chair') <= 2


def test_a_few_sightings_beside_a_well_seen_object_are_left_out_as_its_shadow():
    mapper = SemanticMapper(CAM)  # scene depth 1: the shadow reach is 2 gates = 0.7

    def landmark(i, label, x, y, count):
        return Landmark(i, label, 56, deque([np.array([x, y, 0.4])]), count=count)

    mapper.landmarks = [landmark(0, 'chair', 3.0, 0.0, 40),
                        landmark(1, 'chair', 3.5, 0.0, 4),    # 0.5 away, 10 x fewer: shadow
                        landmark(2, 'chair', 3.0, 1.5, 4),    # too far to be one object
                        landmark(3, 'tv', 3.3, 0.0, 4),       # another label
                        landmark(4, 'chair', 6.0, 0.0, 20),
                        landmark(5, 'chair', 6.5, 0.0, 5)]    # only 4 x fewer: kept
    assert sorted(o.id for o in mapper.objects()) == [0, 2, 3, 4, 5]
    assert len(mapper.objects(promoted_only=False)) == 6
    off = SemanticMapper(CAM, MapperConfig(shadow_ratio=0.0))
    off.landmarks = mapper.landmarks
    assert len(off.objects()) == 6


def test_bad_input_is_dropped():
    rng = np.random.default_rng(3)
    mapper = SemanticMapper(CAM)
    T = camera_at(0, 0, 0)
    nan_T = T.copy()
    nan_T[0, 3] = np.nan
    dets = DetectionArray(1, 'cam', 640, 360, (Detection(56, 'chair', 0.9,
                                                         BoundingBox(300, 180, 0, 0)),))
    assert mapper.update(nan_T, np.zeros((0, 3)), np.zeros((0, 2)), dets) == []
    xyz = np.array([[np.nan, 0, 0], [2, 0, 0.4]])
    uv = np.array([[300, 180], [np.nan, 1]])
    assert mapper.update(T, xyz, uv, dets) == []  # empty box, NaN points: nothing lifted
    many = tuple(Detection(56, 'chair', 0.5, BoundingBox(float(rng.uniform(50, 590)),
                                                         float(rng.uniform(50, 310)), 20, 20))
                 for _ in range(1000))
    mapper.update(T, rng.uniform(1, 3, (200, 3)), rng.uniform(0, 360, (200, 2)),
                  DetectionArray(2, 'cam', 640, 360, many))
    assert mapper.stats['dropped_bad_input'] >= 950
    sync = StampSync(depth=5, max_age_ns=1_000)
    for t in range(20):
        assert sync.push('detections', t * 10_000, object()) is None  # no pose ever comes
    assert sync.expired['detections'] >= 15 and len(sync.buffers['detections']) <= 5
    late = 200_000
    assert sync.push('pose', late, 'p') is None
    assert sync.push('points', late, 'q') is None
    assert sync.push('detections', late, 'd') == (late, {'pose': 'p', 'points': 'q',
                                                         'detections': 'd'})
    assert sync.matched == 1


def test_lifting_against_real_depth(shared_dir):
    """TUM frames: depth pixels as the tracked points, the reference boxes as detections; the
    lifted chairs must lie at the depth the sensor measured in their box."""
    tum = shared_dir / 'data' / 'tum_fr3_long_office_household'
    cam = PinholeCamera(640, 480, 535.4, 539.2, 320.1, 247.6)
    assoc = [l.split() for l in (tum / 'associations.txt').read_text().splitlines()
             if l.strip() and not l.startswith('#')]
    gt = read_tum_poses(tum / 'groundtruth_at_rgb.txt')
    checked = 0
    for rgb_t, _, depth_t, depth_file in assoc[:16]:
        if float(rgb_t) not in gt:
            continue
        T = gt[float(rgb_t)]
        depth = cv2.imread(str(tum / depth_file), cv2.IMREAD_UNCHANGED).astype(float) / 5000.0
        vs, us = np.mgrid[4:480:6, 4:640:6]
        d = depth[vs, us]
        ok = d > 0.1
        uv = np.stack([us[ok], vs[ok]], 1).astype(float)
        pc = cam.unproject(uv, d[ok])
        xyz = pc @ T[:3, :3].T + T[:3, 3]
        ref = np.loadtxt(tum / 'detections_yolo_eao_slam' / f'{rgb_t}.txt', ndmin=2)
        for cid, x, y, w, h, score in ref:
            if int(cid) != 56 or score < 0.5 or x <= 2 or y <= 2 or x + w >= 638:
                continue
            det = Detection(56, 'chair', float(score), BoundingBox.from_corners(x, y, x + w,
                                                                               y + h))
            r = lift_robust(det, xyz, uv, np.linalg.inv(T), MapperConfig(), cam)
            assert r is not None
            p_cam = np.linalg.inv(T) @ np.r_[r[0], 1.0]
            box = depth[int(y):int(y + 0.7 * h), int(x):int(x + w)]
            near = np.percentile(box[box > 0.1], 10)
            assert near * 0.9 <= p_cam[2] <= near * 1.4, (p_cam[2], near)
            checked += 1
    assert checked >= 10


def feed_node(node, rng, stamp0, after_frame=lambda: None, step_ns=1, frames=8):
    """Camera info, then eight frames of a chair and a tv through the node's callbacks."""
    node._on_info(cv.camera_to_camera_info(CAM))
    objects = [('chair', np.array([3.0, -1.0, 0.4])), ('tv', np.array([3.5, 0.5, 0.8]))]
    for k in range(frames):
        T = camera_at(0.1 * (k % 8), 0.0, 0.0)
        xyz, uv = observe(T, np.vstack([cube(c, 0.35, 25, rng) for _, c in objects]))
        dets = tuple(box_of(T, corners(c, 0.4), lbl) for lbl, c in objects)
        stamp = stamp0 + k * step_ns
        node._on_detections(cv.detections_to_msg(DetectionArray(stamp, 'cam', 640, 360, dets)))
        node._on_pose(cv.pose_stamped(T, stamp, 'slam_map'))
        node._on_points(cv.tracked_points_to_cloud(xyz, uv, np.arange(len(xyz)), stamp))
        after_frame()


def test_node_teach_mode_saves_atomically(ros_context, tmp_path):
    from semantic_vtr.nodes.semantic_mapper import SemanticMapperNode
    target = tmp_path / 'route.json'
    node = SemanticMapperNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='teach'), Parameter('map_path', value=str(target))])
    try:
        feed_node(node, np.random.default_rng(4), 1_000_000_000)
        node._on_detections(String(data='not json'))  # dropped with a log line
        assert node.dropped == 1
        from std_srvs.srv import Trigger
        res = node._on_save(Trigger.Request(), Trigger.Response())
        assert res.success, res.message
        first = TeachMap.load(target)
        assert sorted(o.label for o in first.objects) == ['chair', 'tv']
        before = target.read_bytes()
        node.config = replace(node.config, map_path=str(tmp_path / 'missing' / 'route.json'))
        res = node._on_save(Trigger.Request(), Trigger.Response())
        assert not res.success and 'cannot write' in res.message
        assert target.read_bytes() == before
        node.config = replace(node.config, map_path=str(target))
    finally:
        node.destroy_node()  # teach mode: saves on shutdown too
    assert TeachMap.load(target).objects


_KILLED_TEACH = """
import os, signal, sys
import numpy as np
from rclpy.parameter import Parameter
sys.path.insert(0, {test_dir!r})
from semantic_vtr.testing import isolated_context
from semantic_vtr.nodes.semantic_mapper import SemanticMapperNode
from test_mapper import feed_node
with isolated_context() as ctx:
    node = SemanticMapperNode(context=ctx, parameter_overrides=[
        Parameter('mode', value='teach'), Parameter('map_path', value={path!r}),
        Parameter('checkpoint_s', value=1.0)])
    feed_node(node, np.random.default_rng(4), 1_000_000_000, step_ns=300_000_000, frames=12)
    os.kill(os.getpid(), signal.SIGKILL)  # no shutdown, no save: what is on disk is all
"""


def test_a_killed_teach_run_leaves_its_last_checkpoint(tmp_path):
    """SIGKILL during a teach run: the map up to the last checkpoint (every ``checkpoint_s``
    of image stamps) is on disk, valid and marked incomplete; the next teach run says so."""
    import subprocess
    import sys
    target = tmp_path / 'route.json'
    code = _KILLED_TEACH.format(test_dir=str(Path(__file__).parent), path=str(target))
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == -9, proc.stderr[-2000:]
    left = TeachMap.load(target)  # 12 frames 0.3 s apart: checkpoints at 1.2 and 2.4 s
    assert left.metadata['complete'] is False
    assert sorted(o.label for o in left.objects) == ['chair', 'tv']


def test_the_next_teach_run_says_what_it_finds(ros_context, tmp_path):
    from semantic_vtr.nodes.semantic_mapper import SemanticMapperNode
    target = tmp_path / 'route.json'
    params = [Parameter('mode', value='teach'), Parameter('map_path', value=str(target)),
              Parameter('checkpoint_s', value=1.0)]
    node = SemanticMapperNode(context=ros_context, parameter_overrides=params)
    reports = []
    try:
        feed_node(node, np.random.default_rng(4), 1_000_000_000, step_ns=300_000_000,
                  frames=12)
        assert TeachMap.load(target).metadata['complete'] is False  # a checkpoint
    finally:
        node.destroy_node()  # the end of the run: complete
    assert TeachMap.load(target).metadata['complete'] is True
    doc = json.loads(target.read_text())
    doc['metadata']['complete'] = False  # as a killed run leaves it
    target.write_text(json.dumps(doc))
    node = SemanticMapperNode(context=ros_context, parameter_overrides=params)
    node.get_logger().warning = reports.append  # what it said at start-up is past; ask again
    try:
        node._report_existing()
    finally:
        node.destroy_node()
    assert reports and 'did not finish' in reports[0] and '2 objects' in reports[0]


def test_node_drops_its_objects_when_slam_starts_a_new_map(ros_context):
    from std_msgs.msg import UInt32
    from semantic_vtr.nodes.semantic_mapper import SemanticMapperNode
    node = SemanticMapperNode(context=ros_context)
    published = []
    node.pub_map.publish = published.append  # what the relocaliser would receive
    try:
        feed_node(node, np.random.default_rng(5), 2_000_000_000,
                  after_frame=lambda: node._on_map_id(UInt32(data=0)))
        assert len(node.core.objects()) == 2
        assert published  # the first frame's map, then one each publish period of stamps
        node._on_map_id(UInt32(data=1))  # SLAM lost for long and started a new map
        assert node.core.objects() == () and node.stage.slam_map_id == 1
        node.publish()
        live = cv.msg_to_semantic_map(published[-1])
        assert live.objects == () and live.extras['slam_map_id'] == 1
    finally:
        node.destroy_node()


def test_offline_teach_cli(tmp_path, capsys):
    import json
    from semantic_vtr.cli.main import main as cli_main
    bags = Path(__file__).resolve().parents[1] / 'bags'
    out = tmp_path / 'm.json'
    assert cli_main(['teach', '--bag', str(bags / 'lab_bwd01.mcap'), '--out', str(out),
                     '--detections', 'ground_truth', '--plot', str(tmp_path / 'm.png'),
                     '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    m = TeachMap.load(out)
    assert summary['objects'] == len(m.objects) >= 2
    assert len(m.keyframes) >= 5 and m.metric_scale is not None
    assert (tmp_path / 'm.png').stat().st_size > 5000
    assert cli_main(['map', 'validate', str(out)]) == 0
