"""``semantic-vtr teach``: build a teach map.

``--bag BAG --out MAP``: SLAM + detector + mapper offline on a bag (no DDS, deterministic).
Without ``--bag``: start the live teach graph (``semantic_vtr.bringup``) -- on the simulator
with ``--sim`` (its scripted operator drives the teach route), else on a real robot's topics
while someone drives it (Ctrl-C ends the teach run); the map is written at the end.
"""
from __future__ import annotations

import argparse
from collections import Counter
import json
import sys
from typing import Any

from semantic_vtr.cli.argtypes import positive_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', help='a teach bag (camera, camera_info, odom): offline; '
                                      'without it the live graph runs')
    parser.add_argument('--out', required=True, help='teach-map file to write (JSON)')
    parser.add_argument('--model', default=None, help='ONNX detector (default YOLOX-Nano)')
    parser.add_argument('--lifting', choices=('robust', 'paper'), default='robust')
    parser.add_argument('--detections', choices=('detector', 'ground_truth'), default='detector',
                        help='ground_truth: the simulator bag\'s boxes (ablation)')
    parser.add_argument('--tiles', type=int, default=None, metavar='N',
                        help='offline: the detector also looks at N square crops of each image '
                             '(small, far objects; N + 1 inferences an image; default: the '
                             "detector node's tiles parameter, config/detector.yaml or "
                             '--params-file)')
    parser.add_argument('--plot', metavar='PNG', help='top-down plot of the map')
    parser.add_argument('--json', action='store_true')
    add_live_arguments(parser)
    parser.set_defaults(func=run)


def add_live_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the live graph (teach without --bag, and repeat)."""
    live = parser.add_argument_group('live graph (DDS)')
    live.add_argument('--sim', action='store_true', help='run on the simulated TurtleBot2')
    live.add_argument('--scenario', default='lab', help='simulator scenario')
    live.add_argument('--rtf', type=positive_float, default=0.5,
                      help='simulator speed relative to the wall clock')
    live.add_argument('--lockstep', action='store_true',
                      help='with --sim: the simulator steps a frame when the graph has answered '
                           'the last (results independent of the machine; --rtf is ignored)')
    live.add_argument('--timeout', type=positive_float, default=None,
                      help='stop after this many s')
    live.add_argument('--cmd-vel', default='cmd_vel',
                      help='velocity topic (kobuki_ros: commands/velocity)')
    live.add_argument('--remap', nargs='*', default=[], metavar='FROM:=TO',
                      help='topic remappings for every node (e.g. camera/image_raw:=/zed/rgb)')
    live.add_argument('--params-file', default='', metavar='YAML',
                      help="a ROS 2 parameters file (sections per node, or /**) used instead "
                           "of config/<node>.yaml; what it leaves out keeps its default (teach "
                           "--bag: the camera_* mount of its semantic_mapper section)")
    add_own_process_argument(live)
    live.add_argument('--record', default='', metavar='BAG.mcap',
                      help="record the graph's topics (/tf, poses, maps, markers, status; "
                           'config/bag_recorder.yaml) into this MCAP bag')


def add_own_process_argument(parser: argparse._ActionsContainer) -> None:
    """``--own-process NODE...``: these nodes each in a process of its own (checked by
    ``GraphSpec``: a ConfigError names a node the graph has not)."""
    parser.add_argument('--own-process', nargs='*', default=None, metavar='NODE',
                        help='run these nodes each in a process of its own beside the '
                             "bringup's (not in lockstep), e.g. path_follower slam_frontend: "
                             "a node alone waits for no other's Python (default: the "
                             "bringup's DEFAULT_OWN_PROCESS, slam_frontend; with no NODE, "
                             "every node in the bringup's process)")


def own_process_of(args: argparse.Namespace) -> tuple[str, ...] | None:
    """``--own-process``'s nodes (None: not given, the bringup's default)."""
    return None if args.own_process is None else tuple(args.own_process)


def remappings(items: list[str]) -> dict[str, str]:
    """``FROM:=TO`` items as a dict; ConfigError naming a malformed one or a bad topic name."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    from semantic_vtr.errors import ConfigError
    out = {}
    for item in items:
        src, sep, dst = item.partition(':=')
        if not sep or not src or not dst:
            raise ConfigError(f'a remapping is FROM:=TO, got {item!r}')
        for name in (src, dst):
            try:
                validate_topic_name(name)
            except InvalidTopicNameException as err:
                why = str(err).splitlines()[0].removeprefix('Invalid topic name: ')
                raise ConfigError(f'remapping {item!r}: {name!r} is no topic name ({why})') \
                    from None
        out[src] = dst
    return out


