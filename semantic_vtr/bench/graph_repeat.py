"""Closed-loop repeats through the real DDS graph: the bringup's nodes over topics, with the
simulated TurtleBot2, scored on the simulator's ground truth like the in-process runs.

``lockstep``: the simulator steps a frame when the graph has consumed the last and the follower
has answered it (:mod:`semantic_vtr.bringup.lockstep`): the result does not depend on the
machine, and run for run it is the in-process pipeline's.

``realtime``: as on a robot. The graph runs in a process of its own (the bringup, each node on
its executor thread), the simulator free-running at a real-time factor in this one, over DDS;
per node what it received, processed and dropped, the latency from an image's stamp to the
``cmd_vel`` it caused, each node's CPU share and the graph's peak RSS (without the renderer).
"""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from semantic_vtr.bringup.graph import GraphSpec
from semantic_vtr.bringup.processes import use_large_data_profile
from semantic_vtr.bringup.lockstep import LockstepGraph
from semantic_vtr.bringup.replay import isolated_context
from semantic_vtr.core.engine import REPEAT_SYSTEMS
from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.io.sim_recorder import RunSpec
from semantic_vtr.pipeline.repeat import NEAR_START_M, RepeatResult

__all__ = ['GRAPH_SYSTEMS', 'graph_spec', 'lockstep_repeat', 'realtime_repeat']

GRAPH_SYSTEMS = tuple(REPEAT_SYSTEMS)  # the systems the node graph runs


def graph_spec(teach_path: str, spec: RunSpec, system: str, scenario: str,
               lockstep: bool, real_time_factor: float = 1.0,
               own_process: tuple[str, ...] | None = None) -> GraphSpec:
    """The bringup's repeat graph for one protocol run of ``system`` (``own_process``: these
    nodes each in a process of its own)."""
    if system not in REPEAT_SYSTEMS:
        raise ValueError(f'the node graph runs {GRAPH_SYSTEMS}, not {system!r}')
    method, controller = REPEAT_SYSTEMS[system]
    return GraphSpec('repeat', teach_path, spec.kind, sim_start=spec.name, scenario=scenario,
                     real_time_factor=real_time_factor, controller=controller,
                     reloc_method=method, lockstep=lockstep, own_process=own_process)


def _result(spec: RunSpec, goal: tuple[float, float, float], state: str, reason: str,
            sim: Any, t0_s: float, reloc_t: float | None, objects: int, relocalisation: str,
            traj: list[tuple[float, float, float]], frame_ms: list[float]) -> RepeatResult:
    s = sim.state
    closest = {} if sim.footprints is None else \
        sim.footprints.closest(np.array([p[:2] for p in traj]).reshape(-1, 2))
    return RepeatResult(spec.start, spec.kind, state, reason, (s.x, s.y, s.yaw), goal,
                        math.hypot(s.x - goal[0], s.y - goal[1]),
                        abs(math.degrees(float(wrap_angle(s.yaw - goal[2])))),
                        sim.time_s - t0_s, reloc_t, objects, relocalisation, traj, [],
                        frame_ms, sim.contact_events, closest,
                        contacts_away_from_start=sim.contacts_beyond(spec.start[:2],
                                                                     NEAR_START_M))


