"""The following stage: the taught route, the robot's pose in the teach map and the other
inputs the follower acts on -> a velocity command at each control step.

The route and the poses arrive as *camera* poses in the teach map; the base sits the camera
mount's ``forward_m`` behind each, in teach-map units once the teach map's metric scale is known
(the route is rebuilt with it while the robot has not started to follow it). A pose is of its
image's instant, which at real time is 0.1-0.5 s behind the control step (SLAM and the
relocaliser take that long): the step carries it to its own instant by the wheel odometry since
(:meth:`FollowingStage.pose_at`), so that the robot does not turn past the route's heading by
what it turned meanwhile. The odometry at a pose's instant is kept with it, so that a pose
can be carried for longer than the odometry history spans (the final turn on the spot goes on
on the wheel odometry when SLAM or the relocaliser lose it: ``FollowerConfig.
align_on_odometry_s``). Every input keeps its newest value; bumper presses are held until the
next step takes them. A step at a time no later than the last one returns the last command (a
clock that did not move, as at a timer's first tick on simulated time).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.follower import (Command, FollowerConfig, FollowerState, GoalFollower,
                                        TaughtPath)
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.odometry import carry, OdometryHistory
from semantic_vtr.core.params import group, param

__all__ = ['FollowingStageConfig', 'FollowingStage', 'taught_path', 'base_poses',
           'MAX_COORDINATE']

# a pose further than this from the teach map's origin (its units) is no place on any route
MAX_COORDINATE = 1e6


@dataclass(frozen=True)
class FollowingStageConfig:
    """``path_follower``'s parameters."""

    follower: FollowerConfig = field(default_factory=FollowerConfig, metadata=group())
    mount: CameraMount = field(default_factory=CameraMount, metadata=group())
    control_hz: float = field(default=20.0, metadata=param(
        'Control rate (cmd_vel, on the node clock: simulated time with use_sim_time).', 'Hz',
        (1.0, 100.0)))
    # simulated time moves in physics steps (10 ms): at real time one pose in eight reached
    # the node at the clock reading of its last step and waited for the next tick, 36 ms on
    # median (fwd04, session 28)
    wait_for_tick: bool = field(default=False, metadata=param(
        'A pose, relocalisation state or stop that arrives at the clock reading of the last '
        'step (simulated time moves in steps) waits for the next control tick (true: the '
        'lockstep graph, whose clock stands while a frame is consumed, as the in-process '
        "engine) or is acted on at the clock's next step (false)."))
    min_confidence: float = field(default=0.5, metadata=param(
        "A RELOCALISED fix whose confidence (vtr/relocalization: the probability that no chance "
        'alignment explains its objects) is below this is not acted on: the follower stops and '
        'searches as without a fix.', '', (0.0, 1.0), live=True))


def base_poses(camera_poses: NDArray[np.float64], metres_per_unit: float | None,
               mount: CameraMount) -> NDArray[np.float64]:
    """``(N, 3)`` base poses (x, y, heading) under camera poses ``(N, 4, 4)`` (teach map)."""
    return np.array([mount.base_pose(T, metres_per_unit) for T in
                     np.asarray(camera_poses, dtype=np.float64).reshape(-1, 4, 4)],
                    dtype=np.float64).reshape(-1, 3)


def taught_path(camera_poses: NDArray[np.float64], metres_per_unit: float | None,
                mount: CameraMount) -> TaughtPath:
    """The base's route under the teach keyframes' camera poses ``(K, 4, 4)`` (teach map)."""
    poses = base_poses(camera_poses, metres_per_unit, mount)
    return TaughtPath(poses[:, :2], poses[:, 2], metres_per_unit)


