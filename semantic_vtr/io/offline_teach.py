"""Teach offline on a bag: SLAM + detector + mapper in one process, no DDS, deterministic."""
from __future__ import annotations

from dataclasses import dataclass, field
import logging
from pathlib import Path
import time
from typing import Any

import cv2
import numpy as np

from semantic_vtr.core.engine.detection_stage import make_detector
from semantic_vtr.core.geometry import camera_position_from_base, quat_from_matrix
from semantic_vtr.core.image_relocalization import keyframe_features
from semantic_vtr.core.mapper import MapperConfig, SemanticMapper
from semantic_vtr.core.schemas import DetectionArray
from semantic_vtr.core.slam import MonoSlam, SlamConfig
from semantic_vtr.core.teach_map import Keyframe, TeachMap
from semantic_vtr.io.bag_sources import BagStreams

__all__ = ['TeachRun', 'teach_from_bag']

LOG = logging.getLogger(__name__)


@dataclass
class TeachRun:
    teach_map: TeachMap
    mapper: SemanticMapper
    slam: MonoSlam
    camera_positions: list[np.ndarray] = field(default_factory=list)  # slam_map, tracked frames
    true_camera_xy: list[tuple[float, float] | None] = field(default_factory=list)
    mapping_ms: list[float] = field(default_factory=list)
    frames: int = 0
    tracked: int = 0
    image_keyframes: list[Any] = field(default_factory=list)  # KeyframeFeatures (baseline)


def teach_from_bag(bag: str | Path, model_path: str | Path | None = None,
                   mapper_config: MapperConfig | None = None,
                   slam_config: SlamConfig | None = None, detections: str = 'detector',
                   camera_forward_m: float = 0.10, max_frames: int | None = None,
                   image_features_every: int = 0, detector_tiles: int = 0) -> TeachRun:
    """Build the teach map of a bag.

    Args:
        detections: ``'detector'`` (run the ONNX model) or ``'ground_truth'`` (the bag's
            ``/ground_truth/detections``, for ablations in the simulator).
        image_features_every: > 0: keep ORB features of every n-th tracked frame's map points
            (``run.image_keyframes``, for the image-relocalisation baseline).
        detector_tiles: > 1: the detector also looks at that many crops of each image (small
            and far objects; ``DetectorConfig.tiles``).
    """
    from semantic_vtr import conversions as cv
    from semantic_vtr.core.detector import default_model_path
    from semantic_vtr.io.bag import deserialize
    streams = BagStreams(bag)
    assert streams.camera is not None
    slam = MonoSlam(streams.camera, slam_config)
    mapper = SemanticMapper(streams.camera, mapper_config)
    det = None
    gt_dets: dict[int, DetectionArray] = {}
    if detections == 'ground_truth':
        for m in streams.reader.messages(['/ground_truth/detections']):
            d = cv.msg_to_detections(deserialize(m))
            gt_dets[d.stamp_ns] = d
    else:
        det = make_detector(model_path or default_model_path(), tiles=detector_tiles)
    run = TeachRun(TeachMap((), ()), mapper, slam)
    orb = cv2.ORB_create() if image_features_every > 0 else None
    map_id = 0
    for k, fr in enumerate(streams.frames()):
        if max_frames is not None and k >= max_frames:
            break
        run.frames += 1
        out = slam.process(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY), fr.stamp_ns,
                           fr.odom)
        if out.map_id != map_id:  # a new SLAM map: the objects so far are in another frame
            map_id = out.map_id
            LOG.warning('SLAM started a new map at frame %d: the objects so far are dropped',
                        run.frames)
            mapper.reset()
        if out.T_map_cam is None:
            continue
        run.tracked += 1
        if orb is not None and run.tracked % image_features_every == 0:
            kf = keyframe_features(orb, cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY),
                                   fr.stamp_ns, out.T_map_cam, out.points_xyz, out.points_uv,
                                   out.point_ids)
            if kf is not None:
                run.image_keyframes.append(kf)
        run.camera_positions.append(out.T_map_cam[:3, 3].copy())
        run.true_camera_xy.append(None if fr.true_pose is None else
                                  camera_position_from_base(fr.true_pose, camera_forward_m))
        dets = det.detect(fr.image_bgr, fr.stamp_ns) if det is not None else \
            gt_dets.get(fr.stamp_ns, DetectionArray(fr.stamp_ns, '', 1, 1))
        t0 = time.perf_counter()
        mapper.update(out.T_map_cam, out.points_xyz, out.points_uv, dets)
        run.mapping_ms.append((time.perf_counter() - t0) * 1e3)
    kfs = tuple(Keyframe(t, (float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
                         tuple(float(v) for v in quat_from_matrix(T[:3, :3])))  # type: ignore[arg-type]
                for t, T in slam.keyframe_poses_map)
    meta: dict[str, Any] = {'bag': str(bag), 'frames': run.frames, 'tracked_frames': run.tracked,
                            'lifting': mapper.cfg.lifting, 'mapper_stats': mapper.stats}
    meta.update({f'bag_{k}': v for k, v in streams.metadata.items()})
    route = streams.true_route()
    if route is not None:  # a simulated teach run: where the route starts and ends in the world
        meta['ground_truth_route'] = route
    run.teach_map = TeachMap(
        objects=mapper.objects(), keyframes=kfs, camera=streams.camera,
        detector_model=det.model_name if det is not None else 'ground_truth',
        detector_classes=tuple(det.class_names[i] for i in np.flatnonzero(det._keep))
        if det is not None else (), metric_scale=slam.metric_scale, metadata=meta)
    return run
