"""``semantic-vtr bench repeat [--full]``: closed-loop repeats in the simulator from the protocol's
starts (10 forward, 7 backward, 7 forward with 5 objects moved) against a teach map built from
the simulated teach drive; per run and aggregated end-point and heading errors, and the paper's
Table I beside them, for four systems side by side: this project, the paper's system (its
relocalisation and controller), odometry only and image-feature (ORB) relocalisation. Without
``--full``: one forward and one backward start."""
from __future__ import annotations

import math
from pathlib import Path
import resource
import statistics
import tempfile
from typing import Any, Iterable, Iterator

import numpy as np

from semantic_vtr.core.coverage import route_coverage
from semantic_vtr.core.detector import Detector
from semantic_vtr.core.image_relocalization import ImageRelocalizer
from semantic_vtr.io.bag_sources import BagStreams
from semantic_vtr.core.engine.detection_stage import make_detector
from semantic_vtr.io.offline_teach import teach_from_bag, TeachRun
from semantic_vtr.io.sim_recorder import plan_runs, record_run, RunSpec
from semantic_vtr.bench.graph_repeat import GRAPH_SYSTEMS, lockstep_repeat, realtime_repeat
from semantic_vtr.errors import ConfigError
from semantic_vtr.bench.mapping_bench import ground_truth_objects
from semantic_vtr.bench.reloc_record import record_path, RelocRecord, write_record
from semantic_vtr.bench.reloc_trace import (repeat_map_truth, summarise_trace,
                                            teach_objects_truth, teach_to_world,
                                            trace_log_line, trace_rows)
from semantic_vtr.pipeline.repeat import node_configs, RepeatResult, run_repeat, SYSTEMS
from semantic_vtr.sim.scenario import taught_route_goals
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.world import SimWorld

__all__ = ['PAPER_TABLE_I', 'repeat_systems', 'run']

PAPER_TABLE_I = {'forward': {'end_error_m': (0.41, 0.26), 'heading_error_deg': (10.5, 9.4)},
                 'backward': {'end_error_m': (0.60, 0.20), 'heading_error_deg': (63.1, 19.2)}}


