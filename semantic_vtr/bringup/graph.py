"""Bringup: the whole node graph in one process (the package's launch file, for machines with no
``ros2 launch``), with each node's parameters from its ``config/<node>.yaml``.

Teach: ``slam_frontend``, ``detector``, ``semantic_mapper`` (mode teach; the map is written when
the run ends) -- plus ``turtlebot_sim`` driving the scenario's teach route with ``--sim``.
Repeat: the same front-end with the mapper in repeat mode, ``relocalizer`` and ``path_follower``
-- plus ``turtlebot_sim`` at a start pose with ``--sim``; it ends when the follower ARRIVED or
GAVE_UP. On a real robot leave ``sim`` out: the graph uses the robot's ``camera/...`` and ``odom``
topics (remap them with ``remap``), and ``cmd_vel`` can be remapped to ``commands/velocity`` for
kobuki_ros. The same nodes run separately with ``ros2 run semantic_vtr <node> --ros-args
--params-file config/<node>.yaml``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
import math
import os
import time
from typing import Any

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from semantic_vtr.core.engine import (DetectionStageConfig, FollowingStageConfig,
                                      LocalizationStageConfig, MappingStageConfig,
                                      SlamStageConfig)
from semantic_vtr.core.coverage import route_coverage
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.params import node_config, param_specs, ros_values
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.errors import ConfigError, MapFormatError
from semantic_vtr.io.playback import PlaybackConfig
from semantic_vtr.io.recording import RecordConfig
from semantic_vtr.bringup.observer import GraphObserver, Observed
from semantic_vtr.bringup.processes import domain_of, large_data_profile_set, NodeProcesses
from semantic_vtr.nodes.common import NodeThreads
from semantic_vtr.sim.scenario import load_scenario, resolve_scenario, taught_route_goals
from semantic_vtr.sim.simulator import SimNodeConfig

__all__ = ['NODE_CONFIGS', 'GraphSpec', 'node_parameters', 'mount_overrides', 'build_graph',
           'run_graph', 'summary_of', 'teach_summary', 'REPEAT_ORDER']


# each node's config class: its parameters, their defaults and their checks
NODE_CONFIGS: dict[str, type] = {
    'slam_frontend': SlamStageConfig, 'detector': DetectionStageConfig,
    'semantic_mapper': MappingStageConfig, 'relocalizer': LocalizationStageConfig,
    'path_follower': FollowingStageConfig, 'turtlebot_sim': SimNodeConfig,
    'bag_player': PlaybackConfig, 'bag_recorder': RecordConfig}


def node_parameters(node: str, overrides: dict[str, Any] | None = None,
                    params_file: str | None = None) -> list[Parameter]:
    """The parameters of ``config/<node>.yaml`` (or ``params_file``) with ``overrides``
    applied, checked against the node's config (ConfigError naming a bad one)."""
    cls = NODE_CONFIGS[node]
    unknown = set(overrides or {}) - {s.name for s in param_specs(cls)}
    if unknown:
        raise ConfigError(f'{node} has no parameter(s) {sorted(unknown)}')
    return [Parameter(k, value=v) for k, v in
            ros_values(node_config(cls, node, overrides, params_file)).items()]


def mount_overrides(mount: CameraMount) -> dict[str, Any]:
    """The ``camera_*`` parameters of a camera mount (every node that has them)."""
    return ros_values(mount)


# the nodes a free-running graph runs each in a process of its own unless its spec names
# others: SLAM's frame callback, sharing one process's GIL with the detector, the mapper and
# the relocaliser, took ten times its time alone there; apart, its p99 from the image halved
# and image -> cmd_vel's with it, for ~140 MB (docs/benchmarks.md, sessions 28 and 29)
DEFAULT_OWN_PROCESS = ('slam_frontend',)


