"""The turtlebot_sim node over DDS, and recording / replaying simulated bags."""
from __future__ import annotations

import json
import math
from pathlib import Path

from geometry_msgs.msg import Twist
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from semantic_vtr import conversions as cv
from semantic_vtr.cli.main import main as cli_main
from semantic_vtr.io.bag import BagReader, read_info
from semantic_vtr.nodes.common import reliable_qos, sensor_qos
from semantic_vtr.nodes.turtlebot_sim import TurtlebotSim
from semantic_vtr.testing import GraphRunner, replay_bag, TopicCollector

REPO = Path(__file__).resolve().parents[1]


def test_sim_node_drives_and_publishes(ros_context):
    with GraphRunner(ros_context, threaded=True) as runner:
        sim = runner.add(TurtlebotSim(context=ros_context, parameter_overrides=[
            Parameter('scenario', value='short'), Parameter('start', value='0.0,0.0,90.0'),
            Parameter('real_time_factor', value=0.0)]))
        out = runner.add(TopicCollector({
            'camera/image_raw': 'sensor_msgs/msg/Image',
            'camera/camera_info': 'sensor_msgs/msg/CameraInfo',
            'odom': 'nav_msgs/msg/Odometry', 'ground_truth/pose': 'geometry_msgs/msg/PoseStamped',
            'ground_truth/detections': 'std_msgs/msg/String', '/clock': 'rosgraph_msgs/msg/Clock'},
            context=ros_context, qos=sensor_qos(100)))
        driver = runner.add(Node('driver', context=ros_context))
        pub = driver.create_publisher(Twist, 'cmd_vel', reliable_qos())
        cmd = Twist()
        cmd.linear.x = 0.4
        timer = driver.create_timer(0.05, lambda: pub.publish(cmd))
        assert runner.spin_until(lambda: out.count('ground_truth/pose') >= 25, 60.0)
        driver.destroy_timer(timer)
        poses = out.on('ground_truth/pose')
    assert sim.frames >= 25
    first, last = poses[0].pose.position, poses[-1].pose.position
    assert last.y - first.y > 0.2  # it drove north (yaw 90 deg)
    assert abs(last.x - first.x) < 0.02
    img = cv.image_to_numpy(out.on('camera/image_raw')[-1])
    assert img.shape == (360, 640, 3) and img.std() > 10
    info = cv.camera_info_to_camera(out.on('camera/camera_info')[-1])
    assert info.fx == np.float64(info.fy) and abs(info.fx - 264.5) < 1.0
    stamps = [cv.stamp_to_ns(m.clock) for m in out.on('/clock')]
    assert stamps == sorted(stamps)
    odom = out.on('odom')[-1]
    assert odom.header.frame_id == 'odom' and odom.child_frame_id == 'base_link'
    assert odom.twist.twist.linear.x > 0.2
    dets = [cv.msg_to_detections(m) for m in out.on('ground_truth/detections')]
    assert any(d.detections for d in dets)


def _run_with_a_slow_renderer(ros_context, monkeypatch, render_s: float, skip: int):
    """``turtlebot_sim`` at a quarter of real time with a renderer taking ``render_s`` of wall
    time a frame (``max_skipped_frames``: ``skip``), until 5 frames: each render's (exposure
    stamp, start, end) on the wall clock, the /clock readings heard (wall time, stamp) and the
    frames' stamps."""
    import threading
    import time
    from rosgraph_msgs.msg import Clock
    from semantic_vtr.sim.simulator import Simulator
    renders: list[tuple[int, float, float]] = []
    develop = Simulator.develop

    def slow_develop(self, exposure):  # a slow renderer
        a = time.monotonic()
        time.sleep(render_s)
        frame = develop(self, exposure)
        renders.append((exposure.stamp_ns, a, time.monotonic()))
        return frame
    monkeypatch.setattr(Simulator, 'develop', slow_develop)
    clock: list[tuple[float, int]] = []
    lock = threading.Lock()
    with GraphRunner(ros_context, threaded=True) as runner:
        listener = runner.add(Node('clock_listener', context=ros_context))

        def on_clock(m: Clock) -> None:
            with lock:
                clock.append((time.monotonic(), cv.stamp_to_ns(m.clock)))
        listener.create_subscription(Clock, '/clock', on_clock, reliable_qos(1000))
        out = runner.add(TopicCollector({'ground_truth/pose': 'geometry_msgs/msg/PoseStamped'},
                                        context=ros_context, qos=sensor_qos(100)))
        sim = runner.add(TurtlebotSim(start_thread=False, context=ros_context,
                                      parameter_overrides=[
                                          Parameter('scenario', value='short'),
                                          Parameter('start', value='0.0,0.0,90.0'),
                                          Parameter('real_time_factor', value=0.25),
                                          Parameter('max_skipped_frames', value=skip)]))
        assert runner.spin_until(lambda: sim.pub_clock.get_subscription_count() >= 1 and
                                 sim.count_subscribers('ground_truth/pose') >= 1, 10.0)
        sim.start_thread()
        assert runner.spin_until(lambda: out.count('ground_truth/pose') >= 5, 60.0)
    with lock:
        seen = list(clock)
    return renders, seen, [cv.stamp_to_ns(m.header.stamp) for m in out.on('ground_truth/pose')]


