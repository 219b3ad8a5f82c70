"""Where installed data lives: ``share/semantic_vtr`` (ament index) or the source tree."""
from __future__ import annotations

from pathlib import Path

from semantic_vtr.errors import ConfigError

__all__ = ['share_dir', 'config_path']


def share_dir() -> Path:
    """The package's share directory: the source tree (editable install) or the ament index."""
    repo = Path(__file__).resolve().parents[1]
    if (repo / 'config').is_dir() and (repo / 'package.xml').is_file():
        return repo
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('semantic_vtr'))
    except (ImportError, LookupError, ValueError) as err:
        raise ConfigError('cannot find the semantic_vtr share directory (config/): install the '
                          'package with colcon or pip') from err


def config_path(name: str) -> Path:
    """A file of ``config/`` (raises ConfigError when missing)."""
    path = share_dir() / 'config' / name
    if not path.is_file():
        raise ConfigError(f'no config file {name!r} in {path.parent}')
    return path
