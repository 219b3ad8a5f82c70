"""The JSON documents that travel as ``std_msgs/String``: detections and the live semantic map.

Both are versioned and validated on receipt (see ``docs/architecture.md``). The detection document
mirrors ``vision_msgs/Detection2DArray`` field for field (header, per detection a class id, label,
score and a centre/size bounding box in pixels) so that a converter is trivial.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.validation import (as_bool, as_dict, as_float, as_int, as_list, as_str,
                                           as_vector, require)
from semantic_vtr.errors import SchemaError

__all__ = [
    'DETECTIONS_SCHEMA', 'DETECTIONS_VERSION', 'SEMANTIC_MAP_SCHEMA', 'SEMANTIC_MAP_VERSION',
    'BoundingBox', 'Detection', 'DetectionArray', 'MapObject', 'SemanticMapMessage',
    'RelocalizationMessage', 'RELOCALIZATION_SCHEMA', 'MAX_DOCUMENT_BYTES', 'MAX_DETECTIONS',
    'MAX_OBJECTS',
]

DETECTIONS_SCHEMA = 'semantic_vtr/detections'
DETECTIONS_VERSION = 1
SEMANTIC_MAP_SCHEMA = 'semantic_vtr/semantic_map'
SEMANTIC_MAP_VERSION = 1


# what a document may hold: far above any real one (a room's map has tens of objects, an
# image tens of detections), far below what would exhaust memory in the relocaliser's pairings
MAX_DOCUMENT_BYTES = 16 * 1024 * 1024
MAX_DETECTIONS = 1000
MAX_OBJECTS = 2000


def _loads(text: str | bytes, what: str) -> dict[str, Any]:
    """A JSON object from a message, or SchemaError (too large, not JSON, an integer beyond
    Python's digit limit, nesting beyond the parser's depth)."""
    if len(text) > MAX_DOCUMENT_BYTES:
        raise SchemaError(f'{what}: {len(text)} bytes, more than {MAX_DOCUMENT_BYTES}')
    try:
        doc = json.loads(text)
    except RecursionError:
        raise SchemaError(f'{what}: nested too deeply') from None
    except ValueError as err:  # JSONDecodeError, UnicodeDecodeError, the int digit limit
        raise SchemaError(f'{what}: not valid JSON ({str(err)[:200]})') from None
    return as_dict(doc, what)


def _check_schema(doc: dict[str, Any], name: str, version: int) -> None:
    got = as_str(require(doc, 'schema', ''), 'schema')
    if got != name:
        raise SchemaError(f'schema: expected {name!r}, got {got!r}')
    ver = as_int(require(doc, 'version', ''), 'version', min_value=1)
    if ver > version:
        raise SchemaError(f'version: {ver} is newer than supported version {version}')


def _header_to_dict(stamp_ns: int, frame_id: str) -> dict[str, Any]:
    return {'stamp': {'sec': int(stamp_ns // 1_000_000_000),
                      'nanosec': int(stamp_ns % 1_000_000_000)}, 'frame_id': frame_id}


def _header_from_dict(value: Any, path: str) -> tuple[int, str]:
    hdr = as_dict(value, path)
    stamp = as_dict(require(hdr, 'stamp', path), f'{path}.stamp')
    sec = as_int(require(stamp, 'sec', f'{path}.stamp'), f'{path}.stamp.sec',
                 min_value=-2 ** 31, max_value=2 ** 31 - 1)  # builtin_interfaces/Time
    nsec = as_int(require(stamp, 'nanosec', f'{path}.stamp'), f'{path}.stamp.nanosec',
                  min_value=0, max_value=999_999_999)
    frame_id = as_str(require(hdr, 'frame_id', path), f'{path}.frame_id')
    return sec * 1_000_000_000 + nsec, frame_id


@dataclass(frozen=True)
class BoundingBox:
    """Axis-aligned box in pixels: centre and size (as ``vision_msgs/BoundingBox2D``)."""

    center_x: float
    center_y: float
    size_x: float
    size_y: float

    @classmethod
    def from_corners(cls, x1: float, y1: float, x2: float, y2: float) -> BoundingBox:
        return cls((x1 + x2) / 2.0, (y1 + y2) / 2.0, x2 - x1, y2 - y1)

    @property
    def corners(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` [px]."""
        hx, hy = self.size_x / 2.0, self.size_y / 2.0
        return (self.center_x - hx, self.center_y - hy, self.center_x + hx, self.center_y + hy)

    @property
    def area(self) -> float:
        return self.size_x * self.size_y


