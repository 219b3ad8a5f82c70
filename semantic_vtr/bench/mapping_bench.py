"""``semantic-vtr bench mapping``: the teach map built from a simulator bag against the scenario's
ground truth, both lifting methods side by side."""
from __future__ import annotations

import math
from pathlib import Path
import statistics
import tempfile
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from semantic_vtr.bench.matching import iou_matrix
from semantic_vtr.core.engine.detection_stage import make_detector
from semantic_vtr.core.mapper import MapperConfig
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.io.bag_sources import BagStreams
from semantic_vtr.io.evaluation import slam_alignment
from semantic_vtr.io.offline_teach import teach_from_bag
from semantic_vtr.share import config_path
from semantic_vtr.sim.assets import ensure_assets, load_model_specs
from semantic_vtr.sim.scenario import load_scenario, resolve_scenario, Scenario
from semantic_vtr.sim.world import camera_model, default_cache_dir

__all__ = ['ground_truth_objects', 'map_objects_in_world', 'pair_with_truth', 'evaluate_map',
           'run']

MIN_CLEAN_VIEWS = 4  # of every third frame: about 1.2 s of the teach run in clean view
TEACH_TILES = 3  # the detector's crops in the tiled teach run
DETECTABLE = {'chair', 'potted plant', 'tv', 'couch', 'teddy bear', 'bottle', 'laptop'}


def ground_truth_objects(sc: Scenario) -> list[tuple[str, str, np.ndarray]]:
    specs = load_model_specs(config_path('sim_models.yaml'))
    models = ensure_assets(specs, default_cache_dir(), sorted({o.model for o in sc.objects}))
    return [(o.name, specs[o.model].label,
             np.array([o.x, o.y, o.z + models[o.model].size_m[2] / 2.0])) for o in sc.objects]


def _ahead_left(x: float, y: float, yaw: float, c: np.ndarray) -> tuple[float, float]:
    """Point ``c`` ahead of and to the left of a viewer at ``(x, y)`` facing ``yaw``."""
    d = c[:2] - np.array([x, y])
    return (float(d[0] * math.cos(yaw) + d[1] * math.sin(yaw)),
            float(-d[0] * math.sin(yaw) + d[1] * math.cos(yaw)))


def seen_objects(sc: Scenario, bag: Path, gt: list[tuple[str, str, np.ndarray]],
                 max_range_m: float = 3.5, min_frames: int = 10) -> set[str]:
    """Objects whose centre is in view and within range in enough frames of the run."""
    cam = camera_model(sc)
    counts = {n: 0 for n, _, _ in gt}
    for fr in BagStreams(bag).frames():
        if fr.true_pose is None:
            continue
        x, y, yaw = fr.true_pose
        for name, _, c in gt:
            fwd, left = _ahead_left(x, y, yaw, c)
            if 0.3 < fwd < max_range_m and abs(cam.fx * left / fwd) < cam.width / 2 * 0.9:
                counts[name] += 1
    return {n for n, k in counts.items() if k >= min_frames}


def clean_view_counts(sc: Scenario, bag: Path, every: int = 3, min_area_fraction: float = 0.02
                      ) -> tuple[dict[str, int], dict[str, int]]:
    """Per object: in how many of every ``every``-th frame of the run (its true pose rendered
    again) it is in clean view -- not truncated, >= ``min_area_fraction`` of the image, at most
    20 % occluded (:func:`~semantic_vtr.bench.sim_bench.clean_views`, the detector recall's
    definition) -- and in how many it is so at any size (>= 0.05 % of the image, the
    ground-truth boxes' floor)."""
    from semantic_vtr.bench.sim_bench import clean_views
    from semantic_vtr.sim.world import SimWorld
    world = SimWorld(sc, segmentation=True)
    image_px = world.camera.width * world.camera.height
    clean = {o.name: 0 for o in sc.objects}
    any_size = dict(clean)
    try:
        for k, fr in enumerate(BagStreams(bag).frames()):
            if k % every or fr.true_pose is None:
                continue
            world.set_robot_pose(*fr.true_pose)
            for b in clean_views(world, world.ground_truth_boxes(), min_area_fraction=0.0005):
                any_size[b.name] += 1
                clean[b.name] += b.area_px >= min_area_fraction * image_px
    finally:
        world.close()
    return clean, any_size


