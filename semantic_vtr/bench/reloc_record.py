"""A closed-loop repeat's relocaliser inputs, recorded and replayed through this code.

``semantic-vtr bench repeat --trace --record-reloc DIR`` writes, for each traced run, what the
relocaliser was given at each relocalisation -- the live map, the repeat keyframes of its view
check, the SLAM pose of the frame -- with the teach map, the relocaliser's parameters, the
teach map -> world similarity and the base's true pose (a gzipped JSON-lines file: a header
line, then one line per relocalisation). ``semantic-vtr reloc-replay FILE`` feeds the same
inputs, in the same order, to this code's :class:`~semantic_vtr.core.engine.LocalizationStage`
(the relocalizer node's stage) with the recorded or changed parameters and scores each new
estimate against the truth as ``--trace`` does: a change to the relocaliser is measured on
the very runs where it matters without driving them again. The replay is open loop: the
robot moves as it did in the recording, whatever the new estimates would have made it do.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import gzip
import json
import os
from pathlib import Path
import re
import tempfile
from typing import Any, Iterator, Mapping

import numpy as np

from semantic_vtr.core.engine import LocalizationStage, LocalizationStageConfig
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.params import config_from, ros_values
from semantic_vtr.core.relocalization import RelocalizationResult, RelocState, Similarity4
from semantic_vtr.core.schemas import SemanticMapMessage
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.core.validation import (as_bool, as_dict, as_float, as_int, as_list, as_str,
                                          as_vector, require)
from semantic_vtr.errors import ConfigError, MapFormatError, SchemaError
from semantic_vtr.pipeline.repeat import RelocalisationEvent

__all__ = ['RECORD_SCHEMA', 'RelocRecord', 'record_path', 'write_record', 'read_record',
           'replay']

RECORD_SCHEMA = 'semantic_vtr/reloc_record'
RECORD_VERSION = 1


@dataclass(frozen=True)
class RelocRecord:
    """One run's relocalisations with everything needed to replay and score them."""

    scenario: str
    run: str
    system: str
    moved: bool
    teach: TeachMap
    localization: LocalizationStageConfig  # as the run's relocaliser had it
    world: Similarity4  # teach map -> world (reloc_trace.teach_to_world)
    mount: CameraMount
    objects: list[dict[str, Any]]  # reloc_trace.teach_objects_truth
    min_confidence: float  # the follower's: a fix below it is not acted on
    # what the relocaliser was given, in order (read back, each result holds only the
    # recorded state and reason: the rest of what it said is in ``rows``)
    events: tuple[RelocalisationEvent, ...]
    rows: tuple[dict[str, Any], ...]  # reloc_trace.trace_rows of the recorded results


def record_path(out_dir: str | os.PathLike[str], scenario: str, system: str, run: str) -> Path:
    """Where ``bench repeat --record-reloc`` writes a run's record."""
    safe = re.sub(r'[^A-Za-z0-9_.-]+', '_', f'{scenario}_{system}_{run}')
    return Path(out_dir) / f'{safe}.reloc.jsonl.gz'


def _matrix(T: Any) -> list[float] | None:
    return None if T is None else [float(v) for v in np.asarray(T, dtype=np.float64).ravel()]


def _event_line(e: RelocalisationEvent, row: dict[str, Any]) -> dict[str, Any]:
    return {'t_s': e.t_s, 'map_id': e.map_id,
            'live': None if e.live is None else e.live.to_dict(),
            'keyframes': None if e.keyframes is None else
            [_matrix(K) for K in np.asarray(e.keyframes).reshape(-1, 4, 4)],
            'T_slam_cam': _matrix(e.T_slam_cam),
            'true_pose': [float(v) for v in e.true_pose], 'row': row}


