"""Teach offline on a bag: SLAM + detector + mapper in one process, no DDS, deterministic."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
import logging
from pathlib import Path
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.detector import Detector
from semantic_vtr.core.engine.detection_stage import make_detector
from semantic_vtr.core.engine.mapping_stage import MappingStage, MappingStageConfig
from semantic_vtr.core.engine.slam_stage import SlamStage, SlamStageConfig
from semantic_vtr.core.geometry import camera_position_from_base, pose_as_sent
from semantic_vtr.core.image_relocalization import keyframe_features
from semantic_vtr.core.mapper import MapperConfig, Observation, SemanticMapper
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.schemas import DetectionArray
from semantic_vtr.core.slam import MonoSlam, SlamConfig
from semantic_vtr.core.teach_map import TeachMap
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
    undecodable: int = 0  # images of the bag that could not be decoded
    refused: Counter[str] = field(default_factory=Counter)  # SLAM's reasons, images refused
    image_keyframes: list[Any] = field(default_factory=list)  # KeyframeFeatures (baseline)
    # keep_sightings: per mapped frame T_map_cam, the true base pose (None: unknown) and the
    # mapper's sightings
    sightings: list[tuple[NDArray[np.float64], tuple[float, float, float] | None,
                          list[Observation]]] = field(default_factory=list)


def teach_from_bag(bag: str | Path, detector: Detector | None = None,
                   mapper_config: MapperConfig | None = None,
                   slam_config: SlamConfig | None = None, detections: str = 'detector',
                   mount: CameraMount | None = None,
                   max_frames: int | None = None,
                   image_features_every: int = 0,
                   keep_sightings: bool = False) -> TeachRun:
    """Build the teach map of a bag.

    Args:
        detector: what detects the objects (default: :func:`make_detector`, the ``detector``
            node's as config/detector.yaml sets it: its model, threshold, classes and tiles).
        detections: ``'detector'`` (run the ONNX model) or ``'ground_truth'`` (the bag's
            ``/ground_truth/detections``, for ablations in the simulator).
        image_features_every: > 0: keep ORB features of every n-th tracked frame's map points
            (``run.image_keyframes``, for the image-relocalisation baseline).
        mount: the camera on the base (default: ``CameraMount()``, config/<node>.yaml's): the
            floor's orientation, the metric scale, the true camera positions of a simulation.
        keep_sightings: keep every frame's lifted sightings in ``run.sightings`` (to score the
            lifting itself, ``bench mapping``).
    """
    from semantic_vtr import conversions as cv
    from semantic_vtr.io.bag import deserialize
    streams = BagStreams(bag)
    assert streams.camera is not None
    # the teach graph's stages (slam_frontend, semantic_mapper in teach mode), in its order
    mount = mount or CameraMount()
    slam = SlamStage(SlamStageConfig(slam=replace(slam_config or SlamConfig(), mount=mount),
                                     keyframe_adjustment='inline'), streams.camera)
    mapping = MappingStage(MappingStageConfig(mapper=mapper_config or MapperConfig(),
                                              mount=mount, mode='teach'), streams.camera)
    det = None
    gt_dets: dict[int, DetectionArray] = {}
    if detections == 'ground_truth':
        for m in streams.reader.messages(['/ground_truth/detections']):
            d = cv.msg_to_detections(deserialize(m))
            gt_dets[d.stamp_ns] = d
    else:
        det = detector or make_detector()
    assert slam.slam is not None and mapping.mapper is not None
    run = TeachRun(TeachMap((), ()), mapping.mapper, slam.slam)
    orb = cv2.ORB_create() if image_features_every > 0 else None
    for k, fr in enumerate(streams.frames()):
        if max_frames is not None and k >= max_frames:
            break
        run.frames += 1
        gray = cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2GRAY)
        why = slam.refuse(fr.stamp_ns, gray.shape[1], gray.shape[0])
        if why is not None:
            run.refused[why] += 1
            continue
        step = slam.process(gray, fr.stamp_ns, fr.odom)
        if mapping.new_map(step.map_id):  # a new SLAM map: the objects so far are elsewhere
            LOG.warning('SLAM started a new map at frame %d: the objects so far are dropped',
                        run.frames)
        keyframes = slam.finish()
        if keyframes is not None:
            mapping.set_keyframes(keyframes)
        mapping.set_metric_scale(step.metric_scale)
        out = step.frame
        if out.T_map_cam is None:
            continue
        run.tracked += 1
        if orb is not None and run.tracked % image_features_every == 0:
            kf = keyframe_features(orb, gray, fr.stamp_ns, out.T_map_cam, out.points_xyz,
                                   out.points_uv, out.point_ids)
            if kf is not None:
                run.image_keyframes.append(kf)
        run.camera_positions.append(out.T_map_cam[:3, 3].copy())
        run.true_camera_xy.append(None if fr.true_pose is None else
                                  camera_position_from_base(fr.true_pose, mount.forward_m))
        dets = det.detect(fr.image_bgr, fr.stamp_ns) if det is not None else \
            gt_dets.get(fr.stamp_ns, DetectionArray(fr.stamp_ns, '', 1, 1))
        t0 = time.perf_counter()
        T = pose_as_sent(out.T_map_cam)
        mapping.update(fr.stamp_ns, T, out.points_xyz, out.points_uv, dets)
        run.mapping_ms.append((time.perf_counter() - t0) * 1e3)
        if keep_sightings and mapping.mapper.last_sightings:
            run.sightings.append((T, fr.true_pose, mapping.mapper.last_sightings))
    run.undecodable = streams.undecodable
    meta: dict[str, Any] = {'bag': str(bag), 'frames': run.frames, 'tracked_frames': run.tracked,
                            'lifting': run.mapper.cfg.lifting, 'mapper_stats': run.mapper.stats}
    meta.update({f'bag_{k}': v for k, v in streams.metadata.items()})
    route = streams.true_route()
    if route is not None:  # a simulated teach run: where the route starts and ends in the world
        meta['ground_truth_route'] = route
    teach = mapping.teach_map(meta)
    # what the detector keeps (all its classes), not only the labels it fired on
    run.teach_map = replace(teach, detector_model=det.model_name if det is not None else
                            'ground_truth', detector_classes=tuple(
                                det.class_names[i] for i in np.flatnonzero(det._keep))
                            if det is not None else ())
    return run
