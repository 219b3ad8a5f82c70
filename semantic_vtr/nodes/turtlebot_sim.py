"""``turtlebot_sim``: the simulated TurtleBot2 in its rendered room, on DDS.

Subscribes ``cmd_vel`` (geometry_msgs/Twist). Publishes ``camera/image_raw`` (bgr8 Image) or
``camera/image_raw/compressed`` (JPEG), ``camera/camera_info``, ``odom`` (nav_msgs/Odometry),
``bumper`` (std_msgs/UInt8 at each frame: the bits pressed since the last one, 1 right, 2
centre, 4 left, as a Kobuki's ``sensors/core``; the base cannot drive into walls, props or
objects), ``ground_truth/pose`` (PoseStamped of base_link in ``world``),
``ground_truth/detections`` (detection JSON from the segmentation pass) and ``/clock`` (sim
time: run the graph with ``use_sim_time:=true``). ``real_time_factor`` paces the simulation; a
machine that renders slower than that runs slower than real time instead of dropping frames.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import String, UInt8

from semantic_vtr import conversions as cv
from semantic_vtr.errors import ConfigError, SemanticVtrError
from semantic_vtr.io.sim_recorder import odometry_msg, plan_runs, true_pose_msg
from semantic_vtr.nodes.common import declare, reliable_qos, run_node, sensor_qos
from semantic_vtr.sim.detections import ground_truth_detections
from semantic_vtr.sim.operator import WaypointOperator
from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
from semantic_vtr.sim.simulator import Simulator

__all__ = ['TurtlebotSim', 'main']


class TurtlebotSim(Node):
    """Runs :class:`~semantic_vtr.sim.simulator.Simulator` and publishes its sensors."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('turtlebot_sim', **kwargs)
        scenario = declare(self, 'scenario', 'lab',
                           'Scenario name (config/scenario_<name>.yaml) or YAML path.')
        start = declare(self, 'start', 'teach',
                        "Start pose: a run name of the scenario ('teach', 'fwd01', 'bwd03', "
                        "'moved_fwd01') or 'x,y,yaw_deg' in the world [m, m, deg].")
        self.rtf = declare(self, 'real_time_factor', 1.0,
                           'Target sim speed relative to the wall clock (0: as fast as possible).',
                           float_range=(0.0, 100.0))
        self.compressed = declare(self, 'compressed', False,
                                  'Publish camera/image_raw/compressed (JPEG) instead of raw.')
        self.publish_gt = declare(self, 'ground_truth_detections', True,
                                  'Run the segmentation pass and publish ground-truth boxes.')
        seed = declare(self, 'seed', 0, 'Odometry and image-noise seed.', int_range=(0, 2**31 - 1))
        self.camera_frame = declare(self, 'camera_frame_id', 'camera_optical_frame',
                                    'frame_id of the images and camera_info.')
        self.drive_teach = declare(self, 'drive_teach_route', False,
                                   "A scripted operator drives the scenario's teach route "
                                   '(cmd_vel ignored); route_done is set at its end.')
        sc = load_scenario(resolve_scenario(scenario))
        pose, moved = self._start_pose(sc, start)
        if moved:
            sc = sc.with_moved_objects()
        self.scenario, self._start, self._seed = sc, pose, seed
        # the OpenGL context of the renderer belongs to the thread that creates it: the
        # simulation thread builds the Simulator and is the only one that renders
        self.sim: Simulator | None = None
        self.ready = threading.Event()
        self.route_done = threading.Event()
        self._operator = WaypointOperator(np.array(sc.teach_waypoints), sc.teach_speed_mps) \
            if self.drive_teach else None
        self._pending_cmd: tuple[float, float] | None = None
        self._lock = threading.Lock()
        img_qos = sensor_qos()
        if self.compressed:
            self.pub_image = self.create_publisher(CompressedImage, 'camera/image_raw/compressed',
                                                   img_qos)
        else:
            self.pub_image = self.create_publisher(Image, 'camera/image_raw', img_qos)
        self.pub_info = self.create_publisher(CameraInfo, 'camera/camera_info', img_qos)
        self.pub_odom = self.create_publisher(Odometry, 'odom', reliable_qos(50))
        self.pub_gt = self.create_publisher(PoseStamped, 'ground_truth/pose', reliable_qos(10))
        self.pub_dets = self.create_publisher(String, 'ground_truth/detections', reliable_qos(10))
        self.pub_bumper = self.create_publisher(UInt8, 'bumper', reliable_qos(10))
        self.pub_clock = self.create_publisher(Clock, '/clock', 10)
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, reliable_qos(10))
        self.frames = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='turtlebot_sim', daemon=True)
        self._thread.start()
        self.get_logger().info(f'simulating {sc.name} from ({pose[0]:.2f}, {pose[1]:.2f}, '
                               f'{math.degrees(pose[2]):.0f} deg)')

    @staticmethod
    def _start_pose(sc: Any, start: str) -> tuple[tuple[float, float, float], bool]:
        if ',' in start:
            try:
                x, y, yaw = (float(v) for v in start.split(','))
            except ValueError as err:
                raise ConfigError(f"start must be a run name or 'x,y,yaw_deg', got {start!r}") \
                    from err
            return (x, y, math.radians(yaw)), False
        run = plan_runs(sc, [start])[0]
        return run.start, run.moved

    def _on_cmd_vel(self, msg: Twist) -> None:
        if self._operator is not None:
            return  # the scripted operator drives
        with self._lock:
            if self.sim is None:
                self._pending_cmd = (float(msg.linear.x), float(msg.angular.z))
            else:
                self.sim.command(float(msg.linear.x), float(msg.angular.z))

    def _loop(self) -> None:
        try:
            sim = Simulator(self.scenario, start=self._start, seed=self._seed,
                            ground_truth=self.publish_gt)
        except Exception as err:  # a broken scenario or missing assets: say why, publish nothing
            self.get_logger().error(f'cannot start the simulation: {type(err).__name__}: {err}')
            return
        with self._lock:
            self.sim = sim
            if self._pending_cmd is not None:
                sim.command(*self._pending_cmd)
        self.ready.set()
        try:
            self._run(sim)
        finally:
            sim.close()

    def _run(self, sim: Simulator) -> None:
        wall0 = time.monotonic()
        sim0 = sim.time_s
        try:
            while not self._stop.is_set():
                with self._lock:
                    if self._operator is not None:
                        st = sim.state
                        sim.command(*self._operator.command(st.x, st.y, st.yaw))
                        if self._operator.done and not self.route_done.is_set():
                            self.get_logger().info('teach route driven to its end')
                            self.route_done.set()
                    frame = sim.advance_to_next_frame()
                    odom = sim.pop_odometry()
                for sample in odom:
                    self.pub_clock.publish(Clock(clock=cv.ns_to_stamp(sample.stamp_ns)))
                    self.pub_odom.publish(odometry_msg(sample))
                t = frame.stamp_ns
                self.pub_clock.publish(Clock(clock=cv.ns_to_stamp(t)))
                if self.compressed:
                    self.pub_image.publish(cv.numpy_to_compressed(
                        frame.image_bgr, 'jpeg', t, self.camera_frame,
                        sim.scenario.camera.jpeg_quality))
                else:
                    self.pub_image.publish(cv.numpy_to_image(frame.image_bgr, 'bgr8', t,
                                                             self.camera_frame))
                self.pub_info.publish(cv.camera_to_camera_info(sim.camera, t,
                                                               self.camera_frame))
                self.pub_gt.publish(true_pose_msg(t, *frame.true_pose))
                self.pub_bumper.publish(UInt8(data=frame.bumper))
                if self.publish_gt:
                    dets = ground_truth_detections(frame.boxes, t, sim.camera.width,
                                                   sim.camera.height, self.camera_frame)
                    self.pub_dets.publish(cv.detections_to_msg(dets))
                self.frames += 1
                if self.rtf > 0:
                    ahead = (sim.time_s - sim0) / self.rtf - (time.monotonic() - wall0)
                    if ahead > 0:
                        self._stop.wait(ahead)
        except SemanticVtrError as err:
            self.get_logger().error(f'simulation stopped: {err}')
        except Exception as err:  # the context went away under the thread at shutdown
            if not self._stop.is_set():
                self.get_logger().error(f'simulation failed: {type(err).__name__}: {err}')

    def destroy_node(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(TurtlebotSim, args)


if __name__ == '__main__':
    main()
