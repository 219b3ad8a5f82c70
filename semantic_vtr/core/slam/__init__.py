"""Monocular visual SLAM front-end (OpenCV + numpy + scipy), no ROS."""
from semantic_vtr.core.slam.frontend import MonoSlam, SlamConfig, SlamFrame, SlamState

__all__ = ['MonoSlam', 'SlamConfig', 'SlamFrame', 'SlamState']
