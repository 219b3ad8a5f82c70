"""Nodes of a graph in processes of their own, beside the bringup's.

Python runs one thread of a process at a time (the GIL): in one process, a node that answers
in a few milliseconds (the follower) waits while another computes (SLAM, the mapper). A node
named in ``GraphSpec.own_process`` is built by :func:`build_node` in a process of its own, on
the same ROS domain, with the same parameters, and talks to the others over topics as with
``ros2 run``. :class:`NodeProcesses` starts them, says whether they still run, and collects what
each used (its CPU time, its process's peak RSS) when they stop.
"""
from __future__ import annotations

from collections.abc import Iterable
import multiprocessing as mp
import os
import queue
import time
from typing import Any

from rclpy.context import Context

from semantic_vtr import errors as vtr_errors

__all__ = ['NodeProcesses', 'domain_of']

# how long a node's process may take to start and build its node (imports, model loading) [s]
START_TIMEOUT_S = 120.0


def domain_of(context: Context | None) -> int:
    """The ROS domain of ``context`` (None: rclpy's default context)."""
    from rclpy.utilities import get_default_context
    return (context or get_default_context()).get_domain_id()


def _error_of(err: BaseException) -> tuple[str, str]:
    return type(err).__name__, str(err)


def _raise(name: str, kind: str, text: str) -> None:
    """Raise what a node's process reported: this package's error class where it was one."""
    cls = getattr(vtr_errors, kind, None)
    if isinstance(cls, type) and issubclass(cls, vtr_errors.SemanticVtrError):
        raise cls(text)
    raise RuntimeError(f'{name}: {kind}: {text}')


def _node_main(spec: Any, name: str, domain_id: int, parent_pid: int, stop: Any,
               out: Any) -> None:
    """A node's process: build node ``name`` of ``spec``, spin it until ``stop`` is set, its
    callback fails or the parent is gone; report ``ready`` (or the error that kept it from
    starting), then its CPU seconds, peak RSS and error after the node is destroyed (a
    mapper in teach mode has written its map by then)."""
    import rclpy

    from semantic_vtr.bringup.graph import build_node, peak_rss_mb
    from semantic_vtr.nodes.common import NodeThreads
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    report: dict[str, Any] = {'name': name}
    node = None
    try:
        node = build_node(spec, name, ctx)
        threads = NodeThreads([node], ctx).start()
        out.put(('ready', name, None))
        while not stop.is_set() and threads.alive() and os.getppid() == parent_pid:
            stop.wait(0.1)
        report.update(cpu_s=threads.cpu_seconds(), process_cpu_s=time.process_time(),
                      peak_rss_mb=peak_rss_mb())
        if threads.errors:
            report['error'] = _error_of(threads.errors[0][1])
        threads.shutdown(timeout_s=2.0)
    except Exception as err:  # noqa: BLE001 (the parent raises it)
        out.put(('error', name, _error_of(err)))
        return
    finally:
        if node is not None:
            node.destroy_node()
        ctx.try_shutdown()
    out.put(('done', name, report))


class NodeProcesses:
    """The nodes ``names`` of ``spec``, each in a process of its own (``spawn``: nothing of
    this process's rclpy state is inherited), on ``domain_id``.

    >>> # procs = NodeProcesses(spec, ['path_follower'], 0).start(); ...; procs.stop()
    """

    def __init__(self, spec: Any, names: Iterable[str], domain_id: int) -> None:
        self._ctx = mp.get_context('spawn')
        self._stop = self._ctx.Event()
        self._out = self._ctx.Queue()
        self._procs = {n: self._ctx.Process(
            target=_node_main, args=(spec, n, domain_id, os.getpid(), self._stop, self._out),
            name=f'node_{n}') for n in names}
        self.reports: dict[str, dict[str, Any]] = {}
        self.errors: list[tuple[str, str]] = []  # (node, what ended it)

    def start(self, timeout_s: float = START_TIMEOUT_S) -> NodeProcesses:
        """Start the processes and wait until each has built its node; a node that cannot be
        built is raised here as it would be in this process (the others are stopped)."""
        for p in self._procs.values():
            p.start()
        waiting = set(self._procs)
        try:
            while waiting:
                try:
                    kind, name, what = self._out.get(timeout=timeout_s)
                except queue.Empty:
                    raise RuntimeError(f'node process(es) {sorted(waiting)} did not start '
                                       f'within {timeout_s:.0f} s') from None
                if kind == 'error':
                    _raise(name, *what)
                if kind == 'done':  # it ended at once: alive() says why
                    self.reports[name] = what
                waiting.discard(name)
        except BaseException:
            self.stop()
            raise
        return self

    def alive(self) -> bool:
        """True while every node's process runs; else :attr:`errors` says which ended, why."""
        dead = [n for n, p in self._procs.items() if not p.is_alive()]
        if dead:
            while self._take(0.5):
                pass
            for n in dead:
                if n not in {e[0] for e in self.errors}:
                    why = self.reports.get(n, {}).get('error')
                    code = self._procs[n].exitcode
                    self.errors.append((n, ': '.join(why) if why else
                                        f'its process ended (exit code {code})'))
        return not dead

    def _take(self, timeout_s: float) -> bool:
        """One message of the processes into the reports or errors; False when none came."""
        try:
            kind, name, what = self._out.get(timeout=timeout_s)
        except queue.Empty:
            return False
        if kind == 'done':
            self.reports[name] = what
        elif kind == 'error':
            self.errors.append((name, ': '.join(what)))
        return True

    def stop(self, timeout_s: float = 10.0) -> dict[str, dict[str, Any]]:
        """Stop every node (each destroys its node and reports), wait for the processes;
        the reports by node name (``cpu_s``: its executor's threads; ``process_cpu_s``: its
        whole process, DDS threads too; ``peak_rss_mb``; ``error`` where one failed)."""
        self._stop.set()
        started = {n for n, p in self._procs.items() if p.pid is not None}
        while not started <= set(self.reports) | {e[0] for e in self.errors} and \
                self._take(timeout_s):
            pass
        for p in self._procs.values():
            if p.pid is not None:
                p.join(timeout=timeout_s)
                if p.is_alive():
                    p.terminate()
                    p.join(timeout=2.0)
        return self.reports

    def cpu_seconds(self) -> dict[str, float]:
        """The stopped nodes' CPU seconds (their executor threads, as NodeThreads counts)."""
        out: dict[str, float] = {}
        for report in self.reports.values():
            for k, v in report.get('cpu_s', {}).items():
                out[k] = out.get(k, 0.0) + v
        return out

    def peak_rss_mb(self) -> dict[str, float]:
        """Each stopped node's process's peak RSS [MB]."""
        return {n: r['peak_rss_mb'] for n, r in self.reports.items()
                if r.get('peak_rss_mb') is not None}
