"""``semantic-vtr sim assets|check|generate|record|plot|render``: the simulated world."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from semantic_vtr.cli.argtypes import finite_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='sim_command', metavar='ACTION')
    assets = sub.add_parser('assets', help='convert the furniture models and textures (cached)')
    assets.add_argument('--scenario', default=None, help='only the models of this scenario')
    assets.set_defaults(func=_assets)
    check = sub.add_parser('check', help='validate a scenario: its room, objects, teach route '
                                         'and repeat starts')
    check.add_argument('scenario', help='scenario YAML or name')
    check.set_defaults(func=_check)
    gen = sub.add_parser('generate', help='a world the system was never tuned on: room, '
                                          'objects, teach route, protocol starts (YAML)')
    gen.add_argument('--seed', type=int, required=True, help='a seed is a world')
    gen.add_argument('--out', required=True, help='scenario YAML to write')
    gen.add_argument('--changes', default='', metavar='lighting,pictures,people',
                     help='changes between teach and repeat (applied to the repeat runs only)')
    gen.set_defaults(func=_generate)
    rec = sub.add_parser('record', help='record the teach drive and repeat starts as MCAP bags')
    rec.add_argument('scenario', help='scenario YAML (e.g. config/scenario_lab.yaml) or name')
    rec.add_argument('--out', required=True, help='output directory')
    rec.add_argument('--runs', nargs='*', default=None,
                     help='run names (teach fwd01 bwd01 moved_fwd01 ...; default all)')
    rec.add_argument('--seed', type=int, default=None)
    rec.add_argument('--prefix', default=None, help='bag name prefix (default: scenario name)')
    rec.add_argument('--json', action='store_true')
    rec.set_defaults(func=_record)
    plot = sub.add_parser('plot', help='top-down plot of the room, objects, teach path, starts')
    plot.add_argument('scenario')
    plot.add_argument('--out', required=True, help='PNG path')
    plot.set_defaults(func=_plot)
    render = sub.add_parser('render', help='render the robot camera at a pose')
    render.add_argument('scenario')
    render.add_argument('--pose', nargs=3, type=finite_float, metavar=('X', 'Y', 'YAW_DEG'),
                        default=(0.0, 0.0, 0.0))
    render.add_argument('--out', required=True, help='PNG path')
    render.add_argument('--boxes', action='store_true', help='draw ground-truth boxes')
    render.set_defaults(func=_render)


def _assets(args: argparse.Namespace) -> int:
    from semantic_vtr.share import config_path
    from semantic_vtr.sim.assets import ensure_assets, load_model_specs
    from semantic_vtr.sim.world import default_cache_dir
    specs = load_model_specs(config_path('sim_models.yaml'))
    keys = None
    if args.scenario:
        from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
        keys = sorted({o.model for o in load_scenario(resolve_scenario(args.scenario)).objects})
    models = ensure_assets(specs, default_cache_dir(), keys)
    sys.stdout.write(f'{len(models)} furniture models ready in {default_cache_dir()}/assets\n')
    return 0


def _check(args: argparse.Namespace) -> int:
    from semantic_vtr.io.sim_recorder import plan_runs
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    scenario = load_scenario(resolve_scenario(args.scenario))
    runs = plan_runs(scenario)
    kinds = {k: sum(r.kind == k for r in runs) for k in sorted({r.kind for r in runs})}
    sys.stdout.write(f'{args.scenario}: valid scenario {scenario.name!r}: '
                     f'{len(scenario.objects)} objects, '
                     + ', '.join(f'{n} {k}' for k, n in kinds.items()) + ' runs\n')
    return 0


def _generate(args: argparse.Namespace) -> int:
    from semantic_vtr.sim.generate import write_world
    path, sc = write_world(args.seed, Path(args.out),
                           tuple(c for c in args.changes.split(',') if c))
    sys.stdout.write(f'{path}: world {args.seed}: {sc.room_size[0]:.1f} x {sc.room_size[1]:.1f} '
                     f'm ({len(sc.props)} inner walls/blocks), {len(sc.objects)} objects, '
                     'teach route '
                     f'{sc.teach_path_length:.1f} m with {len(sc.teach_waypoints) - 2} turns, '
                     f'{len(sc.forward_starts)} forward + {len(sc.backward_starts)} backward '
                     f'starts, {len(sc.moved_objects)} objects moved\n')
    return 0


def _record(args: argparse.Namespace) -> int:
    from semantic_vtr.io.sim_recorder import plan_runs, record_run
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    from semantic_vtr.sim.world import SimWorld
    scenario = load_scenario(resolve_scenario(args.scenario))
    runs = plan_runs(scenario, args.runs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prefix = args.prefix or scenario.name
    world = SimWorld(scenario)
    summaries = []
    try:
        for run in runs:
            summaries.append(record_run(scenario, run, out / f'{prefix}_{run.name}.mcap',
                                        seed=args.seed, world=world))
            if not args.json:
                s = summaries[-1]
                sys.stdout.write(f"{s['bag']}: {s['frames']} frames, {s['duration_s']} s, "
                                 f"{s['distance_m']} m, {int(s['size_bytes']) / 1e6:.2f} MB\n")
    finally:
        world.close()
    if args.json:
        json.dump(summaries, sys.stdout, indent=1)
        sys.stdout.write('\n')
    return 0


def _plot(args: argparse.Namespace) -> int:
    from semantic_vtr.plotting import plot_scenario
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    sc = load_scenario(resolve_scenario(args.scenario))
    poses = [(s.name, s.x, s.y, s.yaw_rad, 'tab:green') for s in sc.forward_starts]
    poses += [(s.name, s.x, s.y, s.yaw_rad, 'tab:red') for s in sc.backward_starts]
    wp = sc.teach_waypoints
    poses.append(('teach start', wp[0][0], wp[0][1], sc.teach_start_yaw_rad, 'tab:blue'))
    out = plot_scenario(sc, args.out, poses, f'scenario {sc.name}: {len(sc.objects)} objects, '
                                             f'teach route {sc.teach_path_length:.1f} m')
    sys.stdout.write(f'{out}\n')
    return 0


def _render(args: argparse.Namespace) -> int:
    import cv2

    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    from semantic_vtr.sim.world import SimWorld
    sc = load_scenario(resolve_scenario(args.scenario))
    world = SimWorld(sc, segmentation=args.boxes)
    x, y, yaw = args.pose
    world.set_robot_pose(x, y, math.radians(yaw))
    img = world.render_rgb()
    if args.boxes:
        for b in world.ground_truth_boxes():
            cv2.rectangle(img, (int(b.x_min), int(b.y_min)), (int(b.x_max), int(b.y_max)),
                          (0, 255, 0) if not b.truncated else (0, 165, 255), 1)
            cv2.putText(img, b.label, (int(b.x_min), int(b.y_min) + 12),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 0), 1)
    world.close()
    cv2.imwrite(args.out, img)
    sys.stdout.write(f'{args.out}\n')
    return 0
