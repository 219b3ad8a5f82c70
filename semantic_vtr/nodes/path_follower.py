"""``path_follower``: drives the taught route with ``cmd_vel``, failing safe (a thin adapter around
:class:`~semantic_vtr.core.engine.FollowingStage`).

Subscribes ``vtr/teach_path`` (nav_msgs/Path of the teach keyframes), ``vtr/teach_scale`` (metres
per teach-map unit), ``vtr/teach_objects`` (PoseArray: the pursuit passes these objects) and
``vtr/teach_path_relocalisable`` (the keyframes from which the teach map can relocalise: the
search's trips go there; without it, to any keyframe), all transient-local, from the
relocalizer; ``vtr/pose`` (the camera pose in ``teach_map``), ``vtr/pose_hypothesis`` (where an
estimate short of a fix puts it: the search drives toward the route with it,
``hypothesis_max_m``),
``vtr/relocalization`` (JSON: its state), ``slam/tracking`` (std_msgs/Bool: not tracking stops the
robot, and after ``recovery_after_s`` it searches with the slow arc, as when the relocalisation is
lost: SLAM needs motion to initialise again), ``slam/free_ahead`` (sensor_msgs/Range: the search
keeps off walls and steers out of corners with it), ``slam/feature_balance`` (std_msgs/Float64: the
side of the search's first turn), ``bumper`` (std_msgs/UInt8, the Kobuki's bumper bits as
kobuki_ros's ``sensors/core`` has them: 1 right, 2 centre, 4 left; a press makes the robot back off
and turn away), ``odom`` (nav_msgs/Odometry: each control step carries the pose from its image's
instant to its own by the wheel odometry since) and ``vtr/stop`` (std_msgs/Bool, an operator's
stop). A ``control_hz`` timer on the node clock (sim time with ``use_sim_time``), and each new
pose, relocalisation state or stop at once (where the clock has moved since the last step; else
at its next step, or with ``wait_for_tick`` at the next tick), publish ``cmd_vel``
(geometry_msgs/Twist; remap to ``commands/velocity`` for kobuki_ros), ``vtr/goal`` (PoseStamped)
and ``vtr/status`` (DiagnosticArray with the state and the reason). Zero velocity whenever the
pose is stale or stamped in the future, an input is NaN or cannot be read (until the next good
pose), or the stop is set; SLAM not tracking or the relocalisation not RELOCALISED stop it at
once, then the bounded slow search. Speed and turn limits, tolerances and thresholds may be set
while it runs (``ros2 param set``); the others are fixed at start-up.
"""
from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Range
from std_msgs.msg import Bool, Float64, String, UInt8

from semantic_vtr import conversions as cv
from semantic_vtr.core.engine import FollowingStage, FollowingStageConfig
from semantic_vtr.core.follower import FollowerState
from semantic_vtr.core.schemas import RelocalizationMessage
from semantic_vtr.errors import ConversionError, SchemaError
from semantic_vtr.nodes.common import (declare_config, GuardedCallbacks, latched_qos,
                                       odometry_callback, reliable_qos, run_node)

__all__ = ['PathFollowerNode', 'main']

_OK_STATES = (FollowerState.DRIVING.value, FollowerState.ALIGNING.value,
              FollowerState.ARRIVED.value)


