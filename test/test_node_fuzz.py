"""Every node survives every malformed message over DDS, and the follower stops on each bad
pose or relocalisation.

Each node is spun alone; a publisher on each of its subscriptions, with that subscription's QoS,
sends :mod:`malformed`'s messages one at a time, and the test waits until the node's callback
has taken each. A callback that raised would end the node's spin (here: the test); the nodes'
guard (``nodes/common.GuardedCallbacks``) would catch it, so the test also demands that the
guard caught nothing: every message was dropped by the message checks themselves, with a log
line that says what was wrong.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path as FilePath
import sys
import time
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Path
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, String

from semantic_vtr import conversions as cv
from semantic_vtr.core.detector import default_model_path
from semantic_vtr.core.follower import FollowerState
from semantic_vtr.core.schemas import (MAX_DOCUMENT_BYTES, RelocalizationMessage,
                                       SemanticMapMessage)
from semantic_vtr.errors import SchemaError

sys.path.insert(0, str(FilePath(__file__).parent))
from malformed import json_documents, malformed  # noqa: E402
from test_engine import camera_at, teach_map  # noqa: E402 (the engine tests' map and route)

def _make(name: str, ctx: Any, tmp_path: Any) -> Node:
    """A node as the bringup makes it (its YAML defaults), for the fuzz."""
    from semantic_vtr.nodes.detector import DetectorNode
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    from semantic_vtr.nodes.relocalizer import RelocalizerNode
    from semantic_vtr.nodes.semantic_mapper import SemanticMapperNode
    from semantic_vtr.nodes.slam_frontend import SlamFrontendNode
    from semantic_vtr.nodes.turtlebot_sim import TurtlebotSim
    compressed = [Parameter('image_transport', value='compressed' if name.endswith('compressed') else 'raw')]
    if name.startswith('slam_frontend'):
        return SlamFrontendNode(context=ctx, parameter_overrides=compressed)
    if name.startswith('detector'):
        model = default_model_path()
        if not model.is_file():
            pytest.skip(f'no detector model at {model}')
        return DetectorNode(context=ctx, parameter_overrides=compressed + [
            Parameter('model_path', value=str(model)),
            Parameter('publish_debug_image', value=True)])
    if name == 'semantic_mapper':
        return SemanticMapperNode(context=ctx)
    if name == 'relocalizer':
        return RelocalizerNode(context=ctx, parameter_overrides=[
            Parameter('teach_map', value=str(teach_map().save(tmp_path / 'teach.json')))])
    if name == 'path_follower':  # its timer slow: the test steps it
        return PathFollowerNode(context=ctx, parameter_overrides=[
            Parameter('control_hz', value=1.0)])
    assert name == 'turtlebot_sim'
    return TurtlebotSim(context=ctx, start_thread=False)


class Fuzz:
    """A node on its own executor and a publisher on each of its subscriptions."""

    def __init__(self, ctx: Any, node: Node) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(node)
        self.source = Node('fuzzer', context=ctx)
        self.subs = {s.topic_name: s for s in node.subscriptions}
        self.pubs = {t: self.source.create_publisher(s.msg_type, t, s.qos_profile)
                     for t, s in self.subs.items()}
        deadline = time.monotonic() + 10.0
        while any(p.get_subscription_count() == 0 for p in self.pubs.values()):
            assert time.monotonic() < deadline, 'the fuzzer did not discover the node'
            self.executor.spin_once(timeout_sec=0.01)
        self.spin(0.2)  # what discovery brings (latched topics) taken first
        self.caught: list[str] = []

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def send(self, topic: str, name: str, msg: Any) -> None:
        """Publish and spin until the node's callback has taken it (a raise ends the test)."""
        topic = topic if topic.startswith('/') else '/' + topic
        guard = self.subs[topic].callback
        calls, failed = guard.calls, guard.failed
        self.pubs[topic].publish(msg)
        deadline = time.monotonic() + 10.0
        while guard.calls == calls:
            assert time.monotonic() < deadline, f'{topic}: {name} was never delivered'
            self.executor.spin_once(timeout_sec=0.01)
        if guard.failed != failed:
            self.caught.append(f'{topic}: {name}')

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        self.source.destroy_node()
        self.node.destroy_node()


NODES = ['slam_frontend', 'slam_frontend compressed', 'detector', 'detector compressed',
         'semantic_mapper', 'relocalizer', 'path_follower', 'turtlebot_sim']


@pytest.mark.parametrize('name', [n for n in NODES if ' ' not in n])
def test_publishers_carry_no_event_handlers_and_subscriptions_theirs(name, ros_context,
                                                                     tmp_path):
    """GuardedCallbacks: no publisher of a node has rclpy's default event handlers (gone
    through at each wake of the node); its subscriptions keep theirs, which say when a
    publisher of incompatible QoS or type appears."""
    node = _make(name, ros_context, tmp_path)
    try:
        assert node.publishers and all(not p.event_handlers for p in node.publishers)
        assert all(len(s.event_handlers) == 2 for s in node.subscriptions)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name', NODES)
