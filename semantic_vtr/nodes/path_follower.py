"""``path_follower``: drives the taught path with ``cmd_vel``, failing safe.

Subscribes ``vtr/pose`` (the camera pose in ``teach_map``), ``vtr/relocalization`` (JSON),
``vtr/teach_path`` (nav_msgs/Path of the teach keyframes, transient-local), ``slam/status``
(DiagnosticArray: LOST stops the robot; its ``free_ahead_m`` keeps the search off walls and
steers it out of corners, its ``feature_balance`` picks the side of the search's first turn),
``vtr/teach_scale`` (metres per teach-map unit, transient-local, from the relocalizer),
``vtr/teach_objects`` (PoseArray, transient-local: the pursuit passes these objects),
``bumper`` (std_msgs/UInt8, the Kobuki's bumper bits as kobuki_ros's ``sensors/core`` has
them: 1 right, 2 centre, 4 left; a press makes the robot back off and turn away) and
``vtr/stop`` (std_msgs/Bool, an operator's stop). A ``control_hz`` timer on the node clock (sim
time with ``use_sim_time``) publishes ``cmd_vel`` (geometry_msgs/Twist; remap to
``commands/velocity`` for kobuki_ros), ``vtr/goal`` (PoseStamped) and ``vtr/status``
(DiagnosticArray with the state and the reason). Zero velocity whenever the pose is stale,
SLAM is lost, the relocalisation is not RELOCALISED, an input is NaN, or the stop is set.
"""
from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped, Twist
from nav_msgs.msg import Path
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Bool, Float64, String, UInt8

from semantic_vtr import conversions as cv
from semantic_vtr.core.follower import (base_pose_from_camera, FollowerConfig, FollowerState,
                                        GoalFollower, TaughtPath)
from semantic_vtr.core.schemas import RelocalizationMessage
from semantic_vtr.errors import ConversionError, SchemaError
from semantic_vtr.nodes.common import declare, latched_qos, reliable_qos, run_node

__all__ = ['PathFollowerNode', 'main']


def _number(values: dict[str, str], key: str) -> float:
    """A diagnostic value as a float, NaN when it is missing or not a number."""
    try:
        return float(values.get(key, 'nan'))
    except ValueError:
        return math.nan


