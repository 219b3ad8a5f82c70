"""The DDS graph in lockstep with the simulator: results that do not depend on the machine.

The nodes are the bringup's (:func:`~semantic_vtr.bringup.graph.build_graph`), each on its own
executor, talking over topics; only who runs their callbacks changes: this thread, in the
graph's order, upstream first. For each camera frame the simulator publishes the odometry
since the last tick, then the frame (image, camera_info, bumper), and the graph settles --
every executor runs what is ready until none has anything left. Rclpy's intra-process delivery
puts a message in its subscribers' queues before ``publish`` returns, so a settled graph has
consumed the frame entirely (SLAM, detector, mapper, relocaliser, the follower's inputs). Then
the odometry since and ``/clock`` advance to each control tick until the next frame; the
follower's timer fires on it, its ``cmd_vel`` reaches the simulator, which drives on with it to
the next tick. (The follower also steps at once on a new pose where its clock has moved since its
last step: here the clock stands at the last tick while a frame is consumed, so the tick at the
frame's instant acts on the pose, as in the in-process loop.)

Within one executor's wait, rclpy takes ready subscriptions in the order the node created them:
each node creates what a frame's processing depends on first (the mapper SLAM's map id before
the poses, the relocaliser the keyframes before the live map), and the stages' own rules do not
depend on arrival order (the relocaliser places a pose with the estimate of an earlier frame's
map). The in-process pipeline (``core/engine``'s :class:`RepeatEngine`) runs the same stages in
the same order: the two agree run for run.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
import time
from typing import Any

from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.subscription import Subscription

from semantic_vtr.bringup.graph import (build_graph, GraphSpec, REPEAT_ORDER, run_over,
                                        summary_of, teach_summary)
from semantic_vtr.bringup.observer import GraphObserver
from semantic_vtr.io.sim_recorder import teach_time_limit_s

__all__ = ['LockstepGraph', 'run_lockstep']


class LockstepGraph:
    """A simulated repeat graph stepped frame by frame from the calling thread."""

    def __init__(self, spec: GraphSpec, context: Context | None = None, world: Any = None,
                 extra: Sequence[Node] = ()) -> None:
        if not spec.lockstep:
            raise ValueError('LockstepGraph needs GraphSpec(lockstep=True)')
        self.spec = spec
        self.nodes = build_graph(spec, context, world)
        self.observer = GraphObserver(context=context)
        # upstream first; the simulator (whose only input is cmd_vel) after the follower, so
        # that one pass in this order runs a frame's or a tick's work from end to end
        order = [self.nodes[n] for n in REPEAT_ORDER if n in self.nodes and
                 n != 'turtlebot_sim'] + [self.observer] + list(extra) + \
            [self.nodes['turtlebot_sim']]
        self.executors: list[SingleThreadedExecutor] = []
        for node in order:
            ex = SingleThreadedExecutor(context=context)
            ex.add_node(node)
            self.executors.append(ex)
        self._resumed = [False] * len(self.executors)  # the last call yielded work
        self._all = order
        # which executors a topic's messages go to: a publish counts a message for each
        self._readers: dict[str, list[int]] = {}
        self._counted: list[set[Subscription]] = [set() for _ in order]
        for i, node in enumerate(order):
            for sub in node.subscriptions:
                # /clock wakes only the nodes whose timers it drives (the follower's control
                # tick); the others take the newest clock with their next frame's callbacks
                if sub.topic_name != '/clock' or list(node.timers):
                    self._readers.setdefault(sub.topic_name, []).append(i)
                    self._counted[i].add(sub)
        for node in order:
            for pub in node.publishers:
                pub.publish = self._marking(pub)  # type: ignore[method-assign]
        # messages published to each executor and not yet taken; whether it must be waited on
        # once more (at first: what discovery delivered, the latched topics; a node with timers
        # after each callback)
        self._pending = [0] * len(self.executors)
        self._check = [True] * len(self.executors)
        self._timed = [bool(list(node.timers)) for node in order]
        self.sim_node: Any = self.nodes['turtlebot_sim']
        self.sim = self.sim_node.start_simulation()  # this thread owns the renderer
        self.tick_ns = int(round(1e9 / self.nodes['path_follower'].config.control_hz)) \
            if 'path_follower' in self.nodes else 0
        self._tick = self.sim.time_ns
        self.callbacks = 0  # executed, in all

    # ------------------------------------------------------------------ stepping
    def _run_one(self, i: int) -> bool:
        """Run one ready callback of executor ``i``; False when nothing is ready. With a zero
        timeout rclpy's generator ends its wait with a timeout after it has yielded work, so a
        timeout right after work is answered by one fresh wait."""
        ex = self.executors[i]
        for _ in range(2 if self._resumed[i] else 1):
            try:
                handler, entity, _ = ex.wait_for_ready_callbacks(timeout_sec=0.0)
            except TimeoutException:
                self._resumed[i] = False
                continue
            self._resumed[i] = True
            if entity in self._counted[i]:  # (what discovery delivered was not counted)
                self._pending[i] = max(0, self._pending[i] - 1)
            handler()
            err = handler.exception()
            if err is not None:
                raise err
            return True
        return False

    def _marking(self, pub: Any) -> Callable[[Any], None]:
        publish, readers = pub.publish, self._readers

        def publish_and_mark(msg: Any) -> None:
            publish(msg)
            for i in readers.get(pub.topic_name, ()):
                self._pending[i] += 1
        return publish_and_mark

    def _drain(self, i: int) -> int:
        """Run executor ``i`` until its messages are taken (and, for a node with timers, until a
        wait finds nothing: a clock message may have made a timer ready); the callbacks run."""
        ran = 0
        while self._pending[i] > 0 or self._check[i]:
            if not self._run_one(i):
                self._pending[i] = 0  # a keep-last queue dropped some: none left
                self._check[i] = False
                break
            ran += 1
            self._check[i] = self._timed[i]
        return ran

    def settle(self, max_callbacks: int = 100000) -> int:
        """Run the executors that were published to, upstream first, until none has a
        message left; the number of callbacks run. (Only executors with messages pending are
        waited on: an rclpy wait costs about half a millisecond of Python.)"""
        done = 0
        while any(self._pending) or any(self._check):
            for i in range(len(self.executors)):
                done += self._drain(i)
            if done > max_callbacks:
                raise RuntimeError(f'the graph did not settle after {done} callbacks')
        self.callbacks += done
        return done

    def step_frame(self) -> Any:
        """One camera frame through the graph and the control ticks until the next; the
        simulator's :class:`~semantic_vtr.sim.simulator.SensorFrame`."""
        sim, node = self.sim, self.sim_node
        node.drive()
        frame = sim.advance_to_next_frame()
        node.publish_odometry()
        self.settle()  # SLAM has the odometry at the frame's instant
        node.publish_frame(frame)
        self.settle()  # the frame consumed: SLAM, detector, mapper, relocaliser, follower
        while self.tick_ns and self._tick < sim.next_frame_ns:
            sim.advance_until(self._tick)
            node.publish_odometry()
            self.settle()  # the follower has it before its tick (it carries its pose with it)
            node.publish_clock(self._tick)
            self.settle()  # the follower's tick and its cmd_vel in the simulator
            self._tick += self.tick_ns
        if not self.tick_ns:
            node.publish_clock(frame.stamp_ns)
            self.settle()
        return frame

    def close(self) -> None:
        for ex in self.executors:
            ex.shutdown(timeout_sec=1.0)
        if self.sim_node._world is None:  # noqa: SLF001 (its own world: free the renderer)
            self.sim.close()
        for n in reversed(self._all):
            n.destroy_node()