def test_every_subscription_survives_every_malformed_message(name, ros_context, tmp_path):
    node = _make(name, ros_context, tmp_path)
    fuzz = Fuzz(ros_context, node)
    sent = 0
    try:
        for topic, sub in fuzz.subs.items():
            if topic == '/clock':
                continue
            for what, msg in malformed(sub.msg_type):
                fuzz.send(topic, what, msg)
                sent += 1
        fuzz.spin(0.1)  # any timer due runs on what it was given
    finally:
        fuzz.close()
    assert sent >= 7 * len(fuzz.subs), f'only {sent} messages for {name}'
    assert not fuzz.caught, f'{name}: {len(fuzz.caught)} of {sent} messages raised in a ' \
        f'callback (caught by the guard, not dropped by a check): {fuzz.caught[:10]}'


def _route() -> Path:
    path = Path()
    for k in range(10):
        path.poses.append(cv.pose_stamped(camera_at(0.3 * k), 0, 'teach_map'))
    return path


GOOD_RELOC = ('{"schema":"semantic_vtr/relocalization","version":1,"header":{"stamp":'
              '{"sec":1,"nanosec":0},"frame_id":"teach_map"},"state":"RELOCALISED",'
              '"scale":1.0,"yaw_rad":0.0,"translation":[0,0,0],"confidence":1.0}')


def _bad_inputs(now_ns: int) -> list[tuple[str, str, Any]]:
    """(topic, name, message): each must stop the follower at its next step."""
    out: list[tuple[str, str, Any]] = []
    for what, msg in malformed(PoseStamped):
        if 'quaternion (0.0, 0.0, 3.0, 4.0)' in what or what in (
                'position 0.0', 'position -1.0', 'position 5e-324'):
            continue  # a quaternion to normalise, or a fine place: not a bad pose
        if not what.startswith('stamp'):
            msg.header.stamp = cv.ns_to_stamp(now_ns)  # the value, not the stamp, is bad
        out.append(('vtr/pose', what, msg))
    for ahead_s in (1.0, 1000.0, -5.0):
        out.append(('vtr/pose', f'stamped {ahead_s} s from now', cv.pose_stamped(
            camera_at(0.0, -0.5), now_ns + int(ahead_s * 1e9), 'teach_map')))
    for what, text in json_documents('semantic_vtr/relocalization'):
        try:
            if RelocalizationMessage.from_json(text).state == 'RELOCALISED':
                continue  # (a valid one: "matches": [] is)
        except SchemaError:
            pass
        out.append(('vtr/relocalization', what, String(data=text)))
    return out


def test_the_follower_stops_on_every_bad_pose_or_relocalisation(ros_context, tmp_path):
    """Driving on a good pose, each bad one (or a bad relocalisation) makes the next step a
    zero velocity; before each, a good pose makes it drive again (or the test would pass on
    a follower that never moves)."""
    node: Any = _make('path_follower', ros_context, tmp_path)
    sent: list[Twist] = []
    publish: Callable[[Twist], None] = node.pub_cmd.publish
    node.pub_cmd.publish = lambda msg: (sent.append(msg), publish(msg))
    fuzz = Fuzz(ros_context, node)
    moving = lambda t: t.linear.x != 0.0 or t.angular.z != 0.0  # noqa: E731
    following = (FollowerState.DRIVING, FollowerState.ALIGNING)  # (not searching)
    stopped_on: list[str] = []
    try:
        fuzz.send('vtr/teach_scale', 'scale', Float64(data=1.0))
        fuzz.send('vtr/teach_path', 'route', _route())
        now = node.get_clock().now().nanoseconds
        for topic, what, msg in _bad_inputs(now):
            fuzz.send('vtr/relocalization', 'good', String(data=GOOD_RELOC))
            fuzz.send('vtr/pose', 'good', cv.pose_stamped(
                camera_at(0.0, -0.5), node.get_clock().now().nanoseconds, 'teach_map'))
            node.tick()
            assert moving(sent[-1]) and node.stage.state in following, \
                f'not following the route on a good pose before {what}: {node.stage.state}'
            if what.endswith(' s from now'):  # from the clock's now, not the loop's start
                ahead_ns = int(float(what.split()[1]) * 1e9)  # (a loaded machine is slow)
                msg.header.stamp = cv.ns_to_stamp(node.get_clock().now().nanoseconds +
                                                  ahead_ns)
            fuzz.send(topic, what, msg)
            node.tick()
            if not moving(sent[-1]):
                stopped_on.append(what)
            else:
                pytest.fail(f'{topic}: {what}: the follower drove on ({sent[-1].linear.x} m/s)')
    finally:
        fuzz.close()
    assert len(stopped_on) >= 100 and not fuzz.caught, fuzz.caught[:10]


def test_documents_beyond_the_size_limit_are_refused_before_parsing():
    huge = dict(json_documents('semantic_vtr/semantic_map', huge=True))['huge']
    assert len(huge) > MAX_DOCUMENT_BYTES
    with pytest.raises(SchemaError, match='bytes'):
        SemanticMapMessage.from_json(huge)
