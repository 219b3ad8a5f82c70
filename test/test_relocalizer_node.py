"""The relocalizer node over DDS: semantic map in, relocalisation, pose and taught path out."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String, UInt32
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
    # its callbacks called here, unspun: each map relocalised before _on_map returns
    node = RelocalizerNode(context=ros_context, parameter_overrides=[
        Parameter('teach_map', value=str(teach.save(tmp_path / 'teach.json'))),
        Parameter('map_relocalisation', value='inline')])
    try:
        objs = tuple(MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in zip(
            case.repeat.ids, case.repeat.labels, case.repeat.positions))
        node._on_map(cv.semantic_map_to_msg(SemanticMapMessage(1, 'slam_map', objs)))
        assert node.result.ok and node.stage.relocalizer.last is not None
        assert node.stage.locate(np.eye(4), 10**12) is not None
        node._on_pose(cv.pose_stamped(np.eye(4), 5_000_000_000, 'slam_map'))
        sent: list[String] = []
        node.pub_result.publish = sent.append
        # slam/map_id: SLAM started map 1; before any live map of it, no pose of the new
        # map's frame is placed with the old map's estimate, and the node says so at once,
        # stamped with the newest stamp it took (it reads no clock: the bringup keeps it off
        # /clock)
        node._on_map_id(UInt32(data=1))
        assert node.stage.slam_map_id == 1 and node.stage.locate(np.eye(4), 10**12) is None
        said = RelocalizationMessage.from_json(sent[-1].data)
        assert said.state == 'NOT_RELOCALISED' and said.stamp_ns == 5_000_000_000
        del node.pub_result.publish
        assert node.stage.relocalizer.last is None and node.stage.result is None
        # the mapper's map of it is empty; the old prior must not survive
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


def test_relocalizer_publishes_rep105_tf_and_metric_outputs(ros_context, tmp_path):
    """With a metric teach map: /tf map -> odom (odometry at the pose's instant, stamped
    transform_tolerance_s ahead) and map -> slam_map, odom -> base_link (publish_odom_tf),
    /tf_static base_link -> camera (publish_camera_tf), vtr/base_pose, vtr/route, vtr/objects
    and vtr/map_markers in metres in map."""
    from nav_msgs.msg import Odometry
    from semantic_vtr.core.frames import camera_in_base, MetricMap
    from semantic_vtr.core.geometry import quat_from_yaw
    from semantic_vtr.core.mount import CameraMount
    from semantic_vtr.standard_msgs import class_colour, transform_matrix as matrix
    case = make_case(np.random.default_rng(9), n_objects=14)
    scale = 0.5  # metres per teach unit
    teach = TeachMap(objects=tuple(MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in zip(
        case.teach.ids, case.teach.labels, case.teach.positions)),
        keyframes=tuple(Keyframe(k, (0.1 * k, 0.0, 0.0)) for k in range(5)), metric_scale=scale)
    path = teach.save(tmp_path / 'teach.json')
    live = SemanticMapMessage(7_000_000_000, 'slam_map', tuple(
        MapObject(int(i), lbl, 0, tuple(p)) for i, lbl, p in zip(
            case.repeat.ids, case.repeat.labels, case.repeat.positions)))
    tf_types = {'/tf': 'tf2_msgs/msg/TFMessage'}
    with GraphRunner(ros_context) as runner:
        runner.add(RelocalizerNode(context=ros_context, parameter_overrides=[
            Parameter('teach_map', value=str(path)), Parameter('publish_odom_tf', value=True),
            Parameter('publish_camera_tf', value=True)]))
        latched = runner.add(TopicCollector({
            '/tf_static': 'tf2_msgs/msg/TFMessage', 'vtr/route': 'nav_msgs/msg/Path',
            'vtr/objects': 'vision_msgs/msg/Detection3DArray',
            'vtr/map_markers': 'visualization_msgs/msg/MarkerArray'},
            context=ros_context, qos=latched_qos()))
        live_out = runner.add(TopicCollector({
            **tf_types, 'vtr/base_pose': 'geometry_msgs/msg/PoseWithCovarianceStamped'},
            context=ros_context, qos=reliable_qos(100)))
        src = runner.add(Node('sources', context=ros_context))
        pub_map = src.create_publisher(String, 'semantic_map', latched_qos())
        pub_pose = src.create_publisher(PoseStamped, 'slam/pose', reliable_qos())
        pub_odom = src.create_publisher(Odometry, 'odom', reliable_qos(50))
        assert runner.spin_until(lambda: pub_odom.get_subscription_count() > 0 and
                                 pub_pose.get_subscription_count() > 0, 5.0)
        for k in range(11):  # the base drives along odom's x at 0.1 m/s, 7.5 s to 8.5 s
            odom = Odometry()
            odom.header = cv.make_header(7_500_000_000 + k * 100_000_000, 'odom')
            odom.pose.pose.position.x = 0.01 * k
            q = quat_from_yaw(0.3)
            odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = q[2], q[3]
            pub_odom.publish(odom)
        pub_map.publish(cv.semantic_map_to_msg(live))
        runner.spin_for(0.5)
        T = np.eye(4)
        T[:3, :3] = camera_in_base(CameraMount())[:3, :3]  # a level camera looking along x
        T[:3, 3] = case.repeat.positions[0]
        pub_pose.publish(cv.pose_stamped(T, 8_000_000_000, 'slam_map'))
        assert runner.spin_until(lambda: live_out.count('vtr/base_pose') >= 1 and
                                 latched.count('vtr/map_markers') >= 1, 10.0)
        runner.spin_for(0.3)
    transforms = [t for m in live_out.on('/tf') for t in m.transforms]
    by_child = {}
    for t in transforms:
        by_child.setdefault((t.header.frame_id, t.child_frame_id), []).append(t)
    assert len(by_child[('odom', 'base_link')]) == 11
    (map_odom,) = by_child[('map', 'odom')]
    assert cv.stamp_to_ns(map_odom.header.stamp) == 8_100_000_000  # + transform_tolerance_s
    assert ('map', 'slam_map') in by_child
    odom_at_pose = by_child[('odom', 'base_link')][5]  # the 8.0 s sample
    assert cv.stamp_to_ns(odom_at_pose.header.stamp) == 8_000_000_000
    base = live_out.on('vtr/base_pose')[0]
    assert base.header.frame_id == 'map'
    T_map_base = matrix(map_odom) @ matrix(odom_at_pose)
    np.testing.assert_allclose(T_map_base[:2, 3], [base.pose.pose.position.x,
                                                   base.pose.pose.position.y], atol=1e-9)
    cov = np.array(base.pose.covariance).reshape(6, 6)
    assert cov[0, 0] > 0 and cov[5, 5] > 0
    # where the relocalisation puts the camera, the base 0.10 m behind it, in metres
    expected = MetricMap(scale).base_pose(case.truth.apply_pose(T))
    np.testing.assert_allclose(T_map_base[:2, 3], expected[:2, 3], atol=0.1)
    (static,) = [t for m in latched.on('/tf_static') for t in m.transforms]
    assert (static.header.frame_id, static.child_frame_id) == ('base_link',
                                                                'camera_optical_frame')
    np.testing.assert_allclose(matrix(static), camera_in_base(CameraMount()), atol=1e-12)
    route = latched.on('vtr/route')[0]
    assert route.header.frame_id == 'map' and len(route.poses) == 5
    objects = latched.on('vtr/objects')[0]
    assert objects.header.frame_id == 'map' and len(objects.detections) == 14
    d0 = objects.detections[0]
    np.testing.assert_allclose([d0.bbox.center.position.x, d0.bbox.center.position.z],
                               [case.teach.positions[0][0] * scale,
                                case.teach.positions[0][2] * scale + 0.45])
    markers = latched.on('vtr/map_markers')[-1].markers
    spheres = [m for m in markers if m.type == m.SPHERE and m.ns == 'teach']
    texts = {m.text.split(' #')[0] for m in markers if m.type == m.TEXT_VIEW_FACING}
    assert len(spheres) == 14 and texts == set(case.teach.labels)
    for m, label in zip(spheres, case.teach.labels):
        assert (m.color.r, m.color.g, m.color.b) == pytest.approx(
            (class_colour(label).r, class_colour(label).g, class_colour(label).b))


def test_relocalizer_node_publishes_a_search_hypothesis_short_of_a_fix(ros_context, tmp_path):
    """Three objects of the teach map seen (the node needs four): no vtr/pose, but the pose the
    estimate gives on vtr/pose_hypothesis, for the search."""
    labels = ['chair', 'tv', 'plant', 'couch', 'bottle', 'clock', 'vase', 'laptop']
    xy = [(0, 0), (4, 0), (0, 3), (5, 4), (2, 6), (-3, 5), (-4, -2), (3, -4)]
    teach = TeachMap(objects=tuple(MapObject(i, lbl, 0, (float(x), float(y), 0.5))
                                   for i, (lbl, (x, y)) in enumerate(zip(labels, xy))),
                     keyframes=tuple(Keyframe(k, (0.1 * k, 0.0, 0.0)) for k in range(5)))
    path = teach.save(tmp_path / 'teach.json')
    yaw, shift = 0.6, np.array([1.0, -2.0])  # teach = R(yaw) @ repeat + shift
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    live = SemanticMapMessage(7_000_000_000, 'slam_map', tuple(
        MapObject(10 + i, labels[i], 0, (*(R.T @ (np.array(xy[i], float) - shift)), 0.5))
        for i in (0, 1, 2)))
    with GraphRunner(ros_context) as runner:
        node = runner.add(RelocalizerNode(context=ros_context, parameter_overrides=[
            Parameter('teach_map', value=str(path))]))
        out = runner.add(TopicCollector({'vtr/pose': 'geometry_msgs/msg/PoseStamped',
                                         'vtr/pose_hypothesis': 'geometry_msgs/msg/PoseStamped'},
                                        context=ros_context, qos=reliable_qos()))
        src = runner.add(Node('mapper_and_slam', context=ros_context))
        pub_map = src.create_publisher(String, 'semantic_map', latched_qos())
        pub_pose = src.create_publisher(PoseStamped, 'slam/pose', reliable_qos())
        pub_map.publish(cv.semantic_map_to_msg(live))
        assert runner.spin_until(lambda: node.result is not None, 10.0)
        assert not node.result.ok and node.result.hypothesis, node.result.reason
        T = np.eye(4)
        T[:2, 3] = (1.0, 1.0)
        assert runner.spin_until(lambda: pub_pose.get_subscription_count() > 0, 5.0)
        pub_pose.publish(cv.pose_stamped(T, 8_000_000_000, 'slam_map'))
        assert runner.spin_until(lambda: out.count('vtr/pose_hypothesis') >= 1, 10.0)
        runner.spin_for(0.2)
    assert out.count('vtr/pose') == 0
    got = out.on('vtr/pose_hypothesis')[0]
    assert got.header.frame_id == 'teach_map'
    p = got.pose.position
    np.testing.assert_allclose([p.x, p.y], R @ np.array([1.0, 1.0]) + shift, atol=1e-6)


def test_the_follower_hears_where_the_teach_map_can_relocalise(ros_context, tmp_path):
    """A metric teach map whose objects stand around the first half of a straight route: the
    relocalizer latches the keyframes it can relocalise from on vtr/teach_path_relocalisable,
    and the path_follower's search trips go to those (a path it cannot read: to any keyframe,
    logged)."""
    from semantic_vtr.core.coverage import route_coverage
    from semantic_vtr.nodes.path_follower import PathFollowerNode
    objects = [('chair', 1.0, 1.5), ('chair', 2.0, -1.5), ('tv', 1.5, 2.5),
               ('potted plant', 0.5, -2.0), ('couch', 2.5, 2.0)]
    teach = TeachMap(objects=tuple(MapObject(i, lbl, 0, (x, y, 0.3))
                                   for i, (lbl, x, y) in enumerate(objects)),
                     keyframes=tuple(Keyframe(k, (0.5 * k, 0.0, 0.45)) for k in range(21)),
                     metric_scale=1.0)
    covered = np.flatnonzero(route_coverage(teach).covered)
    assert 0 < len(covered) < 21
    with GraphRunner(ros_context) as runner:
        runner.add(RelocalizerNode(context=ros_context, parameter_overrides=[
            Parameter('teach_map', value=str(teach.save(tmp_path / 'teach.json')))]))
        latched = runner.add(TopicCollector(
            {'vtr/teach_path_relocalisable': 'nav_msgs/msg/Path'}, context=ros_context,
            qos=latched_qos()))
        follower = runner.add(PathFollowerNode(context=ros_context))
        assert runner.spin_until(lambda: latched.count('vtr/teach_path_relocalisable') >= 1 and
                                 follower.core is not None and
                                 follower.core.trip_targets is not None, 10.0)
        msg = latched.on('vtr/teach_path_relocalisable')[0]
        assert msg.header.frame_id == 'teach_map'
        np.testing.assert_allclose([p.pose.position.x for p in msg.poses], 0.5 * covered)
        assert len(follower.core.trip_targets) == len(covered)
        bad = cv.keyframes_to_path(np.array([[np.nan, 0.0, 0.0]]), np.array([[0, 0, 0, 1.0]]),
                                   [0], 'teach_map')
        follower._on_relocalisable(bad)
        assert follower.core.trip_targets is None
