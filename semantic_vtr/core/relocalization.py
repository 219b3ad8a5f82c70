"""Object-based relocalisation: the 4-DoF similarity from the repeat map to the teach map.

Both maps are gravity aligned (z up), so the transform is a scale ``s``, a yaw ``theta`` about z
and a translation ``(tx, ty)`` in the horizontal plane, plus a vertical offset ``tz``:

    p_teach = s * Rz(theta) @ p_repeat + t

Two estimators:

* :func:`relocalize_paper` -- the published best-pair method (Mahdavian, Yin, Chen): for every
  pair of objects whose labels appear in both maps, a 2D frame with its y axis from object i to
  object j; the scale from the pair lengths; the position errors of all objects in the pair
  frames; the sum over the smallest half; the best pair wins. It is the baseline.
* :func:`relocalize_robust` -- the project's estimator: two-correspondence hypotheses that allow
  repeated labels, scored with a truncated (MSAC) cost over nearest same-label objects, exhaustive
  or sampled within a budget, refined by a closed-form 2D Umeyama fit over a one-to-one
  (Hungarian) assignment from which a place the fit of the others misses by over two inlier
  distances is dropped (:func:`_supported`), minimum-evidence rules and a margin over the
  second-best *distinct* hypothesis; its confidence is the probability that no chance
  alignment explains as many objects at distinct places (:func:`chance_confidence`, from the
  other hypotheses' inlier counts in the same maps). :class:`Relocalizer` re-estimates as the
  repeat map grows, with the previous estimate as a prior that is never locked in.

Distances are in teach-map units; thresholds are relative to the teach map's size unless a
metric scale is given.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import enum
import math
from typing import Sequence, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.core.geometry import wrap_angle
from semantic_vtr.core.params import param
from semantic_vtr.core.visibility import check_views

if TYPE_CHECKING:
    from semantic_vtr.core.schemas import RelocalizationMessage

__all__ = ['RelocState', 'Similarity4', 'RelocalizationResult', 'RobustConfig',
           'relocalize_paper', 'relocalize_robust', 'Relocalizer', 'ObjectSet',
           'SCALE_SOURCES', 'inlier_threshold', 'with_scale_prior', 'distinct_places']


class RelocState(str, enum.Enum):
    NOT_RELOCALISED = 'NOT_RELOCALISED'
    RELOCALISED = 'RELOCALISED'
    AMBIGUOUS = 'AMBIGUOUS'


@dataclass(frozen=True)
class Similarity4:
    """``p_teach = scale * Rz(yaw) @ p_repeat + translation``."""

    scale: float
    yaw_rad: float
    translation: tuple[float, float, float]

    @property
    def matrix(self) -> NDArray[np.float64]:
        """4x4 homogeneous matrix (scale in the rotation block)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        T = np.eye(4)
        T[:3, :3] = self.scale * np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        T[:3, 3] = self.translation
        return T

    def apply(self, points: NDArray[np.floating]) -> NDArray[np.float64]:
        """Transform repeat-map points ``(N, 3)`` into the teach map."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        T = self.matrix
        return p @ T[:3, :3].T + T[:3, 3]

    def apply_pose(self, T_repeat_cam: NDArray[np.floating]) -> NDArray[np.float64]:
        """A rigid pose in the repeat map -> the same pose in the teach map (rotation kept
        orthonormal, position scaled)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        T = np.eye(4)
        T[:3, :3] = Rz @ np.asarray(T_repeat_cam)[:3, :3]
        T[:3, 3] = self.apply(np.asarray(T_repeat_cam)[:3, 3])[0]
        return T

    def compose(self, other: Similarity4) -> Similarity4:
        """``self o other``: apply ``other`` first."""
        T = self.matrix @ other.matrix
        return Similarity4(self.scale * other.scale,
                           float(wrap_angle(self.yaw_rad + other.yaw_rad)),
                           (float(T[0, 3]), float(T[1, 3]), float(T[2, 3])))

    def inverse(self) -> Similarity4:
        inv_s = 1.0 / self.scale
        c, s = math.cos(-self.yaw_rad), math.sin(-self.yaw_rad)
        t = np.asarray(self.translation)
        ti = -inv_s * np.array([c * t[0] - s * t[1], s * t[0] + c * t[1], t[2]])
        return Similarity4(inv_s, -self.yaw_rad, (float(ti[0]), float(ti[1]), float(ti[2])))


@dataclass(frozen=True)
class RelocalizationResult:
    """What a relocalisation says, published on ``vtr/relocalization``."""

    state: RelocState
    reason: str
    transform: Similarity4 | None = None
    matches: tuple[tuple[int, int], ...] = ()  # (repeat object id, teach object id)
    inliers: int = 0
    residual_rms: float = float('nan')  # teach-map units
    confidence: float = 0.0
    second_best_inliers: int = 0
    hypotheses: int = 0
    method: str = 'robust'
    yaw_std_rad: float = float('nan')  # predicted 1-sigma yaw error (residual and geometry)
    position_std: float = float('nan')  # predicted 1-sigma error at the matched objects' centre
    # the view check's teach object ids: those the transform puts in view of the repeat
    # keyframes, and of those the ones with no repeat object of their label near (empty where
    # no check ran)
    view_expected: tuple[int, ...] = ()
    view_missed: tuple[int, ...] = ()
    places: int = 0  # distinct places of the matched teach objects (toward min_inliers)
    # not a fix, but a search hint (Relocalizer: RobustConfig.hypothesis_min_inliers)
    hypothesis: bool = False

    @property
    def ok(self) -> bool:
        return self.state == RelocState.RELOCALISED and self.transform is not None

    def to_message(self, stamp_ns: int) -> 'RelocalizationMessage':
        """The ``vtr/relocalization`` document of this result."""
        from semantic_vtr.core.schemas import RelocalizationMessage
        t = self.transform
        finite = (lambda v: v if math.isfinite(v) else None)  # noqa: E731
        return RelocalizationMessage(
            stamp_ns=stamp_ns, state=self.state.value, reason=self.reason, method=self.method,
            scale=None if t is None else t.scale, yaw_rad=None if t is None else t.yaw_rad,
            translation=None if t is None else t.translation, inliers=self.inliers,
            confidence=float(self.confidence), matches=self.matches,
            residual_rms=finite(self.residual_rms), yaw_std_rad=finite(self.yaw_std_rad))

    def to_dict(self) -> dict[str, object]:
        t = self.transform
        return {
            'state': self.state.value, 'reason': self.reason, 'method': self.method,
            'scale': None if t is None else t.scale,
            'yaw_rad': None if t is None else t.yaw_rad,
            'translation': None if t is None else list(t.translation),
            'matches': [list(m) for m in self.matches], 'inliers': self.inliers,
            'residual_rms': None if not math.isfinite(self.residual_rms) else self.residual_rms,
            'confidence': round(self.confidence, 4),
            'second_best_inliers': self.second_best_inliers, 'hypotheses': self.hypotheses,
            'yaw_std_rad': None if not math.isfinite(self.yaw_std_rad) else self.yaw_std_rad,
            'position_std': None if not math.isfinite(self.position_std) else self.position_std,
            'places': self.places, 'hypothesis': self.hypothesis,
        }


