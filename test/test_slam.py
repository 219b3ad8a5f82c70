"""The monocular SLAM front-end: accuracy on the simulator's teach bag, dropouts, bad input."""
from __future__ import annotations

import os
from pathlib import Path
import sys

import cv2
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from semantic_vtr import conversions as cv
from semantic_vtr.bench.trajectory import ate_sim3, path_length
from semantic_vtr.cli.main import main as cli_main
from semantic_vtr.core.geometry import camera_position_from_base
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.slam import MonoSlam, SlamFrame, SlamState, free_ahead_m
from semantic_vtr.io.bag_sources import BagStreams
from semantic_vtr.io.offline_slam import run_slam
from semantic_vtr.nodes.slam_frontend import SlamFrontendNode
from semantic_vtr.testing import replay_bag

BAGS = Path(__file__).resolve().parents[1] / 'bags'


@pytest.fixture(scope='module')
def teach_run():
    return run_slam(BAGS / 'lab_teach.mcap')


def test_teach_bag_accuracy(teach_run):
    idx = teach_run.tracked()
    first = next(i for i, f in enumerate(teach_run.frames) if f.T_map_cam is not None)
    assert first <= 15  # initialises within 1.5 s of driving
    after = teach_run.frames[first:]
    assert sum(f.T_map_cam is not None for f in after) / len(after) >= 0.98
    true_xy = teach_run.true_camera_xy()
    gt = np.array([true_xy[i] for i in idx])
    rmse, scale, _ = ate_sim3(teach_run.positions()[:, :2], gt)
    # measured 0.11 % of the 8.9 m path with the odometry baselines in the BA (0.87 % without;
    # docs/benchmarks.md); the target is 1 %
    assert rmse / path_length(gt) < 0.004
    # z up: a level camera on a flat floor stays at one height
    z = teach_run.positions()[:, 2] * scale
    assert np.ptp(z) < 0.2  # measured 0.11 m of height drift over 8.9 m
    # metric scale from wheel odometry agrees with the ground-truth alignment
    assert teach_run.slam.metric_scale == pytest.approx(scale, rel=0.05)
    for f in teach_run.frames:
        if f.T_map_cam is not None:
            assert np.isfinite(f.T_map_cam).all()
            assert len(f.point_ids) == len(f.points_uv) == len(f.points_xyz)


def test_tracked_points_reproject_onto_their_pixels(teach_run):
    cam = BagStreams(BAGS / 'lab_teach.mcap').camera
    errs = []
    for f in teach_run.frames[50::25]:
        T_cam_map = np.linalg.inv(f.T_map_cam)
        pc = f.points_xyz @ T_cam_map[:3, :3].T + T_cam_map[:3, 3]
        errs.append(np.linalg.norm(cam.project(pc) - f.points_uv, axis=1))
    assert np.median(np.concatenate(errs)) < 1.5


def _frames(bag, n=None):
    s = BagStreams(bag)
    out = [(f.stamp_ns, cv2.cvtColor(f.image_bgr, cv2.COLOR_BGR2GRAY)) for f in s.frames()]
    return s.camera, out[:n]


def test_dropout_keeps_the_map(tmp_path):
    cam, frames = _frames(BAGS / 'lab_teach.mcap', 120)
    slam = MonoSlam(cam)
    states = []
    n_kf_before = None
    for k, (t, g) in enumerate(frames):
        if 60 <= k < 66:
            g = np.zeros_like(g)  # six black frames: the camera cable glitched
        if k == 60:
            n_kf_before = len(slam.keyframes)
        out = slam.process(g, t)
        states.append(out.state)
        if out.T_map_cam is not None:
            assert np.isfinite(out.T_map_cam).all()
    assert SlamState.LOST in states[60:66]
    assert SlamState.RELOCALISED in states[66:80]
    assert states[-1] == SlamState.TRACKING
    assert len(slam.keyframes) >= n_kf_before  # the same map continued, no restart


