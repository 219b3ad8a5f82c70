"""Scenario files (``config/scenario_*.yaml``): the room, its objects, the camera, the robot and
the paper's protocol (teach route, forward / backward repeat starts, moved-object variants).

New rooms are data, not code. Angles in the YAML are in degrees (``*_deg``), lengths in metres.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from semantic_vtr.core.mount import CameraMount
from semantic_vtr.errors import ConfigError

__all__ = ['ObjectPlacement', 'Prop', 'CameraConfig', 'RobotConfig', 'StartPose', 'Scenario',
           'Lighting', 'PersonWalk', 'Changes',
           'load_scenario', 'resolve_scenario', 'route_goals', 'taught_route_goals']


@dataclass(frozen=True)
class ObjectPlacement:
    """One object of the room: a catalogue model at a pose (its front faces ``yaw_rad``)."""

    name: str
    model: str
    x: float
    y: float
    yaw_rad: float = 0.0
    z: float = 0.0


@dataclass(frozen=True)
class Prop:
    """A plain box of furniture (cabinet, table top, shelf): scenery, never a map object."""

    x: float
    y: float
    size: tuple[float, float, float]  # [m] along its x, y, z
    yaw_rad: float = 0.0
    z: float = 0.0  # base height
    rgba: tuple[float, float, float, float] = (0.45, 0.33, 0.22, 1.0)


@dataclass(frozen=True)
class CameraConfig:
    width: int = 640
    height: int = 360
    fx: float = 264.5  # ZED2 intrinsics scaled to 640x360 (the paper's camera)
    # the camera on the robot (core/mount.py: a TurtleBot2's front camera by default)
    height_m: float = CameraMount.height_m  # optical centre above the floor
    forward_m: float = CameraMount.forward_m  # optical centre ahead of base_link
    pitch_rad: float = CameraMount.pitch_rad  # positive: looking down
    rate_hz: float = 10.0
    jpeg_quality: int = 85
    noise_sigma: float = 0.0  # additive Gaussian pixel noise [grey levels]
    blur_px: float = 0.0  # Gaussian blur sigma [px]
    exposure: float = 1.0  # brightness gain

    @property
    def fovy_rad(self) -> float:
        return 2.0 * math.atan2(self.height / 2.0, self.fx)

    @property
    def mount(self) -> CameraMount:
        """Where this camera sits on the robot (what the nodes' ``camera_*`` parameters say)."""
        return CameraMount(self.forward_m, self.height_m, self.pitch_rad)


@dataclass(frozen=True)
class RobotConfig:
    """Kobuki limits and odometry error model."""

    max_linear_mps: float = 0.7
    max_angular_rps: float = math.pi  # 180 deg/s
    max_linear_accel: float = 1.0  # [m/s^2]
    max_angular_accel: float = 6.0  # [rad/s^2]
    cmd_timeout_s: float = 0.6
    physics_hz: float = 100.0
    odom_rate_hz: float = 50.0
    odom_linear_noise: float = 0.02  # relative std of measured speed
    odom_angular_noise: float = 0.03  # relative std of measured turn rate
    odom_linear_scale: float = 1.01  # systematic wheel-radius error
    odom_angular_bias_rps: float = 0.004  # gyro-like yaw drift
    radius_m: float = 0.175  # the round base (what the bumper and the walls touch)
    height_m: float = 0.45  # the top of the robot (its camera): what stands lower is touched
    contacts: bool = True  # False: the robot passes through walls and objects (no bumper)


@dataclass(frozen=True)
class StartPose:
    name: str
    x: float
    y: float
    yaw_rad: float


@dataclass(frozen=True)
class Lighting:
    """The room's light: an intensity gain on every light (and the walls' glow), its colour
    temperature, and where the key light (the sun) comes from."""

    intensity: float = 1.0  # 0.3-1.5 in the generated changes
    colour_temperature_k: float = 6500.0  # 6500: neutral (the teach run's)
    key_light_azimuth_deg: float | None = None  # None: as built (from the south-west)

    @property
    def rgb(self) -> tuple[float, float, float]:
        """The tint of a black body at the colour temperature, relative to 6500 K (max 1)."""
        t = min(max(self.colour_temperature_k, 1500.0), 12000.0) / 100.0
        r = 1.0 if t <= 66 else min(1.0, 1.293 * (t - 60) ** -0.1332)
        g = min(1.0, 0.3901 * math.log(t) - 0.6318) if t <= 66 else \
            min(1.0, 1.1299 * (t - 60) ** -0.0755)
        b = 1.0 if t >= 66 else 0.0 if t <= 19 else min(1.0, 0.5432 * math.log(t - 10) - 1.1963)
        ref = (1.0, 0.9987, 0.9827)  # the same formula at 6500 K
        rgb = (r / ref[0], g / ref[1], b / ref[2])
        top = max(rgb)
        return (rgb[0] / top, rgb[1] / top, rgb[2] / top)


@dataclass(frozen=True)
class PersonWalk:
    """A person walking back and forth along a polyline through a repeat run."""

    model: str  # a person model of config/sim_models.yaml
    path: tuple[tuple[float, float], ...]
    speed_mps: float = 0.6

    def pose_at(self, t_s: float) -> tuple[float, float, float]:
        """(x, y, heading) after ``t_s`` of walking (there and back, over and over)."""
        pts = np.asarray(self.path, dtype=np.float64)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        total = float(seg.sum())
        if total <= 0.0:
            return float(pts[0, 0]), float(pts[0, 1]), 0.0
        s = (self.speed_mps * t_s) % (2.0 * total)
        back = s > total
        s = 2.0 * total - s if back else s
        k = int(min(np.searchsorted(np.cumsum(seg), s), len(seg) - 1))
        s0 = float(np.cumsum(seg)[k] - seg[k])
        a, b = pts[k], pts[k + 1]
        p = a + (b - a) * ((s - s0) / seg[k] if seg[k] > 0 else 0.0)
        d = (a - b) if back else (b - a)
        return float(p[0]), float(p[1]), math.atan2(float(d[1]), float(d[0]))


@dataclass(frozen=True)
class Changes:
    """What differs in the repeat runs from the teach run (:meth:`Scenario.for_repeat`)."""

    lighting: Lighting | None = None
    texture_seed: int | None = None  # other wall pictures and floor
    people: tuple[PersonWalk, ...] = ()

    @property
    def any(self) -> bool:
        return self.lighting is not None or self.texture_seed is not None or bool(self.people)


@dataclass(frozen=True)
class Scenario:
    """A simulated world and its protocol."""

    name: str
    room_size: tuple[float, float]  # [m] along x, y; the room spans +-size/2 around the origin
    wall_height: float
    texture_seed: int
    objects: tuple[ObjectPlacement, ...]
    teach_waypoints: tuple[tuple[float, float], ...]
    teach_start_yaw_rad: float
    forward_starts: tuple[StartPose, ...] = ()
    backward_starts: tuple[StartPose, ...] = ()
    moved_objects: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    props: tuple[Prop, ...] = ()
    camera: CameraConfig = field(default_factory=CameraConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    teach_speed_mps: float = 0.3
    seed: int = 0
    path: Path | None = None
    moved_runs: int = 7  # the first this many forward starts are also run with objects moved
    changes: Changes = field(default_factory=Changes)  # for the repeat runs (for_repeat)
    lighting: Lighting | None = None  # the light this world renders with (None: as built)
    walkers: tuple[tuple[int, PersonWalk], ...] = ()  # (object index, walk) of moving people

    def with_moved_objects(self) -> Scenario:
        """The variant with the ``moved_objects`` at their new places."""
        objs = []
        for o in self.objects:
            if o.name in self.moved_objects:
                x, y, yaw = self.moved_objects[o.name]
                o = replace(o, x=x, y=y, yaw_rad=yaw)
            objs.append(o)
        return replace(self, objects=tuple(objs), name=f'{self.name}_moved')

    def for_repeat(self) -> Scenario:
        """The world of the repeat runs: the ``changes`` applied (the light, the wall
        pictures and floor, the people walking, appended to the objects), or this one."""
        c = self.changes
        if not c.any:
            return self
        people = tuple(ObjectPlacement(f'person_{k}', w.model, *w.pose_at(0.0)[:2],
                                       w.pose_at(0.0)[2]) for k, w in enumerate(c.people))
        n = len(self.objects)
        return replace(self, objects=self.objects + people,
                       texture_seed=self.texture_seed if c.texture_seed is None
                       else c.texture_seed, lighting=c.lighting or self.lighting,
                       walkers=tuple((n + k, w) for k, w in enumerate(c.people)),
                       changes=Changes())

    @property
    def teach_path_length(self) -> float:
        pts = self.teach_waypoints
        return sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))


