"""``detector``: YOLO-style ONNX detection on camera images (a lifecycle node).

Subscribes ``camera/image_raw`` (sensor_msgs/Image, any supported encoding) or, with
``compressed: true``, ``camera/image_raw/compressed``. Publishes ``detections`` (std_msgs/String
holding the detection JSON, stamped with the image stamp and frame id) and, when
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

from semantic_vtr import conversions as cv
from semantic_vtr.core.detector import (default_model_path, Detector, DetectorConfig,
                                        draw_detections, LAYOUTS, load_class_filter,
                                        load_class_names)
from semantic_vtr.errors import ConversionError, ModelError, SchemaError
from semantic_vtr.nodes.common import declare, reliable_qos, run_node, sensor_qos
from semantic_vtr.share import config_path

__all__ = ['DetectorNode', 'main']


class DetectorNode(LifecycleNode):
    """Thin wrapper: message -> BGR array -> :class:`Detector` -> detection JSON."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('detector', **kwargs)
        declare(self, 'model_path', '', 'ONNX model file (empty: the default YOLOX-Nano path).')
        declare(self, 'layout', 'auto', f'Output layout: {", ".join(LAYOUTS)}.')
        declare(self, 'score_threshold', 0.3, 'Minimum detection score [-].',
                float_range=(0.0, 1.0))
        declare(self, 'nms_iou', 0.45, 'IoU threshold of the class-aware NMS [-].',
                float_range=(0.01, 1.0))
        declare(self, 'num_threads', 1, 'onnxruntime intra-op threads.', int_range=(1, 64))
        declare(self, 'tiles', 0, 'Also detect in this many overlapping square crops (small, far '
                'objects; tiles + 1 inferences per image; 0: the whole image only).',
                int_range=(0, 8))
        declare(self, 'class_names_file', '', 'Class names, one per line (empty: COCO-80).')
        declare(self, 'class_filter_file', '',
                'YAML with the classes to keep (empty: config/indoor_classes.yaml; '
                "'none': keep all).")
        declare(self, 'compressed', False, 'Subscribe camera/image_raw/compressed instead.')
        declare(self, 'publish_debug_image', False, 'Publish detections/image.')
        declare(self, 'autostart', True, 'Configure and activate at start-up.')
        self.detector: Detector | None = None
        self._active = False
        self.processed = 0
        self.dropped = 0
        self._group = MutuallyExclusiveCallbackGroup()
        self._sub: Any = None
        self._pub: Any = None
        self._pub_image: Any = None
        if self.get_parameter('autostart').value:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = {n: self.get_parameter(n).value for n in (
            'model_path', 'layout', 'score_threshold', 'nms_iou', 'num_threads', 'tiles',
            'class_names_file', 'class_filter_file')}
        try:
            names = load_class_names(p['class_names_file'] or config_path('coco80.txt'))
            filt_file = p['class_filter_file'] or str(config_path('indoor_classes.yaml'))
            class_filter = () if filt_file == 'none' else load_class_filter(filt_file)
            self.detector = Detector(DetectorConfig(
                model_path=p['model_path'] or str(default_model_path()), layout=p['layout'],
                score_threshold=p['score_threshold'], nms_iou=p['nms_iou'],
                num_threads=p['num_threads'], class_names=names, class_filter=class_filter,
                tiles=p['tiles']))
        except ModelError as err:
            self.get_logger().error(f'cannot configure the detector: {err}')
            return TransitionCallbackReturn.FAILURE
        self._pub = self.create_publisher(String, 'detections', reliable_qos(10))
        if self.get_parameter('publish_debug_image').value:
            self._pub_image = self.create_publisher(Image, 'detections/image', sensor_qos())
        if self.get_parameter('compressed').value:
            self._sub = self.create_subscription(CompressedImage, 'camera/image_raw/compressed',
                                                 self._on_image, sensor_qos(1),
                                                 callback_group=self._group)
        else:
            self._sub = self.create_subscription(Image, 'camera/image_raw', self._on_image,
                                                 sensor_qos(1), callback_group=self._group)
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
        for entity in (self._sub, self._pub, self._pub_image):
            if entity is not None:
                self.destroy_subscription(entity) if entity is self._sub else \
                    self.destroy_publisher(entity)
        self._sub = self._pub = self._pub_image = None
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
        except (ConversionError, ModelError, SchemaError) as err:
            self.dropped += 1
            self.get_logger().error(f'dropped an image: {err}', throttle_duration_sec=2.0)
            return
        self._pub.publish(cv.detections_to_msg(result))
        if self._pub_image is not None:
            self._pub_image.publish(cv.numpy_to_image(draw_detections(image, result), 'bgr8',
                                                      result.stamp_ns, result.frame_id))
        self.processed += 1


def main(args: list[str] | None = None) -> None:
    run_node(DetectorNode, args)


if __name__ == '__main__':
    main()
