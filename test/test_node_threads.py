"""Several nodes in one process, each on its own executor thread (the bringup's way of running
the graph): a slow node never holds back another, and a failing callback is reported."""
from __future__ import annotations

import time

import pytest
from rclpy.node import Node
from std_msgs.msg import Int32

from semantic_vtr.nodes.common import NodeThreads, reliable_qos
from semantic_vtr.testing import GraphRunner, TopicCollector


def test_a_slow_node_does_not_hold_back_the_others(ros_context):
    slow_calls = []
    with GraphRunner(ros_context, threaded=True) as runner:
        talker = runner.add(Node('talker', context=ros_context))
        pub = talker.create_publisher(Int32, 'numbers', reliable_qos(100))
        slow = runner.add(Node('slow_listener', context=ros_context))
        slow.create_subscription(Int32, 'numbers',
                                 lambda m: (slow_calls.append(m.data), time.sleep(1.0)),
                                 reliable_qos(100))
        fast = runner.add(TopicCollector({'numbers': 'std_msgs/msg/Int32'}, context=ros_context))
        assert runner.spin_until(lambda: pub.get_subscription_count() == 2, 10.0)
        for i in range(40):
            pub.publish(Int32(data=i))
            time.sleep(0.01)
        # every message reaches the fast listener while the slow one is still on its first
        assert runner.spin_until(lambda: fast.count() == 40, 5.0)
        assert len(slow_calls) <= 2


def test_a_failing_callback_is_reported_with_its_node(ros_context):
    with GraphRunner(ros_context, threaded=True) as runner:
        bad = runner.add(Node('bad_node', context=ros_context))

        def fail() -> None:
            raise ValueError('broken on purpose')
        bad.create_timer(0.05, fail)
        with pytest.raises(RuntimeError, match='bad_node.*broken on purpose'):
            runner.spin_until(lambda: False, 5.0)


def test_shutdown_ends_every_thread(ros_context):
    nodes = [Node(f'idle_{i}', context=ros_context) for i in range(3)]
    threads = NodeThreads(nodes, ros_context).start()
    time.sleep(0.2)
    assert threads.alive()
    threads.shutdown(timeout_s=5.0)
    assert not threads.alive() and not threads.errors
    for n in nodes:
        n.destroy_node()


def test_a_node_with_a_niceness_parameter_spins_at_it(ros_context):
    """The detector's ``niceness`` (config/detector.yaml): the thread spinning it yields the
    CPU to the others (SLAM, the follower); a node without the parameter spins as it was."""
    import os
    import threading
    from rclpy.parameter import Parameter
    seen: dict[str, int] = {}

    def probe(node: Node) -> None:
        node.create_timer(0.01, lambda: seen.setdefault(
            node.get_name(), os.getpriority(os.PRIO_PROCESS, threading.get_native_id())))
    nice = Node('nice', context=ros_context, parameter_overrides=[Parameter('niceness', value=7)],
                automatically_declare_parameters_from_overrides=True)
    plain = Node('plain', context=ros_context)
    for n in (nice, plain):
        probe(n)
    base = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    threads = NodeThreads([nice, plain], ros_context).start()
    try:
        deadline = time.monotonic() + 5.0
        while len(seen) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        threads.shutdown(timeout_s=2.0)
        nice.destroy_node()
        plain.destroy_node()
    assert seen == {'nice': max(7, base), 'plain': base}


def test_a_nodes_cpu_time_counts_the_threads_named_after_it(ros_context):
    """cpu_seconds: each node's spinning thread plus the threads named ``<node>_<i>`` (the
    detector's inference threads, which its thread starts), not another node's."""
    import threading
    stop = threading.Event()

    def burn() -> None:
        while not stop.is_set():
            sum(i * i for i in range(1000))
    helper = threading.Thread(target=burn, name='busy_0', daemon=True)
    busy, idle = Node('busy', context=ros_context), Node('idle', context=ros_context)
    threads = NodeThreads([busy, idle], ros_context).start()
    helper.start()
    try:
        time.sleep(0.6)
        cpu = threads.cpu_seconds()
    finally:
        stop.set()
        helper.join()
        threads.shutdown(timeout_s=2.0)
        busy.destroy_node()
        idle.destroy_node()
    assert set(cpu) == {'busy', 'idle'} and cpu['busy'] >= 0.2 > cpu['idle'], cpu


# a node's main() as ``ros2 run`` starts it (run_node), in a process of its own: an idle
# node, or one whose timer fails. run_node installs none of rclpy's signal handlers, so no
# guard condition wakes its wait on SIGINT (the lost wake seen once under load). SIGINT as
# the process finds it: ``python`` (Python's handler, as from a terminal) or ``ignored`` (as
# a shell's background job, ``make test &``, hands it to its children; rclpy's handler took
# it over, and so must run_node)
_MAIN = '''
import signal, sys
signal.signal(signal.SIGINT, signal.SIG_IGN if sys.argv[1] == 'ignored' else
              signal.default_int_handler)
from rclpy.node import Node
from semantic_vtr.nodes.common import run_node

def make():
    node = Node('main_under_test')
    if sys.argv[2] == 'fail':
        node.create_timer(0.05, lambda: 1 / 0)
    print('up', flush=True)
    return node

run_node(make)
'''


def _main(how: str, node: str, env: dict[str, str]):
    import subprocess
    import sys
    # faulthandler: a SIGABRT dumps every thread's stack (where a main() that does not end
    # is waiting)
    return subprocess.Popen([sys.executable, '-X', 'faulthandler', '-c', _MAIN, how, node],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize('how, signame', [
    ('python', 'SIGINT'), ('ignored', 'SIGINT'), ('python', 'SIGTERM')])
def test_a_nodes_main_ends_at_once_on_sigint_whatever_wakes_its_wait(how, signame):
    """An idle node (nothing ever wakes its executor): SIGINT (or SIGTERM, as ros2 launch
    sends after it) ends its main() within seconds, exit 0, also where SIGINT was inherited
    ignored -- run_node installs none of rclpy's handlers (init_owning_signals): the nodes are
    destroyed before the context shuts down, where once, with rclpy's handler shutting the
    context down from its own thread, destroy_node crashed (SIGSEGV, CI)."""
    import os
    import signal
    import subprocess
    from semantic_vtr.bringup.replay import unique_domain_id
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id())}
    proc = _main(how, 'idle', env)
    try:
        assert proc.stdout.readline().strip() == 'up'
        time.sleep(1.0)  # spinning, in the executor's wait
        proc.send_signal(getattr(signal, signame))
        try:
            out, _ = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)
            pytest.fail(f'main() still running 15 s after {signame}; its threads:\n' +
                        proc.communicate(timeout=10)[0])
    finally:
        proc.kill()
    assert proc.returncode == 0, out


def test_a_nodes_main_exits_1_when_a_callback_fails():
    import os
    from semantic_vtr.bringup.replay import unique_domain_id
    env = {**os.environ, 'ROS_DOMAIN_ID': str(unique_domain_id())}
    proc = _main('python', 'fail', env)
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 1 and 'ZeroDivisionError' in out, out