def _f(d: dict[str, Any], key: str, default: Any = None) -> float:
    if key not in d:
        if default is None:
            raise ConfigError(f'missing {key!r}')
        return float(default)
    return float(d[key])


def _start(name: str, v: Any) -> StartPose:
    x, y, yaw = (float(t) for t in v)
    return StartPose(name, x, y, math.radians(yaw))


def route_goals(start: tuple[float, float, float], end: tuple[float, float, float]
                ) -> dict[str, tuple[float, float, float]]:
    """Where a taught route ends in the world, per direction, from the teach run's first and
    last ground-truth base poses (x, y, yaw): forward where the teach run ended, backward where
    it started, facing the other way (a robot returning home)."""
    x, y, yaw = start
    return {'forward': (float(end[0]), float(end[1]), float(end[2])),
            'backward': (float(x), float(y), float(yaw) + math.pi)}


def taught_route_goals(metadata: dict[str, Any]) -> dict[str, tuple[float, float, float]] | None:
    """:func:`route_goals` of a teach map's ``metadata.ground_truth_route`` (the simulated
    teach run's first and last base poses), None when it has none."""
    try:
        route = metadata['ground_truth_route']
        start, end = route['start'], route['end']
        return route_goals((float(start[0]), float(start[1]), float(start[2])),
                           (float(end[0]), float(end[1]), float(end[2])))
    except (KeyError, TypeError, ValueError, IndexError):
        return None