def detector_hits(sc: Scenario, bag: Path, gt: list[tuple[str, str, np.ndarray]],
                  max_range_m: float = 8.0, tiles: int = 0) -> dict[str, int]:
    """Per object: the frames in which the real detector fires on it, i.e. a box of its
    label holds the projection of its centre (at any range in the room). Tells the mapper's
    misses from the detector's."""
    det = make_detector(tiles=tiles)
    cam = camera_model(sc)
    fwd_m, height_m = sc.camera.forward_m, sc.camera.height_m  # the optical centre on base_link
    hits = {n: 0 for n, _, _ in gt}
    for fr in BagStreams(bag).frames():
        if fr.true_pose is None:
            continue
        x, y, yaw = fr.true_pose
        cx, cy = x + fwd_m * math.cos(yaw), y + fwd_m * math.sin(yaw)
        boxes = [(d.label, d.bbox.corners)
                 for d in det.detect(fr.image_bgr, fr.stamp_ns).detections]
        for name, label, c in gt:
            fwd, left = _ahead_left(cx, cy, yaw, c)
            if not 0.3 < fwd < max_range_m:
                continue
            u = cam.cx - cam.fx * left / fwd
            v = cam.cy - cam.fy * (c[2] - height_m) / fwd
            if any(lbl == label and x0 <= u <= x1 and y0 <= v <= y1
                   for lbl, (x0, y0, x1, y1) in boxes):
                hits[name] += 1
    return hits


RANGE_BANDS_M = (0.0, 3.0, 4.5, 100.0)  # the sightings' error by the true range of the object


def sighting_errors(sc: Scenario, run: Any, camera_height_m: float) -> dict[str, Any]:
    """Each lifted sighting of ``run`` (``teach_from_bag(..., keep_sightings=True)``) against
    the true centre of the object whose ground-truth box (the frame rendered again from its
    true pose) overlaps its box most: the error in the floor plane and the ratio of lifted to
    true range, by lifting (ground contact, tracked points) and by the true range. Tells the
    lifting's own error from the fusion's."""
    from semantic_vtr.sim.world import SimWorld
    s, R, t = slam_alignment(run, camera_height_m)
    rows: dict[tuple[str, int], list[tuple[float, float]]] = {}
    world = SimWorld(sc, segmentation=True)
    try:
        centres = {o.name: world.object_centre(i) for i, o in enumerate(world.objects)}
        for T, true_pose, sightings in run.sightings:
            if true_pose is None:
                continue
            world.set_robot_pose(*true_pose)
            boxes = world.ground_truth_boxes()
            cam = s * R @ T[:3, 3] + t
            for o in sightings:
                g = _best_overlap(o, boxes)
                if g is None:
                    continue
                c, p = centres[g.name][:2], (s * R @ o.position + t)[:2]
                true_range = float(np.linalg.norm(c - cam[:2]))
                band = int(np.searchsorted(RANGE_BANDS_M, true_range, side='right')) - 1
                kind = 'ground_contact' if o.n_points == 0 else 'points'
                rows.setdefault((kind, band), []).append(
                    (float(np.linalg.norm(p - c)), float(np.linalg.norm(p - cam[:2])) /
                     true_range))
    finally:
        world.close()
    out: dict[str, Any] = {}
    for (kind, band), v in sorted(rows.items()):
        e = np.array(v)
        lo, hi = RANGE_BANDS_M[band], RANGE_BANDS_M[band + 1]
        out.setdefault(kind, {})[f'{lo:g}-{hi:g} m'] = {
            'sightings': len(e), 'median_error_m': round(float(np.median(e[:, 0])), 3),
            'over_0_3_m': round(float(np.mean(e[:, 0] > 0.3)), 3),
            'median_range_ratio': round(float(np.median(e[:, 1])), 3)}
    return out


