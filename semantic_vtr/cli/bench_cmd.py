"""``semantic-vtr bench NAME [--json]``: benchmarks that print measured figures.

Figures and the commands that produced them are kept in ``docs/benchmarks.md``.
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable

from semantic_vtr.cli.argtypes import positive_float
from semantic_vtr.cli.teach_cmd import add_own_process_argument, own_process_of

BENCHES: dict[str, str] = {
    'sim': 'render rates and the real detector recall on rendered views',
    'detector': 'detector latency (both models, 1/2 threads) and agreement with reference boxes',
    'reloc': 'relocalisation success (paper vs robust) on synthetic maps and on maps from real '
             'detections (TUM), and time per call',
    'slam': 'SLAM front-end: ATE, tracked ratio, latency on the bags; TUM real-image checks',
    'mapping': 'teach map vs the scenario ground truth, both lifting methods',
    'repeat': 'closed-loop repeats of four systems in the simulator (--full: the whole '
              'protocol, about 1 h)',
    'image-views': 'where the teach keyframes\' image features place the camera near the route '
                   'and anywhere in the room, against the truth (--worlds N: generated worlds)',
}
HEAVY = ('repeat', 'image-views')  # not in ``all``


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('name', choices=sorted(BENCHES) + ['all'], help='which benchmark')
    parser.add_argument('--json', action='store_true', help='print JSON (default: also JSON)')
    parser.add_argument('--quick', action='store_true', help='fewer samples (a smoke run)')
    parser.add_argument('--full', action='store_true', help='the whole protocol (repeat)')
    parser.add_argument('--scenario', default='lab')
    parser.add_argument('--systems', nargs='*', default=None,
                        help='repeat: systems to run (semantic_vtr paper odometry orb_images)')
    parser.add_argument('--starts', nargs='*', default=None,
                        help='repeat: these starts (e.g. fwd01 bwd03) instead of the default')
    parser.add_argument('--graph', action='store_true',
                        help='repeat: through the DDS node graph (the bringup\'s nodes over '
                             'topics) instead of the stages in one process; with --lockstep '
                             '(the default) or --rtf')
    parser.add_argument('--rtf', type=positive_float, default=None, metavar='FACTOR',
                        help='repeat --graph: free running at this fraction of real time (1.0: '
                             'real time, the 10 Hz camera), with per-node frames, latency and '
                             'CPU, and the graph\'s peak RSS')
    add_own_process_argument(parser)
    parser.add_argument('--against', metavar='JSON', default=None,
                        help='repeat: another bench repeat result (e.g. the in-process run): '
                             'the per-run differences of the end errors beside the runs')
    parser.add_argument('--worlds', type=int, default=None, metavar='N',
                        help='repeat, image-views: N generated worlds (semantic-vtr sim '
                             'generate: seeds --seed .. --seed+N-1) instead of --scenario '
                             '(repeat: the whole protocol in each)')
    parser.add_argument('--seed', type=int, default=1, help='--worlds: the first seed')
    parser.add_argument('--changes', default='', metavar='lighting,pictures,people',
                        help='--worlds: these changes between teach and repeat in every world '
                             '(sim generate --changes)')
    parser.add_argument('--out', default='out/worlds', metavar='DIR',
                        help='--worlds: where the worlds (and their plots) are written')
    parser.add_argument('--teach-tiles', type=int, default=None, metavar='N',
                        help='repeat: build the teach map with the detector also on N square '
                             'crops of each image (semantic-vtr teach --tiles; default: the '
                             "detector node's tiles, config/detector.yaml, as the repeat's)")
    parser.add_argument('--lockstep', action='store_true',
                        help='repeat --graph: the simulator steps a frame when the graph has '
                             'answered the last (independent of the machine)')
    parser.add_argument('--trace', action='store_true',
                        help='repeat (in process): each run with every relocalisation against '
                             'the truth (where it puts the robot, its matches, the teach objects '
                             'its view check found missing) and a summary of them')
    parser.add_argument('--record-reloc', default=None, metavar='DIR',
                        help='repeat --trace: write each traced run\'s relocaliser inputs into '
                             'DIR (one .reloc.jsonl.gz a run) to replay them through other code '
                             'or parameters: semantic-vtr reloc-replay')
    parser.set_defaults(func=run)


def _sim(args: argparse.Namespace) -> dict[str, Any]:
    from semantic_vtr.bench.paths import model_file
    from semantic_vtr.bench.sim_bench import detector_recall, render_rates, sample_free_poses
    from semantic_vtr.core.detector import Detector, DetectorConfig, load_class_names
    from semantic_vtr.share import config_path
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    from semantic_vtr.sim.world import SimWorld
    sc = load_scenario(resolve_scenario(args.scenario))
    world = SimWorld(sc)
    try:
        poses = sample_free_poses(sc, 30 if args.quick else 150, seed=1)
        det = Detector(DetectorConfig(str(model_file('yolox_nano')),
                                      class_names=load_class_names(config_path('coco80.txt'))))
        return {'scenario': sc.name, 'image': [sc.camera.width, sc.camera.height],
                'render': render_rates(world, poses[:40]),
                'detector_yolox_nano': detector_recall(world, det, poses)}
    finally:
        world.close()


def _detector(args: argparse.Namespace) -> dict[str, Any]:
    from semantic_vtr.bench import detector_bench
    return detector_bench.run(repeats=10 if args.quick else 30)


def _reloc(args: argparse.Namespace) -> dict[str, Any]:
    from semantic_vtr.bench import reloc_bench
    return reloc_bench.run(trials=10 if args.quick else 50)


def _slam(args: argparse.Namespace) -> dict[str, Any]:
    from semantic_vtr.bench import slam_bench
    from semantic_vtr.share import share_dir
    bags = sorted((share_dir() / 'bags').glob('*.mcap'))
    if args.quick:
        bags = [b for b in bags if 'teach' in b.name]
    return slam_bench.run(bags)


def _mapping(args: argparse.Namespace) -> dict[str, Any]:
    from semantic_vtr.bench import mapping_bench
    return mapping_bench.run(args.scenario)


def _repeat(args: argparse.Namespace) -> dict[str, Any]:
    from semantic_vtr.bench import repeat_bench
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    from semantic_vtr.pipeline.repeat import SYSTEMS
    from semantic_vtr.bench.graph_repeat import GRAPH_SYSTEMS
    from semantic_vtr.errors import ConfigError
    graph = ('lockstep' if args.lockstep or args.rtf is None else 'realtime') \
        if args.graph else None
    if not args.graph and (args.lockstep or args.rtf is not None):
        raise ConfigError('--lockstep and --rtf go with --graph')
    if args.own_process and graph != 'realtime':
        raise ConfigError('--own-process goes with --graph --rtf (the free-running graph)')
    if graph == 'realtime':
        from semantic_vtr.bringup.processes import use_large_data_profile
        use_large_data_profile()  # before this process's first DDS participant
    systems = tuple(args.systems) if args.systems else GRAPH_SYSTEMS if graph else SYSTEMS
    unknown = set(systems) - set(SYSTEMS)
    if unknown:
        raise ConfigError(f'unknown system(s) {sorted(unknown)}; choose from {SYSTEMS}')
    log = (lambda m: sys.stderr.write(m + '\n'))  # noqa: E731
    if args.worlds is not None:
        if args.worlds < 1 or args.starts or args.against:
            raise ConfigError('--worlds N (N >= 1) runs every start of each world: no --starts '
                              'or --against with it')
        from pathlib import Path
        return repeat_bench.run_worlds(range(args.seed, args.seed + args.worlds),
                                       Path(args.out), log=log, systems=systems, graph=graph,
                                       rtf=args.rtf or 1.0, teach_tiles=args.teach_tiles,
                                       changes=_changes(args),
                                       trace=args.trace, record_reloc=args.record_reloc,
                                       own_process=own_process_of(args))
    return repeat_bench.run(load_scenario(resolve_scenario(args.scenario)), full=args.full,
                            systems=systems, starts=args.starts, log=log, graph=graph,
                            rtf=args.rtf or 1.0, against=_load_json(args.against),
                            teach_tiles=args.teach_tiles, trace=args.trace,
                            record_reloc=args.record_reloc, own_process=own_process_of(args))


def _changes(args: argparse.Namespace) -> tuple[str, ...]:
    """``--changes lighting,pictures`` as a tuple (empty: none)."""
    return tuple(c for c in args.changes.split(',') if c)


def _image_views(args: argparse.Namespace) -> dict[str, Any]:
    from pathlib import Path
    from semantic_vtr.bench import image_views_bench
    from semantic_vtr.errors import ConfigError
    from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
    views = 10 if args.quick else 30
    log = (lambda m: sys.stderr.write(m + '\n'))  # noqa: E731
    if args.worlds is None:
        return image_views_bench.run(load_scenario(resolve_scenario(args.scenario)), views,
                                     args.seed, log)
    if args.worlds < 1:
        raise ConfigError('--worlds N needs N >= 1')
    return image_views_bench.run_worlds(range(args.seed, args.seed + args.worlds),
                                        Path(args.out), _changes(args), views, log)


def _load_json(path: str | None) -> dict[str, Any] | None:
    if path is None:
        return None
    from semantic_vtr.errors import ConfigError
    try:
        doc = json.loads(open(path, encoding='utf-8').read())
    except (OSError, ValueError) as err:
        raise ConfigError(f'cannot read {path}: {err}') from err
    if not isinstance(doc, dict) or not isinstance(doc.get('runs'), list):
        raise ConfigError(f'{path} is not a bench repeat result (no runs)')
    return doc


RUNNERS: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    'sim': _sim, 'detector': _detector, 'reloc': _reloc, 'slam': _slam, 'mapping': _mapping,
    'repeat': _repeat, 'image-views': _image_views,
}


def run(args: argparse.Namespace) -> int:
    names = sorted(n for n in RUNNERS if n not in HEAVY) if args.name == 'all' else [args.name]
    result = {n: RUNNERS[n](args) for n in names}
    doc = result[names[0]] if len(names) == 1 else result
    json.dump(doc, sys.stdout, indent=1)
    sys.stdout.write('\n')
    return 0
