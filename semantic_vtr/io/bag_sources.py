"""Sensor streams of a recorded bag for the offline (no DDS) pipelines: camera frames with the
camera model, wheel odometry and ground truth, in time order."""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
import logging
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semantic_vtr import conversions as cv
from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.odometry import odometry_at
from semantic_vtr.errors import BagError, ConversionError
from semantic_vtr.io.bag import BagReader, deserialize

__all__ = ['CameraFrame', 'BagStreams', 'find_topic']

LOG = logging.getLogger(__name__)


@dataclass
class CameraFrame:
    stamp_ns: int
    image_bgr: NDArray[np.uint8]
    odom: tuple[float, float, float] | None  # wheel odometry x, y, yaw here (interpolated)
    true_pose: tuple[float, float, float] | None  # ground truth base x, y, yaw (simulator)


def find_topic(reader: BagReader, candidates: tuple[str, ...]) -> str | None:
    for c in candidates:
        if c in reader.topics:
            return c
    return None


class BagStreams:
    """Reads a bag's camera, camera_info, odometry and ground truth.

    Raises:
        BagError: no image topic, or no camera_info and no fallback camera.
    """

    IMAGE_TOPICS = ('/camera/image_raw/compressed', '/camera/image_raw',
                    'camera/image_raw/compressed', 'camera/image_raw')
    INFO_TOPICS = ('/camera/camera_info', 'camera/camera_info')
    ODOM_TOPICS = ('/odom', 'odom')
    GT_TOPICS = ('/ground_truth/pose', 'ground_truth/pose')

    def __init__(self, path: str | Path, camera: PinholeCamera | None = None) -> None:
        self.path = str(path)
        self.undecodable = 0  # images frames() skipped
        self.reader = BagReader(path)
        self.image_topic = find_topic(self.reader, self.IMAGE_TOPICS)
        if self.image_topic is None:
            raise BagError(f'{path}: no camera image topic (looked for '
                           f'{", ".join(self.IMAGE_TOPICS)})')
        self.info_topic = find_topic(self.reader, self.INFO_TOPICS)
        self.odom_topic = find_topic(self.reader, self.ODOM_TOPICS)
        self.gt_topic = find_topic(self.reader, self.GT_TOPICS)
        self.camera = camera
        if self.camera is None:
            if self.info_topic is None:
                raise BagError(f'{path}: no camera_info topic; give the camera intrinsics')
            first = next(self.reader.messages([self.info_topic]))
            try:
                self.camera = cv.camera_info_to_camera(deserialize(first))
            except ConversionError as err:
                raise BagError(f'{path}: unusable camera_info: {err}') from err
        self._odom_stamps, self.odom = self._odometry()
        self.metadata = self.reader.info.metadata.get('semantic_vtr', {})

    def _odometry(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """The odometry's stamps [ns] (integers: float64 is not exact in ns) and base poses
        ``(N, 3)`` of x, y, yaw."""
        if self.odom_topic is None:
            return np.zeros(0, np.int64), np.zeros((0, 3))
        stamps, rows = [], []
        for _, t, m in self.reader.read_all([self.odom_topic]):
            stamps.append(t)
            rows.append(cv.planar_pose(m.pose.pose))
        poses = np.array(rows, dtype=np.float64).reshape(-1, 3)
        # unwrapped, as the teach maps were built (odometry_at interpolates the heading by
        # its wrapped difference either way; this keeps them bit for bit)
        poses[:, 2] = np.unwrap(poses[:, 2])
        return np.array(stamps, dtype=np.int64), poses

    def true_route(self) -> dict[str, list[float]] | None:
        """The first and last ground-truth base poses ``{'start': [x, y, yaw], 'end': ...}``
        (a simulated run), None without ground truth."""
        if self.gt_topic is None:
            return None
        poses = []
        for _, _, m in self.reader.read_all([self.gt_topic]):
            poses.append(list(cv.planar_pose(m.pose)))
        return {'start': poses[0], 'end': poses[-1]} if poses else None

    def odom_at(self, stamp_ns: int) -> tuple[float, float, float] | None:
        """The wheel odometry's base ``(x, y, yaw)`` at a stamp, interpolated."""
        return odometry_at(self._odom_stamps, self.odom, stamp_ns)

    def frames(self) -> Iterator[CameraFrame]:
        """Camera frames in time order (undecodable images are skipped and counted in
        :attr:`undecodable`: the first and the count logged)."""
        topics = [self.image_topic] + ([self.gt_topic] if self.gt_topic else [])
        last_gt: dict[int, tuple[float, float, float]] = {}
        pending: list[tuple[int, NDArray[np.uint8]]] = []
        for m in self.reader.messages(topics):
            msg = deserialize(m)
            if m.topic == self.gt_topic:
                last_gt[cv.stamp_to_ns(msg.header.stamp)] = cv.planar_pose(msg.pose)
                continue
            try:
                img = cv.any_image_to_bgr(msg)
            except ConversionError as err:
                self.undecodable += 1
                if self.undecodable == 1:  # the first says why; the count comes at the end
                    LOG.error('skipping an image at %d: %s', m.log_time_ns, err)
                continue
            pending.append((cv.stamp_to_ns(msg.header.stamp), img))
            # ground truth arrives with the same stamp; emit frames whose gt is known or late
            while pending and (pending[0][0] in last_gt or len(pending) > 2 or not self.gt_topic):
                t, im = pending.pop(0)
                yield CameraFrame(t, im, self.odom_at(t), last_gt.pop(t, None))
        for t, im in pending:
            yield CameraFrame(t, im, self.odom_at(t), last_gt.pop(t, None))
        if self.undecodable > 1:
            LOG.error('%d images of %s could not be decoded', self.undecodable, self.path)
