"""The simulated TurtleBot2 world (MuJoCo rendering on the CPU). No ROS in here."""

import os as _os

# MuJoCo renders off screen through EGL unless the environment says otherwise (its default,
# GLFW, needs a display): set before any module of this package imports mujoco
_os.environ.setdefault('MUJOCO_GL', 'egl')
_os.environ.setdefault('PYOPENGL_PLATFORM', _os.environ['MUJOCO_GL'])