def _best_overlap(o: Any, boxes: list[Any]) -> Any:
    """The ground-truth box of ``o``'s label that overlaps its box most (IoU), None if none."""
    same = [g for g in boxes if g.label == o.label]
    if not same:
        return None
    iou = iou_matrix(np.array(o.box), np.array([[g.x_min, g.y_min, g.x_max, g.y_max]
                                               for g in same]))[0]
    best = int(np.argmax(iou))
    return same[best] if iou[best] > 0 else None


def map_objects_in_world(run: Any, camera_height_m: float = CameraMount().height_m
                         ) -> np.ndarray:
    """The teach map's object positions ``(N, 3)`` in the world, through the run's SLAM ->
    truth alignment (:func:`~semantic_vtr.io.evaluation.slam_alignment`)."""
    s, R, t = slam_alignment(run, camera_height_m)
    return np.array([s * R @ np.array(o.position) + t
                     for o in run.teach_map.objects]).reshape(-1, 3)


def pair_with_truth(pos: np.ndarray, labels: list[str], gt: list[tuple[str, str, np.ndarray]],
                    max_match_m: float = 0.6) -> list[tuple[int, int, float]]:
    """One-to-one pairs ``(map object, true object, distance [m])`` of the same label within
    ``max_match_m`` on the floor, the total distance least (the Hungarian assignment)."""
    cost = np.full((len(labels), len(gt)), 1e6)
    for i, label in enumerate(labels):
        for j, (_, lbl, c) in enumerate(gt):
            if label == lbl:
                d = float(np.linalg.norm(pos[i, :2] - c[:2]))
                if d < max_match_m:
                    cost[i, j] = d
    rows, cols = linear_sum_assignment(cost) if len(labels) and len(gt) else ([], [])
    return [(int(i), int(j), float(cost[i, j])) for i, j in zip(rows, cols) if cost[i, j] < 1e6]


def evaluate_map(run: Any, gt: list[tuple[str, str, np.ndarray]], seen: set[str],
                 max_match_m: float = 0.6, hits: dict[str, int] | None = None,
                 min_hits: int = 5, clean: set[str] | None = None,
                 unoccluded: set[str] | None = None,
                 camera_height_m: float = CameraMount().height_m) -> dict[str, Any]:
    """The map against the ground truth. ``seen``: objects in view and in range in enough
    frames; ``clean``: objects in clean view (unoccluded, not truncated, large enough) in
    enough frames -- with it, *detectable* (the issue's "classes the detector recognises, seen
    unoccluded") means in both, and the in-view-only figure is kept as ``in_view_*``."""
    objs = run.teach_map.objects
    pos = map_objects_in_world(run, camera_height_m)
    matches = pair_with_truth(pos, [o.label for o in objs], gt, max_match_m)
    in_view = {n for n, lbl, _ in gt if lbl in DETECTABLE and n in seen}
    detectable = in_view if clean is None else in_view & clean
    mapped = {gt[j][0] for _, j, _ in matches}
    errors = [e for _, _, e in matches]
    chairs = [gt[j][0] for i, j, _ in matches if objs[i].label == 'chair']
    matched_objs = {i for i, _, _ in matches}
    spurious = []  # each unmatched landmark: label, the nearest true object of its label [m]
    for i, o in enumerate(objs):
        if i in matched_objs:
            continue
        same = [(float(np.linalg.norm(pos[i, :2] - c[:2])), n) for n, lbl, c in gt
                if lbl == o.label]
        d, n = min(same) if same else (float('nan'), None)
        spurious.append({'label': o.label, 'nearest': n, 'distance_m': round(d, 3),
                         'observations': o.observations})
    extra: dict[str, Any] = {}
    if hits is not None:  # the detectable objects the detector fires on in >= min_hits frames
        fired = {n for n in detectable if hits.get(n, 0) >= min_hits}
        extra = {'detector_frames_per_object': {n: hits.get(n, 0) for n in sorted(detectable)},
                 'detected_objects': sorted(fired),
                 'detected_mapped_fraction': round(len(fired & mapped) / max(1, len(fired)), 3)}
    return {
        'objects_in_map': len(objs), 'matched': len(matches),
        'median_position_error_m': round(statistics.median(errors), 3) if errors else None,
        'position_errors_m': {gt[j][0]: round(e, 3) for _, j, e in matches},
        'detectable_objects': sorted(detectable),
        'detectable_mapped_fraction': round(len(detectable & mapped) / max(1, len(detectable)),
                                            3),
        'in_view_objects': sorted(in_view),
        'in_view_mapped_fraction': round(len(in_view & mapped) / max(1, len(in_view)), 3),
        **({} if unoccluded is None else {
            'unoccluded_any_size_objects': sorted(in_view & unoccluded),
            'unoccluded_any_size_mapped_fraction': round(
                len(in_view & unoccluded & mapped) / max(1, len(in_view & unoccluded)), 3)}),
        'spurious_landmarks': len(objs) - len(matches),
        'spurious': spurious,
        'distinct_chairs_mapped': len(set(chairs)),
        'mapping_ms_median': round(statistics.median(run.mapping_ms), 3) if run.mapping_ms
        else None, **extra,
    }


