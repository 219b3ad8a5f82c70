"""The detector node over DDS: an image in, the detection JSON out (stamp and frame kept)."""
from __future__ import annotations

import cv2
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from std_msgs.msg import String

from semantic_vtr import conversions as cv
from semantic_vtr.nodes.common import sensor_qos
from semantic_vtr.nodes.detector import DetectorNode
from semantic_vtr.testing import GraphRunner, TopicCollector


def test_detector_node_publishes_detections(ros_context, shared_dir):
    tum = shared_dir / 'data' / 'tum_fr3_long_office_household' / 'rgb'
    img = cv2.imread(str(sorted(tum.glob('*.png'))[0]))
    model = shared_dir / 'models' / 'yolox_nano' / 'yolox_nano.onnx'
    with GraphRunner(ros_context) as runner:
        node = runner.add(DetectorNode(context=ros_context, parameter_overrides=[
            Parameter('model_path', value=str(model)),
            Parameter('publish_debug_image', value=True)]))
        assert node.detector is not None
        out = runner.add(TopicCollector({'detections': 'std_msgs/msg/String',
                                         'detections/image': 'sensor_msgs/msg/Image'},
                                        context=ros_context, qos=sensor_qos(10)))
        talker = runner.add(Node('camera', context=ros_context))
        pub = talker.create_publisher(Image, 'camera/image_raw', sensor_qos())
        assert runner.spin_until(lambda: pub.get_subscription_count() > 0 and
                                 node._pub.get_subscription_count() > 0, 10.0)
        for k in range(3):  # best-effort camera stream: send a few frames
            pub.publish(cv.numpy_to_image(img, 'bgr8', 5_000_000_000 + k, 'camera_optical_frame'))
            runner.spin_until(lambda: out.count('detections') > k, 3.0)
        assert runner.spin_until(lambda: out.count('detections') >= 1, 10.0)
    doc = cv.msg_to_detections(out.on('detections')[0])
    assert doc.frame_id == 'camera_optical_frame'
    assert 5_000_000_000 <= doc.stamp_ns <= 5_000_000_002
    labels = [d.label for d in doc.detections]
    assert labels.count('chair') >= 2
    assert 'person' not in labels  # the indoor class filter is on by default
    assert all(isinstance(m, String) for m in out.on('detections'))


def test_detector_node_fails_configure_without_model(ros_context, tmp_path):
    node = DetectorNode(context=ros_context, parameter_overrides=[
        Parameter('model_path', value=str(tmp_path / 'none.onnx'))])
    try:
        assert node.detector is None  # on_configure returned FAILURE, nothing crashed
        assert node._subs == []
    finally:
        node.destroy_node()