def test_a_long_loss_starts_a_new_map_with_a_new_map_id():
    cam, frames = _frames(BAGS / 'lab_teach.mcap', 200)
    slam = MonoSlam(cam)
    outs = []
    for k, (t, g) in enumerate(frames):
        if 40 <= k < 40 + slam.cfg.lost_frames_before_reset + 5:
            g = np.zeros_like(g)  # the camera is covered for longer than the reset delay
        outs.append(slam.process(g, t))
    assert outs[30].map_id == 0 and outs[30].T_map_cam is not None
    assert outs[-1].map_id == 1 and outs[-1].T_map_cam is not None  # a new map, a new frame
    assert all(o.map_id == 0 for o in outs[:40])


def test_with_odometry_a_long_loss_is_bridged_in_the_same_map():
    """The camera is covered for 8 s while the robot drives 2.4 m on: with wheel odometry the
    map goes on from the dead-reckoned pose (same map_id, same frame and scale)."""
    s = BagStreams(BAGS / 'lab_teach.mcap')
    slam = MonoSlam(s.camera)
    xy, gt, ids = [], [], []
    for k, fr in enumerate(s.frames()):
        if k >= 240:
            break
        g = cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY)
        out = slam.process(np.zeros_like(g) if 60 <= k < 140 else g, fr.stamp_ns, fr.odom)
        ids.append(out.map_id)
        if out.T_map_cam is not None:
            xy.append(out.T_map_cam[:2, 3])
            gt.append(camera_position_from_base(fr.true_pose, CameraMount().forward_m))
    assert set(ids) == {0} and slam.bridges == 1
    assert slam.state == SlamState.TRACKING
    # one similarity for the frames before and after the gap: measured 0.025 m
    rmse, _, _ = ate_sim3(np.array(xy), np.array(gt))
    assert rmse < 0.06


def test_a_bridge_on_a_search_arc_turns_and_moves_as_the_wheels_do():
    """The repeat's search arc (0.12 m/s, 0.3 rad/s: radius 0.4 m) with the camera covered for
    3 s: the map goes on from the dead-reckoned pose, and the new segment's motion agrees with
    the wheel odometry's. (In the lab the essential matrix's relative pose, used before, did
    as well; in generated world 4, facing a wall at a backward end, it turned 10 % too far,
    its steps a third of the wheels': docs/benchmarks.md, session 15.)"""
    import math
    from semantic_vtr.core.engine import SlamStage, SlamStageConfig
    from semantic_vtr.io.sim_recorder import plan_runs
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    from semantic_vtr.sim.simulator import Simulator
    sc = load_scenario(resolve_scenario('lab')).for_repeat()
    sim = Simulator(sc, start=plan_runs(sc, ['fwd01'])[0].start, seed=0, ground_truth=False)
    stage = SlamStage(SlamStageConfig(keyframe_adjustment='inline'), sim.camera)
    after = []
    try:
        sim.command(0.12, 0.3)
        for k in range(110):
            frame = sim.advance_to_next_frame()
            for o in sim.pop_odometry():
                stage.on_odometry(o.stamp_ns, *o.pose)
            sim.command(0.12, 0.3)
            gray = cv2.cvtColor(frame.image_bgr, cv2.COLOR_BGR2GRAY)
            step = stage.process(np.zeros_like(gray) if 40 <= k < 70 else gray, frame.stamp_ns)
            T, odo = step.frame.T_map_cam, stage.odometry.at(frame.stamp_ns)
            if k >= 70 and T is not None and stage.slam.bridges and odo is not None:
                after.append((math.atan2(T[1, 2], T[0, 2]), T[:2, 3] * step.metric_scale,
                              odo[2], np.array(camera_position_from_base(odo, 0.10))))
    finally:
        sim.close()
    assert stage.slam.bridges == 1 and stage.slam.map_id == 0 and len(after) >= 20
    (ya, pa, oya, opa), (yb, pb, oyb, opb) = after[0], after[-1]
    turned_slam = math.degrees(math.remainder(yb - ya, 2 * math.pi))
    turned_odom = math.degrees(math.remainder(oyb - oya, 2 * math.pi))
    assert turned_slam == pytest.approx(turned_odom, abs=2.0)
    assert np.linalg.norm(pb - pa) == pytest.approx(np.linalg.norm(opb - opa), rel=0.15)


