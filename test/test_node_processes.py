"""Nodes of the graph in processes of their own (``GraphSpec.own_process``): built as the
bringup builds them, on the same ROS domain, talking over topics; a node that cannot start
raises its error in the bringup's process; one whose process ends is reported by name."""
from __future__ import annotations

import os
import time

import pytest

from semantic_vtr.bringup.graph import GraphSpec
from semantic_vtr.bringup.observer import GraphObserver
from semantic_vtr.bringup.processes import domain_of, NodeProcesses
from semantic_vtr.errors import ConfigError, MapFormatError
from semantic_vtr.nodes.common import NodeThreads


def _wait(cond, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_a_node_in_its_own_process_is_heard_and_reports_what_it_used(ros_context, tmp_path):
    spec = GraphSpec('repeat', str(tmp_path / 'none.json'), own_process=('path_follower',))
    observer = GraphObserver(context=ros_context)
    threads = NodeThreads([observer], ros_context).start()
    procs = NodeProcesses(spec, spec.own_process, domain_of(ros_context)).start()
    try:
        # the follower, with no teach path yet, says so on vtr/status
        assert _wait(lambda: observer.seen.follower_state != '', 60.0)
        assert procs.alive() and not procs.errors
    finally:
        reports = procs.stop()
        threads.shutdown(timeout_s=2.0)
        observer.destroy_node()
    assert set(reports) == {'path_follower'} and 'error' not in reports['path_follower']
    assert procs.cpu_seconds()['path_follower'] >= 0.0
    assert reports['path_follower']['process_cpu_s'] > 0.0
    assert procs.peak_rss_mb()['path_follower'] > 20.0


def test_a_node_that_cannot_start_raises_its_error_in_the_bringup(ros_context, tmp_path):
    spec = GraphSpec('repeat', str(tmp_path / 'missing.json'), own_process=('relocalizer',))
    with pytest.raises(MapFormatError, match='missing.json'):
        NodeProcesses(spec, spec.own_process, domain_of(ros_context)).start()


def test_a_node_whose_process_ends_is_named(ros_context, tmp_path):
    spec = GraphSpec('repeat', str(tmp_path / 'none.json'), own_process=('path_follower',))
    procs = NodeProcesses(spec, spec.own_process, domain_of(ros_context)).start()
    try:
        procs._procs['path_follower'].kill()  # noqa: SLF001 (as the OOM killer would)
        assert _wait(lambda: not procs.alive(), 10.0)
        assert procs.errors and procs.errors[0][0] == 'path_follower', procs.errors
        assert 'exit code -9' in procs.errors[0][1]
    finally:
        procs.stop(timeout_s=2.0)


@pytest.mark.parametrize('kwargs, message', [
    ({'own_process': ('turtlebot_sim',), 'sim_start': 'fwd04'}, 'turtlebot_sim'),
    ({'own_process': ('relocalizer',), 'mode': 'teach'}, 'relocalizer'),
    ({'own_process': ('path_follower',), 'sim_start': 'fwd04', 'lockstep': True},
     'lockstep'),
])
def test_own_process_names_nodes_of_the_graph_that_can_run_apart(tmp_path, kwargs, message):
    kwargs = {'mode': 'repeat', 'map_path': str(tmp_path / 'm.json'), **kwargs}
    with pytest.raises(ConfigError, match=message):
        GraphSpec(**kwargs)


def test_slam_runs_apart_by_default_where_the_graph_runs_free(tmp_path):
    """The bringup's default (DEFAULT_OWN_PROCESS): SLAM in a process of its own in a
    free-running graph, teach or repeat, robot or simulator; every node in one process in
    lockstep or where the spec says so (``--own-process`` with no node); ``--help`` names it."""
    import argparse
    from semantic_vtr.bringup.graph import DEFAULT_OWN_PROCESS
    from semantic_vtr.cli.teach_cmd import add_own_process_argument
    m = str(tmp_path / 'm.json')
    assert DEFAULT_OWN_PROCESS == ('slam_frontend',)
    assert GraphSpec('repeat', m).own_process == DEFAULT_OWN_PROCESS
    assert GraphSpec('teach', m, sim_start='teach').own_process == DEFAULT_OWN_PROCESS
    assert GraphSpec('repeat', m, sim_start='fwd04', lockstep=True).own_process == ()
    assert GraphSpec('repeat', m, own_process=()).own_process == ()
    parser = argparse.ArgumentParser()
    add_own_process_argument(parser)
    assert parser.parse_args([]).own_process is None
    assert parser.parse_args(['--own-process']).own_process == []
    assert all(n in parser.format_help() for n in DEFAULT_OWN_PROCESS)


def test_the_real_time_benchmarks_graph_process_is_stopped_over_a_pipe_and_a_kill_is_named():
    """bench repeat --graph --rtf: the graph's process hears stop on a pipe and answers with
    its summary; one killed (the OOM killer) is named with its exit code at once, and
    saying stop to it then does not hang (a multiprocessing.Event's lock could stay held)."""
    import multiprocessing as mp
    import signal
    import sys
    from pathlib import Path
    from semantic_vtr.bench.graph_repeat import _send_stop, _summary_of
    sys.path.insert(0, str(Path(__file__).parent))  # the child imports pipe_child by name
    from pipe_child import wait_for_stop
    spawn = mp.get_context('spawn')
    for kill in (False, True):
        conn, theirs = spawn.Pipe()
        child = spawn.Process(target=wait_for_stop, args=(theirs,))
        child.start()
        theirs.close()
        try:
            if kill:
                time.sleep(0.5)
                os.kill(child.pid, signal.SIGKILL)
                child.join(10.0)
                t0 = time.monotonic()
                _send_stop(conn)
                with pytest.raises(RuntimeError, match='exit code -9'):
                    _summary_of(conn, child, 30.0)
                assert time.monotonic() - t0 < 5.0
            else:
                _send_stop(conn)
                assert _summary_of(conn, child, 30.0) == {'graph': {'stopped': True}}
        finally:
            child.join(10.0)
            conn.close()


def test_camera_images_reach_a_node_in_its_own_process():
    """The bringup's process prepared as `semantic-vtr teach|repeat` prepares it (the Fast DDS
    profile for large data, before rclpy.init): 640x360 bgr8 images, larger than Fast DDS's
    default shared-memory segment, reach a node apart (without it, over UDP, most were lost:
    a live teach run with SLAM apart kept 3 keyframes of 50)."""
    import subprocess
    import sys
    from pathlib import Path
    from semantic_vtr.bringup.processes import PROFILE_VARIABLE
    from semantic_vtr.bringup.replay import unique_domain_id
    from semantic_vtr.core.detector import default_model_path
    model = default_model_path()
    if not model.is_file():
        pytest.skip(f'detector model {model} not present (../shared/models)')
    env = {k: v for k, v in os.environ.items() if k != PROFILE_VARIABLE}
    env['ROS_DOMAIN_ID'] = str(unique_domain_id())
    child = Path(__file__).parent / 'images_apart_child.py'
    out = subprocess.run([sys.executable, str(child), str(model), '20'], env=env,
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr[-2000:]
    assert int(out.stdout.split()[-1]) >= 18, out.stdout + out.stderr[-2000:]
