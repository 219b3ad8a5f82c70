"""Shared node plumbing: parameter declaration with descriptors, QoS profiles, ``main()``."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

__all__ = ['declare', 'sensor_qos', 'reliable_qos', 'latched_qos', 'run_node']


def declare(node: Node, name: str, default: Any, description: str, *,
            float_range: tuple[float, float] | None = None,
            int_range: tuple[int, int] | None = None, read_only: bool = False,
            dynamic_typing: bool = False) -> Any:
    """Declare one parameter with a description (include the unit) and range; return its value."""
    desc = ParameterDescriptor(description=description, read_only=read_only,
                               dynamic_typing=dynamic_typing)
    if float_range is not None:
        desc.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]),
                                                        to_value=float(float_range[1]),
                                                        step=0.0)]
    if int_range is not None:
        desc.integer_range = [IntegerRange(from_value=int(int_range[0]),
                                           to_value=int(int_range[1]), step=1)]
    return node.declare_parameter(name, default, desc).value


def sensor_qos(depth: int = 5) -> QoSProfile:
    """Best-effort, volatile, keep-last: camera streams (``qos_profile_sensor_data``)."""
    qos = QoSProfile(depth=depth)
    qos.reliability = qos_profile_sensor_data.reliability
    qos.durability = qos_profile_sensor_data.durability
    qos.history = qos_profile_sensor_data.history
    return qos


def reliable_qos(depth: int = 10) -> QoSProfile:
    """Reliable, volatile, keep-last: poses, detections, commands."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)


def latched_qos() -> QoSProfile:
    """Reliable, transient-local, depth 1: maps, taught path, relocalisation state."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST)


def run_node(factory: Callable[[], Node | Sequence[Node]], args: list[str] | None = None,
             num_threads: int = 1) -> None:
    """The Jazzy ``main()`` body: init, spin until Ctrl-C or shutdown, clean up."""
    from semantic_vtr.errors import SemanticVtrError
    rclpy.init(args=args)
    nodes: list[Node] = []
    try:
        try:
            made = factory()
        except SemanticVtrError as err:  # bad parameters, a missing map or bag: say so, exit 1
            rclpy.logging.get_logger('semantic_vtr').fatal(str(err))
            raise SystemExit(1) from err
        nodes = list(made) if isinstance(made, Sequence) else [made]
        if num_threads > 1 or len(nodes) > 1:
            executor = MultiThreadedExecutor(num_threads=max(num_threads, 2))
            for n in nodes:
                executor.add_node(n)
            executor.spin()
        else:
            rclpy.spin(nodes[0])
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