def resolve_scenario(name: str | Path) -> Path:
    """A scenario path, or a name of ``config/scenario_<name>.yaml``."""
    p = Path(name)
    if p.is_file():
        return p
    from semantic_vtr.share import config_path
    name = str(name)
    return config_path(f'scenario_{name}.yaml' if not name.endswith('.yaml') else name)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario YAML file."""
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError) as err:
        why = 'nested too deeply' if isinstance(err, RecursionError) else \
            ' '.join(str(err).split())[:300]
        raise ConfigError(f'{p}: cannot read scenario: {why}') from None
    try:
        scenario = _scenario(doc, p)
        _check_finite(scenario, 'scenario')
        return scenario
    except ConfigError as err:
        raise ConfigError(f'{p}: {err}') from err
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as err:
        what = f'missing {err}' if isinstance(err, KeyError) else ' '.join(str(err).split())
        raise ConfigError(f'{p}: invalid scenario ({type(err).__name__}: {what[:300]})') \
            from None


def _section(doc: Any, key: str, kind: type, default: Any) -> Any:
    value = doc.get(key, default)
    value = default if value is None else value
    if not isinstance(value, kind):
        raise ConfigError(f'{key}: expected a {"mapping" if kind is dict else "list"}, got '
                          f'{type(value).__name__}')
    return value


def _check_finite(value: Any, path: str) -> None:
    """ConfigError naming the first NaN or infinite number in the scenario's fields."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f'{path}: must be finite, got {value}')
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            _check_finite(getattr(value, f.name), f'{path}.{f.name}')
    elif isinstance(value, (tuple, list)):
        for i, v in enumerate(value):
            _check_finite(v, f'{path}[{i}]')
    elif isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, f'{path}.{k}')


