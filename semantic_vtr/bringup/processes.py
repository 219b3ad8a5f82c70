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
import time
from typing import Any

from rclpy.context import Context

from semantic_vtr import errors as vtr_errors

__all__ = ['NodeProcesses', 'domain_of', 'use_large_data_profile', 'large_data_profile_set']

# the variable through which Fast DDS reads an XML profile when a process's first
# participant is made (rclpy.init of its first context)
PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'

# how long a node's process may take to start and build its node (imports, model loading) [s]
START_TIMEOUT_S = 120.0


def domain_of(context: Context | None) -> int:
    """The ROS domain of ``context`` (None: rclpy's default context)."""
    from rclpy.utilities import get_default_context
    return (context or get_default_context()).get_domain_id()


def use_large_data_profile() -> None:
    """Camera images between this process and others in shared memory: Fast DDS's default
    segment (512 KB) is smaller than a 640x360 bgr8 image, which then goes over UDP in
    fragments and is mostly lost (``config/fastdds_large_data.xml`` says how much). Sets
    ``config/fastdds_large_data.xml`` as the profile unless one is set already; call it before
    this process's first ``rclpy.init`` -- the node processes started later inherit it."""
    from semantic_vtr.share import config_path
    os.environ.setdefault(PROFILE_VARIABLE, str(config_path('fastdds_large_data.xml')))


def large_data_profile_set() -> bool:
    """Whether this process has a Fast DDS profile (or another RMW than Fast DDS)."""
    rmw = os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    return bool(os.environ.get(PROFILE_VARIABLE)) or not rmw.startswith('rmw_fastrtps')


def _error_of(err: BaseException) -> tuple[str, str]:
    return type(err).__name__, str(err)


def _raise(name: str, kind: str, text: str) -> None:
    """Raise what a node's process reported: this package's error class where it was one."""
    cls = getattr(vtr_errors, kind, None)
    if isinstance(cls, type) and issubclass(cls, vtr_errors.SemanticVtrError):
        raise cls(text)
    raise RuntimeError(f'{name}: {kind}: {text}')


def _node_main(spec: Any, name: str, domain_id: int, parent_pid: int, conn: Any) -> None:
    """A node's process: build node ``name`` of ``spec``, spin it until the parent says stop
    on ``conn`` (or is gone) or its callback fails; report ``ready`` (or the error that kept
    it from starting), then its CPU seconds, peak RSS and error after the node is destroyed
    (a mapper in teach mode has written its map by then)."""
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
        conn.send(('ready', None))
        cpu0 = time.process_time()
        while threads.alive() and os.getppid() == parent_pid and not conn.poll(0.1):
            pass
        report.update(cpu_s=threads.cpu_seconds(), process_cpu_s=time.process_time() - cpu0,
                      peak_rss_mb=peak_rss_mb())
        if threads.errors:
            report['error'] = _error_of(threads.errors[0][1])
        threads.shutdown(timeout_s=2.0)
    except Exception as err:  # noqa: BLE001 (the parent raises it)
        conn.send(('error', _error_of(err)))
        return
    finally:
        if node is not None:
            node.destroy_node()
        ctx.try_shutdown()
    conn.send(('done', report))


class NodeProcesses:
    """The nodes ``names`` of ``spec``, each in a process of its own (``spawn``: nothing of
    this process's rclpy state is inherited), on ``domain_id``; each talks to this process
    over a pipe of its own, so that one killed (the OOM killer) leaves no lock held.

    >>> # procs = NodeProcesses(spec, ['path_follower'], 0).start(); ...; procs.stop()
    """

    def __init__(self, spec: Any, names: Iterable[str], domain_id: int) -> None:
        ctx = mp.get_context('spawn')
        self._conns: dict[str, Any] = {}
        self._procs: dict[str, Any] = {}
        for n in names:
            mine, theirs = ctx.Pipe()
            self._conns[n] = mine
            self._procs[n] = ctx.Process(target=_node_main, name=f'node_{n}',
                                         args=(spec, n, domain_id, os.getpid(), theirs))
        self.reports: dict[str, dict[str, Any]] = {}
        self.errors: list[tuple[str, str]] = []  # (node, what ended it)

    def start(self, timeout_s: float = START_TIMEOUT_S) -> NodeProcesses:
        """Start the processes and wait until each has built its node; a node that cannot be
        built is raised here as it would be in this process (the others are stopped)."""
        for p in self._procs.values():
            p.start()
        try:
            for name in self._conns:
                what = self._take(name, timeout_s)
                if what is None:
                    raise RuntimeError(f'node process {name} did not start within '
                                       f'{timeout_s:.0f} s')
                if what[0] == 'error':
                    _raise(name, *what[1])
        except BaseException:
            self.stop()
            raise
        return self

    def _take(self, name: str, timeout_s: float) -> tuple[str, Any] | None:
        """The next message of ``name``'s process (None: none came, or its pipe closed); a
        report or an error is kept."""
        conn = self._conns[name]
        try:
            if not conn.poll(timeout_s):
                return None
            kind, what = conn.recv()
        except (EOFError, OSError):
            return None
        if kind == 'done':
            self.reports[name] = what
        elif kind == 'error':
            self.errors.append((name, ': '.join(what)))
        return kind, what

    def _await_end(self, name: str, timeout_s: float) -> None:
        """Take ``name``'s messages until its report or error (or none for ``timeout_s``)."""
        while name not in self.reports and name not in {e[0] for e in self.errors} and \
                self._take(name, timeout_s) is not None:
            pass

    def alive(self) -> bool:
        """True while every node's process runs; else :attr:`errors` says which ended, why."""
        dead = [n for n, p in self._procs.items() if not p.is_alive()]
        for n in dead:
            self._await_end(n, 0.2)
            if n not in {e[0] for e in self.errors}:
                why = self.reports.get(n, {}).get('error')
                code = self._procs[n].exitcode
                self.errors.append((n, ': '.join(why) if why else
                                    f'its process ended (exit code {code})'))
        return not dead

    def stop(self, timeout_s: float = 10.0) -> dict[str, dict[str, Any]]:
        """Stop every node (each destroys its node and reports), wait for the processes;
        the reports by node name (``cpu_s``: its executor's threads; ``process_cpu_s``: its
        whole process since the node was built, DDS threads too; ``peak_rss_mb``; ``error``
        where one failed)."""
        for conn in self._conns.values():
            try:
                conn.send(('stop', None))
            except (BrokenPipeError, OSError):
                pass  # it has ended already
        for name, p in self._procs.items():
            if p.pid is None:
                continue
            self._await_end(name, timeout_s)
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

    def process_cpu_seconds(self) -> dict[str, float]:
        """Each stopped node's whole process's CPU seconds since its node was built (its DDS
        threads too)."""
        return {n: r['process_cpu_s'] for n, r in self.reports.items() if 'process_cpu_s' in r}

    def peak_rss_mb(self) -> dict[str, float]:
        """Each stopped node's process's peak RSS [MB]."""
        return {n: r['peak_rss_mb'] for n, r in self.reports.items()
                if r.get('peak_rss_mb') is not None}
