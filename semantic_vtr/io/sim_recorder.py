"""Record simulated runs into MCAP bags: the teach drive and the repeat-start motions.

Each bag holds ``/camera/image_raw/compressed`` (JPEG), ``/camera/camera_info``, ``/odom``,
``/ground_truth/pose`` (base_link in ``world``), ``/ground_truth/detections`` (JSON, from the
segmentation pass), ``/tf`` (``odom -> base_link`` with each odometry sample), ``/tf_static``
(``base_link -> camera_optical_frame``, the scenario's camera mount) and an MCAP metadata
record ``semantic_vtr`` (scenario, run, start pose, seed).
Runs are deterministic for a scenario and seed.
"""
from __future__ import annotations

from dataclasses import dataclass
import logging
import math
from pathlib import Path
from typing import Any
import zlib

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
import numpy as np

from semantic_vtr import conversions as cv, standard_msgs as sm
from semantic_vtr.core.geometry import quat_from_yaw
from semantic_vtr.errors import ConfigError
from semantic_vtr.io.bag import BagWriter
from semantic_vtr.sim.detections import ground_truth_detections
from semantic_vtr.sim.operator import InitialMotion, WaypointOperator
from semantic_vtr.sim.scenario import Scenario
from semantic_vtr.sim.simulator import OdometrySample, SensorFrame, Simulator
from semantic_vtr.sim.world import SimWorld

__all__ = ['RunSpec', 'plan_runs', 'record_run', 'teach_time_limit_s', 'odometry_msg',
           'odometry_tf', 'true_pose_msg', 'TOPIC_IMAGE', 'TOPIC_CAMERA_INFO',
           'TOPIC_ODOM', 'TOPIC_GT_POSE', 'TOPIC_GT_DETS', 'TOPIC_TF', 'TOPIC_TF_STATIC']

LOG = logging.getLogger(__name__)

TOPIC_IMAGE = '/camera/image_raw/compressed'
TOPIC_CAMERA_INFO = '/camera/camera_info'
TOPIC_ODOM = '/odom'
TOPIC_GT_POSE = '/ground_truth/pose'
TOPIC_GT_DETS = '/ground_truth/detections'
TOPIC_TF = '/tf'
TOPIC_TF_STATIC = '/tf_static'


@dataclass(frozen=True)
class RunSpec:
    """One run to record: the teach drive or a repeat start (``moved``: objects moved)."""

    name: str  # e.g. 'teach', 'fwd03', 'bwd02', 'moved_fwd01'
    kind: str  # 'teach' | 'forward' | 'backward'
    start: tuple[float, float, float]
    moved: bool = False


def plan_runs(scenario: Scenario, names: list[str] | None = None) -> list[RunSpec]:
    """The protocol's runs (teach, every forward/backward start, and the moved-object forward
    starts), or just those named."""
    wp = scenario.teach_waypoints
    runs = [RunSpec('teach', 'teach', (wp[0][0], wp[0][1], scenario.teach_start_yaw_rad))]
    runs += [RunSpec(s.name, 'forward', (s.x, s.y, s.yaw_rad)) for s in scenario.forward_starts]
    runs += [RunSpec(s.name, 'backward', (s.x, s.y, s.yaw_rad))
             for s in scenario.backward_starts]
    if scenario.moved_objects:
        runs += [RunSpec(f'moved_{s.name}', 'forward', (s.x, s.y, s.yaw_rad), True)
                 for s in scenario.forward_starts[:scenario.moved_runs]]
    if names:
        by_name = {r.name: r for r in runs}
        unknown = [n for n in names if n not in by_name]
        if unknown:
            from semantic_vtr.errors import ConfigError
            raise ConfigError(f'unknown run(s) {unknown}; this scenario has {sorted(by_name)}')
        runs = [by_name[n] for n in names]
    return runs


def odometry_msg(sample: OdometrySample) -> Odometry:
    msg = Odometry()
    msg.header = cv.make_header(sample.stamp_ns, 'odom')
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x = sample.x
    msg.pose.pose.position.y = sample.y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = sample.qz, sample.qw
    msg.twist.twist.linear.x = sample.v
    msg.twist.twist.angular.z = sample.w
    cov = [0.0] * 36
    cov[0] = cov[7] = 1e-3
    cov[35] = 2e-3
    cov[14] = cov[21] = cov[28] = 1e6
    msg.pose.covariance = cov
    return msg


def odometry_tf(sample: OdometrySample) -> Any:
    """``odom -> base_link`` of an odometry sample (tf2_msgs/TFMessage), the pose as the
    odometry message carries it."""
    return sm.planar_tf(*sample.pose, sample.stamp_ns, 'odom', 'base_link')


def true_pose_msg(stamp_ns: int, x: float, y: float, yaw: float) -> PoseStamped:
    msg = PoseStamped(header=cv.make_header(stamp_ns, 'world'))
    msg.pose.position.x, msg.pose.position.y = x, y
    q = quat_from_yaw(yaw)
    msg.pose.orientation.z, msg.pose.orientation.w = float(q[2]), float(q[3])
    return msg


