"""Node parameters defined once: on the fields of the frozen configs that the cores use.

A config field becomes a ROS parameter when its ``metadata`` carries a :class:`Param` (made
with :func:`param`): its description, unit, range or choices, whether it may change while the
node runs (``live``), and, where the parameter is given in other units than the core uses
(degrees for radians, turns for radians), its name and the factor between them. A field made
with :func:`group` holds a nested config whose parameters are the node's too (flattened: no
prefix). The nodes declare exactly these (``nodes/common.py: declare_config``), the
``config/<node>.yaml`` files list them with the same defaults (a test compares them), and the
in-process pipeline builds the same configs with the same defaults: one definition each.

>>> from dataclasses import dataclass, field
>>> @dataclass(frozen=True)
... class Limits:
...     speed_mps: float = field(default=0.3, metadata=param('Speed limit.', 'm/s',
...                                                          (0.0, 0.7), live=True))
>>> [(s.name, s.default, s.param.live) for s in param_specs(Limits)]
[('speed_mps', 0.3, True)]
>>> config_from(Limits, {'speed_mps': 0.2})
Limits(speed_mps=0.2)
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, is_dataclass, MISSING, replace
import math
import os
from pathlib import Path
from typing import Any

__all__ = ['Param', 'ParamSpec', 'param', 'group', 'param_specs', 'config_from', 'ros_values',
           'params_file_values', 'file_values', 'node_config']


@dataclass(frozen=True)
class Param:
    """What a ROS user sees of one config field."""

    description: str
    unit: str = ''  # of the ROS parameter ('' for none)
    range: tuple[float, float] | None = None  # inclusive, in the parameter's unit
    choices: tuple[str, ...] = ()
    live: bool = False  # may be set while the node runs (else read-only)
    name: str | None = None  # the parameter's name when it is not the field's
    scale: float = 1.0  # core value = parameter value x scale (degrees -> radians: pi / 180)

    def text(self) -> str:
        """The description with its unit, choices and whether it may change live."""
        out = self.description
        if self.unit:
            out += f' [{self.unit}]'
        if self.choices:
            out += f" (one of: {', '.join(self.choices)})"
        return out + (' Settable at run time.' if self.live else ' Fixed at start-up.')


def param(description: str, unit: str = '', range: tuple[float, float] | None = None, *,
          choices: tuple[str, ...] = (), live: bool = False, name: str | None = None,
          scale: float = 1.0) -> dict[str, Param]:
    """``field(metadata=param(...))``: the field is a node parameter."""
    return {'param': Param(description, unit, range, tuple(choices), live, name, scale)}


def group() -> dict[str, bool]:
    """``field(default_factory=Sub, metadata=group())``: ``Sub``'s parameters are the node's."""
    return {'group': True}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a config: where it lives and its default, in the parameter's unit."""

    name: str
    path: tuple[str, ...]  # field names from the outer config down
    default: Any
    kind: type  # bool, int, float, str or list
    param: Param


def _field_default(f: Any) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    raise TypeError(f'parameter field {f.name} has no default')


def _to_ros(value: Any, scale: float) -> Any:
    if isinstance(value, bool) or scale == 1.0:
        return list(value) if isinstance(value, tuple) else value
    return float(f'{value / scale:.12g}')  # 2 deg, not 2.0000000000000004


def param_specs(cls: type, _path: tuple[str, ...] = ()) -> list[ParamSpec]:
    """The parameters of config class ``cls`` (and of its groups), in field order."""
    out: list[ParamSpec] = []
    for f in fields(cls):
        if f.metadata.get('group'):
            sub = _field_default(f)
            assert is_dataclass(sub), f'group field {f.name} must hold a config'
            out += param_specs(type(sub), _path + (f.name,))
            continue
        p = f.metadata.get('param')
        if p is None:
            continue
        default = _to_ros(_field_default(f), p.scale)
        kind = type(default)
        out.append(ParamSpec(p.name or f.name, _path + (f.name,), default, kind, p))
    names = [s.name for s in out]
    dupes = {n for n in names if names.count(n) > 1}
    assert not dupes, f'{cls.__name__} defines parameter(s) {sorted(dupes)} twice'
    return out