@dataclass
class GraphSpec:
    mode: str  # 'teach' | 'repeat'
    map_path: str
    direction: str = 'forward'
    sim_start: str | None = None  # a scenario run name or 'x,y,yaw_deg'; None: a real robot
    scenario: str = 'lab'
    real_time_factor: float = 0.5
    controller: str = 'pursuit'
    reloc_method: str = 'robust'
    model_path: str = ''
    cmd_vel_topic: str = 'cmd_vel'
    remap: dict[str, str] = field(default_factory=dict)  # topic -> topic for every node
    # the simulator steps a frame when the graph has answered the last (bringup/lockstep.py)
    lockstep: bool = False
    use_sim_time: bool | None = None  # None: with the simulator
    # the camera on the robot for every node (None: the simulated one with the simulator,
    # else config/); a graph for a simulator that runs in another process takes its mount here
    camera_mount: CameraMount | None = None
    record: str = ''  # an .mcap file: bag_recorder records the graph's topics into it
    params_file: str = ''  # a ROS 2 parameters file over config/<node>.yaml (every node)
    # nodes that run each in a process of their own (bringup/processes.py), the others in the
    # bringup's; not the simulator, not in lockstep (one thread steps the graph there).
    # None: DEFAULT_OWN_PROCESS where the graph has them and runs free, () in lockstep
    own_process: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.mode not in ('teach', 'repeat'):
            raise ConfigError(f"mode must be 'teach' or 'repeat', got {self.mode!r}")
        if self.direction not in ('forward', 'backward'):
            raise ConfigError(f"direction must be 'forward' or 'backward', got "
                              f'{self.direction!r}')
        if self.lockstep and self.sim_start is None:
            raise ConfigError('lockstep needs the simulator (a sim start)')
        separable = set(graph_nodes(self)) - {'turtlebot_sim'}
        if self.own_process is None:
            self.own_process = () if self.lockstep else \
                tuple(n for n in DEFAULT_OWN_PROCESS if n in separable)
        self.own_process = tuple(self.own_process)
        if self.own_process and self.lockstep:
            raise ConfigError('in lockstep every node runs in the bringup\'s process '
                              '(own_process must be empty)')
        unknown = sorted(set(self.own_process) - separable)
        if unknown:
            raise ConfigError(f'own_process: {unknown} is no node of the {self.mode} graph '
                              f'that can run apart (one of {sorted(separable)})')


def uses_sim_time(spec: GraphSpec) -> bool:
    """Whether the graph's nodes run on ``/clock``: with the simulator, unless said."""
    return spec.sim_start is not None if spec.use_sim_time is None else spec.use_sim_time


# the nodes that read their own clock (a timer, a stamp of their own making): these run on
# /clock with the simulator. The others act on their messages' stamps alone and are not put
# on sim time, as a node on it takes every /clock message (the simulator's 100 Hz cost each
# such node about 6 % of a core in rclpy's Python, and took the GIL from the nodes beside it:
# docs/benchmarks.md, session 25); test_layering checks that they read no clock
CLOCK_NODES = frozenset({'path_follower', 'bag_recorder'})


def sim_time_parameters(spec: GraphSpec, name: str) -> list[Parameter]:
    """``use_sim_time`` for node ``name`` of ``spec``: on /clock where the graph runs on it and
    the node reads its clock (:data:`CLOCK_NODES`)."""
    return [Parameter('use_sim_time', value=True)] \
        if uses_sim_time(spec) and name in CLOCK_NODES else []


# the repeat graph's nodes upstream first: the order the lockstep driver steps them in
REPEAT_ORDER = ('turtlebot_sim', 'slam_frontend', 'detector', 'semantic_mapper', 'relocalizer',
                'path_follower')


def graph_nodes(spec: GraphSpec) -> tuple[str, ...]:
    """The names of ``spec``'s nodes, upstream first."""
    sim = ('turtlebot_sim',) if spec.sim_start is not None else ()
    front = ('slam_frontend', 'detector', 'semantic_mapper')
    return sim + front + (('relocalizer', 'path_follower') if spec.mode == 'repeat' else ())


