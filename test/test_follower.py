"""The goal-point follower: goal selection, limits, arrival and alignment, safety stops."""
from __future__ import annotations

import math

import numpy as np
import pytest

from semantic_vtr.core.follower import (FollowerConfig, FollowerState, GoalFollower,
                                        TaughtPath)
from semantic_vtr.sim.robot import KobukiBase
from semantic_vtr.sim.scenario import RobotConfig


def l_path(scale=1.0):
    """An L: 3 m east, then 2 m north, keyframes every 0.25 m (map units = m / scale)."""
    pts = [(x, 0.0) for x in np.arange(0, 3.0, 0.25)] + [(3.0, y) for y in np.arange(0, 2.01,
                                                                                      0.25)]
    xy = np.array(pts) / scale
    heading = np.array([0.0] * 12 + [math.pi / 2] * 9)
    return TaughtPath(xy, heading, metric_scale=scale)


def drive(follower, start, steps=4000, scale=1.0, dt=0.05):
    base = KobukiBase(RobotConfig(), *start)
    t = 0.0
    cmds = []
    for _ in range(steps):
        s = base.state
        pose = (s.x / scale, s.y / scale, s.yaw)
        c = follower.step(t, pose, t, relocalised=True)
        cmds.append(c)
        base.command(c.linear_mps, c.angular_rps, t)
        for _ in range(5):
            base.step(dt / 5, t)
        t += dt
        if c.state == FollowerState.ARRIVED:
            break
    return base.state, cmds


@pytest.mark.parametrize('controller', ['pursuit', 'paper'])
def test_forward_repeat_from_a_reversed_start(controller):
    f = GoalFollower(l_path(), FollowerConfig(controller=controller))
    end, cmds = drive(f, (0.5, -0.6, math.pi))  # off the path, facing the wrong way
    assert f.state == FollowerState.ARRIVED
    assert math.hypot(end.x - 3.0, end.y - 2.0) < 0.04  # arrival tolerance 0.03 m
    assert abs(math.remainder(end.yaw - math.pi / 2, 2 * math.pi)) < math.radians(3)
    assert max(abs(c.linear_mps) for c in cmds) <= 0.3 + 1e-9
    assert max(abs(c.angular_rps) for c in cmds) <= 1.2 + 1e-9


def test_backward_repeat_ends_at_the_start_facing_home():
    f = GoalFollower(l_path(), FollowerConfig(direction='backward'))
    end, _ = drive(f, (2.6, 1.5, 0.0))
    assert f.state == FollowerState.ARRIVED
    assert math.hypot(end.x, end.y) < 0.04
    # the teach start heading (east) reversed: facing west, as a robot returning home
    assert abs(math.remainder(end.yaw - math.pi, 2 * math.pi)) < math.radians(3)


def test_map_units_with_an_unknown_or_odd_scale():
    f = GoalFollower(l_path(scale=0.25), FollowerConfig())
    end, _ = drive(f, (0.0, 0.3, 0.0), scale=0.25)
    assert f.state == FollowerState.ARRIVED
    assert math.hypot(end.x - 3.0, end.y - 2.0) < 0.04  # arrival tolerance 0.03 m


def test_first_goal_is_the_closest_point_and_goals_move_forward():
    f = GoalFollower(l_path(), FollowerConfig())
    c = f.step(0.0, (3.4, 1.0, math.pi), 0.0, relocalised=True)
    assert f.progress == pytest.approx(4.0, abs=1e-6)  # 3 m east + 1 m north
    assert c.goal_xy is not None and c.goal_xy[1] > 1.0  # ahead, toward the end
    b = GoalFollower(l_path(), FollowerConfig(direction='backward'))
    c = b.step(0.0, (3.4, 1.0, math.pi), 0.0, relocalised=True)
    assert c.goal_xy[1] < 1.0  # toward the start


def test_acceleration_limits_smooth_the_commands():
    f = GoalFollower(l_path(), FollowerConfig())
    c1 = f.step(0.0, (0.0, 0.0, 0.0), 0.0, relocalised=True)
    c2 = f.step(0.05, (0.0, 0.0, 0.0), 0.05, relocalised=True)
    assert c1.linear_mps <= 0.5 * 0.05 + 1e-9
    assert c2.linear_mps - c1.linear_mps <= 0.5 * 0.05 + 1e-9


@pytest.mark.parametrize('kwargs, reason', [
    (dict(pose_stamp_s=9.0), 'stale'),
    (dict(pose=(float('nan'), 0.0, 0.0)), 'NaN'),
    (dict(relocalised=False), 'relocalisation'),
    (dict(slam_ok=False), 'SLAM'),
    (dict(external_stop=True), 'external stop'),
    (dict(pose=None), 'no pose'),
])
def test_every_safety_stop_gives_zero(kwargs, reason):
    f = GoalFollower(l_path(), FollowerConfig())
    for k in range(20):  # get it moving first
        f.step(0.05 * k, (0.0, 0.0, 0.0), 0.05 * k, relocalised=True)
    assert f.v > 0
    args = dict(now_s=10.0, pose=(0.2, 0.0, 0.0), pose_stamp_s=10.0, relocalised=True)
    args.update(kwargs)
    c = f.step(**args)
    assert (c.linear_mps, c.angular_rps) == (0.0, 0.0)
    assert c.state == FollowerState.STOPPED and reason in c.reason


