"""The stages of core/engine: the rules the nodes and the in-process pipeline share."""
from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from semantic_vtr import conversions as cv
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.coverage import route_coverage
from semantic_vtr.core.engine import (FollowingStage, FollowingStageConfig, LocalizationStage,
                                      MappingStage, MappingStageConfig, repeat_configs,
                                      RepeatConfigs, RepeatEngine, SlamStage)
from semantic_vtr.core.follower import FollowerState
from semantic_vtr.core.geometry import pose_as_sent, quat_from_matrix
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.schemas import DetectionArray, MapObject, SemanticMapMessage
from semantic_vtr.core.teach_map import Keyframe, TeachMap

CAM = PinholeCamera(640, 360, 264.5, 264.5, 319.5, 179.5)
LOOK_X = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # optical z along +x


def camera_at(x: float, y: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = LOOK_X
    T[:3, 3] = (x, y, 0.45)
    return T


def teach_map() -> TeachMap:
    rng = np.random.default_rng(3)
    labels = ['chair', 'tv', 'plant', 'chair', 'bottle', 'couch', 'tv', 'clock']
    objs = tuple(MapObject(i, lbl, 0, (float(rng.uniform(-4, 4)), float(rng.uniform(-3, 3)),
                                       float(rng.uniform(0, 1))))
                 for i, lbl in enumerate(labels))
    q = tuple(float(v) for v in quat_from_matrix(LOOK_X))
    kfs = tuple(Keyframe(k, (0.3 * k, 0.0, 0.45), q) for k in range(10))  # type: ignore[arg-type]
    return TeachMap(objects=objs, keyframes=kfs, camera=CAM, metric_scale=1.0)


def live_map(teach: TeachMap, stamp: int, shift: float = 0.0) -> SemanticMapMessage:
    """The teach objects seen from the repeat run, its frame shifted by ``shift`` in x."""
    return SemanticMapMessage(stamp, 'slam_map', tuple(
        MapObject(100 + o.id, o.label, 0, (o.position[0] - shift, o.position[1], o.position[2]))
        for o in teach.objects), metric_scale=1.0, extras={'scale_source': 'odometry'})


def test_a_pose_is_placed_with_an_earlier_frames_estimate_whatever_the_order():
    """The DDS graph may hand the relocaliser a frame's SLAM pose before or after that frame's
    live map; the pose lands in the teach map the same either way."""
    teach = teach_map()
    T = camera_at(1.0)
    results = []
    for pose_first in (True, False):
        stage = LocalizationStage(teach)
        assert stage.on_map(live_map(teach, 100, shift=0.5)).ok  # frame 100's map
        if pose_first:
            placed = stage.locate(T, 200)
            stage.on_map(live_map(teach, 200, shift=0.7))  # frame 200's map: a new estimate
        else:
            stage.on_map(live_map(teach, 200, shift=0.7))
            placed = stage.locate(T, 200)
        results.append(placed)
        later = stage.locate(T, 201)  # the next frame uses frame 200's estimate
        assert later[0, 3] == pytest.approx(1.7, abs=1e-6)
    np.testing.assert_array_equal(results[0], results[1])
    assert results[0][0, 3] == pytest.approx(1.5, abs=1e-6)  # frame 100's estimate
    assert LocalizationStage(teach).locate(T, 300) is None  # not relocalised yet


def test_a_map_relocalised_in_the_background_leaves_the_poses_placed_meanwhile():
    """``submit_map``: while a live map is relocalised in its thread, poses are placed at once
    with the estimate before it; its result, once collected, is on_map's; of the maps that
    come meanwhile only the newest waits; a new SLAM map voids the one under way."""
    import threading
    teach = teach_map()
    stage, inline = LocalizationStage(teach), LocalizationStage(teach)
    assert stage.on_map(live_map(teach, 100, shift=0.5)).ok
    inline.on_map(live_map(teach, 100, shift=0.5))
    gate, done, seen = threading.Event(), threading.Event(), []
    update = stage.relocalizer.update

    def held(objects, keyframes):  # the relocalisation, held until the test lets it go
        seen.append(len(objects.labels))
        assert gate.wait(10.0)
        return update(objects, keyframes)
    stage.relocalizer.update = held  # type: ignore[method-assign]
    stage.submit_map(live_map(teach, 200, shift=0.7), done.set)
    stage.submit_map(live_map(teach, 300, shift=0.8), done.set)  # waits ...
    stage.submit_map(live_map(teach, 400, shift=0.9), done.set)  # ... replaced by this one
    assert stage.collect() == []  # under way
    assert stage.locate(camera_at(1.0), 500)[0, 3] == pytest.approx(1.5, abs=1e-6)
    gate.set()
    assert done.wait(10.0)
    (live, result), = stage.collect()  # frame 200's, and frame 400's map started
    assert live.stamp_ns == 200
    np.testing.assert_array_equal(result.transform.translation,
                                  inline.on_map(live).transform.translation)
    assert stage.locate(camera_at(1.0), 500)[0, 3] == pytest.approx(1.7, abs=1e-6)
    stage._job[1].result(10.0)  # type: ignore[index]
    (live, _), = stage.collect()
    assert live.stamp_ns == 400 and stage.collect() == [] and len(seen) == 2
    gate.clear()
    stage.submit_map(live_map(teach, 600), done.set)
    threading.Timer(0.2, gate.set).start()
    assert stage.new_map(1)  # waits for the old map's relocalisation, and drops it
    assert stage.collect() == [] and stage.result is None
    assert stage.locate(camera_at(1.0), 700) is None


def test_the_live_maps_objects_are_placed_in_the_teach_map_through_the_fix():
    """The live map's objects (the relocaliser's live markers) are put through the estimate
    made from that map; none while it is no fix."""
    teach = teach_map()
    stage = LocalizationStage(teach)
    live = live_map(teach, 100, shift=0.5)
    assert stage.placed_objects(live) is None  # no estimate yet
    assert stage.on_map(live).ok
    np.testing.assert_allclose(stage.placed_objects(live),
                               [o.position for o in teach.objects], atol=1e-6)
    assert not stage.on_map(SemanticMapMessage(200, 'slam_map', ())).ok
    assert stage.placed_objects(live) is None


def test_a_new_slam_map_drops_the_prior_and_what_was_mapped():
    teach = teach_map()
    stage = LocalizationStage(teach)
    assert stage.on_map(live_map(teach, 1)).ok
    empty = SemanticMapMessage(2, 'slam_map', (), extras={'slam_map_id': 1})
    assert not stage.on_map(empty).ok
    assert stage.relocalizer.last is None and stage.locate(camera_at(0.0), 3) is None
    # told by SLAM's map id before a live map of the new map comes: nothing placed either
    assert stage.on_map(live_map(teach, 4)).ok and stage.locate(camera_at(0.0), 5) is not None
    assert stage.new_map(1) and not stage.new_map(1)
    assert stage.locate(camera_at(0.0), 5) is None and stage.result is None
    mapping = MappingStage(MappingStageConfig(), CAM)
    assert not mapping.new_map(0) and mapping.new_map(1) and mapping.slam_map_id == 1


def test_the_live_map_comes_on_a_cadence_of_image_stamps():
    mapping = MappingStage(MappingStageConfig(publish_hz=2.0), CAM)
    dets = DetectionArray(0, 'cam', 640, 360)
    empty = np.zeros((0, 3)), np.zeros((0, 2))
    due = [mapping.update(t, camera_at(0.0), *empty, dets) is not None
           for t in range(0, 2_000_000_001, 100_000_000)]  # 10 Hz for 2 s
    assert due == [k % 5 == 0 for k in range(21)]  # every 0.5 s of stamps, the first at once


def test_slam_refuses_frames_it_cannot_use():
    stage = SlamStage()
    assert 'camera_info' in stage.refuse(1, 640, 360)
    stage.set_camera(CAM)
    gray = np.full((360, 640), 128, np.uint8)
    step = stage.process(gray, 10, (0.0, 0.0, 0.0))
    assert not step.tracking and step.map_id == 0 and step.free_ahead_m is None
    assert 'out of order' in stage.refuse(10, 640, 360)
    assert 'does not match' in stage.refuse(20, 320, 180)
    assert stage.refuse(20, 640, 360) is None and stage.dropped == 3


def following() -> FollowingStage:
    stage = FollowingStage(FollowingStageConfig())
    stage.set_teach_scale(1.0)
    stage.set_route(np.array([camera_at(0.3 * k) for k in range(10)]))
    stage.on_relocalization('RELOCALISED')
    return stage


def test_the_follower_stops_on_a_pose_from_the_future_and_on_nan():
    stage = following()
    stage.on_pose(camera_at(0.0, -0.5), 1.0)
    assert stage.step(1.0).state == FollowerState.DRIVING
    stage.on_pose(camera_at(0.1, -0.5), 1000.0)  # stamped 999 s ahead of the clock
    c = stage.step(1.05)
    assert (c.linear_mps, c.angular_rps) == (0.0, 0.0) and 'future' in c.reason
    stage.on_pose(np.full((4, 4), np.nan), 1.1)
    c = stage.step(1.1)
    assert (c.linear_mps, c.angular_rps) == (0.0, 0.0) and c.state == FollowerState.STOPPED


def test_a_step_at_no_later_time_repeats_the_last_command():
    stage = following()
    stage.on_pose(camera_at(0.0, -0.5), 1.0)
    first = stage.step(1.0)
    stage.on_bumper(4)  # held for the next step that moves the clock on
    assert stage.step(1.0) is first and stage.bumper == 4
    assert stage.step(1.05).state == FollowerState.BUMPED and stage.bumper == 0


def test_the_route_and_the_poses_are_of_the_base_behind_the_camera():
    stage = following()
    mount = CameraMount()
    assert stage.follower is not None
    np.testing.assert_allclose(stage.follower.path.xy[0], [-mount.forward_m, 0.0], atol=1e-12)
    stage.on_pose(camera_at(1.0, 0.2), 2.0)
    assert stage.pose == pytest.approx((1.0 - mount.forward_m, 0.2, 0.0), abs=1e-12)
    with pytest.raises(ValueError):
        stage.set_route(np.array([camera_at(0.0)]))  # one pose is no route


def test_a_pose_is_carried_by_the_odometry_to_the_control_step():
    """At real time a pose is of an image 0.1-0.5 s old: the step acts on where the odometry
    says the base has gone since (here in a teach map of 2 m per unit, rotated 90 deg from the
    odometry's frame), and on the pose as it came where the odometry does not reach."""
    stage = following()
    stage.set_teach_scale(2.0)
    stage.on_pose(camera_at(1.0, 0.2), 5.0)
    base = stage.pose
    assert base is not None
    stage.on_odometry(4_900_000_000, 3.0, 1.0, math.pi / 2)  # facing +y in the odometry
    stage.on_odometry(5_000_000_000, 3.0, 1.0, math.pi / 2)
    stage.on_odometry(5_300_000_000, 3.0, 1.4, math.pi / 2 + 0.3)  # 0.4 m on, 0.3 rad left
    x, y, yaw = stage.pose_at(5.3)
    assert (x, y, yaw) == pytest.approx((base[0] + 0.2, base[1], 0.3), abs=1e-9)
    x, y, yaw = stage.pose_at(5.15)  # between two samples: half way
    assert (x, y, yaw) == pytest.approx((base[0] + 0.1, base[1], 0.15), abs=1e-9)
    assert stage.pose_at(5.6) == base  # the odometry has nothing that recent
    assert stage.pose_at(5.0) == base  # nothing to carry
    stage.on_pose(camera_at(1.0, 0.2), 4.0)  # older than any sample
    assert stage.pose_at(5.3) == stage.pose


def test_a_pose_is_carried_longer_than_the_odometry_history_spans():
    """The odometry at a pose's instant is kept with the pose once samples bracket it, so the
    final turn on the spot can go on on the odometry for longer than the history's 3 s; the
    step tells the follower that the pose was carried."""
    stage = following()
    stage.set_teach_scale(1.0)
    stage.on_pose(camera_at(1.0, 0.2), 5.0)
    base = stage.pose
    assert base is not None
    stage.on_odometry(4_950_000_000, 0.0, 0.0, 0.0)
    assert stage.carried_pose(5.2) == (base, False)  # nothing at 5.2 s yet
    stage.on_odometry(5_050_000_000, 0.0, 0.0, 0.0)
    for k in range(1, 101):  # 10 s turning on the spot at 0.1 rad/s
        stage.on_odometry(5_050_000_000 + k * 100_000_000, 0.0, 0.0, 0.01 * k)
        pose, carried = stage.carried_pose(5.05 + 0.1 * k)
        assert carried and pose == pytest.approx((base[0], base[1], base[2] + 0.01 * k))
    stage.on_pose(camera_at(1.0, 0.2), 15.0)  # a new pose: carried from its own instant
    p = stage.pose
    assert p is not None  # 15.0 s is half way from 0.99 to 1.0 rad: 0.005 rad to 15.05 s
    assert stage.carried_pose(15.05) == (pytest.approx((p[0], p[1], p[2] + 0.005)), True)


def test_repeat_configs_pick_the_system_and_the_mount_everywhere():
    mount = CameraMount(forward_m=0.2, height_m=0.3, pitch_rad=math.radians(5))
    cfg = repeat_configs(RepeatConfigs(), 'paper', 'backward', mount)
    assert cfg.localization.method == 'paper' and cfg.following.follower.controller == 'paper'
    assert cfg.following.follower.direction == 'backward' and cfg.mapping.mode == 'repeat'
    assert cfg.slam.slam.mount == cfg.mapping.mount == cfg.following.mount == mount
    with pytest.raises(ValueError, match='unknown system'):
        repeat_configs(RepeatConfigs(), 'odometry')


def test_poses_are_handed_on_as_a_message_carries_them():
    rng = np.random.default_rng(0)
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x, y, z, w = q
        T = np.eye(4)
        T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
        T[:3, 3] = rng.normal(size=3)
        sent = cv.pose_to_matrix(cv.pose_stamped(T, 0, 'm').pose)
        np.testing.assert_array_equal(pose_as_sent(T), sent)


def test_a_fix_of_low_confidence_is_not_acted_on():
    stage = following()  # relocalised with the default confidence of a baseline (1)
    stage.on_pose(camera_at(0.0, -0.5), 1.0)
    assert stage.step(1.0).state == FollowerState.DRIVING
    stage.on_relocalization('RELOCALISED', 0.2)  # below min_confidence (0.5): as no fix
    assert not stage.relocalised and stage.step(1.05).state != FollowerState.DRIVING
    stage.on_relocalization('RELOCALISED', 0.97)
    assert stage.relocalised


def test_a_search_hypothesis_is_carried_as_a_pose_is_and_only_while_fresh():
    """The hypothesis's base pose reaches the follower carried by the odometry to the step,
    within the follower's stale_timeout_s of its stamp; a NaN one is ignored (the last stays)."""
    stage = following()
    stage.set_teach_scale(1.0)
    assert stage.hypothesis_at(5.0) is None
    stage.on_hypothesis(camera_at(1.0, 0.2), 5.0)
    base = stage.hypothesis
    assert base is not None and stage.pose is None  # never a pose to follow
    stage.on_odometry(4_950_000_000, 0.0, 0.0, 0.0)
    stage.on_odometry(5_300_000_000, 0.35, 0.0, 0.0)
    x, y, yaw = stage.hypothesis_at(5.3)
    assert (x, y, yaw) == pytest.approx((base[0] + 0.3, base[1], base[2]), abs=1e-9)
    stale = stage.config.follower.stale_timeout_s
    assert stage.hypothesis_at(5.0 + stale + 0.01) is None
    bad = camera_at(1.0, 0.2)
    bad[0, 3] = math.nan
    stage.on_hypothesis(bad, 5.2)
    assert stage.hypothesis == base and stage.hypothesis_stamp_s == 5.0
    # stamped ahead of the clock by more than the follower trusts a pose: not used
    ahead = stage.config.follower.max_future_s
    stage.on_hypothesis(camera_at(1.0, 0.2), 5.0 + ahead + 0.05)
    assert stage.hypothesis_at(5.0) is None
    assert stage.hypothesis_at(5.1) is not None


def test_the_search_trips_go_to_the_keyframes_the_teach_map_relocalises_from():
    """The localisation stage says from which teach keyframes a fix is possible (the
    coverage with its own thresholds); the following stage places the base behind each such
    camera as it does the route's, and the in-process engine hands the one to the other as
    the relocalizer's latched vtr/teach_path_relocalisable does."""
    teach = teach_map()
    stage = LocalizationStage(teach)
    covered = stage.relocalisable_keyframes()
    cov = route_coverage(teach, stage.config.robust)
    np.testing.assert_array_equal(covered, np.flatnonzero(cov.covered))
    assert LocalizationStage(replace(teach, metric_scale=None)).relocalisable_keyframes() is None
    engine = RepeatEngine(teach, detector=None, camera=CAM)  # type: ignore[arg-type]
    assert engine.following.follower is not None
    np.testing.assert_allclose(engine.following.follower.trip_targets[:, :2],
                               engine.following.follower.path.xy[covered], atol=1e-12)
    f = following()
    assert f.follower is not None and f.follower.trip_targets is None  # not known: any keyframe
    f.set_trip_targets(np.array([camera_at(0.6), camera_at(1.2, 0.5)]))
    mount = CameraMount()
    np.testing.assert_allclose(f.follower.trip_targets,
                               [[0.6 - mount.forward_m, 0.0, 0.0],
                                [1.2 - mount.forward_m, 0.5, 0.0]], atol=1e-12)
    f.set_teach_scale(0.5)  # rebuilt with the scale: the offset in teach units
    np.testing.assert_allclose(f.follower.trip_targets[:, 0],
                               [0.6 - 2 * mount.forward_m, 1.2 - 2 * mount.forward_m], atol=1e-12)
    with pytest.raises(ValueError):
        f.set_trip_targets(np.full((1, 4, 4), np.nan))
    f.set_trip_targets(np.zeros((0, 4, 4)))
    assert f.follower.trip_targets.shape == (0, 3)  # nowhere: no trips
