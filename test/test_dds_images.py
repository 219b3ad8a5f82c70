"""Images travel between two nodes over DDS (Fast DDS) with every encoding intact."""
from __future__ import annotations

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Image

from semantic_vtr import conversions as cv
from semantic_vtr.nodes.common import reliable_qos
from semantic_vtr.testing import GraphRunner, TopicCollector

ENCODINGS = ['rgb8', 'bgr8', 'rgba8', 'bgra8', 'mono8', 'mono16', '16UC1', '32FC1']


def make_image(encoding: str, rng: np.random.Generator) -> np.ndarray:
    dtype, ch = cv.IMAGE_ENCODINGS[encoding]
    shape = (48, 64) if ch == 1 else (48, 64, ch)
    if dtype == np.float32:
        return rng.normal(size=shape).astype(np.float32)
    return rng.integers(0, np.iinfo(dtype).max, size=shape, endpoint=True).astype(dtype)


def test_every_encoding_arrives_pixel_identical(ros_context):
    rng = np.random.default_rng(1)
    sent = {enc: make_image(enc, rng) for enc in ENCODINGS}
    with GraphRunner(ros_context) as runner:
        talker = runner.add(Node('image_talker', context=ros_context))
        pub = talker.create_publisher(Image, 'camera/image_raw', reliable_qos(20))
        listener = runner.add(TopicCollector({'camera/image_raw': 'sensor_msgs/msg/Image'},
                                             context=ros_context, qos=reliable_qos(20)))
        assert runner.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
        for i, enc in enumerate(ENCODINGS):
            pub.publish(cv.numpy_to_image(sent[enc], enc, stamp_ns=i + 1, frame_id=enc))
        assert runner.spin_until(lambda: listener.count() == len(ENCODINGS), 10.0)
    got = {m.header.frame_id: m for m in listener.on('camera/image_raw')}
    assert sorted(got) == sorted(ENCODINGS)
    for enc, arr in sent.items():
        back = cv.image_to_numpy(got[enc])
        assert back.dtype == arr.dtype
        np.testing.assert_array_equal(back, arr)
