"""Pinhole camera model (intrinsics, distortion, image size), built from CameraInfo or YAML."""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.errors import ConversionError

__all__ = ['MAX_SIDE_PX', 'PinholeCamera']

_DISTORTION_MODELS = ('plumb_bob', 'rational_polynomial', 'equidistant', 'none', '')
_DISTORTION_COUNTS = (0, 4, 5, 8, 12, 14)  # what OpenCV's undistortion takes
MAX_SIDE_PX = 16384  # a camera wider or taller than this is a bad camera_info


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera in the optical frame (x right, y down, z forward).

    Attributes:
        width: image width [px].
        height: image height [px].
        fx, fy: focal lengths [px].
        cx, cy: principal point [px].
        distortion_model: ROS distortion model name (``plumb_bob`` ...).
        distortion: distortion coefficients, as in ``CameraInfo.d``.

    >>> cam = PinholeCamera(640, 360, 264.5, 264.5, 320.0, 180.0)
    >>> cam.project(np.array([[0.0, 0.0, 2.0]])).tolist()
    [[320.0, 180.0]]
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = 'plumb_bob'
    distortion: tuple[float, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ConversionError` when the model cannot be used."""
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ConversionError(f'camera size must be positive, got {self.width}x{self.height}')
        if max(int(self.width), int(self.height)) > MAX_SIDE_PX:
            raise ConversionError(f'camera size {self.width}x{self.height} beyond '
                                  f'{MAX_SIDE_PX} px a side')
        for name in ('fx', 'fy', 'cx', 'cy'):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ConversionError(f'camera {name} is not finite: {value}')
        if self.fx <= 0.0 or self.fy <= 0.0:
            raise ConversionError(f'camera focal length must be > 0, got fx={self.fx} fy={self.fy}')
        if self.distortion_model not in _DISTORTION_MODELS:
            raise ConversionError(f'unsupported distortion model {self.distortion_model!r}')
        if not all(math.isfinite(float(d)) for d in self.distortion):
            raise ConversionError('camera distortion coefficients are not finite')
        if len(self.distortion) not in _DISTORTION_COUNTS:
            raise ConversionError(f'{len(self.distortion)} distortion coefficients: OpenCV '
                                  f'takes {", ".join(map(str, _DISTORTION_COUNTS))}')

    @property
    def K(self) -> NDArray[np.float64]:  # noqa: N802 - the usual name of the matrix
        """The 3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        """True when any distortion coefficient is non-zero."""
        return any(abs(float(d)) > 0.0 for d in self.distortion)

    @property
    def hfov_rad(self) -> float:
        """Horizontal field of view [rad]."""
        return 2.0 * math.atan2(self.width / 2.0, self.fx)

    def project(self, points_cam: NDArray[np.floating]) -> NDArray[np.float64]:
        """Project points in the optical frame, shape ``(N, 3)``, to pixels ``(N, 2)``.

        Distortion is ignored (images are undistorted before use). Points with z <= 0 give
        NaN pixels.
        """
        pts = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        z = pts[:, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            u = self.fx * pts[:, 0] / z + self.cx
            v = self.fy * pts[:, 1] / z + self.cy
        out = np.stack([u, v], axis=1)
        out[z <= 0.0] = np.nan
        return out

    def unproject(self, pixels: NDArray[np.floating], depth: NDArray[np.floating]
                  ) -> NDArray[np.float64]:
        """Lift pixels ``(N, 2)`` with depths ``(N,)`` [m] to optical-frame points ``(N, 3)``."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        x = (px[:, 0] - self.cx) / self.fx * z
        y = (px[:, 1] - self.cy) / self.fy * z
        return np.stack([x, y, z], axis=1)

    def scaled(self, width: int, height: int) -> PinholeCamera:
        """The same camera resampled to another image size."""
        sx, sy = width / self.width, height / self.height
        return PinholeCamera(width, height, self.fx * sx, self.fy * sy,
                             (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
                             self.distortion_model, self.distortion)

    def to_dict(self) -> dict[str, object]:
        """A JSON/YAML friendly dict (the teach-map ``camera`` block)."""
        return {'width': int(self.width), 'height': int(self.height), 'fx': float(self.fx),
                'fy': float(self.fy), 'cx': float(self.cx), 'cy': float(self.cy),
                'distortion_model': self.distortion_model,
                'distortion': [float(d) for d in self.distortion]}

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> PinholeCamera:
        """Inverse of :meth:`to_dict`; also reads a ``K: [fx,0,cx,0,fy,cy,0,0,1]`` form."""
        try:
            if 'K' in data or 'k' in data:
                k = [float(v) for v in data.get('K', data.get('k'))]  # type: ignore[union-attr]
                fx, cx, fy, cy = k[0], k[2], k[4], k[5]
            else:
                fx, fy = float(data['fx']), float(data['fy'])  # type: ignore[arg-type]
                cx, cy = float(data['cx']), float(data['cy'])  # type: ignore[arg-type]
            dist = tuple(float(d) for d in data.get('distortion', ()) or ())  # type: ignore[union-attr]
            return cls(int(data['width']), int(data['height']), fx, fy, cx, cy,  # type: ignore[call-overload]
                       str(data.get('distortion_model', 'plumb_bob')), dist)
        except (KeyError, TypeError, ValueError, IndexError, OverflowError) as err:
            raise ConversionError(f'invalid camera description: {err!r}') from err