class PathFollowerNode(Node):
    """Thin wrapper around :class:`~semantic_vtr.core.follower.GoalFollower`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('path_follower', **kwargs)
        self.fcfg = FollowerConfig(
            direction=declare(self, 'direction', 'forward', "'forward' or 'backward'."),
            controller=declare(self, 'controller', 'pursuit', "'pursuit' or 'paper'."),
            goal_spacing_m=declare(self, 'goal_spacing_m', 1.0, 'Goal point spacing [m].',
                                   float_range=(0.1, 10.0)),
            max_linear_mps=declare(self, 'max_linear_mps', 0.3, 'Speed limit [m/s].',
                                   float_range=(0.0, 0.7)),
            max_angular_rps=declare(self, 'max_angular_rps', 1.2, 'Turn rate limit [rad/s].',
                                    float_range=(0.0, math.pi)),
            arrival_tolerance_m=declare(self, 'arrival_tolerance_m', 0.03,
                                        'Arrived within this of the end point [m].',
                                        float_range=(0.005, 2.0)),
            heading_tolerance_rad=math.radians(declare(
                self, 'heading_tolerance_deg', 2.0, 'Final alignment tolerance [deg].',
                float_range=(0.1, 45.0))),
            stale_timeout_s=declare(self, 'stale_timeout_s', 0.5,
                                    'Stop when the pose is older than this [s].',
                                    float_range=(0.05, 10.0)),
            recovery_after_s=declare(self, 'recovery_after_s', 2.0,
                                     'Relocalisation lost this long: search with the slow arc '
                                     '[s] (< 0: stay stopped).', float_range=(-1.0, 60.0)),
            recovery_max_s=declare(self, 'recovery_max_s', 30.0,
                                   'Give up a search after this long [s].',
                                   float_range=(0.0, 600.0)),
            initial_motion_max_s=declare(self, 'initial_motion_max_s', 80.0,
                                         'Initial search motion: at most this long [s].',
                                         float_range=(0.0, 600.0)),
            initial_motion_max_rad=2.0 * math.pi * declare(
                self, 'initial_motion_max_turns', 2.25,
                'Initial search motion: at most this many turns of arc (not in place).',
                float_range=(0.0, 10.0)),
            initial_radius_growth_m=declare(
                self, 'initial_radius_growth_m', 0.3,
                'The search arc widens by this much per turn after the first [m].',
                float_range=(0.0, 2.0)),
            initial_turn_feature_balance=declare(
                self, 'initial_turn_feature_balance', 0.2,
                'The search first turns toward the side of the image where SLAM tracks more '
                'features, when their balance (left - right over all, on slam/status) is beyond '
                'this, else left (> 1: always left).', float_range=(0.0, 2.0)),
            initial_flip_after_s=declare(
                self, 'initial_flip_after_s', 3.0,
                'SLAM not tracking this long in the search: turn the other way, once [s] '
                '(0: never).', float_range=(0.0, 60.0)),
            initial_leave_after_rad=2.0 * math.pi * declare(
                self, 'initial_leave_after_turns', 1.0,
                'Search turns without a fix before the robot leaves toward the most free room '
                '(0: never).', float_range=(0.0, 10.0)),
            initial_leave_max_m=declare(
                self, 'initial_leave_max_m', 1.2,
                'The drive out toward the most free room seen: at most this far (and half '
                'of it) [m].', float_range=(0.0, 5.0)),
            search_clearance_m=declare(
                self, 'search_clearance_m', 0.5,
                'The search turns in place while SLAM sees something nearer than this ahead '
                '(not the floor) [m].', float_range=(0.0, 5.0)),
            bump_back_off_m=declare(
                self, 'bump_back_off_m', 0.15,
                'A bumper press: back off this far, then turn away from the side hit [m].',
                float_range=(0.0, 1.0)),
            bump_max=declare(self, 'bump_max', 8,
                             'The repeat ends (GAVE_UP, blocked) at this many bumper presses.',
                             int_range=(1, 1000)),
            object_clearance_m=declare(
                self, 'object_clearance_m', 0.6,
                'The pursuit passes the teach map\'s objects (vtr/teach_objects) with the '
                'base this far from their centres [m] (0: off).', float_range=(0.0, 3.0)))
        self.camera_forward_m = declare(self, 'camera_forward_m', 0.10,
                                        'Optical centre ahead of base_link [m].',
                                        float_range=(-1.0, 1.0))
        period = 1.0 / declare(self, 'control_hz', 20.0, 'Control rate [Hz].',
                               float_range=(1.0, 100.0))
        self.core: GoalFollower | None = None
        self.pose: tuple[float, float, float] | None = None
        self.pose_stamp_s: float | None = None
        self.relocalised = False
        self.slam_ok = True
        self.free_ahead_m: float | None = None
        self.feature_balance: float | None = None
        self.stop = False
        self.bumper = 0  # bits pressed since the last control step
        self.objects_xy: np.ndarray | None = None  # the teach map's objects (teach_map)
        self.metric_scale: float | None = None  # metres per teach-map unit
        self._path_msg: Path | None = None
        self.pub_cmd = self.create_publisher(Twist, 'cmd_vel', reliable_qos())
        self.pub_goal = self.create_publisher(PoseStamped, 'vtr/goal', reliable_qos())
        self.pub_status = self.create_publisher(DiagnosticArray, 'vtr/status', reliable_qos())
        self.create_subscription(PoseStamped, 'vtr/pose', self._on_pose, reliable_qos())
        self.create_subscription(String, 'vtr/relocalization', self._on_reloc, latched_qos())
        self.create_subscription(Path, 'vtr/teach_path', self._on_path, latched_qos())
        self.create_subscription(DiagnosticArray, 'slam/status', self._on_slam, reliable_qos())
        self.create_subscription(Float64, 'vtr/teach_scale', self._on_scale, latched_qos())
        self.create_subscription(Bool, 'vtr/stop', self._on_stop, reliable_qos())
        self.create_subscription(UInt8, 'bumper', self._on_bumper, reliable_qos())
        self.create_subscription(PoseArray, 'vtr/teach_objects', self._on_objects,
                                 latched_qos())
        self.timer = self.create_timer(period, self.tick)

    def _on_path(self, msg: Path) -> None:
        if len(msg.poses) < 2:
            self.get_logger().error('taught path has fewer than two poses: ignored')
            return
        self._path_msg = msg
        self._build()

    def _build(self) -> None:
        """The follower over the taught path: the keyframes are camera poses; the base is
        ``camera_forward_m`` behind each (in teach units once the teach scale is known)."""
        msg = self._path_msg
        if msg is None:
            return
        fwd = self.camera_forward_m / self.metric_scale if self.metric_scale else 0.0
        try:
            poses = [base_pose_from_camera(cv.pose_to_matrix(p.pose), fwd) for p in msg.poses]
            path = TaughtPath(np.array([p[:2] for p in poses]), np.array([p[2] for p in poses]),
                              self.metric_scale)
        except (ConversionError, ValueError) as err:
            self.get_logger().error(f'unusable taught path: {err}')
            return
        self.core = GoalFollower(path, self.fcfg, self.objects_xy)

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            T = cv.pose_to_matrix(msg.pose)
        except ConversionError:
            self.pose = (math.nan, math.nan, math.nan)  # the core stops on NaN
            return
        fwd = self.camera_forward_m / self.metric_scale if self.metric_scale else 0.0
        self.pose = base_pose_from_camera(T, fwd)
        self.pose_stamp_s = cv.stamp_to_ns(msg.header.stamp) / 1e9

    def _on_reloc(self, msg: String) -> None:
        try:
            self.relocalised = RelocalizationMessage.from_json(msg.data).state == 'RELOCALISED'
        except SchemaError as err:
            self.relocalised = False
            self.get_logger().error(f'bad relocalisation message: {err}',
                                    throttle_duration_sec=2.0)

    def _on_slam(self, msg: DiagnosticArray) -> None:
        if msg.status:
            values = {kv.key: kv.value for kv in msg.status[0].values}
            self.slam_ok = values.get('state', '') in ('TRACKING', 'RELOCALISED')
            depth, balance = _number(values, 'free_ahead_m'), _number(values, 'feature_balance')
            self.free_ahead_m = depth if math.isfinite(depth) and depth > 0 else None
            self.feature_balance = balance if -1.0 <= balance <= 1.0 else None

    def _on_scale(self, msg: Float64) -> None:
        if math.isfinite(msg.data) and msg.data > 0:
            self.metric_scale = float(msg.data)
            if self.core is None or self.core.state in (FollowerState.WAITING,
                                                        FollowerState.INITIAL_MOTION):
                self._build()  # not driving yet: rebuild with the camera offset in teach units
            else:
                self.core.route.metric_scale = self.metric_scale

    def _on_stop(self, msg: Bool) -> None:
        self.stop = bool(msg.data)

    def _on_objects(self, msg: PoseArray) -> None:
        self.objects_xy = cv.pose_array_to_points(msg)[:, :2]
        if self.core is not None:
            self.core.objects_xy = self.objects_xy

    def _on_bumper(self, msg: UInt8) -> None:
        self.bumper |= int(msg.data) & 7  # held until the next control step

    def tick(self) -> None:
        now = self.get_clock().now().nanoseconds / 1e9
        twist = Twist()
        if self.core is None:
            state, reason = FollowerState.WAITING.value, 'no taught path yet'
        else:
            bumper, self.bumper = self.bumper, 0  # the presses since the last step, taken
            c = self.core.step(now, self.pose, self.pose_stamp_s, self.relocalised, self.slam_ok,
                               self.stop, self.free_ahead_m, self.feature_balance, bumper)
            twist.linear.x, twist.angular.z = c.linear_mps, c.angular_rps
            state, reason = c.state.value, c.reason
            if c.goal_xy is not None:
                g = np.eye(4)
                g[:2, 3] = c.goal_xy
                self.pub_goal.publish(cv.pose_stamped(g, int(now * 1e9), 'teach_map'))
        if not (math.isfinite(twist.linear.x) and math.isfinite(twist.angular.z)):
            twist = Twist()
        self.pub_cmd.publish(twist)
        level = DiagnosticStatus.OK if state in ('DRIVING', 'ALIGNING', 'ARRIVED') else \
            DiagnosticStatus.WARN
        st = DiagnosticStatus(level=level, name='path_follower', message=f'{state}: {reason}',
                              values=[KeyValue(key='state', value=state),
                                      KeyValue(key='reason', value=reason)])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_status.publish(arr)

    def destroy_node(self) -> None:
        try:
            self.pub_cmd.publish(Twist())  # leave the robot stopped
        except Exception:  # the context may already be shutting down
            pass
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(PathFollowerNode, args)


if __name__ == '__main__':
    main()
