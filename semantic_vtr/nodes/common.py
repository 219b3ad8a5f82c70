"""Shared node plumbing: callbacks that one message cannot kill, parameter declaration with
descriptors, QoS profiles, an executor thread per node, ``main()``."""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import math
import os
import signal
import sys
import threading
import time
from typing import Any, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import JumpThreshold
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException, ShutdownException, \
    SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

from semantic_vtr.errors import printable

__all__ = ['GuardedCallbacks', 'declare_config', 'odometry_callback',
           'subscribe_image', 'sensor_qos',
           'reliable_qos', 'latched_qos',
           'NodeThreads', 'run_node']

C = TypeVar('C')

_LOG_EVERY_S = 2.0  # a callback that keeps failing is logged at most this often


class _Guard:
    """A (message-only, or timer) callback whose exceptions are caught: the message it could
    not handle is dropped (counted in ``failed``, and logged at most every ``_LOG_EVERY_S``
    naming the topic and the error), then ``on_error``; ``calls`` counts every call."""

    def __init__(self, node: Node, what: str, callback: Callable[..., Any],
                 on_error: Callable[[], None]) -> None:
        self.node, self.what, self.callback, self.on_error = node, what, callback, on_error
        self.calls = 0
        self.failed = 0
        self._logged_at = -math.inf
        self._unlogged = 0

    def __call__(self, *args: Any) -> Any:
        self.calls += 1
        try:
            return self.callback(*args)
        except Exception as err:  # noqa: BLE001 (the node outlives any one message)
            self.failed += 1
            self._unlogged += 1
            now = time.monotonic()
            if now - self._logged_at >= _LOG_EVERY_S:
                more = f' ({self._unlogged} since the last report)' if self._unlogged > 1 else ''
                self.node.get_logger().error(printable(
                    f'{self.what}: dropped{more}: {type(err).__name__}: {err}'))
                self._logged_at, self._unlogged = now, 0
            self.on_error()
            return None


class GuardedCallbacks:
    """Mixed into a node class before ``Node`` (or ``LifecycleNode``): every subscription
    callback, timer, guard condition and clock step callback it creates is wrapped so that an
    exception drops that message (or that tick) with a throttled error line naming the topic,
    instead of ending the executor's spin and with it the node -- a malformed or latched bad
    message cannot kill or crash-loop it. The messages' own checks (``conversions``,
    ``core/schemas``) say what is wrong; this is the net under them. :meth:`on_callback_error`
    is the node's fail-safe after such a drop (the follower publishes a zero velocity).

    Its publishers are made without rclpy's default event callbacks (unless given others):
    two event handlers per publisher that rclpy's executor goes through at every wake of the
    node -- 0.61 against 0.41 ms of Python per message received by a node of 15 publishers and
    5 subscriptions (docs/benchmarks.md, session 27). What they report, a subscription of
    incompatible QoS or type, the subscription's own side reports (ours, and by default
    rclcpp's, RViz's, ``ros2 topic echo``'s); the subscriptions keep theirs."""

    def create_publisher(self, msg_type: Any, topic: str, qos_profile: Any,
                         **kwargs: Any) -> Any:
        kwargs.setdefault('event_callbacks', PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(  # type: ignore[misc]
            msg_type, topic, qos_profile, **kwargs)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[..., Any],
                            *args: Any, **kwargs: Any) -> Any:
        what = f'{topic} ({getattr(msg_type, "__name__", msg_type)})'
        guard = _Guard(self, what, callback, self.on_callback_error)  # type: ignore[arg-type]
        return super().create_subscription(  # type: ignore[misc]
            msg_type, topic, guard, *args, **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Callable[..., Any],
                     *args: Any, **kwargs: Any) -> Any:
        what = f'timer {getattr(callback, "__name__", "")}'
        guard = _Guard(self, what, callback, self.on_callback_error)  # type: ignore[arg-type]
        return super().create_timer(  # type: ignore[misc]
            timer_period_sec, guard, *args, **kwargs)

    def create_guard_condition(self, callback: Callable[..., Any], *args: Any,
                               **kwargs: Any) -> Any:
        what = 'guard condition ' + getattr(callback, '__name__', '')
        guard = _Guard(self, what, callback, self.on_callback_error)  # type: ignore[arg-type]
        return super().create_guard_condition(guard, *args, **kwargs)  # type: ignore[misc]

    def create_clock_step_callback(self, callback: Callable[[Any], None]) -> Any:
        """``callback(jump)`` at each forward step of the node's clock (simulated time: each
        ``/clock`` message; the system clock makes none), guarded as the others; keep the
        handle it returns (the callback goes with it)."""
        what = 'clock step ' + getattr(callback, '__name__', '')
        guard = _Guard(self, what, callback, self.on_callback_error)  # type: ignore[arg-type]
        return self.get_clock().create_jump_callback(  # type: ignore[attr-defined]
            JumpThreshold(min_forward=Duration(nanoseconds=1), min_backward=None,
                          on_clock_change=False), post_callback=guard)

    def on_callback_error(self) -> None:
        """After a dropped message or tick (default: nothing more)."""


