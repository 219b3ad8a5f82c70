"""``semantic-vtr``: one command line for bags, maps, the simulator, offline runs and benchmarks.

Each sub-command lives in its own module under :mod:`semantic_vtr.cli` and registers itself in
:data:`COMMANDS`. Known errors are printed on one line and give exit code 1 (2 for usage errors).
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
import traceback

from semantic_vtr import __version__
from semantic_vtr.errors import printable, SemanticVtrError

__all__ = ['main', 'COMMANDS']

# sub-command -> (module that defines ``add_arguments(parser)``, help). The modules import their
# heavy dependencies (rclpy, OpenCV, MuJoCo) inside the handlers, so ``--help`` stays fast.
COMMANDS: dict[str, tuple[str, str]] = {
    'bag': ('semantic_vtr.cli.bag_cmd', 'inspect and play MCAP bags'),
    'map': ('semantic_vtr.cli.map_cmd', 'validate and show teach-map files'),
    'sim': ('semantic_vtr.cli.sim_cmd', 'the simulated TurtleBot2 world: assets, record, plot'),
    'detect': ('semantic_vtr.cli.detect_cmd', 'run the ONNX detector on image files'),
    'slam': ('semantic_vtr.cli.slam_cmd', 'run the monocular SLAM front-end on a bag (TUM out)'),
    'teach': ('semantic_vtr.cli.teach_cmd', 'build a teach map: offline from a bag, or live '
                                           '(the DDS graph, simulator or robot)'),
    'repeat': ('semantic_vtr.cli.repeat_cmd', 'repeat a taught route live: the DDS graph to '
                                             'cmd_vel (simulator or robot)'),
    'relocalize': ('semantic_vtr.cli.relocalize_cmd',
                   'relocalise a repeat object map against a teach map (exit 3: not relocalised)'),
    'reloc-replay': ('semantic_vtr.cli.reloc_replay_cmd',
                     "a recorded repeat's relocalisations made again by this code "
                     '(bench repeat --record-reloc), scored against the truth'),
    'bench': ('semantic_vtr.cli.bench_cmd', 'benchmarks that print measured figures (JSON)'),
    'demo': ('semantic_vtr.cli.demo_cmd', 'the main job: run the pipeline in the simulator'),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='semantic-vtr', description='Monocular semantic visual teach and repeat.')
    parser.add_argument('--version', action='version', version=f'semantic-vtr {__version__}')
    parser.add_argument('-v', '--verbose', action='store_true', help='debug logging')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name, (module, help_text) in COMMANDS.items():
        cmd = sub.add_parser(name, help=help_text, description=help_text)
        cmd.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(cmd)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format='%(levelname)s %(name)s: %(message)s')
    if not getattr(args, 'command', None):
        parser.print_help()
        return 2
    handler = getattr(args, 'func', None)
    if handler is None:
        parser.parse_args([args.command, '--help'])
        return 2
    try:
        return int(handler(args) or 0)
    except SemanticVtrError as err:
        print(f'semantic-vtr {args.command}: error: {printable(str(err), 500)}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except OSError as err:  # a file that cannot be read or written, a full disk
        print(f'semantic-vtr {args.command}: error: {printable(str(err), 500)}', file=sys.stderr)
        return 1
    except Exception as err:  # noqa: BLE001 (a bug: one line, the traceback with --verbose)
        if args.verbose:
            traceback.print_exc()
        print(f'semantic-vtr {args.command}: internal error: {type(err).__name__}: '
              f'{printable(str(err), 500)} (run with --verbose for the traceback)',
              file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