def test_a_map_that_stops_moving_as_the_wheels_do_is_continued_from_the_odometry():
    """Healthy tracking on the lab's teach drive agrees with the wheel odometry all the way (no
    check fires); when the two part -- here the wheels report 1.6 x the distance from frame 150
    on, as a SLAM segment with wrong depths moved a third of the wheels' -- the map is
    continued from the odometry (a bridge from the last keyframe that agreed), in the same map.
    """
    s = BagStreams(BAGS / 'lab_teach.mcap')
    for stretch in (1.0, 1.6):
        slam = MonoSlam(s.camera)
        messages, origin = [], None
        for k, fr in enumerate(s.frames()):
            if k >= 260:
                break
            odom = fr.odom
            if k >= 150:
                origin = origin or odom
                odom = (origin[0] + stretch * (odom[0] - origin[0]),
                        origin[1] + stretch * (odom[1] - origin[1]), odom[2])
            out = slam.process(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY), fr.stamp_ns,
                               odom)
            messages.append(out.message)
        parted = [m for m in messages if 'wheel odometry' in m]
        assert slam.map_id == 0 and slam.state == SlamState.TRACKING
        if stretch == 1.0:
            assert not parted and slam.bridges == 0
        else:
            assert parted and slam.bridges >= 1, messages[150:]
            assert 'from where the wheels put it' in parted[0]


def test_a_keyframes_work_follows_its_frames_pose():
    """The pose of a frame that makes a keyframe is out before the keyframe's triangulation and
    bundle adjustment (``finish``, which slam_frontend calls after publishing the pose): the
    frame's keyframe is added by ``finish``, and whether the caller calls it or leaves it to
    the next frame, SLAM gives the same poses."""
    s = BagStreams(BAGS / 'lab_teach.mcap')
    frames = [(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY), fr.stamp_ns, fr.odom)
              for k, fr in zip(range(120), s.frames())]
    explicit, implicit = MonoSlam(s.camera), MonoSlam(s.camera)
    made = 0
    for gray, stamp, odom in frames:
        a = explicit.process(gray, stamp, odom)
        before = len(explicit.keyframes)
        if explicit.finish():  # a tracked frame's keyframe (initialising adds its own at once)
            assert a.keyframe and len(explicit.keyframes) == before + 1
            made += 1
        else:
            assert len(explicit.keyframes) == before
        assert not explicit.finish()  # nothing left to do
        b = implicit.process(gray, stamp, odom)
        assert (a.T_map_cam is None) == (b.T_map_cam is None)
        if a.T_map_cam is not None:
            assert np.array_equal(a.T_map_cam, b.T_map_cam)
    assert made >= 5 and explicit.state == SlamState.TRACKING


def test_without_a_usable_essential_matrix_odometry_gives_the_initial_pose(monkeypatch):
    """On a turning arc the homography often explains the image motion and two-view
    initialisation waits; with wheel odometry the relative pose comes from the wheels once the
    camera moved 0.1 m. Here the essential matrix is never available: only odometry can start
    the map, and the map it starts tracks like the ground truth."""
    monkeypatch.setattr(cv2, 'findEssentialMat', lambda *a, **k: (None, None))
    s = BagStreams(BAGS / 'lab_teach.mcap')
    xy, gt, first = [], [], None
    for use_odometry in (False, True):
        slam = MonoSlam(s.camera)
        for k, fr in enumerate(s.frames()):
            if k >= 120:
                break
            out = slam.process(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY), fr.stamp_ns,
                               fr.odom if use_odometry else None)
            if use_odometry and out.T_map_cam is not None:
                first = k if first is None else first
                xy.append(out.T_map_cam[:2, 3])
                gt.append(camera_position_from_base(fr.true_pose, CameraMount().forward_m))
        if not use_odometry:
            assert slam.state == SlamState.INITIALISING  # no relative pose, no map
    assert first is not None and first <= 15 and len(xy) >= 0.9 * (120 - first)
    rmse, _, _ = ate_sim3(np.array(xy), np.array(gt))
    assert rmse < 0.03  # measured 0.003 m over 3.4 m


