"""``semantic-vtr bag info|play|tf|plot``."""
from __future__ import annotations

import argparse
import json
import sys

from semantic_vtr.cli.argtypes import non_negative_float, positive_float


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='bag_command', metavar='ACTION')
    info = sub.add_parser('info', help='topics, types, counts, duration and rates of a bag')
    info.add_argument('bag', help='.mcap file or rosbag2 directory')
    info.add_argument('--json', action='store_true', help='print JSON')
    info.set_defaults(func=_info)
    play = sub.add_parser('play', help='publish a bag on DDS with its original timing')
    play.add_argument('bag')
    play.add_argument('--topics', nargs='*', default=[], help='topics to play (default all)')
    play.add_argument('--rate', type=positive_float, default=1.0)
    play.add_argument('--start-offset', type=non_negative_float, default=0.0, help='[s]')
    play.add_argument('--loop', action='store_true')
    play.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    play.set_defaults(func=_play)
    tf = sub.add_parser('tf', help="the bag's TF tree (/tf, /tf_static): frames, rates, last "
                                   'transforms')
    tf.add_argument('bag')
    tf.add_argument('--lookup', nargs=2, metavar=('TARGET', 'SOURCE'),
                    help='also the last SOURCE pose in TARGET, through the tree')
    tf.add_argument('--json', action='store_true', help='print JSON')
    tf.set_defaults(func=_tf)
    plot = sub.add_parser('plot', help='a recorded run as RViz shows it in the fixed frame: '
                                       'route, TF path, map markers (PNG)')
    plot.add_argument('bag')
    plot.add_argument('--out', required=True, metavar='PNG')
    plot.add_argument('--fixed-frame', default='map')
    plot.set_defaults(func=_plot)


def _info(args: argparse.Namespace) -> int:
    from semantic_vtr.io.bag import read_info
    info = read_info(args.bag)
    if args.json:
        json.dump(info.to_dict(), sys.stdout, indent=1)
        sys.stdout.write('\n')
    else:
        sys.stdout.write(info.format() + '\n')
    return 0


def _play(args: argparse.Namespace) -> int:
    from semantic_vtr.nodes import bag_player
    ros_args = ['--ros-args', '-p', f'bag:={args.bag}', '-p', f'rate:={args.rate}',
                '-p', f'start_offset_s:={args.start_offset}', '-p',
                f'loop:={"true" if args.loop else "false"}', '-p',
                f'publish_clock:={"false" if args.no_clock else "true"}',
                '-p', 'shutdown_when_done:=true']
    if args.topics:
        ros_args += ['-p', f'topics:=[{",".join(args.topics)}]']
    bag_player.main(ros_args)
    return 0


def _tf(args: argparse.Namespace) -> int:
    import math

    from semantic_vtr.io.tf_tree import read_tf_tree
    tree = read_tf_tree(args.bag)
    out = tree.to_dict()
    if args.lookup:
        T = tree.lookup(*args.lookup)
        out['lookup'] = {'target': args.lookup[0], 'source': args.lookup[1],
                         'xyz': [round(float(v), 4) for v in T[:3, 3]],
                         'yaw_deg': round(math.degrees(math.atan2(T[1, 0], T[0, 0])), 2)}
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write('\n')
    else:
        sys.stdout.write(tree.format() + '\n')
        if args.lookup:
            lk = out['lookup']
            sys.stdout.write(f"{lk['source']} in {lk['target']}: xyz {lk['xyz']}, yaw "
                             f"{lk['yaw_deg']} deg\n")
    return 0 if not tree.conflicts else 1


def _plot(args: argparse.Namespace) -> int:
    from semantic_vtr.io.bag_view import read_bag_view
    from semantic_vtr.plotting import plot_bag_view
    view = read_bag_view(args.bag, args.fixed_frame)
    out = plot_bag_view(view, args.out)
    sys.stdout.write(f'{out}: {len(view.robot)} robot poses, {len(view.route)} route poses, '
                     f'{len(view.markers)} markers\n')
    return 0
