"""Shared fixtures: isolated rclpy contexts, the ../shared data and models, temporary bags."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('MUJOCO_GL', 'egl')
os.environ.setdefault('PYOPENGL_PLATFORM', 'egl')

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get('SEMANTIC_VTR_SHARED', REPO.parent / 'shared'))


@pytest.fixture()
def ros_context():
    """A private rclpy context on its own ROS domain (no cross-talk between tests or runs)."""
    from semantic_vtr.testing import isolated_context
    with isolated_context() as context:
        yield context


@pytest.fixture(scope='session')
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f'shared data folder {SHARED} not present')
    return SHARED


@pytest.fixture(scope='session')
def repo_dir() -> Path:
    return REPO