@dataclass(frozen=True)
class Detection:
    """One detected object in one image."""

    class_id: int
    label: str
    score: float
    bbox: BoundingBox
    truncated: bool = False  # the box touches the image border (a partial view)

    def to_dict(self) -> dict[str, Any]:
        return {'class_id': self.class_id, 'label': self.label, 'score': float(self.score),
                'bbox': {'center': {'x': self.bbox.center_x, 'y': self.bbox.center_y},
                         'size_x': self.bbox.size_x, 'size_y': self.bbox.size_y},
                'truncated': self.truncated}

    @classmethod
    def from_dict(cls, value: Any, path: str) -> Detection:
        det = as_dict(value, path)
        box = as_dict(require(det, 'bbox', path), f'{path}.bbox')
        center = as_dict(require(box, 'center', f'{path}.bbox'), f'{path}.bbox.center')
        size_x = as_float(require(box, 'size_x', f'{path}.bbox'), f'{path}.bbox.size_x',
                          min_value=0.0)
        size_y = as_float(require(box, 'size_y', f'{path}.bbox'), f'{path}.bbox.size_y',
                          min_value=0.0)
        return cls(
            class_id=as_int(require(det, 'class_id', path), f'{path}.class_id', min_value=0),
            label=as_str(require(det, 'label', path), f'{path}.label', non_empty=True),
            score=as_float(require(det, 'score', path), f'{path}.score', min_value=0.0,
                           max_value=1.0),
            bbox=BoundingBox(
                as_float(require(center, 'x', f'{path}.bbox.center'), f'{path}.bbox.center.x'),
                as_float(require(center, 'y', f'{path}.bbox.center'), f'{path}.bbox.center.y'),
                size_x, size_y),
            truncated=as_bool(det.get('truncated', False), f'{path}.truncated'),
        )


@dataclass(frozen=True)
class DetectionArray:
    """All detections of one image (``vision_msgs/Detection2DArray`` as JSON)."""

    stamp_ns: int
    frame_id: str
    image_width: int
    image_height: int
    detections: tuple[Detection, ...] = ()
    model: str = ''

    def to_dict(self) -> dict[str, Any]:
        return {'schema': DETECTIONS_SCHEMA, 'version': DETECTIONS_VERSION,
                'header': _header_to_dict(self.stamp_ns, self.frame_id),
                'image': {'width': self.image_width, 'height': self.image_height},
                'model': self.model,
                'detections': [d.to_dict() for d in self.detections]}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(',', ':'))

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> DetectionArray:
        _check_schema(doc, DETECTIONS_SCHEMA, DETECTIONS_VERSION)
        stamp_ns, frame_id = _header_from_dict(require(doc, 'header', ''), 'header')
        image = as_dict(require(doc, 'image', ''), 'image')
        dets = as_list(require(doc, 'detections', ''), 'detections',
                       max_length=MAX_DETECTIONS)
        return cls(stamp_ns=stamp_ns, frame_id=frame_id,
                   image_width=as_int(require(image, 'width', 'image'), 'image.width', min_value=1),
                   image_height=as_int(require(image, 'height', 'image'), 'image.height',
                                       min_value=1),
                   detections=tuple(Detection.from_dict(d, f'detections[{i}]')
                                    for i, d in enumerate(dets)),
                   model=as_str(doc.get('model', ''), 'model'))

    @classmethod
    def from_json(cls, text: str | bytes) -> DetectionArray:
        """Parse and validate; raises :class:`SchemaError` naming the bad field."""
        return cls.from_dict(_loads(text, 'detections'))


