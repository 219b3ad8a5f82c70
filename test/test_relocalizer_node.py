"""The relocalizer node over DDS: semantic map in, relocalisation, pose and taught path out."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from geometry_msgs.msg import PoseStamped

from semantic_vtr import conversions as cv
from semantic_vtr.bench.synthetic_maps import make_case
from semantic_vtr.core.schemas import MapObject, RelocalizationMessage, SemanticMapMessage
from semantic_vtr.core.teach_map import Keyframe, TeachMap
from semantic_vtr.nodes.common import latched_qos, reliable_qos
from semantic_vtr.nodes.relocalizer import RelocalizerNode
from semantic_vtr.testing import GraphRunner, TopicCollector


def test_relocalizer_node(ros_context, tmp_path):
    case = make_case(np.random.default_rng(9), n_objects=14)
    teach = TeachMap(objects=tuple(MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in zip(
        case.teach.ids, case.teach.labels, case.teach.positions)),
        keyframes=tuple(Keyframe(k, (0.1 * k, 0.0, 0.0)) for k in range(5)))
    path = teach.save(tmp_path / 'teach.json')
    live = SemanticMapMessage(7_000_000_000, 'slam_map', tuple(
        MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in zip(
            case.repeat.ids, case.repeat.labels, case.repeat.positions)))
    with GraphRunner(ros_context) as runner:
        node = runner.add(RelocalizerNode(context=ros_context, parameter_overrides=[
            Parameter('teach_map', value=str(path))]))
        latched = runner.add(TopicCollector({'vtr/relocalization': 'std_msgs/msg/String',
                                             'vtr/teach_path': 'nav_msgs/msg/Path',
                                             'vtr/teach_objects': 'geometry_msgs/msg/PoseArray'},
                                            context=ros_context, qos=latched_qos()))
        poses = runner.add(TopicCollector({'vtr/pose': 'geometry_msgs/msg/PoseStamped'},
                                          context=ros_context, qos=reliable_qos()))
        src = runner.add(Node('mapper_and_slam', context=ros_context))
        pub_map = src.create_publisher(String, 'semantic_map', latched_qos())
        pub_pose = src.create_publisher(PoseStamped, 'slam/pose', reliable_qos())
        pub_map.publish(cv.semantic_map_to_msg(live))
        assert runner.spin_until(lambda: latched.count('vtr/relocalization') >= 1 and
                                 latched.count('vtr/teach_path') >= 1 and
                                 latched.count('vtr/teach_objects') >= 1, 10.0)
        T = np.eye(4)
        T[:3, 3] = case.repeat.positions[0]
        assert runner.spin_until(lambda: pub_pose.get_subscription_count() > 0, 5.0)
        pub_pose.publish(cv.pose_stamped(T, 8_000_000_000, 'slam_map'))
        assert runner.spin_until(lambda: poses.count() >= 1, 10.0)
        # malformed input is dropped, nothing crashes
        pub_map.publish(String(data='{"schema": "semantic_vtr/semantic_map"}'))
        runner.spin_for(0.3)
        assert node.result is not None and node.result.ok
    msg = RelocalizationMessage.from_json(latched.on('vtr/relocalization')[0].data)
    assert msg.state == 'RELOCALISED'
    assert msg.scale == pytest.approx(case.truth.scale, rel=0.05)
    assert len(latched.on('vtr/teach_path')[0].poses) == 5
    objects = latched.on('vtr/teach_objects')[0]  # the teach map's objects, for the follower
    assert objects.header.frame_id == 'teach_map'
    np.testing.assert_allclose(cv.pose_array_to_points(objects), case.teach.positions)
    got = poses.on('vtr/pose')[0]
    assert got.header.frame_id == 'teach_map'
    assert cv.stamp_to_ns(got.header.stamp) == 8_000_000_000
    expected = case.truth.apply(case.repeat.positions[:1])[0]
    p = got.pose.position
    np.testing.assert_allclose([p.x, p.y], expected[:2], atol=0.1 * case.teach_units_per_m)


def test_relocalizer_node_drops_the_prior_on_a_new_slam_map(ros_context, tmp_path):
    case = make_case(np.random.default_rng(9), n_objects=14)
    teach = TeachMap(objects=tuple(MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in zip(
        case.teach.ids, case.teach.labels, case.teach.positions)),
        keyframes=tuple(Keyframe(k, (0.1 * k, 0.0, 0.0)) for k in range(5)))
    node = RelocalizerNode(context=ros_context, parameter_overrides=[
        Parameter('teach_map', value=str(teach.save(tmp_path / 'teach.json')))])
    try:
        objs = tuple(MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in zip(
            case.repeat.ids, case.repeat.labels, case.repeat.positions))
        node._on_map(cv.semantic_map_to_msg(SemanticMapMessage(1, 'slam_map', objs)))
        assert node.result.ok and node.stage.relocalizer.last is not None
        # SLAM started map 1: the mapper's map is empty, the old prior must not survive
        node._on_map(cv.semantic_map_to_msg(SemanticMapMessage(
            2, 'slam_map', (), extras={'slam_map_id': 1, 'scale_source': 'floor'})))
        assert node.stage.slam_map_id == 1 and node.stage.relocalizer.last is None
        assert not node.result.ok
        # an unknown scale source: no scale prior, no crash
        node._on_map(cv.semantic_map_to_msg(SemanticMapMessage(
            3, 'slam_map', objs, metric_scale=0.02,
            extras={'slam_map_id': 1, 'scale_source': 'guess'})))
        assert node.stage.relocalizer.config.expected_scale is None and node.result.ok
        assert 'scale_source' in node.stage.warning
        # slam/keyframes feed the view check
        T = np.eye(4)
        node._on_keyframes(cv.keyframes_to_path(np.array([T[:3, 3]] * 3),
                                                np.array([[0.0, 0.0, 0.0, 1.0]] * 3),
                                                [1, 2, 3], 'slam_map'))
        assert node.stage.keyframes.shape == (3, 4, 4)
        np.testing.assert_allclose(node.stage.keyframes[0], T)
    finally:
        node.destroy_node()