@dataclass(frozen=True)
class ObjectSet:
    """Objects of one map as arrays: ids ``(N,)``, labels ``(N,)``, positions ``(N, 3)``."""

    ids: NDArray[np.int64]
    labels: tuple[str, ...]
    positions: NDArray[np.float64]

    @classmethod
    def from_objects(cls, objects: Sequence[object]) -> ObjectSet:
        """From :class:`~semantic_vtr.core.schemas.MapObject` (anything with id/label/position)."""
        ids = np.array([int(o.id) for o in objects], dtype=np.int64)  # type: ignore[attr-defined]
        labels = tuple(str(o.label) for o in objects)  # type: ignore[attr-defined]
        pos = np.array([o.position for o in objects], dtype=np.float64  # type: ignore[attr-defined]
                       ).reshape(-1, 3)
        return cls(ids, labels, pos)

    def finite(self) -> tuple[ObjectSet, int]:
        """Drop objects with non-finite positions; also return how many were dropped."""
        good = np.isfinite(self.positions).all(axis=1)
        if good.all():
            return self, 0
        return self.select(good), int((~good).sum())

    def select(self, keep: NDArray[np.bool_]) -> ObjectSet:
        """The objects where ``keep`` (``(N,)`` bool) is true."""
        idx = np.flatnonzero(keep)
        return ObjectSet(self.ids[idx], tuple(self.labels[i] for i in idx), self.positions[idx])

    def __len__(self) -> int:
        return len(self.ids)


def _scale_of(teach: ObjectSet) -> float:
    """RMS distance of the teach objects to their centroid in the plane (map units)."""
    xy = teach.positions[:, :2]
    if len(xy) < 2:
        return 1.0
    r = float(np.sqrt(((xy - xy.mean(axis=0)) ** 2).sum(axis=1).mean()))
    return r if r > 1e-9 else 1.0


