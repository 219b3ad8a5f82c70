"""``semantic-vtr demo``: the main job on the built-in default (the simulator).

What exists of the pipeline runs end to end: the simulated teach drive is recorded into an MCAP
bag, replayed over DDS by ``bag_player``, the real ONNX detector runs on the replayed images and
is scored against the simulator's ground-truth boxes, and a report (Markdown, JSON, PNG plots) is
written. As later parts land (SLAM, mapper, relocaliser, follower) the demo grows into the full
teach-and-repeat run.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--scenario', default='lab')
    parser.add_argument('--out', default='out/demo', help='output directory')
    parser.add_argument('--rate', type=float, default=4.0, help='replay rate factor')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os
    os.environ.setdefault('MUJOCO_GL', 'egl')
    import numpy as np

    from semantic_vtr import conversions as cv
    from semantic_vtr.bench.matching import match_boxes
    from semantic_vtr.cli.sim_cmd import resolve_scenario
    from semantic_vtr.core.detector import default_model_path
    from semantic_vtr.io.bag import BagReader, read_info
    from semantic_vtr.io.sim_recorder import plan_runs, record_run
    from semantic_vtr.nodes.detector import DetectorNode, load_class_filter
    from semantic_vtr.plotting import plot_top_down
    from semantic_vtr.share import config_path
    from semantic_vtr.sim.assets import load_model_specs
    from semantic_vtr.sim.scenario import load_scenario
    from semantic_vtr.testing import replay_bag

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    scenario = load_scenario(resolve_scenario(args.scenario))
    log = sys.stdout.write
    log(f'[1/4] simulating the teach drive of scenario {scenario.name!r}\n')
    bag = out / f'{scenario.name}_teach.mcap'
    summary = record_run(scenario, plan_runs(scenario, ['teach'])[0], bag)
    info = read_info(bag)
    log(info.format() + '\n')

    log(f'[2/4] replaying it over DDS at x{args.rate} through bag_player and the detector '
        f'node\n')
    model = default_model_path()
    from rclpy.parameter import Parameter

    def make_detector(ctx):  # type: ignore[no-untyped-def]
        return DetectorNode(context=ctx, parameter_overrides=[
            Parameter('model_path', value=str(model)), Parameter('compressed', value=True)])
    from semantic_vtr.nodes.common import reliable_qos
    topics = ['/camera/image_raw/compressed', '/ground_truth/pose']
    got = replay_bag(bag, {'detections': 'std_msgs/msg/String',
                           '/ground_truth/pose': 'geometry_msgs/msg/PoseStamped',
                           '/camera/image_raw/compressed': 'sensor_msgs/msg/CompressedImage'},
                     nodes=[make_detector], rate=args.rate, topics=topics,
                     timeout_s=summary['duration_s'] / args.rate + 60,  # type: ignore[operator]
                     collector_qos=reliable_qos(1000))
    # the node's topic is relative ('camera/image_raw/compressed' in the root namespace)
    received = {t: sum(1 for m in got if m.topic == t) for t in
                ('/camera/image_raw/compressed', '/ground_truth/pose', 'detections')}
    log(f'      received {received}\n')

    log('[3/4] scoring the detector against the ground-truth boxes\n')
    gt = {cv.msg_to_detections(m).stamp_ns: cv.msg_to_detections(m)
          for _, _, m in BagReader(bag).read_all(['/ground_truth/detections'])}
    dets = [cv.msg_to_detections(m.msg) for m in got if m.topic == 'detections']
    tp = n_pred = n_gt = 0
    for d in dets:
        ref = gt.get(d.stamp_ns)
        if ref is None:
            continue
        big = [r for r in ref.detections if not r.truncated and r.bbox.area >= 0.02 * 640 * 360]
        truth = np.array([r.bbox.corners for r in big]).reshape(-1, 4)
        pred = np.array([p.bbox.corners for p in d.detections]).reshape(-1, 4)
        m = match_boxes(pred, np.array([p.class_id for p in d.detections]),
                        np.array([p.score for p in d.detections]), truth,
                        np.array([r.class_id for r in big]))
        tp += len(m)
        n_gt += len(big)
        n_pred += len(d.detections)
    det_metrics = {'frames_with_detections': len(dets), 'gt_boxes_large_untruncated': n_gt,
                   'recall': round(tp / n_gt, 4) if n_gt else None,
                   'matched': tp, 'detections': n_pred}
    log(f'      {det_metrics}\n')

    log('[4/4] writing the report\n')
    specs = load_model_specs(config_path('sim_models.yaml'))
    poses = BagReader(bag).read_all(['/ground_truth/pose'])
    path = np.array([[m.pose.position.x, m.pose.position.y] for _, _, m in poses])
    sx, sy = scenario.room_size
    png = plot_top_down(out / 'teach_top_down.png',
                        objects=[(specs[o.model].label, np.array([o.x, o.y]))
                                 for o in scenario.objects],
                        paths=[('teach drive (ground truth)', path, 'tab:blue')],
                        title=f'{scenario.name}: teach drive {summary["distance_m"]} m',
                        extent=(-sx / 2, sx / 2, -sy / 2, sy / 2))
    metrics = {'scenario': scenario.name, 'teach_bag': info.to_dict(), 'teach': summary,
               'replay_received': received, 'detector': det_metrics,
               'model': str(model), 'classes': list(load_class_filter(
                   config_path('indoor_classes.yaml'))),
               'wall_time_s': round(time.monotonic() - t0, 1)}
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=1))
    report = [
        f'# semantic_vtr demo: scenario `{scenario.name}`', '',
        'What ran: the simulated teach drive, recorded to MCAP, replayed over DDS through '
        '`bag_player` into the real `detector` node (YOLOX-Nano on the CPU).', '',
        '| quantity | value |', '|---|---|',
        f'| teach drive | {summary["distance_m"]} m, {summary["frames"]} images, '
        f'{summary["duration_s"]} s |',
        f'| bag | `{bag.name}`, {info.message_count} messages, '
        f'{info.size_bytes / 1e6:.1f} MB |',
        f'| replayed images received | {received["/camera/image_raw/compressed"]} |',
        f'| detection messages | {received["detections"]} (the node keeps only the newest '
        f'frame: at x{args.rate} replay it drops the backlog) |',
        f'| detector recall (untruncated GT boxes >= 2 % of the image) | '
        f'{det_metrics["recall"]} |',
        f'| wall time | {metrics["wall_time_s"]} s |', '',
        f'![teach drive]({png.name})', '']
    (out / 'report.md').write_text('\n'.join(report))
    log(f'report: {out / "report.md"}, metrics: {out / "metrics.json"}, plot: {png}\n')
    if received['detections'] == 0:
        sys.stderr.write('semantic-vtr demo: error: the detector published nothing\n')
        return 1
    return 0
