"""The SLAM stage: camera frames (with the wheel odometry at their instant) -> the camera pose,
its tracked points and what the rest of the graph needs of SLAM, for one frame at a time.

What ``slam_frontend`` publishes and what the in-process pipeline passes on are this stage's
:class:`SlamStep` and, from :meth:`SlamStage.finish` after it, the keyframes when the frame made
one: the frame, whether SLAM tracks, the free room ahead (the follower's search
keeps off walls with it), the feature balance (the search's first turn), the map id (a new map:
the mapper and the relocaliser start again) and the metric scale. It also decides which frames
it refuses (no camera yet, out of order, the wrong size) and why.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.geometry import quat_from_matrix
from semantic_vtr.core.odometry import OdometryHistory
from semantic_vtr.core.params import group, param
from semantic_vtr.core.slam import MonoSlam, SlamConfig, SlamFrame, SlamState, free_ahead_m
from semantic_vtr.core.teach_map import Keyframe

__all__ = ['SlamStageConfig', 'SlamStep', 'SlamStage']

_PX = (0.0, 1e5)


@dataclass(frozen=True)
class SlamStageConfig:
    """``slam_frontend``'s parameters."""

    slam: SlamConfig = field(default_factory=SlamConfig, metadata=group())
    image_transport: str = field(default='auto', metadata=param(
        'Which camera topic: camera/image_raw (raw), camera/image_raw/compressed (compressed), '
        'or auto: both subscribed, the first to deliver an image is used.',
        choices=('auto', 'raw', 'compressed')))
    map_frame_id: str = field(default='slam_map', metadata=param('Frame of the outputs.'))
    image_queue_depth: int = field(default=2, metadata=param(
        'Camera images kept (keep-last) while SLAM is busy: 1-2 track the newest image (the '
        'pose the follower steers by is fresh; a slow frame drops the next), more smooth a burst '
        'at the cost of that many frames of latency.', '', (1, 30)))
    keyframe_adjustment: str = field(default='background', metadata=param(
        "Where a keyframe's bundle adjustment runs: background (a thread of its own while the "
        'next frames are tracked on the map as it was; the frame after a keyframe does not wait '
        'for it) or inline (before the next frame: the result independent of timing, as the '
        'in-process engine and the lockstep graph run it).', choices=('background', 'inline')))
    fx: float = field(default=0.0, metadata=param('Focal length x without camera_info.', 'px',
                                                  _PX))
    fy: float = field(default=0.0, metadata=param('Focal length y without camera_info.', 'px',
                                                  _PX))
    cx: float = field(default=0.0, metadata=param('Principal point x without camera_info.',
                                                  'px', _PX))
    cy: float = field(default=0.0, metadata=param('Principal point y without camera_info.',
                                                  'px', _PX))
    width: int = field(default=0, metadata=param('Image width without camera_info.', 'px',
                                                 (0, 100000)))
    height: int = field(default=0, metadata=param('Image height without camera_info.', 'px',
                                                  (0, 100000)))

    def fallback_camera(self) -> PinholeCamera | None:
        """The camera of the ``fx``... parameters, None when they are not all given."""
        if self.fx > 0 and self.width > 0 and self.height > 0:
            return PinholeCamera(self.width, self.height, self.fx, self.fy or self.fx,
                                 self.cx or self.width / 2.0, self.cy or self.height / 2.0)
        return None


@dataclass(frozen=True)
class SlamStep:
    """SLAM's answer for one frame."""

    frame: SlamFrame
    tracking: bool  # TRACKING or RELOCALISED: the pose is good
    # how far the robot could drive straight on [m] (None: unknown), at the float32 precision
    # of the sensor_msgs/Range it travels in
    free_ahead_m: float | None
    feature_balance: float  # (left - right) / all of the tracked image features
    map_id: int  # +1 whenever SLAM starts a new map (another frame)
    new_map: bool  # this frame is the first of a new map
    metric_scale: float | None  # metres per map unit, once wheel odometry gave one

    @property
    def stamp_ns(self) -> int:
        return self.frame.stamp_ns


