"""The goal-point follower: from the relocalised pose along the taught keyframes to the end
(forward) or back to the start (backward), with the paper's controller or a regulated pure
pursuit, Kobuki limits, velocity smoothing, final alignment and fail-safe stops.

Poses and the path are in ``teach_map`` units; ``metric_scale`` (metres per map unit) converts
them when known. Without it, distances are measured in keyframe spacings of the taught path.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import collections
import enum
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.core.odometry import carry
from semantic_vtr.core.params import param

__all__ = ['FollowerConfig', 'FollowerState', 'Command', 'TaughtPath', 'GoalFollower']


class FollowerState(str, enum.Enum):
    WAITING = 'WAITING'  # no path or no pose yet
    INITIAL_MOTION = 'INITIAL_MOTION'  # turning slowly to initialise SLAM and see objects
    DRIVING = 'DRIVING'
    ALIGNING = 'ALIGNING'  # at the end point, turning to the final heading
    ARRIVED = 'ARRIVED'
    STOPPED = 'STOPPED'  # a safety stop (reason given)
    RECOVERING = 'RECOVERING'  # relocalisation lost while driving: the slow search arc again
    GAVE_UP = 'GAVE_UP'  # the initial motion (or a recovery) did not relocalise in time, or
    # the bumper was pressed bump_max times
    BUMPED = 'BUMPED'  # the bumper was pressed: backing off and turning away


@dataclass(frozen=True)
class FollowerConfig:
    direction: str = field(default='forward', metadata=param(
        'Repeat the route to its end (forward) or back to its start (backward).',
        choices=('forward', 'backward')))
    controller: str = field(default='pursuit', metadata=param(
        "A regulated pure pursuit, or the paper's rotate-then-drive.",
        choices=('pursuit', 'paper')))
    goal_spacing_m: float = field(default=1.0, metadata=param(
        'Goal points along the route this far apart (the paper: about 1 m).', 'm',
        (0.1, 10.0), live=True))
    goal_spacing_keyframes: float = 4.0  # without a metric scale
    max_linear_mps: float = field(default=0.3, metadata=param(
        'Speed limit (the Kobuki allows 0.7).', 'm/s', (0.0, 0.7), live=True))
    max_angular_rps: float = field(default=1.2, metadata=param(
        'Turn rate limit (the Kobuki allows pi).', 'rad/s', (0.0, math.pi), live=True))
    max_linear_accel: float = 0.5  # [m/s^2]
    max_angular_accel: float = 3.0  # [rad/s^2]
    lookahead_m: float = 0.5
    arrival_tolerance_m: float = field(default=0.03, metadata=param(
        'Arrived within this of the end point (or once it is behind the robot within '
        'arrival_passed_m).', 'm', (0.005, 2.0), live=True))
    # or the end point is already behind the robot and this near (it passed beside it)
    arrival_passed_m: float = 0.12
    # aligning to the final heading, the pose estimate moved this far from the end point (the
    # relocaliser corrected its fix): drive to the end point again
    realign_distance_m: float = 0.25
    heading_tolerance_rad: float = field(default=math.radians(2.0), metadata=param(
        'Then aligned to the final heading within this.', 'deg', (0.1, 45.0), live=True,
        name='heading_tolerance_deg', scale=math.pi / 180.0))
    paper_turn_threshold_rad: float = math.radians(10.0)
    rotate_in_place_rad: float = math.radians(60.0)
    stale_timeout_s: float = field(default=0.5, metadata=param(
        'Stop when the pose is older than this.', 's', (0.05, 10.0), live=True))
    # the final turn on the spot: monocular SLAM loses track turning in place, most of all at
    # a backward repeat's end where the camera faces what the teach run never saw, and the
    # search that followed drove the robot off the end point again and again (generated world
    # 4: 0.07 m from the end, still turning at the time limit); the wheel odometry's heading
    # over a turn on the spot is good to about a degree
    align_on_odometry_s: float = field(default=15.0, metadata=param(
        'Aligning to the final heading, the turn on the spot goes on on the wheel odometry from '
        'the last pose while SLAM tracking or the fix is lost, up to this long after that pose '
        '(0: stop and search as elsewhere).', 's', (0.0, 60.0), live=True))
    # a pose stamped further than this ahead of the node's clock is not trusted (stale)
    max_future_s: float = field(default=0.2, metadata=param(
        "Stop when the pose is stamped more than this ahead of the node's clock.", 's',
        (0.0, 10.0), live=True))
    initial_turn_rps: float = 0.30
    initial_linear_mps: float = 0.12  # an arc, not a pure turn: monocular SLAM needs
    # translation to initialise and to place objects (radius v / w = 0.4 m, so the robot stays
    # within 0.8 m of its start; a tighter 0.23 m arc mapped the objects too poorly)
    # after the first turn the arc widens by this much per turn (a spiral: new viewpoints,
    # longer baselines), within about 1.6 m of where it began (the start, or where it left to)
    initial_radius_growth_m: float = field(default=0.3, metadata=param(
        'The search arc widens by this much per turn after the first.', 'm', (0.0, 2.0),
        live=True))
    initial_flip_after_s: float = field(default=3.0, metadata=param(
        'SLAM not tracking this long in the search: turn the other way, once (0: never).', 's',
        (0.0, 60.0), live=True))
    # the first turn goes toward the side of the image where SLAM tracks more features (their
    # balance, left - right over all, beyond this), else left: toward the room, away from a
    # blank wall beside the start (fwd02 turned left into a corner's walls and never got
    # out); > 1: always left
    initial_turn_feature_balance: float = field(default=0.2, metadata=param(
        'The search first turns toward the side of the image where SLAM tracks more features, '
        'when their balance (left - right over all, slam/feature_balance) is beyond this, '
        'else left (> 1: always left).', '', (0.0, 2.0), live=True))
    # after this much turning without a fix the robot leaves its place (a corner, a wall):
    # toward the 30 deg sector where the views showed the most free room ahead (their median),
    # the arc is straightened for half of it, at most initial_leave_max_m, then the tight arc
    # starts again there (0: never leave)
    initial_leave_after_rad: float = field(default=2.0 * math.pi, metadata=param(
        'Search turns without a fix before the robot leaves toward the most free room '
        '(0: never).', 'turns', (0.0, 10.0), live=True, name='initial_leave_after_turns',
        scale=2.0 * math.pi))
    initial_leave_max_m: float = field(default=1.2, metadata=param(
        'The drive out toward the most free room seen: at most this far (and half of it).',
        'm', (0.0, 5.0), live=True))
    initial_leave_min_depth_m: float = 1.5  # no direction this deep: stay
    # an estimate too weak for a fix (3 objects agree) may still be right: the search drives
    # to the nearest point of the route where it puts the robot from which the teach map can
    # relocalise it (GoalFollower.trip_targets, vtr/teach_path_relocalisable) and whose
    # straight way keeps object_clearance_m from the teach objects, turns to the taught
    # heading there -- the view the teach map was made from -- and arcs again (with its whole
    # turn budget; the trip's time is not counted). At most hypothesis_trips trips, each to
    # the nearest such point 1 m or more from the earlier trips' (where a trip brought no fix,
    # the next tries elsewhere, once the arcs there have turned initial_leave_after_turns);
    # never used to follow
    hypothesis_max_m: float = field(default=4.0, metadata=param(
        'The search drives toward the route where a search hypothesis (vtr/pose_hypothesis) '
        'puts the robot, when that is at most this far (0: never).', 'm', (0.0, 20.0),
        live=True))
    hypothesis_trips: int = 2
    hypothesis_trip_max_s: float = 60.0  # a trip ends after this long wherever it is
    initial_leave_mps: float = 0.2
    # The search moves blind but for the camera: the arcs and the drive out turn in place
    # while SLAM's points (not the floor) are nearer than search_clearance_m ahead (the last
    # view at this heading, within 3 s), and they drive on only where a view showed free room
    # (search_lookahead_m ahead of the base and search_half_width_m to each side of that lie on
    # rays seen free), or for search_blind_m in all before SLAM has seen anything (it needs to
    # move to initialise)
    search_clearance_m: float = field(default=0.5, metadata=param(
        'The search turns in place while SLAM sees something nearer than this ahead (not the '
        'floor; slam/free_ahead).', 'm', (0.0, 5.0), live=True))
    search_lookahead_m: float = 0.35
    search_half_width_m: float = 0.2  # the points beside it too: the Kobuki's radius is 0.175 m
    search_blind_m: float = 0.6
    initial_motion_max_s: float = field(default=80.0, metadata=param(
        'The initial search motion: at most this long.', 's', (0.0, 600.0), live=True))
    initial_motion_max_rad: float = field(default=4.5 * math.pi, metadata=param(
        'The initial search motion: at most this many turns of arc (turning in place does not '
        'count).', 'turns', (0.0, 10.0), live=True, name='initial_motion_max_turns',
        scale=2.0 * math.pi))
    # relocalisation lost or ambiguous, or SLAM's tracking lost, after a fix: stop at once;
    # after recovery_after_s still without it, search with the initial-motion arc again (at
    # most recovery_max_s, then give up). A standing robot sees nothing new and gives SLAM no
    # parallax to initialise again, so waiting alone would never resolve it.
    recovery_after_s: float = field(default=2.0, metadata=param(
        'Relocalisation or SLAM tracking lost this long: search with the slow arc (< 0: stay '
        'stopped).', 's',
        (-1.0, 60.0), live=True))
    recovery_max_s: float = field(default=30.0, metadata=param(
        'Give up a search after this long.', 's', (0.0, 600.0), live=True))
    # The Kobuki's bumper (bits 1 right, 2 centre, 4 left, as kobuki_ros's SensorState):
    # pressed, the robot backs off bump_back_off_m, turns bump_turn_rad away from the side
    # that was hit (the centre alone: the way the search turns) and goes on; the search then
    # turns in place while the point it would drive to (search_lookahead_m ahead) is within
    # search_half_width_m + 0.1 m of a place the bumper touched. The bump_max-th press ends
    # the repeat (blocked).
    bump_back_off_m: float = field(default=0.15, metadata=param(
        'A bumper press: back off this far, then turn away from the side hit.', 'm',
        (0.0, 1.0), live=True))
    bump_back_off_mps: float = 0.1
    bump_turn_rad: float = math.radians(45.0)
    bump_turn_rps: float = 0.6
    bump_max: int = field(default=8, metadata=param(
        'The repeat ends (GAVE_UP, blocked) at this many bumper presses.', '', (1, 1000),
        live=True))
    bump_rim_m: float = 0.2  # where a press touched: this far from the base's centre
    # the pursuit passes the teach map's objects (GoalFollower.objects_xy) with the base's
    # centre at least this far from theirs (a Kobuki's 0.175 m radius, half a chair's
    # diagonal, 0.35 m, a margin for map error; 0: off). The taught route keeps 1 m from every
    # object, so this shapes only the drive to the route from the start and back to it.
    object_clearance_m: float = field(default=0.6, metadata=param(
        "The pursuit passes the teach map's objects (vtr/teach_objects) with the base this far "
        'from their centres (0: off).', 'm', (0.0, 3.0), live=True))
    # and the places its bumper touched, following, with the base this far from each: the
    # base's 0.175 m radius and a margin (a press is at the rim, not at an object's centre)
    touch_clearance_m: float = 0.4

    def __post_init__(self) -> None:
        if self.direction not in ('forward', 'backward'):
            raise ValueError(f"direction must be 'forward' or 'backward', got {self.direction!r}")
        if self.controller not in ('pursuit', 'paper'):
            raise ValueError(f"controller must be 'pursuit' or 'paper', got {self.controller!r}")
        if self.bump_back_off_mps <= 0 or self.bump_turn_rps <= 0 or self.bump_max < 1:
            raise ValueError('bump_back_off_mps and bump_turn_rps must be > 0, bump_max >= 1')


@dataclass(frozen=True)
class Command:
    """A velocity command with the follower's state and why."""

    linear_mps: float
    angular_rps: float
    state: FollowerState
    reason: str
    goal_xy: tuple[float, float] | None = None
    distance_to_end_m: float | None = None


