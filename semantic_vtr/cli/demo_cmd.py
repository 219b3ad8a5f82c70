"""``semantic-vtr demo``: the main job on the built-in default (the simulator).

What exists of the pipeline runs end to end on the default scenario:

1. the simulator records the teach drive and a few repeat starts (the paper's initial motion)
   as MCAP bags;
2. the teach bag is replayed over DDS through ``bag_player`` into the real ``detector`` node;
3. the teach map is built offline from the teach bag (SLAM + YOLOX-Nano + mapper) and plotted
   top-down (like the paper's Fig. 2);
4. each repeat start builds its own map and is relocalised against the teach map with both the
   paper's method and the robust one, scored against the simulator's ground truth;
5. closed-loop repeats in the simulator from a forward and a backward start, for four systems
   side by side: this project and the paper's through the DDS node graph in lockstep (camera
   -> slam_frontend + detector -> semantic_mapper -> relocalizer -> path_follower -> the
   simulated Kobuki), odometry only and ORB image features in one process;
6. a report (Markdown + JSON + PNG) is written.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time
from typing import Any

from semantic_vtr.cli.argtypes import positive_float

DEFAULT_STARTS = ['fwd01', 'fwd04', 'fwd08', 'bwd01', 'bwd03', 'moved_fwd01']
DEFAULT_CLOSED_LOOP = ['fwd04', 'bwd01']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--scenario', default='lab')
    parser.add_argument('--out', default='out/demo', help='output directory')
    parser.add_argument('--rate', type=positive_float, default=4.0, help='DDS replay rate factor')
    parser.add_argument('--starts', nargs='*', default=DEFAULT_STARTS,
                        help='repeat starts to relocalise')
    parser.add_argument('--closed-loop', nargs='*', default=DEFAULT_CLOSED_LOOP,
                        help='starts repeated closed loop in the simulator')
    parser.add_argument('--max-repeat-s', type=positive_float, default=120.0,
                        help='simulated time limit of one closed-loop repeat')
    parser.add_argument('--systems', nargs='*', default=None,
                        help='closed-loop systems side by side (default: all four)')
    parser.set_defaults(func=run)


def _dds_replay(bag: Path, rate: float, duration_s: float) -> dict[str, int]:
    from rclpy.parameter import Parameter

    from semantic_vtr.core.detector import default_model_path
    from semantic_vtr.nodes.common import reliable_qos
    from semantic_vtr.nodes.detector import DetectorNode
    from semantic_vtr.bringup.replay import replay_bag

    def make_detector(ctx: Any) -> DetectorNode:
        return DetectorNode(context=ctx, parameter_overrides=[
            Parameter('model_path', value=str(default_model_path())),
            Parameter('image_transport', value='compressed')])
    got = replay_bag(bag, {'detections': 'std_msgs/msg/String',
                           '/camera/image_raw/compressed': 'sensor_msgs/msg/CompressedImage'},
                     nodes=[make_detector], rate=rate,
                     topics=['/camera/image_raw/compressed'], timeout_s=duration_s / rate + 60,
                     collector_qos=reliable_qos(1000))
    return {t: sum(1 for m in got if m.topic == t)
            for t in ('/camera/image_raw/compressed', 'detections')}


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from semantic_vtr.bench.mapping_bench import evaluate_map, ground_truth_objects, seen_objects
    from semantic_vtr.core.relocalization import ObjectSet, relocalize_paper, relocalize_robust
    from semantic_vtr.io.evaluation import relocalisation_errors, slam_to_world
    from semantic_vtr.io.offline_teach import teach_from_bag
    from semantic_vtr.io.sim_recorder import plan_runs, record_run
    from semantic_vtr.plotting import plot_teach_map, plot_top_down
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    from semantic_vtr.sim.world import SimWorld

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    log = sys.stdout.write
    sc = load_scenario(resolve_scenario(args.scenario))
    runs = plan_runs(sc, ['teach'] + list(args.starts))
    log(f'[1/6] simulating {len(runs)} runs of scenario {sc.name!r}\n')
    world = SimWorld(sc)
    bags = {}
    try:
        for r in runs:
            bags[r.name] = out / f'{sc.name}_{r.name}.mcap'
            s = record_run(sc, r, bags[r.name], world=world)
            log(f'      {r.name}: {s["frames"]} images, {s["distance_m"]} m\n')
    finally:
        world.close()

    log(f'[2/6] replaying the teach bag over DDS at x{args.rate} into the detector node\n')
    received = _dds_replay(bags['teach'], args.rate, 40.0)
    log(f'      received {received}\n')

    log('[3/6] building the teach map offline (SLAM + YOLOX-Nano + semantic mapper)\n')
    teach = teach_from_bag(bags['teach'], image_features_every=5)
    teach_path = teach.teach_map.save(out / 'teach_map.json')
    gt = ground_truth_objects(sc)
    mapping = evaluate_map(teach, gt, seen_objects(sc, bags['teach'], gt))
    log(f'      {len(teach.teach_map.objects)} objects, {len(teach.teach_map.keyframes)} '
        f'keyframes, median object error {mapping["median_position_error_m"]} m\n')
    plot_teach_map(teach.teach_map, out / 'teach_map.png')

    log('[4/6] relocalising each repeat start against the teach map\n')
    rows = []
    w_teach = slam_to_world(teach)
    est_starts = []
    for name in args.starts:
        rep = teach_from_bag(bags[name])
        row: dict[str, Any] = {'start': name, 'repeat_objects': len(rep.teach_map.objects)}
        for method, fn in (('paper', relocalize_paper), ('robust', relocalize_robust)):
            res = fn(ObjectSet.from_objects(teach.teach_map.objects),
                     ObjectSet.from_objects(rep.teach_map.objects))
            err = relocalisation_errors(res, teach, rep)
            row[method] = {'state': res.state.value, 'reason': res.reason,
                           'inliers': res.inliers, **err}
            if method == 'robust' and res.transform is not None and res.ok:
                p = w_teach.apply(res.transform.apply(np.array(rep.camera_positions[-1])[None]))
                est_starts.append((name, p[0]))
        rows.append(row)
        log(f'      {name}: paper {row["paper"]["state"]} '
            f'({row["paper"]["position_error_m"]} m), robust {row["robust"]["state"]} '
            f'({row["robust"]["position_error_m"]} m) - {row["robust"]["reason"]}\n')

    from semantic_vtr.bench.repeat_bench import repeat_systems
    from semantic_vtr.pipeline.repeat import SYSTEMS
    systems = tuple(args.systems) if args.systems else SYSTEMS
    log(f'[5/6] closed-loop repeats in the simulator: {", ".join(args.closed_loop)} x '
        f'{", ".join(systems)}\n')
    by_name = {r.name: r for r in plan_runs(sc)}
    repeats = []
    # this project's and the paper's system through the DDS node graph (lockstep), the
    # baselines (odometry, ORB images) in this process
    for spec, system, res in repeat_systems(sc, teach, bags['teach'],
                                            [by_name[n] for n in args.closed_loop], systems,
                                            args.max_repeat_s, 'lockstep', str(teach_path)):
        repeats.append((spec.name, system, res))
        log(f'      {spec.name} ({spec.kind}) {system}: {res.final_state}, end error '
            f'{res.end_error_m:.2f} m, heading error {res.heading_error_deg:.1f} deg - '
            f'{res.reason}\n')

    log('[6/6] writing the report\n')
    sx, sy = sc.room_size
    teach_xy = np.array([w_teach.apply(np.array(p)[None])[0, :2] for p in
                         teach.teach_map.keyframe_positions])
    objs = [(o.label, w_teach.apply(np.array(o.position)[None])[0, :2])
            for o in teach.teach_map.objects]
    starts = [(r.name, r.start[0], r.start[1], r.start[2], 'tab:red') for r in runs[1:]]
    plot_top_down(out / 'relocalisation.png', objects=objs,
                  paths=[('teach keyframes (SLAM, aligned)', teach_xy, 'tab:blue')],
                  poses=starts, title='teach map objects (aligned) and true repeat starts; '
                                      'x: robust estimates', extent=(-sx / 2, sx / 2, -sy / 2,
                                                                     sy / 2))
    w_path = teach_xy
    colours = {'semantic_vtr': 'tab:orange', 'paper': 'tab:purple', 'odometry': 'tab:gray',
               'orb_images': 'tab:olive'}
    for name in args.closed_loop:
        runs_here = [(system, res) for n, system, res in repeats if n == name]
        if not runs_here:
            continue
        res = runs_here[0][1]
        plot_top_down(out / f'repeat_{name}.png', objects=objs,
                      paths=[('teach keyframes (aligned)', w_path, 'tab:blue')] +
                      [(f'{system} (ground truth)',
                        np.array([(x, y) for x, y, _ in r.trajectory]).reshape(-1, 2),
                        colours.get(system, 'tab:orange')) for system, r in runs_here],
                      poses=[('start', *res.start, 'tab:green'), ('goal', *res.goal_pose,
                                                                   'tab:red')],
                      title=f'{name} {res.direction}: ' + ', '.join(
                          f'{system} {r.end_error_m:.2f} m' for system, r in runs_here),
                      extent=(-sx / 2, sx / 2, -sy / 2, sy / 2))
    ok = {m: sum(1 for r in rows if r[m]['state'] == 'RELOCALISED' and
                 r[m]['position_error_m'] is not None and r[m]['position_error_m'] < 0.5)
          for m in ('paper', 'robust')}
    metrics = {'scenario': sc.name, 'replay_received': received, 'mapping': mapping,
               'teach_map': str(teach_path), 'relocalisation': rows,
               'relocalised_within_0_5_m': ok,
               'closed_loop': [{'start': n, 'system': system, **r.to_dict()}
                               for n, system, r in repeats],
               'wall_time_s': round(time.monotonic() - t0, 1)}
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=1))
    lines = [f'# semantic_vtr demo: scenario `{sc.name}`', '',
             'Simulated teach drive and repeat starts (MuJoCo, CPU), the teach bag replayed over '
             'DDS into the detector node, the teach map built offline (monocular SLAM + '
             'YOLOX-Nano + semantic mapper), and every repeat start relocalised against it.', '',
             '## Teach map', '',
             f'{len(teach.teach_map.objects)} objects, {len(teach.teach_map.keyframes)} '
             f'keyframes; median object position error {mapping["median_position_error_m"]} m '
             f'after aligning SLAM to ground truth; {mapping["spurious_landmarks"]} spurious; '
             f'{mapping["distinct_chairs_mapped"]} distinct chairs.', '',
             '![teach map](teach_map.png)', '', '## Relocalisation from the repeat starts', '',
             '| start | repeat objects | paper | paper error [m] | robust | robust error [m] | '
             'robust yaw error [deg] |', '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r["start"]} | {r["repeat_objects"]} | {r["paper"]["state"]} | '
                     f'{r["paper"]["position_error_m"]} | {r["robust"]["state"]} | '
                     f'{r["robust"]["position_error_m"]} | {r["robust"]["yaw_error_deg"]} |')
    lines += ['', f'Relocalised within 0.5 m: paper {ok["paper"]}/{len(rows)}, robust '
                  f'{ok["robust"]}/{len(rows)}. The robust method answers NOT_RELOCALISED or '
                  'AMBIGUOUS (with a reason) rather than guessing when these recorded 6 s of '
                  'initial motion saw too few objects (errors are shown for its best candidate '
                  'even when it refused it); in the closed loop below the follower keeps '
                  'searching (a widening arc, at most 80 s) until it is relocalised.', '',
              '![relocalisation](relocalisation.png)', '',
              '## Closed-loop repeat in the simulator (Table I style)', '',
              'Systems: `semantic_vtr` (this project), `paper` (the paper\'s best-pair '
              'relocalisation and rotate-then-drive controller), `odometry` (odometry only, '
              'assuming the repeat starts at the route\'s start), `orb_images` (ORB + PnP '
              'against the teach keyframes, as ORB-SLAM relocalises).', '',
              '| start | direction | system | final state | end-point error [m] | ending heading '
              'error [deg] | relocalised after [s] | median time / frame [ms] | reason |',
              '|---|---|---|---|---|---|---|---|---|']
    for name, system, res in repeats:
        d = res.to_dict()
        lines.append(f'| {name} | {res.direction} | {system} | {res.final_state} | '
                     f'{d["end_error_m"]} | {d["heading_error_deg"]} | '
                     f'{d["relocalised_after_s"]} | {d["median_frame_ms"]} | {res.reason} |')
    lines += ['', 'Paper (Table I, real TurtleBot2): end-point error 0.41 m forward, 0.60 m '
                  'backward; heading 10.5 / 63.1 deg.', '']
    lines += [f'![repeat {name}](repeat_{name}.png)' for name in args.closed_loop]
    lines += ['',
              f'DDS replay: {received["/camera/image_raw/compressed"]} images in, '
              f'{received["detections"]} detection messages out (the detector keeps the newest '
              f'frame at x{args.rate}).', '', f'Wall time: {metrics["wall_time_s"]} s.', '']
    (out / 'report.md').write_text('\n'.join(lines))
    log(f'report: {out / "report.md"}\n')
    if received['detections'] == 0 or not teach.teach_map.objects:
        sys.stderr.write('semantic-vtr demo: error: the pipeline produced nothing\n')
        return 1
    return 0