@dataclass(frozen=True)
class MapObject:
    """One object landmark of a semantic map, in the map frame (z up)."""

    id: int
    label: str
    class_id: int
    position: tuple[float, float, float]
    observations: int = 1
    spread: float = 0.0  # RMS distance of the fused observations to the estimate [map units]

    @property
    def xyz(self) -> NDArray[np.float64]:
        return np.asarray(self.position, dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        return {'id': self.id, 'label': self.label, 'class_id': self.class_id,
                'position': [float(v) for v in self.position], 'observations': self.observations,
                'spread': float(self.spread)}

    @classmethod
    def from_dict(cls, value: Any, path: str,
                  error: type[SchemaError] = SchemaError) -> MapObject:
        obj = as_dict(value, path, error)
        pos = as_vector(require(obj, 'position', path, error), 3, f'{path}.position', error)
        return cls(
            id=as_int(require(obj, 'id', path, error), f'{path}.id', error, min_value=0),
            label=as_str(require(obj, 'label', path, error), f'{path}.label', error,
                         non_empty=True),
            class_id=as_int(require(obj, 'class_id', path, error), f'{path}.class_id', error,
                            min_value=0),
            position=(pos[0], pos[1], pos[2]),
            observations=as_int(obj.get('observations', 1), f'{path}.observations', error,
                                min_value=1),
            spread=as_float(obj.get('spread', 0.0), f'{path}.spread', error, min_value=0.0),
        )


@dataclass(frozen=True)
class SemanticMapMessage:
    """The live semantic map published by the mapper on ``semantic_map``."""

    stamp_ns: int
    frame_id: str
    objects: tuple[MapObject, ...] = ()
    metric_scale: float | None = None  # metres per map unit, when odometry gave one
    keyframe_spacing: float | None = None  # median keyframe baseline [map units]
    extras: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {'schema': SEMANTIC_MAP_SCHEMA, 'version': SEMANTIC_MAP_VERSION,
                'header': _header_to_dict(self.stamp_ns, self.frame_id),
                'objects': [o.to_dict() for o in self.objects],
                'metric_scale': self.metric_scale, 'keyframe_spacing': self.keyframe_spacing,
                'extras': self.extras}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(',', ':'))

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> SemanticMapMessage:
        _check_schema(doc, SEMANTIC_MAP_SCHEMA, SEMANTIC_MAP_VERSION)
        stamp_ns, frame_id = _header_from_dict(require(doc, 'header', ''), 'header')
        objs = as_list(require(doc, 'objects', ''), 'objects', max_length=MAX_OBJECTS)
        scale = doc.get('metric_scale')
        spacing = doc.get('keyframe_spacing')
        return cls(stamp_ns=stamp_ns, frame_id=frame_id,
                   objects=tuple(MapObject.from_dict(o, f'objects[{i}]')
                                 for i, o in enumerate(objs)),
                   metric_scale=None if scale is None else as_float(scale, 'metric_scale',
                                                                    min_value=0.0),
                   keyframe_spacing=None if spacing is None else as_float(
                       spacing, 'keyframe_spacing', min_value=0.0),
                   extras=_map_extras(doc.get('extras', {})))

    @classmethod
    def from_json(cls, text: str | bytes) -> SemanticMapMessage:
        return cls.from_dict(_loads(text, 'semantic_map'))


# the extras the repeat reads, and their types (others pass through unread)
_MAP_EXTRAS = {'slam_map_id': lambda v, p: as_int(v, p, min_value=0),
               'scale_source': lambda v, p: None if v is None else as_str(v, p),
               'scene_depth': lambda v, p: as_float(v, p, min_value=0.0)}


def _map_extras(value: Any) -> dict[str, Any]:
    extras = dict(as_dict(value, 'extras'))
    for key, check in _MAP_EXTRAS.items():
        if key in extras:
            extras[key] = check(extras[key], f'extras.{key}')
    return extras