def prepare_process(spec: Any) -> None:
    """What this process needs before its ``rclpy.init`` to run ``spec`` (a GraphSpec): where
    nodes run apart, the Fast DDS profile that carries camera images between processes in
    shared memory (without it, over UDP, SLAM apart lost most frames: a live teach run kept 3
    keyframes where it keeps 50)."""
    if spec.own_process:
        from semantic_vtr.bringup.processes import use_large_data_profile
        use_large_data_profile()


def run_live(args: argparse.Namespace, spec_kwargs: dict[str, object]) -> int:
    """Run the live graph with rclpy's default context (ROS_DOMAIN_ID, visible to RViz)."""
    import rclpy

    from semantic_vtr.bringup import GraphSpec, run_graph
    from semantic_vtr.nodes.common import init_owning_signals
    spec = GraphSpec(scenario=args.scenario, real_time_factor=args.rtf,
                     model_path=args.model or '', cmd_vel_topic=args.cmd_vel,
                     remap=remappings(args.remap), lockstep=args.lockstep,
                     params_file=args.params_file, record=args.record,
                     own_process=own_process_of(args),
                     **spec_kwargs)  # type: ignore[arg-type]
    prepare_process(spec)
    init_owning_signals()  # the graph's nodes destroyed before the context shuts down
    try:
        summary = run_graph(spec, args.timeout, log=lambda m: sys.stdout.write(m + '\n'))
    finally:
        rclpy.try_shutdown()
    sys.stdout.write(json.dumps(summary, indent=1) + '\n')
    if spec.mode == 'teach':
        if spec.sim_start is not None and summary.get('ended') != 'teach route done':
            sys.stderr.write(f"semantic-vtr teach: error: the scripted teach drive did not "
                             f"finish its route ({summary.get('ended')}): {args.out} holds "
                             'only what was driven\n')
            return 1
        return 0 if summary.get('objects') and 'map' in summary else 1
    return 0 if summary.get('follower_state') == 'ARRIVED' else 1


def run(args: argparse.Namespace) -> int:
    if args.bag is None:
        return run_live(args, {'mode': 'teach', 'map_path': args.out,
                               'sim_start': 'teach' if args.sim else None})
    from semantic_vtr.core.engine.detection_stage import make_detector
    from semantic_vtr.core.engine.mapping_stage import MappingStageConfig
    from semantic_vtr.core.mapper import MapperConfig
    from semantic_vtr.core.params import node_config
    from semantic_vtr.errors import BagError
    from semantic_vtr.io.offline_slam import why_no_frames
    from semantic_vtr.io.offline_teach import teach_from_bag
    from semantic_vtr.core.coverage import route_coverage
    # the camera mount as the semantic_mapper node gets it (config/ or --params-file)
    mount = node_config(MappingStageConfig, 'semantic_mapper',
                        params_file=args.params_file or None).mount
    mapper = MapperConfig(lifting=args.lifting, fusion=args.lifting)
    # the detector as the detector node gets it, --model and --tiles over its parameters
    overrides = {k: v for k, v in (('model_path', args.model), ('tiles', args.tiles))
                 if v is not None}
    detector = make_detector(args.params_file or None, **overrides) \
        if args.detections == 'detector' else None
    run_ = teach_from_bag(args.bag, detector, mapper, detections=args.detections, mount=mount)
    if run_.frames == sum(run_.refused.values()):  # nothing reached SLAM
        raise BagError(f'{args.bag}: no frame to teach on: '
                       f'{why_no_frames(run_.frames, run_.undecodable, run_.refused)}')
    m = run_.teach_map
    path = m.save(args.out)
    cov = route_coverage(m)
    summary = {'map': str(path), 'objects': len(m.objects),
               'labels': dict(Counter(o.label for o in m.objects)),
               'keyframes': len(m.keyframes), 'metric_scale_m_per_unit': m.metric_scale,
               'frames': run_.frames, 'tracked_frames': run_.tracked,
               'mapper': run_.mapper.stats,
               'route_coverage': None if cov is None else cov.to_dict()}
    warning = None if cov is None else cov.warning()
    if warning:
        sys.stderr.write(f'WARNING: {warning}\n')
    if args.plot:
        from semantic_vtr.plotting import plot_teach_map
        summary['plot'] = str(plot_teach_map(m, args.plot))
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=1) + '\n')
    else:
        sys.stdout.write('\n'.join(f'{k}: {v}' for k, v in summary.items()) + '\n')
        for o in m.objects:
            sys.stdout.write(f'  {o.id:3d} {o.label:<14} ({o.position[0]: .3f}, '
                             f'{o.position[1]: .3f}, {o.position[2]: .3f})  obs '
                             f'{o.observations}\n')
    if not m.objects:
        sys.stderr.write(f'semantic-vtr teach: error: {args.bag}: no object was mapped '
                         f'({run_.tracked} of {run_.frames} frames tracked by SLAM): a repeat '
                         'could not relocalise on this map\n')
        return 1
    return 0
