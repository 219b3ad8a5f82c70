"""Where benchmarks find the read-only shared data and models (never committed here)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from semantic_vtr.errors import ConfigError

__all__ = ['shared_dir', 'tum_dir', 'model_file', 'read_tum_poses']


def shared_dir() -> Path:
    """``$SEMANTIC_VTR_SHARED`` or the ``shared`` folder beside the source checkout."""
    env = os.environ.get('SEMANTIC_VTR_SHARED')
    path = Path(env) if env else Path(__file__).resolve().parents[3] / 'shared'
    if not path.is_dir():
        raise ConfigError(f'shared data folder {path} not found (set SEMANTIC_VTR_SHARED)')
    return path


def tum_dir() -> Path:
    return shared_dir() / 'data' / 'tum_fr3_long_office_household'


def read_tum_poses(path: Path) -> dict[float, np.ndarray]:
    """A TUM trajectory file (``timestamp tx ty tz qx qy qz qw``) -> ``{stamp: T_world_cam}``."""
    from semantic_vtr.core.geometry import matrix_from_quat
    poses = {}
    for line in Path(path).read_text().splitlines():
        if line.strip() and not line.startswith('#'):
            v = [float(x) for x in line.split()]
            T = np.eye(4)
            T[:3, :3] = matrix_from_quat(v[4:8])
            T[:3, 3] = v[1:4]
            poses[v[0]] = T
    return poses


def model_file(name: str) -> Path:
    files = {'yolox_nano': 'models/yolox_nano/yolox_nano.onnx',
             'fastestdet': 'models/fastestdet/FastestDet.onnx'}
    path = shared_dir() / files[name]
    if not path.is_file():
        raise ConfigError(f'model {path} not found')
    return path