def subscribe_image(node: Node, transport: str, callback: Callable[[Any], None], qos: Any,
                    callback_group: Any = None) -> list[Any]:
    """The camera subscription(s) of ``image_transport``: ``raw`` (``camera/image_raw``),
    ``compressed`` (``camera/image_raw/compressed``) or ``auto``: both, and the first topic to
    deliver an image is used from then on (the other subscription is destroyed, logged)."""
    from sensor_msgs.msg import CompressedImage, Image
    topics = {'raw': (Image, 'camera/image_raw'),
              'compressed': (CompressedImage, 'camera/image_raw/compressed')}
    kinds = ('raw', 'compressed') if transport == 'auto' else (transport,)
    subs: dict[str, Any] = {}
    chosen: list[str] = []

    def on(kind: str) -> Callable[[Any], None]:
        def cb(msg: Any) -> None:
            if transport == 'auto' and not chosen:
                chosen.append(kind)
                for other in [k for k in subs if k != kind]:
                    node.destroy_subscription(subs.pop(other))
                name = node.resolve_topic_name(topics[kind][1])
                node.get_logger().info(f'images arrive on {name}: using it')
            if not chosen or chosen[0] == kind:
                callback(msg)
        return cb
    for kind in kinds:
        cls, topic = topics[kind]
        subs[kind] = node.create_subscription(cls, topic, on(kind), qos,
                                              callback_group=callback_group)
    return list(subs.values())


def odometry_callback(node: Node, add: Callable[[int, float, float, float], bool]
                      ) -> Callable[[Any], None]:
    """An ``odom`` (nav_msgs/Odometry) subscription's callback: the base's planar pose at the
    message's stamp into ``add(stamp_ns, x, y, yaw)`` (a stage's ``on_odometry``), a sample it
    drops (non-finite, out of order) logged, throttled."""
    from semantic_vtr import conversions as cv

    def on_odom(msg: Any) -> None:
        if not add(cv.stamp_to_ns(msg.header.stamp), *cv.planar_pose(msg.pose.pose)):
            node.get_logger().warning('odometry dropped: non-finite or out of order',
                                      throttle_duration_sec=5.0)
    return on_odom


def declare_config(node: Node, cls: type[C], on_change: Callable[[C], None] | None = None
                   ) -> C:
    """Declare the parameters of config class ``cls`` (:mod:`semantic_vtr.core.params`: the
    description with its unit, the range, read-only unless the field is ``live``) and return
    the config of their values (ConfigError naming a bad one). Live parameters set while the
    node runs are checked against the whole config (a refused set says why) and passed to
    ``on_change`` as the new config; read-only ones are refused by rclpy with the reason."""
    from semantic_vtr.core.params import config_from, param_specs
    from semantic_vtr.errors import ConfigError
    specs = param_specs(cls)
    values = {}
    for s in specs:
        p = s.param
        desc = ParameterDescriptor(description=p.text(), read_only=not p.live)
        if p.range is not None and s.kind is float:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(p.range[0]), to_value=float(p.range[1]), step=0.0)]
        elif p.range is not None and s.kind is int:
            desc.integer_range = [IntegerRange(from_value=int(p.range[0]),
                                               to_value=int(p.range[1]), step=1)]
        if p.choices:
            desc.additional_constraints = f"one of: {', '.join(p.choices)}"
        values[s.name] = node.declare_parameter(s.name, s.default, desc).value
    try:
        config = config_from(cls, values)
    except ValueError as err:
        raise ConfigError(f'{node.get_name()}: {err}') from err
    live = {s.name for s in specs if s.param.live}
    if live and on_change is not None:
        _LiveConfig(node, cls, config, live, on_change)
    return config


