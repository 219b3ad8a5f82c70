"""The teach-map file: one self-describing, versioned JSON file per taught route.

See ``docs/map_format.md`` for the schema. Files are written atomically (temporary file in the same
directory, fsync, rename) and validated field by field on load; every error names its field.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import datetime as _dt
import json
import logging
import math
import os
from pathlib import Path
import tempfile
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.geometry import matrix_from_quat
from semantic_vtr.core.schemas import MapObject, MAX_OBJECTS
from semantic_vtr.core.validation import (as_dict, as_float, as_int, as_list, as_str, as_vector,
                                           require)
from semantic_vtr.errors import ConversionError, MapFormatError

__all__ = ['MAP_FORMAT', 'MAP_VERSION', 'Keyframe', 'TeachMap', 'atomic_write_text']

LOG = logging.getLogger(__name__)

MAP_FORMAT = 'semantic_vtr.teach_map'
MAP_VERSION = 1
MAX_KEYFRAMES = 100_000  # hours of driving; more is a broken file

# Migrations from version N to N+1 (dict -> dict). Empty while only version 1 exists; a new
# version adds an entry here so that maps written by an older release keep loading.
_MIGRATIONS: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {}


@dataclass(frozen=True)
class Keyframe:
    """A keyframe pose of the taught trajectory: camera (``base``-aligned) pose in ``teach_map``."""

    stamp_ns: int
    position: tuple[float, float, float]
    orientation_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The camera pose as a 4x4 matrix (teach map)."""
        T = np.eye(4)
        T[:3, :3] = matrix_from_quat(self.orientation_xyzw)
        T[:3, 3] = self.position
        return T

    def to_dict(self) -> dict[str, Any]:
        return {'stamp_ns': int(self.stamp_ns), 'position': [float(v) for v in self.position],
                'orientation_xyzw': [float(v) for v in self.orientation_xyzw]}

    @classmethod
    def from_dict(cls, value: Any, path: str) -> Keyframe:
        kf = as_dict(value, path, MapFormatError)
        pos = as_vector(require(kf, 'position', path, MapFormatError), 3, f'{path}.position',
                        MapFormatError)
        quat = as_vector(require(kf, 'orientation_xyzw', path, MapFormatError), 4,
                         f'{path}.orientation_xyzw', MapFormatError)
        norm = math.sqrt(sum(q * q for q in quat))
        if abs(norm - 1.0) > 1e-3:
            raise MapFormatError(f'{path}.orientation_xyzw: not a unit quaternion (norm {norm:.4f})')
        stamp = as_int(require(kf, 'stamp_ns', path, MapFormatError), f'{path}.stamp_ns',
                       MapFormatError, min_value=0)
        return cls(stamp, (pos[0], pos[1], pos[2]), (quat[0], quat[1], quat[2], quat[3]))