def lockstep_repeat(teach_path: str, spec: RunSpec, system: str, goal: tuple[float, float, float],
                    scenario: str, world: Any = None, max_time_s: float = 120.0
                    ) -> RepeatResult:
    """One repeat through the node graph in lockstep (``world``: render in this SimWorld)."""
    with isolated_context() as ctx:
        graph = LockstepGraph(graph_spec(teach_path, spec, system, scenario, True), ctx,
                              world)
        try:
            sim = graph.sim
            t0 = sim.time_s
            graph.settle()  # the latched teach path, scale and objects
            traj: list[tuple[float, float, float]] = []
            frame_ms: list[float] = []
            state = reason = ''
            while sim.time_s - t0 < max_time_s:
                a = time.perf_counter()
                graph.step_frame()
                frame_ms.append((time.perf_counter() - a) * 1e3)
                traj.append((sim.state.x, sim.state.y, sim.state.yaw))
                seen = graph.observer.seen
                state, reason = seen.follower_state, seen.follower_reason
                if state in ('ARRIVED', 'GAVE_UP'):
                    break
            seen = graph.observer.seen
            reloc_t = None if seen.relocalised_stamp_ns is None else \
                seen.relocalised_stamp_ns / 1e9 - t0
            return _result(spec, goal, state, reason, sim, t0, reloc_t, seen.objects,
                           seen.relocalisation, traj, frame_ms)
        finally:
            graph.close()


class _PipeStop:
    """``run_graph``'s ``stop`` on a pipe's end: set once the other end has sent anything
    (or closed). A pipe, not a ``multiprocessing.Event``: a process killed while it read an
    Event left the Event's lock held, and the other side's ``set()`` hung."""

    def __init__(self, conn: Any) -> None:
        self._conn, self._set = conn, False

    def is_set(self) -> bool:
        self._set = self._set or self._conn.poll()
        return self._set


def _graph_process(spec: GraphSpec, domain_id: int, conn: Any) -> None:
    """The graph's process: the bringup until the parent says stop on ``conn`` or the repeat
    is over; its summary (or the error that ended it) sent back on ``conn``."""
    import rclpy
    from rclpy.context import Context
    from semantic_vtr.bringup.graph import run_graph
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        summary = run_graph(spec, context=ctx, log=lambda m: None, stop=_PipeStop(conn))
    except Exception as err:  # the parent reports it
        summary = {'error': f'{type(err).__name__}: {err}'}
    finally:
        ctx.try_shutdown()
    conn.send(summary)


def _send_stop(conn: Any) -> None:
    try:
        conn.send('stop')
    except (BrokenPipeError, OSError):  # the graph's process is gone already
        pass