class _LiveConfig:
    """Checks and applies live parameter sets to a node's config."""

    def __init__(self, node: Node, cls: type, config: Any, names: set[str],
                 on_change: Callable[[Any], None]) -> None:
        self.cls, self.config, self.names, self.on_change = cls, config, names, on_change
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._apply)

    def _values(self, params: list[Parameter]) -> dict[str, Any]:
        return {p.name: p.value for p in params if p.name in self.names}

    def _check(self, params: list[Parameter]) -> SetParametersResult:
        from semantic_vtr.core.params import config_from
        mine = self._values(params)
        if mine:
            try:
                config_from(self.cls, mine, base=self.config)
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply(self, params: list[Parameter]) -> None:
        from semantic_vtr.core.params import config_from
        mine = self._values(params)
        if mine:
            self.config = config_from(self.cls, mine, base=self.config)
            self.on_change(self.config)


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


def apply_niceness(node: Node) -> None:
    """Run the calling thread (the one that spins ``node``) at least at the node's
    ``niceness`` parameter, where it declares one (Linux, which schedules threads by their
    niceness; elsewhere the process's launcher: ``nice``). Only ever raised, which needs no
    privilege; where it cannot be, a warning and the thread as it was."""
    if not node.has_parameter('niceness') or not sys.platform.startswith('linux'):
        return
    want = int(node.get_parameter('niceness').value)
    tid = threading.get_native_id()
    try:
        if want > os.getpriority(os.PRIO_PROCESS, tid):
            os.setpriority(os.PRIO_PROCESS, tid, want)
    except OSError as err:
        node.get_logger().warning(f'niceness {want} not set: {err}')


def _thread_cpu_s(native_id: int) -> float | None:
    """User + system CPU time of one of this process's threads [s] (None where unknown)."""
    try:
        with open(f'/proc/self/task/{native_id}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    tick = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100
    return (int(fields[11]) + int(fields[12])) / tick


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
        apply_niceness(node)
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

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time each node's thread used so far [s], with the threads named after the node
        (``<node>_<i>``: the detector's inference threads) (Linux; empty elsewhere)."""
        out: dict[str, float] = {}
        names = {t.name[len('spin_'):] for t in self._threads}
        for thread in threading.enumerate():
            name = thread.name[len('spin_'):] if thread in self._threads else \
                thread.name.rsplit('_', 1)[0]
            if name in names and thread.native_id is not None:
                used = _thread_cpu_s(thread.native_id)
                if used is not None:
                    out[name] = out.get(name, 0.0) + used
        return out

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


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f'signal {signum}')


def init_owning_signals(args: list[str] | None = None) -> None:
    """``rclpy.init`` without rclpy's signal handlers, for a process whose main thread waits
    in Python and cleans up itself: SIGINT and SIGTERM, where no Python handler is set (also
    where they were inherited ignored), raise KeyboardInterrupt in the main thread. The nodes
    are then destroyed -- a teach map written, the follower's zero velocity sent -- before
    the context is shut down: rclpy's handler shuts the context down from a thread of its own
    while the main thread destroys the nodes, and one such destroy_node crashed the process
    (SIGSEGV in the type-description service's destroy, a CI run of test_node_threads)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    if threading.current_thread() is not threading.main_thread():
        return
    # over SIG_IGN too, as rclpy's own handler would be: a node started by a shell's
    # background job inherits SIGINT ignored, and ros2 launch stops its nodes with SIGINT
    unset = (signal.SIG_DFL, signal.SIG_IGN, None)
    if signal.getsignal(signal.SIGINT) in unset:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGTERM) in unset:
        signal.signal(signal.SIGTERM, _interrupt)


def run_node(factory: Callable[[], Node | Sequence[Node]], args: list[str] | None = None) -> None:
    """The Jazzy ``main()`` body: init, spin until Ctrl-C or shutdown, clean up; exit 1 when
    the nodes cannot be made or a callback failed.

    The nodes spin on threads of their own while the main thread waits in Python, so that
    Ctrl-C's KeyboardInterrupt is raised at once: a main thread in ``rclpy.spin`` blocks in
    rcl's wait, which only rclpy's signal guard condition wakes -- once, under load, that
    wake was lost and the detector ran on until a second SIGINT."""
    from semantic_vtr.errors import SemanticVtrError
    init_owning_signals(args)
    nodes: list[Node] = []
    threads: NodeThreads | None = None
    try:
        try:
            made = factory()
        except SemanticVtrError as err:  # bad parameters, a missing map or bag: say so, exit 1
            rclpy.logging.get_logger('semantic_vtr').fatal(str(err))
            raise SystemExit(1) from err
        nodes = list(made) if isinstance(made, Sequence) else [made]
        threads = NodeThreads(nodes).start()
        threads.wait()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if threads is not None:
            threads.shutdown(timeout_s=2.0)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    if threads is not None and threads.errors:
        raise SystemExit(1)  # the failed callback is logged by its thread
