"""The mapping stage: SLAM poses and tracked points + detections of the same frame -> the live
semantic map, published on a cadence of image stamps (every ``publish_hz``-th of a second of
camera time, so that the relocaliser runs as often whatever the machine's load); in teach mode
also the teach-map file, and its checkpoints on a cadence of image stamps too.

A new SLAM map (another frame) drops the objects, the synchronisation and the metric scale; the
live map says which SLAM map it is in (``extras.slam_map_id``) and where its metric scale came
from (``extras.scale_source``: wheel odometry through SLAM once known, until then the camera's
known height above the floor plane).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.mapper import MapperConfig, SemanticMapper
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.params import group, param
from semantic_vtr.core.schemas import DetectionArray, SemanticMapMessage
from semantic_vtr.core.teach_map import Keyframe, TeachMap

__all__ = ['MappingStageConfig', 'MappingStage']


@dataclass(frozen=True)
class MappingStageConfig:
    """``semantic_mapper``'s parameters."""

    mapper: MapperConfig = field(default_factory=MapperConfig, metadata=group())
    mount: CameraMount = field(default_factory=CameraMount, metadata=group())
    mode: str = field(default='repeat', metadata=param(
        "'teach' writes the teach map (on ~/save_map and at shutdown); 'repeat' only "
        'publishes the live map.', choices=('teach', 'repeat')))
    map_path: str = field(default='teach_map.json', metadata=param(
        'Teach-map file written in teach mode.'))
    publish_hz: float = field(default=2.0, metadata=param(
        'The live map (and so the relocalisation) this often, in camera time.', 'Hz',
        (0.1, 100.0), live=True))
    map_frame_id: str = field(default='slam_map', metadata=param('Frame of the map.'))
    checkpoint_s: float = field(default=5.0, metadata=param(
        'Teach mode: the teach map so far is also written (atomically, marked incomplete) '
        'this often in camera time, so that a killed run loses at most that much (0: only on '
        '~/save_map and at shutdown).', 's', (0.0, 3600.0)))

    @property
    def publish_period_ns(self) -> int:
        return int(round(1e9 / self.publish_hz))


class MappingStage:
    """:class:`~semantic_vtr.core.mapper.SemanticMapper` with the graph's rules around it."""

    def __init__(self, config: MappingStageConfig | None = None,
                 camera: PinholeCamera | None = None) -> None:
        self.config = config or MappingStageConfig()
        self.mapper: SemanticMapper | None = None
        self.camera: PinholeCamera | None = None
        self.keyframes: tuple[Keyframe, ...] = ()
        self.metric_scale: float | None = None  # SLAM's metres per unit (wheel odometry)
        self.slam_map_id = 0
        self._last_checkpoint_ns: int | None = None
        self.detector_model = ''
        self.detector_classes: set[str] = set()
        self._last_publish_ns: int | None = None
        if camera is not None:
            self.set_camera(camera)

    def set_camera(self, camera: PinholeCamera) -> None:
        """The camera's intrinsics (the first one given is kept)."""
        if self.camera is None:
            self.camera = camera
            self.mapper = SemanticMapper(camera, self.config.mapper,
                                         self.config.mount.up_in_camera)

    def set_config(self, config: MappingStageConfig) -> None:
        """Live parameters (the mapper's promotion count, the cadence)."""
        self.config = config
        if self.mapper is not None:
            self.mapper.cfg = config.mapper

    def new_map(self, map_id: int) -> bool:
        """SLAM's map id; a new one drops what was built in the old frame. True if it was new."""
        if map_id == self.slam_map_id:
            return False
        self.slam_map_id = map_id
        self.metric_scale = None
        self._last_publish_ns = None
        if self.mapper is not None:
            self.mapper.reset()
        return True

    def set_metric_scale(self, metres_per_unit: float | None) -> None:
        if metres_per_unit is not None and np.isfinite(metres_per_unit) and metres_per_unit > 0:
            self.metric_scale = float(metres_per_unit)

    def set_keyframes(self, keyframes: tuple[Keyframe, ...]) -> None:
        self.keyframes = tuple(keyframes)

    def update(self, stamp_ns: int, T_map_cam: NDArray[np.float64], xyz: NDArray[np.float64],
               uv: NDArray[np.float64], detections: DetectionArray) -> SemanticMapMessage | None:
        """One frame; the live map when it is due (the first frame, then every publish period
        of image stamps), else None."""
        if self.mapper is None:
            return None
        self.detector_model = detections.model or self.detector_model
        self.detector_classes |= {d.label for d in detections.detections}
        self.mapper.update(T_map_cam, xyz, uv, detections)
        last = self._last_publish_ns
        if last is not None and stamp_ns - last < self.config.publish_period_ns:
            return None
        self._last_publish_ns = stamp_ns
        return self.live_map(stamp_ns)

    def checkpoint_due(self, stamp_ns: int) -> bool:
        """Teach mode: whether the teach map so far is to be written at this image stamp
        (``checkpoint_s`` of camera time after the first frame mapped, then after the last
        checkpoint)."""
        period = int(round(self.config.checkpoint_s * 1e9))
        if self.config.mode != 'teach' or period <= 0 or self.mapper is None:
            return False
        if self._last_checkpoint_ns is None or stamp_ns < self._last_checkpoint_ns:
            self._last_checkpoint_ns = stamp_ns  # the clock starts (or restarted: a new bag)
            return False
        if stamp_ns - self._last_checkpoint_ns < period:
            return False
        self._last_checkpoint_ns = stamp_ns
        return True

    def live_scale(self) -> tuple[float | None, str | None]:
        """The live map's metres per unit and where they came from (None, None: unknown)."""
        if self.mapper is None:
            return None, None
        scale, source = self.mapper.live_scale(self.metric_scale, self.config.mount.height_m)
        return (scale, source) if scale else (None, None)

    def live_map(self, stamp_ns: int, extras: dict[str, Any] | None = None
                 ) -> SemanticMapMessage:
        """The live map now (``extras`` added to its own)."""
        m = self.mapper
        scale, source = self.live_scale()
        return SemanticMapMessage(
            stamp_ns, self.config.map_frame_id, m.objects() if m is not None else (), scale,
            extras={'scene_depth': m.scene_depth if m is not None else 1.0,
                    'stats': dict(m.stats) if m is not None else {},
                    'slam_map_id': self.slam_map_id, 'scale_source': source,
                    **(extras or {})})

    def teach_map(self, metadata: dict[str, Any] | None = None) -> TeachMap:
        """The teach map of what was mapped so far."""
        m = self.mapper
        return TeachMap(objects=m.objects() if m is not None else (), keyframes=self.keyframes,
                        camera=self.camera, detector_model=self.detector_model,
                        detector_classes=tuple(sorted(self.detector_classes)),
                        metric_scale=self.metric_scale,
                        metadata={'lifting': self.config.mapper.lifting,
                                  'stats': dict(m.stats) if m is not None else {},
                                  'camera_mount': {'forward_m': self.config.mount.forward_m,
                                                   'height_m': self.config.mount.height_m,
                                                   'pitch_rad': self.config.mount.pitch_rad},
                                  **(metadata or {})})