@dataclass(frozen=True)
class TeachMap:
    """A taught route: the object landmarks and the keyframe trajectory, in frame ``teach_map``.

    Positions are in map units (monocular SLAM: unknown scale) unless ``metric_scale`` (metres per
    map unit) is known. ``up_axis`` is the map's vertical unit vector (``[0, 0, 1]``: z up, REP-103).
    """

    objects: tuple[MapObject, ...]
    keyframes: tuple[Keyframe, ...]
    camera: PinholeCamera | None = None
    detector_model: str = ''
    detector_classes: tuple[str, ...] = ()
    metric_scale: float | None = None
    up_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    frame_id: str = 'teach_map'
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.timezone.utc).isoformat())
    metadata: dict[str, Any] = field(default_factory=dict)
    version: int = MAP_VERSION

    # ---------------------------------------------------------------- derived quantities
    @property
    def keyframe_positions(self) -> NDArray[np.float64]:
        """Keyframe positions, shape ``(K, 3)``."""
        if not self.keyframes:
            return np.zeros((0, 3))
        return np.array([k.position for k in self.keyframes], dtype=np.float64)

    @property
    def object_positions(self) -> NDArray[np.float64]:
        """Object positions, shape ``(N, 3)``."""
        if not self.objects:
            return np.zeros((0, 3))
        return np.array([o.position for o in self.objects], dtype=np.float64)

    @property
    def path_length(self) -> float:
        """Length of the keyframe polyline [map units]."""
        p = self.keyframe_positions
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0

    @property
    def keyframe_spacing(self) -> float:
        """Median distance between consecutive keyframes [map units] (0 with < 2 keyframes)."""
        p = self.keyframe_positions
        if len(p) < 2:
            return 0.0
        return float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1)))

    def with_objects(self, objects: tuple[MapObject, ...]) -> TeachMap:
        return replace(self, objects=objects)

    # ---------------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        return {
            'format': MAP_FORMAT, 'version': MAP_VERSION, 'created': self.created,
            'frame_id': self.frame_id, 'up_axis': [float(v) for v in self.up_axis],
            'camera': None if self.camera is None else self.camera.to_dict(),
            'detector': {'model': self.detector_model, 'classes': list(self.detector_classes)},
            'metric_scale': self.metric_scale,
            'objects': [o.to_dict() for o in self.objects],
            'keyframes': [k.to_dict() for k in self.keyframes],
            'metadata': self.metadata,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write atomically: a crash or a full disk leaves any previous file intact."""
        try:
            text = self.to_json()
        except ValueError as err:  # NaN or inf somewhere
            raise MapFormatError(f'refusing to save a map with non-finite values: {err}') from err
        return atomic_write_text(Path(path), text)

    @classmethod
    def from_dict(cls, doc: Any) -> TeachMap:
        """Validate every field; raise :class:`MapFormatError` naming the first bad one."""
        E = MapFormatError
        doc = as_dict(doc, 'map', E)
        fmt = as_str(require(doc, 'format', '', E), 'format', E)
        if fmt != MAP_FORMAT:
            raise E(f'format: expected {MAP_FORMAT!r}, got {fmt!r}')
        version = as_int(require(doc, 'version', '', E), 'version', E, min_value=1)
        if version > MAP_VERSION:
            raise E(f'version: map version {version} is newer than this release reads '
                    f'({MAP_VERSION}); upgrade semantic_vtr')
        while version < MAP_VERSION:
            doc = _MIGRATIONS[version](doc)
            version += 1
        up = as_vector(require(doc, 'up_axis', '', E), 3, 'up_axis', E)
        up_norm = math.sqrt(sum(u * u for u in up))
        if abs(up_norm - 1.0) > 1e-3:
            raise E(f'up_axis: must be a unit vector, norm {up_norm:.4f}')
        camera = None
        if doc.get('camera') is not None:
            try:
                camera = PinholeCamera.from_dict(as_dict(doc['camera'], 'camera', E))
            except ConversionError as err:
                raise E(f'camera: {err}') from err
        det = as_dict(doc.get('detector', {}), 'detector', E)
        classes = as_list(det.get('classes', []), 'detector.classes', E, max_length=1000)
        scale = doc.get('metric_scale')
        objects = as_list(require(doc, 'objects', '', E), 'objects', E, max_length=MAX_OBJECTS)
        keyframes = as_list(require(doc, 'keyframes', '', E), 'keyframes', E,
                            max_length=MAX_KEYFRAMES)
        objs = tuple(MapObject.from_dict(o, f'objects[{i}]', E) for i, o in enumerate(objects))
        ids = [o.id for o in objs]
        if len(set(ids)) != len(ids):
            raise E('objects: object ids must be unique')
        kfs = tuple(Keyframe.from_dict(k, f'keyframes[{i}]') for i, k in enumerate(keyframes))
        return cls(
            objects=objs, keyframes=kfs, camera=camera,
            detector_model=as_str(det.get('model', ''), 'detector.model', E),
            detector_classes=tuple(as_str(c, f'detector.classes[{i}]', E)
                                   for i, c in enumerate(classes)),
            metric_scale=None if scale is None else as_float(scale, 'metric_scale', E,
                                                             min_value=1e-12),
            up_axis=(up[0], up[1], up[2]),
            frame_id=as_str(doc.get('frame_id', 'teach_map'), 'frame_id', E, non_empty=True),
            created=as_str(doc.get('created', ''), 'created', E),
            metadata=as_dict(doc.get('metadata', {}), 'metadata', E),
            version=MAP_VERSION,
        )

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TeachMap:
        """Load and validate a teach-map file."""
        p = Path(path)
        try:
            text = p.read_text(encoding='utf-8')
        except FileNotFoundError as err:
            raise MapFormatError(f'{p}: no such map file') from err
        except (OSError, UnicodeDecodeError) as err:
            raise MapFormatError(f'{p}: cannot read map file: {err}') from err
        try:
            doc = json.loads(text)
        except RecursionError:
            raise MapFormatError(f'{p}: nested too deeply') from None
        except ValueError as err:  # JSONDecodeError, the integer digit limit
            raise MapFormatError(f'{p}: not valid JSON ({str(err)[:200]})') from None
        try:
            return cls.from_dict(doc)
        except MapFormatError as err:
            raise MapFormatError(f'{p}: {err}') from err


def atomic_write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (same-directory temp file, fsync, rename).

    Raises:
        MapFormatError: the directory is not writable or the disk is full; any previous file at
            ``path`` is left untouched.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    tmp_name = None
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
        with os.fdopen(fd, 'w', encoding='utf-8') as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
        tmp_name = None
    except OSError as err:
        raise MapFormatError(f'cannot write {path}: {err.strerror or err}') from err
    finally:
        if tmp_name is not None:
            try:
                os.unlink(tmp_name)
            except OSError:
                pass
    LOG.debug('wrote %s (%d bytes)', path, len(text))
    return path