def run(scenario: str = 'lab', bag: Path | None = None) -> dict[str, Any]:
    from semantic_vtr.share import share_dir
    sc = load_scenario(resolve_scenario(scenario))
    bag = bag or share_dir() / 'bags' / f'{sc.name}_teach.mcap'
    if not bag.is_file():  # a scenario without a committed bag (a generated world): record it
        from semantic_vtr.io.sim_recorder import plan_runs, record_run
        with tempfile.TemporaryDirectory() as tmp:
            teach = Path(tmp) / f'{sc.name}_teach.mcap'
            record_run(sc, plan_runs(sc)[0], teach)
            return run(scenario, teach)
    gt = ground_truth_objects(sc)
    seen = seen_objects(sc, bag, gt)
    views, any_size = clean_view_counts(sc, bag)
    clean = {n for n, k in views.items() if k >= MIN_CLEAN_VIEWS}
    unoccluded = {n for n, k in any_size.items() if k >= MIN_CLEAN_VIEWS}
    hits = {t: detector_hits(sc, bag, gt, tiles=t) for t in (0, TEACH_TILES)}
    out: dict[str, Any] = {'bag': bag.name, 'scenario': sc.name,
                           'clean_views_per_object': views,
                           'unoccluded_views_per_object': any_size, 'methods': {}}
    for name, cfg, dets, tiles in (
            ('robust', MapperConfig(), 'detector', 0),
            (f'robust_{TEACH_TILES}_tiles', MapperConfig(), 'detector', TEACH_TILES),
            ('paper', MapperConfig(lifting='paper', fusion='paper'), 'detector', 0),
            ('robust_ground_truth_boxes', MapperConfig(), 'ground_truth', 0)):
        r = teach_from_bag(bag, make_detector(tiles=tiles) if dets == 'detector' else None,
                           mapper_config=cfg, detections=dets, mount=sc.camera.mount,
                           keep_sightings=name == 'robust')
        row = evaluate_map(r, gt, seen, hits=hits[tiles] if dets == 'detector' else None,
                           clean=clean, unoccluded=unoccluded,
                           camera_height_m=sc.camera.height_m)
        if r.sightings:  # the default's lifting itself, sighting by sighting
            row['sightings'] = sighting_errors(sc, r, sc.camera.height_m)
        with tempfile.TemporaryDirectory() as tmp:
            row['map_file_bytes'] = r.teach_map.save(Path(tmp) / 'm.json').stat().st_size
        out['methods'][name] = row
    return out
