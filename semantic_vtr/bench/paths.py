"""Where benchmarks find the read-only shared data and models (never committed here)."""
from __future__ import annotations

import os
from pathlib import Path

from semantic_vtr.errors import ConfigError

__all__ = ['shared_dir', 'tum_dir', 'model_file']


def shared_dir() -> Path:
    """``$SEMANTIC_VTR_SHARED`` or the ``shared`` folder beside the source checkout."""
    env = os.environ.get('SEMANTIC_VTR_SHARED')
    path = Path(env) if env else Path(__file__).resolve().parents[3] / 'shared'
    if not path.is_dir():
        raise ConfigError(f'shared data folder {path} not found (set SEMANTIC_VTR_SHARED)')
    return path


def tum_dir() -> Path:
    return shared_dir() / 'data' / 'tum_fr3_long_office_household'


def model_file(name: str) -> Path:
    files = {'yolox_nano': 'models/yolox_nano/yolox_nano.onnx',
             'fastestdet': 'models/fastestdet/FastestDet.onnx'}
    path = shared_dir() / files[name]
    if not path.is_file():
        raise ConfigError(f'model {path} not found')
    return path