def test_initial_motion_is_bounded():
    f = GoalFollower(l_path(), FollowerConfig(initial_motion_max_s=5.0))
    cmds = [f.step(0.1 * k, None, None, relocalised=False) for k in range(100)]
    assert cmds[5].state == FollowerState.INITIAL_MOTION and cmds[5].angular_rps > 0
    cfg = FollowerConfig()
    assert 0.0 < cmds[20].linear_mps <= cfg.initial_linear_mps + 1e-9
    assert cfg.initial_linear_mps / cfg.initial_turn_rps <= 0.5  # an arc of radius <= 0.5 m
    assert cmds[-1].state == FollowerState.GAVE_UP
    assert (cmds[-1].linear_mps, cmds[-1].angular_rps) == (0.0, 0.0)


def test_initial_arc_turns_away_when_slam_cannot_track():
    cfg = FollowerConfig(initial_flip_after_s=3.0)
    f = GoalFollower(l_path(), cfg)
    # SLAM tracks for 2 s, then not (a blank wall ahead) for 4 s, then tracks again
    cmds = [f.step(0.1 * k, None, None, relocalised=False, slam_ok=not 20 <= k < 60)
            for k in range(100)]
    assert all(c.angular_rps > 0 for c in cmds[5:50])  # left, until 3 s without tracking
    assert all(c.angular_rps < 0 for c in cmds[60:])  # then right, and it stays so
    assert all(abs(c.angular_rps) <= cfg.initial_turn_rps + 1e-9 for c in cmds)
    # SLAM never tracks: one flip only (turning back and forth would drive straight on)
    f = GoalFollower(l_path(), cfg)
    cmds = [f.step(0.1 * k, None, None, relocalised=False, slam_ok=False) for k in range(300)]
    assert all(c.angular_rps < 0 for c in cmds[40:250])  # (it gives up at 26 s)


def test_initial_turn_goes_toward_the_features_once():
    """The first turn goes toward the side of the image where SLAM tracks more features (a
    blank wall on the other side), chosen with the first balance known; a small imbalance or
    none keeps the default (left)."""
    def first_turns(balances, slam_ok=True):
        f = GoalFollower(l_path(), FollowerConfig())
        return [f.step(0.1 * k, None, None, relocalised=False, slam_ok=slam_ok,
                       feature_balance=b).angular_rps for k, b in enumerate(balances)]
    assert all(w < 0 for w in first_turns([-0.6] * 20))  # features on the right: turn right
    assert all(w > 0 for w in first_turns([0.6] * 20))
    assert all(w > 0 for w in first_turns([-0.1] * 20))  # too even to choose: left
    assert all(w > 0 for w in first_turns([None] * 20))
    assert all(w < 0 for w in first_turns([None, -0.6] + [0.9] * 20)[1:])  # chosen once
    # it still turns the other way once when SLAM does not track: here from right to left
    w = first_turns([-0.6] * 100, slam_ok=False)
    assert all(v < 0 for v in w[:30]) and all(v > 0 for v in w[40:])


def test_initial_spiral_widens_after_the_first_turn():
    cfg = FollowerConfig(initial_radius_growth_m=0.3, initial_motion_max_s=100.0,
                         initial_motion_max_rad=4.0 * math.pi, initial_leave_after_rad=0.0)
    f = GoalFollower(l_path(), cfg)
    cmds = [f.step(0.1 * k, None, None, relocalised=False, free_ahead_m=3.0)  # an open room
            for k in range(600)]
    first_turn = int(2 * math.pi / cfg.initial_turn_rps / 0.1)
    radius = [c.linear_mps / c.angular_rps for c in cmds if c.angular_rps > 0.2]
    assert radius[first_turn - 20] == pytest.approx(cfg.initial_linear_mps /
                                                    cfg.initial_turn_rps, rel=0.02)
    assert max(radius) == pytest.approx(radius[first_turn - 20] + 0.3, abs=0.05)
    assert cmds[-1].state == FollowerState.GAVE_UP  # still bounded


def _search(cfg, depth_at, seconds=60.0, dt=0.1, yaws=None):
    """The initial motion on the Kobuki model, SLAM's free room ahead given by the heading."""
    f = GoalFollower(l_path(), cfg)
    base = KobukiBase(RobotConfig(), 0.0, 0.0, 0.0)
    xy, cmds, t = [], [], 0.0
    for _ in range(int(seconds / dt)):
        c = f.step(t, None, None, relocalised=False, free_ahead_m=depth_at(base.state.yaw))
        if yaws is not None:
            yaws.append(base.state.yaw)
        cmds.append(c)
        base.command(c.linear_mps, c.angular_rps, t)
        for _ in range(5):
            base.step(dt / 5, t)
        t += dt
        xy.append((base.state.x, base.state.y))
    return np.array(xy), cmds


