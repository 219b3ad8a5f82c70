"""Where along the taught route a teach map can relocalise a robot.

The relocaliser accepts a fix only when at least ``min_inliers`` teach objects at as many
distinct places agree (and, of fewer than ``min_labels`` labels, only when no permutation of
them explains nearly as much); the repeat run sees the objects within the view check's depth
(``view_depth_m``) of where it is. A stretch of the route whose surroundings hold fewer such
objects is one where a repeat start cannot be relocalised however long it searches: in sparse
rooms (objects the detector misses, a row of chairs along one wall) that is most failures of
the generated worlds (docs/benchmarks.md). :func:`route_coverage` says so when the map is made,
from the map alone, with the relocaliser's own thresholds.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.relocalization import distinct_places, inlier_threshold, ObjectSet, \
    RobustConfig
from semantic_vtr.core.teach_map import TeachMap

__all__ = ['RouteCoverage', 'route_coverage', 'coverage_warning']

# below this share of the route relocalisable, the teach tools warn
WARN_BELOW = 0.5


@dataclass(frozen=True)
class RouteCoverage:
    """Per teach keyframe, the teach objects around it that a relocalisation could use."""

    places: NDArray[np.int64]  # distinct places of the teach objects within radius_m
    labels: NDArray[np.int64]  # distinct labels among them
    covered: NDArray[np.bool_]  # enough places of enough labels: a fix is possible there
    fraction: float  # of the route's length (keyframes weighted by the route around them)
    radius_m: float
    min_places: int
    min_labels: int

    def to_dict(self) -> dict[str, float | int]:
        return {'fraction': round(self.fraction, 3), 'radius_m': self.radius_m,
                'min_places': self.min_places, 'min_labels': self.min_labels}

    def summary(self) -> str:
        return (f'relocalisable along {100.0 * self.fraction:.0f} % of the route '
                f'({self.min_places}+ objects at distinct places, of {self.min_labels}+ labels, '
                f'within {self.radius_m:g} m)')

    def warning(self) -> str | None:
        """What the teach tools warn of below ``WARN_BELOW`` of the route, else None."""
        if self.fraction >= WARN_BELOW:
            return None
        return (f'teach map {self.summary()}: a repeat that starts away from those stretches '
                'will not relocalise; teach where more objects are in view, or drive past them '
                '(and keep the detector on tiles for teach and repeat, config/detector.yaml: '
                'they find small and far objects)')


def route_coverage(teach: TeachMap, config: RobustConfig | None = None
                   ) -> RouteCoverage | None:
    """The coverage of ``teach``'s route with the relocaliser's ``config`` (default: its
    defaults, which config/relocalizer.yaml holds); None without keyframes or a metric scale
    (the view depth is in metres)."""
    cfg = config or RobustConfig()
    upm = teach.metric_scale
    if not teach.keyframes or not upm or upm <= 0:
        return None
    objects, _ = ObjectSet.from_objects(teach.objects).finite()
    radius = cfg.view_depth_m[1] / upm
    tau = inlier_threshold(replace(cfg, teach_m_per_unit=upm), objects)
    route = np.array([k.position[:2] for k in teach.keyframes], dtype=np.float64)
    xy = objects.positions[:, :2]
    labels = np.array(objects.labels, dtype=object)
    near = np.linalg.norm(route[:, None, :] - xy[None, :, :], axis=2) <= radius  # (K, M)
    places = np.array([distinct_places(xy[n], cfg.same_place_rel * tau) for n in near],
                      dtype=np.int64)
    n_labels = np.array([len(set(labels[n])) for n in near], dtype=np.int64)
    covered = (places >= cfg.min_inliers) & (n_labels >= cfg.min_labels)
    seg = np.linalg.norm(np.diff(route, axis=0), axis=1)
    weight = np.zeros(len(route))
    weight[:-1] += seg / 2.0
    weight[1:] += seg / 2.0
    fraction = float(weight[covered].sum() / weight.sum()) if weight.sum() > 0 else \
        float(covered.mean())
    return RouteCoverage(places, n_labels, covered, fraction, cfg.view_depth_m[1],
                         cfg.min_inliers, cfg.min_labels)


def coverage_warning(teach: TeachMap, config: RobustConfig | None = None) -> str | None:
    """A warning for a teach map relocalisable along less than half its route, else None."""
    cov = route_coverage(teach, config)
    return None if cov is None else cov.warning()
