"""``semantic-vtr reloc-replay RECORD... [--set NAME=VALUE ...] [--params-file F] [--calls]
[--json]``: the relocalisations of recorded repeat runs (``bench repeat --trace --record-reloc
DIR``) made again by this code's relocaliser, with the recorded parameters or changed ones, and
scored against the truth beside what the run recorded: fixes, right (within 0.15 m) and wrong
(beyond 0.5 m) ones, right estimates the view check refused, search hypotheses. Open loop: the
robot moves as it did when recorded (:mod:`~semantic_vtr.bench.reloc_record`).
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('records', nargs='+', metavar='RECORD',
                        help='.reloc.jsonl.gz files of bench repeat --record-reloc')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help="a relocalizer parameter for the replay (as config/relocalizer."
                             "yaml names it; repeatable), over the recorded ones")
    parser.add_argument('--params-file', default=None,
                        help='relocalizer parameters for the replay over the recorded ones '
                             '(e.g. config/relocalizer.yaml: the parameters as they are now)')
    parser.add_argument('--calls', action='store_true',
                        help='list each relocalisation whose decision or error changed')
    parser.add_argument('--json', action='store_true')
    parser.set_defaults(func=run)


def parse_overrides(items: list[str], params_file: str | None) -> dict[str, Any]:
    """``NAME=VALUE`` items (each value read as YAML: 1.0, true, [0.5, 3.5]) over the
    relocalizer's values in ``params_file``; ConfigError for an item without ``=``."""
    import yaml
    from semantic_vtr.core.engine import LocalizationStageConfig
    from semantic_vtr.core.params import file_values
    from semantic_vtr.errors import ConfigError
    values: dict[str, Any] = {}
    if params_file:
        values = file_values(LocalizationStageConfig, 'relocalizer', params_file)
        values.pop('teach_map', None)  # the recorded run's
    for item in items:
        name, eq, text = item.partition('=')
        if not eq or not name.strip():
            raise ConfigError(f'--set {item!r}: expected NAME=VALUE')
        try:
            values[name.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ConfigError(f'--set {item!r}: {err}') from err
    return values


_CHANGED = ('state', 'inliers', 'error_m', 'hypothesis')


def compare(path: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """One record replayed: its recorded and replayed summaries and the calls that changed."""
    from semantic_vtr.bench.reloc_record import read_record, replay
    from semantic_vtr.bench.reloc_trace import summarise_trace, trace_rows
    rec = read_record(path)
    rows = trace_rows(replay(rec, overrides), rec.world, rec.mount)
    changes = [{'t_s': new['t_s'], **{k: [old.get(k), new.get(k)] for k in _CHANGED},
                'reason': new['reason']}
               for old, new in zip(rec.rows, rows) if any(old.get(k) != new.get(k)
                                                          for k in _CHANGED)]
    return {'file': path, 'scenario': rec.scenario, 'run': rec.run, 'system': rec.system,
            'relocalisations': len(rows),
            'recorded': summarise_trace(list(rec.rows), rec.objects, rec.moved,
                                        rec.min_confidence),
            'replayed': summarise_trace(rows, rec.objects, rec.moved, rec.min_confidence),
            'changed': len(changes), 'changes': changes}


def _line(name: str, s: dict[str, Any]) -> str:
    return (f"  {name:9s} fixes {s['fixes']} ({s['fixes_within_0_15_m']} within 0.15 m, "
            f"{s['fixes_beyond_0_5_m']} beyond 0.5 m, first right at {s['first_right_fix_s']} s)"
            f", contradicted {s['contradicted']} ({s['contradicted_within_0_15_m']} right), "
            f"hypotheses {s['search_hypotheses']} ({s['search_hypotheses_within_0_15_m']} "
            f"within 0.15 m, {s['search_hypotheses_beyond_0_5_m']} beyond 0.5 m)")


def run(args: argparse.Namespace) -> int:
    overrides = parse_overrides(args.set, args.params_file)
    results = [compare(p, overrides) for p in args.records]
    if args.json:
        json.dump({'overrides': overrides, 'records': results}, sys.stdout, indent=1)
        sys.stdout.write('\n')
        return 0
    for r in results:
        sys.stdout.write(f"{r['scenario']} {r['run']} ({r['system']}): {r['relocalisations']} "
                         f"relocalisations, {r['changed']} changed\n"
                         f"{_line('recorded', r['recorded'])}\n"
                         f"{_line('replayed', r['replayed'])}\n")
        if args.calls:
            for c in r['changes']:
                diff = ', '.join(f'{k} {a} -> {b}' for k, (a, b) in
                                 ((k, c[k]) for k in _CHANGED) if a != b)
                sys.stdout.write(f"    {c['t_s']:7.2f} s: {diff} ({c['reason'][:100]})\n")
    return 0