def _summary_of(conn: Any, child: Any, timeout_s: float) -> dict[str, Any]:
    """The graph process's summary; RuntimeError when it ends without one or takes longer
    than ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if conn.poll(0.1):
                return dict(conn.recv())
            if not child.is_alive() and not conn.poll():
                break
        except (EOFError, OSError):  # its end closed, or reset by its death
            break
    child.join(timeout=1.0)
    raise RuntimeError('the graph process ended without its summary (exit code '
                       f'{child.exitcode})' if child.exitcode is not None else
                       f'the graph process sent no summary in {timeout_s:.0f} s')


def _percentiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    return {'p50': round(float(np.percentile(values, 50)), 1),
            'p99': round(float(np.percentile(values, 99)), 1), 'n': len(values)}


def _next_commands(poses: list[tuple[int, int]], cmds: list[tuple[int, float, float]]
                   ) -> list[tuple[int, int, int]]:
    """``(pose sent, image stamp, first cmd_vel sent after it)`` for each pose that has one."""
    sent_cmds = np.array([c[0] for c in cmds], dtype=np.int64)
    k = np.searchsorted(sent_cmds, np.array([p[0] for p in poses], dtype=np.int64),
                        side='right')
    return [(sent, stamp, int(sent_cmds[i])) for (sent, stamp), i in zip(poses, k)
            if i < len(sent_cmds)]


def cmd_latencies_ms(published_ns: dict[int, int], poses: list[tuple[int, int]],
                     cmds: list[tuple[int, float, float]]) -> list[float]:
    """For each pose placed in the teach map (published, image stamp), the time from the
    image's publication to the first ``cmd_vel`` published after the pose: what it caused
    [ms]. All three times on the system clock, as DDS stamps what it sends."""
    return [(cmd - published_ns[stamp]) / 1e6 for _, stamp, cmd in _next_commands(poses, cmds)
            if stamp in published_ns]


def stage_latencies_ms(published_ns: dict[int, int], slam_poses: list[tuple[int, int]],
                       poses: list[tuple[int, int]], cmds: list[tuple[int, float, float]]
                       ) -> dict[str, dict[str, float] | None]:
    """Where the image -> cmd_vel time goes (p50, p99 [ms]): the image's publication to SLAM's
    pose of it, that pose to the relocaliser's ``vtr/pose`` of it, that to the next
    ``cmd_vel`` (the follower's control period and its wait)."""
    slam = dict((stamp, sent) for sent, stamp in slam_poses)
    return {
        'image_to_slam_pose': _percentiles([(t - published_ns[s]) / 1e6 for s, t in slam.items()
                                            if s in published_ns]),
        'slam_pose_to_vtr_pose': _percentiles([(sent - slam[s]) / 1e6 for sent, s in poses
                                               if s in slam]),
        'vtr_pose_to_cmd_vel': _percentiles([(cmd - sent) / 1e6 for sent, _, cmd in
                                             _next_commands(poses, cmds)])}


def _graph_block(sim: Any, seen: Any, child: dict[str, Any], wall_s: float, control_hz: float,
                 sim_s: float) -> dict[str, Any]:
    """Per node: what it received, processed and dropped (as the topics tell), its CPU share;
    the image -> cmd_vel latency; the graph's peak RSS."""
    c = seen.counts
    images = sim.frames
    cpu = child.get('graph', {}).get('cpu_s', {})

    def node(received: int, processed: int, name: str) -> dict[str, Any]:
        return {'received': received, 'processed': processed,
                'dropped': max(0, received - processed),
                'cpu_share': round(cpu[name] / wall_s, 3) if name in cpu and wall_s > 0
                else None}
    return {
        'nodes': {
            'slam_frontend': node(images, c.get('slam/tracking', 0), 'slam_frontend'),
            'detector': node(images, c.get('detections', 0), 'detector'),
            'semantic_mapper': node(c.get('slam/pose', 0), seen.mapper_frames,
                                    'semantic_mapper'),
            'relocalizer': node(c.get('semantic_map', 0), c.get('vtr/relocalization', 0),
                                'relocalizer'),
            # its steps: the control ticks and the poses and relocalisation states it acts on
            # at once (FollowingStage.due); each publishes a cmd_vel
            'path_follower': node(int(sim_s * control_hz) + len(seen.poses) +
                                  c.get('vtr/relocalization', 0), c.get('cmd_vel', 0),
                                  'path_follower')},
        'slam_dropped_fraction': round(1.0 - c.get('slam/tracking', 0) / images, 4)
        if images else None,
        'image_to_cmd_vel_ms': _percentiles(cmd_latencies_ms(sim.published_ns, seen.poses,
                                                             seen.cmd_vel)),
        'latency_ms': stage_latencies_ms(sim.published_ns, seen.slam_poses, seen.poses,
                                         seen.cmd_vel),
        'graph_peak_rss_mb': child.get('graph', {}).get('peak_rss_mb'),
        # camera instants the simulator passed while a render was late (max_skipped_frames)
        'camera_frames_skipped': getattr(getattr(sim, 'sim', None), 'skipped_frames', None),
        # the bringup's process and each node run apart (--own-process): CPU share, peak RSS
        'processes': {name: {'cpu_share': round(s / wall_s, 3) if wall_s > 0 else None,
                             'peak_rss_mb': child['graph']['processes_peak_rss_mb'].get(name)}
                      for name, s in child.get('graph', {}).get('processes_cpu_s', {}).items()},
        'wall_s': round(wall_s, 1)}


def realtime_repeat(teach_path: str, spec: RunSpec, system: str,
                    goal: tuple[float, float, float], scenario: Any, rtf: float = 1.0,
                    max_time_s: float = 120.0, own_process: tuple[str, ...] | None = None
                    ) -> tuple[RepeatResult, dict[str, Any]]:
    """One repeat with the graph in a process of its own (the bringup's; ``own_process``:
    these nodes each in one more) and the simulator free-running here at ``rtf`` x real time;
    the result and the ``graph`` block."""
    import multiprocessing as mp
    from dataclasses import replace
    use_large_data_profile()
    from semantic_vtr.bringup.graph import node_parameters
    from semantic_vtr.bringup.observer import GraphObserver
    from semantic_vtr.bringup.replay import unique_domain_id
    from semantic_vtr.nodes.common import NodeThreads
    from semantic_vtr.nodes.turtlebot_sim import TurtlebotSim
    gspec = replace(graph_spec(teach_path, spec, system, str(scenario.path or scenario.name),
                               False, rtf, own_process), sim_start=None, use_sim_time=True,
                    camera_mount=scenario.camera.mount)
    domain = unique_domain_id()
    spawn = mp.get_context('spawn')
    conn, theirs = spawn.Pipe()
    # not a daemon: the bringup starts the own_process nodes' processes (stopped by ``stop``)
    child = spawn.Process(target=_graph_process, args=(gspec, domain, theirs))
    child.start()
    theirs.close()  # the child's end: EOF here once the child is gone
    with isolated_context(domain) as ctx:
        observer = GraphObserver(keep_series=True, context=ctx)
        sim_node = TurtlebotSim(start_thread=False, context=ctx,
                                parameter_overrides=node_parameters('turtlebot_sim', {
                                    'scenario': gspec.scenario, 'start': spec.name,
                                    'real_time_factor': rtf,
                                    'ground_truth_detections': False}))
        threads = NodeThreads([observer, sim_node], ctx).start()
        try:
            deadline = time.monotonic() + 120.0  # the graph's process starts up, discovery
            while time.monotonic() < deadline and child.is_alive() and (
                    sim_node.pub_image.get_subscription_count() < 2 or
                    sim_node.count_publishers('cmd_vel') < 1 or
                    observer.count_publishers('vtr/status') < 1):
                time.sleep(0.05)
            time.sleep(1.0)  # the latched teach path reaches the follower
            sim_node.start_thread()
            sim_node.ready.wait(30.0)
            t0 = time.monotonic()
            state = reason = ''
            while child.is_alive() and sim_node.sim is not None and \
                    sim_node.sim.time_ns - sim_node.sim.start_time_ns < max_time_s * 1e9:
                time.sleep(0.05)
                seen = observer.seen
                state, reason = seen.follower_state, seen.follower_reason
                if state in ('ARRIVED', 'GAVE_UP'):
                    break
            wall = time.monotonic() - t0
            sim = sim_node.sim
            assert sim is not None, 'the simulator did not start'
            sim_node._stop.set()  # noqa: SLF001 (the simulation thread ends here)
            sim_node._thread.join(timeout=10.0)  # noqa: SLF001
            _send_stop(conn)
            summary = _summary_of(conn, child, 60.0)
            child.join(timeout=30.0)
            if 'error' in summary:
                raise RuntimeError(f'the graph process failed: {summary["error"]}')
            seen = observer.seen
            sim0 = sim.start_time_ns / 1e9
            reloc_t = None if seen.relocalised_stamp_ns is None else \
                seen.relocalised_stamp_ns / 1e9 - sim0
            sim_s = sim.time_s - sim0
            control_hz = {p.name: p.value for p in node_parameters('path_follower')}['control_hz']
            res = _result(spec, goal, state, reason, sim, sim0, reloc_t, seen.objects,
                          seen.relocalisation, list(sim_node.trajectory), [])
            return res, _graph_block(sim_node, seen, summary, wall, float(control_hz), sim_s)
        finally:
            _send_stop(conn)
            threads.shutdown(timeout_s=2.0)
            observer.destroy_node()
            sim_node.destroy_node()
            if child.is_alive():
                child.terminate()
            conn.close()
