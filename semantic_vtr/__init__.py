"""semantic_vtr: monocular semantic visual teach and repeat for ground robots.

The algorithms live in :mod:`semantic_vtr.core` (and :mod:`semantic_vtr.sim`), which never import
rclpy; :mod:`semantic_vtr.conversions` is the only place where ROS messages and numpy meet, and
:mod:`semantic_vtr.nodes` holds one thin rclpy node per file.
"""
import logging

__version__ = '0.1.0'
__all__ = ['__version__']

logging.getLogger(__name__).addHandler(logging.NullHandler())
