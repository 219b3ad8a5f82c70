"""``turtlebot_sim``: the simulated TurtleBot2 in its rendered room, on DDS.

Subscribes ``cmd_vel`` (geometry_msgs/Twist). Publishes ``camera/image_raw`` (bgr8 Image) or
``camera/image_raw/compressed`` (JPEG), ``camera/camera_info``, ``odom`` (nav_msgs/Odometry, at
the scenario's ``odom_rate_hz``), ``bumper`` (std_msgs/UInt8 at each frame: the bits pressed
since the last one, 1 right, 2 centre, 4 left, as a Kobuki's ``sensors/core``; the base cannot
drive into walls, props or objects), ``ground_truth/pose`` (PoseStamped of base_link in
``world``), ``ground_truth/detections`` (detection JSON from the segmentation pass) and
``/clock`` (sim time: run the graph with ``use_sim_time:=true``; at each physics step, and at a
frame's instant before its image is rendered). ``real_time_factor`` paces the simulation: the
physics, the odometry and the clock go on on a thread of their own while a frame renders, as
time goes on while a camera exposes and sends an image (a node on sim time waits for no
renderer); a render that outlasts the camera period skips the instants it passes, up to
``max_skipped_frames`` in a row, beyond which the simulation runs slower than real time.
"""
from __future__ import annotations

from collections.abc import Callable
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
from tf2_msgs.msg import TFMessage

from semantic_vtr import conversions as cv, standard_msgs as sm
from semantic_vtr.errors import ConfigError, SemanticVtrError
from semantic_vtr.io.sim_recorder import odometry_msg, odometry_tf, plan_runs, true_pose_msg
from semantic_vtr.nodes.common import (declare_config, GuardedCallbacks, latched_qos,
                                       reliable_qos, run_node, sensor_qos)
from semantic_vtr.sim.detections import ground_truth_detections
from semantic_vtr.sim.operator import WaypointOperator
from semantic_vtr.sim.scenario import load_scenario, resolve_scenario
from semantic_vtr.sim.simulator import SensorFrame, SimNodeConfig, Simulator
from semantic_vtr.sim.world import SimWorld

__all__ = ['TurtlebotSim', 'main']


