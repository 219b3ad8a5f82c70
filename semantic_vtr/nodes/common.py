"""Shared node plumbing: parameter declaration with descriptors, QoS profiles, an executor
thread per node, ``main()``."""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import threading
import time
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, ShutdownException, \
    SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

__all__ = ['declare', 'sensor_qos', 'reliable_qos', 'latched_qos', 'NodeThreads', 'run_node']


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


class NodeThreads:
    """Several nodes in one process: each on a :class:`SingleThreadedExecutor` of its own,
    spinning in a thread of its own (as rclcpp's isolated component container does), so a slow
    callback in one node never holds back another's.

    rclpy's ``MultiThreadedExecutor`` (Jazzy, rclpy 7.1) at times delivered nothing for 1-2 s:
    replaying a bag into the SLAM node through it lost 28-56 % of the camera frames out of the
    sensor-QoS queue in 5 of 6 runs spun with ``spin_once`` (8-16 % in 2 of 5 with ``spin()``
    in a thread), none through per-node executors.

    >>> # threads = NodeThreads([a, b], context); threads.start(); ...; threads.shutdown()
    """

    def __init__(self, nodes: Iterable[Node], context: Context | None = None) -> None:
        self._context = context
        self._executors: list[SingleThreadedExecutor] = []
        self._threads: list[threading.Thread] = []
        self.errors: list[tuple[str, BaseException]] = []  # (node, what ended its thread)
        self._started = False
        for n in nodes:
            self._add(n)

    def _add(self, node: Node) -> None:
        executor = SingleThreadedExecutor(context=self._context)
        executor.add_node(node)
        self._executors.append(executor)
        self._threads.append(threading.Thread(target=self._spin, args=(executor, node),
                                              name=f'spin_{node.get_name()}', daemon=True))

    def add(self, node: Node) -> None:
        """Add a node (before or after :meth:`start`)."""
        self._add(node)
        if self._started:
            self._threads[-1].start()

    def _spin(self, executor: SingleThreadedExecutor, node: Node) -> None:
        try:
            executor.spin()
        except (ExternalShutdownException, ShutdownException):
            pass
        except BaseException as err:  # a callback raised: the node is dead, say which
            self.errors.append((node.get_name(), err))
            node.get_logger().fatal(f'callback failed, node stopped: {type(err).__name__}: {err}')

    def start(self) -> NodeThreads:
        if not self._started:
            self._started = True
            for t in self._threads:
                t.start()
        return self

    def alive(self) -> bool:
        """True while every node's thread spins."""
        return all(t.is_alive() for t in self._threads)

    def wait(self, period_s: float = 0.1) -> None:
        """Block until a thread ends (shutdown or a failed callback); Ctrl-C interrupts."""
        while self.alive():
            time.sleep(period_s)

    def shutdown(self, timeout_s: float = 5.0) -> None:
        """Stop spinning (callbacks running now finish first); the nodes are left to destroy."""
        for ex in self._executors:
            ex.shutdown(timeout_sec=timeout_s)
        for t in self._threads:
            if t.ident is not None:
                t.join(timeout=timeout_s)


def run_node(factory: Callable[[], Node | Sequence[Node]], args: list[str] | None = None) -> None:
    """The Jazzy ``main()`` body: init, spin until Ctrl-C or shutdown, clean up."""
    from semantic_vtr.errors import SemanticVtrError
    rclpy.init(args=args)
    nodes: list[Node] = []
    threads: NodeThreads | None = None
    try:
        try:
            made = factory()
        except SemanticVtrError as err:  # bad parameters, a missing map or bag: say so, exit 1
            rclpy.logging.get_logger('semantic_vtr').fatal(str(err))
            raise SystemExit(1) from err
        nodes = list(made) if isinstance(made, Sequence) else [made]
        if len(nodes) > 1:
            threads = NodeThreads(nodes).start()
            threads.wait()
        else:
            rclpy.spin(nodes[0])
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if threads is not None:
            threads.shutdown(timeout_s=2.0)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