def test_initial_motion_leaves_toward_the_most_free_room():
    """In a corner the search leaves, after its first turn, toward where the views showed the
    most free room (the room), for half of it at most initial_leave_max_m; it does not with
    no deep view or no free-room views at all."""
    cfg = FollowerConfig(initial_motion_max_s=60.0)
    deep = math.radians(200.0)

    def room_at_200_deg(yaw):
        return 4.0 if abs(math.remainder(yaw - deep, 2 * math.pi)) < math.radians(25) else 1.0
    xy, cmds = _search(cfg, room_at_200_deg)
    straight = [i for i, c in enumerate(cmds) if c.reason.startswith('initial motion: leaving')]
    assert straight and all(cmds[i].angular_rps == pytest.approx(0.0, abs=1e-6)
                            for i in straight[2:])
    a, b = xy[straight[0]], xy[straight[-1]]
    run = b - a
    assert np.linalg.norm(run) == pytest.approx(cfg.initial_leave_max_m, abs=0.1)
    assert abs(math.remainder(math.atan2(run[1], run[0]) - deep, 2 * math.pi)) < \
        math.radians(25)
    assert straight[0] * 0.1 >= 2 * math.pi / cfg.initial_turn_rps - 1.0  # after a whole turn
    assert cmds[-1].state == FollowerState.INITIAL_MOTION  # the arc again
    for depth_at in (lambda yaw: 1.0, lambda yaw: None):  # nowhere deep / no depth: no leaving
        xy2, cmds2 = _search(cfg, depth_at)
        assert not any(c.reason.startswith('initial motion: leaving') for c in cmds2)
        assert np.linalg.norm(xy2, axis=1).max() < 1.7
    # SLAM never sees anything: it drives search_blind_m blind (to initialise), then only turns
    xy3, cmds3 = _search(cfg, lambda yaw: None, seconds=30.0)
    path = np.linalg.norm(np.diff(xy3, axis=0), axis=1).sum()
    assert path == pytest.approx(cfg.search_blind_m, abs=0.05)
    assert 'no view has shown free room ahead' in cmds3[-1].reason
    assert cmds3[-1].linear_mps == 0.0 and cmds3[-1].angular_rps > 0


def test_search_turns_in_place_before_a_near_wall():
    """Something 0.3 m ahead (a wall north of the start): the arc does not drive on toward
    it, it turns in place until the view is free again."""
    cfg = FollowerConfig(initial_motion_max_s=40.0, search_clearance_m=0.5,
                         initial_leave_after_rad=0.0)
    north = math.pi / 2

    def wall_north(yaw):
        return 0.3 if abs(math.remainder(yaw - north, 2 * math.pi)) < math.radians(40) else 3.0
    yaws = []
    _, cmds = _search(cfg, wall_north, seconds=40.0, yaws=yaws)
    facing = [c for c, y in zip(cmds, yaws) if abs(math.remainder(y - north, 2 * math.pi)) <
              math.radians(15)]
    assert facing and all(c.linear_mps < 0.01 for c in facing)
    assert all(c.angular_rps > 0 for c in facing)  # still turning
    assert any('an obstacle 0.30 m ahead' in c.reason for c in facing)
    # facing away it drives, once a turn has shown the room ahead and to both sides of its path
    free = [c for k, (c, y) in enumerate(zip(cmds, yaws)) if k * 0.1 > 2 * math.pi / 0.3 and
            abs(math.remainder(y + north, 2 * math.pi)) < math.radians(15)]
    assert free and all(c.linear_mps > 0.1 for c in free)