def _scenario(doc: Any, p: Path) -> Scenario:
    if not isinstance(doc, dict):
        raise ConfigError(f'expected a mapping of scenario keys, got {type(doc).__name__}')
    room = doc['room']
    sx, sy = (float(v) for v in room['size'])
    objects = []
    names = set()
    for o in doc['objects']:
        name = str(o['name'])
        if name in names:
            raise ConfigError(f'duplicate object name {name!r}')
        names.add(name)
        x, y = float(o['x']), float(o['y'])
        if not (abs(x) < sx / 2 and abs(y) < sy / 2):
            raise ConfigError(f'object {name!r} at ({x}, {y}) is outside the room')
        objects.append(ObjectPlacement(name, str(o['model']), x, y,
                                       math.radians(float(o.get('yaw_deg', 0.0))),
                                       float(o.get('z', 0.0))))
    props = tuple(Prop(float(p['x']), float(p['y']),
                       tuple(float(v) for v in p['size']),  # type: ignore[arg-type]
                       math.radians(float(p.get('yaw_deg', 0.0))), float(p.get('z', 0.0)),
                       tuple(float(v) for v in p.get('rgba', (0.45, 0.33, 0.22, 1.0))))
                  for p in doc.get('props', []) or [])
    teach = doc['teach']
    waypoints = tuple((float(a), float(b)) for a, b in teach['waypoints'])
    if len(waypoints) < 2:
        raise ConfigError('teach.waypoints needs at least two points')
    cam_doc = dict(doc.get('camera', {}) or {})
    pitch_deg = float(cam_doc.pop('pitch_deg', 0.0))
    cam = CameraConfig(**cam_doc, pitch_rad=math.radians(pitch_deg))
    robot = RobotConfig(**_section(doc, 'robot', dict, {}))
    repeat = _section(doc, 'repeat', dict, {})
    moved = {str(k): (float(v[0]), float(v[1]), math.radians(float(v[2])))
             for k, v in _section(doc, 'moved_objects', dict, {}).items()}
    unknown = set(moved) - names
    if unknown:
        raise ConfigError(f'moved_objects names unknown objects {sorted(unknown)}')
    return Scenario(
        name=str(doc.get('name', p.stem)), room_size=(sx, sy),
        wall_height=_f(room, 'wall_height', 2.8), texture_seed=int(room.get('texture_seed', 1)),
        objects=tuple(objects), teach_waypoints=waypoints,
        teach_start_yaw_rad=math.radians(float(teach.get('start_yaw_deg', 0.0))),
        forward_starts=tuple(_start(f'fwd{i + 1:02d}', v)
                             for i, v in enumerate(repeat.get('forward', []))),
        backward_starts=tuple(_start(f'bwd{i + 1:02d}', v)
                              for i, v in enumerate(repeat.get('backward', []))),
        moved_objects=moved, props=props, camera=cam, robot=robot,
        teach_speed_mps=float(teach.get('speed_mps', 0.3)), seed=int(doc.get('seed', 0)),
        path=p, moved_runs=_count(repeat.get('moved_runs', 7), 'repeat.moved_runs'),
        changes=_changes(_section(doc, 'changes', dict, {})))


def _changes(doc: dict[str, Any]) -> Changes:
    """``changes:`` -- ``lighting: {intensity, colour_temperature_k, key_light_azimuth_deg}``,
    ``textures: {seed}``, ``people: [{model, path: [[x, y], ...], speed_mps}]``."""
    unknown = set(doc) - {'lighting', 'textures', 'people'}
    if unknown:
        raise ConfigError(f'changes: unknown key(s) {sorted(unknown)} (lighting, textures, '
                          'people)')
    light = None
    if doc.get('lighting') is not None:
        ld = dict(doc['lighting'])
        az = ld.get('key_light_azimuth_deg')
        light = Lighting(float(ld.get('intensity', 1.0)),
                         float(ld.get('colour_temperature_k', 6500.0)),
                         None if az is None else float(az))
        if not 0.05 <= light.intensity <= 5.0:
            raise ConfigError(f'changes.lighting.intensity: 0.05-5, got {light.intensity}')
    tex = doc.get('textures')
    seed = None if tex is None else _count(dict(tex).get('seed'), 'changes.textures.seed')
    people = []
    for i, w in enumerate(doc.get('people') or []):
        path = tuple((float(a), float(b)) for a, b in w['path'])
        if len(path) < 2:
            raise ConfigError(f'changes.people[{i}].path needs at least two points')
        people.append(PersonWalk(str(w['model']), path, float(w.get('speed_mps', 0.6))))
    return Changes(light, seed, tuple(people))


def _count(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 1000:
        raise ConfigError(f'{key}: expected a count 0-1000, got {value!r}')
    return value
