"""The simulated world: Kobuki kinematics, odometry, determinism, camera model, boxes, recall."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from semantic_vtr.sim.robot import KobukiBase, WheelOdometry
from semantic_vtr.sim.scenario import load_scenario, RobotConfig
from semantic_vtr.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def short():
    return load_scenario(REPO / 'config' / 'scenario_short.yaml')


@pytest.fixture(scope='module')
def world(short):
    from semantic_vtr.sim.world import SimWorld
    w = SimWorld(short)
    yield w
    w.close()


def test_kinematics_limits_and_acceleration():
    cfg = RobotConfig()
    base = KobukiBase(cfg)
    base.command(2.0, 10.0, now_s=0.0)
    assert base.target(0.0) == (pytest.approx(0.7), pytest.approx(math.pi))
    base.step(0.01, 0.0)
    assert base.state.v == pytest.approx(cfg.max_linear_accel * 0.01)
    assert base.state.w == pytest.approx(cfg.max_angular_accel * 0.01)
    t = 0.0
    for _ in range(100):
        base.command(2.0, 10.0, t)
        base.step(0.01, t)
        t += 0.01
    assert base.state.v == pytest.approx(0.7) and base.state.w == pytest.approx(math.pi)


def test_exact_arc_integration():
    base = KobukiBase(RobotConfig(max_linear_accel=1e9, max_angular_accel=1e9))
    t = 0.0
    # a quarter circle of radius 1 m: v = 0.5 m/s, w = 0.5 rad/s for pi seconds
    while t < math.pi - 1e-9:
        base.command(0.5, 0.5, t)
        base.step(0.001, t)
        t += 0.001
    assert base.state.x == pytest.approx(1.0, abs=2e-3)
    assert base.state.y == pytest.approx(1.0, abs=2e-3)
    assert base.state.yaw == pytest.approx(math.pi / 2, abs=2e-3)


def test_cmd_vel_timeout_stops_the_base():
    cfg = RobotConfig()
    base = KobukiBase(cfg)
    base.command(0.3, 0.0, now_s=0.0)
    t = 0.0
    while t < 0.5:
        base.step(0.01, t)
        t += 0.01
    assert base.state.v == pytest.approx(0.3)
    while t < 2.0:  # no new command: stop after 0.6 s
        base.step(0.01, t)
        t += 0.01
    assert base.state.v == 0.0
    base.command(float('nan'), 1.0, now_s=t)
    assert base.target(t) == (0.0, 0.0)


def test_odometry_noise_statistics():
    cfg = RobotConfig(odom_linear_noise=0.05, odom_angular_noise=0.0, odom_linear_scale=1.02,
                      odom_angular_bias_rps=0.01)
    odom = WheelOdometry(cfg, seed=3)
    speeds = []
    for _ in range(20000):
        odom.update(0.5, 0.0, 0.01)
        speeds.append(odom.v)
    speeds = np.array(speeds)
    assert speeds.mean() == pytest.approx(0.5 * 1.02, rel=2e-3)
    assert speeds.std() == pytest.approx(0.5 * 1.02 * 0.05, rel=0.05)
    # a 100 m straight line: 2 % too long, and the bias turns it by 2 rad
    assert odom.yaw == pytest.approx(20000 * 0.01 * 0.01, abs=0.05)
    assert math.hypot(odom.x, odom.y) < 100 * 1.02


def test_scenario_validation(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text((REPO / 'config' / 'scenario_short.yaml').read_text().replace(
        'x:  2.0, y: -1.6', 'x:  9.0, y: -1.6'))
    with pytest.raises(ConfigError, match='outside the room'):
        load_scenario(bad)
    with pytest.raises(ConfigError, match='cannot read'):
        load_scenario(tmp_path / 'none.yaml')


def test_lab_scenario_follows_the_protocol():
    lab = load_scenario(REPO / 'config' / 'scenario_lab.yaml')
    assert 15 <= len(lab.objects) <= 25
    assert 6.0 <= lab.teach_path_length <= 10.0
    assert len(lab.forward_starts) == 10 and len(lab.backward_starts) == 7
    assert len(lab.moved_objects) == 5
    from semantic_vtr.sim.assets import load_model_specs
    specs = load_model_specs(REPO / 'config' / 'sim_models.yaml')
    labels = [specs[o.model].label for o in lab.objects]
    assert max(labels.count(lbl) for lbl in set(labels)) >= 3  # repeated labels
    # dense teach path with its direction of travel
    wp = np.array(lab.teach_waypoints)
    pts, dirs = [], []
    for a, b in zip(wp[:-1], wp[1:]):
        for t in np.linspace(0, 1, 50, endpoint=False):
            pts.append(a + t * (b - a))
            dirs.append(math.atan2(*(b - a)[::-1]))
    pts, dirs = np.array(pts), np.array(dirs)
    large = 0
    for s, reverse in [(s, False) for s in lab.forward_starts] + \
            [(s, True) for s in lab.backward_starts]:
        d = np.linalg.norm(pts - [s.x, s.y], axis=1)
        assert 0.5 <= d.min() <= 4.0, s
        travel = dirs[np.argmin(d)] + (math.pi if reverse else 0.0)
        diff = abs((s.yaw_rad - travel + math.pi) % (2 * math.pi) - math.pi)
        large += diff > math.pi / 2
    assert large >= 12  # most of the 17 starts face more than 90 deg away, as in the paper


def test_determinism(short):
    from semantic_vtr.sim.simulator import Simulator
    runs = []
    for _ in range(2):
        sim = Simulator(short, start=(-1.0, 0.0, 0.0), seed=5, ground_truth=False)
        frames = []
        for k in range(4):
            sim.command(0.3, 0.2)
            frames.append(sim.advance_to_next_frame())
        runs.append(frames)
        sim.close()
    for a, b in zip(*runs):
        assert a.stamp_ns == b.stamp_ns
        assert a.true_pose == b.true_pose
        assert a.odometry == b.odometry
        np.testing.assert_array_equal(a.image_bgr, b.image_bgr)


def test_camera_model_and_boxes_match_projected_geometry(world):
    """Project every mesh vertex of each fully visible object with the published pinhole model:
    its extent matches the segmentation box within 2 px."""
    from semantic_vtr.conversions import camera_info_to_camera, camera_to_camera_info
    cam = camera_info_to_camera(camera_to_camera_info(world.camera))  # through CameraInfo
    checked = 0
    for pose in [(-1.0, 0.0, 0.0), (0.0, 0.5, 0.6), (0.5, -0.3, -0.5), (-0.5, 0.0, 2.9)]:
        world.set_robot_pose(*pose)
        T_cam_world = np.linalg.inv(world.T_world_cam())
        for b in world.ground_truth_boxes():
            if b.truncated:
                continue
            alone = world.silhouette_pixels([b.object_index])[b.object_index]
            if b.pixels < alone:  # partly occluded: its box is smaller than the projection
                continue
            v = world.object_vertices(b.object_index)
            pc = v @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
            uv = cam.project(pc)
            assert np.isfinite(uv).all()
            lo, hi = uv.min(axis=0), uv.max(axis=0)
            np.testing.assert_allclose([b.x_min, b.y_min], lo, atol=2.0)
            np.testing.assert_allclose([b.x_max, b.y_max], hi + 1.0, atol=2.0)
            checked += 1
    assert checked >= 4


def test_detector_recall_on_rendered_views(short, world, shared_dir):
    from semantic_vtr.bench.sim_bench import detector_recall, sample_free_poses
    from semantic_vtr.core.detector import Detector, DetectorConfig, load_class_names
    det = Detector(DetectorConfig(str(shared_dir / 'models' / 'yolox_nano' / 'yolox_nano.onnx'),
                                  class_names=load_class_names(REPO / 'config' / 'coco80.txt')))
    res = detector_recall(world, det, sample_free_poses(short, 40, seed=4))
    assert res['clean_boxes'] >= 30
    # the benchmark (150 views of the lab) measures >= 70 %; 40 views: allow sampling noise
    assert res['recall_clean'] >= 0.6, res
    assert res['precision'] >= 0.6, res


def test_the_base_cannot_drive_through_a_wall_and_its_bumper_says_where():
    """The short room's east wall (x = 4 m, here at y = 1.2 m): driving at it the base stops
    a radius short, odometry stops with it (the wheels stall), the centre bumper is pressed
    and one contact is counted; turning in place there is allowed, and backing away is free."""
    from semantic_vtr.sim.contacts import BUMPER_CENTRE, BUMPER_LEFT, BUMPER_RIGHT, Footprints
    from semantic_vtr.sim.simulator import Simulator
    sc = load_scenario(REPO / 'config' / 'scenario_short.yaml')
    hx = sc.room_size[0] / 2.0
    sim = Simulator(sc, start=(hx - 0.6, 1.2, 0.0), ground_truth=False)
    try:
        pressed = 0
        for _ in range(30):  # 3 s at 0.3 m/s would take it 0.9 m: 0.3 m past the wall
            sim.command(0.3, 0.0)
            pressed |= sim.advance_to_next_frame().bumper
        x_stop = sim.state.x
        assert hx - 0.175 - 0.01 < x_stop < hx - 0.175 and pressed == BUMPER_CENTRE
        assert sim.contact_events == 1 and sim.min_clearance_m > 0.17
        # where it began: 0.42 m from the start, so "near the start" at 0.5 m, not at 0.4 m
        assert sim.contact_xy[0][0] == pytest.approx(x_stop, abs=0.01)
        assert sim.contacts_beyond((hx - 0.6, 1.2), 0.5) == 0
        assert sim.contacts_beyond((hx - 0.6, 1.2), 0.4) == 1
        assert sim.odom.x < hx - 0.6 + 0.45 * 1.05  # it measured the 0.42 m it drove, no more
        for _ in range(3):
            sim.command(0.0, 1.0)
            sim.advance_to_next_frame()
        assert sim.state.yaw > 0.1 and sim.state.x == pytest.approx(x_stop)
        for _ in range(10):
            sim.command(-0.2, 0.0)
            sim.advance_to_next_frame()
        assert sim.state.x < x_stop - 0.1
    finally:
        sim.close()
    fp = Footprints.of_room(sc.room_size)
    assert fp.bumper(hx - 0.1, 0.0, math.pi / 2, 0.175) == BUMPER_RIGHT
    assert fp.bumper(hx - 0.1, 0.0, -math.pi / 2, 0.175) == BUMPER_LEFT
    assert fp.bumper(hx - 0.1, 0.0, math.pi, 0.175) == 0  # behind: no rear bumper


def test_objects_touch_by_their_low_footprint_and_no_protocol_start_is_inside_one():
    """A plant is touched by its pot and lowest leaves, not by its crown's bounding box; every
    start of the lab's protocol leaves the base clear of every wall, prop and object."""
    from semantic_vtr.io.sim_recorder import plan_runs
    from semantic_vtr.sim.contacts import Footprints
    from semantic_vtr.sim.world import SimWorld
    lab = load_scenario(REPO / 'config' / 'scenario_lab.yaml')
    w = SimWorld(lab, segmentation=False)
    try:
        low = w.model_footprints(lab.robot.height_m)
        box = {o.model: w.models[o.model].size_m for o in lab.objects}
    finally:
        w.close()
    x0, x1, y0, y1 = low['plant']
    assert (x1 - x0) * (y1 - y0) < 0.5 * box['plant'][0] * box['plant'][1]
    assert 'wall_flat_tv' not in low  # the TVs hang on the walls above the robot
    for run in plan_runs(lab):
        fp = Footprints.of_scenario(lab.with_moved_objects() if run.moved else lab, low)
        name, d = fp.nearest(run.start[0], run.start[1])
        assert d > lab.robot.radius_m + 0.04, (run.name, name, d)  # 4 cm clear at least


