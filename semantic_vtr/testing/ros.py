"""The tests' harness: nodes spun in the caller's thread or each in its own; the private
contexts, the collector and bag replay come from :mod:`semantic_vtr.bringup.replay`."""
from __future__ import annotations

from collections.abc import Callable
import time
from typing import Any

from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from semantic_vtr.bringup.replay import (CollectedMessage, isolated_context, replay_bag,
                                         TopicCollector, unique_domain_id)
from semantic_vtr.nodes.common import NodeThreads

__all__ = ['unique_domain_id', 'isolated_context', 'GraphRunner', 'TopicCollector',
           'CollectedMessage', 'replay_bag']


class GraphRunner:
    """Runs nodes in-process in a private context: on one executor that :meth:`spin_until`
    spins in the caller's thread, or (``threaded``) each node on an executor of its own in a
    thread of its own (:class:`~semantic_vtr.nodes.common.NodeThreads`, as the bringup runs
    them), while :meth:`spin_until` only watches the condition.

    >>> # with isolated_context() as ctx:
    >>> #     runner = GraphRunner(ctx); runner.add(node); runner.spin_until(lambda: ..., 5.0)
    """

    def __init__(self, context: Context, threaded: bool = False) -> None:
        self.context = context
        self.threads = NodeThreads([], context).start() if threaded else None
        self.executor = None if threaded else SingleThreadedExecutor(context=context)
        self.nodes: list[Node] = []

    def add(self, node: Node) -> Node:
        if self.threads is not None:
            self.threads.add(node)
        else:
            assert self.executor is not None
            self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, condition: Callable[[], bool], timeout_s: float,
                   period_s: float = 0.01) -> bool:
        """Spin until ``condition()`` is true (True) or the timeout passes (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return True
            if self.threads is not None:
                if self.threads.errors:
                    name, err = self.threads.errors[0]
                    raise RuntimeError(f'node {name} stopped: {err!r}') from err
                time.sleep(period_s)
            else:
                assert self.executor is not None
                self.executor.spin_once(timeout_sec=period_s)
        return bool(condition())

    def spin_for(self, duration_s: float) -> None:
        self.spin_until(lambda: False, duration_s)

    def close(self) -> None:
        # let running callbacks finish before their nodes go away
        if self.threads is not None:
            self.threads.shutdown(timeout_s=10.0)
        else:
            assert self.executor is not None
            self.executor.shutdown(timeout_sec=10.0)
        for node in reversed(self.nodes):
            node.destroy_node()
        self.nodes.clear()

    def __enter__(self) -> GraphRunner:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