class SlamStage:
    """:class:`~semantic_vtr.core.slam.MonoSlam` with the graph's rules around it."""

    def __init__(self, config: SlamStageConfig | None = None,
                 camera: PinholeCamera | None = None) -> None:
        self.config = config or SlamStageConfig()
        self.slam: MonoSlam | None = None
        self.camera: PinholeCamera | None = None
        self.last_stamp = -1
        self.frames = 0  # processed
        self.dropped = 0  # refused
        self.odometry = OdometryHistory()  # the wheel odometry, for each frame's instant
        camera = camera or self.config.fallback_camera()
        if camera is not None:
            self.set_camera(camera)

    def set_camera(self, camera: PinholeCamera) -> bool:
        """Use ``camera`` (a new map when its intrinsics or size changed); True if it did."""
        c = self.camera
        if c is not None and (c.width, c.height, c.fx, c.fy, c.cx, c.cy) == (
                camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy):
            return False
        self.camera = camera
        self.slam = MonoSlam(camera, self.config.slam,
                             background=self.config.keyframe_adjustment == 'background')
        return True

    def refuse(self, stamp_ns: int, width: int, height: int) -> str | None:
        """Why a frame of this stamp and size cannot be processed now (None: it can)."""
        reason = None
        if self.slam is None or self.camera is None:
            reason = 'no camera_info yet (and no fx/fy/cx/cy parameters)'
        elif stamp_ns <= self.last_stamp:
            reason = f'out of order or duplicated (stamp {stamp_ns} <= {self.last_stamp})'
        elif (width, height) != (self.camera.width, self.camera.height):
            reason = (f'{width}x{height} does not match camera_info '
                      f'{self.camera.width}x{self.camera.height}')
        if reason is not None:
            self.dropped += 1
        return reason

    @property
    def state(self) -> SlamState:
        return SlamState.INITIALISING if self.slam is None else self.slam.state

    def on_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """A wheel-odometry sample of the base (False: non-finite or out of order, dropped)."""
        return self.odometry.add(stamp_ns, x, y, yaw)

    def process(self, gray: NDArray[np.uint8], stamp_ns: int,
                odom: tuple[float, float, float] | None = None) -> SlamStep:
        """One frame (check :meth:`refuse` first) with the base's wheel odometry (x, y, yaw)
        at its instant: ``odom`` where the caller has it from a whole recorded stream, else
        interpolated in the samples given to :meth:`on_odometry` (None where they do not
        reach: without odometry)."""
        assert self.slam is not None, 'no camera: check refuse() first'
        slam = self.slam
        old_map = slam.map_id
        if odom is None:
            odom = self.odometry.at(stamp_ns)
        out = slam.process(gray, stamp_ns, odom)
        self.last_stamp = stamp_ns
        self.frames += 1
        tracking = out.state in (SlamState.TRACKING, SlamState.RELOCALISED)
        free = free_ahead_m(out, slam.metric_scale, self.config.slam.mount.height_m)
        return SlamStep(
            out, tracking, None if free is None else float(np.float32(free)),  # as it travels
            out.feature_balance, out.map_id, out.map_id != old_map, slam.metric_scale)

    def finish(self) -> tuple[Keyframe, ...] | None:
        """After a frame's step has gone out: the work of the keyframe it made, if it made
        one (:meth:`MonoSlam.finish <semantic_vtr.core.slam.MonoSlam.finish>`: the bundle
        adjustment and the rest, off the path from the image to the pose the follower steers
        by; with ``keyframe_adjustment: background`` the adjustment is started and a done one
        applied); then all of this map's keyframes where they changed (a keyframe added and
        adjusted), else None."""
        slam = self.slam
        if slam is None or not slam.finish():
            return None
        return _keyframes(slam)


def _keyframes(slam: MonoSlam) -> tuple[Keyframe, ...]:
    """The keyframes as they travel (a position and a unit quaternion each)."""
    return tuple(Keyframe(t, (float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
                          tuple(float(v) for v in quat_from_matrix(T[:3, :3])))  # type: ignore
                 for t, T in slam.keyframe_poses_map)
