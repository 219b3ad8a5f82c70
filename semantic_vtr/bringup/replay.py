"""Nodes in-process on a private rclpy context with its own ROS domain, and bag replay into
them: what the demo, the benchmarks and the tests use to run a piece of the graph."""
from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
import contextlib
from dataclasses import dataclass
import itertools
import os
import random
import threading
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from semantic_vtr.io.bag import msg_class
from semantic_vtr.nodes.common import NodeThreads

__all__ = ['unique_domain_id', 'isolated_context', 'TopicCollector', 'CollectedMessage',
           'replay_bag']

# Domain ids 1..200 (Fast DDS maps each to its own UDP ports). Start at a random point per
# process and step per call so that parallel runs and consecutive uses never share one.
_DOMAIN_COUNTER = itertools.count(random.SystemRandom().randrange(200))


def unique_domain_id() -> int:
    return 1 + (next(_DOMAIN_COUNTER) + os.getpid()) % 200


@contextlib.contextmanager
def isolated_context(domain_id: int | None = None) -> Iterator[Context]:
    """A fresh rclpy :class:`Context` on its own ROS domain, shut down on exit."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id() if domain_id is None else domain_id)
    try:
        yield context
    finally:
        context.try_shutdown()


@dataclass(frozen=True)
class CollectedMessage:
    topic: str
    received_ns: int  # monotonic clock at reception
    msg: Any  # rclpy message, or bytes when raw


class TopicCollector(Node):
    """Subscribes to topics and keeps everything that arrives (thread-safe)."""

    def __init__(self, topics: dict[str, str], raw: bool = False,
                 qos: QoSProfile | None = None, **kwargs: Any) -> None:
        super().__init__(f'collector_{os.getpid()}_{id(self) % 100000}', **kwargs)
        self._lock = threading.Lock()
        self.messages: list[CollectedMessage] = []
        q = qos or QoSProfile(depth=1000)
        for topic, typename in topics.items():
            self.create_subscription(msg_class(typename), topic,
                                     lambda m, t=topic: self._on(t, m), q, raw=raw)

    def _on(self, topic: str, msg: Any) -> None:
        with self._lock:
            self.messages.append(CollectedMessage(topic, time.monotonic_ns(), msg))

    def on(self, topic: str) -> list[Any]:
        with self._lock:
            return [m.msg for m in self.messages if m.topic == topic]

    def count(self, topic: str | None = None) -> int:
        with self._lock:
            return sum(1 for m in self.messages if topic is None or m.topic == topic)


def replay_bag(bag: str | os.PathLike[str], collect: dict[str, str],
               nodes: Iterable[Callable[[Context], Node]] = (), *, rate: float = 1.0,
               topics: list[str] | None = None, raw: bool = False, timeout_s: float = 60.0,
               settle_s: float = 0.5, collector_qos: QoSProfile | None = None,
               ) -> list[CollectedMessage]:
    """Replay a bag into a graph of nodes (each on an executor thread of its own) and return
    what is published on ``collect`` topics.

    Args:
        bag: the bag to play with :class:`~semantic_vtr.nodes.bag_player.BagPlayer`.
        collect: ``{topic: typename}`` to record.
        nodes: factories ``context -> Node`` for the nodes under test.
        rate: playback rate.
        topics: bag topics to play (None: all).
        raw: collect serialized bytes instead of messages.
        timeout_s: give up after this long.
        settle_s: keep spinning this long after playback ends (late outputs).
    """
    from semantic_vtr.nodes.bag_player import BagPlayer
    with isolated_context() as ctx:
        made: list[Node] = []
        threads = NodeThreads([], ctx).start()
        try:
            collector = TopicCollector(collect, raw=raw, qos=collector_qos, context=ctx)
            made.append(collector)
            threads.add(collector)
            for make in nodes:
                made.append(make(ctx))
                threads.add(made[-1])
            params = [Parameter('bag', value=str(bag)), Parameter('rate', value=float(rate)),
                      Parameter('wait_for_subscribers_s', value=5.0)]
            if topics:
                params.append(Parameter('topics', value=list(topics)))
            player = BagPlayer(context=ctx, parameter_overrides=params)
            made.append(player)
            threads.add(player)
            deadline = time.monotonic() + timeout_s
            while not player.finished.is_set() and time.monotonic() < deadline:
                if threads.errors:
                    name, err = threads.errors[0]
                    raise RuntimeError(f'node {name} stopped: {err!r}') from err
                time.sleep(0.01)
            time.sleep(settle_s)
            return list(collector.messages)
        finally:
            threads.shutdown(timeout_s=10.0)
            for node in reversed(made):
                node.destroy_node()
