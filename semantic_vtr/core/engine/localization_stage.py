"""The localisation stage: the live repeat map against the teach map (the 4-DoF similarity,
re-estimated on every live map with the last estimate as a prior), and the camera's pose in the
teach map for each SLAM pose.

A SLAM pose is put in the teach map with the newest estimate made from a live map of an
*earlier* frame, whatever the order in which the pose and the maps arrive: the in-process
pipeline and the DDS graph (where a frame's pose comes straight from SLAM and its map later,
through the detector and the mapper) then place every pose alike. A live map from another SLAM
map (``extras.slam_map_id``) drops the prior; its ``extras.scale_source`` sets how far the
repeat -> teach scale may stray from the expected one (:func:`with_scale_prior`).

A live map is relocalised at once (:meth:`LocalizationStage.on_map`) or in a thread of its own
(:meth:`~LocalizationStage.submit_map`, then :meth:`~LocalizationStage.collect`: the
relocalizer node's ``map_relocalisation: background``), so that the SLAM poses that arrive
meanwhile are placed without waiting for it -- with the estimate before it, as the rule above
places a pose of a frame before that map's.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.coverage import route_coverage
from semantic_vtr.core.frames import (FrameIds, map_to_odom, MetricMap, planar_matrix,
                                      pose_covariance)
from semantic_vtr.core.mount import CameraMount
from semantic_vtr.core.odometry import OdometryHistory
from semantic_vtr.core.params import group, param
from semantic_vtr.core.relocalization import (ObjectSet, RelocalizationResult, Relocalizer,
                                              RobustConfig, SCALE_SOURCES, with_scale_prior)
from semantic_vtr.core.schemas import SemanticMapMessage
from semantic_vtr.core.teach_map import TeachMap
from semantic_vtr.core.visibility import teach_detection_rates
from semantic_vtr.errors import MapFormatError

__all__ = ['LocalizationStageConfig', 'LocalizationStage', 'MapFix']


@dataclass(frozen=True)
class LocalizationStageConfig:
    """``relocalizer``'s parameters."""

    teach_map: str = field(default='', metadata=param('Teach-map file (required).'))
    method: str = field(default='robust', metadata=param(
        "The robust estimator, or the paper's best pair (a baseline).",
        choices=('robust', 'paper')))
    robust: RobustConfig = field(default_factory=RobustConfig, metadata=group())
    teach_frame_id: str = field(default='teach_map', metadata=param(
        'Frame of vtr/pose, vtr/teach_path and vtr/teach_objects (teach-map units).'))
    frames: FrameIds = field(default_factory=FrameIds, metadata=group())
    mount: CameraMount = field(default_factory=CameraMount, metadata=group())
    publish_tf: bool = field(default=True, metadata=param(
        'Publish map -> odom and map -> slam_map on /tf while relocalised.'))
    publish_odom_tf: bool = field(default=False, metadata=param(
        'Also publish odom -> base_link from the odom topic (a base that does not).'))
    publish_camera_tf: bool = field(default=False, metadata=param(
        'Also publish base_link -> camera_frame_id on /tf_static from the camera_* mount (a '
        'robot without robot_state_publisher; the simulator publishes its own).'))
    transform_tolerance_s: float = field(default=0.1, metadata=param(
        "map -> odom is stamped this long after its pose's instant (AMCL's "
        'transform_tolerance): it stays valid until the next one.', 's', (0.0, 5.0)))
    map_relocalisation: str = field(default='background', metadata=param(
        "Where a live map's relocalisation runs: background (a thread of its own; the SLAM "
        'poses that arrive meanwhile are placed at once with the estimate before it, a map '
        'that arrives meanwhile waits for it and replaces any older one waiting) or inline '
        '(before the next message: the result independent of timing, as the in-process '
        'engine and the lockstep graph run it).', choices=('background', 'inline')))


@dataclass(frozen=True)
class MapFix:
    """Where a relocalised SLAM pose puts the robot, in metres (:mod:`~semantic_vtr.core.
    frames`)."""

    T_map_base: NDArray[np.float64]
    T_map_slam: NDArray[np.float64]
    covariance: list[float]  # 6x6 row-major (x y z roll pitch yaw) of the base pose
    T_map_odom: NDArray[np.float64] | None = None  # None without odometry at its instant