@pytest.mark.parametrize('corner_deg', [30, 90, 120, 150])
def test_the_teach_operator_takes_corners_up_to_150_degrees(corner_deg):
    """A zig-zag of six corners driven by the operator's commands (unicycle kinematics):
    at sharp corners the look-ahead point used to fall on the robot, which then turned in place
    until the time limit (120 deg: stuck 2.6 m into a 14 m route)."""
    from semantic_vtr.sim.operator import WaypointOperator
    pts, heading = [(0.0, 0.0)], 0.0
    for k in range(7):
        x, y = pts[-1]
        pts.append((x + 2.0 * math.cos(heading), y + 2.0 * math.sin(heading)))
        heading += math.radians(corner_deg) * (1 if k % 2 == 0 else -1)
    op = WaypointOperator(np.array(pts))
    x, y, yaw, t, dt = 0.0, 0.0, 0.0, 0.0, 0.05
    while t < 120.0 and not op.done:
        v, w = op.command(x, y, yaw)
        x, y, yaw, t = x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw + w * dt, t + dt
    assert op.done, f'stuck at ({x:.2f}, {y:.2f}) after {t:.0f} s'
    assert t < 60.0 and math.hypot(x - pts[-1][0], y - pts[-1][1]) < 0.1


def test_a_teach_drive_that_does_not_finish_is_an_error_and_leaves_no_bag(short, tmp_path):
    from semantic_vtr.io.sim_recorder import plan_runs, record_run
    teach = plan_runs(short, ['teach'])[0]
    out = tmp_path / 'teach.mcap'
    with pytest.raises(ConfigError, match='did not reach the end of its route'):
        record_run(short, teach, out, max_duration_s=2.0)
    assert not out.exists()