@dataclass
class TaughtPath:
    """Keyframe positions ``(K, 2)`` and headings ``(K,)`` of the base in the teach map."""

    xy: NDArray[np.float64]
    heading: NDArray[np.float64]
    metric_scale: float | None = None

    def __post_init__(self) -> None:
        self.xy = np.asarray(self.xy, dtype=np.float64).reshape(-1, 2)
        self.heading = np.asarray(self.heading, dtype=np.float64).reshape(-1)
        if len(self.xy) < 2 or len(self.heading) != len(self.xy):
            raise ValueError('a taught path needs at least two keyframes with headings')
        if not (np.isfinite(self.xy).all() and np.isfinite(self.heading).all()):
            raise ValueError('the taught path has non-finite values')
        seg = np.linalg.norm(np.diff(self.xy, axis=0), axis=1)
        self.along = np.concatenate([[0.0], np.cumsum(seg)])  # arc length [map units]
        self.spacing = float(np.median(seg[seg > 0])) if (seg > 0).any() else 1.0

    @property
    def units_per_m(self) -> float | None:
        return None if not self.metric_scale else 1.0 / self.metric_scale

    def reversed(self) -> TaughtPath:
        """The same path driven backward (start and end swapped, headings turned around)."""
        return TaughtPath(self.xy[::-1].copy(), wrap_angle(self.heading[::-1] + math.pi),
                          self.metric_scale)

    def project(self, xy: NDArray[np.float64]) -> float:
        """Arc length of the closest point of the path to ``xy``."""
        a, b = self.xy[:-1], self.xy[1:]
        d = b - a
        L2 = np.maximum((d * d).sum(axis=1), 1e-18)
        t = np.clip(((xy - a) * d).sum(axis=1) / L2, 0.0, 1.0)
        p = a + t[:, None] * d
        i = int(np.argmin(np.linalg.norm(p - xy, axis=1)))
        return float(self.along[i] + t[i] * math.sqrt(L2[i]))

    def point_at(self, s: float) -> NDArray[np.float64]:
        s = float(np.clip(s, 0.0, self.along[-1]))
        return np.array([np.interp(s, self.along, self.xy[:, 0]),
                         np.interp(s, self.along, self.xy[:, 1])])