class LocalizationStage:
    """:class:`~semantic_vtr.core.relocalization.Relocalizer` with the graph's rules."""

    def __init__(self, teach: TeachMap, config: LocalizationStageConfig | None = None) -> None:
        """MapFormatError for a teach map whose vertical is not its z axis (the 4-DoF model
        rotates about z; such a map would be matched about the wrong axis)."""
        self.config = config or LocalizationStageConfig()
        if not np.allclose(teach.up_axis, (0.0, 0.0, 1.0), atol=1e-6):
            raise MapFormatError(f'teach map up_axis {list(teach.up_axis)}: only [0, 0, 1] '
                                 '(z up, REP-103) is supported')
        self.teach = teach
        # the view check (negative evidence) needs the camera and the teach map's scale
        self.relocalizer = Relocalizer(
            ObjectSet.from_objects(teach.objects), self.config.method, self.config.robust,
            camera=teach.camera, teach_m_per_unit=teach.metric_scale,
            teach_detection_rates=teach_detection_rates(teach, self.config.robust.view_depth_m))
        self.keyframes: NDArray[np.float64] | None = None  # repeat camera poses (K, 4, 4)
        self.slam_map_id = 0
        self.result: RelocalizationResult | None = None  # the newest
        # (live map stamp, result) of the recent estimates, newest last
        self._results: deque[tuple[int, RelocalizationResult]] = deque(maxlen=8)
        self.warning = ''  # what was wrong with the last live map, if anything
        # map (metres) from the teach map; None when the teach map has no metric scale
        self.metric = MetricMap(teach.metric_scale, self.config.mount) \
            if teach.metric_scale else None
        self.odometry = OdometryHistory()
        self._executor: ThreadPoolExecutor | None = None  # submit_map's thread, when used
        # the map being relocalised in it, and the newest one waiting for it
        self._job: tuple[SemanticMapMessage, Future[RelocalizationResult]] | None = None
        self._waiting: SemanticMapMessage | None = None
        self._done: Callable[[], None] = lambda: None

    def set_config(self, config: LocalizationStageConfig) -> None:
        """Live parameters (the robust estimator's thresholds); the next map uses them."""
        self.config = config

    def set_keyframes(self, keyframes: NDArray[np.float64] | None) -> None:
        """The repeat run's keyframe camera poses (for the view check)."""
        self.keyframes = None if keyframes is None else \
            np.asarray(keyframes, dtype=np.float64).reshape(-1, 4, 4)

    def new_map(self, map_id: int) -> bool:
        """SLAM's map id (``slam/map_id``, or a live map's); a new one voids the estimates so
        far (they place poses of the old map's frame): no pose is located until a live map of
        the new one is relocalised. True if it was new."""
        if map_id == self.slam_map_id:
            return False
        self.slam_map_id = map_id
        if self._job is not None:  # of the old map: its result would place nothing
            self._job[1].exception()  # (the relocalizer is reset after it is done with it)
            self._job = None
        self.relocalizer.reset()
        self.result = None
        self._results.clear()
        self.keyframes = None  # the old map's; the new ones follow
        return True

    def on_map(self, live: SemanticMapMessage) -> RelocalizationResult:
        """Relocalise the live map (and keep the result for the poses of later frames)."""
        result = self.relocalizer.update(*self._prepare(live))
        self._keep(live, result)
        return result

    def submit_map(self, live: SemanticMapMessage, done: Callable[[], None]) -> None:
        """Relocalise the live map in a thread of its own, as :meth:`on_map` would; ``done``
        is called from that thread once there is a result to :meth:`collect`. A map submitted
        while another is relocalised waits for it, replacing any map waiting before it.
        Every other method is for the caller's thread alone."""
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix='relocalizer')
        self._waiting, self._done = live, done
        self._start_waiting()

    def collect(self) -> list[tuple[SemanticMapMessage, RelocalizationResult]]:
        """The map relocalised in the background and its result, once done (kept as
        :meth:`on_map` keeps it; a relocalisation that raised raises here); the waiting map,
        if any, started."""
        out = []
        if self._job is not None and self._job[1].done():
            (live, job), self._job = self._job, None
            result = job.result()
            self._keep(live, result)
            out.append((live, result))
        self._start_waiting()
        return out

    def _start_waiting(self) -> None:
        if self._job is not None or self._waiting is None or self._executor is None:
            return
        live, self._waiting = self._waiting, None
        job = self._executor.submit(self.relocalizer.update, *self._prepare(live))
        self._job = (live, job)
        done = self._done
        job.add_done_callback(lambda _: done())

    def _prepare(self, live: SemanticMapMessage
                 ) -> tuple[ObjectSet, NDArray[np.float64] | None]:
        """What the relocalizer is given for ``live`` (its map id, the scale prior set)."""
        self.new_map(live.extras.get('slam_map_id', 0))  # started anew: the prior is void
        source, scale = live.extras.get('scale_source') or 'odometry', live.metric_scale
        self.warning = ''
        if source not in SCALE_SOURCES:
            self.warning = f'unknown scale_source {source!r} in the semantic map: no scale prior'
            source, scale = 'odometry', None
        self.relocalizer.config = with_scale_prior(self.config.robust, scale, source,
                                                   self.teach.metric_scale)
        return ObjectSet.from_objects(live.objects), self.keyframes

    def _keep(self, live: SemanticMapMessage, result: RelocalizationResult) -> None:
        self.result = result
        self._results.append((live.stamp_ns, result))

    def placed_objects(self, live: SemanticMapMessage) -> NDArray[np.float64] | None:
        """The live map's objects ``(N, 3)`` put in the teach map by the newest estimate (made
        from that map, :meth:`on_map`); None while it is not a fix."""
        r = self.result
        if r is None or not r.ok or r.transform is None:
            return None
        return r.transform.apply(np.array([o.xyz for o in live.objects]).reshape(-1, 3))

    def transform_at(self, stamp_ns: int) -> RelocalizationResult | None:
        """The newest estimate from a live map older than ``stamp_ns``."""
        for map_stamp, result in reversed(self._results):
            if map_stamp < stamp_ns:
                return result
        return None

    def locate(self, T_slam_cam: NDArray[np.float64], stamp_ns: int
               ) -> NDArray[np.float64] | None:
        """The camera pose in the teach map at ``stamp_ns`` (None while not relocalised)."""
        r = self.transform_at(stamp_ns)
        if r is None or not r.ok or r.transform is None:
            return None
        return r.transform.apply_pose(T_slam_cam)

    def locate_hypothesis(self, T_slam_cam: NDArray[np.float64], stamp_ns: int
                          ) -> NDArray[np.float64] | None:
        """Where the newest estimate (as :meth:`locate` picks it) puts the camera when it is
        a search hypothesis, not a fix (``RobustConfig.hypothesis_min_inliers``); else None."""
        r = self.transform_at(stamp_ns)
        if r is None or r.ok or not r.hypothesis or r.transform is None:
            return None
        return r.transform.apply_pose(T_slam_cam)

    def relocalisable_keyframes(self) -> NDArray[np.int64] | None:
        """The indices of the teach keyframes around which the teach map holds objects enough
        for a fix with this stage's thresholds (:func:`~semantic_vtr.core.coverage.
        route_coverage`: the search's trips go to these); None when that is not known (a teach
        map without a metric scale)."""
        cov = route_coverage(self.teach, self.config.robust)
        return None if cov is None else np.flatnonzero(cov.covered)

    def on_odometry(self, stamp_ns: int, x: float, y: float, yaw: float) -> bool:
        """A wheel-odometry sample (for ``map -> odom``); False when dropped."""
        return self.odometry.add(stamp_ns, x, y, yaw)

    def fix(self, T_teach_cam: NDArray[np.float64], stamp_ns: int) -> MapFix | None:
        """The base, ``map -> odom`` and ``map -> slam_map`` of a camera pose that
        :meth:`locate` placed at ``stamp_ns``; None without a metric teach map."""
        r = self.transform_at(stamp_ns)
        if self.metric is None or r is None or r.transform is None:
            return None
        s = self.metric.metres_per_unit
        T_map_base = self.metric.base_pose(T_teach_cam)
        odo = self.odometry.at(stamp_ns)
        t = r.transform
        return MapFix(
            T_map_base=T_map_base,
            T_map_slam=self.metric.slam_origin(t.scale, t.yaw_rad, np.asarray(t.translation)),
            covariance=pose_covariance(r.position_std * s, r.yaw_std_rad),
            T_map_odom=None if odo is None else map_to_odom(T_map_base, planar_matrix(*odo)))