def _similarity_from_two(r: NDArray[np.float64], t: NDArray[np.float64]
                         ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closed-form 2D similarity from two point pairs, vectorised.

    Args:
        r: repeat points ``(H, 2, 2)`` (hypothesis, point a/b, xy).
        t: teach points ``(H, 2, 2)``.

    Returns:
        ``(scale (H,), yaw (H,), translation (H, 2))``; NaN for degenerate pairs.
    """
    zr = (r[:, 1, 0] - r[:, 0, 0]) + 1j * (r[:, 1, 1] - r[:, 0, 1])
    zt = (t[:, 1, 0] - t[:, 0, 0]) + 1j * (t[:, 1, 1] - t[:, 0, 1])
    with np.errstate(divide='ignore', invalid='ignore'):
        a = np.where(np.abs(zr) > 1e-12, zt / zr, np.nan)
    scale = np.abs(a)
    yaw = np.angle(a)
    ra = r[:, 0, 0] + 1j * r[:, 0, 1]
    ta = t[:, 0, 0] + 1j * t[:, 0, 1]
    b = ta - a * ra
    return scale, yaw, np.stack([b.real, b.imag], axis=1)


def _pair_transforms(H: NDArray[np.int64], R: NDArray[np.float64], T: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_similarity_from_two` of hypotheses ``H`` (rows: repeat a, repeat b, teach a',
    teach b') over the plane positions ``R`` (repeat) and ``T`` (teach); empty for none."""
    if not len(H):
        return np.zeros(0), np.zeros(0), np.zeros((0, 2))
    return _similarity_from_two(np.stack([R[H[:, 0]], R[H[:, 1]]], axis=1),
                                np.stack([T[H[:, 2]], T[H[:, 3]]], axis=1))


def _plausible(scale: NDArray[np.float64], scales: tuple[float, float]) -> NDArray[np.bool_]:
    """Which scales are finite and within ``scales`` (low, high)."""
    return np.isfinite(scale) & (scale >= scales[0]) & (scale <= scales[1])


def _umeyama_2d(src: NDArray[np.float64], dst: NDArray[np.float64]
                ) -> tuple[float, float, NDArray[np.float64]]:
    """Least-squares 2D similarity (scale, yaw, t) with ``dst ~ s R src + t``, no reflection."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    var = float((a ** 2).sum())
    # complex form: argmin |b - z a|^2 over complex z = s e^{i theta}
    za = a[:, 0] + 1j * a[:, 1]
    zb = b[:, 0] + 1j * b[:, 1]
    z = complex((np.conj(za) * zb).sum() / var) if var > 1e-18 else 1.0 + 0j
    s, yaw = abs(z), math.atan2(z.imag, z.real)
    c, sn = math.cos(yaw), math.sin(yaw)
    t = md - s * np.array([c * ms[0] - sn * ms[1], sn * ms[0] + c * ms[1]])
    return s, yaw, t


# ================================================================================ paper
def relocalize_paper(teach: ObjectSet, repeat: ObjectSet) -> RelocalizationResult:
    """The paper's best-pair algorithm, as published (the baseline).

    For every pair of repeat objects (i, j) and every teach pair with the same labels, build the
    pair frames (origin at object i, y axis from i to j, x = y x up), the scale
    ``s_ij = |m_i m_j|_teach / |m_i m_j|_repeat``, express every object of both maps in its pair
    frame, take each repeat object's position error to the same-label teach object (the nearest
    one when a label repeats), sort the errors and sum the smallest half. The pair with the
    smallest sum gives ``T* = T(teach <- pair) T(pair <- repeat)`` and ``s*``.

    With unique labels (the paper's mapper policy) each label names one object per map and this
    is exactly the published method; with repeated labels the label-only matching is ambiguous,
    which is where the method is expected to break.
    """
    teach, _ = teach.finite()
    repeat, dropped = repeat.finite()
    common = sorted(set(teach.labels) & set(repeat.labels))
    if len(common) < 2 and not any(repeat.labels.count(c) >= 2 and teach.labels.count(c) >= 2
                                   for c in common):
        return RelocalizationResult(RelocState.NOT_RELOCALISED,
                                    f'fewer than two objects in common ({len(common)} shared '
                                    f'label(s))', method='paper')
    rl = np.array(repeat.labels, dtype=object)
    tl = np.array(teach.labels, dtype=object)
    same = rl[:, None] == tl[None, :]  # (Nr, Nt)
    # hypotheses: (repeat i, repeat j, teach i', teach j') with matching labels
    ri, rj = np.nonzero(~np.eye(len(repeat), dtype=bool))
    hyp = []
    for a, b in zip(ri, rj):
        ta = np.flatnonzero(same[a])
        tb = np.flatnonzero(same[b])
        for x in ta:
            for y in tb:
                if x != y:
                    hyp.append((a, b, x, y))
    if not hyp:
        return RelocalizationResult(RelocState.NOT_RELOCALISED, 'no object pair in common',
                                    method='paper')
    H = np.array(hyp, dtype=np.int64)
    R, T = repeat.positions[:, :2], teach.positions[:, :2]
    scale, yaw, trans = _pair_transforms(H, R, T)
    valid = np.isfinite(scale) & (scale > 0)
    # position error of every repeat object (with a label in the teach map) in the pair frame
    d = np.sqrt(_nearest_same_label(scale, yaw, trans, R, T, same))  # (H, Nr)
    has = same.any(axis=1)
    d = d[:, has]
    k = max(1, int(math.ceil(d.shape[1] / 2)))
    err = np.sort(d, axis=1)[:, :k].sum(axis=1)
    err[~valid] = np.inf
    best = int(np.argmin(err))
    if not math.isfinite(err[best]):
        return RelocalizationResult(RelocState.NOT_RELOCALISED, 'all object pairs degenerate',
                                    method='paper')
    tz = float(np.median(teach.positions[H[best, 2:], 2] -
                         scale[best] * repeat.positions[H[best, :2], 2]))
    sim = Similarity4(float(scale[best]), float(wrap_angle(float(yaw[best]))),
                      (float(trans[best, 0]), float(trans[best, 1]), tz))
    res = d[best]
    matches = ((int(repeat.ids[H[best, 0]]), int(teach.ids[H[best, 2]])),
               (int(repeat.ids[H[best, 1]]), int(teach.ids[H[best, 3]])))
    reason = 'best pair' + (f' ({dropped} non-finite objects ignored)' if dropped else '')
    return RelocalizationResult(RelocState.RELOCALISED, reason, sim, matches, inliers=2,
                                residual_rms=float(np.sqrt(np.mean(np.sort(res)[:k] ** 2))),
                                confidence=1.0, hypotheses=len(H), method='paper')


# ================================================================================ robust
@dataclass(frozen=True)
class RobustConfig:
    """Settings of the robust estimator (``relocalizer`` node parameters)."""

    inlier_threshold_rel: float = field(default=0.10, metadata=param(
        "Inlier distance as a fraction of the teach map's size.", '', (0.001, 1.0),
        live=True))
    # object positions are as accurate in a large room as in a small one: with the teach
    # map's metres per unit known, the inlier distance is in metres (a tenth of the map's size
    # was 0.49 m in a 10 m room, where objects moved 0.6 m agreed with a wrong fix)
    inlier_threshold_metric_m: float = field(default=0.3, metadata=param(
        "Inlier distance when the teach map has a metric scale (0: inlier_threshold_rel "
        "always).", 'm', (0.0, 5.0), live=True))
    inlier_threshold_m: float | None = None  # absolute [teach units], overrides both
    teach_m_per_unit: float | None = None  # the teach map's scale (Relocalizer sets it)
    min_inliers: int = field(default=4, metadata=param(
        'Objects that must agree on a fix.', '', (2, 100), live=True))
    # an estimate too weak for a fix steers the search instead (never the pursuit): where the
    # teach map is seen from, the view that would give the objects it lacks (the worlds' runs
    # that never relocalised had 1-3 teach objects in place in their repeat maps, session 23)
    hypothesis_min_inliers: int = field(default=3, metadata=param(
        'An estimate short of a fix, with this many objects agreeing at as many distinct '
        'places and not contradicted by the view check, is a search hypothesis '
        '(vtr/pose_hypothesis): the search drives toward the route where it puts the robot '
        '(0: none).', '', (0, 100), live=True))
    # an agreement of fewer labels than this (chairs alone) is accepted only when no distinct
    # transform found by an exhaustive search explains nearly as many objects: objects of one
    # label permute among themselves (moved_fwd01 and moved_fwd07 once arrived 3.7 m off on
    # four chairs, before this search)
    min_labels: int = field(default=2, metadata=param(
        'Distinct labels among the agreeing objects below which the exhaustive rival search '
        'applies (objects of one label permute among themselves).', '', (1, 100), live=True))
    one_label_margin: int = field(default=2, metadata=param(
        'Objects a fit of fewer than min_labels labels must explain beyond any distinct '
        'transform of the exhaustive search.', '', (1, 100), live=True))
    one_label_min_confidence: float = field(default=0.5, metadata=param(
        'Chance confidence a fit of fewer than min_labels labels must reach as well.', '',
        (0.0, 1.0), live=True))
    rival_hypotheses: int = 20000  # budget of that search (sampled beyond)
    # matched teach objects nearer each other than this many inlier thresholds count as one
    # place toward min_inliers: one thing seen under two labels (a potted plant also taken for
    # a vase, in the teach and in the repeat run) is one piece of evidence, not two (fwd01 once
    # took a fix 2 m off on two chairs and such a plant/vase pair). 0: every object counts
    same_place_rel: float = 1.5
    # each place of an agreement of 4+ places must be where the fit of the others (3+ places,
    # so that fit is over-determined) puts it, within this many inlier distances, or it goes:
    # an object of ordinary leverage that is an inlier passes by construction (its residual
    # from the others is at most 1/(1 - leverage) of its inlier residual), so this removes
    # only a place that carries the fit alone -- a moved object the fit bent toward (world 5's
    # moved_fwd01: a tv moved 0.875 m along its wall, 6 m from a row of 3 chairs, agreed
    # within 0.07 m by turning the fix 4 deg; from the chairs it is 0.83 m off; the robot
    # followed the fix and ended 0.97 m off, session 24). 0: no such test
    support_rel: float = 2.0
    min_margin: int = 1  # best must explain this many more inliers than any distinct rival
    # ... and this many for a first fix (no prior yet): a wrong first fix sends the robot off,
    # a later one only delays it (the search motion keeps adding objects)
    first_fix_margin: int = 1
    # matched objects' heights must agree (after scale and a common offset) within this
    # fraction of the inlier distance (0: no height test)
    height_threshold_tau: float = 0.5
    max_hypotheses: int = field(default=600, metadata=param(
        'Hypothesis budget: exhaustive below it, sampled above.', '', (10, 100000),
        live=True))
    scale_range: tuple[float, float] = (0.05, 20.0)  # plausible repeat->teach scales
    refine_iterations: int = 3
    distinct_yaw_rad: float = math.radians(15.0)
    min_spread_rel: float = 1.5  # inliers must span >= this many inlier thresholds
    prior_bonus: float = 0.5  # inliers credited to the hypothesis agreeing with the prior
    max_yaw_std_rad: float = math.radians(4.0)  # above: AMBIGUOUS (too little spread)
    # when both maps have a metric scale (wheel odometry), the repeat -> teach scale is known:
    # expected_scale = metres per repeat unit / metres per teach unit, within a tolerance
    expected_scale: float | None = None
    scale_tolerance: float = 0.2
    noise_floor_rel: float = 0.25  # assumed position noise >= this fraction of the threshold
    seed: int = 0
    # negative evidence (core/visibility.py; needs the repeat keyframes, the camera and the
    # teach map's metric scale): a fix is refused when at least view_min_missed of the teach
    # objects that its transform puts in view (0.5-3.5 m, 3+ repeat keyframes) are missing
    # from the repeat map (no object of their label within view_radius_m), and they are more
    # than view_max_missed_fraction of those expected (moved objects explain a few), each
    # counted by how reliably the teach run detected it (Relocalizer.teach_detection_rates,
    # at most 1: a ghost of the teach run's detector, found in 1 of 10 frames that had it in
    # view, counts 0.1)
    view_min_missed: int = 3
    view_max_missed_fraction: float = 0.5
    view_radius_m: float = 0.5
    view_depth_m: tuple[float, float] = (0.5, 3.5)


# where the repeat map's metres per unit came from, and how far the repeat -> teach scale may
# then be from the expected one: wheel odometry against keyframe baselines, which the SLAM's
# bundle adjustment also holds (within 3 % on the bags), or the camera's known height above
# the fitted floor plane (at once, rougher). 0.2 for odometry let a wrong 4-object fix through
# on fwd07 (it ended 3.1 m off); 0.1 refuses it
SCALE_SOURCES = {'odometry': 0.1, 'floor': 0.15}


def inlier_threshold(cfg: RobustConfig, teach: ObjectSet) -> float:
    """The inlier distance in teach units: ``inlier_threshold_m``; else
    ``inlier_threshold_metric_m`` when the teach map's metres per unit are known; else
    ``inlier_threshold_rel`` of the teach map's size."""
    if cfg.inlier_threshold_m:
        return cfg.inlier_threshold_m
    upm = cfg.teach_m_per_unit
    if cfg.inlier_threshold_metric_m > 0 and upm and upm > 0 and math.isfinite(upm):
        return cfg.inlier_threshold_metric_m / upm
    return cfg.inlier_threshold_rel * _scale_of(teach)


def with_scale_prior(cfg: RobustConfig, repeat_m_per_unit: float | None, source: str | None,
                     teach_m_per_unit: float | None) -> RobustConfig:
    """``cfg`` with the expected repeat -> teach scale set when both maps know their metres
    per unit (``source``: a key of :data:`SCALE_SOURCES`), else without one."""
    if not (repeat_m_per_unit and teach_m_per_unit and repeat_m_per_unit > 0 and
            teach_m_per_unit > 0 and math.isfinite(repeat_m_per_unit)):
        return replace(cfg, expected_scale=None)
    if source not in SCALE_SOURCES:
        raise ValueError(f'unknown scale source {source!r}; choose from {list(SCALE_SOURCES)}')
    return replace(cfg, expected_scale=repeat_m_per_unit / teach_m_per_unit,
                   scale_tolerance=SCALE_SOURCES[source])


def _hypotheses(teach: ObjectSet, repeat: ObjectSet, cfg: RobustConfig,
                rng: np.random.Generator) -> NDArray[np.int64]:
    """Two-correspondence hypotheses ``(H, 4)``: repeat a, repeat b, teach a', teach b'.

    Rare labels first: when the full set exceeds the budget, hypotheses are drawn with weights
    that favour correspondences of labels with few instances (less ambiguous)."""
    rl = np.array(repeat.labels, dtype=object)
    tl = np.array(teach.labels, dtype=object)
    ri, ti = np.nonzero(rl[:, None] == tl[None, :])  # candidate correspondences
    if len(ri) < 2:
        return np.zeros((0, 4), dtype=np.int64)
    n = len(ri)
    a, b = np.triu_indices(n, k=1)
    ok = (ri[a] != ri[b]) & (ti[a] != ti[b])
    a, b = a[ok], b[ok]
    if len(a) > cfg.max_hypotheses:
        counts = {lbl: teach.labels.count(lbl) * repeat.labels.count(lbl) for lbl in set(rl)}
        w_c = np.array([1.0 / counts[rl[i]] for i in ri])
        w = w_c[a] * w_c[b]
        pick = rng.choice(len(a), size=cfg.max_hypotheses, replace=False, p=w / w.sum())
        a, b = a[pick], b[pick]
    return np.stack([ri[a], ri[b], ti[a], ti[b]], axis=1)


def _nearest_same_label(sc: NDArray[np.float64], yaw: NDArray[np.float64],
                        tr: NDArray[np.float64], R: NDArray[np.float64], T: NDArray[np.float64],
                        same: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Squared distance of every transformed repeat object to its nearest same-label teach
    object, ``(H, Nr)`` (inf for objects whose label the teach map lacks).

    Only same-label pairs are evaluated: the candidate list is sorted by repeat object so that a
    segmented minimum (``minimum.reduceat``) gives the nearest one.
    """
    ri, ti = np.nonzero(same)  # sorted by ri
    out = np.full((len(sc), len(R)), np.inf)
    if len(ri) == 0:
        return out
    d2, starts = _pair_distances(sc, yaw, tr, R, T, ri, ti)
    out[:, ri[starts]] = np.minimum.reduceat(d2, starts, axis=1)
    return out


def _pair_distances(sc: NDArray[np.float64], yaw: NDArray[np.float64], tr: NDArray[np.float64],
                    R: NDArray[np.float64], T: NDArray[np.float64], ri: NDArray[np.int64],
                    ti: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Squared distances ``(H, C)`` of the candidate pairs (repeat ``ri``, teach ``ti``,
    sorted by ``ri``) under each hypothesis, and where each repeat object's pairs start."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    rx, ry = R[ri, 0][None, :], R[ri, 1][None, :]
    dx = sc[:, None] * (c * rx - s * ry) + tr[:, 0:1] - T[ti, 0][None, :]
    dy = sc[:, None] * (s * rx + c * ry) + tr[:, 1:2] - T[ti, 1][None, :]
    return dx * dx + dy * dy, np.flatnonzero(np.r_[True, ri[1:] != ri[:-1]])


def _score(sc: NDArray[np.float64], yaw: NDArray[np.float64], tr: NDArray[np.float64],
           R: NDArray[np.float64], T: NDArray[np.float64], same: NDArray[np.bool_], tau: float
           ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """MSAC cost (H,) and inlier counts (H,) of hypotheses over nearest same-label objects."""
    d2 = _nearest_same_label(sc, yaw, tr, R, T, same)
    cost = np.minimum(d2, tau * tau).sum(axis=1)
    inl = (d2 < tau * tau).sum(axis=1)
    return cost, inl


def _assign(q: NDArray[np.float64], T: NDArray[np.float64], same: NDArray[np.bool_], tau: float
            ) -> list[tuple[int, int, float]]:
    """One-to-one same-label assignment within ``tau`` (Hungarian): ``[(r, t, dist)]``."""
    from scipy.optimize import linear_sum_assignment
    d = np.linalg.norm(q[:, None, :] - T[None, :, :], axis=2)
    big = 1e6
    cost = np.where(same & (d < tau), d, big)
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c), float(d[r, c])) for r, c in zip(rows, cols) if cost[r, c] < big]


def distinct_places(points: NDArray[np.float64], radius: float) -> int:
    """How many groups the points ``(N, 2)`` form when those within ``radius`` of each other
    (transitively) are one group."""
    return int(place_labels(points, radius).max(initial=-1)) + 1


def place_labels(points: NDArray[np.float64], radius: float) -> NDArray[np.int64]:
    """The group of each point ``(N, 2)`` (0 ..), those within ``radius`` of each other
    (transitively) in one group."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    if len(points) < 2 or radius <= 0:
        return np.arange(len(points), dtype=np.int64)
    near = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2) < radius
    return connected_components(csr_matrix(near), directed=False)[1].astype(np.int64)


def _places_explained(sc: NDArray[np.float64], yaw: NDArray[np.float64],
                      tr: NDArray[np.float64], R: NDArray[np.float64], T: NDArray[np.float64],
                      same: NDArray[np.bool_], tau: float, teach_place: NDArray[np.int64]
                      ) -> NDArray[np.int64]:
    """Per hypothesis, how many distinct teach places (``teach_place``: each teach object's
    group, :func:`place_labels`) the repeat objects it puts within ``tau`` of their nearest
    same-label teach object reach: its evidence counted as the best fit's is (a thing under two
    labels, or two repeat objects on one teach object, once)."""
    ri, ti = np.nonzero(same)  # sorted by ri
    if len(ri) == 0 or not len(sc):
        return np.zeros(len(sc), np.int64)
    d2, starts = _pair_distances(sc, yaw, tr, R, T, ri, ti)
    seg = np.cumsum(np.r_[False, ri[1:] != ri[:-1]])  # each candidate's segment of starts
    nearest = np.minimum.reduceat(d2, starts, axis=1)[:, seg]  # (H, C)
    h, k = np.nonzero((d2 <= nearest) & (d2 < tau * tau))
    hit = np.zeros((len(sc), int(teach_place.max()) + 1), bool)
    hit[h, teach_place[ti[k]]] = True
    return hit.sum(axis=1).astype(np.int64)


def _consistent_heights(assignment: list[tuple[int, int, float]], Rz: NDArray[np.float64],
                        Tz: NDArray[np.float64], scale: float, tau_z: float
                        ) -> list[tuple[int, int, float]]:
    """Drop the pairs whose heights disagree: both maps are gravity-aligned, so a matched
    object's height maps by the scale and one common offset (the median over the pairs)."""
    if len(assignment) < 2 or not math.isfinite(tau_z):
        return assignment
    dz = np.array([Tz[t] - scale * Rz[r] for r, t, _ in assignment])
    ok = np.abs(dz - np.median(dz)) <= tau_z
    return [a for a, k in zip(assignment, ok) if k]


Transform = tuple[float, float, NDArray[np.float64]]  # scale, yaw, (tx, ty)
Assignment = list[tuple[int, int, float]]  # (repeat index, teach index, distance)


@dataclass(frozen=True)
class _Geometry:
    """The two maps as the estimator sees them (plane, heights, same-label mask) and its
    thresholds (inlier distance, height tolerance, plausible scales)."""

    R: NDArray[np.float64]
    T: NDArray[np.float64]
    Rz: NDArray[np.float64]
    Tz: NDArray[np.float64]
    same: NDArray[np.bool_]
    tau: float
    tau_z: float
    scales: tuple[float, float]


def _refine(cand: Transform, geo: _Geometry, iterations: int) -> tuple[Transform, Assignment]:
    """Alternate a one-to-one same-label assignment (heights consistent) and a closed-form
    fit over it, from ``cand``; the transform and the last assignment."""
    assignment: Assignment = []
    lo, hi = geo.scales
    for _ in range(iterations):
        s_, y_, t_ = cand
        c_, sn_ = math.cos(y_), math.sin(y_)
        R = geo.R
        q = s_ * np.stack([c_ * R[:, 0] - sn_ * R[:, 1], sn_ * R[:, 0] + c_ * R[:, 1]],
                          axis=1) + t_
        assignment = _consistent_heights(_assign(q, geo.T, geo.same, geo.tau), geo.Rz, geo.Tz,
                                         s_, geo.tau_z)
        if len(assignment) < 2:
            break
        s_new, y_new, t_new = _umeyama_2d(R[[a[0] for a in assignment]],
                                          geo.T[[a[1] for a in assignment]])
        if not (lo <= s_new <= hi):
            break
        cand = (s_new, y_new, t_new)
    return cand, assignment


def _misses_without_each(src: NDArray[np.float64], dst: NDArray[np.float64],
                         group: NDArray[np.int64], scales: tuple[float, float]
                         ) -> NDArray[np.float64]:
    """Per group ``g`` of the pairs ``src -> dst`` (N, 2): how far the least-squares 2D
    similarity of the pairs outside ``g`` (the complex form of :func:`_umeyama_2d`, all groups
    at once from the sums less each group's) puts ``g``'s farthest point from its ``dst``;
    -inf where that fit's scale is outside ``scales`` (the others disagree with the scale)."""
    a = src[:, 0] + 1j * src[:, 1]
    b = dst[:, 0] + 1j * dst[:, 1]
    n_g = int(group.max()) + 1

    def rest(v: NDArray[np.complex128]) -> NDArray[np.complex128]:  # sums outside each group
        per = np.bincount(group, v.real, n_g) + 1j * np.bincount(group, v.imag, n_g)
        return v.sum() - per
    n = (len(a) - np.bincount(group, minlength=n_g)).astype(np.float64)
    sa, sb = rest(a), rest(b)
    var = rest(np.abs(a) ** 2 + 0j).real - np.abs(sa) ** 2 / n
    z = np.where(var > 1e-18, (rest(np.conj(a) * b) - np.conj(sa) * sb / n) /
                 np.maximum(var, 1e-18), 1.0 + 0j)
    t = (sb - z * sa) / n
    miss = np.full(n_g, -np.inf)
    np.maximum.at(miss, group, np.abs(z[group] * a + t[group] - b))
    return np.where((np.abs(z) >= scales[0]) & (np.abs(z) <= scales[1]), miss, -np.inf)


def _supported(cand: Transform, assignment: Assignment, geo: _Geometry, radius: float,
               limit: float, iterations: int) -> tuple[Transform, Assignment, list[int]]:
    """Drop, one at a time, the place (matched teach objects within ``radius`` of each other)
    whose objects the fit of the other places (3 or more) misses most, by more than ``limit``;
    refit without it. The transform, the assignment left and the teach indices dropped."""
    dropped: list[int] = []
    while limit > 0 and len(assignment) >= 4:
        t_idx = np.array([a[1] for a in assignment])
        r_idx = np.array([a[0] for a in assignment])
        place = place_labels(geo.T[t_idx], radius)
        if place.max(initial=-1) + 1 < 4:
            break
        miss = _misses_without_each(geo.R[r_idx], geo.T[t_idx], place, geo.scales)
        worst = int(np.argmax(miss))
        if not miss[worst] > limit:
            break
        dropped += [int(t) for t in t_idx[place == worst]]
        same = geo.same.copy()
        same[:, dropped] = False
        rest = place != worst
        cand = _umeyama_2d(geo.R[r_idx[rest]], geo.T[t_idx[rest]])
        cand, assignment = _refine(cand, replace(geo, same=same), iterations)
    return cand, assignment, dropped


def chance_confidence(null_inliers: NDArray[np.int64], n_in: int) -> float:
    """The probability that no chance alignment explains ``n_in`` objects: the hypotheses
    whose transform is not the best one (``null_inliers``, what each explains, counted as
    ``n_in`` is -- in distinct places: pairs of same-label objects matched wrongly, in *these*
    maps, with their labels' frequencies, their spread and the inlier threshold) give the
    chance of an object agreeing beyond the two that make a hypothesis, a Poisson count of
    mean ``lam``; of ``H`` such hypotheses the expected number that reach ``n_in`` is
    ``nfa = H * P(X >= n_in - 2)`` (a contrario), and the confidence ``exp(-nfa)``."""
    if n_in < 3 or len(null_inliers) == 0:
        return 0.0 if n_in < 3 else 1.0
    lam = max(float(np.mean(np.clip(null_inliers - 2, 0, None))), 1e-6)
    nfa = len(null_inliers) * _poisson_tail(n_in - 2, lam)
    return float(math.exp(-nfa))


def _poisson_tail(k: int, lam: float) -> float:
    """``P(X >= k)`` for ``X ~ Poisson(lam)``, summed upward from ``k`` (no cancellation)."""
    if k <= 0:
        return 1.0
    term = math.exp(k * math.log(lam) - lam - math.lgamma(k + 1))
    total, j = 0.0, k
    while term > 1e-18 * max(total, 1e-300) and j < k + 1000:
        total += term
        j += 1
        term *= lam / j
    return min(1.0, total)


def _agrees(sc: NDArray[np.float64], yaw: NDArray[np.float64], tr: NDArray[np.float64],
            t: Transform, probe: NDArray[np.float64], tau: float, yaw_tol: float
            ) -> NDArray[np.bool_]:
    """Which hypotheses (scales, yaws, translations) put the repeat objects' centroid
    ``probe`` within two inlier thresholds of where ``t`` puts it, at a yaw within
    ``yaw_tol``: the same transform for the estimator's purposes."""
    c, s_ = np.cos(yaw), np.sin(yaw)
    put = sc[:, None] * np.stack([c * probe[0] - s_ * probe[1], s_ * probe[0] + c * probe[1]],
                                 axis=1) + tr
    ts, ty, tt = t
    ref = ts * np.array([math.cos(ty) * probe[0] - math.sin(ty) * probe[1],
                         math.sin(ty) * probe[0] + math.cos(ty) * probe[1]]) + tt
    dyaw = np.abs(wrap_angle(yaw - ty))
    return (dyaw <= yaw_tol) & (np.linalg.norm(put - ref, axis=1) <= 2.0 * tau)


def _distinct(a: Transform, b: Transform, probe: NDArray[np.float64], tau: float,
              yaw_tol: float) -> bool:
    """Whether two transforms disagree (yaw, or where they put the repeat objects' centroid)."""
    return not bool(_agrees(np.array([a[0]]), np.array([a[1]]), np.asarray(a[2])[None, :2],
                            b, probe, tau, yaw_tol)[0])


def _strongest_rival(best: Transform, teach: ObjectSet, repeat: ObjectSet, geo: _Geometry,
                     cfg: RobustConfig, probe: NDArray[np.float64]) -> int:
    """The most objects that a transform distinct from ``best`` explains one-to-one, searched
    over every two same-label correspondences (``rival_hypotheses`` of them at most, sampled
    beyond), the strongest few refined as the best one was. Objects of one label permute among
    themselves (a row of chairs shifted by one, a symmetric table set), which the sampled
    search and the chance confidence can miss: a fit on them must beat this rival."""
    rng = np.random.default_rng(cfg.seed)
    H = _hypotheses(teach, repeat, replace(cfg, max_hypotheses=cfg.rival_hypotheses), rng)
    if not len(H):
        return 0
    sc, yaw, tr = _pair_transforms(H, geo.R, geo.T)
    keep = _plausible(sc, geo.scales)
    keep[keep] = ~_agrees(sc[keep], yaw[keep], tr[keep], best, probe, geo.tau,
                          cfg.distinct_yaw_rad)
    if not keep.any():
        return 0
    sc, yaw, tr = sc[keep], yaw[keep], tr[keep]
    cost, inl = _score(sc, yaw, tr, geo.R, geo.T, geo.same, geo.tau)
    rival = 0
    for h in np.lexsort((cost, -inl))[:8]:
        cand, assignment = _refine((float(sc[h]), float(yaw[h]), tr[h].copy()), geo,
                                   cfg.refine_iterations)
        if _distinct(cand, best, probe, geo.tau, cfg.distinct_yaw_rad):
            rival = max(rival, len(assignment))
    return rival


def relocalize_robust(teach: ObjectSet, repeat: ObjectSet, config: RobustConfig | None = None,
                      prior: Similarity4 | None = None) -> RelocalizationResult:
    """The project's robust estimator (see the module docstring)."""
    cfg = config or RobustConfig()
    teach, _ = teach.finite()
    repeat, dropped = repeat.finite()
    note = f'; {dropped} non-finite repeat objects ignored' if dropped else ''
    common = set(teach.labels) & set(repeat.labels)
    n_possible = sum(min(teach.labels.count(c), repeat.labels.count(c)) for c in common)
    if n_possible < 2:
        return RelocalizationResult(RelocState.NOT_RELOCALISED,
                                    f'fewer than two objects in common ({n_possible}){note}')
    tau = inlier_threshold(cfg, teach)
    rng = np.random.default_rng(cfg.seed)
    H = _hypotheses(teach, repeat, cfg, rng)
    R, T = repeat.positions[:, :2], teach.positions[:, :2]
    Rz, Tz = repeat.positions[:, 2], teach.positions[:, 2]
    tau_z = cfg.height_threshold_tau * tau if cfg.height_threshold_tau > 0 else math.inf
    rl = np.array(repeat.labels, dtype=object)
    tl = np.array(teach.labels, dtype=object)
    same = rl[:, None] == tl[None, :]
    sc, yaw, tr = _pair_transforms(H, R, T)
    if prior is not None:
        sc = np.append(sc, prior.scale)
        yaw = np.append(yaw, prior.yaw_rad)
        tr = np.vstack([tr, np.asarray(prior.translation[:2])[None]])
    lo, hi = cfg.scale_range
    if cfg.expected_scale is not None and cfg.expected_scale > 0:
        lo = max(lo, cfg.expected_scale * (1.0 - cfg.scale_tolerance))
        hi = min(hi, cfg.expected_scale * (1.0 + cfg.scale_tolerance))
    valid = _plausible(sc, (lo, hi))
    if not valid.any():
        return RelocalizationResult(RelocState.NOT_RELOCALISED,
                                    f'no hypothesis with a plausible scale (objects coincide or '
                                    f'scale outside {lo}..{hi}){note}', hypotheses=len(sc))
    sc, yaw, tr = sc[valid], yaw[valid], tr[valid]
    geo = _Geometry(R, T, Rz, Tz, same, tau, tau_z, (lo, hi))
    cost, inl = _score(sc, yaw, tr, R, T, same, tau)
    # refine the best few distinct hypotheses, then rank them
    order = np.lexsort((cost, -inl))
    probe = R.mean(axis=0)
    prior_t = None if prior is None else (prior.scale, prior.yaw_rad,
                                          np.asarray(prior.translation[:2]))

    def agrees_with_prior(t: Transform) -> bool:
        return prior_t is not None and not _distinct(t, prior_t, probe, tau,
                                                     cfg.distinct_yaw_rad)
    refined: list[tuple[float, int, float, Transform, Assignment]] = []
    for h in order[:40]:
        cand = (float(sc[h]), float(yaw[h]), tr[h].copy())
        if any(not _distinct(cand, r[3], probe, tau, cfg.distinct_yaw_rad) for r in refined):
            continue
        cand, assignment = _refine(cand, geo, cfg.refine_iterations)
        n_in = len(assignment)
        rss = float(np.sum([a[2] ** 2 for a in assignment])) if assignment else float('inf')
        score = n_in - rss / (tau * tau * max(1, n_in)) * 0.5 + (
            cfg.prior_bonus if agrees_with_prior(cand) else 0.0)
        refined.append((score, n_in, rss, cand, assignment))
        if len(refined) >= 12:
            break
    refined.sort(key=lambda r: -r[0])
    # merge refined results that converged onto the same transform
    unique: list[tuple[float, int, float, Transform, Assignment]] = []
    for r in refined:
        if all(_distinct(r[3], u[3], probe, tau, cfg.distinct_yaw_rad) for u in unique):
            unique.append(r)
    best = unique[0]
    second_inliers = unique[1][1] if len(unique) > 1 else 0
    cand, kept, unsupported = _supported(best[3], best[4], geo, cfg.same_place_rel * tau,
                                         cfg.support_rel * tau, cfg.refine_iterations)
    if unsupported:
        note += (f'; {len(unsupported)} matched object(s) dropped '
                 f'({", ".join(teach.labels[t] for t in unsupported)}): the other places put '
                 f'them over {cfg.support_rel:g} inlier distances away')
        rss = float(np.sum([a[2] ** 2 for a in kept])) if kept else float('inf')
        best = (best[0], len(kept), rss, cand, kept)
    s_b, y_b, t_b = best[3]
    assignment = best[4]
    n_in = best[1]
    matches = tuple((int(repeat.ids[a[0]]), int(teach.ids[a[1]])) for a in assignment)
    matched_t = T[[a[1] for a in assignment]].reshape(-1, 2)  # the matched teach objects (xy)
    if assignment:
        rz = repeat.positions[[a[0] for a in assignment], 2]
        tz_all = teach.positions[[a[1] for a in assignment], 2] - s_b * rz
        tz = float(np.median(tz_all))
    else:
        tz = 0.0
    sim = Similarity4(float(s_b), float(wrap_angle(y_b)), (float(t_b[0]), float(t_b[1]), tz))
    rms = math.sqrt(best[2] / n_in) if n_in else float('nan')
    margin = n_in - second_inliers
    # equal evidence keeps the previous estimate (the prior breaks the tie, never a deficit)
    keeps_prior = margin >= 0 and agrees_with_prior(best[3])
    # predicted accuracy of the least-squares fit: sigma^2 / sum |p_i - centroid|^2 for the yaw
    yaw_std = pos_std = float('nan')
    if n_in >= 2:
        spread2 = float(((matched_t - matched_t.mean(axis=0)) ** 2).sum())
        dof = max(1, 2 * n_in - 4)
        sigma = max(math.sqrt(best[2] / dof) if n_in > 2 else 0.0, cfg.noise_floor_rel * tau)
        yaw_std = sigma / math.sqrt(max(spread2, 1e-18))
        pos_std = sigma / math.sqrt(n_in)
    null = ~_agrees(sc, yaw, tr, best[3], probe, tau, cfg.distinct_yaw_rad)
    # one thing under two labels (a plant also taken for a vase) is one piece of evidence
    # here too: counted twice, a chance fit of 4 places on the far walls of world 1 reached a
    # confidence of 0.98 with 5 "objects" (0.20 with its 4)
    places = distinct_places(matched_t, cfg.same_place_rel * tau)
    # ... and the chance fits alike: their places, not their objects (counted in objects, a
    # chance fit on a plant and its vase double counted 2 where the best counted 1: world 2's
    # right fixes of 6-7 objects stayed at a confidence of 0.01-0.14 for 33 s, session 22)
    null_places = _places_explained(sc[null], yaw[null], tr[null], R, T, same, tau,
                                    place_labels(T, cfg.same_place_rel * tau))
    confidence = chance_confidence(null_places, places)
    common_kwargs = dict(transform=sim, confidence=confidence, matches=matches, inliers=n_in,
                         residual_rms=rms, second_best_inliers=second_inliers,
                         hypotheses=len(sc), yaw_std_rad=yaw_std, position_std=pos_std,
                         places=places)
    if n_in < cfg.min_inliers:
        return RelocalizationResult(RelocState.NOT_RELOCALISED,
                                    f'only {n_in} consistent objects (need {cfg.min_inliers})'
                                    f'{note}', **common_kwargs)  # type: ignore
    if places < cfg.min_inliers:
        return RelocalizationResult(RelocState.NOT_RELOCALISED,
                                    f'{n_in} objects agree but at only {places} distinct places '
                                    f'(need {cfg.min_inliers}){note}',
                                    **common_kwargs)  # type: ignore[arg-type]
    labels = sorted({teach.labels[a[1]] for a in assignment})
    if len(labels) < cfg.min_labels:
        rival = _strongest_rival(best[3], teach, repeat, geo, cfg, probe)
        common_kwargs['second_best_inliers'] = second_inliers = max(second_inliers, rival)
        if n_in - rival < cfg.one_label_margin or confidence < cfg.one_label_min_confidence:
            return RelocalizationResult(
                RelocState.NOT_RELOCALISED,
                f'{n_in} objects agree but of {len(labels)} label(s) ({", ".join(labels)}): a '
                f'distinct transform explains {rival} (need {cfg.one_label_margin} fewer), '
                f'chance confidence {confidence:.2g} (need '
                f'{cfg.one_label_min_confidence:g}){note}',
                **common_kwargs)  # type: ignore[arg-type]
    spread = float(np.ptp(matched_t, axis=0).max())
    if spread < cfg.min_spread_rel * tau:
        return RelocalizationResult(RelocState.NOT_RELOCALISED,
                                    f'matched objects too close together (span {spread:.3g}, '
                                    f'inlier threshold {tau:.3g}){note}',
                                    **common_kwargs)  # type: ignore[arg-type]
    need_margin = cfg.min_margin if prior is not None else \
        max(cfg.min_margin, cfg.first_fix_margin)
    if margin < need_margin and not keeps_prior:
        return RelocalizationResult(RelocState.AMBIGUOUS,
                                    f'a distinct transform explains {second_inliers} objects, as '
                                    f'many as the best ({n_in}): symmetric or repetitive layout'
                                    f'{note}',
                                    **common_kwargs)  # type: ignore[arg-type]
    if yaw_std > cfg.max_yaw_std_rad:
        return RelocalizationResult(RelocState.AMBIGUOUS,
                                    f'{n_in} objects agree but span too little for an accurate '
                                    f'heading (predicted yaw error {math.degrees(yaw_std):.1f} '
                                    f'deg){note}',
                                    **common_kwargs)  # type: ignore[arg-type]
    return RelocalizationResult(RelocState.RELOCALISED,
                                f'{n_in} objects agree, next distinct transform explains '
                                f'{second_inliers}{note}',
                                **common_kwargs)  # type: ignore[arg-type]


@dataclass
class Relocalizer:
    """Continuous relocalisation: re-estimate whenever the repeat map changes.

    The last confident estimate is offered as an extra hypothesis with a small bonus (a prior),
    so that equal evidence keeps the estimate stable, while more evidence for another transform
    always wins (never locked in).
    """

    teach: ObjectSet
    method: str = 'robust'
    config: RobustConfig = field(default_factory=RobustConfig)
    last: RelocalizationResult | None = None
    camera: PinholeCamera | None = None  # with teach_m_per_unit: the view check is on
    teach_m_per_unit: float | None = None
    # per teach object, how often the teach run detected it while in view
    # (visibility.teach_detection_rates; None: unknown, each counts 1 in the view check)
    teach_detection_rates: NDArray[np.float64] | None = None

    def reset(self) -> None:
        """Forget the prior (the repeat map was started anew, in another frame)."""
        self.last = None

    def update(self, repeat: ObjectSet, keyframes: NDArray[np.float64] | None = None
               ) -> RelocalizationResult:
        """``keyframes``: the repeat camera poses ``(K, 4, 4)`` (optical frame in the repeat
        map) for the view check."""
        if self.config.teach_m_per_unit != self.teach_m_per_unit:
            self.config = replace(self.config, teach_m_per_unit=self.teach_m_per_unit)
        if self.method == 'paper':
            result = relocalize_paper(self.teach, repeat)
        else:
            prior = self.last.transform if self.last is not None and self.last.ok else None
            result = relocalize_robust(self.teach, repeat, self.config, prior)
            if not result.ok and prior is not None and \
                    result.state == RelocState.NOT_RELOCALISED:
                result = self._keep_prior(repeat, prior, result)
            if result.ok and keyframes is not None:
                result = self._check_views(repeat, result, keyframes)
            result = self._as_hypothesis(repeat, result, keyframes)
        if result.ok:
            self.last = result
        elif result.reason.startswith('contradicted'):
            self.last = None  # the prior is contradicted too
        return result

    def _as_hypothesis(self, repeat: ObjectSet, result: RelocalizationResult,
                       keyframes: NDArray[np.float64] | None) -> RelocalizationResult:
        """A result short of a fix marked as a search hypothesis when enough objects agree at
        as many places and the view check (where it can run) does not contradict it."""
        n = self.config.hypothesis_min_inliers
        if n <= 0 or result.ok or result.state != RelocState.NOT_RELOCALISED or \
                result.transform is None or result.reason.startswith('contradicted') or \
                min(result.inliers, result.places) < n:
            return result
        if keyframes is not None:
            checked = self._check_views(repeat, replace(result, state=RelocState.RELOCALISED),
                                        keyframes)
            if checked.state != RelocState.RELOCALISED:
                return result
        return replace(result, hypothesis=True)

    def _check_views(self, repeat: ObjectSet, result: RelocalizationResult,
                     keyframes: NDArray[np.float64]) -> RelocalizationResult:
        """Refuse a fix that leaves too many teach objects that should be in view unseen."""
        cfg, T = self.config, result.transform
        if self.camera is None or not self.teach_m_per_unit or T is None or not len(keyframes):
            return result
        upm = 1.0 / self.teach_m_per_unit
        good = np.isfinite(self.teach.positions).all(axis=1)
        teach = self.teach.select(good)
        weights = np.ones(len(good)) if self.teach_detection_rates is None else \
            np.minimum(np.asarray(self.teach_detection_rates, dtype=np.float64), 1.0)
        rep, _ = repeat.finite()
        cams = np.array([T.apply_pose(K) for K in np.asarray(keyframes).reshape(-1, 4, 4)])
        vc = check_views(teach.positions, list(teach.labels), T.apply(rep.positions),
                         list(rep.labels), cams, self.camera, cfg.view_depth_m[0] * upm,
                         cfg.view_depth_m[1] * upm, cfg.view_radius_m * upm,
                         weights=weights[good])
        result = replace(result, view_expected=tuple(int(teach.ids[i]) for i in vc.expected),
                         view_missed=tuple(int(teach.ids[i]) for i in vc.missed))
        if len(vc.missed) >= cfg.view_min_missed and \
                vc.missed_fraction > cfg.view_max_missed_fraction:
            names = ', '.join(teach.labels[i] for i in vc.missed)
            return replace(result, state=RelocState.NOT_RELOCALISED, reason=(
                f'contradicted: {len(vc.missed)} of the {len(vc.expected)} teach objects '
                f'that the best transform ({result.inliers} objects agree) puts in view are '
                f'not in the repeat map ({names}; {vc.missed_fraction:.0%} of them as often '
                'as the teach run detected each)'))
        return result

    def _keep_prior(self, repeat: ObjectSet, prior: Similarity4,
                    fresh: RelocalizationResult) -> RelocalizationResult:
        """Too little evidence for a new estimate: keep the previous one while it still explains
        the map at least as well as anything else (a contradiction makes it go)."""
        cfg = self.config
        teach, _ = self.teach.finite()
        rep, _ = repeat.finite()
        if len(rep) == 0:
            return fresh
        tau = inlier_threshold(cfg, teach)
        rl = np.array(rep.labels, dtype=object)
        tl = np.array(teach.labels, dtype=object)
        same = rl[:, None] == tl[None, :]
        _, inl = _score(np.array([prior.scale]), np.array([prior.yaw_rad]),
                        np.asarray(prior.translation[:2])[None], rep.positions[:, :2],
                        teach.positions[:, :2], same, tau)
        n_prior = int(inl[0])
        if n_prior >= max(2, cfg.min_inliers - 1) and n_prior >= fresh.inliers:
            return replace(self.last, reason=f'keeping the previous estimate: {n_prior} objects '
                                             f'still agree ({fresh.reason})',
                           inliers=n_prior)  # type: ignore[arg-type]
        return replace(fresh, reason=fresh.reason + ' (the previous estimate no longer fits)')
