"""Monocular visual SLAM front-end (OpenCV + numpy + scipy), no ROS."""
from semantic_vtr.core.slam.frontend import MonoSlam, SlamConfig, SlamFrame, SlamState, \
    view_depth_m

__all__ = ['MonoSlam', 'SlamConfig', 'SlamFrame', 'SlamState', 'view_depth_m']
