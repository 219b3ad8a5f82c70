"""The closed-loop simulator without DDS: world + Kobuki base + odometry + sensor timing.

:class:`Simulator` advances physics at ``robot.physics_hz`` and produces a :class:`SensorFrame`
whenever a camera frame is due (``camera.rate_hz``), and odometry samples at
``robot.odom_rate_hz``. The base cannot drive into the walls, the props or the objects'
footprints (:mod:`semantic_vtr.sim.contacts`): a step that would take it deeper into one keeps
its place (it may still turn), its wheels stall (odometry sees no motion) and the bumper on
that side is pressed. The ``turtlebot_sim`` node, the bag recorder and the closed-loop repeat
benchmark all drive this same class.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.geometry import quat_from_yaw, yaw_from_quat
from semantic_vtr.core.params import param
from semantic_vtr.sim.contacts import Footprints
from semantic_vtr.sim.robot import BaseState, KobukiBase, WheelOdometry
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.world import GroundTruthBox, SimWorld

__all__ = ['SimNodeConfig', 'SensorFrame', 'OdometrySample', 'Simulator']


@dataclass(frozen=True)
class SimNodeConfig:
    """``turtlebot_sim``'s parameters."""

    scenario: str = field(default='lab', metadata=param(
        'Scenario name (config/scenario_<name>.yaml) or YAML path.'))
    start: str = field(default='teach', metadata=param(
        "Start pose: a run name of the scenario ('teach', 'fwd01', 'bwd03', 'moved_fwd01') or "
        "'x,y,yaw_deg' in the world [m, m, deg]."))
    real_time_factor: float = field(default=1.0, metadata=param(
        'Target sim speed relative to the wall clock (0: as fast as possible).', '',
        (0.0, 100.0), live=True))
    compressed: bool = field(default=False, metadata=param(
        'Publish camera/image_raw/compressed (JPEG) instead of raw.'))
    ground_truth_detections: bool = field(default=True, metadata=param(
        'Run the segmentation pass and publish ground-truth boxes.'))
    seed: int = field(default=0, metadata=param('Odometry and image-noise seed.', '',
                                                (0, 2**31 - 1)))
    camera_frame_id: str = field(default='camera_optical_frame', metadata=param(
        'frame_id of the images and camera_info.'))
    publish_tf: bool = field(default=True, metadata=param(
        'Publish odom -> base_link on /tf with each odometry sample and base_link -> '
        "camera_frame_id on /tf_static (the scenario's camera mount), as a Kobuki driver and "
        'robot_state_publisher do.'))
    drive_teach_route: bool = field(default=False, metadata=param(
        "A scripted operator drives the scenario's teach route (cmd_vel ignored)."))
    lockstep: bool = field(default=False, metadata=param(
        'No timing thread: whoever runs the graph steps the simulation (bringup.lockstep), '
        'one frame when the graph has answered the last.'))
    max_skipped_frames: int = field(default=1, metadata=param(
        'Free running at a real-time factor (> 0): while a frame renders for longer than the '
        'camera period, the physics and the clock go on past up to this many camera instants '
        'in a row, which are skipped (a camera that drops a frame), and the simulation keeps '
        'its pace; past them they wait at the next instant for the renderer (the clock '
        'stands, the simulation falls behind), so that the camera never delivers fewer than '
        '1 / (1 + this) of its frames. 0: never skip.', 'frames', (0, 100)))


@dataclass(frozen=True)
class OdometrySample:
    """The wheel odometry at one instant, its heading also as the quaternion (z, w) that a
    driver reports (nav_msgs/Odometry): :attr:`pose` is what a consumer of that message gets."""

    stamp_ns: int
    x: float
    y: float
    yaw: float
    v: float
    w: float
    qz: float = 0.0
    qw: float = 1.0

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, heading) as a consumer of the odometry message reads it."""
        return self.x, self.y, yaw_from_quat((0.0, 0.0, self.qz, self.qw))


@dataclass
class SensorFrame:
    """What the robot's sensors give at one camera instant."""

    stamp_ns: int
    image_bgr: NDArray[np.uint8]
    true_pose: tuple[float, float, float]  # base_link in world: x, y, yaw
    odometry: OdometrySample
    boxes: list[GroundTruthBox] = field(default_factory=list)
    bumper: int = 0  # bits pressed since the last frame (contacts.BUMPER_*)