def build_node(spec: GraphSpec, name: str, context: Context | None = None, world: Any = None
               ) -> Node:
    """Create the node ``name`` of ``spec`` (in ``context``) with its parameters;
    ``world``: a compiled SimWorld for the simulator to render in (a benchmark's runs)."""
    remap = dict(spec.remap)
    if spec.cmd_vel_topic != 'cmd_vel':
        remap['cmd_vel'] = spec.cmd_vel_topic
    cli = ['--ros-args'] + [a for k, v in remap.items() for a in ('-r', f'{k}:={v}')] \
        if remap else None
    # with the simulator, every node knows the simulated camera's mount
    spec = with_mount(spec)
    mount = mount_overrides(spec.camera_mount) if spec.camera_mount is not None else {}
    names = {s.name for s in param_specs(NODE_CONFIGS[name])}
    given = {k: v for k, v in mount.items() if k in names}
    given.update(_node_overrides(spec, name))
    params = node_parameters(name, given, spec.params_file or None) + \
        sim_time_parameters(spec, name)
    if name == 'turtlebot_sim':
        from semantic_vtr.nodes.turtlebot_sim import TurtlebotSim
        return TurtlebotSim(world=world, context=context, cli_args=cli,
                            parameter_overrides=params)
    return _node_class(name)(context=context, cli_args=cli, parameter_overrides=params)


# the detector's parallel_inferences in lockstep (the detections are the same; only faster)
LOCKSTEP_INFERENCES = max(1, min(4, os.cpu_count() or 1))


def _node_overrides(spec: GraphSpec, name: str) -> dict[str, Any]:
    """What ``spec`` sets of node ``name``'s parameters."""
    return {
        'turtlebot_sim': {'scenario': spec.scenario, 'start': spec.sim_start,
                          'real_time_factor': spec.real_time_factor,
                          'ground_truth_detections': False,
                          'drive_teach_route': spec.mode == 'teach', 'lockstep': spec.lockstep},
        # in lockstep nothing runs beside the detector's inferences: they take the cores
        'detector': {'model_path': spec.model_path,
                     **({'parallel_inferences': LOCKSTEP_INFERENCES} if spec.lockstep else {})},
        # ... and a frame's keyframe work and a live map's relocalisation are done before the
        # next frame, whatever their timing
        'slam_frontend': {'keyframe_adjustment': 'inline'} if spec.lockstep else {},
        'semantic_mapper': {'mode': spec.mode, 'map_path': spec.map_path},
        'relocalizer': {'teach_map': spec.map_path, 'method': spec.reloc_method,
                        **({'map_relocalisation': 'inline'} if spec.lockstep else {})},
        # ... and the follower acts at its ticks alone, as the in-process engine
        'path_follower': {'direction': spec.direction, 'controller': spec.controller,
                          **({'wait_for_tick': True} if spec.lockstep else {})},
    }.get(name, {})


def _node_class(name: str) -> Callable[..., Node]:
    from semantic_vtr.nodes.detector import DetectorNode
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    from semantic_vtr.nodes.relocalizer import RelocalizerNode
    from semantic_vtr.nodes.semantic_mapper import SemanticMapperNode
    from semantic_vtr.nodes.slam_frontend import SlamFrontendNode
    return {'slam_frontend': SlamFrontendNode, 'detector': DetectorNode,
            'semantic_mapper': SemanticMapperNode, 'relocalizer': RelocalizerNode,
            'path_follower': PathFollowerNode}[name]


def with_mount(spec: GraphSpec) -> GraphSpec:
    """``spec`` with the simulated camera's mount where it runs the simulator and names none
    (the scenario read once for every node)."""
    if spec.camera_mount is None and spec.sim_start is not None:
        return replace(spec, camera_mount=load_scenario(resolve_scenario(spec.scenario)
                                                        ).camera.mount)
    return spec


def build_graph(spec: GraphSpec, context: Context | None = None, world: Any = None
                ) -> dict[str, Node]:
    """Create the nodes of ``spec`` (in ``context``) but those it runs in processes of their
    own, keyed by node name, upstream first; ``world``: a compiled SimWorld for the simulator
    to render in (a benchmark's runs)."""
    spec = with_mount(spec)
    return {name: build_node(spec, name, context, world) for name in graph_nodes(spec)
            if name not in spec.own_process}