def write_record(path: str | os.PathLike[str], record: RelocRecord) -> Path:
    """Write ``record`` (atomically: a crash leaves no half file) and return its path."""
    if len(record.rows) != len(record.events):
        raise ValueError(f'{len(record.events)} events but {len(record.rows)} rows')
    w = record.world
    header = {'schema': RECORD_SCHEMA, 'version': RECORD_VERSION, 'scenario': record.scenario,
              'run': record.run, 'system': record.system, 'moved': record.moved,
              'teach_map': record.teach.to_dict(),
              'localization': ros_values(record.localization),
              'world': {'scale': w.scale, 'yaw_rad': w.yaw_rad,
                        'translation': list(w.translation)},
              'mount': ros_values(record.mount), 'objects': record.objects,
              'min_confidence': record.min_confidence}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=p.name, suffix='.tmp')
    try:
        with os.fdopen(fd, 'wb') as raw, gzip.GzipFile(fileobj=raw, mode='wb') as f:
            for line in [header] + [_event_line(e, r) for e, r in zip(record.events,
                                                                      record.rows)]:
                f.write((json.dumps(line, separators=(',', ':')) + '\n').encode())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def _lines(path: Path) -> Iterator[dict[str, Any]]:
    """The file's JSON objects, a line each (MapFormatError without the path: the reader
    adds it)."""
    try:
        with gzip.open(path, 'rt', encoding='utf-8') as f:
            for n, line in enumerate(f, 1):
                doc = json.loads(line)
                if not isinstance(doc, dict):
                    raise MapFormatError(f'line {n}: not a JSON object')
                yield doc
    except (OSError, EOFError, ValueError) as err:  # gzip.BadGzipFile is an OSError
        raise MapFormatError(f'not a relocalisation record: {err}') from err


def _poses(values: Any, what: str, one: bool = False) -> np.ndarray | None:
    """``(N, 4, 4)`` poses (``one``: a 4x4) from their rows of 16, or None."""
    if values is None:
        return None
    try:
        T = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as err:
        raise MapFormatError(f'{what}: no poses: {err}') from err
    if T.size % 16 or (one and T.size != 16) or not np.isfinite(T).all():
        raise MapFormatError(f'{what}: {T.size} values are no finite 4x4 pose(s)')
    return T.reshape(4, 4) if one else T.reshape(-1, 4, 4)


def _ids(value: Any, path: str) -> list[int]:
    return [as_int(v, f'{path}[{i}]', MapFormatError) for i, v in
            enumerate(as_list(value, path, MapFormatError))]


def _row(doc: Any, path: str) -> dict[str, Any]:
    """A recorded trace row (:func:`~semantic_vtr.bench.reloc_trace.trace_rows`), checked."""
    E = MapFormatError
    d = as_dict(doc, path, E)
    opt = (lambda k: None if d.get(k) is None else  # noqa: E731
           as_float(d[k], f'{path}.{k}', E, min_value=0.0))
    state = as_str(require(d, 'state', path, E), f'{path}.state', E)
    if state not in {s.value for s in RelocState}:
        raise E(f'{path}.state: {state!r} is no relocalisation state')
    return {'t_s': as_float(require(d, 't_s', path, E), f'{path}.t_s', E), 'state': state,
            'inliers': as_int(require(d, 'inliers', path, E), f'{path}.inliers', E),
            'second_best_inliers': as_int(d.get('second_best_inliers', 0),
                                          f'{path}.second_best_inliers', E),
            'confidence': as_float(require(d, 'confidence', path, E), f'{path}.confidence', E),
            'error_m': opt('error_m'), 'heading_error_deg': opt('heading_error_deg'),
            'matched': _ids(d.get('matched', []), f'{path}.matched'),
            'view_expected': _ids(d.get('view_expected', []), f'{path}.view_expected'),
            'view_missed': _ids(d.get('view_missed', []), f'{path}.view_missed'),
            'hypothesis': as_bool(d.get('hypothesis', False), f'{path}.hypothesis', E),
            'reason': as_str(require(d, 'reason', path, E), f'{path}.reason', E)}


def _object_truth(doc: Any, path: str) -> dict[str, Any]:
    """A teach object against the truth (:func:`~semantic_vtr.bench.reloc_trace.
    teach_objects_truth`), checked where the summaries read it."""
    E = MapFormatError
    d = as_dict(doc, path, E)
    as_int(require(d, 'id', path, E), f'{path}.id', E)
    as_str(require(d, 'label', path, E), f'{path}.label', E)
    if d.get('true_object') is not None:
        as_str(d['true_object'], f'{path}.true_object', E)
    as_bool(require(d, 'moved_in_moved_runs', path, E), f'{path}.moved_in_moved_runs', E)
    return d