@dataclass(frozen=True)
class Exposure:
    """A camera instant: when, where the base was, its odometry then, the bumper bits pressed
    since the last frame (:meth:`Simulator.expose`; the image comes from
    :meth:`Simulator.develop`)."""

    stamp_ns: int
    true_pose: tuple[float, float, float]
    odometry: OdometrySample
    bumper: int


class Simulator:
    """Steps the robot and renders the camera; deterministic for a seed.

    Args:
        scenario: the world.
        start: initial base pose (x, y, yaw) in the world.
        seed: odometry and image-noise seed.
        ground_truth: run the segmentation pass for ground-truth boxes on each frame.
        world: reuse an existing :class:`SimWorld` of this room (its objects are moved into
            the scenario's places).
    """

    def __init__(self, scenario: Scenario, start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 seed: int = 0, ground_truth: bool = True, world: SimWorld | None = None,
                 cache_dir: Path | None = None, start_time_ns: int = 1_000_000_000) -> None:
        self.scenario = scenario
        self.world = world or SimWorld(scenario, cache_dir=cache_dir, segmentation=ground_truth)
        if world is not None:
            for i, o in enumerate(scenario.objects):
                world.move_object(i, o.x, o.y, o.yaw_rad)
        self.ground_truth = ground_truth
        self.base = KobukiBase(scenario.robot, *start)
        self.odom = WheelOdometry(scenario.robot, seed=seed)
        self.rng = np.random.default_rng(seed + 1)
        self.dt_ns = int(round(1e9 / scenario.robot.physics_hz))
        self.camera_period_ns = int(round(1e9 / scenario.camera.rate_hz))
        self.odom_period_ns = int(round(1e9 / scenario.robot.odom_rate_hz))
        self.start_time_ns = start_time_ns
        self.time_ns = start_time_ns
        self._next_camera_ns = start_time_ns
        self.skipped_frames = 0  # camera instants passed while a render was late
        # the odometry reports from the start: its origin at the start time, then each period
        self._next_odom_ns = start_time_ns + self.odom_period_ns
        self.odom_samples: list[OdometrySample] = [self._odometry_sample()]
        self.distance_m = 0.0
        r = scenario.robot
        # people walk through the robot's view but not into its bumper (they step aside)
        walking = {i for i, _ in scenario.walkers}
        still = replace(scenario, objects=tuple(o for i, o in enumerate(scenario.objects)
                                                if i not in walking))
        self.footprints = Footprints.of_scenario(
            still, self.world.model_footprints(r.height_m), r.height_m) if r.contacts \
            else None
        self._reset_contacts()

    def _reset_contacts(self) -> None:
        s = self.base.state
        self.clearance_m = math.inf if self.footprints is None else \
            self.footprints.clearance(s.x, s.y)
        # where the base was each time it came into contact with something
        self.contact_xy: list[tuple[float, float]] = []
        self.min_clearance_m = self.clearance_m
        self._touching = False
        self._bumper = 0

    @property
    def camera(self) -> PinholeCamera:
        return self.world.camera

    @property
    def state(self) -> BaseState:
        return self.base.state

    @property
    def time_s(self) -> float:
        return self.time_ns / 1e9

    def command(self, v: float, w: float) -> None:
        """Send a ``cmd_vel`` (clamped to the Kobuki limits; times out after 0.6 s)."""
        self.base.command(v, w, self.time_s)

    def _odometry_sample(self) -> OdometrySample:
        o = self.odom
        q = quat_from_yaw(o.yaw)
        return OdometrySample(self.time_ns, o.x, o.y, o.yaw, o.v, o.w, float(q[2]), float(q[3]))

    def step(self) -> None:
        """One physics step."""
        dt = self.dt_ns / 1e9
        x0, y0 = self.base.state.x, self.base.state.y
        s = self.base.step(dt, self.time_s)
        if self.footprints is not None:
            self._contact(x0, y0, s)
        self.odom.update(s.v, s.w, dt)
        self.distance_m += math.hypot(s.x - x0, s.y - y0)
        self.time_ns += self.dt_ns

    def _contact(self, x0: float, y0: float, s: BaseState) -> None:
        """Keep the base out of what it touches and press the bumper."""
        assert self.footprints is not None
        radius = self.scenario.robot.radius_m
        d = self.footprints.clearance(s.x, s.y)
        touching = d < radius
        if touching:  # the bumper on that side (none behind) is pressed
            self._bumper |= self.footprints.bumper(s.x, s.y, s.yaw, radius)
            if not self._touching:
                self.contact_xy.append((s.x, s.y))
            if d < self.clearance_m:  # deeper into it: the obstacle holds the base
                s.x, s.y, s.v = x0, y0, 0.0
                d = self.clearance_m
        # one contact lasts until the base is 5 mm clear (it creeps on while pushing)
        self._touching = touching or (self._touching and d < radius + 0.005)
        self.clearance_m = d
        self.min_clearance_m = min(self.min_clearance_m, d)

    @property
    def contact_events(self) -> int:
        """Times the base came into contact with something."""
        return len(self.contact_xy)

    def contacts_beyond(self, xy: tuple[float, float], distance_m: float) -> int:
        """The contacts that began farther than ``distance_m`` from ``xy`` (a run's start)."""
        return sum(1 for x, y in self.contact_xy
                   if math.hypot(x - xy[0], y - xy[1]) > distance_m)

    @property
    def next_frame_ns(self) -> int:
        """When the next camera frame is due."""
        return self._next_camera_ns

    def advance_until(self, time_ns: int, past_frames: bool = False) -> None:
        """Step the physics until ``time_ns`` (at most the next camera instant), collecting
        odometry on the way; ``past_frames``: beyond camera instants, each passed one skipped
        (counted in :attr:`skipped_frames`; the next frame is due at the next instant)."""
        end = time_ns if past_frames else min(time_ns, self._next_camera_ns)
        while self.time_ns < end:
            self.step()
            if self.time_ns >= self._next_odom_ns:
                self.odom_samples.append(self._odometry_sample())
                self._next_odom_ns += self.odom_period_ns
            while self._next_camera_ns < self.time_ns:
                self._next_camera_ns += self.camera_period_ns
                self.skipped_frames += 1

    def advance_to_next_frame(self) -> SensorFrame:
        """Step until the next camera instant, collecting odometry on the way, and render."""
        self.advance_until(self._next_camera_ns)
        return self.capture_frame()

    def capture_frame(self) -> SensorFrame:
        """The camera frame of now (the physics stepped to the camera instant with
        :meth:`advance_until`): rendered; the next one is due a camera period later."""
        return self.develop(self.expose())

    def expose(self) -> Exposure:
        """The camera's instant (now): the scene posed for it (the robot, the people where
        they have walked to) and what its frame carries besides the image; the next frame is
        due a camera period later. The physics may go on before :meth:`develop` renders it
        (it moves the base, not the rendered scene)."""
        self._next_camera_ns += self.camera_period_ns
        s = self.base.state
        t_s = (self.time_ns - self.start_time_ns) * 1e-9
        for index, walk in self.scenario.walkers:
            self.world.move_object(index, *walk.pose_at(t_s))
        self.world.set_robot_pose(s.x, s.y, s.yaw)
        bumper, self._bumper = self._bumper, 0
        return Exposure(self.time_ns, (s.x, s.y, s.yaw), self._odometry_sample(), bumper)

    def develop(self, exposure: Exposure) -> SensorFrame:
        """The frame of ``exposure``: the scene as it posed it rendered (the slow part; it
        reads only the rendered world and the image noise's generator)."""
        image = self.world.render_rgb(self.rng)
        boxes = self.world.ground_truth_boxes() if self.ground_truth else []
        return SensorFrame(exposure.stamp_ns, image, exposure.true_pose, exposure.odometry,
                           boxes, exposure.bumper)

    def pop_odometry(self) -> list[OdometrySample]:
        out, self.odom_samples = self.odom_samples, []
        return out

    def reset(self, start: tuple[float, float, float], seed: int | None = None) -> None:
        """Put the robot at ``start`` (odometry restarts at its origin)."""
        self.base = KobukiBase(self.scenario.robot, *start)
        self.odom = WheelOdometry(self.scenario.robot,
                                  seed=self.odom.rng.integers(1 << 31) if seed is None else seed)
        self.odom_samples = [self._odometry_sample()]
        self.distance_m = 0.0
        self._reset_contacts()

    def close(self) -> None:
        self.world.close()
