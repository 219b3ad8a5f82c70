"""Bag regression and the closed loop: the committed teach bag -> teach map (against the
scenario's ground truth), then one short closed-loop repeat in the simulator from it."""
from __future__ import annotations

from pathlib import Path

import pytest

from semantic_vtr.bench.mapping_bench import (evaluate_map, ground_truth_objects, seen_objects,
                                              sighting_errors)
from semantic_vtr.core.engine.detection_stage import make_detector
from semantic_vtr.io.offline_teach import teach_from_bag
from semantic_vtr.io.sim_recorder import plan_runs
from semantic_vtr.pipeline.repeat import run_repeat
from semantic_vtr.core.detector import default_model_path
from semantic_vtr.share import config_path
from semantic_vtr.sim.scenario import load_scenario, taught_route_goals

TEACH_BAG = Path(__file__).resolve().parents[1] / 'bags' / 'lab_teach.mcap'


@pytest.fixture(scope='module')
def scenario():
    return load_scenario(config_path('scenario_lab.yaml'))


@pytest.fixture(scope='module')
def teach(scenario):
    if not default_model_path().is_file():  # the teach map needs the detector's weights
        pytest.skip(f'detector model {default_model_path()} not present (../shared/models)')
    return teach_from_bag(TEACH_BAG, image_features_every=5, keep_sightings=True)


def test_teach_bag_regression_map_against_the_scenario_ground_truth(scenario, teach):
    """The default detector (3 tiles besides the whole image): 12 matched, median 0.062 m, 5
    chairs, 9 spurious landmarks (a bed, paintings taken for TVs, vases, a cup, two chairs of 3
    sightings: what tiles cost, docs/benchmarks.md session 15); the whole image alone (the
    mapper with few false boxes): 11 matched, median 0.084 m, 1 spurious."""
    gt = ground_truth_objects(scenario)
    seen = seen_objects(scenario, TEACH_BAG, gt)
    row = evaluate_map(teach, gt, seen)
    assert row['matched'] >= 9
    assert row['median_position_error_m'] <= 0.15
    assert row['spurious_landmarks'] <= 12
    assert row['distinct_chairs_mapped'] >= 4
    whole = evaluate_map(teach_from_bag(TEACH_BAG, make_detector(tiles=0)), gt, seen)
    assert whole['matched'] >= 8 and whole['median_position_error_m'] <= 0.22
    assert whole['spurious_landmarks'] <= 2


def test_the_lifting_is_scored_sighting_by_sighting(scenario, teach):
    """`bench mapping`'s sightings block: each lifted box against the object its ground-truth
    box shows, by lifting and range; near the camera the ground contact is close (0.095 m,
    range ratio 1.02 in docs/benchmarks.md)."""
    assert teach.sightings and all(len(s) == 3 for s in teach.sightings)
    out = sighting_errors(scenario, teach, scenario.camera.height_m)
    near = out['ground_contact']['0-3 m']
    assert near['sightings'] >= 20
    assert near['median_error_m'] < 0.2 and 0.9 < near['median_range_ratio'] < 1.15


def test_short_closed_loop_repeat_ends_at_the_goal(scenario, teach):
    """fwd04: 2.1 m from the route's end, facing 160 deg away; camera -> SLAM + YOLOX-Nano ->
    mapper -> relocaliser -> follower -> the simulated Kobuki, bounded to 60 s of sim time."""
    goal = taught_route_goals(teach.teach_map.metadata)
    spec = {r.name: r for r in plan_runs(scenario)}['fwd04']
    res = run_repeat(scenario, teach.teach_map, make_detector(), spec.start,
                     goal['forward'], 'forward', max_time_s=60.0)
    assert res.final_state == 'ARRIVED', res.to_dict()
    assert res.end_error_m < 0.3 and res.heading_error_deg < 10.0, res.to_dict()
    assert res.relocalised_after_s is not None and res.relocalised_after_s < 20.0