class FollowingStage:
    """:class:`~semantic_vtr.core.follower.GoalFollower` with the graph's inputs."""

    def __init__(self, config: FollowingStageConfig | None = None) -> None:
        self.config = config or FollowingStageConfig()
        self.follower: GoalFollower | None = None
        self._route: NDArray[np.float64] | None = None  # teach camera poses
        # the teach camera poses from which the teach map can relocalise (None: not known)
        self._trip_targets: NDArray[np.float64] | None = None
        self.metric_scale: float | None = None  # metres per teach-map unit
        self.objects_xy: NDArray[np.float64] | None = None
        self.pose: tuple[float, float, float] | None = None  # the base, teach map
        self.pose_stamp_s: float | None = None
        self._pose_odom: tuple[float, float, float] | None = None  # the odometry at its stamp
        # where a search hypothesis puts the base (teach map), its stamp, the odometry then
        self.hypothesis: tuple[float, float, float] | None = None
        self.hypothesis_stamp_s: float | None = None
        self._hypothesis_odom: tuple[float, float, float] | None = None
        self.relocalised = False
        self.tracking = True
        self.free_ahead_m: float | None = None
        self.feature_balance: float | None = None
        self.stop = False
        self.bumper = 0  # bits pressed since the last step
        self.odometry = OdometryHistory()
        self._last: tuple[float, Command] | None = None

    @property
    def state(self) -> FollowerState:
        return FollowerState.WAITING if self.follower is None else self.follower.state

    def set_config(self, config: FollowingStageConfig) -> None:
        """Live parameters (speed and turn limits, tolerances, thresholds)."""
        self.config = config
        if self.follower is not None:
            self.follower.config = config.follower

    # ------------------------------------------------------------------ the route
    def set_route(self, camera_poses: NDArray[np.float64]) -> None:
        """The teach keyframes' camera poses ``(K, 4, 4)``; ValueError if they make no route."""
        route = np.asarray(camera_poses, dtype=np.float64).reshape(-1, 4, 4)
        taught_path(route, self.metric_scale, self.config.mount)  # raises if unusable
        self._route = route
        self._build()

    def set_teach_scale(self, metres_per_unit: float | None) -> None:
        if metres_per_unit is None or not math.isfinite(metres_per_unit) or metres_per_unit <= 0:
            return
        self.metric_scale = float(metres_per_unit)
        if self.state in (FollowerState.WAITING, FollowerState.INITIAL_MOTION):
            self._build()  # not following yet: the camera offset in teach units from now on
        else:
            assert self.follower is not None
            self.follower.route.metric_scale = self.metric_scale

    def set_trip_targets(self, camera_poses: NDArray[np.float64] | None) -> None:
        """The teach keyframes' camera poses ``(N, 4, 4)`` around which the teach map can
        relocalise the robot (vtr/teach_path_relocalisable): the search's trips go to the
        nearest (None: to any keyframe); ValueError for non-finite poses."""
        if camera_poses is None:
            self._trip_targets = None
        else:
            poses = np.asarray(camera_poses, dtype=np.float64).reshape(-1, 4, 4)
            if not np.isfinite(poses).all():
                raise ValueError('non-finite poses among the relocalisable keyframes')
            self._trip_targets = poses
        if self.follower is not None:
            self.follower.trip_targets = self._base_trip_targets()

    def _base_trip_targets(self) -> NDArray[np.float64] | None:
        return None if self._trip_targets is None else \
            base_poses(self._trip_targets, self.metric_scale, self.config.mount)

    def set_objects(self, xy: NDArray[np.float64] | None) -> None:
        """The teach map's objects (M, 2): the pursuit passes them."""
        self.objects_xy = None if xy is None else np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self.follower is not None:
            self.follower.objects_xy = self.objects_xy

    def _build(self) -> None:
        if self._route is None:
            return
        self.follower = GoalFollower(taught_path(self._route, self.metric_scale,
                                                 self.config.mount),
                                     self.config.follower, self.objects_xy,
                                     self._base_trip_targets())

    # ------------------------------------------------------------------ inputs
    def on_pose(self, T_teach_cam: NDArray[np.float64] | None, stamp_s: float) -> None:
        """The camera pose in the teach map (None, non-finite or beyond ``MAX_COORDINATE``:
        the follower stops)."""
        if T_teach_cam is None or not np.isfinite(T_teach_cam).all() or \
                np.abs(T_teach_cam[:3, 3]).max() > MAX_COORDINATE:
            self.pose = (math.nan, math.nan, math.nan)
        else:
            self.pose = self.config.mount.base_pose(T_teach_cam, self.metric_scale)
        self.pose_stamp_s = float(stamp_s)
        self._pose_odom = None

    def on_hypothesis(self, T_teach_cam: NDArray[np.float64] | None, stamp_s: float) -> None:
        """Where a search hypothesis (an estimate short of a fix) puts the camera in the teach
        map: only the search uses it (ignored unless finite and within ``MAX_COORDINATE``)."""
        if T_teach_cam is None or not np.isfinite(T_teach_cam).all() or \
                np.abs(T_teach_cam[:3, 3]).max() > MAX_COORDINATE or not math.isfinite(stamp_s):
            return
        self.hypothesis = self.config.mount.base_pose(T_teach_cam, self.metric_scale)
        self.hypothesis_stamp_s = float(stamp_s)
        self._hypothesis_odom = None

    def on_relocalization(self, state: str, confidence: float = 1.0) -> None:
        """The relocaliser's state and confidence (a baseline without one: 1)."""
        self.relocalised = state == 'RELOCALISED' and confidence >= self.config.min_confidence

    def on_tracking(self, tracking: bool) -> None:
        self.tracking = bool(tracking)

    def on_free_ahead(self, metres: float | None) -> None:
        self.free_ahead_m = metres if metres is not None and math.isfinite(metres) and \
            metres > 0 else None

    def on_feature_balance(self, balance: float | None) -> None:
        self.feature_balance = balance if balance is not None and -1.0 <= balance <= 1.0 \
            else None

    def on_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """A wheel-odometry sample of the base (False: non-finite or out of order, dropped)."""
        return self.odometry.add(stamp_ns, x, y, yaw)

    def on_bumper(self, bits: int) -> None:
        self.bumper |= int(bits) & 7

    def on_stop(self, stop: bool) -> None:
        self.stop = bool(stop)

    # ------------------------------------------------------------------ output
    def pose_at(self, now_s: float) -> tuple[float, float, float] | None:
        """The base pose carried from its stamp to ``now_s`` by the wheel odometry between the
        two instants (the newest sample up to ``now_s``); the pose as it came where the
        odometry does not reach both instants, the teach map has no metric scale, or the pose
        is not finite or not older than ``now_s``."""
        return self.carried_pose(now_s)[0]

    def carried_pose(self, now_s: float) -> tuple[tuple[float, float, float] | None, bool]:
        """:meth:`pose_at`, and whether the odometry carried it to ``now_s``."""
        p, carried, self._pose_odom = self._carry(self.pose, self.pose_stamp_s,
                                                  self._pose_odom, now_s)
        return p, carried

    def hypothesis_at(self, now_s: float) -> tuple[float, float, float] | None:
        """The search hypothesis's base pose carried to ``now_s`` as :meth:`pose_at` carries a
        pose; None when there is none, it is older than the follower's ``stale_timeout_s`` or
        stamped more than its ``max_future_s`` ahead of ``now_s`` (as a pose would stop it)."""
        t, cfg = self.hypothesis_stamp_s, self.config.follower
        if self.hypothesis is None or t is None or now_s - t > cfg.stale_timeout_s or \
                t - now_s > cfg.max_future_s:
            return None
        p, _, self._hypothesis_odom = self._carry(self.hypothesis, t, self._hypothesis_odom,
                                                  now_s)
        return p

    def _carry(self, p: tuple[float, float, float] | None, t: float | None,
               odom_then: tuple[float, float, float] | None, now_s: float
               ) -> tuple[tuple[float, float, float] | None, bool,
                          tuple[float, float, float] | None]:
        """Base pose ``p`` of instant ``t`` carried to ``now_s`` by the wheel odometry: (the
        pose, whether it was carried, the odometry at ``t`` once bracketed by samples)."""
        upm = self.metric_scale
        if p is None or t is None or upm is None or not now_s > t or \
                not all(math.isfinite(v) for v in p):
            return p, False, odom_then
        t_ns = int(round(t * 1e9))
        a = odom_then or self.odometry.at(t_ns)
        newest = self.odometry.newest_ns
        if odom_then is None and a is not None and newest is not None and newest >= t_ns:
            odom_then = a  # bracketed by samples: it will not change, keep it
        b = self.odometry.at(int(round(now_s * 1e9)))
        if a is None or b is None:
            return p, False, odom_then
        return carry(p, a, b, 1.0 / upm), True, odom_then

    def due(self, now_s: float) -> bool:
        """Whether a step at ``now_s`` would be a new one (later than the last step): the
        node steps at once on a new pose, relocalisation state or stop when it is, besides its
        control ticks, so that a pose is acted on when it arrives rather than at the next tick
        (at real time half a control period later on average). Where the clock has not moved
        since the last tick (the graph in lockstep, whose clock stands at the last tick while
        a frame is consumed) it is not, and the tick at the frame's instant acts on it, as the
        in-process loop does."""
        return self._last is None or now_s > self._last[0]

    def step(self, now_s: float) -> Command:
        """One control step at the node clock's ``now_s``."""
        if self._last is not None and now_s <= self._last[0]:
            return self._last[1]
        if self.follower is None:
            cmd = Command(0.0, 0.0, FollowerState.WAITING, 'no taught path yet')
        else:
            bumper, self.bumper = self.bumper, 0
            pose, on_odometry = self.carried_pose(now_s)
            cmd = self.follower.step(now_s, pose, self.pose_stamp_s,
                                     self.relocalised, self.tracking, self.stop,
                                     self.free_ahead_m, self.feature_balance, bumper,
                                     on_odometry, self.hypothesis_at(now_s))
        if not (math.isfinite(cmd.linear_mps) and math.isfinite(cmd.angular_rps)):
            cmd = Command(0.0, 0.0, FollowerState.STOPPED, 'non-finite command: stopped')
        self._last = (now_s, cmd)
        return cmd
