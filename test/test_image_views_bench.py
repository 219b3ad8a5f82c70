"""bench image-views: its views lie where it says, and a located view is scored against the truth
(the whole benchmark renders a teach run: docs/benchmarks.md, not a test)."""
from __future__ import annotations

import math

import numpy as np

from semantic_vtr.bench.image_views_bench import route_views, score_views
from semantic_vtr.bench.sim_bench import sample_free_poses
from semantic_vtr.core.geometry import camera_position_from_base
from semantic_vtr.sim.scenario import load_scenario, resolve_scenario


def _distance_to_route(wp: np.ndarray, x: float, y: float) -> float:
    best = math.inf
    for a, b in zip(wp[:-1], wp[1:]):
        u = np.clip(np.dot([x, y] - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(a + u * (b - a) - [x, y])))
    return best


def test_route_views_lie_within_their_offset_of_the_route_and_free_poses_keep_clear():
    sc = load_scenario(resolve_scenario('lab'))
    wp = np.asarray(sc.teach_waypoints, dtype=np.float64)
    rng = np.random.default_rng(3)
    views = route_views(sc, 30, 0.15, 8.0, rng)
    assert len(views) == 30
    assert max(_distance_to_route(wp, x, y) for x, y, _ in views) <= 0.15 + 1e-9
    exact = route_views(sc, 10, 0.0, 0.0, rng)
    assert max(_distance_to_route(wp, x, y) for x, y, _ in exact) < 1e-9
    clearance = lambda x, y: 1.0 if x > 0 else 0.0  # noqa: E731 (free where x > 0)
    room = sample_free_poses(sc, 25, seed=3, free=clearance)
    assert len(room) == 25 and all(x > 0 for x, _, _ in room)


class _World:
    def set_robot_pose(self, x: float, y: float, yaw: float) -> None:
        self.pose = (x, y, yaw)

    def render_rgb(self) -> np.ndarray:
        return np.zeros((8, 8, 3), np.uint8)


class _Reloc:
    """Locates every other view: the true camera moved ``shift_m`` along x."""

    def __init__(self, world: _World, shift_m: float) -> None:
        self.world, self.shift_m, self.calls = world, shift_m, 0

    def locate(self, gray: np.ndarray) -> tuple[np.ndarray | None, int]:
        self.calls += 1
        if self.calls % 2 == 0:
            return None, 0
        x, y, yaw = self.world.pose
        T = np.eye(4)
        T[:2, 3] = np.add(camera_position_from_base((x, y, yaw), 0.1), (self.shift_m, 0.0))
        T[:3, 2] = (math.cos(yaw), math.sin(yaw), 0.0)  # the optical axis along the heading
        return T, 50


def test_score_views_counts_located_views_by_their_error_in_the_world():
    views = [(0.5 * i, 0.0, 0.3 * i) for i in range(6)]
    identity = (1.0, np.eye(3), np.zeros(3))
    world = _World()
    right = score_views(world, _Reloc(world, 0.05), identity, 0.1, views)
    assert (right['views'], right['located'], right['within_0_2_m_and_5_deg'],
            right['wrong_beyond_0_5_m']) == (6, 3, 3, 0)
    assert abs(right['error_m_median'] - 0.05) < 1e-6
    wrong = score_views(world, _Reloc(world, 0.8), identity, 0.1, views)
    assert (wrong['located'], wrong['within_0_2_m_and_5_deg'], wrong['wrong_beyond_0_5_m'],
            wrong['wrong_errors_m']) == (3, 0, 3, [0.8, 0.8, 0.8])