def run_over(spec: GraphSpec, follower_state: str, route_done: bool) -> str | None:
    """Why a run is over (repeat: the follower ARRIVED or GAVE_UP; teach: the simulated
    route was driven), None while it goes on."""
    if spec.mode == 'repeat' and follower_state in ('ARRIVED', 'GAVE_UP'):
        return follower_state
    if spec.mode == 'teach' and route_done:
        return 'teach route done'
    return None


def summary_of(spec: GraphSpec, seen: Observed, reason: str, wall_s: float,
               sim: Any = None) -> dict[str, Any]:
    """The run's summary from what the graph's topics said (and the simulator's truth)."""
    summary: dict[str, Any] = {'mode': spec.mode, 'ended': reason, 'wall_s': round(wall_s, 1),
                               'objects': seen.objects}
    if spec.mode == 'repeat':
        summary['follower_state'] = seen.follower_state
        summary['relocalisation'] = seen.relocalisation
    if sim is not None and sim.sim is not None:
        s = sim.sim.state
        summary['true_end_pose'] = [round(s.x, 3), round(s.y, 3), round(math.degrees(s.yaw), 1)]
        summary['sim_frames'] = sim.frames
        if spec.mode == 'repeat':
            goal = route_end(spec)
            if goal is not None:
                summary['distance_to_route_end_m'] = round(math.hypot(s.x - goal[0],
                                                                      s.y - goal[1]), 3)
    return summary


def peak_rss_mb() -> float | None:
    """This process's peak resident memory [MB] (VmHWM; None where /proc has none)."""
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('VmHWM:'):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return None


def route_end(spec: GraphSpec) -> tuple[float, float, float] | None:
    """Where the taught route ends in the simulated world in ``spec``'s direction, from the
    teach run's ground truth that its map recorded (``metadata.ground_truth_route``: the first
    and last base poses), else None."""
    try:
        goals = taught_route_goals(TeachMap.load(spec.map_path).metadata)
    except MapFormatError:
        return None
    return None if goals is None else goals[spec.direction]


def run_graph(spec: GraphSpec, timeout_s: float | None = None, context: Context | None = None,
              log: Callable[[str], None] = print, stop: Any = None) -> dict[str, Any]:
    """Run the graph until it is done (teach: the simulated route driven; repeat: ARRIVED or
    GAVE_UP, as ``vtr/status`` says), ``timeout_s`` of wall time passes, ``stop`` (an Event)
    is set, or Ctrl-C; return a summary, with each node's CPU time and the process's peak RSS.
    With ``spec.lockstep`` the simulator and the graph are stepped together from this thread
    (:mod:`semantic_vtr.bringup.lockstep`)."""
    recorder = start_recorder(spec, context, log) if spec.record else None
    try:
        if spec.lockstep:
            from semantic_vtr.bringup.lockstep import run_lockstep
            return run_lockstep(spec, timeout_s, context, log)
        return _run_free(spec, timeout_s, context, log, stop)
    finally:
        if recorder is not None:
            recorder[1].shutdown(timeout_s=2.0)
            log(recorder[0].close())
            recorder[0].destroy_node()


def start_recorder(spec: GraphSpec, context: Context | None, log: Callable[[str], None]
                   ) -> tuple[Node, NodeThreads]:
    """``bag_recorder`` on a thread of its own (in lockstep too: it only listens), recording
    into ``spec.record``."""
    from semantic_vtr.nodes.bag_recorder import BagRecorder
    params = node_parameters('bag_recorder', {'bag': spec.record}, spec.params_file or None) + \
        sim_time_parameters(spec, 'bag_recorder')
    node = BagRecorder(context=context, parameter_overrides=params)
    log(f'recording into {spec.record}')
    return node, NodeThreads([node], context).start()