def _write_frame(bag: BagWriter, sim: Simulator, frame: SensorFrame, jpeg_quality: int,
                 det_rng: np.random.Generator) -> None:
    t = frame.stamp_ns
    for sample in sim.pop_odometry():
        bag.write(TOPIC_ODOM, sample.stamp_ns, odometry_msg(sample))
        bag.write(TOPIC_TF, sample.stamp_ns, odometry_tf(sample))
    bag.write(TOPIC_IMAGE, t, cv.numpy_to_compressed(frame.image_bgr, 'jpeg', t,
                                                     'camera_optical_frame', jpeg_quality))
    bag.write(TOPIC_CAMERA_INFO, t, cv.camera_to_camera_info(sim.camera, t,
                                                             'camera_optical_frame'))
    bag.write(TOPIC_GT_POSE, t, true_pose_msg(t, *frame.true_pose))
    dets = ground_truth_detections(frame.boxes, t, sim.camera.width, sim.camera.height,
                                   rng=det_rng)
    bag.write(TOPIC_GT_DETS, t, cv.detections_to_msg(dets))


def teach_time_limit_s(operator: WaypointOperator) -> float:
    """How long the scripted teach drive may take: three times the route at the operator's
    speed, and a minute for the turns (at least two minutes)."""
    return max(120.0, 60.0 + 3.0 * operator.route_length_m / operator.speed_mps)


def record_run(scenario: Scenario, run: RunSpec, out: Path, seed: int | None = None,
               world: SimWorld | None = None, max_duration_s: float | None = None
               ) -> dict[str, object]:
    """Simulate one run and write it to ``out`` (an ``.mcap`` path). Returns a summary.
    ConfigError (and no bag) when the scripted teach drive does not reach the route's end
    within ``max_duration_s`` (default :func:`teach_time_limit_s`)."""
    seed = scenario.seed if seed is None else seed
    changed = run.kind != 'teach' and scenario.changes.any
    sc = scenario.for_repeat() if changed else scenario  # a repeat run: its changes
    sc = sc.with_moved_objects() if run.moved else sc
    own_world = world is None or changed  # (the given world renders the teach run's room)
    # a given world is reused (the renderer), the objects put where this run wants them
    sim = Simulator(sc, start=run.start, seed=seed + zlib.crc32(run.name.encode()) % 1000,
                    world=None if own_world else world)
    det_rng = np.random.default_rng(seed)
    frames = 0
    with BagWriter(out) as bag:
        bag.add_metadata('semantic_vtr', {
            'scenario': scenario.name, 'run': run.name, 'kind': run.kind,
            'moved_objects': str(run.moved).lower(), 'seed': str(seed),
            'start_x': f'{run.start[0]:.4f}', 'start_y': f'{run.start[1]:.4f}',
            'start_yaw_deg': f'{math.degrees(run.start[2]):.3f}'})
        t0_ns = int(round(sim.time_s * 1e9))  # the static transform as the run starts
        bag.write(TOPIC_TF_STATIC, t0_ns, sm.camera_tf_static(sc.camera.mount, t0_ns))
        if run.kind == 'teach':
            op = WaypointOperator(np.array(scenario.teach_waypoints), scenario.teach_speed_mps)
            limit_s = max_duration_s or teach_time_limit_s(op)
            settle = 0
            while sim.time_s < limit_s:
                s = sim.state
                v, w = op.command(s.x, s.y, s.yaw)
                sim.command(v, w)
                frame = sim.advance_to_next_frame()
                _write_frame(bag, sim, frame, scenario.camera.jpeg_quality, det_rng)
                frames += 1
                if op.done:
                    settle += 1
                    if settle >= int(scenario.camera.rate_hz):  # one second at rest
                        break
            if not op.done:  # the bag is removed: a teach run that is not the route
                raise ConfigError(
                    f'{scenario.name}: the scripted teach drive did not reach the end of its '
                    f'route in {limit_s:.0f} s of simulated time ({sim.distance_m:.1f} m driven '
                    f'of {op.route_length_m:.1f} m, stuck near ({sim.state.x:.2f}, '
                    f'{sim.state.y:.2f})): a corner it cannot take or something in the way')
        else:
            motion = InitialMotion()
            t0 = sim.time_s
            while sim.time_s - t0 <= motion.duration_s + 0.5:
                sim.command(*motion.command(sim.time_s - t0))
                frame = sim.advance_to_next_frame()
                _write_frame(bag, sim, frame, scenario.camera.jpeg_quality, det_rng)
                frames += 1
    s = sim.state
    summary = {'run': run.name, 'kind': run.kind, 'bag': str(out), 'frames': frames,
               'duration_s': round(sim.time_s - 1.0, 3), 'distance_m': round(sim.distance_m, 3),
               'start': [round(v, 4) for v in run.start], 'end': [round(s.x, 4), round(s.y, 4),
                                                                  round(s.yaw, 4)],
               'size_bytes': out.stat().st_size}
    if own_world:
        sim.close()
    LOG.info('recorded %s: %d frames, %.1f m, %.1f MB', run.name, frames, sim.distance_m,
             out.stat().st_size / 1e6)
    return summary
