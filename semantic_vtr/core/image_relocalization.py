"""Image-feature relocalisation against the teach keyframes (the baseline of appearance-based
VTR, as ORB-SLAM relocalises): ORB descriptors of the teach keyframes' tracked map points,
matched against those of a live image's corners (ratio test), the keyframes voted by their
matches, and the camera pose in the teach map from PnP + RANSAC over the best keyframes' 3D
points.

It works where the live view overlaps a taught view and fails when the robot faces the other way
(the paper's motivation for semantic relocalisation): the benchmark measures exactly that.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera

__all__ = ['KeyframeFeatures', 'ImageRelocalizer', 'keyframe_features']


@dataclass(frozen=True)
class KeyframeFeatures:
    stamp_ns: int
    T_map_cam: NDArray[np.float64]
    descriptors: NDArray[np.uint8]  # (N, 32) ORB
    points: NDArray[np.float64]  # (N, 3) map frame
    point_ids: NDArray[np.int64]  # (N,) the SLAM map points they describe


def keyframe_features(orb: cv2.ORB, gray: NDArray[np.uint8], stamp_ns: int,
                      T_map_cam: NDArray[np.float64], xyz: NDArray[np.float64],
                      uv: NDArray[np.float64], ids: NDArray[np.int64],
                      max_corners: int = 1500, match_px: float = 4.0
                      ) -> KeyframeFeatures | None:
    """Features of one teach frame: its Shi-Tomasi corners (as a live image's) that lie within
    ``match_px`` of a tracked map point, with ORB descriptors and that point's 3D position
    (None: too few)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    if len(uv) < 10:
        return None
    corners = _corners(gray, max_corners)
    if len(corners) < 10:
        return None
    d2 = ((corners[:, None, :] - uv[None, :, :]) ** 2).sum(axis=2)
    nearest = d2.argmin(axis=1)
    close = d2[np.arange(len(corners)), nearest] <= match_px ** 2
    kps, desc = _describe(orb, gray, corners[close])
    if desc is None or len(kps) < 10:
        return None
    # orb.compute drops keypoints near the border: map the survivors back to their corners
    pts = np.array([k.pt for k in kps])
    rows = nearest[close][((corners[close][None, :, :] - pts[:, None, :]) ** 2).sum(axis=2)
                          .argmin(axis=1)]
    return KeyframeFeatures(stamp_ns, np.asarray(T_map_cam, dtype=np.float64).copy(), desc,
                            np.asarray(xyz, dtype=np.float64)[rows],
                            np.asarray(ids, dtype=np.int64)[rows])


def _corners(gray: NDArray[np.uint8], n: int) -> NDArray[np.float64]:
    c = cv2.goodFeaturesToTrack(gray, n, 0.005, 7)
    return np.zeros((0, 2)) if c is None else c.reshape(-1, 2).astype(np.float64)


def _describe(orb: cv2.ORB, gray: NDArray[np.uint8], pts: NDArray[np.float64]
              ) -> tuple[tuple[cv2.KeyPoint, ...], NDArray[np.uint8] | None]:
    """ORB descriptors at the given pixels (those too near the border are dropped)."""
    return orb.compute(gray, [cv2.KeyPoint(float(u), float(v), 31.0) for u, v in pts])


@dataclass
class ImageRelocalizer:
    """Locate a live image in the teach map from the keyframes' features."""

    camera: PinholeCamera
    keyframes: list[KeyframeFeatures]
    ratio: float = 0.8
    top_keyframes: int = 3
    min_inliers: int = 15
    reprojection_px: float = 3.0
    n_features: int = 1500
    max_distance: int = 70  # Hamming
    _orb: cv2.ORB = field(init=False, repr=False)
    _db: NDArray[np.uint8] = field(init=False, repr=False)
    _owner: NDArray[np.int64] = field(init=False, repr=False)
    _points: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.keyframes:
            raise ValueError('an image relocaliser needs teach keyframes')
        self._orb = cv2.ORB_create(self.n_features)
        # one entry per map point (its latest view): a point seen by several keyframes would
        # otherwise be its own second-best match and fail the ratio test
        desc = np.vstack([k.descriptors for k in self.keyframes])
        owner = np.concatenate([np.full(len(k.descriptors), i)
                                for i, k in enumerate(self.keyframes)])
        points = np.vstack([k.points for k in self.keyframes])
        ids = np.concatenate([k.point_ids for k in self.keyframes])
        _, last = np.unique(ids[::-1], return_index=True)
        keep = len(ids) - 1 - last
        self._db, self._owner, self._points = desc[keep], owner[keep], points[keep]
        self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)

    def locate(self, gray: NDArray[np.uint8]) -> tuple[NDArray[np.float64] | None, int]:
        """The camera pose ``T_map_cam`` in the teach map, or None; and the PnP inlier count."""
        # the same features as the teach side: Shi-Tomasi corners with ORB descriptors
        corners = _corners(gray, self.n_features)
        if len(corners) < self.min_inliers:
            return None, 0
        kps, desc = _describe(self._orb, gray, corners)
        if desc is None or len(kps) < self.min_inliers:
            return None, 0
        pairs = self._matcher.knnMatch(desc, self._db, k=2)
        good = [m[0] for m in pairs if len(m) == 2 and m[0].distance < self.ratio *
                m[1].distance and m[0].distance <= self.max_distance]
        if len(good) < self.min_inliers:
            return None, len(good)
        owner = self._owner[[m.trainIdx for m in good]]
        votes = np.bincount(owner, minlength=len(self.keyframes))
        best = set(np.argsort(-votes)[:self.top_keyframes].tolist())
        sel = [m for m, o in zip(good, owner) if int(o) in best]
        if len(sel) < self.min_inliers:
            return None, len(sel)
        obj = self._points[[m.trainIdx for m in sel]]
        img = np.array([kps[m.queryIdx].pt for m in sel], dtype=np.float64)
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            obj, img, self.camera.K, None, iterationsCount=200,
            reprojectionError=self.reprojection_px, confidence=0.999,
            flags=cv2.SOLVEPNP_EPNP)
        n = 0 if inliers is None else len(inliers)
        if not ok or n < self.min_inliers:
            return None, n
        R, _ = cv2.Rodrigues(rvec)
        T_cam_map = np.eye(4)
        T_cam_map[:3, :3], T_cam_map[:3, 3] = R, tvec.ravel()
        return np.linalg.inv(T_cam_map), n