def test_bad_paths_and_config():
    with pytest.raises(ValueError, match='two keyframes'):
        TaughtPath(np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(ValueError, match='non-finite'):
        TaughtPath(np.array([[0, 0], [np.nan, 1]]), np.zeros(2))
    with pytest.raises(ValueError, match='direction'):
        FollowerConfig(direction='sideways')


def test_node_publishes_zero_until_relocalised_and_on_stop(ros_context):
    from geometry_msgs.msg import Twist
    from std_msgs.msg import Bool, String, UInt8

    from semantic_vtr import conversions as cv
    from semantic_vtr.core.schemas import RelocalizationMessage
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    from semantic_vtr.testing import GraphRunner, TopicCollector
    sent, twists = [], []
    with GraphRunner(ros_context) as runner:
        node = runner.add(PathFollowerNode(context=ros_context))
        out = runner.add(TopicCollector({'cmd_vel': 'geometry_msgs/msg/Twist'},
                                        context=ros_context))

        def latest(after) -> Twist:  # the newest cmd_vel once ``after`` has published one
            n = out.count('cmd_vel')
            after()
            assert runner.spin_until(lambda: out.count('cmd_vel') > n, 5.0)
            runner.spin_for(0.05)
            sent.append(node.core.state)
            return out.on('cmd_vel')[-1]
        node.timer.cancel()  # the steps below are the only ones
        _give_l_path(node)
        assert node.core is not None
        # a new relocalisation state is acted on at once: initial motion, turning slowly
        twists.append(latest(lambda: node._on_reloc(String(data=RelocalizationMessage(
            0, 'NOT_RELOCALISED', 'test').to_json()))))
        node._on_objects(cv.points_to_pose_array(np.array([[1.0, -0.5, 0.3]]), 'teach_map'))
        assert node.core.objects_xy.tolist() == [[1.0, -0.5]]  # the pursuit will pass it
        node._on_bumper(UInt8(data=4))  # pressed on the left: the next step backs off
        twists.append(latest(node.tick))
        assert node.stage.bumper == 0  # taken by that step
        node._on_reloc(String(data='garbage'))
        assert not node.stage.relocalised
        twists.append(latest(lambda: node._on_stop(Bool(data=True))))  # at once
        twists.append(latest(node.tick))
    assert isinstance(twists[0], Twist)
    assert 0.0 <= twists[0].linear.x <= 0.08 and 0 < twists[0].angular.z <= 0.35 + 1e-9
    assert twists[1].linear.x < 0 and twists[1].angular.z == 0.0
    assert (twists[2].linear.x, twists[2].angular.z) == (0.0, 0.0)
    assert (twists[3].linear.x, twists[3].angular.z) == (0.0, 0.0)
    assert sent == [FollowerState.INITIAL_MOTION, FollowerState.BUMPED, FollowerState.STOPPED,
                    FollowerState.STOPPED]


@pytest.mark.parametrize('wait_for_tick', [False, True])
def test_node_on_simulated_time_acts_at_the_clocks_next_step(ros_context, wait_for_tick):
    """Simulated time moves in physics steps: a stop that arrives at the clock reading of the
    last step is acted on at the clock's next step, not at the next control tick (with
    wait_for_tick, as lockstep runs it, at the tick alone)."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Bool

    from semantic_vtr import conversions as cv
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    from semantic_vtr.testing import GraphRunner, TopicCollector
    with GraphRunner(ros_context) as runner:
        node = runner.add(PathFollowerNode(context=ros_context, parameter_overrides=[
            Parameter('use_sim_time', value=True),
            Parameter('wait_for_tick', value=wait_for_tick)]))
        out = runner.add(TopicCollector({'cmd_vel': 'geometry_msgs/msg/Twist'},
                                        context=ros_context))
        clock = runner.add(Node('clock_source', context=ros_context))
        pub = clock.create_publisher(Clock, '/clock', 10)

        def clock_to(t_s: float) -> None:
            pub.publish(Clock(clock=cv.ns_to_stamp(int(t_s * 1e9))))
            assert runner.spin_until(
                lambda: node.get_clock().now().nanoseconds == int(t_s * 1e9), 5.0)
        node.timer.cancel()  # no control ticks: the steps below are the only ones
        _give_l_path(node)
        clock_to(1.0)
        node.tick()  # a step at 1.0 s
        assert runner.spin_until(lambda: out.count('cmd_vel') == 1, 5.0)
        node._on_stop(Bool(data=True))  # at the same clock reading: not a new step yet
        runner.spin_for(0.2)
        assert out.count('cmd_vel') == 1 and node.core.state != FollowerState.STOPPED
        clock_to(1.01)
        if wait_for_tick:
            runner.spin_for(0.2)
            assert out.count('cmd_vel') == 1  # the next tick acts on it
        else:
            assert runner.spin_until(lambda: out.count('cmd_vel') == 2, 5.0)
            assert node.core.state == FollowerState.STOPPED
            clock_to(1.02)
            runner.spin_for(0.2)
            assert out.count('cmd_vel') == 2  # once: nothing waited at 1.01 s
            # a clock step callback that raises is guarded as any callback: the robot stops
            handle = node.create_clock_step_callback(lambda _jump: 1 / 0)
            clock_to(1.03)
            assert runner.spin_until(lambda: out.count('cmd_vel') == 3, 5.0)
            assert out.on('cmd_vel')[-1].linear.x == 0.0 and handle is not None


def _give_l_path(node) -> None:
    """The L route on ``vtr/teach_path``, as the relocaliser sends it."""
    from semantic_vtr import conversions as cv
    p = l_path()
    node._on_path(cv.keyframes_to_path(
        np.c_[p.xy, np.zeros(len(p.xy))],
        np.array([[0, 0, math.sin(h / 2), math.cos(h / 2)] for h in p.heading]),
        list(range(len(p.xy))), 'teach_map'))


@pytest.mark.parametrize('sim_time', [False, True])
def test_node_acts_on_a_new_pose_at_once_where_its_clock_moved(ros_context, sim_time):
    """On the system clock a pose gets its cmd_vel at once (not at the next tick); on a
    simulated clock that stands still (the graph in lockstep, consuming a frame) the tick at
    the frame's instant acts on it instead."""
    import rclpy.parameter
    from std_msgs.msg import String

    from semantic_vtr import conversions as cv
    from semantic_vtr.core.frames import planar_matrix
    from semantic_vtr.core.schemas import RelocalizationMessage
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    from semantic_vtr.testing import GraphRunner, TopicCollector
    with GraphRunner(ros_context) as runner:
        node = runner.add(PathFollowerNode(context=ros_context, parameter_overrides=[
            rclpy.parameter.Parameter('use_sim_time', value=sim_time)]))
        out = runner.add(TopicCollector({'cmd_vel': 'geometry_msgs/msg/Twist'},
                                        context=ros_context))
        _give_l_path(node)
        node.timer.cancel()  # the steps below are the only ones
        node.tick()
        steps = node.stage._last[0]
        reloc = RelocalizationMessage(0, 'RELOCALISED', 'test', scale=1.0, yaw_rad=0.0,
                                      translation=(0.0, 0.0, 0.0), confidence=1.0)
        node._on_reloc(String(data=reloc.to_json()))
        now_ns = node.get_clock().now().nanoseconds
        node._on_pose(cv.pose_stamped(planar_matrix(0.3, 0.0, 0.0), now_ns, 'teach_map'))
        moved = node.stage._last[0] > steps
        expected = 1 if sim_time else 3  # the tick; then the relocalisation and the pose
        assert runner.spin_until(lambda: out.count('cmd_vel') >= expected, 5.0)
        runner.spin_for(0.2)
        assert out.count('cmd_vel') == expected
        assert moved != sim_time
        if not sim_time:
            assert node.core.state in (FollowerState.DRIVING, FollowerState.ALIGNING)


def test_relocalisation_lost_stops_then_searches_then_gives_up():
    cfg = FollowerConfig(recovery_after_s=1.0, recovery_max_s=3.0)
    f = GoalFollower(l_path(), cfg)
    for k in range(20):
        f.step(0.05 * k, (0.0, 0.0, 0.0), 0.05 * k, relocalised=True)
    assert f.v > 0
    t0 = 1.0
    lost = [f.step(t0 + 0.1 * k, None, None, relocalised=False) for k in range(60)]
    assert (lost[0].linear_mps, lost[0].angular_rps) == (0.0, 0.0)  # a stop at once
    assert all(c.state == FollowerState.STOPPED for c in lost[:10])
    arc = [c for c in lost if c.state == FollowerState.RECOVERING]
    assert arc and max(c.linear_mps for c in arc) <= cfg.initial_linear_mps + 1e-9
    assert max(c.angular_rps for c in arc) > 0
    assert lost[-1].state == FollowerState.GAVE_UP
    assert (lost[-1].linear_mps, lost[-1].angular_rps) == (0.0, 0.0)
    # regained in time: it drives again
    g = GoalFollower(l_path(), cfg)
    for k in range(20):
        g.step(0.05 * k, (0.0, 0.0, 0.0), 0.05 * k, relocalised=True)
    for k in range(20):
        g.step(1.0 + 0.1 * k, None, None, relocalised=False)
    assert g.state == FollowerState.RECOVERING
    c = g.step(3.5, (0.1, 0.0, 0.0), 3.5, relocalised=True)
    assert c.state == FollowerState.DRIVING
    never = GoalFollower(l_path(), FollowerConfig(recovery_after_s=-1.0))
    for k in range(20):
        never.step(0.05 * k, (0.0, 0.0, 0.0), 0.05 * k, relocalised=True)
    assert all(never.step(1.0 + k, None, None, relocalised=False).state ==
               FollowerState.STOPPED for k in range(50))


def test_slam_lost_after_a_fix_stops_then_searches_until_slam_is_back():
    """Standing still, SLAM could never initialise again (no parallax): after
    recovery_after_s the robot searches with the slow arc, as for a lost relocalisation."""
    cfg = FollowerConfig(recovery_after_s=1.0, recovery_max_s=3.0)
    f = GoalFollower(l_path(), cfg)
    for k in range(20):
        f.step(0.05 * k, (0.0, 0.0, 0.0), 0.05 * k, relocalised=True)
    lost = [f.step(1.0 + 0.1 * k, (0.1, 0.0, 0.0), 1.0 + 0.1 * k, relocalised=True,
                   slam_ok=False) for k in range(20)]
    assert (lost[0].linear_mps, lost[0].angular_rps) == (0.0, 0.0)
    assert all(c.state == FollowerState.STOPPED and 'SLAM' in c.reason for c in lost[:10])
    arc = [c for c in lost if c.state == FollowerState.RECOVERING]
    assert arc and 'SLAM tracking lost' in arc[0].reason
    assert 0.0 < max(c.linear_mps for c in arc) <= cfg.initial_linear_mps + 1e-9
    c = f.step(3.1, (0.1, 0.0, 0.0), 3.1, relocalised=True, slam_ok=True)
    assert c.state == FollowerState.DRIVING
    gone = [f.step(4.0 + 0.1 * k, (0.1, 0.0, 0.0), 4.0 + 0.1 * k, relocalised=True,
                   slam_ok=False) for k in range(50)]
    assert gone[-1].state == FollowerState.GAVE_UP
    assert (gone[-1].linear_mps, gone[-1].angular_rps) == (0.0, 0.0)


def test_a_bumper_press_backs_off_and_turns_away_from_the_side_hit():
    """Pressed on the left while searching, the robot backs off 0.15 m (immediately, no
    smoothing), turns right about 45 deg in place, then searches on; pressed on the right it
    turns left; the centre alone keeps the search's turn; while driving it goes back to the
    path after the back-off."""
    cfg = FollowerConfig()

    def after_press(bits, relocalised=False, steps=80):
        f = GoalFollower(l_path(), cfg)
        for k in range(20):  # searching (or driving) for 1 s
            f.step(0.05 * k, (0.0, -0.3, 0.0), 0.05 * k, relocalised=relocalised)
        return f, [f.step(0.05 * k, (0.0, -0.3, 0.0), 0.05 * k, relocalised=relocalised,
                          bumper=bits if k == 20 else 0) for k in range(20, 20 + steps)]

    f, cmds = after_press(4)
    assert cmds[0].state == FollowerState.BUMPED and cmds[0].linear_mps == -0.1
    back = [c for c in cmds if 'backing off' in c.reason]
    turn = [c for c in cmds if 'turning away' in c.reason]
    assert math.isclose(sum(-c.linear_mps for c in back) * 0.05, 0.15, abs_tol=0.011)
    assert all(c.angular_rps == 0.0 for c in back) and all(c.linear_mps == 0.0 for c in turn)
    assert all(c.angular_rps < 0 for c in turn)  # hit on the left: turn right
    assert math.isclose(sum(-c.angular_rps for c in turn) * 0.05, math.radians(45), abs_tol=0.04)
    assert cmds[-1].state == FollowerState.INITIAL_MOTION and f.bumps == 1
    _, cmds = after_press(1)
    assert all(c.angular_rps > 0 for c in cmds if 'turning away' in c.reason)  # right: left
    _, cmds = after_press(2)
    assert all(c.angular_rps > 0 for c in cmds if 'turning away' in c.reason)  # the search's
    # hit head on, 45 deg is not enough: it turns in place on until the point it would drive
    # to (0.35 m ahead) is 0.3 m clear of where it touched
    held = [c for c in cmds if 'bumper touched' in c.reason]
    assert held and all(c.linear_mps == 0.0 for c in held)
    first_on = next(i for i, c in enumerate(cmds) if c.linear_mps > 0)
    assert sum(abs(c.angular_rps) for c in cmds[:first_on]) * 0.05 > math.radians(50)
    _, cmds = after_press(4, relocalised=True)
    assert cmds[0].linear_mps < 0 and cmds[-1].state == FollowerState.DRIVING


def test_the_bumper_is_held_while_backing_off_and_ends_the_repeat_when_blocked():
    cfg = FollowerConfig(bump_max=3)
    f = GoalFollower(l_path(), cfg)
    # pressed on every step: one press per back-off (it backs off, then is pressed again)
    cmds = [f.step(0.05 * k, None, None, relocalised=False, bumper=2) for k in range(400)]
    assert f.bumps == 3 and cmds[-1].state == FollowerState.GAVE_UP
    assert 'blocked' in cmds[-1].reason and (cmds[-1].linear_mps, cmds[-1].angular_rps) == \
        (0.0, 0.0)
    # an operator's stop wins over the back-off
    f = GoalFollower(l_path(), cfg)
    c = f.step(0.0, None, None, relocalised=False, external_stop=True, bumper=4)
    assert (c.linear_mps, c.angular_rps) == (0.0, 0.0) and c.state == FollowerState.STOPPED


def _closest_pass(follower, obj, start=(1.0, -1.5, math.pi / 2), bump_within_m=None):
    """Drive ``follower`` from ``start``: its closest approach to ``obj``, its state and the
    base's end; with ``bump_within_m`` the bumper is pressed whenever the base's centre comes
    that near ``obj`` (its rim against it)."""
    base = KobukiBase(RobotConfig(), *start)
    t, near = 0.0, math.inf
    for _ in range(4000):
        s = base.state
        d = math.hypot(s.x - obj[0], s.y - obj[1])
        bump = 2 if bump_within_m is not None and d < bump_within_m else 0
        c = follower.step(t, (s.x, s.y, s.yaw), t, relocalised=True, bumper=bump)
        base.command(c.linear_mps, c.angular_rps, t)
        for _ in range(5):
            base.step(0.01, t)
        t += 0.05
        near = min(near, d)
        if c.state in (FollowerState.ARRIVED, FollowerState.GAVE_UP):
            break
    return near, follower.state, base.state


def test_the_pursuit_passes_mapped_objects_on_the_way_to_the_route():
    """A start 1.5 m south of the route's first leg with a (mapped) object halfway: told of
    the object, the pursuit passes it with the base's centre about the clearance (0.6 m) from
    it, on the side the way already passed it, and still arrives; not told, it comes within a
    Kobuki's radius of it (a touch); the paper's controller is not changed."""
    obj = np.array([[1.05, -0.75]])

    def closest(objects, controller='pursuit'):
        f = GoalFollower(l_path(), FollowerConfig(controller=controller), objects)
        return _closest_pass(f, obj[0])

    near, state, end = closest(obj)
    assert 0.5 < near and state == FollowerState.ARRIVED
    assert math.hypot(end.x - 3.0, end.y - 2.0) < 0.04
    assert closest(None)[0] < 0.175
    assert closest(obj, 'paper')[0] == closest(None, 'paper')[0]


def test_the_pursuit_passes_where_the_bumper_touched_and_objects_beside_the_end():
    """Where the bumper touched something while following (an object the teach map does not
    hold: moved, or never mapped), the pursuit keeps off from then on -- one press, not a press
    per approach until the repeat gives up blocked; and an object whose clearance holds the
    route's end point is not passed (the end point stays reachable)."""
    obj = np.array([1.05, -0.75])
    # a mapped object 0.3 m beyond the end point (inside its clearance): still arrives there
    f = GoalFollower(l_path(), FollowerConfig(), np.array([[3.0, 2.3]]))
    _, state, end = _closest_pass(f, np.array([3.0, 2.3]))
    assert state == FollowerState.ARRIVED and math.hypot(end.x - 3.0, end.y - 2.0) < 0.04
    # an object it was not told of, touched (the rim 0.2 m from the centre): one press,
    # then it drives around the place and arrives
    f = GoalFollower(l_path(), FollowerConfig())
    near, state, end = _closest_pass(f, obj, bump_within_m=0.2)
    assert f.bumps == 1 and state == FollowerState.ARRIVED
    assert math.hypot(end.x - 3.0, end.y - 2.0) < 0.04
    assert len(f._touched_map) == 1


def test_the_pursuit_passes_obstacles_whose_clearances_overlap_as_one():
    """Two mapped objects on the way to the route whose circles of clearance overlap (the base
    cannot pass between them): passing the first on the side the way passes it led into the
    second's circle, then back -- the robot went to and fro there to the time limit; passed as
    one (the side that turns the way less around both), it keeps the clearance from both and
    arrives."""
    for second in ([1.01, -0.31], [0.90, -0.48], [0.95, -0.20]):
        objects = np.array([[1.48, -0.86], second])
        f = GoalFollower(l_path(), FollowerConfig(), objects)
        near, state, end = _closest_pass(f, objects[0])
        assert state == FollowerState.ARRIVED and near > 0.5, second
        assert math.hypot(end.x - 3.0, end.y - 2.0) < 0.04
        f = GoalFollower(l_path(), FollowerConfig(), objects)
        assert _closest_pass(f, objects[1])[0] > 0.5


def test_a_corrected_fix_while_aligning_sends_it_back_to_the_end_point():
    """At the end point, turning to the final heading, the pose estimate jumps 0.5 m (the
    relocaliser corrected its fix): the follower drives to the end point again instead of
    finishing the turn where it is; a small jitter keeps it aligning."""
    f = GoalFollower(l_path(), FollowerConfig())
    end = (3.0, 2.0)
    c = f.step(0.0, (*end, 0.0), 0.0, relocalised=True)  # there, facing east: turn north
    assert c.state == FollowerState.ALIGNING and c.linear_mps == 0.0
    c = f.step(0.05, (end[0] + 0.05, end[1] - 0.05, 0.2), 0.05, relocalised=True)
    assert c.state == FollowerState.ALIGNING
    c = f.step(0.1, (end[0], end[1] - 0.5, 0.4), 0.1, relocalised=True)
    assert c.state == FollowerState.DRIVING and c.goal_xy == pytest.approx(end)
    state, _ = drive(f, (end[0], end[1] - 0.5, 0.4))
    assert f.state == FollowerState.ARRIVED
    assert math.hypot(state.x - end[0], state.y - end[1]) < 0.04


def test_the_final_turn_goes_on_on_the_wheel_odometry_when_slam_or_the_fix_is_lost():
    """At the end point, turning on the spot to the final heading, SLAM loses track (as a
    monocular SLAM does turning in place, facing what the teach run never saw): the turn goes
    on on the pose the wheel odometry carries from the last fix and arrives, where it used to
    stop and search away from the end; without odometry, or too long after the last pose, it
    stops and searches as elsewhere."""
    end = (3.0, 2.0)
    cfg = FollowerConfig(recovery_after_s=1.0)
    f = GoalFollower(l_path(), cfg)
    assert f.step(0.0, (*end, 0.0), 0.0, relocalised=True).state == FollowerState.ALIGNING
    base = KobukiBase(RobotConfig(), *end, 0.0)
    t, c = 0.0, None
    for _ in range(200):  # the last pose at t = 0, carried by the odometry from then on
        t += 0.05
        s = base.state
        c = f.step(t, (s.x, s.y, s.yaw), 0.0, relocalised=True, slam_ok=False,
                   pose_on_odometry=True)
        if c.state != FollowerState.ALIGNING:
            break
        assert c.linear_mps == 0.0 and c.angular_rps > 0  # turning left, on the spot
        assert 'on the wheel odometry: SLAM tracking lost' in c.reason
        base.command(c.linear_mps, c.angular_rps, t)
        for _ in range(5):
            base.step(0.01, t)
    assert c is not None and c.state == FollowerState.ARRIVED
    assert abs(math.remainder(base.state.yaw - math.pi / 2, 2 * math.pi)) < math.radians(3)
    assert math.hypot(base.state.x - end[0], base.state.y - end[1]) < 1e-6
    # no odometry to carry the pose: a stop at once, then the search
    g = GoalFollower(l_path(), cfg)
    g.step(0.0, (*end, 0.0), 0.0, relocalised=True)
    lost = [g.step(0.05 * k, (*end, 0.0), 0.0, relocalised=False) for k in range(1, 40)]
    assert lost[0].state == FollowerState.STOPPED and lost[0].angular_rps == 0.0
    assert lost[-1].state == FollowerState.RECOVERING
    # carried too long (align_on_odometry_s after its pose): stop
    h = GoalFollower(l_path(), FollowerConfig(align_on_odometry_s=1.0))
    h.step(0.0, (*end, 0.0), 0.0, relocalised=True)
    c = h.step(0.5, (*end, 0.1), 0.0, relocalised=False, pose_on_odometry=True)
    assert c.state == FollowerState.ALIGNING and 'no fix' in c.reason
    c = h.step(1.5, (*end, 0.2), 0.0, relocalised=False, pose_on_odometry=True)
    assert c.state == FollowerState.STOPPED and c.angular_rps == 0.0
    # not aligning yet (driving): a lost fix stops as before, odometry or not
    d = GoalFollower(l_path(), cfg)
    d.step(0.0, (0.0, 0.0, 0.0), 0.0, relocalised=True)
    c = d.step(0.05, (0.0, 0.0, 0.0), 0.0, relocalised=False, pose_on_odometry=True)
    assert c.state == FollowerState.STOPPED and c.linear_mps == 0.0


def _search_with_hypothesis(cfg, start, hypothesis_of, objects_xy=None, seconds=60.0, dt=0.1,
                            trip_targets=None):
    """The initial motion on the Kobuki model with a search hypothesis at every step
    (``hypothesis_of(true pose)``; the teach map is the world, in metres), free room all
    around; never relocalised."""
    f = GoalFollower(l_path(), cfg, objects_xy, trip_targets)
    base = KobukiBase(RobotConfig(), *start)
    xy, cmds, t = [], [], 0.0
    for _ in range(int(seconds / dt)):
        s = base.state
        c = f.step(t, None, None, relocalised=False, free_ahead_m=3.0,
                   hypothesis=hypothesis_of((s.x, s.y, s.yaw)))
        cmds.append(c)
        base.command(c.linear_mps, c.angular_rps, t)
        for _ in range(5):
            base.step(dt / 5, t)
        t += dt
        xy.append((base.state.x, base.state.y, base.state.yaw))
    return np.array(xy), cmds, f


def test_the_search_drives_to_the_route_where_a_hypothesis_puts_it():
    """2 m south of the L's first leg, facing away: with a (right) hypothesis the search turns,
    drives to the nearest route point, turns to the taught heading there (east), and arcs
    again; still without a fix after a whole turn there, it makes its second trip, to the
    nearest route point 1 m or more from the first; without a hypothesis, or with one beyond hypothesis_max_m, it only arcs
    near its start."""
    cfg = FollowerConfig(initial_motion_max_s=50.0)
    start = (1.4, -2.0, math.pi)
    xy, cmds, f = _search_with_hypothesis(cfg, start, lambda p: p)
    driving = [i for i, c in enumerate(cmds) if c.reason.startswith(
        'initial motion: driving toward the route')]
    facing = [i for i, c in enumerate(cmds) if 'turning to the taught heading' in c.reason]
    assert driving and facing and driving[0] < facing[0]
    first_end = next(i for i in facing if i + 1 not in facing)  # the first trip's end
    assert all(i < first_end for i in driving if i < facing[0])
    at = xy[first_end + 1]
    assert np.hypot(at[0] - 1.5, at[1]) < 0.2  # the keyframe nearest the start: (1.5, 0)
    assert abs(math.remainder(at[2], 2 * math.pi)) < math.radians(8.0)  # facing east
    assert f.trips == 2
    first, second = f._trip_keyframes
    np.testing.assert_allclose(first, [1.5, 0.0])
    assert 1.0 <= np.linalg.norm(second - first) < 1.3  # the nearest point 1 m on
    second_start = next(i for i in driving if i > first_end)
    assert (second_start - first_end) * 0.1 > 15.0  # after the arcs looked around there
    end = xy[driving[-1] + 1]
    assert np.hypot(*(end[:2] - second)) < 0.2
    assert cmds[-1].state == FollowerState.INITIAL_MOTION and \
        cmds[-1].reason.startswith('initial motion: a slow tight arc')
    # the trip's time is given back: the search still has its 50 s after it
    assert facing[-1] * 0.1 > 10.0
    # a hypothesis 1 m north of the truth: the trip goes where it says the route is, 1 m
    # short of it (the search frame is the robot's own)
    xy2, cmds2, _ = _search_with_hypothesis(cfg, start, lambda p: (p[0], p[1] + 1.0, p[2]),
                                            seconds=30.0)
    end = [i for i, c in enumerate(cmds2) if 'turning to the taught heading' in c.reason][-1]
    assert np.hypot(xy2[end, 0] - 1.5, xy2[end, 1] + 1.0) < 0.2
    for name, kwargs in (('none', {}), ('too far', {'hypothesis_max_m': 1.5})):
        xy3, cmds3, f3 = _search_with_hypothesis(
            FollowerConfig(initial_motion_max_s=50.0, **kwargs), start,
            (lambda p: None) if name == 'none' else (lambda p: p), seconds=30.0)
        assert f3.trips == 0, name
        assert not any('hypothesis' in c.reason for c in cmds3), name
        assert np.hypot(xy3[:, 0] - start[0], xy3[:, 1] - start[1]).max() < 1.0, name


def test_the_trip_keeps_clear_of_the_teach_objects_and_ignores_bad_hypotheses():
    """A row of teach objects between the robot and the route (every straight way to it
    within object_clearance_m of one): no trip; a NaN hypothesis: none either."""
    cfg = FollowerConfig(initial_motion_max_s=50.0)
    start = (1.4, -2.0, math.pi)
    wall = np.array([(x, -1.0) for x in np.arange(-4.0, 8.01, 0.5)])
    _, cmds, f = _search_with_hypothesis(cfg, start, lambda p: p, objects_xy=wall,
                                         seconds=20.0)
    assert f.trips == 0 and not any('hypothesis' in c.reason for c in cmds)
    _, cmds2, f2 = _search_with_hypothesis(cfg, start, lambda p: (math.nan, p[1], p[2]),
                                           seconds=5.0)
    assert f2.trips == 0 and all(math.isfinite(c.linear_mps) for c in cmds2)


def test_the_trip_goes_to_the_nearest_route_point_the_teach_map_can_relocalise_from():
    """Only the L's second leg relocalisable (trip_targets): from 2 m south of the first leg
    the trip goes to the nearest point of that leg, (3, 0), and turns north there -- not to the
    nearer (1.5, 0); with no relocalisable point at all there is no trip."""
    cfg = FollowerConfig(initial_motion_max_s=50.0)
    start = (1.4, -2.0, math.pi)
    path = l_path()
    leg = np.column_stack([path.xy, path.heading])[12:]
    xy, cmds, f = _search_with_hypothesis(cfg, start, lambda p: p, trip_targets=leg)
    facing = [i for i, c in enumerate(cmds) if 'turning to the taught heading' in c.reason]
    assert f.trips == 1 and facing
    at = xy[facing[-1] + 1]
    assert np.hypot(at[0] - 3.0, at[1]) < 0.2
    assert abs(math.remainder(at[2] - math.pi / 2, 2 * math.pi)) < math.radians(8.0)
    _, cmds2, f2 = _search_with_hypothesis(cfg, start, lambda p: p, seconds=20.0,
                                           trip_targets=np.zeros((0, 3)))
    assert f2.trips == 0 and not any('hypothesis' in c.reason for c in cmds2)