def _stats(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {'mean': round(statistics.fmean(values), 3),
            'std': round(statistics.pstdev(values), 3), 'median': round(statistics.median(values),
                                                                        3)}


SYSTEM_NOTES = {
    'semantic_vtr': 'this project: robust semantic relocalisation, pursuit controller',
    'paper': "the paper's system: best-pair relocalisation, rotate-then-drive controller",
    'odometry': 'odometry only: assumes the repeat starts at the start of the route',
    'orb_images': 'image features: ORB + PnP against the teach keyframes (as ORB-SLAM)',
}


def _group_summary(g: list[dict[str, Any]]) -> dict[str, Any]:
    done = [r for r in g if r['final_state'] == 'ARRIVED']
    ms = [r['median_frame_ms'] for r in g if r['median_frame_ms']]
    return {'runs': len(g), 'arrived': len(done),
            'end_error_m': _stats([r['end_error_m'] for r in g]),
            'heading_error_deg': _stats([r['heading_error_deg'] for r in g]),
            'within_0_15_m_and_5_deg': sum(1 for r in g if r['end_error_m'] <= 0.15 and
                                           r['heading_error_deg'] <= 5.0),
            'closest_wall_m': min((r['closest_wall_m'] for r in g if 'closest_wall_m' in r),
                                  default=None),
            'closest_prop_m': min((r['closest_prop_m'] for r in g if 'closest_prop_m' in r),
                                  default=None),
            'closest_object_m': min((r['closest_object_m'] for r in g
                                     if 'closest_object_m' in r), default=None),
            'runs_with_contacts': sum(1 for r in g if r.get('contacts')),
            'runs_with_contacts_away_from_start': sum(1 for r in g
                                                      if r.get('contacts_away_from_start')),
            'frame_ms_median': round(float(np.median(ms)), 1) if ms else None,
            'frame_ms_p90': round(float(np.percentile(
                [r['p90_frame_ms'] for r in g if r['p90_frame_ms']], 90)), 1) if ms else None}


def differences(rows: list[dict[str, Any]], other: dict[str, Any]) -> dict[str, Any]:
    """Run for run against another ``bench repeat`` result (the same system and start): the
    differences of the true end point and heading errors, and whether the outcome is the same."""
    theirs = {(r['system'], r['run']): r for r in other.get('runs', [])}
    per = []
    for r in rows:
        o = theirs.get((r['system'], r['run']))
        if o is None:
            continue
        per.append({'system': r['system'], 'run': r['run'],
                    'end_error_m': [r['end_error_m'], o['end_error_m']],
                    'delta_end_error_m': round(abs(r['end_error_m'] - o['end_error_m']), 3),
                    'delta_heading_deg': round(abs(r['heading_error_deg'] -
                                                   o['heading_error_deg']), 2),
                    'same_outcome': r['final_state'] == o['final_state']})
    d = [p['delta_end_error_m'] for p in per]
    return {'against': other.get('graph', 'in-process'), 'runs': per, 'compared': len(per),
            'within_0_05_m': sum(1 for x in d if x <= 0.05),
            'max_delta_end_error_m': max(d, default=None),
            'same_outcome': sum(1 for p in per if p['same_outcome'])}


def _graph_summary(blocks: list[dict[str, Any]]) -> dict[str, Any]:
    """The real-time runs' graph blocks together: frames SLAM dropped of all it was sent,
    the runs' latency percentiles (median over runs and the worst), CPU shares (median over
    runs), the largest graph RSS."""
    sent = sum(b['nodes']['slam_frontend']['received'] for b in blocks)
    done = sum(b['nodes']['slam_frontend']['processed'] for b in blocks)
    lat = [b['image_to_cmd_vel_ms'] for b in blocks if b['image_to_cmd_vel_ms']]
    nodes = blocks[0]['nodes'].keys()
    return {'runs': len(blocks),
            'slam_dropped_fraction': round(1.0 - done / sent, 4) if sent else None,
            'image_to_cmd_vel_ms': {
                'p50_median': round(float(np.median([x['p50'] for x in lat])), 1),
                'p99_median': round(float(np.median([x['p99'] for x in lat])), 1),
                'p99_worst': round(float(max(x['p99'] for x in lat)), 1)} if lat else None,
            'cpu_share_median': {n: round(float(np.median(
                [b['nodes'][n]['cpu_share'] for b in blocks
                 if b['nodes'][n]['cpu_share'] is not None] or [np.nan])), 3) for n in nodes},
            'graph_peak_rss_mb': max((b['graph_peak_rss_mb'] for b in blocks
                                      if b['graph_peak_rss_mb'] is not None), default=None)}


def repeat_systems(sc: Scenario, teach_run: TeachRun, teach_bag: Path,
                   specs: Iterable[RunSpec], systems: Iterable[str], max_time_s: float,
                   graph: str | None = None, teach_path: str = '', rtf: float = 1.0,
                   trace: bool = False, own_process: tuple[str, ...] | None = None
                   ) -> Iterator[tuple[RunSpec, str, RepeatResult]]:
    """Closed-loop repeats of each system from each start against the teach run of
    ``teach_bag`` (built with ``image_features_every`` for the image baseline), yielded one by
    one; the goals are where the teach drive ended (forward) and started (backward).
    ``graph``: None (the stages in this process), ``'lockstep'`` (the DDS node graph, the
    teach map read from ``teach_path``) or ``'realtime'`` (the graph in a process of its own,
    the simulator free-running at ``rtf``, the nodes ``own_process`` each in a process of its
    own beside the bringup's; each result carries a ``graph`` block), for the
    systems the node graph runs; the baselines run in this process. ``trace``: each in-process
    result keeps its relocalisations (``run_repeat``)."""
    goal = taught_route_goals(teach_run.teach_map.metadata)
    assert goal is not None, 'the teach bag has no ground truth'
    camera = BagStreams(teach_bag).camera
    assert camera is not None
    image_reloc = ImageRelocalizer(camera, teach_run.image_keyframes)
    detector = make_detector()  # as the detector node makes it
    # one rendered world for every run (the objects moved into each run's places): a world
    # per run left ~80 MB more resident after each of the first runs
    sc = sc.for_repeat()  # the changes between teach and repeat (light, pictures, people)
    world = SimWorld(sc, segmentation=False)
    try:
        for spec in specs:
            for system in systems:
                mode = graph if system in GRAPH_SYSTEMS else None
                if mode == 'lockstep':
                    res = lockstep_repeat(teach_path, spec, system, goal[spec.kind],
                                          str(sc.path or sc.name), world, max_time_s)
                elif mode == 'realtime':  # a renderer of its own, in the timing thread
                    res, res.graph = realtime_repeat(
                        teach_path, spec, system, goal[spec.kind], sc, rtf, max_time_s,
                        own_process)
                else:
                    res = run_repeat(
                        sc.with_moved_objects() if spec.moved else sc, teach_run.teach_map,
                        detector, spec.start, goal[spec.kind], spec.kind,
                        max_time_s=max_time_s, system=system, image_reloc=image_reloc,
                        world=world, trace=trace)
                yield spec, system, res
    finally:
        world.close()


def summarize(rows: list[dict[str, Any]], systems: Iterable[str]) -> dict[str, Any]:
    """Per system and group (forward, backward, forward with objects moved) the runs'
    summary (:func:`_group_summary`), and the real-time graph blocks together."""
    summary: dict[str, Any] = {}
    for system in systems:
        mine = [r for r in rows if r['system'] == system]
        per: dict[str, Any] = {}
        for group, sel in (('forward', lambda r: r['direction'] == 'forward' and not
                            r['moved_objects']),
                           ('backward', lambda r: r['direction'] == 'backward'),
                           ('forward_moved_objects', lambda r: r['moved_objects'])):
            g = [r for r in mine if sel(r)]
            if g:
                per[group] = _group_summary(g)
        if mine:
            per['all'] = _group_summary(mine)
            per['all']['arrived_wrong_place_0_5_m'] = sum(
                1 for r in mine if r['final_state'] == 'ARRIVED' and r['end_error_m'] > 0.5)
        summary[system] = per
        if any('graph' in r for r in mine):
            per['graph'] = _graph_summary([r['graph'] for r in mine if 'graph' in r])
    return summary


def run_worlds(seeds: Iterable[int], out_dir: Path, log: Any = None,
               changes: tuple[str, ...] = (), **kwargs: Any) -> dict[str, Any]:
    """:func:`run` with the whole protocol in each generated world
    (:func:`~semantic_vtr.sim.generate.write_world`: ``out_dir/world<seed>.yaml``, with a plot
    of the world and where each run of this project ended), the runs of every world together
    in ``runs`` (each with its ``world``), per world and pooled summaries."""
    from semantic_vtr.sim.generate import write_world
    worlds, rows = [], []
    systems = tuple(kwargs.get('systems', SYSTEMS))
    for seed in seeds:
        path, sc = write_world(seed, out_dir / f'world{seed}.yaml', changes)  # (loaded back)
        if log is not None:
            log(f'world {seed}: {sc.room_size[0]:.1f} x {sc.room_size[1]:.1f} m, '
                f'{len(sc.objects)} objects, route {sc.teach_path_length:.1f} m')
        res = run(sc, full=True, log=log, **kwargs)
        for r in res['runs']:
            r['world'] = seed
        rows += res['runs']
        worlds.append({'seed': seed, 'scenario': str(path), 'room_m': list(sc.room_size),
                       'shape': _generated(path).get('shape'), 'objects': len(sc.objects),
                       'route_m': round(sc.teach_path_length, 2),
                       'teach_objects': res['teach_objects'],
                       'teach_route_coverage': res['teach_route_coverage'],
                       **({'teach_objects_truth': res['teach_objects_truth']}
                          if 'teach_objects_truth' in res else {}),
                       'summary': res['summary'],
                       'plot': str(plot_world_runs(sc, res['runs'], out_dir /
                                                   f'world{seed}.png'))})
    return {'worlds': worlds, 'changes': list(changes), 'full_protocol': True,
            'graph': kwargs.get('graph') or
            'in-process', 'systems': {k: SYSTEM_NOTES[k] for k in systems}, 'runs': rows,
            'summary': summarize(rows, systems)}


def _generated(path: Path) -> dict[str, Any]:
    import yaml
    doc = yaml.safe_load(path.read_text()) or {}
    return doc.get('generated', {}) if isinstance(doc, dict) else {}


def plot_world_runs(sc: Scenario, runs: list[dict[str, Any]], out: Path,
                    system: str = 'semantic_vtr') -> Path:
    """The world and, per start of ``system``, an arrow coloured by its outcome (green:
    within 0.15 m and 5 deg; orange: arrived, off; red: not arrived)."""
    from semantic_vtr.plotting import plot_scenario
    poses = []
    for r in runs:
        if r['system'] != system:
            continue
        ok = r['end_error_m'] <= 0.15 and r['heading_error_deg'] <= 5.0
        colour = 'tab:green' if ok else 'tab:orange' if r['final_state'] == 'ARRIVED' \
            else 'tab:red'
        poses.append((r['run'], r['start'][0], r['start'][1], r['start'][2], colour))
    n_ok = sum(1 for p in poses if p[4] == 'tab:green')
    return plot_scenario(sc, out, poses,
                         f'{sc.name}: {system} {n_ok}/{len(poses)} within 0.15 m / 5 deg')


def record_teach(sc: Scenario, bag: Path, detector: Detector | None = None) -> TeachRun:
    """The scenario's teach drive recorded into ``bag`` and its teach run (with the image
    baseline's keyframe features, every 5th tracked frame), its objects found by ``detector``
    (default: the detector node's, :func:`make_detector`)."""
    world = SimWorld(sc)
    try:
        record_run(sc, plan_runs(sc)[0], bag, world=world)
    finally:
        world.close()
    return teach_from_bag(bag, detector or make_detector(), image_features_every=5,
                          mount=sc.camera.mount)


def repeat_time_limit_s(sc: Scenario) -> float:
    """How long a repeat may take: a minute to relocalise and twice the route at the teach
    speed (at least two minutes; the lab's 9.2 m route: about two)."""
    return max(120.0, 60.0 + 2.0 * sc.teach_path_length / sc.teach_speed_mps)


def run(sc: Scenario, full: bool = False, max_time_s: float | None = None,
        systems: tuple[str, ...] = SYSTEMS, starts: list[str] | None = None,
        log: Any = None, graph: str | None = None, rtf: float = 1.0,
        against: dict[str, Any] | None = None, teach_tiles: int | None = None,
        trace: bool = False, record_reloc: str | None = None,
        own_process: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Closed-loop repeats of every system from the protocol's starts (``full``), the given
    ``starts``, or by default one forward and one backward start; each run for at most
    ``max_time_s`` of simulated time (default :func:`repeat_time_limit_s`); the teach map
    built by the detector as the ``detector`` node makes it, or on ``teach_tiles`` crops as
    well if given (0: the whole image only). ``trace``: each run of this project's and the
    paper's system with its relocalisations against the truth (:mod:`~semantic_vtr.bench.
    reloc_trace`; in process only); ``record_reloc``: a directory where each traced run's
    relocaliser inputs are written, to replay them (:mod:`~semantic_vtr.bench.reloc_record`;
    with ``trace``)."""
    if trace and graph is not None:
        raise ConfigError('--trace records the relocalisations in process: not with --graph')
    if record_reloc and not trace:
        raise ConfigError('--record-reloc goes with --trace')
    max_time_s = max_time_s or repeat_time_limit_s(sc)
    runs = plan_runs(sc)
    if starts:
        chosen = plan_runs(sc, starts)  # (ConfigError naming an unknown start)
    else:
        chosen = [r for r in runs if r.kind != 'teach'] if full else \
            [r for r in runs if r.name in ('fwd04', 'bwd01')]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'teach.mcap'
        teach_detector = make_detector(**({} if teach_tiles is None else
                                          {'tiles': teach_tiles}))
        teach_run = record_teach(sc, bag, teach_detector)
        teach = teach_run.teach_map
        teach_path = str(teach.save(Path(tmp) / 'teach.json'))
        coverage = route_coverage(teach)
        if log is not None and coverage is not None:
            log(f'teach map: {len(teach.objects)} objects, {coverage.summary()}')
        if graph is not None and set(systems) - set(GRAPH_SYSTEMS):
            raise ConfigError(f'the node graph runs {GRAPH_SYSTEMS}, not '
                              f'{sorted(set(systems) - set(GRAPH_SYSTEMS))}')
        objects = teach_objects_truth(sc, teach_run) if trace else None
        world = teach_to_world(teach_run, sc.camera.mount) if trace else None
        # the true objects of the runs without and with the objects moved
        truth = {m: ground_truth_objects(sc.with_moved_objects() if m else sc)
                 for m in (False, True)} if trace else {}
        min_confidence = node_configs().following.min_confidence if trace else 0.0
        for spec, system, res in repeat_systems(sc, teach_run, bag, chosen, systems,
                                                max_time_s, graph, teach_path, rtf, trace,
                                                own_process):
            row = {'system': system, 'run': spec.name, 'moved_objects': spec.moved,
                   'start_distance_to_goal_m': round(math.hypot(
                       spec.start[0] - res.goal_pose[0], spec.start[1] - res.goal_pose[1]),
                       3), **res.to_dict(),
                   'p90_frame_ms': round(float(np.percentile(res.frame_ms, 90)), 1)
                   if res.frame_ms else None}
            if res.graph is not None:
                row['graph'] = res.graph
            if objects is not None and system in GRAPH_SYSTEMS:
                row['trace'] = trace_rows(res.relocalisations, world, sc.camera.mount)
                row['trace_summary'] = summarise_trace(row['trace'], objects, spec.moved,
                                                       min_confidence)
                row['trace_summary']['repeat_map'] = repeat_map_truth(
                    res.relocalisations, res.repeat_map, res.repeat_map_id, objects,
                    truth[spec.moved], spec.moved, sc.camera.mount)
                if record_reloc and res.localization is not None:
                    row['reloc_record'] = str(write_record(
                        record_path(record_reloc, sc.name, system, spec.name), RelocRecord(
                            sc.name, spec.name, system, spec.moved, teach, res.localization,
                            world, sc.camera.mount, objects, min_confidence,
                            tuple(res.relocalisations), tuple(row['trace']))))
            rows.append(row)
            if log is not None:
                log(f"{system:13s} {spec.name:12s} {row['final_state']:9s} end "
                    f"{row['end_error_m']:.3f} m heading {row['heading_error_deg']:.1f} deg" +
                    ('\n' + trace_log_line(row['trace_summary']) if 'trace' in row else ''))
    summary = summarize(rows, systems)
    extra = {} if against is None else {'differences': differences(rows, against)}
    return {'scenario': sc.name, 'full_protocol': full, 'graph': graph or 'in-process', **extra,
            'teach_objects': len(teach.objects), 'teach_tiles': teach_detector.config.tiles,
            'teach_route_coverage': None if coverage is None else coverage.to_dict(),
            'teach_image_keyframes': len(teach_run.image_keyframes),
            **({} if objects is None else {'teach_objects_truth': objects}),
            'systems': {k: SYSTEM_NOTES[k] for k in systems}, 'runs': rows,
            'summary': summary, 'paper_table_i': PAPER_TABLE_I,
            'peak_rss_mb_whole_process': round(resource.getrusage(
                resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
            'note': FRAME_NOTES[graph]}


FRAME_NOTES = {
    None: 'frame_ms: the whole pipeline per camera frame in one process (SLAM, detector, '
          'mapper, relocaliser, follower; not the renderer); the peak RSS includes the '
          'simulator and its renderer',
    'lockstep': 'frame_ms: a frame through the DDS node graph in lockstep, rendering, '
                'messages and the control ticks included (not a latency: the nodes run one '
                'after the other); the peak RSS includes the simulator and its renderer',
    'realtime': 'the DDS node graph in a process of its own, the simulator free-running in '
                'this one: each run\'s graph block has what each node received, processed and '
                'dropped (as the topics tell), its CPU share of one core, the image -> cmd_vel '
                'latency and the graph process\'s peak RSS (no renderer in it); the peak RSS '
                'of this process includes the simulator and its renderer'}