def _at_rim(xy: NDArray[np.float64], bearing: float, rim: float) -> NDArray[np.float64]:
    """Where a bumper press at ``bearing`` touched: ``rim`` from the base's centre ``xy``."""
    return xy + rim * np.array([math.cos(bearing), math.sin(bearing)])


def _cluster(points: NDArray[np.float64], clearance: NDArray[np.float64], first: int
             ) -> NDArray[np.int64]:
    """The obstacles reached from ``first`` through circles (of their ``clearance``) that
    overlap: a base keeping its clearance from both cannot pass between two of them."""
    gap = np.linalg.norm(points[:, None] - points[None], axis=2) < \
        clearance[:, None] + clearance[None]
    seen = np.zeros(len(points), dtype=bool)
    seen[first] = True
    frontier = [first]
    while frontier:
        new = np.flatnonzero(gap[frontier].any(axis=0) & ~seen)
        seen[new] = True
        frontier = new.tolist()
    return np.flatnonzero(seen)


@dataclass
class GoalFollower:
    """Call :meth:`step` at a fixed rate with the latest inputs; it returns a safe command."""

    path: TaughtPath
    config: FollowerConfig = field(default_factory=FollowerConfig)
    objects_xy: NDArray[np.float64] | None = None  # (M, 2) teach-map objects [map units]
    # (N, 3) base poses (x, y [map units], heading) of the route where the teach map can
    # relocalise the robot: the search's trips go to the nearest of these (None: not known,
    # any keyframe of the path; none: no trips)
    trip_targets: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        self.objects_xy = None if self.objects_xy is None else \
            np.asarray(self.objects_xy, dtype=np.float64).reshape(-1, 2)
        self.trip_targets = None if self.trip_targets is None else \
            np.asarray(self.trip_targets, dtype=np.float64).reshape(-1, 3)
        self.route = self.path if self.config.direction == 'forward' else self.path.reversed()
        self.final_heading = float(self.route.heading[-1])
        self.state = FollowerState.WAITING
        self.progress: float | None = None  # arc length reached along the route
        self.goal_s: float | None = None
        self.v = 0.0
        self.w = 0.0
        self._last_t: float | None = None
        self._initial_t0: float | None = None
        self._initial_turned = 0.0
        self._turn_sign = 1.0  # +1: the search arc turns left
        self._turn_chosen = False  # the first turn's side, from the features, is chosen
        self._flipped = False  # the search has turned the other way (it does so once)
        self._untracked_since: float | None = None
        # the base's pose since the follower began, dead-reckoned from its own commands
        self._search_xy = np.zeros(2)
        self._search_yaw = 0.0
        self._blind_m = 0.0  # driven where no view had shown free room
        # (x, y, yaw, free room ahead [m], time [s]) of the recent views, in that frame
        self._views: collections.deque[tuple[float, float, float, float, float]] = \
            collections.deque(maxlen=4000)
        self._leave_left_m: float | None = None  # driving out: distance still to go
        # a trip toward a hypothesis: (route point, taught heading there, facing it now),
        # in the search's frame; when it began; how many so far
        self._trip: tuple[NDArray[np.float64], float, bool] | None = None
        self._trip_t0 = 0.0
        self._trip_points: list[NDArray[np.float64]] = []  # where the trips went
        self._trip_keyframes: list[NDArray[np.float64]] = []  # ... their targets (map units)
        self.trips = 0
        self._left = False  # the search has left its first place
        self.ever_relocalised = False
        self._lost_since: float | None = None
        self.bumps = 0  # bumper presses so far
        self._touched: list[NDArray[np.float64]] = []  # where, in the search's frame
        self._touched_map: list[NDArray[np.float64]] = []  # where, following (map units)
        self._drove: tuple[float, NDArray[np.float64], float] | None = None  # (t, xy, yaw)
        self._bump: tuple[float, float] | None = None  # (time of the press, turn sign)

    # ------------------------------------------------------------------ units
    def _to_m(self, d_units: float) -> float:
        s = self.route.metric_scale
        return d_units * s if s else d_units / self.route.spacing * 0.25

    def _to_units(self, metres: float) -> float:
        return metres / self._to_m(1.0)

    def _spacing_units(self) -> float:
        upm = self.route.units_per_m
        return self.config.goal_spacing_m * upm if upm else \
            self.config.goal_spacing_keyframes * self.route.spacing

    # ------------------------------------------------------------------ main
    def step(self, now_s: float, pose: tuple[float, float, float] | None,
             pose_stamp_s: float | None, relocalised: bool, slam_ok: bool = True,
             external_stop: bool = False, free_ahead_m: float | None = None,
             feature_balance: float | None = None, bumper: int = 0,
             pose_on_odometry: bool = False,
             hypothesis: tuple[float, float, float] | None = None) -> Command:
        """One control step.

        Args:
            now_s: the node clock [s] (sim time with use_sim_time).
            pose: the robot base (x, y, yaw) in the teach map, or None.
            pose_stamp_s: stamp of that pose [s].
            relocalised: the relocaliser's state is RELOCALISED (not AMBIGUOUS, not lost).
            slam_ok: SLAM is TRACKING / RELOCALISED.
            external_stop: an operator's stop (std_msgs/Bool).
            free_ahead_m: how far the robot could drive straight on before SLAM's points
                that are not the floor [m], if known: the search arcs keep off walls and
                leave them with it.
            feature_balance: (left - right) / all of the image features SLAM tracks, if
                known: the search's first turn goes toward the side with more of them.
            bumper: the bumper bits pressed since the last step (0: none, or no bumper).
            pose_on_odometry: ``pose`` was carried from its stamp to ``now_s`` by the wheel
                odometry (the final turn may go on on it, ``align_on_odometry_s``).
            hypothesis: where an estimate short of a fix puts the base (x, y, yaw, teach
                map) now, if there is a fresh one: the search may drive toward the route
                with it (``hypothesis_max_m``); nothing else uses it.
        """
        dt = 0.05 if self._last_t is None else max(1e-3, min(0.5, now_s - self._last_t))
        self._last_t = now_s
        self._search_yaw += self.w * dt
        self._search_xy += self.v * dt * np.array([math.cos(self._search_yaw),
                                                   math.sin(self._search_yaw)])
        if slam_ok and free_ahead_m is not None and math.isfinite(free_ahead_m) and \
                free_ahead_m > 0:
            self._views.append((float(self._search_xy[0]), float(self._search_xy[1]),
                                self._search_yaw, float(free_ahead_m), now_s))
        if external_stop:
            return self._stop('external stop requested')
        if self.state == FollowerState.ARRIVED:
            return self._out(0.0, 0.0, 'arrived', dt, smooth=False)
        if self.state == FollowerState.GAVE_UP:
            return self._out(0.0, 0.0, 'gave up: ' + (
                'blocked' if self.bumps >= self.config.bump_max else 'not relocalised'), dt,
                smooth=False)
        bumped = self._bumped(now_s, dt, bumper)
        if bumped is not None:
            return bumped
        if not self.ever_relocalised and not relocalised:
            return self._initial_motion(now_s, dt, slam_ok, feature_balance, hypothesis)
        aligning = self._align_on_odometry(now_s, pose, pose_stamp_s, relocalised, slam_ok,
                                           pose_on_odometry, dt)
        if aligning is not None:
            return aligning
        if not relocalised or not slam_ok:
            # a stop at once, then the slow search: standing, SLAM could not initialise
            # again (it needs parallax) nor the relocaliser see anything new
            return self._recover(now_s, dt, slam_ok, 'relocalisation lost or ambiguous'
                                 if not relocalised else 'SLAM tracking lost')
        self._lost_since = None
        if pose is None or pose_stamp_s is None:
            return self._stop('no pose')
        if not all(math.isfinite(v) for v in pose) or not math.isfinite(pose_stamp_s):
            return self._stop('pose is NaN')
        if now_s - pose_stamp_s > self.config.stale_timeout_s:
            return self._stop(f'pose is stale ({now_s - pose_stamp_s:.2f} s old)')
        if pose_stamp_s - now_s > self.config.max_future_s:
            return self._stop(f'pose is stamped {pose_stamp_s - now_s:.2f} s in the future '
                              'of the clock: not trusted')
        self.ever_relocalised = True
        return self._drive(now_s, np.array(pose[:2]), float(pose[2]), dt)

    def _bumped(self, now_s: float, dt: float, bumper: int) -> Command | None:
        """The back-off after a bumper press, or None when there is none to do."""
        cfg = self.config
        if bumper and self._bump is None:
            self.bumps += 1
            if self.bumps >= cfg.bump_max:
                self.state = FollowerState.GAVE_UP
                return self._out(0.0, 0.0, f'gave up: blocked (bumper pressed {self.bumps} '
                                 'times)', dt, smooth=False)
            left, right = bool(bumper & 4), bool(bumper & 1)
            sign = -1.0 if left and not right else 1.0 if right and not left else \
                self._turn_sign
            self._bump = (now_s, sign)
            # where it touched (on the side pressed, at the base's rim): the search keeps off
            side = math.radians(60.0) * ((1.0 if left else 0.0) - (1.0 if right else 0.0))
            self._touched.append(_at_rim(self._search_xy, self._search_yaw + side,
                                         cfg.bump_rim_m))
            if self._drove is not None and now_s - self._drove[0] <= cfg.stale_timeout_s:
                _, xy, yaw = self._drove  # following: the pursuit passes that place from now
                self._touched_map.append(_at_rim(xy, yaw + side,
                                                 self._to_units(cfg.bump_rim_m)))
        if self._bump is None:
            return None
        t0, sign = self._bump
        back_s = cfg.bump_back_off_m / cfg.bump_back_off_mps
        self.state = FollowerState.BUMPED
        if now_s - t0 < back_s:
            return self._out(-cfg.bump_back_off_mps, 0.0, 'bumper pressed: backing off', dt,
                             smooth=False)
        if now_s - t0 < back_s + cfg.bump_turn_rad / cfg.bump_turn_rps:
            return self._out(0.0, sign * cfg.bump_turn_rps, 'bumper pressed: turning away',
                             dt, smooth=False)
        self._bump = None
        return None

    def _initial_motion(self, now_s: float, dt: float, slam_ok: bool,
                        feature_balance: float | None = None,
                        hypothesis: tuple[float, float, float] | None = None) -> Command:
        cfg = self.config
        if self._initial_t0 is None:
            self._initial_t0 = now_s
        if not self._turn_chosen and feature_balance is not None and \
                math.isfinite(feature_balance):
            self._turn_chosen = True  # once, with the first image's features
            if abs(feature_balance) > cfg.initial_turn_feature_balance:
                self._turn_sign = 1.0 if feature_balance > 0 else -1.0
        self.state = FollowerState.INITIAL_MOTION
        trip = self._toward_hypothesis(now_s, dt, hypothesis)
        if trip is not None:
            return trip
        if self.v > 0.01:  # turning in place (held) is no progress: only arcs use up turns
            self._initial_turned += abs(self.w) * dt
        if now_s - self._initial_t0 > cfg.initial_motion_max_s or \
                self._initial_turned > cfg.initial_motion_max_rad:
            self.state = FollowerState.GAVE_UP
            return self._out(0.0, 0.0, 'initial motion gave up: not relocalised', dt,
                             smooth=False)
        # SLAM not tracking for a while: the arc is turning toward a blank wall or corner;
        # turn the other way, toward what the camera saw when it started
        if slam_ok:
            self._untracked_since = None
        elif self._untracked_since is None:
            self._untracked_since = now_s
        elif cfg.initial_flip_after_s > 0 and not self._flipped and \
                now_s - self._untracked_since > cfg.initial_flip_after_s:
            self._turn_sign = -self._turn_sign  # once only: back and forth drives straight on
            self._flipped = True
            self._untracked_since = now_s
        # after the first turn the arc may widen (a spiral), to see the room from new places
        turns = max(0.0, self._initial_turned / (2.0 * math.pi) - 1.0)
        v = cfg.initial_linear_mps + cfg.initial_radius_growth_m * turns * cfg.initial_turn_rps
        hold = self._hold(now_s, v * dt)
        leave = self._leave(dt, hold)
        if leave is not None:
            return leave
        return self._out(0.0 if hold else v, self._turn_sign * cfg.initial_turn_rps,
                         'initial motion: a slow tight arc to initialise SLAM and see objects' +
                         (f' ({hold}: turning in place)' if hold else '') +
                         ('' if slam_ok else ' (SLAM initialising)'), dt)

    def _hold(self, now_s: float, step_m: float, straight: bool = False) -> str:
        """Why the search must not drive on now ('' if it may): the point ahead is where the
        bumper touched something, an obstacle is in SLAM's last view at this heading (within
        3 s), or no view has shown free room ahead and the blind allowance is spent (then
        ``step_m`` is taken from it). Ahead: the point ``search_lookahead_m`` ahead and, on
        an arc, those ``search_half_width_m`` beside it; driving ``straight`` on, the point
        alone (a view's free room is of a corridor wider than the base)."""
        cfg = self.config
        fwd = np.array([math.cos(self._search_yaw), math.sin(self._search_yaw)])
        ahead = self._search_xy + cfg.search_lookahead_m * fwd
        if any(np.linalg.norm(ahead - p) < cfg.search_half_width_m + 0.1
               for p in self._touched):
            return 'the bumper touched something there'
        for _, _, yaw, free, t in reversed(self._views):
            if now_s - t > 3.0:
                break
            if abs(float(wrap_angle(self._search_yaw - yaw))) < math.radians(20.0):
                if free < cfg.search_clearance_m:
                    return f'an obstacle {free:.2f} m ahead'
                break
        if self._views:  # are the points ahead (centre, left, right) on rays seen free?
            r = np.array(self._views)
            u = np.stack([np.cos(r[:, 2]), np.sin(r[:, 2])], axis=1)
            left = np.array([-fwd[1], fwd[0]])
            covered = True
            for side in (0.0,) if straight else \
                    (0.0, cfg.search_half_width_m, -cfg.search_half_width_m):
                d = self._search_xy + cfg.search_lookahead_m * fwd + side * left - r[:, :2]
                along = (d * u).sum(axis=1)
                lateral = np.abs(d[:, 0] * u[:, 1] - d[:, 1] * u[:, 0])
                covered &= bool(np.any((along >= 0.0) & (along <= r[:, 3]) & (lateral < 0.15)))
            if covered:
                return ''
        if self._blind_m < cfg.search_blind_m:
            self._blind_m += step_m
            return ''
        return 'no view has shown free room ahead'

    def _leave(self, dt: float, hold: str) -> Command | None:
        """The drive out of the first place (a corner, a wall) toward the most free room seen,
        or None while arcing."""
        cfg = self.config
        if self._leave_left_m is not None:
            self._leave_left_m -= abs(self.v) * dt
            if self._leave_left_m > 0 and not hold:
                return self._out(cfg.initial_leave_mps, 0.0, 'initial motion: leaving toward '
                                 'the most free room seen', dt)
            self._leave_left_m, self._left = None, True
            self._initial_turned = 0.0  # a tight arc again, with the whole turn budget
            return None
        if self._left or hold or cfg.initial_leave_after_rad <= 0 or \
                self._initial_turned < cfg.initial_leave_after_rad:
            return None
        target = self._most_free_sector()
        if target is None:  # nowhere deep enough seen yet: go on arcing (and looking)
            return None
        yaw, depth = target
        if abs(float(wrap_angle(self._search_yaw - yaw))) < math.radians(8.0):
            self._leave_left_m = min(cfg.initial_leave_max_m, 0.5 * depth)
            return self._out(cfg.initial_leave_mps, 0.0, 'initial motion: leaving toward the '
                             'most free room seen', dt)
        return None

    def _toward_hypothesis(self, now_s: float, dt: float,
                           hypothesis: tuple[float, float, float] | None) -> Command | None:
        """The trip to the route where a search hypothesis puts the robot (turn toward the
        point, drive there while :meth:`_hold` allows, turn to the taught heading), or None
        when there is none to make."""
        cfg = self.config
        if self._trip is None:
            if hypothesis is None or cfg.hypothesis_max_m <= 0 or \
                    self.trips >= cfg.hypothesis_trips or self._leave_left_m is not None or \
                    not all(math.isfinite(v) for v in hypothesis):
                return None
            if self.trips and self._initial_turned < cfg.initial_leave_after_rad:
                return None  # the arcs at the last trip's place have not looked around yet
            target = self._trip_target(hypothesis)
            if target is None:
                return None
            self._trip, keyframe = target
            point, heading, _ = self._trip
            if (np.linalg.norm(point - self._search_xy) < 0.3 and
                    abs(float(wrap_angle(heading - self._search_yaw))) < math.radians(15.0)) or \
                    any(np.linalg.norm(point - p) < 1.0 for p in self._trip_points):
                self._trip = None  # there already, or where a trip went: nothing new
                return None
            self._trip_points.append(point)
            self._trip_keyframes.append(keyframe)
            self.trips += 1
            self._trip_t0 = now_s
        point, heading, facing = self._trip
        to = point - self._search_xy
        err = float(wrap_angle(math.atan2(to[1], to[0]) - self._search_yaw))
        dist = float(np.linalg.norm(to))
        over = now_s - self._trip_t0 > cfg.hypothesis_trip_max_s
        if not facing and (dist < 0.1 or (dist < 0.3 and abs(err) > math.pi / 2) or over or
                           (abs(err) < math.radians(15.0) and
                            self._hold(now_s, cfg.initial_leave_mps * dt, straight=True))):
            facing = True  # there (or blocked on the way, or out of time): face the route
            self._trip = (point, heading, True)
        if not facing:
            if abs(err) >= math.radians(15.0):
                return self._out(0.0, math.copysign(cfg.initial_turn_rps, err),
                                 'initial motion: turning toward the route where a search '
                                 'hypothesis puts the robot', dt)
            return self._out(cfg.initial_leave_mps, float(np.clip(
                1.5 * err, -cfg.initial_turn_rps, cfg.initial_turn_rps)),
                f'initial motion: driving toward the route where a search hypothesis puts '
                f'the robot ({dist:.1f} m to go)', dt)
        err = float(wrap_angle(heading - self._search_yaw))
        if abs(err) > math.radians(5.0) and not over:
            return self._out(0.0, math.copysign(cfg.initial_turn_rps, err),
                             'initial motion: at the route, turning to the taught heading', dt)
        # done: the arcs again from here, with the whole turn budget; the trip's time is given
        # back to the search's
        self._trip = None
        self._initial_turned = 0.0
        self._left = True
        if self._initial_t0 is not None:
            self._initial_t0 += now_s - self._trip_t0
        return None

    def _trip_target(self, hypothesis: tuple[float, float, float]
                     ) -> tuple[tuple[NDArray[np.float64], float, bool],
                                NDArray[np.float64]] | None:
        """The nearest of the :attr:`trip_targets` (without them: the keyframes of the
        taught path) within ``hypothesis_max_m`` of where the hypothesis puts the base, 1 m
        or more from the targets of the trips so far, whose straight way from there keeps
        ``object_clearance_m`` from the teach objects (but those the base is already that
        near): (the point, the taught heading there, False) in the search's frame, and the
        point in the map; None if none is."""
        cfg = self.config
        xy, yaw = np.array(hypothesis[:2], dtype=np.float64), float(hypothesis[2])
        targets = self.trip_targets if self.trip_targets is not None else \
            np.column_stack([self.path.xy, self.path.heading])
        P, headings = targets[:, :2], targets[:, 2]
        ok = np.linalg.norm(P - xy, axis=1) <= self._to_units(cfg.hypothesis_max_m)
        for tried in self._trip_keyframes:
            ok &= np.linalg.norm(P - tried, axis=1) >= self._to_units(1.0)
        clear = self._to_units(cfg.object_clearance_m)
        if self.objects_xy is not None and len(self.objects_xy) and clear > 0:
            obj = self.objects_xy[np.linalg.norm(self.objects_xy - xy, axis=1) > clear]
            way = P - xy  # (K, 2)
            t = np.clip(way @ (obj - xy).T / np.maximum((way * way).sum(axis=1), 1e-18)[:, None],
                        0.0, 1.0)  # (K, M)
            gap = np.linalg.norm(xy + t[..., None] * way[:, None] - obj[None], axis=2)
            ok &= (gap >= clear).all(axis=1)
        if not ok.any():
            return None
        k = int(np.flatnonzero(ok)[np.argmin(np.linalg.norm(P[ok] - xy, axis=1))])
        # the keyframe as seen from the hypothesis, placed in the search's frame (metres)
        x, y, heading = carry((float(self._search_xy[0]), float(self._search_xy[1]),
                               self._search_yaw), (float(xy[0]), float(xy[1]), yaw),
                              (float(P[k, 0]), float(P[k, 1]), float(headings[k])),
                              self._to_m(1.0))
        return (np.array([x, y]), heading, False), P[k].copy()

    def _most_free_sector(self) -> tuple[float, float] | None:
        """(search yaw, free room [m]) of the 30-degree sector with the most free room ahead
        (the median of its views); None below ``initial_leave_min_depth_m``."""
        if len(self._views) < 10:
            return None
        d = np.array(self._views)[:, 2:4]  # (yaw, free room)
        sector = np.floor(np.mod(d[:, 0], 2.0 * math.pi) / math.radians(30.0)).astype(int)
        best: tuple[float, float] | None = None
        for k in np.unique(sector):
            sel = sector == k
            if sel.sum() < 3:
                continue
            depth = float(np.median(d[sel, 1]))
            if best is None or depth > best[1]:
                best = ((k + 0.5) * math.radians(30.0), depth)
        if best is None or best[1] < self.config.initial_leave_min_depth_m:
            return None
        return best

    def _recover(self, now_s: float, dt: float, slam_ok: bool, why: str) -> Command:
        """Relocalisation or SLAM tracking lost (``why``) after a fix: stopped for
        ``recovery_after_s``, then the slow arc for at most ``recovery_max_s``, then give up."""
        cfg = self.config
        if self._lost_since is None:
            self._lost_since = now_s
        lost_for = now_s - self._lost_since
        if cfg.recovery_after_s < 0 or lost_for < cfg.recovery_after_s:
            return self._stop(why)
        if lost_for > cfg.recovery_after_s + cfg.recovery_max_s:
            self.state = FollowerState.GAVE_UP
            return self._out(0.0, 0.0, f'recovery gave up: {why}, not regained', dt,
                             smooth=False)
        self.state = FollowerState.RECOVERING
        hold = self._hold(now_s, cfg.initial_linear_mps * dt)
        return self._out(0.0 if hold else cfg.initial_linear_mps,
                         self._turn_sign * cfg.initial_turn_rps,
                         f'{why}: searching with the slow arc' +
                         (f' ({hold}: turning in place)' if hold else '') +
                         ('' if slam_ok else ' (SLAM not tracking)'), dt)

    def _align_on_odometry(self, now_s: float, pose: tuple[float, float, float] | None,
                           pose_stamp_s: float | None, relocalised: bool, slam_ok: bool,
                           on_odometry: bool, dt: float) -> Command | None:
        """Aligning to the final heading with SLAM tracking or the fix lost (or the pose
        stale): the turn on the spot on the pose the wheel odometry carried from the last fix,
        within ``align_on_odometry_s`` of it; None when that does not apply."""
        cfg = self.config
        fresh = pose_stamp_s is not None and now_s - pose_stamp_s <= cfg.stale_timeout_s
        if self.state != FollowerState.ALIGNING or (relocalised and slam_ok and fresh) or \
                not on_odometry or pose is None or pose_stamp_s is None or \
                not all(math.isfinite(v) for v in pose) or \
                not 0.0 <= now_s - pose_stamp_s <= cfg.align_on_odometry_s:
            return None
        self._lost_since = None
        dist_end_m = self._to_m(float(np.linalg.norm(self.route.xy[-1] - np.array(pose[:2]))))
        return self._align(float(pose[2]), dist_end_m, dt, ' (on the wheel odometry: ' + (
            'SLAM tracking lost' if not slam_ok else 'no fix' if not relocalised else
            'pose stale') + ')')

    def _align(self, yaw: float, dist_end_m: float, dt: float, note: str = '') -> Command:
        """The turn on the spot to the final heading, ARRIVED within its tolerance."""
        cfg = self.config
        err = float(wrap_angle(self.final_heading - yaw))
        if abs(err) < cfg.heading_tolerance_rad:
            self.state = FollowerState.ARRIVED
            return self._out(0.0, 0.0, 'arrived' + note, dt, dist_end=dist_end_m)
        self.state = FollowerState.ALIGNING
        w = float(np.clip(2.0 * err, -cfg.max_angular_rps, cfg.max_angular_rps))
        if abs(w) < 0.15:
            w = math.copysign(0.15, err)
        return self._out(0.0, w, 'aligning to the final heading' + note, dt,
                         dist_end=dist_end_m)

    def _drive(self, now_s: float, xy: NDArray[np.float64], yaw: float, dt: float
               ) -> Command:
        cfg, route = self.config, self.route
        self._drove = (now_s, xy, yaw)
        s_here = route.project(xy[None])
        if self.progress is None:
            self.progress = s_here  # first goal: the closest point of the path
            self.goal_s = s_here
        self.progress = max(self.progress, s_here) if \
            np.linalg.norm(route.point_at(s_here) - xy) < self._spacing_units() else \
            self.progress
        end = route.xy[-1]
        to_end = end - xy
        dist_end_m = self._to_m(float(np.linalg.norm(to_end)))
        passed = dist_end_m < cfg.arrival_passed_m and \
            abs(float(wrap_angle(math.atan2(to_end[1], to_end[0]) - yaw))) > math.pi / 2
        # aligning, the estimate may jump (a corrected fix): far from the end, drive there again
        if (self.state == FollowerState.ALIGNING and dist_end_m < cfg.realign_distance_m) or (
                (dist_end_m < cfg.arrival_tolerance_m or passed) and
                self.progress > route.along[-1] - self._spacing_units()):
            return self._align(yaw, dist_end_m, dt)
        self.state = FollowerState.DRIVING
        # the goal point: about one spacing ahead of the progress along the route
        assert self.goal_s is not None
        if self._to_m(float(np.linalg.norm(route.point_at(self.goal_s) - xy))) < \
                max(cfg.lookahead_m, 0.3) or self.goal_s <= self.progress:
            self.goal_s = min(route.along[-1], self.progress + self._spacing_units())
        goal = route.point_at(self.goal_s)
        if self.goal_s >= route.along[-1] - 1e-9:
            goal = end
        reason = 'following the taught path'
        if cfg.controller == 'pursuit':
            aside = self._around_objects(xy, goal)
            if aside is not None:
                goal, reason = aside, 'following the taught path (passing an object)'
        to_goal = goal - xy
        heading_err = float(wrap_angle(math.atan2(to_goal[1], to_goal[0]) - yaw))
        dist_goal_m = self._to_m(float(np.linalg.norm(to_goal)))
        if cfg.controller == 'paper':
            if abs(heading_err) > cfg.paper_turn_threshold_rad:
                v, w = 0.0, math.copysign(cfg.max_angular_rps * 0.5, heading_err)
            else:
                v, w = cfg.max_linear_mps, 1.5 * heading_err
        else:
            if abs(heading_err) > cfg.rotate_in_place_rad:
                v, w = 0.0, float(np.clip(1.5 * heading_err, -cfg.max_angular_rps,
                                          cfg.max_angular_rps))
            else:
                L = max(dist_goal_m, 0.2)
                curvature = 2.0 * math.sin(heading_err) / L
                v = cfg.max_linear_mps / (1.0 + 0.5 * abs(curvature))
                v = min(v, max(0.03, 0.8 * dist_end_m))  # slow down toward the end
                w = v * curvature
        return self._out(v, w, reason, dt, goal=(float(goal[0]), float(goal[1])),
                         dist_end=dist_end_m)

    def _obstacles(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """What the pursuit passes: ``(N, 2)`` points and ``(N,)`` clearances [map units] --
        the teach map's objects (``object_clearance_m``), the places the bumper touched while
        following (``touch_clearance_m``); none whose circle holds the route's end point (it
        must stay reachable: the teach run ended there)."""
        cfg = self.config
        sets = [(self.objects_xy, cfg.object_clearance_m)] \
            if self.objects_xy is not None and len(self.objects_xy) else []
        if self._touched_map:
            sets.append((np.array(self._touched_map), cfg.touch_clearance_m))
        sets = [(p, self._to_units(c)) for p, c in sets if c > 0]
        if not sets:
            return np.zeros((0, 2)), np.zeros(0)
        pts = np.concatenate([p for p, _ in sets])
        c = np.concatenate([np.full(len(p), c) for p, c in sets])
        keep = np.linalg.norm(pts - self.route.xy[-1], axis=1) > c
        return pts[keep], c[keep]

    def _around_objects(self, xy: NDArray[np.float64], goal: NDArray[np.float64]
                        ) -> NDArray[np.float64] | None:
        """When the straight way to ``goal`` passes within its clearance of an obstacle
        (:meth:`_obstacles`; the nearest such along it), the point where the way from ``xy``
        touches the circles around it and around every obstacle whose circle overlaps them
        (the base cannot pass between two such: :func:`_cluster`), on the side that turns
        the way less (for one circle, the side the way already passes it); out of the
        circle, straight away from the obstacle, when inside it; else None."""
        obj, clear = self._obstacles()
        d = goal - xy
        length = float(np.linalg.norm(d))
        if not len(obj) or length < 1e-9:
            return None
        u = d / length
        rel = obj - xy
        along = rel @ u
        left = u[0] * rel[:, 1] - u[1] * rel[:, 0]  # > 0: the obstacle is left of the way
        near = np.flatnonzero((along > 0.0) & (along < length + clear) &
                              (np.abs(left) < clear))
        if not len(near):
            return None
        i = near[np.argmin(along[near])]
        dist = np.linalg.norm(rel, axis=1)
        if dist[i] <= clear[i] * 1.05:  # inside the circle: out of it, straight away from it
            return obj[i] - 1.2 * clear[i] * rel[i] / max(float(dist[i]), 1e-9)
        group = _cluster(obj, clear, i)
        group = group[dist[group] > clear[group] * 1.05]  # (not those the base is in)
        bearing = np.arctan2(left[group], along[group])  # from the way, > 0: left
        half = np.arcsin(clear[group] / dist[group])
        sides = ((float(np.max(bearing + half)), int(np.argmax(bearing + half))),
                 (float(np.min(bearing - half)), int(np.argmin(bearing - half))))
        turn, k = min(sides, key=lambda a: abs(a[0]))
        if abs(turn) > 0.9 * math.pi:  # the cluster all around: the nearest circle's side
            k = int(np.flatnonzero(group == i)[0])
            turn = float(bearing[k] - math.copysign(half[k], left[i]))
        ca, sa = math.cos(turn), math.sin(turn)
        way = np.array([ca * u[0] - sa * u[1], sa * u[0] + ca * u[1]])
        j = group[k]
        return xy + math.sqrt(float(dist[j] ** 2 - clear[j] ** 2)) * way

    # ------------------------------------------------------------------ outputs
    def _stop(self, reason: str) -> Command:
        self.state = FollowerState.STOPPED if self.state != FollowerState.ARRIVED else \
            self.state
        self.v = self.w = 0.0  # a safety stop is immediate: no smoothing
        return Command(0.0, 0.0, self.state, reason)

    def _out(self, v: float, w: float, reason: str, dt: float, smooth: bool = True,
             goal: tuple[float, float] | None = None, dist_end: float | None = None) -> Command:
        cfg = self.config
        v = float(np.clip(v, -cfg.max_linear_mps, cfg.max_linear_mps))
        w = float(np.clip(w, -cfg.max_angular_rps, cfg.max_angular_rps))
        if smooth:
            dv, dw = cfg.max_linear_accel * dt, cfg.max_angular_accel * dt
            v = self.v + float(np.clip(v - self.v, -dv, dv))
            w = self.w + float(np.clip(w - self.w, -dw, dw))
        self.v, self.w = v, w
        return Command(v, w, self.state, reason, goal, dist_end)
