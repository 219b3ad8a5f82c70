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
from dataclasses import dataclass, field
import math
import time
from typing import Any

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

from semantic_vtr.errors import ConfigError, MapFormatError
from semantic_vtr.nodes.common import NodeThreads
from semantic_vtr.share import config_path

__all__ = ['GraphSpec', 'node_parameters', 'build_graph', 'run_graph']


def node_parameters(node: str, overrides: dict[str, Any] | None = None) -> list[Parameter]:
    """The ``ros__parameters`` of ``config/<node>.yaml`` with ``overrides`` applied."""
    doc = yaml.safe_load(config_path(f'{node}.yaml').read_text()) or {}
    try:
        params = dict(doc[node]['ros__parameters'])
    except (KeyError, TypeError) as err:
        raise ConfigError(f'config/{node}.yaml has no {node}.ros__parameters') from err
    unknown = set(overrides or {}) - set(params)
    if unknown:
        raise ConfigError(f'{node} has no parameter(s) {sorted(unknown)}')
    params.update(overrides or {})
    return [Parameter(k, value=v) for k, v in params.items()]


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

    def __post_init__(self) -> None:
        if self.mode not in ('teach', 'repeat'):
            raise ConfigError(f"mode must be 'teach' or 'repeat', got {self.mode!r}")
        if self.direction not in ('forward', 'backward'):
            raise ConfigError(f"direction must be 'forward' or 'backward', got "
                              f'{self.direction!r}')


def build_graph(spec: GraphSpec, context: Context | None = None) -> dict[str, Node]:
    """Create the nodes of ``spec`` (in ``context``), keyed by node name."""
    from semantic_vtr.nodes.detector import DetectorNode
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    from semantic_vtr.nodes.relocalizer import RelocalizerNode
    from semantic_vtr.nodes.semantic_mapper import SemanticMapperNode
    from semantic_vtr.nodes.slam_frontend import SlamFrontendNode
    sim = spec.sim_start is not None
    remap = dict(spec.remap)
    if spec.cmd_vel_topic != 'cmd_vel':
        remap['cmd_vel'] = spec.cmd_vel_topic
    cli = ['--ros-args'] + [a for k, v in remap.items() for a in ('-r', f'{k}:={v}')] \
        if remap else None
    sim_time = [Parameter('use_sim_time', value=True)] if sim else []

    def make(cls: Callable[..., Node], name: str, overrides: dict[str, Any] | None = None
             ) -> Node:
        return cls(context=context, cli_args=cli,
                   parameter_overrides=node_parameters(name, overrides) + sim_time)
    nodes: dict[str, Node] = {}
    if sim:
        from semantic_vtr.nodes.turtlebot_sim import TurtlebotSim
        nodes['turtlebot_sim'] = TurtlebotSim(
            context=context, cli_args=cli, parameter_overrides=node_parameters(
                'turtlebot_sim', {'scenario': spec.scenario, 'start': spec.sim_start,
                                  'real_time_factor': spec.real_time_factor,
                                  'ground_truth_detections': False,
                                  'drive_teach_route': spec.mode == 'teach'}))
    nodes['slam_frontend'] = make(SlamFrontendNode, 'slam_frontend')
    nodes['detector'] = make(DetectorNode, 'detector', {'model_path': spec.model_path})
    nodes['semantic_mapper'] = make(SemanticMapperNode, 'semantic_mapper',
                                    {'mode': spec.mode, 'map_path': spec.map_path})
    if spec.mode == 'repeat':
        nodes['relocalizer'] = make(RelocalizerNode, 'relocalizer',
                                    {'teach_map': spec.map_path, 'method': spec.reloc_method})
        nodes['path_follower'] = make(PathFollowerNode, 'path_follower',
                                      {'direction': spec.direction,
                                       'controller': spec.controller})
    return nodes


def run_graph(spec: GraphSpec, timeout_s: float | None = None, context: Context | None = None,
              log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the graph until it is done (teach: the simulated route driven; repeat: ARRIVED or
    GAVE_UP), ``timeout_s`` of wall time passes, or Ctrl-C; return a summary."""
    nodes = build_graph(spec, context)
    threads = NodeThreads(nodes.values(), context).start()  # each node spins in its own thread
    sim = nodes.get('turtlebot_sim')
    follower = nodes.get('path_follower')
    t0 = time.monotonic()
    done_at: float | None = None
    reason = 'timeout'
    last_state = ''
    try:
        while timeout_s is None or time.monotonic() - t0 < timeout_s:
            time.sleep(0.1)
            if not threads.alive():
                name, err = threads.errors[0] if threads.errors else ('?', 'shut down')
                reason = f'node {name} stopped: {err}'
                break
            if follower is not None and follower.core is not None:  # type: ignore[attr-defined]
                state = follower.core.state.value  # type: ignore[attr-defined]
                if state != last_state:
                    log(f'[{time.monotonic() - t0:6.1f} s] path_follower: {state}')
                    last_state = state
                if state in ('ARRIVED', 'GAVE_UP'):
                    reason = state
                    break
            if sim is not None and spec.mode == 'teach' and \
                    sim.route_done.is_set():  # type: ignore[attr-defined]
                done_at = done_at or time.monotonic()
                if time.monotonic() - done_at > 2.0:  # let the last frames through
                    reason = 'teach route done'
                    break
    except KeyboardInterrupt:
        reason = 'interrupted'
    summary: dict[str, Any] = {'mode': spec.mode, 'ended': reason,
                               'wall_s': round(time.monotonic() - t0, 1)}
    try:
        mapper = nodes['semantic_mapper']
        if spec.mode == 'teach':  # (the node writes it again, identically, on destroy)
            try:
                summary['map'] = mapper.save()  # type: ignore[attr-defined]
            except MapFormatError as err:
                summary['map_error'] = str(err)
        core = mapper.core  # type: ignore[attr-defined]
        summary['objects'] = 0 if core is None else len(core.objects())
        if follower is not None and follower.core is not None:  # type: ignore[attr-defined]
            summary['follower_state'] = follower.core.state.value  # type: ignore[attr-defined]
        reloc = nodes.get('relocalizer')
        if reloc is not None and reloc.result is not None:  # type: ignore[attr-defined]
            summary['relocalisation'] = (f'{reloc.result.state.value}: '  # type: ignore
                                         f'{reloc.result.reason}')  # type: ignore[attr-defined]
        if sim is not None and sim.sim is not None:  # type: ignore[attr-defined]
            s = sim.sim.state  # type: ignore[attr-defined]
            summary['true_end_pose'] = [round(s.x, 3), round(s.y, 3),
                                        round(math.degrees(s.yaw), 1)]
            summary['sim_frames'] = sim.frames  # type: ignore[attr-defined]
            if spec.mode == 'repeat':  # the route's end in this direction, in the world
                sc = sim.scenario  # type: ignore[attr-defined]
                end = sc.teach_waypoints[-1] if spec.direction == 'forward' else \
                    sc.teach_waypoints[0]
                summary['distance_to_route_end_m'] = round(math.hypot(s.x - end[0],
                                                                      s.y - end[1]), 3)
    finally:
        threads.shutdown(timeout_s=2.0)
        for n in nodes.values():
            n.destroy_node()
    return summary
