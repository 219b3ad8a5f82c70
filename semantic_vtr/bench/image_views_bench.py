"""``semantic-vtr bench image-views``: where the teach keyframes' image features place the camera,
against the truth -- near the taught route at its heading (as a search trip leaves the robot when
the hypothesis it followed was right) and anywhere in the room at any heading.

The question (#17): the search's trips follow object hypotheses too weak for a fix (3 objects
agree; a quarter of those are wrong, docs/benchmarks.md session 28). Could the image at the
trip's end confirm a right one, and never a wrong one? The image features are the image
baseline's (:class:`~semantic_vtr.core.image_relocalization.ImageRelocalizer`, every 5th tracked
teach frame, as ``bench repeat`` builds them); a view is *located* when it returns a pose, and
that pose is scored in the world through the teach run's SLAM -> truth alignment.
"""
from __future__ import annotations

import math
from pathlib import Path
import tempfile
from typing import Any, Callable, Iterable

import cv2
import numpy as np

from semantic_vtr.bench.repeat_bench import record_teach
from semantic_vtr.bench.sim_bench import sample_free_poses
from semantic_vtr.core.geometry import camera_position_from_base, wrap_angle
from semantic_vtr.core.image_relocalization import ImageRelocalizer
from semantic_vtr.io.bag_sources import BagStreams
from semantic_vtr.io.evaluation import slam_alignment
from semantic_vtr.sim.contacts import Footprints
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.world import SimWorld

__all__ = ['ROUTE_OFFSETS', 'route_views', 'score_views', 'run', 'run_worlds']

Pose = tuple[float, float, float]  # base x, y [m], yaw [rad] in the world

# the largest offset of a route view from the taught pose: position [m] and heading [deg] (a
# 3-object hypothesis that is right puts the robot within 0.15-0.20 m of the truth)
ROUTE_OFFSETS = ((0.0, 0.0), (0.15, 8.0), (0.4, 20.0))


def route_views(sc: Scenario, n: int, offset_m: float, offset_deg: float,
                rng: np.random.Generator, step_m: float = 0.25) -> list[Pose]:
    """``n`` base poses (at most one per ``step_m`` of the taught route) on the route, heading
    along it, each moved up to ``offset_m`` in a random direction and turned up to
    ``offset_deg``."""
    wp = np.asarray(sc.teach_waypoints, dtype=np.float64)
    along = []
    for a, b in zip(wp[:-1], wp[1:]):
        length, heading = float(np.linalg.norm(b - a)), math.atan2(b[1] - a[1], b[0] - a[0])
        along += [(*(a + (b - a) * u / length), heading) for u in np.arange(0, length, step_m)]
    picks = rng.choice(len(along), size=min(n, len(along)), replace=False)
    views = []
    for i in picks:
        x, y, h = along[i]
        r, d = rng.uniform(0.0, offset_m), rng.uniform(-math.pi, math.pi)
        views.append((x + r * math.cos(d), y + r * math.sin(d),
                      h + math.radians(rng.uniform(-offset_deg, offset_deg))))
    return views


def score_views(world: SimWorld, reloc: ImageRelocalizer, slam_to_world: tuple[Any, ...],
                forward_m: float, views: Iterable[Pose]) -> dict[str, Any]:
    """Each view rendered and located: how many returned a pose, how many of those within
    0.2 m and 5 deg of the true camera, 0.2-0.5 m, and beyond 0.5 m (wrong); their errors."""
    s, R, t = slam_to_world
    errors: list[tuple[float, float]] = []
    n = 0
    for x, y, yaw in views:
        n += 1
        world.set_robot_pose(x, y, yaw)
        T, _ = reloc.locate(cv2.cvtColor(world.render_rgb(), cv2.COLOR_BGR2GRAY))
        if T is None:
            continue
        p, axis = s * R @ T[:3, 3] + t, R @ T[:3, 2]  # the camera's centre and optical axis
        cx, cy = camera_position_from_base((x, y, yaw), forward_m)
        errors.append((math.hypot(p[0] - cx, p[1] - cy),
                       abs(math.degrees(wrap_angle(math.atan2(axis[1], axis[0]) - yaw)))))
    e = np.array(errors).reshape(-1, 2)
    return {'views': n, 'located': len(e),
            'within_0_2_m_and_5_deg': int(((e[:, 0] <= 0.2) & (e[:, 1] <= 5.0)).sum()),
            'off_0_2_to_0_5_m': int(((e[:, 0] > 0.2) & (e[:, 0] <= 0.5)).sum()),
            'wrong_beyond_0_5_m': int((e[:, 0] > 0.5).sum()),
            'error_m_median': round(float(np.median(e[:, 0])), 3) if len(e) else None,
            'wrong_errors_m': sorted(round(float(v), 2) for v in e[e[:, 0] > 0.5, 0])}


def run(sc: Scenario, views: int = 30, seed: int = 1,
        log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The teach run of ``sc`` (recorded and built as ``bench repeat`` does), then ``views``
    route views per :data:`ROUTE_OFFSETS` and ``views`` room views (0.6 m from every wall,
    prop and object footprint), rendered in the repeat's
    world (``sc.for_repeat()``: its changes between teach and repeat)."""
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'teach.mcap'
        teach = record_teach(sc, bag)
        camera = BagStreams(bag).camera
    assert camera is not None
    mount = sc.camera.mount
    reloc = ImageRelocalizer(camera, teach.image_keyframes)
    aligned = slam_alignment(teach, mount.height_m)
    rng = np.random.default_rng(seed)
    repeat = sc.for_repeat()
    world = SimWorld(repeat, segmentation=False)
    try:
        free = Footprints.of_scenario(repeat, world.model_footprints(repeat.robot.height_m),
                                      repeat.robot.height_m).clearance
        out: dict[str, Any] = {'scenario': sc.name, 'teach_keyframes': len(teach.image_keyframes),
                               'route': {}}
        for offset_m, offset_deg in ROUTE_OFFSETS:
            key = f'{offset_m:g}_m_{offset_deg:g}_deg'
            out['route'][key] = score_views(world, reloc, aligned, mount.forward_m,
                                            route_views(sc, views, offset_m, offset_deg, rng))
            if log is not None:
                log(f'{sc.name} route +-{key}: {out["route"][key]}')
        out['room'] = score_views(world, reloc, aligned, mount.forward_m,
                                  sample_free_poses(repeat, views, seed, free=free))
        if log is not None:
            log(f'{sc.name} room: {out["room"]}')
    finally:
        world.close()
    return out


def run_worlds(seeds: Iterable[int], out_dir: Path, changes: tuple[str, ...] = (),
               views: int = 30, log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """:func:`run` in each generated world (``out_dir/world<seed>.yaml``), with the pooled
    counts per kind of view."""
    from semantic_vtr.sim.generate import write_world
    worlds = []
    for seed in seeds:
        _, sc = write_world(seed, out_dir / f'world{seed}.yaml', changes)
        worlds.append(run(sc, views, seed, log))
    kinds = [('route', k) for k in worlds[0]['route']] + [('room', None)]
    pooled = {}
    for kind, key in kinds:
        rows = [w[kind][key] if key else w[kind] for w in worlds]
        pooled[f'{kind} {key}' if key else kind] = {
            k: sum(r[k] for r in rows) for k in ('views', 'located', 'within_0_2_m_and_5_deg',
                                                 'off_0_2_to_0_5_m', 'wrong_beyond_0_5_m')}
    return {'changes': list(changes), 'worlds': worlds, 'pooled': pooled}
