"""Generated worlds (``semantic-vtr sim generate --seed N``): rooms the system was never tuned
on, with the paper's protocol, as scenario YAML documents (:mod:`semantic_vtr.sim.scenario`).

A world is a room of 5-12 m a side -- a rectangle, an L (a corner filled by a block) or two
rooms joined by a door (an inner wall with a gap) -- with 12-30 objects of the classes the
detector recognises (``config/sim_models.yaml``; labels repeat), most against a wall facing
into the room, some standing free, and a few plain props; a teach route of 8-25 m with 2-6
turns of 30-120 deg that keeps 1 m from every object and 0.6 m from the walls, never
crossing or running along itself; and repeat starts
as the paper's protocol has them: 0.5-4 m from the route, 0-180 deg off its direction (most
more than 90), each checked free together with the initial motion the robot makes there;
a quarter of the objects moved 0.6-1.5 m for the moved-object runs. A world's protocol is 8
runs: 4 forward, 2 backward, and the first 2 forward starts with the objects moved.

Everything is drawn from ``numpy.random.default_rng(seed)``: a seed is a world.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.errors import ConfigError
from semantic_vtr.sim.scenario import Scenario

__all__ = ['WorldLimits', 'generate_world', 'model_sizes', 'write_world', 'MODEL_WEIGHTS',
           'CHANGES']

# model -> weight: the detector's good models (../shared/SIM_ASSETS.md), chairs the commonest
MODEL_WEIGHTS = {
    'chair2': 7, 'chair': 7, 'oak_chair': 5, 'plastic_chair': 5, 'chair4': 5,
    'plant': 6, 'little_plant': 4, 'spider_plant': 5, 'wall_flat_tv': 6, 'tv': 3,
    'red_wine': 4, 'wine_bottle': 3, 'teddy_bear': 3, 'burlap_sofa': 3, 'sofa2': 2,
    'laptop': 2, 'alarm_clock': 2}
WALL_ONLY = {'wall_flat_tv'}  # hung on a wall, 0.65 m up
PROP_RGBA = (0.45, 0.33, 0.22, 1.0)
WALL_RGBA = (0.78, 0.76, 0.70, 1.0)


@dataclass(frozen=True)
class WorldLimits:
    """The ranges a world is drawn from (the issue's protocol; lengths in m, angles in deg)."""

    side_m: tuple[float, float] = (5.0, 12.0)
    objects: tuple[int, int] = (12, 30)
    route_m: tuple[float, float] = (8.0, 25.0)
    turns: tuple[int, int] = (2, 6)
    turn_deg: tuple[float, float] = (30.0, 120.0)
    object_clearance_m: float = 1.0  # route to an object's footprint
    wall_clearance_m: float = 0.6  # route to a wall or a prop
    start_distance_m: tuple[float, float] = (0.5, 4.0)
    forward_starts: int = 4
    backward_starts: int = 2
    moved_runs: int = 2
    moved_fraction: float = 0.25
    moved_distance_m: tuple[float, float] = (0.6, 1.5)


@dataclass
class _Box:
    """An obstacle on the floor: centre, yaw, half sizes (an object's or a prop's footprint)."""

    x: float
    y: float
    yaw: float
    hx: float
    hy: float

    def distance(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance of points (N, 2) to the box (0 inside)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = p - (self.x, self.y)
        lx, ly = np.abs(c * d[:, 0] + s * d[:, 1]), np.abs(-s * d[:, 0] + c * d[:, 1])
        return np.hypot(np.maximum(lx - self.hx, 0.0), np.maximum(ly - self.hy, 0.0))


@dataclass
class _Room:
    half: tuple[float, float]
    walls: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]  # p0 p1 n
    blocks: list[_Box]  # inner walls and the L's block: props of wall height
    shape: str

    def wall_distance(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        hx, hy = self.half
        d = np.minimum(np.minimum(hx - p[:, 0], hx + p[:, 0]),
                       np.minimum(hy - p[:, 1], hy + p[:, 1]))
        for b in self.blocks:
            db = b.distance(p)
            d = np.minimum(d, np.where(db > 0, db, -1.0))
        return d


def _room(rng: np.random.Generator, lim: WorldLimits) -> _Room:
    w, h = (float(rng.uniform(*lim.side_m)) for _ in range(2))
    hx, hy = w / 2, h / 2
    shape = str(rng.choice(['rectangle', 'rectangle', 'L', 'two_rooms']))
    blocks: list[_Box] = []
    corners = [np.array(c, dtype=float) for c in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
    walls = []
    if shape == 'L' and min(w, h) >= 6.0:
        sx, sy = rng.choice([-1.0, 1.0], 2)
        bx, by = w * rng.uniform(0.3, 0.42), h * rng.uniform(0.3, 0.42)
        blocks.append(_Box(sx * (hx - bx / 2), sy * (hy - by / 2), 0.0, bx / 2, by / 2))
        # the block's two faces into the room
        ex, ey = sx * (hx - bx), sy * (hy - by)
        walls += [(np.array([ex, sy * hy]), np.array([ex, ey]), np.array([-sx, 0.0])),
                  (np.array([ex, ey]), np.array([sx * hx, ey]), np.array([0.0, -sy]))]
        corner = np.array([sx * hx, sy * hy])
        for a, b in zip(corners, corners[1:] + corners[:1]):  # the outer walls, cut by the block
            a2, b2 = a.copy(), b.copy()
            for q in (a2, b2):
                if np.allclose(q, corner):
                    axis = 0 if abs(a[1] - b[1]) < 1e-9 else 1
                    q[axis] = ex if axis == 0 else ey
            walls.append((a2, b2, _inward(a2, b2)))
    elif shape == 'two_rooms' and w >= 6.0:
        xw, door = float(rng.uniform(-0.1, 0.1) * w), 1.6
        yd = float(rng.uniform(-hy + 1.2, hy - 1.2 - door))
        for y0, y1 in ((-hy, yd), (yd + door, hy)):
            if y1 - y0 > 0.05:
                blocks.append(_Box(xw, (y0 + y1) / 2, 0.0, 0.06, (y1 - y0) / 2))
                walls += [(np.array([xw - 0.06, y0]), np.array([xw - 0.06, y1]),
                           np.array([-1.0, 0.0])),
                          (np.array([xw + 0.06, y0]), np.array([xw + 0.06, y1]),
                           np.array([1.0, 0.0]))]
        walls += [(a, b, _inward(a, b)) for a, b in zip(corners, corners[1:] + corners[:1])]
    else:
        shape = 'rectangle'
        walls += [(a, b, _inward(a, b)) for a, b in zip(corners, corners[1:] + corners[:1])]
    return _Room((hx, hy), walls, blocks, shape)


def _inward(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The normal of an outer wall a -> b (counter-clockwise corners) into the room."""
    d = (b - a) / np.linalg.norm(b - a)
    return np.array([-d[1], d[0]])


def _footprint(size_m: tuple[float, float, float]) -> tuple[float, float]:
    return size_m[0] / 2.0, size_m[1] / 2.0


def _objects(rng: np.random.Generator, lim: WorldLimits, room: _Room,
             sizes: dict[str, tuple[float, float, float]]) -> list[dict[str, Any]]:
    keys = [k for k in MODEL_WEIGHTS if k in sizes]
    p = np.array([MODEL_WEIGHTS[k] for k in keys], dtype=float)
    n = int(rng.integers(lim.objects[0], lim.objects[1] + 1))
    placed: list[dict[str, Any]] = []
    boxes: list[_Box] = []
    for _ in range(40 * n):
        if len(placed) >= n:
            break
        model = str(rng.choice(keys, p=p / p.sum()))
        obj = _place(rng, room, model, sizes[model], boxes, free_standing=rng.random() < 0.2)
        if obj is not None:
            obj['name'] = f'{model}_{len(placed)}'
            placed.append(obj)
            boxes.append(obj.pop('_box'))
    if len(placed) < lim.objects[0]:
        raise ConfigError(f'could place only {len(placed)} objects')
    return placed


def _place(rng: np.random.Generator, room: _Room, model: str, size: tuple[float, float, float],
           boxes: list[_Box], free_standing: bool) -> dict[str, Any] | None:
    """A pose for ``model``: against a wall facing into the room, or standing free; None if
    where it was drawn it would overlap something."""
    hx, hy = _footprint(size)
    z = 0.0
    if free_standing and model not in WALL_ONLY:
        x, y = (float(rng.uniform(-h + 1.0, h - 1.0)) for h in room.half)
        yaw = float(rng.uniform(-math.pi, math.pi))
    else:
        a, b, nrm = room.walls[int(rng.integers(len(room.walls)))]
        length = float(np.linalg.norm(b - a))
        if length < 2 * hy + 0.4:
            return None
        t = float(rng.uniform(hy + 0.2, length - hy - 0.2))
        off = 0.08 if model in WALL_ONLY else hx + 0.06
        x, y = a + (b - a) / length * t + nrm * off
        yaw = math.atan2(nrm[1], nrm[0])
        z = 0.65 if model in WALL_ONLY else 0.0
    box = _Box(float(x), float(y), yaw, hx, hy)
    centre = np.array([[x, y]])
    if room.wall_distance(centre)[0] < (0.05 if model in WALL_ONLY else min(hx, hy)):
        return None
    if any(b.distance(centre)[0] < max(hx, hy) + 0.15 for b in boxes):
        return None
    return {'model': model, 'x': round(float(x), 3), 'y': round(float(y), 3),
            'yaw_deg': round(math.degrees(yaw), 1), 'z': z, '_box': box}


def _clear(points: NDArray[np.float64], room: _Room, boxes: list[_Box], objects_m: float,
           walls_m: float) -> bool:
    if (room.wall_distance(points) < walls_m).any():
        return False
    return all((b.distance(points) >= objects_m).all() for b in boxes)


def _segment(a: NDArray[np.float64], b: NDArray[np.float64], step: float = 0.1
             ) -> NDArray[np.float64]:
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    return a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]


def _route(rng: np.random.Generator, lim: WorldLimits, room: _Room, boxes: list[_Box]
           ) -> list[NDArray[np.float64]] | None:
    turns = int(rng.integers(lim.turns[0], lim.turns[1] + 1))
    clear = (lambda pts: _clear(pts, room, boxes, lim.object_clearance_m,  # noqa: E731
                                lim.wall_clearance_m))
    for _ in range(200):
        p = np.array([rng.uniform(-h + 0.6, h - 0.6) for h in room.half])
        if not clear(p[None]):
            continue
        heading = float(rng.uniform(-math.pi, math.pi))
        pts = [p]
        for k in range(turns + 1):
            for _ in range(40):
                turn = 0.0 if k == 0 else math.radians(rng.uniform(*lim.turn_deg)) * \
                    rng.choice([-1.0, 1.0])
                h = heading + turn
                q = pts[-1] + float(rng.uniform(1.5, 4.5)) * np.array([math.cos(h), math.sin(h)])
                seg = _segment(pts[-1], q)
                if clear(seg) and _apart(seg, pts[:-1], 1.2):
                    pts.append(q)
                    heading = h
                    break
            else:
                break
        length = sum(float(np.linalg.norm(b - a)) for a, b in zip(pts, pts[1:]))
        if len(pts) == turns + 2 and lim.route_m[0] <= length <= lim.route_m[1] and \
                np.linalg.norm(pts[-1] - pts[0]) >= 2.0:  # forward and backward goals apart
            return pts
    return None


def _apart(seg: NDArray[np.float64], earlier: list[NDArray[np.float64]], gap: float) -> bool:
    """A new segment stays ``gap`` from the route before its previous segment (the route
    neither crosses nor runs along itself: which part a robot is on stays clear)."""
    if len(earlier) < 2:
        return True
    old = np.concatenate([_segment(a, b) for a, b in zip(earlier, earlier[1:])])
    return bool((np.hypot(*(seg[:, None, :] - old[None, :, :]).transpose(2, 0, 1)) >= gap).all())


def _polyline_distance(p: NDArray[np.float64], pts: list[NDArray[np.float64]]
                       ) -> tuple[float, float, NDArray[np.float64]]:
    """Distance of ``p`` to the route, the route's heading at the nearest point, and that
    point."""
    best: tuple[float, float, NDArray[np.float64]] = (math.inf, 0.0, pts[0])
    for a, b in zip(pts, pts[1:]):
        d = b - a
        t = float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0))
        dist = float(np.linalg.norm(p - (a + t * d)))
        if dist < best[0]:
            best = (dist, math.atan2(d[1], d[0]), a + t * d)
    return best


def _initial_motion(x: float, y: float, yaw: float) -> NDArray[np.float64]:
    """Where the paper's initial motion (:class:`~semantic_vtr.sim.operator.InitialMotion`:
    a 2.5 s arc at 0.15 m/s, 0.25 rad/s, then a slow turn) takes the base."""
    t = np.linspace(0.0, 2.5, 12)
    yaws = yaw + 0.25 * t
    xs = x + 0.15 / 0.25 * (np.sin(yaws) - math.sin(yaw))
    ys = y - 0.15 / 0.25 * (np.cos(yaws) - math.cos(yaw))
    return np.stack([xs, ys], axis=1)


def _starts(rng: np.random.Generator, lim: WorldLimits, room: _Room, boxes: list[_Box],
            pts: list[NDArray[np.float64]], n: int, backward: bool,
            taken: list[NDArray[np.float64]]) -> list[list[float]]:
    out: list[list[float]] = []
    for _ in range(4000):
        if len(out) >= n:
            break
        p = np.array([rng.uniform(-h + 0.4, h - 0.4) for h in room.half])
        dist, heading, nearest = _polyline_distance(p, pts)
        if not lim.start_distance_m[0] <= dist <= lim.start_distance_m[1]:
            continue
        if (room.wall_distance(_segment(p, nearest)) <= 0.0).any():  # the route behind a wall
            continue
        if any(np.linalg.norm(p - q) < 0.6 for q in taken):
            continue
        travel = heading + (math.pi if backward else 0.0)
        off = math.radians(rng.uniform(90.0, 180.0) if rng.random() < 0.75 else
                           rng.uniform(0.0, 90.0)) * rng.choice([-1.0, 1.0])
        yaw = math.atan2(math.sin(travel + off), math.cos(travel + off))
        if not _clear(_initial_motion(p[0], p[1], yaw), room, boxes, 0.35, 0.35):
            continue
        taken.append(p)
        out.append([round(float(p[0]), 3), round(float(p[1]), 3), round(math.degrees(yaw), 1)])
    if len(out) < n:
        raise ConfigError(f'found only {len(out)} of {n} free starts')
    return out


def _moved(rng: np.random.Generator, lim: WorldLimits, room: _Room, objects: list[dict[str, Any]],
           boxes: list[_Box], pts: list[NDArray[np.float64]],
           sizes: dict[str, tuple[float, float, float]]) -> dict[str, list[float]]:
    n = max(1, int(round(lim.moved_fraction * len(objects))))
    route = np.concatenate([_segment(a, b) for a, b in zip(pts, pts[1:])])
    moved: dict[str, list[float]] = {}
    for i in rng.permutation(len(objects)):
        if len(moved) >= n:
            break
        o = objects[int(i)]
        others = [b for k, b in enumerate(boxes) if k != int(i)]
        for _ in range(300):
            cand = _place(rng, room, o['model'], sizes[o['model']], others,
                          free_standing=rng.random() < 0.3)
            if cand is None:
                continue
            d = math.hypot(cand['x'] - o['x'], cand['y'] - o['y'])
            box = cand.pop('_box')
            if lim.moved_distance_m[0] <= d <= lim.moved_distance_m[1] and \
                    (box.distance(route) >= lim.object_clearance_m - 0.2).all():
                moved[o['name']] = [cand['x'], cand['y'], cand['yaw_deg']]
                break
    return moved


CHANGES = ('lighting', 'pictures', 'people')
PEOPLE = ('mannequin_male', 'mannequin_female')


def _changes(seed: int, which: tuple[str, ...], room: _Room, pts: list[NDArray[np.float64]]
             ) -> dict[str, Any]:
    """The ``changes:`` of the repeat runs, drawn from a stream of their own (the world is
    the same with or without them): the light 0.3-1.5 x, 2700-6500 K, the key light from
    anywhere; other wall pictures and floor; 1-3 people walking 3-5 m across the route."""
    unknown = set(which) - set(CHANGES)
    if unknown:
        raise ConfigError(f'unknown change(s) {sorted(unknown)}; choose from {list(CHANGES)}')
    rng = np.random.default_rng([seed, 1])
    out: dict[str, Any] = {}
    if 'lighting' in which:
        out['lighting'] = {'intensity': round(float(rng.uniform(0.3, 1.5)), 2),
                           'colour_temperature_k': round(float(rng.uniform(2700, 6500))),
                           'key_light_azimuth_deg': round(float(rng.uniform(-180, 180)), 1)}
    if 'pictures' in which:
        out['textures'] = {'seed': int(rng.integers(100, 1000))}
    if 'people' in which:
        route = np.concatenate([_segment(a, b) for a, b in zip(pts, pts[1:])])
        people: list[dict[str, Any]] = []
        n = int(rng.integers(1, 4))
        for _ in range(200):
            if len(people) >= n:
                break
            c = route[int(rng.integers(len(route)))]
            a = float(rng.uniform(-math.pi, math.pi))
            half = float(rng.uniform(1.5, 2.5)) * np.array([math.cos(a), math.sin(a)])
            path = _segment(c - half, c + half)
            if (room.wall_distance(path) < 0.4).any():
                continue
            people.append({'model': str(rng.choice(PEOPLE)),
                           'path': [[round(float(v), 3) for v in path[0]],
                                    [round(float(v), 3) for v in path[-1]]],
                           'speed_mps': round(float(rng.uniform(0.4, 0.9)), 2)})
        out['people'] = people
    return out


def generate_world(seed: int, sizes: dict[str, tuple[float, float, float]],
                   limits: WorldLimits | None = None, changes: tuple[str, ...] = ()
                   ) -> dict[str, Any]:
    """The scenario document of world ``seed`` (``sizes``: each model's extent along its x, y,
    z in metres, as the converted models have them), with ``changes`` (of :data:`CHANGES`) for
    its repeat runs. ConfigError when the seed's room cannot hold a protocol after many tries
    (rare)."""
    lim = limits or WorldLimits()
    rng = np.random.default_rng(seed)
    for _ in range(20):
        room = _room(rng, lim)
        try:
            objects = _objects(rng, lim, room, sizes)
        except ConfigError:
            continue
        boxes = [_Box(o['x'], o['y'], math.radians(o['yaw_deg']), *_footprint(sizes[o['model']]))
                 for o in objects if o['model'] not in WALL_ONLY]
        pts = _route(rng, lim, room, boxes)
        if pts is None:
            continue
        try:
            taken: list[NDArray[np.float64]] = []
            forward = _starts(rng, lim, room, boxes, pts, lim.forward_starts, False, taken)
            backward = _starts(rng, lim, room, boxes, pts, lim.backward_starts, True, taken)
        except ConfigError:
            continue
        all_boxes = [_Box(o['x'], o['y'], math.radians(o['yaw_deg']),
                          *_footprint(sizes[o['model']])) for o in objects]
        moved = _moved(rng, lim, room, objects, all_boxes, pts, sizes)
        d = pts[1] - pts[0]
        return {
            'name': f'world{seed}', 'seed': int(seed),
            'room': {'size': [round(2 * room.half[0], 2), round(2 * room.half[1], 2)],
                     'wall_height': 2.8, 'texture_seed': int(rng.integers(1, 50))},
            'generated': {'seed': int(seed), 'shape': room.shape,
                          'route_m': round(sum(float(np.linalg.norm(b - a))
                                               for a, b in zip(pts, pts[1:])), 2),
                          'turns': len(pts) - 2},
            'camera': {'width': 640, 'height': 360, 'fx': 264.5, 'height_m': 0.45,
                       'rate_hz': 10.0, 'jpeg_quality': 85},
            'robot': {},
            'objects': [{k: o[k] for k in ('name', 'model', 'x', 'y', 'yaw_deg', 'z')}
                        for o in objects],
            'props': [{'x': round(float(b.x), 3), 'y': round(float(b.y), 3),
                       'size': [round(float(2 * b.hx), 3), round(float(2 * b.hy), 3), 2.8],
                       'rgba': list(WALL_RGBA)} for b in room.blocks],
            'teach': {'start_yaw_deg': round(math.degrees(math.atan2(d[1], d[0])), 1),
                      'speed_mps': 0.3,
                      'waypoints': [[round(float(p[0]), 3), round(float(p[1]), 3)] for p in pts]},
            'repeat': {'forward': forward, 'backward': backward, 'moved_runs': lim.moved_runs},
            'moved_objects': moved,
            **({'changes': _changes(seed, tuple(changes), room, pts)} if changes else {}),
        }
    raise ConfigError(f'world {seed}: no room with a free protocol after 20 tries')


def model_sizes() -> dict[str, tuple[float, float, float]]:
    """Each furniture model's extent (x depth, y width, z height) [m], from the converted
    models (``semantic-vtr sim assets``; converted here when missing)."""
    from semantic_vtr.share import config_path
    from semantic_vtr.sim.assets import ensure_assets, load_model_specs
    from semantic_vtr.sim.world import default_cache_dir
    models = ensure_assets(load_model_specs(config_path('sim_models.yaml')), default_cache_dir())
    return {k: tuple(m.size_m) for k, m in models.items()}  # type: ignore[misc]


def write_world(seed: int, out: Path, changes: tuple[str, ...] = ()) -> tuple[Path, Scenario]:
    """Generate world ``seed`` into ``out`` (written atomically, then loaded and checked like
    any scenario file); the path and the loaded scenario."""
    import yaml

    from semantic_vtr.sim.scenario import load_scenario
    doc = generate_world(seed, model_sizes(), changes=changes)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + '.part')
    header = (f'# A generated world: semantic-vtr sim generate --seed {seed} (semantic_vtr/sim/'
              'generate.py). Room, objects, teach route and the protocol\'s starts.\n')
    tmp.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None,
                                           width=100))
    try:
        scenario = load_scenario(tmp)
    except ConfigError:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, out)
    return out, replace(scenario, path=out)
