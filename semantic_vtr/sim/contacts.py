"""What the Kobuki's round base touches: the room's walls, the props and the objects' footprints.

The renderer (MuJoCo, used kinematically) has no physics, so without this the simulated robot
would pass through whatever it drives into. :class:`Footprints` gives the clearance of the base
to every obstacle that stands on the floor lower than the robot is tall (a TV on the wall at
0.65 m is not one): the walls, the props' boxes and each object as the box, in its own frame,
of its mesh below the robot's height (:meth:`SimWorld.model_footprints`); and the Kobuki's
bumper bits (``kobuki_ros_interfaces/SensorState.bumper``: 1 right, 2 centre, 4 left)
for the contacts in the front half of the base.

>>> fp = Footprints.of_room((4.0, 4.0))
>>> round(fp.clearance(1.9, 0.0), 3)  # 0.1 m from the east wall
0.1
>>> fp.bumper(1.9, 0.0, 0.0, radius_m=0.175)  # facing it: the centre bumper
2
>>> fp.bumper(1.9, 0.0, math.pi / 2, radius_m=0.175)  # the wall on its right
1
>>> fp.bumper(1.9, 0.0, math.pi, radius_m=0.175)  # backing into it: no rear bumper
0
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.sim.scenario import Scenario

__all__ = ['BUMPER_RIGHT', 'BUMPER_CENTRE', 'BUMPER_LEFT', 'Footprints']

BUMPER_RIGHT, BUMPER_CENTRE, BUMPER_LEFT = 1, 2, 4
_CENTRE_HALF_RAD = math.radians(30.0)  # the centre bumper spans +-30 deg, the sides to 90


@dataclass(frozen=True)
class Footprints:
    """Oriented boxes on the floor (centre, yaw, half sizes) inside a rectangular room centred
    on the origin."""

    names: tuple[str, ...]
    centres: NDArray[np.float64]  # (N, 2) [m]
    yaws: NDArray[np.float64]  # (N,) [rad]
    half_sizes: NDArray[np.float64]  # (N, 2) [m], along the box's own x and y
    room_half: tuple[float, float]

    @classmethod
    def of_room(cls, room_size: tuple[float, float]) -> Footprints:
        return cls((), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)),
                   (room_size[0] / 2.0, room_size[1] / 2.0))

    @classmethod
    def of_scenario(cls, sc: Scenario,
                    model_extents: Mapping[str, tuple[float, float, float, float]],
                    max_base_z_m: float = 0.4) -> Footprints:
        """The props of ``sc`` whose base is below ``max_base_z_m`` and its objects whose model
        has an extent there (``model_extents``: per model, ``(x0, x1, y0, y1)`` [m] in the
        object's own frame, :meth:`SimWorld.model_footprints`)."""
        boxes = [(f'prop_{i}', p.x, p.y, p.yaw_rad, p.size[0] / 2.0, p.size[1] / 2.0)
                 for i, p in enumerate(sc.props) if p.z < max_base_z_m]
        for o in sc.objects:
            if o.model not in model_extents or o.z >= max_base_z_m:
                continue
            x0, x1, y0, y1 = model_extents[o.model]
            mx, my = (x0 + x1) / 2.0, (y0 + y1) / 2.0
            c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
            boxes.append((o.name, o.x + c * mx - s * my, o.y + s * mx + c * my, o.yaw_rad,
                          (x1 - x0) / 2.0, (y1 - y0) / 2.0))
        if not boxes:
            return cls.of_room(sc.room_size)
        names, x, y, yaw, hx, hy = zip(*boxes)
        return cls(tuple(names), np.stack([x, y], axis=1).astype(np.float64),
                   np.array(yaw, dtype=np.float64),
                   np.stack([hx, hy], axis=1).astype(np.float64),
                   (sc.room_size[0] / 2.0, sc.room_size[1] / 2.0))

    def _closest(self, x: float, y: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per obstacle (the four walls, then the boxes): the distance from ``(x, y)`` and the
        obstacle's point closest to it, ``(4 + N,)`` and ``(4 + N, 2)``."""
        hx, hy = self.room_half
        walls = np.array([[hx, y], [-hx, y], [x, hy], [x, -hy]])
        d_walls = np.array([hx - x, hx + x, hy - y, hy + y])
        c, s = np.cos(self.yaws), np.sin(self.yaws)
        dx, dy = x - self.centres[:, 0], y - self.centres[:, 1]
        local = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)
        q = np.clip(local, -self.half_sizes, self.half_sizes)
        pts = self.centres + np.stack([c * q[:, 0] - s * q[:, 1], s * q[:, 0] + c * q[:, 1]],
                                      axis=1)
        d_boxes = np.linalg.norm(local - q, axis=1)
        return np.concatenate([d_walls, d_boxes]), np.concatenate([walls, pts])

    def closest(self, trajectory_xy: NDArray[np.float64]) -> dict[str, float]:
        """Over a path ``(P, 2)``: how near the base's centre came to the walls, the props and
        the objects [m] (``wall``, ``prop``, ``object``; inf where there is none)."""
        kinds = np.array(['wall'] * 4 + ['prop' if n.startswith('prop_') else 'object'
                                         for n in self.names])
        best = np.full(len(kinds), np.inf)
        for x, y in np.asarray(trajectory_xy, dtype=np.float64).reshape(-1, 2):
            best = np.minimum(best, self._closest(float(x), float(y))[0])
        return {k: float(best[kinds == k].min()) if (kinds == k).any() else math.inf
                for k in ('wall', 'prop', 'object')}

    def clearance(self, x: float, y: float) -> float:
        """The distance from ``(x, y)`` to the nearest obstacle [m] (0 inside a box, negative
        beyond a wall)."""
        return float(self._closest(x, y)[0].min())

    def nearest(self, x: float, y: float) -> tuple[str, float]:
        """The nearest obstacle's name (``wall`` for any wall) and its distance [m]."""
        d, _ = self._closest(x, y)
        i = int(np.argmin(d))
        return ('wall' if i < 4 else self.names[i - 4]), float(d[i])

    def bumper(self, x: float, y: float, yaw: float, radius_m: float,
               margin_m: float = 0.005) -> int:
        """The bumper bits pressed by a base of ``radius_m`` at ``(x, y, yaw)``: each obstacle
        within ``radius_m + margin_m`` presses the bumper on the side it lies (the front half
        only; a box the base's centre is inside presses the centre)."""
        d, pts = self._closest(x, y)
        bits = 0
        for dist, p in zip(d, pts):
            if dist > radius_m + margin_m:
                continue
            if dist < 1e-9:
                bits |= BUMPER_CENTRE
                continue
            a = math.atan2(p[1] - y, p[0] - x) - yaw
            a = math.atan2(math.sin(a), math.cos(a))
            if abs(a) <= _CENTRE_HALF_RAD:
                bits |= BUMPER_CENTRE
            elif _CENTRE_HALF_RAD < a <= math.pi / 2:
                bits |= BUMPER_LEFT
            elif -math.pi / 2 <= a < -_CENTRE_HALF_RAD:
                bits |= BUMPER_RIGHT
        return bits
