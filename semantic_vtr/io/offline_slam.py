"""Run the SLAM front-end's stage on a bag without DDS (the offline entry point and the
benchmark)."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.geometry import camera_position_from_base
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.engine.slam_stage import SlamStage, SlamStageConfig
from semantic_vtr.core.slam import MonoSlam, SlamConfig, SlamFrame
from semantic_vtr.io.bag_sources import BagStreams

__all__ = ['SlamRun', 'run_slam', 'why_no_frames']


@dataclass
class SlamRun:
    frames: list[SlamFrame] = field(default_factory=list)
    # the ground-truth base (x, y, yaw) at each frame, None without ground truth
    true_base: list[tuple[float, float, float] | None] = field(default_factory=list)
    camera_forward_m: float = CameraMount().forward_m
    slam: MonoSlam | None = None
    images: int = 0  # decoded from the bag
    undecodable: int = 0
    refused: Counter[str] = field(default_factory=Counter)  # SLAM's reasons, images refused

    def true_camera_xy(self) -> list[tuple[float, float] | None]:
        """The ground-truth camera position at each frame (the base's, ``camera_forward_m``
        ahead), None without ground truth."""
        return [None if b is None else camera_position_from_base(b, self.camera_forward_m)
                for b in self.true_base]

    def tracked(self) -> list[int]:
        return [i for i, f in enumerate(self.frames) if f.T_map_cam is not None]

    def positions(self) -> NDArray[np.float64]:
        return np.array([self.frames[i].T_map_cam[:3, 3] for i in self.tracked()]  # type: ignore[index]
                        ).reshape(-1, 3)

    def why_nothing(self) -> str:
        """Why no frame was processed (for a run whose ``frames`` is empty)."""
        return why_no_frames(self.images, self.undecodable, self.refused)


def why_no_frames(images: int, undecodable: int, refused: Counter[str]) -> str:
    """Why a bag gave SLAM no frame: no images, none decodable, or all refused (the two
    commonest reasons, e.g. an image size other than the camera_info's)."""
    if images == 0:
        return f'none of its {undecodable} images could be decoded' if undecodable \
            else 'it has no images'
    top = '; '.join(f'{n} x {why}' for why, n in refused.most_common(2))
    return f'SLAM refused all {images} images ({top})'


def run_slam(bag: str | Path, config: SlamConfig | None = None,
             camera_forward_m: float = CameraMount().forward_m) -> SlamRun:
    """The slam_frontend node's stage over a bag's images (each frame refused as the node
    refuses it: no camera, out of order, a size other than the camera_info's)."""
    streams = BagStreams(bag)
    assert streams.camera is not None
    # one frame after another: each keyframe's work before the next frame
    stage = SlamStage(SlamStageConfig(slam=config or SlamConfig(), keyframe_adjustment='inline'),
                      streams.camera)
    run = SlamRun(slam=stage.slam, camera_forward_m=camera_forward_m)
    for fr in streams.frames():
        run.images += 1
        h, w = fr.image_bgr.shape[:2]
        why = stage.refuse(fr.stamp_ns, w, h)
        if why is not None:
            run.refused[why] += 1
            continue
        step = stage.process(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY), fr.stamp_ns,
                             fr.odom)
        run.slam = stage.slam
        run.frames.append(step.frame)
        run.true_base.append(fr.true_pose)
    run.undecodable = streams.undecodable
    return run