def read_record(path: str | os.PathLike[str]) -> RelocRecord:
    """A record written by :func:`write_record`; MapFormatError naming what is wrong."""
    p = Path(path)
    if not p.is_file():
        raise MapFormatError(f'{path}: no such file')
    E = MapFormatError
    try:
        lines = _lines(p)
        header = next(lines, None)
        if header is None or header.get('schema') != RECORD_SCHEMA or \
                header.get('version') != RECORD_VERSION:
            raise E(f'not a {RECORD_SCHEMA} v{RECORD_VERSION} file')
        w = as_dict(require(header, 'world', 'header', E), 'header.world', E)
        world = Similarity4(
            as_float(require(w, 'scale', 'world', E), 'world.scale', E, min_value=1e-12),
            as_float(require(w, 'yaw_rad', 'world', E), 'world.yaw_rad', E),
            as_vector(require(w, 'translation', 'world', E), 3, 'world.translation', E))
        events, rows = [], []
        for n, e in enumerate(lines, 2):
            at = f'line {n}'
            row = _row(require(e, 'row', at, E), f'{at}.row')
            live = None if require(e, 'live', at, E) is None else \
                SemanticMapMessage.from_dict(as_dict(e['live'], f'{at}.live', E))
            events.append(RelocalisationEvent(
                as_float(require(e, 't_s', at, E), f'{at}.t_s', E),
                RelocalizationResult(RelocState(row['state']), row['reason']),
                _poses(require(e, 'T_slam_cam', at, E), f'{at}.T_slam_cam', one=True),
                as_vector(require(e, 'true_pose', at, E), 3, f'{at}.true_pose', E),
                as_int(require(e, 'map_id', at, E), f'{at}.map_id', E, min_value=0), live,
                _poses(require(e, 'keyframes', at, E), f'{at}.keyframes')))
            rows.append(row)
        return RelocRecord(
            as_str(require(header, 'scenario', 'header', E), 'scenario', E),
            as_str(require(header, 'run', 'header', E), 'run', E),
            as_str(require(header, 'system', 'header', E), 'system', E),
            as_bool(require(header, 'moved', 'header', E), 'moved', E),
            TeachMap.from_dict(require(header, 'teach_map', 'header', E)),
            config_from(LocalizationStageConfig, as_dict(
                require(header, 'localization', 'header', E), 'localization', E)), world,
            config_from(CameraMount, as_dict(require(header, 'mount', 'header', E), 'mount',
                                             E)),
            [_object_truth(o, f'objects[{i}]') for i, o in enumerate(as_list(
                require(header, 'objects', 'header', E), 'objects', E))],
            as_float(require(header, 'min_confidence', 'header', E), 'min_confidence', E),
            tuple(events), tuple(rows))
    except (SchemaError, TypeError, ValueError) as err:  # ... or a config its checks refuse
        raise MapFormatError(f'{path}: {err}') from err


def replay(record: RelocRecord, overrides: Mapping[str, Any] | None = None
           ) -> list[RelocalisationEvent]:
    """The record's relocalisations made again by this code's localisation stage, with the
    recorded parameters and ``overrides`` (parameter name -> value, as the relocalizer node
    takes them); each event as recorded but for its result. ConfigError for a parameter it
    does not have or a value out of its range."""
    try:
        config = config_from(LocalizationStageConfig, dict(overrides or {}),
                             base=record.localization)
    except ValueError as err:
        raise ConfigError(str(err)) from err
    stage = LocalizationStage(record.teach, config)
    out = []
    for e in record.events:
        if e.live is None:
            out.append(e)
            continue
        # as the engine gives them: SLAM's map id, its keyframes, then the live map
        stage.new_map(e.map_id)
        stage.set_keyframes(e.keyframes)
        out.append(replace(e, result=stage.on_map(e.live)))
    return out