class TurtlebotSim(GuardedCallbacks, Node):
    """Runs :class:`~semantic_vtr.sim.simulator.Simulator` and publishes its sensors."""

    def __init__(self, world: SimWorld | None = None, start_thread: bool = True,
                 **kwargs: Any) -> None:
        """``world``: render in this (already compiled) world, its objects moved into the
        scenario's places (a benchmark's many runs in one world, in lockstep: the world is
        bound to the thread that made it). ``start_thread``: False to call
        :meth:`start_thread` later (once the graph's subscribers are there)."""
        super().__init__('turtlebot_sim', **kwargs)
        c: SimNodeConfig = declare_config(self, SimNodeConfig, self._on_config)
        self.config = c
        self.rtf, self.compressed, self.publish_gt = c.real_time_factor, c.compressed, \
            c.ground_truth_detections
        self.camera_frame, self.drive_teach, start, seed = c.camera_frame_id, \
            c.drive_teach_route, c.start, c.seed
        sc = load_scenario(resolve_scenario(c.scenario))
        pose, moved = self._start_pose(sc, start)
        if start != 'teach':  # a repeat run: the scenario's changes since the teach run
            sc = sc.for_repeat()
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
        if c.publish_tf:
            self.pub_tf = self.create_publisher(TFMessage, '/tf', reliable_qos(100))
            self.pub_tf_static = self.create_publisher(TFMessage, '/tf_static', latched_qos())
            self.pub_tf_static.publish(sm.camera_tf_static(sc.camera.mount, 0,
                                                           camera_frame=self.camera_frame))
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, reliable_qos(10))
        self.frames = 0
        # what a benchmark scores and times: the true base pose and the wall time
        # (the system clock, as DDS stamps what it sends) at which each frame was published,
        # by stamp
        self.trajectory: list[tuple[float, float, float]] = []
        self.published_ns: dict[int, int] = {}
        self._world = world
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='turtlebot_sim', daemon=True)
        if not c.lockstep and start_thread:
            self._thread.start()
        self.get_logger().info(f'simulating {sc.name} from ({pose[0]:.2f}, {pose[1]:.2f}, '
                               f'{math.degrees(pose[2]):.0f} deg)' +
                               (', in lockstep' if c.lockstep else ''))

    def _on_config(self, config: SimNodeConfig) -> None:
        self.config, self.rtf = config, config.real_time_factor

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

    @property
    def teach_operator(self) -> WaypointOperator | None:
        """The scripted teach operator (None: cmd_vel drives)."""
        return self._operator

    def _on_cmd_vel(self, msg: Twist) -> None:
        if self._operator is not None:
            return  # the scripted operator drives
        v, w = float(msg.linear.x), float(msg.angular.z)
        if not (math.isfinite(v) and math.isfinite(w)):  # the base stops, as a Kobuki's would
            self.get_logger().warning(f'non-finite cmd_vel ({v}, {w}): stopping',
                                      throttle_duration_sec=2.0)
            v, w = 0.0, 0.0
        with self._lock:
            if self.sim is None:
                self._pending_cmd = (v, w)
            else:
                self.sim.command(v, w)

    def start_thread(self) -> None:
        """Start the timing thread (it builds the simulator and runs it)."""
        if self.config.lockstep:
            raise ConfigError('in lockstep the simulation is stepped, not run by a thread')
        if not self._thread.is_alive():
            self._thread.start()

    def start_simulation(self) -> Simulator:
        """Build the simulator in the calling thread (which then owns the renderer)."""
        sim = Simulator(self.scenario, start=self._start, seed=self._seed,
                        ground_truth=self.publish_gt, world=self._world)
        with self._lock:
            self.sim = sim
            if self._pending_cmd is not None:
                sim.command(*self._pending_cmd)
        self.ready.set()
        return sim

    def _loop(self) -> None:
        try:
            sim = self.start_simulation()
        except Exception as err:  # a broken scenario or missing assets: say why, publish nothing
            self.get_logger().error(f'cannot start the simulation: {type(err).__name__}: {err}')
            return
        try:
            self._run(sim)
        finally:
            if self._world is None:
                sim.close()

    # ------------------------------------------------------------------ publishing
    def publish_odometry(self) -> None:
        """The odometry samples since the last call."""
        assert self.sim is not None
        with self._lock:
            odom = self.sim.pop_odometry()
        for sample in odom:
            self.pub_odom.publish(odometry_msg(sample))
            if self.config.publish_tf:
                self.pub_tf.publish(odometry_tf(sample))

    def publish_clock(self, stamp_ns: int) -> None:
        self.pub_clock.publish(Clock(clock=cv.ns_to_stamp(stamp_ns)))

    def publish_frame(self, frame: SensorFrame) -> None:
        """One camera frame: the image, camera_info, bumper and the ground truth."""
        assert self.sim is not None
        t = frame.stamp_ns
        self.published_ns[t] = time.time_ns()  # the system clock, as DDS's source timestamps
        if self.compressed:
            self.pub_image.publish(cv.numpy_to_compressed(
                frame.image_bgr, 'jpeg', t, self.camera_frame,
                self.sim.scenario.camera.jpeg_quality))
        else:
            self.pub_image.publish(cv.numpy_to_image(frame.image_bgr, 'bgr8', t,
                                                     self.camera_frame))
        self.pub_info.publish(cv.camera_to_camera_info(self.sim.camera, t, self.camera_frame))
        self.pub_bumper.publish(UInt8(data=frame.bumper))
        self.pub_gt.publish(true_pose_msg(t, *frame.true_pose))
        if self.publish_gt:
            dets = ground_truth_detections(frame.boxes, t, self.sim.camera.width,
                                           self.sim.camera.height, self.camera_frame)
            self.pub_dets.publish(cv.detections_to_msg(dets))
        self.frames += 1
        self.trajectory.append(frame.true_pose)

    def drive(self) -> None:
        """The scripted operator's command for now, when it drives (teach)."""
        if self._operator is not None and self.sim is not None:
            st = self.sim.state
            self.sim.command(*self._operator.command(st.x, st.y, st.yaw))
            if self._operator.done and not self.route_done.is_set():
                self.get_logger().info('teach route driven to its end')
                self.route_done.set()

    def _run(self, sim: Simulator) -> None:
        wall0 = time.monotonic()
        sim0 = sim.time_s

        def pace() -> None:
            if self.rtf > 0:
                ahead = (sim.time_s - sim0) / self.rtf - (time.monotonic() - wall0)
                if ahead > 0:
                    self._stop.wait(ahead)
        try:
            while not self._stop.is_set():
                # the clock and the odometry reach the camera instant, then the image is
                # rendered while the physics, the odometry and the clock go on (a camera's
                # image comes out after its instant, and a node on sim time waits for no
                # renderer: rendering releases the GIL)
                with self._lock:
                    self.drive()
                    sim.advance_until(sim.next_frame_ns)
                self.publish_odometry()
                self.publish_clock(sim.time_ns)
                with self._lock:
                    exposure = sim.expose()
                failed: list[BaseException] = []
                rendered = threading.Event()
                between = threading.Thread(target=self._between_frames,
                                           args=(sim, pace, failed, rendered),
                                           name='turtlebot_sim_physics', daemon=True)
                between.start()
                try:
                    frame = sim.develop(exposure)
                    rendered.set()
                    self.publish_frame(frame)
                finally:
                    rendered.set()
                    between.join()
                if failed:
                    raise failed[0]
        except SemanticVtrError as err:
            self.get_logger().error(f'simulation stopped: {err}')
        except Exception as err:  # the context went away under the thread at shutdown
            if not self._stop.is_set():
                self.get_logger().error(f'simulation failed: {type(err).__name__}: {err}')

    def _between_frames(self, sim: Simulator, pace: Callable[[], None],
                        failed: list[BaseException], rendered: threading.Event) -> None:
        """Between two frames the physics step by step, the clock with each step (a timer on
        sim time fires within a step of its time) and the odometry at its own rate, as a
        base's driver has it, paced to the real-time factor; until the frame is ``rendered``,
        on past up to ``max_skipped_frames`` camera instants (skipped); what raised, into
        ``failed``."""
        # as fast as possible (rtf 0) every instant is rendered
        limit = self.config.max_skipped_frames if self.rtf > 0 else 0
        first = sim.skipped_frames
        try:
            while not self._stop.is_set():
                skip = not rendered.is_set() and sim.skipped_frames - first < limit
                if not (skip or sim.time_ns + sim.dt_ns < sim.next_frame_ns):
                    break
                with self._lock:
                    sim.advance_until(sim.time_ns + sim.dt_ns, past_frames=skip)
                self.publish_clock(sim.time_ns)
                self.publish_odometry()
                pace()
        except Exception as err:  # the simulation thread raises it
            failed.append(err)

    def destroy_node(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    run_node(TurtlebotSim, args)


if __name__ == '__main__':
    main()
