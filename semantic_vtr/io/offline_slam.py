"""Run the SLAM front-end on a bag without DDS (the offline entry point and the benchmark)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import camera_position_from_base
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.slam import MonoSlam, SlamConfig, SlamFrame
from semantic_vtr.io.bag_sources import BagStreams

__all__ = ['SlamRun', 'run_slam']


@dataclass
class SlamRun:
    frames: list[SlamFrame] = field(default_factory=list)
    true_camera_xy: list[tuple[float, float] | None] = field(default_factory=list)
    slam: MonoSlam | None = None

    def tracked(self) -> list[int]:
        return [i for i, f in enumerate(self.frames) if f.T_map_cam is not None]

    def positions(self) -> NDArray[np.float64]:
        return np.array([self.frames[i].T_map_cam[:3, 3] for i in self.tracked()]  # type: ignore[index]
                        ).reshape(-1, 3)


def run_slam(bag: str | Path, config: SlamConfig | None = None,
             camera_forward_m: float = CameraMount().forward_m) -> SlamRun:
    streams = BagStreams(bag)
    assert streams.camera is not None
    slam = MonoSlam(streams.camera, config)
    run = SlamRun(slam=slam)
    for fr in streams.frames():
        out = slam.process(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY), fr.stamp_ns,
                           fr.odom)
        run.frames.append(out)
        run.true_camera_xy.append(None if fr.true_pose is None else
                                  camera_position_from_base(fr.true_pose, camera_forward_m))
    return run
