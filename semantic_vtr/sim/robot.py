"""Kobuki (TurtleBot2) base: unicycle kinematics with the real limits, and wheel odometry.

Limits: 0.7 m/s, 180 deg/s, acceleration limits, a ``cmd_vel`` timeout after which the base
stops (as the Kobuki firmware does). Odometry integrates the measured speeds with a systematic
scale error, a yaw-rate bias and white noise, so it drifts like real wheel odometry.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.sim.scenario import RobotConfig

__all__ = ['BaseState', 'KobukiBase', 'WheelOdometry']


@dataclass
class BaseState:
    """Planar pose [m, rad] and body velocities [m/s, rad/s]."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    w: float = 0.0


def _approach(current: float, target: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, target - current))


class KobukiBase:
    """Unicycle with velocity/acceleration limits and a command timeout.

    >>> base = KobukiBase(RobotConfig())
    >>> for k in range(200):
    ...     base.command(5.0, 0.0, now_s=k * 0.01)
    ...     _ = base.step(0.01, now_s=k * 0.01)
    >>> round(base.state.v, 3)  # clamped to 0.7 m/s
    0.7
    >>> for k in range(200, 400):  # no command: after the 0.6 s timeout the base brakes
    ...     _ = base.step(0.01, now_s=k * 0.01)
    >>> base.state.v
    0.0
    """

    def __init__(self, config: RobotConfig, x: float = 0.0, y: float = 0.0,
                 yaw: float = 0.0) -> None:
        self.config = config
        self.state = BaseState(x, y, yaw)
        self._cmd = (0.0, 0.0)
        self._cmd_time: float | None = None

    def command(self, v: float, w: float, now_s: float) -> None:
        """A ``cmd_vel`` (m/s, rad/s); NaN or inf commands are ignored (treated as stop)."""
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0
        c = self.config
        self._cmd = (max(-c.max_linear_mps, min(c.max_linear_mps, v)),
                     max(-c.max_angular_rps, min(c.max_angular_rps, w)))
        self._cmd_time = now_s

    def target(self, now_s: float) -> tuple[float, float]:
        """The command in force (zero once it is older than the timeout)."""
        if self._cmd_time is None or now_s - self._cmd_time > self.config.cmd_timeout_s:
            return 0.0, 0.0
        return self._cmd

    def step(self, dt: float, now_s: float) -> BaseState:
        """Advance by ``dt`` seconds (exact arc integration)."""
        c = self.config
        tv, tw = self.target(now_s)
        s = self.state
        s.v = _approach(s.v, tv, c.max_linear_accel * dt)
        s.w = _approach(s.w, tw, c.max_angular_accel * dt)
        if abs(s.w) > 1e-9:
            r = s.v / s.w
            s.x += r * (math.sin(s.yaw + s.w * dt) - math.sin(s.yaw))
            s.y -= r * (math.cos(s.yaw + s.w * dt) - math.cos(s.yaw))
        else:
            s.x += s.v * dt * math.cos(s.yaw)
            s.y += s.v * dt * math.sin(s.yaw)
        s.yaw = float(wrap_angle(s.yaw + s.w * dt))
        return s


class WheelOdometry:
    """Dead reckoning from noisy measured wheel speeds; starts at the origin of ``odom``."""

    def __init__(self, config: RobotConfig, seed: int = 0) -> None:
        self.config = config
        self.rng = np.random.default_rng(seed)
        self.x = self.y = self.yaw = 0.0
        self.v = self.w = 0.0

    def update(self, true_v: float, true_w: float, dt: float) -> None:
        c = self.config
        nv, nw = self.rng.normal(size=2)
        self.v = true_v * c.odom_linear_scale * (1.0 + c.odom_linear_noise * nv)
        moving = abs(true_v) > 1e-4 or abs(true_w) > 1e-4
        self.w = true_w * (1.0 + c.odom_angular_noise * nw) + (
            c.odom_angular_bias_rps if moving else 0.0)
        mid = self.yaw + 0.5 * self.w * dt
        self.x += self.v * dt * math.cos(mid)
        self.y += self.v * dt * math.sin(mid)
        self.yaw = float(wrap_angle(self.yaw + self.w * dt))