def test_free_ahead_is_the_near_obstacle_in_the_corridor_not_the_floor():
    """The search keeps off walls by what stands ahead of the robot, not by the floor or by
    what stands beside its path."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # looks along x
    rng = np.random.default_rng(0)
    floor = np.c_[rng.uniform(0.6, 1.5, 40), rng.uniform(-0.2, 0.2, 40), np.full(40, -0.45)]
    aside = np.c_[rng.uniform(0.8, 1.2, 30), rng.uniform(1.0, 1.5, 30), np.zeros(30)]  # 60 deg
    wall = np.c_[np.full(20, 3.0), rng.uniform(-0.5, 0.5, 20), rng.uniform(-0.1, 1.0, 20)]
    behind = np.c_[np.full(20, -2.0), rng.uniform(-1, 1, 20), np.zeros(20)]
    xyz = np.vstack([floor, aside, wall, behind]) / 2.0  # map units of 2 m
    frame = SlamFrame(0, SlamState.TRACKING, T, xyz, np.zeros((110, 2)), np.arange(110))
    assert free_ahead_m(frame, 2.0) == pytest.approx(3.0)
    assert free_ahead_m(frame, None) is None  # no metric scale yet
    chair = np.c_[rng.uniform(0.6, 0.7, 10), rng.uniform(-0.2, 0.2, 10), np.zeros(10)]
    near = SlamFrame(0, SlamState.TRACKING, T, np.vstack([xyz, chair / 2.0]),
                     np.zeros((120, 2)), np.arange(120))
    assert free_ahead_m(near, 2.0) < 0.8
    assert free_ahead_m(SlamFrame(0, SlamState.LOST, None, xyz, np.zeros((110, 2)),
                                  np.arange(110)), 2.0) is None
    # a laptop on the floor, 0.25 m high, 1 m ahead: below the camera's 0.15 m it is not seen,
    # above the floor's 0.15 m, with the camera's height known, it is
    laptop = np.c_[rng.uniform(1.0, 1.1, 10), rng.uniform(-0.15, 0.15, 10), np.full(10, -0.2)]
    low = SlamFrame(0, SlamState.TRACKING, T, np.vstack([xyz, laptop / 2.0]),
                    np.zeros((120, 2)), np.arange(120))
    assert free_ahead_m(low, 2.0) == pytest.approx(3.0)
    assert free_ahead_m(low, 2.0, camera_height_m=0.45) < 1.2
    assert free_ahead_m(frame, 2.0, camera_height_m=0.45) == pytest.approx(3.0)  # not the floor


def test_feature_balance_says_where_the_texture_is():
    """A blank wall on one side of the image, texture on the other: the frame says which side
    the features are on (the search turns toward them)."""
    cam = BagStreams(BAGS / 'lab_teach.mcap').camera
    rng = np.random.default_rng(1)
    texture = cv2.GaussianBlur(rng.integers(0, 255, (cam.height, cam.width), dtype=np.uint8),
                               (5, 5), 1.5)
    blank = np.full_like(texture, 128)
    half = cam.width // 2
    left = np.hstack([texture[:, :half], blank[:, half:]])
    right = np.hstack([blank[:, :half], texture[:, half:]])
    assert MonoSlam(cam).process(left, 0).feature_balance > 0.8
    assert MonoSlam(cam).process(right, 0).feature_balance < -0.8
    assert MonoSlam(cam).process(blank, 0).feature_balance == 0.0  # no features at all


def test_implausible_pnp_poses_are_rejected(teach_run):
    slam = teach_run.slam
    T = slam.T_cw.copy()
    centre = -T[:3, :3].T @ T[:3, 3]
    X = centre + 2.0 * T[2, :3] + np.random.default_rng(0).normal(0, 0.3, (50, 3))  # ahead
    assert slam._implausible(T, X, None) == ''
    assert slam._implausible(T, X, T) == ''
    tilted = T.copy()
    tilted[:3, :3] = cv2.Rodrigues(np.array([0.6, 0.0, 0.0]))[0] @ T[:3, :3]  # 34 deg pitch
    assert 'tilted' in slam._implausible(tilted, X, None)
    assert 'behind' in slam._implausible(T, centre - 2.0 * T[2, :3] + 0 * X, None)
    far = T.copy()
    far[:3, 3] -= T[:3, :3] @ (np.array([50.0, 0.0, 0.0]) * slam.median_depth)
    assert 'from the map' in slam._implausible(far, X + 50.0 * slam.median_depth *
                                               np.array([1.0, 0, 0]), None)
    assert 'jump' in slam._implausible(far, X + 50.0 * slam.median_depth *
                                       np.array([1.0, 0, 0]), T)
    nan = T.copy()
    nan[0, 3] = np.nan
    assert 'non-finite' in slam._implausible(nan, X, None)


def test_blur_and_saturation_do_not_break_it():
    cam, frames = _frames(BAGS / 'lab_fwd01.mcap')
    slam = MonoSlam(cam)
    for k, (t, g) in enumerate(frames):
        if 30 <= k < 34:
            g = cv2.GaussianBlur(g, (0, 0), 6)
        if k == 40:
            g = np.full_like(g, 255)
        out = slam.process(g, t)
        if out.T_map_cam is not None:
            assert np.isfinite(out.T_map_cam).all()
    assert slam.state in (SlamState.TRACKING, SlamState.RELOCALISED, SlamState.LOST)
    with pytest.raises(ValueError, match='gray'):
        slam.process(np.zeros((360, 640, 3), np.uint8), 10**12)


def test_odometry_scale_on_the_search_arc_is_measured_on_the_camera_path():
    """On an arc the camera, 0.10 m ahead of the base, travels further than the base: the
    odometry pose is moved to the camera before the metric scale is taken from it."""
    run = run_slam(BAGS / 'lab_fwd01.mcap')
    idx = run.tracked()
    true_xy = run.true_camera_xy()
    gt = np.array([true_xy[i] for i in idx])
    _, scale, _ = ate_sim3(run.positions()[:, :2], gt)
    # measured -0.2 %; with the base's x, y as the camera's it was -2.5 %
    assert run.slam.metric_scale == pytest.approx(scale, rel=0.012)
    slam = MonoSlam(BagStreams(BAGS / 'lab_fwd01.mcap').camera)
    gray = np.zeros((360, 640), np.uint8)
    slam.process(gray, 0, (1.0, 2.0, np.pi / 2))
    assert slam.last_odom == pytest.approx((1.0, 2.1))
    slam.process(gray, 1, (1.0, 2.0))  # (x, y): the camera's position already
    assert slam.last_odom == pytest.approx((1.0, 2.0))
    slam.process(gray, 2, (np.nan, 2.0, 0.0))  # not finite: unknown at this instant, and
    assert slam.last_odom is None and slam.last_base_odom is None  # nothing older stands in


def test_offline_cli_writes_tum(tmp_path, capsys):
    out = tmp_path / 't.tum'
    assert cli_main(['slam', '--bag', str(BAGS / 'lab_bwd01.mcap'), '--out', str(out),
                     '--json']) == 0
    rows = np.loadtxt(out)
    assert rows.shape[1] == 8 and len(rows) >= 55
    np.testing.assert_allclose(np.linalg.norm(rows[:, 4:], axis=1), 1.0, atol=1e-6)


def test_offline_cli_writes_base_link_trajectories_for_evo(tmp_path, capsys):
    """--base-out and --ground-truth: the estimated and the true base_link in TUM files, the
    base_link ATE as evo_ape -as computes it from those files (a camera estimate against
    base_link truth would differ by the camera's offset)."""
    import json
    from semantic_vtr.bench.trajectory import ate_sim3
    base, gt = tmp_path / 'base.tum', tmp_path / 'gt.tum'
    assert cli_main(['slam', '--bag', str(BAGS / 'lab_bwd01.mcap'), '--out',
                     str(tmp_path / 'cam.tum'), '--base-out', str(base), '--ground-truth',
                     str(gt), '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    e, g = np.loadtxt(base), np.loadtxt(gt)
    assert len(e) == len(g) == summary['tracked_frames']
    np.testing.assert_array_equal(e[:, 0], g[:, 0])
    rmse = ate_sim3(e[:, 1:4], g[:, 1:4])[0]
    assert abs(rmse - summary['ate_base_link_m']) < 1e-3 and rmse < 0.05
    evo_ape = Path(sys.executable).parent / 'evo_ape'
    if evo_ape.is_file():  # evo itself (requirements/test.txt), on the written files
        import re
        import subprocess
        out = subprocess.run([str(evo_ape), 'tum', str(gt), str(base), '-as'],
                             capture_output=True, text=True, timeout=120, cwd=tmp_path,
                             env=dict(os.environ, HOME=str(tmp_path), MPLBACKEND='Agg'))
        assert out.returncode == 0, out.stderr[-2000:]
        evo_rmse = float(re.search(r'rmse\s+([0-9.eE+-]+)', out.stdout).group(1))
        assert abs(evo_rmse - summary['ate_base_link_m']) < 1e-3, out.stdout


def test_node_over_dds_on_a_repeat_bag():
    got = replay_bag(BAGS / 'lab_fwd01.mcap',
                     {'slam/pose': 'geometry_msgs/msg/PoseStamped',
                      'slam/tracked_points': 'sensor_msgs/msg/PointCloud2',
                      'slam/status': 'diagnostic_msgs/msg/DiagnosticArray'},
                     nodes=[lambda ctx: SlamFrontendNode(context=ctx, parameter_overrides=[
                         Parameter('image_transport', value='compressed')])],
                     topics=['/camera/image_raw/compressed', '/camera/camera_info', '/odom'],
                     rate=0.5, timeout_s=45.0)
    # Half rate: this test checks the node's DDS interface, not real-time speed on a loaded CI
    # machine (at full rate a busy machine drops frames from the sensor-QoS queue, and the larger
    # motion between the frames left can lose tracking for a while).
    poses = [m.msg for m in got if m.topic == 'slam/pose']
    clouds = [m.msg for m in got if m.topic == 'slam/tracked_points']
    status = [m.msg.status[0] for m in got if m.topic == 'slam/status']
    assert len(poses) >= 30  # 58 frames after initialising; a slow keyframe may drop some
    assert all(p.header.frame_id == 'slam_map' for p in poses)
    stamps = [cv.stamp_to_ns(p.header.stamp) for p in poses]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    xyz, uv, ids = cv.cloud_to_tracked_points(clouds[-1])
    assert len(ids) > 50
    assert any(s.message.startswith('TRACKING') for s in status)
    # once odometry gave the scale: how far the robot could drive on, in metres
    free = [float(kv.value) for s in status for kv in s.values if kv.key == 'free_ahead_m']
    assert free and all(0.2 < d < 10.0 for d in free)


def test_node_bad_input(ros_context):
    node = SlamFrontendNode(context=ros_context)
    try:
        img = cv.numpy_to_image(np.zeros((360, 640, 3), np.uint8), 'bgr8', 1_000, 'cam')
        node._on_image(img)  # no camera_info yet
        assert node.dropped == 1 and node.stage.slam is None
        info = cv.camera_to_camera_info(cv.camera_info_to_camera(
            cv.camera_to_camera_info(BagStreams(BAGS / 'lab_fwd01.mcap').camera)))
        bad_info = cv.camera_to_camera_info(BagStreams(BAGS / 'lab_fwd01.mcap').camera)
        bad_info.k = [0.0] * 9
        node._on_info(bad_info)  # zero focal length: reported, ignored
        assert node.stage.slam is None
        node._on_info(info)
        assert node.stage.slam is not None
        yuv = Image(height=360, width=640, encoding='yuv422', step=1280)
        yuv.data = bytes(360 * 1280)
        node._on_image(yuv)
        assert node.dropped == 2
        node._on_image(img)
        node._on_image(img)  # the same stamp again
        assert node.dropped == 3 and node.frames == 1
        small = cv.numpy_to_image(np.zeros((100, 100, 3), np.uint8), 'bgr8', 5_000, 'cam')
        node._on_image(small)
        assert node.dropped == 4
        for k in range(5):  # blank frames: no crash, no pose
            node._on_image(cv.numpy_to_image(np.zeros((360, 640), np.uint8), 'mono8',
                                             10_000 + k, 'cam'))
        assert node.last is not None and node.last.frame.T_map_cam is None
    finally:
        node.destroy_node()


def test_distorted_camera_is_undistorted():
    """A camera with radial distortion: images are remapped and tracking still works."""
    from semantic_vtr.core.camera import PinholeCamera
    cam, frames = _frames(BAGS / 'lab_bwd01.mcap', 40)
    dist = (-0.12, 0.03, 0.0, 0.0, 0.0)
    distorted_cam = PinholeCamera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy,
                                  'plumb_bob', dist)
    # distort the rendered (ideal) images with the inverse mapping of the model
    h, w = cam.height, cam.width
    grid = np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(grid.astype(np.float32), cam.K, np.array(dist), P=cam.K)
    mx, my = ideal.reshape(h, w, 2)[..., 0], ideal.reshape(h, w, 2)[..., 1]
    slam = MonoSlam(distorted_cam)
    assert slam._undistort_maps is not None
    states = []
    for t, g in frames:
        d = cv2.remap(g, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR)
        states.append(slam.process(d, t).state)
    assert states[-1] == SlamState.TRACKING


def test_a_keyframe_adjustment_in_the_background_leaves_the_track_as_inline(monkeypatch):
    """With ``keyframe_adjustment: background`` the next frames are tracked while a keyframe's
    bundle adjustment runs (here made 0.3 s slow, so that several are: the correction path),
    and its result is applied later with the current pose moved by the keyframe's correction:
    the same frames tracked, the same keyframes, the path close to the inline run's (a
    frame's wait for the adjustment is what it saves, not accuracy)."""
    import time
    from semantic_vtr.core.engine import SlamStage, SlamStageConfig
    from semantic_vtr.core.slam import frontend
    inline = run_slam(BAGS / 'lab_fwd04.mcap')
    real = frontend.bundle_adjust

    def slow(*args, **kwargs):
        time.sleep(0.3)
        return real(*args, **kwargs)
    monkeypatch.setattr(frontend, 'bundle_adjust', slow)
    streams = BagStreams(BAGS / 'lab_fwd04.mcap')
    stage = SlamStage(SlamStageConfig(keyframe_adjustment='background'), streams.camera)
    poses, published = [], 0
    for fr in streams.frames():
        step = stage.process(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY), fr.stamp_ns,
                             fr.odom)
        poses.append(step.frame.T_map_cam)
        published += stage.finish() is not None
    slam = stage.slam
    assert slam.late_adjustments >= 3  # frames were tracked while adjustments ran
    assert published >= 3 and published <= len(slam.keyframes)
    assert [p is None for p in poses] == [f.T_map_cam is None for f in inline.frames]
    assert abs(len(slam.keyframes) - len(inline.slam.keyframes)) <= 2  # (a decision later)
    d = [np.linalg.norm(p[:3, 3] - f.T_map_cam[:3, 3]) * inline.slam.metric_scale
         for p, f in zip(poses, inline.frames) if p is not None]
    print(f'background vs inline: median {np.median(d):.4f} m, max {max(d):.4f} m')
    assert np.median(d) < 0.02 and max(d) < 0.06
    assert slam.metric_scale == pytest.approx(inline.slam.metric_scale, rel=0.02)