@pytest.mark.parametrize('system', ['odometry', 'orb_images'])
def test_the_baselines_run_the_closed_loop(scenario, teach, system):
    """`bench repeat --systems odometry|orb_images`: a baseline drives the follower from its
    own poses and its run is scored as the others are (sessions 23-26 crashed here on the
    engine's SLAM step, which a baseline has not)."""
    from semantic_vtr.core.follower import FollowerState
    from semantic_vtr.core.image_relocalization import ImageRelocalizer
    from semantic_vtr.io.bag_sources import BagStreams
    goal = taught_route_goals(teach.teach_map.metadata)
    spec = {r.name: r for r in plan_runs(scenario)}['fwd04']
    reloc = ImageRelocalizer(BagStreams(TEACH_BAG).camera, teach.image_keyframes)
    res = run_repeat(scenario, teach.teach_map, make_detector(), spec.start, goal['forward'],
                     'forward', system=system, max_time_s=3.0, image_reloc=reloc)
    assert res.duration_s == pytest.approx(3.0, abs=0.2) and res.repeat_map_id == 0
    assert res.final_state in {s.value for s in FollowerState}, res.to_dict()
    assert len(res.trajectory) >= 25


def test_live_repeat_graph_over_dds_arrives(teach, tmp_path):
    """The bringup, as a user runs it (`semantic-vtr repeat --sim --lockstep`, in a process of
    its own on a private ROS domain): turtlebot_sim + slam_frontend + detector +
    semantic_mapper + relocalizer + path_follower over DDS, parameters from config/, sim time,
    in lockstep: the simulator steps a frame when the graph has answered the last, so the
    outcome does not depend on the machine's load. Recorded (`--record`), its bag opens in
    every reader and has the REP-105 tree map -> odom -> base_link -> camera_optical_frame,
    the live map's objects as vision_msgs, the robot's TF pose at the end where its metric
    route (vtr/route) ends."""
    import json
    import math
    import sys
    sys.path.insert(0, str(Path(__file__).parent))
    from bag_readers import decoded_by_every_reader
    from semantic_vtr.io.bag import BagReader, deserialize
    from semantic_vtr.io.tf_tree import read_tf_tree
    import os
    import subprocess
    from semantic_vtr.testing import unique_domain_id
    path = teach.teach_map.save(tmp_path / 'teach.json')
    env = dict(os.environ, ROS_DOMAIN_ID=str(unique_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run([sys.executable, '-m', 'semantic_vtr.cli.main', 'repeat', '--map',
                           str(path), '--direction', 'forward', '--sim', '--start', 'fwd04',
                           '--lockstep', '--timeout', '400', '--record',
                           str(tmp_path / 'run.mcap')],
                          capture_output=True, text=True, timeout=520, env=env)
    out = proc.stdout
    summary = json.loads(out[out.index('\n{') + 1:]) if '\n{' in out else {}
    assert proc.returncode == 0, (summary, proc.stderr[-2000:])
    assert summary['ended'] == 'ARRIVED', summary
    assert summary['distance_to_route_end_m'] < 0.15, summary
    assert summary['relocalisation'].startswith('RELOCALISED'), summary
    counts = decoded_by_every_reader(tmp_path / 'run.mcap')
    assert counts['mcap_ros2'] == counts['rosbags'] == counts['semantic_vtr'] > 100, counts
    tree = read_tf_tree(tmp_path / 'run.mcap')
    assert tree.chain('camera_optical_frame') == ['map', 'odom', 'base_link',
                                                  'camera_optical_frame'], tree.format()
    assert tree.chain('slam_map') == ['map', 'slam_map'] and not tree.conflicts
    live = [deserialize(m) for m in BagReader(tmp_path / 'run.mcap').messages(
        ['/semantic_map/objects'])]  # the live map as vision_msgs, in SLAM units
    assert live and live[-1].header.frame_id == 'slam_map' and len(live[-1].detections) >= 4
    assert all(d.results[0].hypothesis.class_id for d in live[-1].detections)
    route = [deserialize(m) for m in BagReader(tmp_path / 'run.mcap').messages(['/vtr/route'])]
    end = route[-1].poses[-1].pose.position
    T = tree.lookup('map', 'base_link')
    assert math.hypot(T[0, 3] - end.x, T[1, 3] - end.y) < 0.25, (T[:3, 3], end)
    from semantic_vtr.cli.main import main as cli_main
    assert cli_main(['bag', 'tf', str(tmp_path / 'run.mcap'), '--lookup', 'map', 'base_link',
                     '--json']) == 0
    assert cli_main(['bag', 'plot', str(tmp_path / 'run.mcap'), '--out',
                     str(tmp_path / 'run.png')]) == 0 and (tmp_path / 'run.png').stat().st_size


def test_the_node_graph_in_lockstep_is_the_in_process_engine(scenario, teach, tmp_path):
    """One engine: the DDS graph in lockstep and the in-process pipeline (the same stages,
    the same order) drive the robot identically, bit for bit, from bwd01 through its search,
    its first fix and the drive toward the route."""
    import numpy as np
    from semantic_vtr.bringup.graph import GraphSpec
    from semantic_vtr.bringup.lockstep import LockstepGraph
    from semantic_vtr.core.engine import repeat_configs, RepeatEngine
    from semantic_vtr.core.follower import Command, FollowerState
    from semantic_vtr.pipeline.repeat import closed_loop_frame, node_configs
    from semantic_vtr.sim.simulator import Simulator
    from semantic_vtr.testing import isolated_context
    frames = 110
    spec = {r.name: r for r in plan_runs(scenario)}['bwd01']
    path = str(teach.teach_map.save(tmp_path / 'teach.json'))
    sim = Simulator(scenario, start=spec.start, ground_truth=False)
    engine = RepeatEngine(teach.teach_map, make_detector(), sim.camera, repeat_configs(
        node_configs(), 'semantic_vtr', 'backward', scenario.camera.mount))
    in_process, tick, fixed = [], sim.time_ns, False
    cmd = Command(0.0, 0.0, FollowerState.WAITING, '')
    try:
        for _ in range(frames):
            _, cmd, tick = closed_loop_frame(sim, engine, tick, 50_000_000, cmd)
            in_process.append((sim.state.x, sim.state.y, sim.state.yaw, cmd.state.value))
            fixed |= engine.following.relocalised
    finally:
        sim.close()
    assert fixed, 'the run should have relocalised by then'
    graph_run = []
    with isolated_context() as ctx:
        graph = LockstepGraph(GraphSpec('repeat', path, 'backward', sim_start='bwd01',
                                        lockstep=True), ctx)
        try:
            graph.settle()
            for _ in range(frames):
                graph.step_frame()
                s = graph.sim.state
                graph_run.append((s.x, s.y, s.yaw, graph.observer.seen.follower_state))
        finally:
            graph.close()
    assert [r[3] for r in graph_run] == [r[3] for r in in_process]
    np.testing.assert_array_equal(np.array([r[:3] for r in graph_run]),
                                  np.array([r[:3] for r in in_process]))


def test_image_relocalisation_baseline_locates_taught_views(teach):
    """The ORB + PnP baseline finds the teach frames' own views again (pose vs the SLAM's)."""
    import cv2
    import numpy as np
    from semantic_vtr.core.image_relocalization import ImageRelocalizer
    from semantic_vtr.io.bag_sources import BagStreams
    streams = BagStreams(TEACH_BAG)
    reloc = ImageRelocalizer(streams.camera, teach.image_keyframes)
    by_stamp = {k.stamp_ns: k.T_map_cam for k in teach.image_keyframes}
    found = accurate = 0
    tried = 0
    for fr in streams.frames():
        if fr.stamp_ns not in by_stamp or tried >= 20:
            continue
        tried += 1
        T, n = reloc.locate(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY))
        if T is not None:
            found += 1
            accurate += np.linalg.norm(T[:3, 3] - by_stamp[fr.stamp_ns][:3, 3]) < 0.1
    assert tried == 20 and found >= 12 and accurate >= 0.9 * found
    with pytest.raises(ValueError):
        ImageRelocalizer(streams.camera, [])
