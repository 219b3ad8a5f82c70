"""``semantic-vtr repeat --map MAP --direction forward|backward``: start the live repeat graph
(``semantic_vtr.bringup``): SLAM + detector + mapper -> relocaliser -> follower -> ``cmd_vel``,
on the simulator with ``--sim START`` (a protocol start such as ``fwd04`` or ``x,y,yaw_deg``)
or on a real robot's topics. Exit 0 when the follower ARRIVED."""
from __future__ import annotations

import argparse

from semantic_vtr.cli.teach_cmd import add_live_arguments, run_live


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--map', required=True, help='teach-map file')
    parser.add_argument('--direction', choices=('forward', 'backward'), default='forward')
    parser.add_argument('--controller', choices=('pursuit', 'paper'), default='pursuit')
    parser.add_argument('--method', choices=('robust', 'paper'), default='robust',
                        help='relocalisation method')
    parser.add_argument('--model', default=None, help='ONNX detector (default YOLOX-Nano)')
    parser.add_argument('--start', default=None, metavar='START',
                        help='with --sim: the start pose (a run name or x,y,yaw_deg; default '
                             'fwd01 / bwd01 by direction)')
    add_live_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    start = None
    if args.sim:
        start = args.start or ('fwd01' if args.direction == 'forward' else 'bwd01')
    return run_live(args, {'mode': 'repeat', 'map_path': args.map, 'direction': args.direction,
                           'controller': args.controller, 'reloc_method': args.method,
                           'sim_start': start})
