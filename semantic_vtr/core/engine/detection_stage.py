"""The detection stage: camera images -> detections (the ONNX detector, its class names and the
classes it keeps, as the ``detector`` node and the in-process pipeline make it)."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import os

from semantic_vtr.core.detector import (default_model_path, Detector, DetectorConfig, LAYOUTS,
                                        load_class_filter, load_class_names)
from semantic_vtr.core.params import node_config, param

__all__ = ['DetectionStageConfig', 'make_detector']


@dataclass(frozen=True)
class DetectionStageConfig:
    """``detector``'s parameters."""

    model_path: str = field(default='', metadata=param(
        'ONNX model file (empty: $SEMANTIC_VTR_MODEL, else the YOLOX-Nano of the share '
        'directory).'))
    layout: str = field(default='auto', metadata=param(
        "The model's output layout.", choices=LAYOUTS))
    score_threshold: float = field(default=0.3, metadata=param(
        'Minimum detection score.', '', (0.0, 1.0), live=True))
    nms_iou: float = field(default=0.45, metadata=param(
        'IoU threshold of the class-aware NMS.', '', (0.01, 1.0), live=True))
    num_threads: int = field(default=1, metadata=param(
        'onnxruntime intra-op threads.', '', (1, 64)))
    parallel_inferences: int = field(default=1, metadata=param(
        "How many of an image's tiles + 1 inferences run at once, each on a thread of its own "
        '(onnxruntime releases the GIL; the detections are the same either way; 1: one after '
        'the other). More is faster where the CPU is otherwise idle (the graph in lockstep '
        'sets 2); at real time on 2 cores it cost SLAM latency (docs/benchmarks.md, session '
        '18).', '', (1, 9)))
    niceness: int = field(default=10, metadata=param(
        'Scheduling niceness of the thread that spins the node, at least (Linux nice; 0: as it '
        'was): the CPU goes first to SLAM and the follower, whose latency steers the robot, '
        'while the detections feed the live map that is relocalised every half second.', '',
        (0, 19)))
    tiles: int = field(default=3, metadata=param(
        'Also detect in this many overlapping square crops (small, far objects; tiles + 1 '
        'inferences per image; 0: the whole image only).', '', (0, 8)))
    class_names_file: str = field(default='', metadata=param(
        'Class names, one per line (empty: config/coco80.txt).'))
    class_filter_file: str = field(default='', metadata=param(
        "YAML with the classes to keep (empty: config/indoor_classes.yaml; 'none': keep all)."))
    image_transport: str = field(default='auto', metadata=param(
        'Which camera topic: camera/image_raw (raw), camera/image_raw/compressed (compressed), '
        'or auto: both subscribed, the first to deliver an image is used.',
        choices=('auto', 'raw', 'compressed')))
    publish_debug_image: bool = field(default=False, metadata=param(
        'Publish detections/image (the boxes drawn on the image).'))
    autostart: bool = field(default=True, metadata=param(
        'Configure and activate the lifecycle node at start-up.'))

    def detector_config(self) -> DetectorConfig:
        """The detector's settings (ModelError when a file cannot be read)."""
        from semantic_vtr.share import config_path
        names = load_class_names(self.class_names_file or config_path('coco80.txt'))
        filt_file = self.class_filter_file or str(config_path('indoor_classes.yaml'))
        return DetectorConfig(
            model_path=self.model_path or str(default_model_path()), layout=self.layout,
            score_threshold=self.score_threshold, nms_iou=self.nms_iou,
            num_threads=self.num_threads, class_names=names,
            class_filter=() if filt_file == 'none' else load_class_filter(filt_file),
            tiles=self.tiles, parallel_inferences=self.parallel_inferences)

    def live(self, detector: Detector) -> None:
        """Apply the live parameters to a running detector."""
        detector.config = replace(detector.config, score_threshold=self.score_threshold,
                                  nms_iou=self.nms_iou)


def make_detector(params_file: str | os.PathLike[str] | None = None,
                  **overrides: object) -> Detector:
    """The detector as the ``detector`` node makes it: its parameters from
    ``config/detector.yaml`` (or ``params_file``) with ``overrides`` (``model_path``, ``tiles``,
    ...), so that whatever detects in process (offline teach, the in-process repeat, the
    benchmarks) detects as the graph does. ConfigError for a parameter gone wrong."""
    return Detector(node_config(DetectionStageConfig, 'detector', overrides,
                                params_file).detector_config())