def test_a_furniture_model_is_converted_whole_or_not_at_all(tmp_path, caplog):
    """The asset cache holds complete conversions only: a half-written one (an interrupted
    run) is converted again, the conversion is renamed in when complete (no temporary left),
    and a conversion another process installed meanwhile is kept (ours dropped)."""
    import logging
    from semantic_vtr.share import config_path
    from semantic_vtr.sim import assets
    if not (assets.FURNITURE_DIR / 'BlendSwap-CC-0.sh3f').is_file():
        pytest.skip('sweethome3d-furniture not installed (make setup installs it)')
    specs = assets.load_model_specs(config_path('sim_models.yaml'))
    half = tmp_path / 'assets' / 'chair'
    half.mkdir(parents=True)
    (half / 'part0.obj').write_text('v 0 0')  # interrupted: no manifest
    with caplog.at_level(logging.INFO, logger='semantic_vtr.sim.assets'):
        got = assets.ensure_assets(specs, tmp_path, ['chair'])['chair']
    assert 'converting furniture model chair' in caplog.text
    assert got.directory == half and (half / 'manifest.json').is_file()
    assert all((half / p['mesh']).stat().st_size > 1000 for p in got.parts)
    assert sorted(p.name for p in (tmp_path / 'assets').iterdir()) == ['chair']
    caplog.clear()
    with caplog.at_level(logging.INFO, logger='semantic_vtr.sim.assets'):
        assert assets.ensure_assets(specs, tmp_path, ['chair'])['chair'] == got
    assert 'converting' not in caplog.text  # read from the cache
    theirs = tmp_path / 'assets' / '.chair.other.tmp'
    assets.convert_model(specs['chair'], theirs)
    assets._install(theirs, half)  # a complete conversion is already there: ours is dropped
    assert not theirs.exists() and assets._cached(half) is not None
