"""Monocular visual SLAM front-end (OpenCV + numpy + scipy), no ROS."""
from semantic_vtr.core.slam.frontend import MonoSlam, SlamConfig, SlamFrame, SlamState, \
    free_ahead_m

__all__ = ['MonoSlam', 'SlamConfig', 'SlamFrame', 'SlamState', 'free_ahead_m']
