"""``detector``: YOLO-style ONNX detection on camera images (a lifecycle node).

Subscribes ``camera/image_raw`` (sensor_msgs/Image, any supported encoding) and/or
``camera/image_raw/compressed`` (``image_transport``: auto takes the first to deliver).
Publishes ``detections`` (std_msgs/String holding the detection JSON, stamped with the image
stamp and frame id; what the mapper reads), ``detections/vision`` (the same boxes as
vision_msgs/Detection2DArray: ``class_id`` the label, ``id`` the index in the JSON) and, when
``publish_debug_image`` is set, ``detections/image`` (bgr8 with boxes and labels).

The ONNX session is opened in ``on_configure`` (FAILURE when the model is missing or unusable);
with ``autostart`` (default) the node configures and activates itself. Images arrive on a
depth-1 sensor-data subscription in their own callback group: the newest frame is processed and a
backlog is dropped.
"""
from __future__ import annotations

from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import String
from vision_msgs.msg import Detection2DArray

from semantic_vtr import conversions as cv, standard_msgs as sm
from semantic_vtr.core.detector import Detector, draw_detections
from semantic_vtr.core.engine import DetectionStageConfig
from semantic_vtr.errors import ConfigError, ConversionError, ModelError, SchemaError
from semantic_vtr.nodes.common import (declare_config, GuardedCallbacks, reliable_qos, run_node,
                                       sensor_qos, subscribe_image)

__all__ = ['DetectorNode', 'main']


class DetectorNode(GuardedCallbacks, LifecycleNode):
    """Thin wrapper: message -> BGR array -> :class:`Detector` -> detection JSON."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('detector', **kwargs)
        self.config: DetectionStageConfig = declare_config(self, DetectionStageConfig,
                                                           self._on_config)
        self.detector: Detector | None = None
        self._active = False
        self.processed = 0
        self.dropped = 0
        self._group = MutuallyExclusiveCallbackGroup()
        self._subs: list[Any] = []
        self._pub: Any = None
        self._pub_vision: Any = None
        self._pub_image: Any = None
        if self.config.autostart:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()

    def _on_config(self, config: DetectionStageConfig) -> None:
        self.config = config
        if self.detector is not None:
            config.live(self.detector)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.detector = Detector(self.config.detector_config())
        except (ModelError, ConfigError) as err:
            self.get_logger().error(f'cannot configure the detector: {err}')
            return TransitionCallbackReturn.FAILURE
        self._pub = self.create_publisher(String, 'detections', reliable_qos(10))
        if self.config.publish_debug_image:
            self._pub_image = self.create_publisher(Image, 'detections/image', sensor_qos())
        self._pub_vision = self.create_publisher(Detection2DArray, 'detections/vision',
                                                 reliable_qos(10))
        self._subs = subscribe_image(self, self.config.image_transport, self._on_image,
                                     sensor_qos(1), self._group)
        d = self.detector
        self.get_logger().info(f'{d.model_name}: layout {d.layout}, input {d.input_hw}, '
                               f'{d.num_classes} classes')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _teardown(self) -> None:
        self._active = False
        for sub in self._subs:
            self.destroy_subscription(sub)  # (a destroyed one again: rclpy returns False)
        for pub in (self._pub, self._pub_vision, self._pub_image):
            if pub is not None:
                self.destroy_publisher(pub)
        self._subs, self._pub = [], None
        self._pub_vision = self._pub_image = None
        self.detector = None

    # ------------------------------------------------------------------ data
    def _on_image(self, msg: Image | CompressedImage) -> None:
        if not self._active or self.detector is None:
            self.dropped += 1
            return
        try:
            image = cv.any_image_to_bgr(msg)
            result = self.detector.detect(image, cv.stamp_to_ns(msg.header.stamp),
                                          msg.header.frame_id)
            out = cv.detections_to_msg(result)
            vision = sm.detections_2d(result)
            debug = None if self._pub_image is None else cv.numpy_to_image(
                draw_detections(image, result), 'bgr8', result.stamp_ns, result.frame_id)
        except (ConversionError, ModelError, SchemaError) as err:
            self.dropped += 1
            self.get_logger().error(f'dropped an image: {err}', throttle_duration_sec=2.0)
            return
        self._pub.publish(out)
        self._pub_vision.publish(vision)
        if debug is not None:
            self._pub_image.publish(debug)
        self.processed += 1


def main(args: list[str] | None = None) -> None:
    run_node(DetectorNode, args)


if __name__ == '__main__':
    main()