def run_lockstep(spec: GraphSpec, timeout_s: float | None = None,
                 context: Context | None = None, log: Callable[[str], None] = print,
                 max_sim_s: float = 150.0) -> dict[str, Any]:
    """The bringup's run of a simulated graph in lockstep (``semantic-vtr repeat --sim
    --lockstep``): until ARRIVED / GAVE_UP (repeat), the route driven (teach), ``max_sim_s``
    of simulated time or ``timeout_s`` of wall time."""
    graph = LockstepGraph(spec, context)
    t0 = time.monotonic()
    sim0 = graph.sim.time_s
    operator = graph.sim_node.teach_operator
    if spec.mode == 'teach' and operator is not None:  # a long route takes longer
        max_sim_s = max(max_sim_s, teach_time_limit_s(operator))
    reason, last_state = 'timeout', ''
    try:
        graph.settle()  # the latched teach path, scale and objects
        while graph.sim.time_s - sim0 < max_sim_s and \
                (timeout_s is None or time.monotonic() - t0 < timeout_s):
            graph.step_frame()
            state = graph.observer.seen.follower_state
            if spec.mode == 'repeat' and state != last_state:
                log(f'[{graph.sim.time_s - sim0:6.1f} s sim] path_follower: {state}')
                last_state = state
            over = run_over(spec, state, graph.sim_node.route_done.is_set())
            if over is not None:
                reason = over
                break
        else:
            reason = 'simulated time limit' if graph.sim.time_s - sim0 >= max_sim_s \
                else 'timeout'
    except KeyboardInterrupt:
        reason = 'interrupted'
    try:
        summary = summary_of(spec, graph.observer.seen, reason, time.monotonic() - t0,
                             graph.sim_node)
        summary['lockstep_callbacks'] = graph.callbacks
    finally:
        graph.close()  # the mapper writes the teach map here in teach mode
    if spec.mode == 'teach':
        summary.update(teach_summary(spec.map_path, graph.sim_node))
    return summary