def test_the_clock_goes_on_while_a_frame_renders(ros_context, monkeypatch):
    """Free running, the physics, odometry and /clock go on while the camera's frame renders
    (a node on sim time then waits for no renderer): with a renderer taking 3/4 of the camera
    period (0.3 s of 0.4 s at a quarter of real time), the clock moves on, paced, through the
    render, and the frames keep the instant they were exposed at."""
    # every camera instant a frame, however loaded
    renders, seen, frames = _run_with_a_slow_renderer(ros_context, monkeypatch, 0.3, 0)
    assert all(b - a == 100_000_000 for a, b in zip(frames, frames[1:])), frames
    for stamp, a, b in renders[:4]:
        during = [s for t, s in seen if a < t < b]
        # 0.3 s of wall time: 75 ms of sim time, in 10 ms physics steps
        assert during and max(during) >= stamp + 50_000_000, (stamp, during)


def test_record_cli_and_replay(tmp_path, capsys):
    assert cli_main(['sim', 'record', 'short', '--out', str(tmp_path), '--runs', 'fwd01',
                     '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    bag = Path(summary[0]['bag'])
    info = read_info(bag)
    assert info.metadata['semantic_vtr']['run'] == 'fwd01'
    n_img = info.topics['/camera/image_raw/compressed'].count
    assert n_img == summary[0]['frames'] > 40
    assert info.topics['/odom'].rate_hz > 45
    start = [float(info.metadata['semantic_vtr'][k]) for k in ('start_x', 'start_y',
                                                                 'start_yaw_deg')]
    first_pose = BagReader(bag).read_all(['/ground_truth/pose'])[0][2].pose
    assert first_pose.position.x == np.float64(first_pose.position.x)
    assert math.hypot(first_pose.position.x - start[0], first_pose.position.y - start[1]) < 0.05
    got = replay_bag(bag, {'/camera/image_raw/compressed': 'sensor_msgs/msg/CompressedImage'},
                     topics=['/camera/image_raw/compressed'], rate=20.0, raw=True)
    sent = [m.data for m in BagReader(bag).messages(['/camera/image_raw/compressed'])]
    assert [bytes(m.msg) for m in got] == sent


def test_the_real_time_latency_is_from_the_image_to_the_first_command_after_its_pose():
    """bench repeat --rtf's image -> cmd_vel figure: from the image's publication to the first
    cmd_vel published after the pose of that image was (all on the system clock); a pose with
    no later command or of an unpublished image counts for nothing."""
    from semantic_vtr.bench.graph_repeat import cmd_latencies_ms
    published = {100: 1_000_000_000, 200: 1_100_000_000}
    poses = [(1_040_000_000, 100), (1_160_000_000, 200), (1_170_000_000, 300)]
    cmds = [(1_020_000_000, 0.1, 0.0), (1_050_000_000, 0.1, 0.0), (1_150_000_000, 0.1, 0.0)]
    assert cmd_latencies_ms(published, poses, cmds) == [50.0]
    from semantic_vtr.bench.graph_repeat import stage_latencies_ms
    stages = stage_latencies_ms(published, [(1_030_000_000, 100), (1_150_000_000, 200)], poses,
                                cmds)
    assert stages['image_to_slam_pose']['p50'] == pytest.approx(40.0)  # 30 and 50 ms
    assert stages['slam_pose_to_vtr_pose']['p50'] == pytest.approx(10.0)  # 10 and 10 ms
    assert stages['vtr_pose_to_cmd_vel'] == {'p50': 10.0, 'p99': 10.0, 'n': 1}


@pytest.mark.parametrize('render_periods, skip', [(1.5, 0), (1.5, 1), (2.5, 1)])
def test_a_render_longer_than_the_camera_period_stops_the_clock_unless_frames_are_skipped(
        ros_context, monkeypatch, render_periods, skip):
    """A renderer taking 1.5 or 2.5 camera periods (at a quarter of real time): without skipping
    (``max_skipped_frames`` 0) the clock waits at the next camera instant for it (every instant
    a frame); with 1 the clock goes on through the render past one instant, which is skipped
    (frames on the camera's grid, with gaps, as a camera that drops a frame), and then waits
    at the next: never two skipped in a row."""
    period_ns = 100_000_000
    renders, seen, frames = _run_with_a_slow_renderer(ros_context, monkeypatch,
                                                      0.4 * render_periods, skip)
    gaps = [b - a for a, b in zip(frames, frames[1:])]
    assert all(g % period_ns == 0 for g in gaps), frames
    stands = render_periods > 1 + skip  # the render outlasts the instants it may pass
    for stamp, _, b in renders[1:4]:
        # the clock's last reading heard before the render ended
        before = max(s for t, s in seen if t < b)
        if stands:  # just short of the instant after the skipped ones
            assert stamp + (skip + 0.7) * period_ns <= before < stamp + (skip + 1) * period_ns, \
                (stamp, before)
        else:  # on through the whole render
            assert before >= stamp + (render_periods - 0.3) * period_ns, (stamp, before)
    assert max(gaps) == (1 + skip) * period_ns, gaps