def _from_ros(spec: ParamSpec, value: Any) -> Any:
    if spec.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'parameter {spec.name} must be a number, got {value!r}')
        v = float(value) * spec.param.scale
        if not math.isfinite(v):
            raise ValueError(f'parameter {spec.name} must be finite, got {value!r}')
        return v
    if spec.kind is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ValueError(f'parameter {spec.name} must be an integer, got {value!r}')
    if spec.kind is list:
        return tuple(value)
    if spec.kind in (bool, str) and not isinstance(value, spec.kind):
        raise ValueError(f'parameter {spec.name} must be a {spec.kind.__name__}, got {value!r}')
    return value


def _check(spec: ParamSpec, value: Any) -> None:
    p = spec.param
    if p.choices and value not in p.choices:
        raise ValueError(f"parameter {spec.name} must be one of {', '.join(p.choices)}, got "
                         f'{value!r}')
    if p.range is not None and not p.range[0] <= value <= p.range[1]:
        raise ValueError(f'parameter {spec.name} must be in [{p.range[0]}, {p.range[1]}], got '
                         f'{value!r}')


def config_from(cls: type, values: Mapping[str, Any], base: Any = None) -> Any:
    """A ``cls`` with the parameters in ``values`` (parameter name -> value in its unit) set on
    ``base`` (default: ``cls()``); the others keep their value. Raises ValueError naming the
    parameter for a value of the wrong type, out of its range or choices, or one the config
    itself refuses."""
    config = cls() if base is None else base
    specs = {s.name: s for s in param_specs(cls)}
    unknown = set(values) - set(specs)
    if unknown:
        raise ValueError(f'{cls.__name__} has no parameter(s) {sorted(unknown)}')
    by_path: dict[tuple[str, ...], dict[str, Any]] = {}
    for name, value in values.items():
        spec = specs[name]
        _check(spec, value)
        by_path.setdefault(spec.path[:-1], {})[spec.path[-1]] = _from_ros(spec, value)

    def rebuild(obj: Any, path: tuple[str, ...]) -> Any:
        changes = dict(by_path.get(path, {}))
        for f in fields(obj):
            if f.metadata.get('group') and any(p[:len(path) + 1] == path + (f.name,)
                                               for p in by_path):
                changes[f.name] = rebuild(getattr(obj, f.name), path + (f.name,))
        return replace(obj, **changes) if changes else obj
    try:
        return rebuild(config, ())
    except (TypeError, ValueError) as err:  # the config's own __post_init__ refused it
        raise ValueError(str(err)) from err


def ros_values(config: Any) -> dict[str, Any]:
    """Parameter name -> value (in the parameter's unit) of a config instance."""
    out = {}
    for spec in param_specs(type(config)):
        obj = config
        for name in spec.path:
            obj = getattr(obj, name)
        out[spec.name] = _to_ros(obj, spec.param.scale)
    return out


def params_file_values(path: str | os.PathLike[str], node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` (or of ``/**``) in a ROS 2 parameters file."""
    import yaml
    from semantic_vtr.errors import ConfigError
    try:
        doc = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f'cannot read parameters file {path}: {err}') from err
    values: dict[str, Any] = {}
    for key in ('/**', node, f'/{node}'):
        entry = doc.get(key) if isinstance(doc, dict) else None
        if entry is None:
            continue
        params = entry.get('ros__parameters') if isinstance(entry, dict) else None
        if not isinstance(params, dict):
            raise ConfigError(f'{path}: {key} has no ros__parameters mapping')
        values.update(params)
    return values


def file_values(cls: type, node: str, params_file: str | os.PathLike[str] | None = None
                ) -> dict[str, Any]:
    """The values of ``cls``'s parameters that ``config/<node>.yaml`` (or ``params_file``)
    sets for ``node`` (use_sim_time & co. are not ours: left out)."""
    from semantic_vtr.share import config_path
    values = params_file_values(params_file or config_path(f'{node}.yaml'), node)
    names = {s.name for s in param_specs(cls)}
    return {k: v for k, v in values.items() if k in names}


def node_config(cls: type, node: str, overrides: Mapping[str, Any] | None = None,
                params_file: str | os.PathLike[str] | None = None) -> Any:
    """``cls`` as the node ``node`` gets it from ``config/<node>.yaml`` (or ``params_file``)
    with ``overrides``: what the bringup gives the node, and the in-process pipeline the same
    stage. ConfigError for a parameter the file or an override gets wrong."""
    from semantic_vtr.errors import ConfigError
    values = file_values(cls, node, params_file)
    values.update(overrides or {})
    try:
        return config_from(cls, values)
    except ValueError as err:
        raise ConfigError(f'{node}: {err}') from err