def _match(value: Any, path: str) -> tuple[int, int]:
    pair = as_list(value, path)
    if len(pair) != 2:
        raise SchemaError(f'{path}: expected [repeat id, teach id], got {len(pair)} items')
    return as_int(pair[0], f'{path}[0]', min_value=0), as_int(pair[1], f'{path}[1]', min_value=0)


RELOCALIZATION_SCHEMA = 'semantic_vtr/relocalization'
RELOCALIZATION_VERSION = 1
_RELOC_STATES = ('NOT_RELOCALISED', 'RELOCALISED', 'AMBIGUOUS')


@dataclass(frozen=True)
class RelocalizationMessage:
    """``vtr/relocalization``: the relocaliser's state and transform (repeat -> teach map)."""

    stamp_ns: int
    state: str
    reason: str
    method: str = 'robust'
    scale: float | None = None
    yaw_rad: float | None = None
    translation: tuple[float, float, float] | None = None
    inliers: int = 0
    confidence: float = 0.0
    matches: tuple[tuple[int, int], ...] = ()
    residual_rms: float | None = None
    yaw_std_rad: float | None = None
    frame_id: str = 'teach_map'
    child_frame_id: str = 'slam_map'

    def to_dict(self) -> dict[str, Any]:
        return {'schema': RELOCALIZATION_SCHEMA, 'version': RELOCALIZATION_VERSION,
                'header': _header_to_dict(self.stamp_ns, self.frame_id),
                'child_frame_id': self.child_frame_id, 'state': self.state,
                'reason': self.reason, 'method': self.method, 'scale': self.scale,
                'yaw_rad': self.yaw_rad,
                'translation': None if self.translation is None else list(self.translation),
                'inliers': self.inliers, 'confidence': self.confidence,
                'matches': [list(m) for m in self.matches], 'residual_rms': self.residual_rms,
                'yaw_std_rad': self.yaw_std_rad}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(',', ':'))

    @classmethod
    def from_json(cls, text: str | bytes) -> RelocalizationMessage:
        doc = _loads(text, 'relocalization')
        _check_schema(doc, RELOCALIZATION_SCHEMA, RELOCALIZATION_VERSION)
        stamp_ns, frame_id = _header_from_dict(require(doc, 'header', ''), 'header')
        state = as_str(require(doc, 'state', ''), 'state')
        if state not in _RELOC_STATES:
            raise SchemaError(f'state: expected one of {_RELOC_STATES}, got {state!r}')
        has_t = doc.get('scale') is not None
        if state == 'RELOCALISED' and not has_t:
            raise SchemaError('scale: a RELOCALISED message needs a transform')
        opt = doc.get('residual_rms')
        ystd = doc.get('yaw_std_rad')
        return cls(
            stamp_ns=stamp_ns, state=state, reason=as_str(doc.get('reason', ''), 'reason'),
            method=as_str(doc.get('method', 'robust'), 'method'),
            scale=as_float(doc['scale'], 'scale', min_value=1e-12) if has_t else None,
            yaw_rad=as_float(require(doc, 'yaw_rad', ''), 'yaw_rad') if has_t else None,
            translation=as_vector(require(doc, 'translation', ''), 3, 'translation')  # type: ignore[arg-type]
            if has_t else None,
            inliers=as_int(doc.get('inliers', 0), 'inliers', min_value=0),
            confidence=as_float(doc.get('confidence', 0.0), 'confidence', min_value=0.0,
                                max_value=1.0),
            matches=tuple(_match(m, f'matches[{i}]') for i, m in enumerate(
                as_list(doc.get('matches', []), 'matches', max_length=MAX_OBJECTS))),
            residual_rms=None if opt is None else as_float(opt, 'residual_rms'),
            yaw_std_rad=None if ystd is None else as_float(ystd, 'yaw_std_rad'),
            frame_id=frame_id,
            child_frame_id=as_str(doc.get('child_frame_id', 'slam_map'), 'child_frame_id'))