class PathFollowerNode(GuardedCallbacks, Node):
    """Thin adapter around :class:`~semantic_vtr.core.engine.FollowingStage`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('path_follower', **kwargs)
        self.config: FollowingStageConfig = declare_config(self, FollowingStageConfig,
                                                           self._on_config)
        self.stage = FollowingStage(self.config)
        self.pub_cmd = self.create_publisher(Twist, 'cmd_vel', reliable_qos())
        self.pub_goal = self.create_publisher(PoseStamped, 'vtr/goal', reliable_qos())
        self.pub_status = self.create_publisher(DiagnosticArray, 'vtr/status', reliable_qos())
        self.create_subscription(Float64, 'vtr/teach_scale', self._on_scale, latched_qos())
        self.create_subscription(PoseArray, 'vtr/teach_objects', self._on_objects,
                                 latched_qos())
        self.create_subscription(Path, 'vtr/teach_path', self._on_path, latched_qos())
        self.create_subscription(Path, 'vtr/teach_path_relocalisable', self._on_relocalisable,
                                 latched_qos())
        self.create_subscription(PoseStamped, 'vtr/pose', self._on_pose, reliable_qos())
        self.create_subscription(PoseStamped, 'vtr/pose_hypothesis', self._on_hypothesis,
                                 reliable_qos())
        self.create_subscription(String, 'vtr/relocalization', self._on_reloc, latched_qos())
        self.create_subscription(Bool, 'slam/tracking', self._on_tracking, reliable_qos())
        self.create_subscription(Range, 'slam/free_ahead', self._on_free_ahead, reliable_qos())
        self.create_subscription(Float64, 'slam/feature_balance', self._on_balance,
                                 reliable_qos())
        self.create_subscription(Odometry, 'odom', odometry_callback(self, self.stage.on_odometry),
                                 reliable_qos(50))
        self.create_subscription(UInt8, 'bumper', self._on_bumper, reliable_qos())
        self.create_subscription(Bool, 'vtr/stop', self._on_stop, reliable_qos())
        self.timer = self.create_timer(1.0 / self.config.control_hz, self.tick)
        # on simulated time: what came at the clock reading of the last step, at the next one
        self._waiting = False
        self._clock_steps = None if self.config.wait_for_tick else \
            self.create_clock_step_callback(self._on_clock_step)

    @property
    def core(self) -> Any:
        return self.stage.follower

    def _on_config(self, config: FollowingStageConfig) -> None:
        self.config = config
        self.stage.set_config(config)

    def _on_path(self, msg: Path) -> None:
        try:
            self.stage.set_route(np.array([cv.pose_to_matrix(p.pose) for p in msg.poses]))
        except (ConversionError, ValueError) as err:
            self.get_logger().error(f'unusable taught path ({len(msg.poses)} poses): {err}')

    def _on_relocalisable(self, msg: Path) -> None:
        try:
            self.stage.set_trip_targets(np.array([cv.pose_to_matrix(p.pose) for p in msg.poses]))
        except (ConversionError, ValueError) as err:
            self.get_logger().error(f'unusable relocalisable path ({len(msg.poses)} poses): '
                                    f'{err}; the search trips to any keyframe')
            self.stage.set_trip_targets(None)

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            T = cv.pose_to_matrix(msg.pose)
        except ConversionError:
            T = None  # the follower stops on it
        self.stage.on_pose(T, cv.stamp_to_ns(msg.header.stamp) / 1e9)
        self._act_now()

    def _on_hypothesis(self, msg: PoseStamped) -> None:
        try:
            T = cv.pose_to_matrix(msg.pose)
        except ConversionError as err:
            self.get_logger().error(f'dropped a search hypothesis: {err}',
                                    throttle_duration_sec=2.0)
            return
        self.stage.on_hypothesis(T, cv.stamp_to_ns(msg.header.stamp) / 1e9)

    def _on_reloc(self, msg: String) -> None:
        try:
            reloc = RelocalizationMessage.from_json(msg.data)
            self.stage.on_relocalization(reloc.state, reloc.confidence)
        except SchemaError as err:
            self.stage.on_relocalization('')
            self.get_logger().error(f'bad relocalisation message: {err}',
                                    throttle_duration_sec=2.0)
        self._act_now()

    def _on_scale(self, msg: Float64) -> None:
        self.stage.set_teach_scale(float(msg.data))

    def _on_objects(self, msg: PoseArray) -> None:
        self.stage.set_objects(cv.pose_array_to_points(msg)[:, :2])

    def _on_tracking(self, msg: Bool) -> None:
        self.stage.on_tracking(bool(msg.data))

    def _on_free_ahead(self, msg: Range) -> None:
        self.stage.on_free_ahead(float(msg.range))

    def _on_balance(self, msg: Float64) -> None:
        self.stage.on_feature_balance(float(msg.data))

    def _on_bumper(self, msg: UInt8) -> None:
        self.stage.on_bumper(int(msg.data))  # held until the next control step

    def _on_stop(self, msg: Bool) -> None:
        self.stage.on_stop(bool(msg.data))
        self._act_now()

    def _act_now(self) -> None:
        """A new pose, relocalisation state or stop is acted on at once, not at the next
        tick, when the clock has moved since the last step (FollowingStage.due); else at the
        clock's next step (or with ``wait_for_tick`` at the next tick)."""
        if self.stage.due(self.get_clock().now().nanoseconds / 1e9):
            self.tick()
        else:
            self._waiting = self._clock_steps is not None

    def _on_clock_step(self, _jump: Any) -> None:
        """The clock moved (simulated time: a /clock message)."""
        if self._waiting:
            self.tick()

    def on_callback_error(self) -> None:
        """An input it could not take, or a failed tick: no pose to act on until the next
        one, and the robot stopped now."""
        self.stage.on_pose(None, self.get_clock().now().nanoseconds / 1e9)
        self.pub_cmd.publish(Twist())

    def tick(self) -> None:
        self._waiting = False
        now = self.get_clock().now()
        c = self.stage.step(now.nanoseconds / 1e9)
        twist = Twist()
        twist.linear.x, twist.angular.z = c.linear_mps, c.angular_rps
        self.pub_cmd.publish(twist)
        if c.goal_xy is not None:
            g = np.eye(4)
            g[:2, 3] = c.goal_xy
            self.pub_goal.publish(cv.pose_stamped(g, now.nanoseconds, 'teach_map'))
        state = c.state.value
        level = DiagnosticStatus.OK if state in _OK_STATES else DiagnosticStatus.WARN
        st = DiagnosticStatus(level=level, name='path_follower', message=f'{state}: {c.reason}',
                              values=[KeyValue(key='state', value=state),
                                      KeyValue(key='reason', value=c.reason)])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = now.to_msg()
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