def _run_free(spec: GraphSpec, timeout_s: float | None, context: Context | None,
              log: Callable[[str], None], stop: Any) -> dict[str, Any]:
    spec = with_mount(spec)
    if spec.own_process and not large_data_profile_set():
        log(f'warning: {", ".join(spec.own_process)} in processes of their own without a Fast '
            'DDS profile for large data: camera images between processes go over UDP and are '
            'mostly lost (processes.use_large_data_profile before rclpy.init)')
    apart = NodeProcesses(spec, spec.own_process, domain_of(context)).start() \
        if spec.own_process else None
    try:
        nodes = build_graph(spec, context)
    except BaseException:
        if apart is not None:
            apart.stop()
        raise
    observer = GraphObserver(context=context)
    threads = NodeThreads(list(nodes.values()) + [observer], context).start()
    sim = nodes.get('turtlebot_sim')
    t0, cpu0 = time.monotonic(), time.process_time()
    try:
        reason = _wait_over(spec, timeout_s, threads, apart, observer, sim, log, stop, t0)
        summary = summary_of(spec, observer.seen, reason, time.monotonic() - t0, sim)
        cpu, rss = threads.cpu_seconds(), {'bringup': peak_rss_mb()}
        process_cpu = {'bringup': time.process_time() - cpu0}  # the run's, not start-up's
    finally:
        threads.shutdown(timeout_s=2.0)
        for n in list(nodes.values()) + [observer]:
            n.destroy_node()  # the mapper writes the teach map here in teach mode
        if apart is not None:
            apart.stop()  # ... or there, in its own process
    if apart is not None:
        cpu.update(apart.cpu_seconds())
        rss.update(apart.peak_rss_mb())
        process_cpu.update(apart.process_cpu_seconds())
    known = [v for v in rss.values() if v is not None]
    summary['graph'] = {'cpu_s': {k: round(v, 2) for k, v in cpu.items()},
                        # the processes' peaks summed: at most what they held together
                        'peak_rss_mb': round(sum(known), 1) if known else None,
                        'processes_peak_rss_mb': rss,
                        'processes_cpu_s': {k: round(v, 2) for k, v in process_cpu.items()}}
    if spec.mode == 'teach':
        summary.update(teach_summary(spec.map_path, sim))
    return summary


def _wait_over(spec: GraphSpec, timeout_s: float | None, threads: NodeThreads,
               apart: NodeProcesses | None, observer: GraphObserver, sim: Any,
               log: Callable[[str], None], stop: Any, t0: float) -> str:
    """Wait until the run is over (:func:`run_over`), a node stopped, ``stop`` is set,
    ``timeout_s`` passed or Ctrl-C; why."""
    done_at: float | None = None
    last_state = ''
    try:
        while timeout_s is None or time.monotonic() - t0 < timeout_s:
            time.sleep(0.1)
            if not threads.alive() or (apart is not None and not apart.alive()):
                errors = threads.errors + (apart.errors if apart is not None else [])
                name, err = errors[0] if errors else ('?', 'shut down')
                return f'node {name} stopped: {err}'
            state = observer.seen.follower_state
            if spec.mode == 'repeat' and state != last_state:
                log(f'[{time.monotonic() - t0:6.1f} s] path_follower: {state}')
                last_state = state
            over = run_over(spec, state, sim is not None and
                            sim.route_done.is_set())  # type: ignore[attr-defined]
            if stop is not None and stop.is_set():
                return 'stopped'
            if over == 'teach route done':
                done_at = done_at or time.monotonic()
                if time.monotonic() - done_at > 2.0:  # let the last frames through
                    return over
            elif over is not None:
                return over
    except KeyboardInterrupt:
        return 'interrupted'
    return 'timeout'


def teach_summary(map_path: str, sim: Any = None) -> dict[str, Any]:
    """The written teach map's summary; with the simulator, the teach run's true first and
    last base poses are recorded in it (``metadata.ground_truth_route``: where a repeat should
    end, for the repeat's summary and the benchmarks)."""
    try:
        m = TeachMap.load(map_path)
        traj = getattr(sim, 'trajectory', None)
        if traj:
            m = replace(m, metadata={**m.metadata, 'ground_truth_route': {
                'start': list(traj[0]), 'end': list(traj[-1])}})
            m.save(map_path)
        cov = route_coverage(m)
        out: dict[str, Any] = {'map': map_path, 'objects': len(m.objects),
                               'keyframes': len(m.keyframes),
                               'route_coverage': None if cov is None else cov.to_dict()}
        warning = None if cov is None else cov.warning()
        if warning:
            out['warning'] = warning
        return out
    except MapFormatError as err:
        return {'map_error': str(err)}
