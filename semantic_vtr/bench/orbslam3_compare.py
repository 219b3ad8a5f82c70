"""ORB-SLAM3 side by side (optional, GPL): through the pip package ``pyorbslam3`` when installed.

ORB-SLAM3 needs a DBoW2 vocabulary; the standard ``ORBvoc.txt`` cannot be downloaded here, so
:func:`train_vocabulary` builds one from the bag's own images (ORB descriptors, hierarchical
k-means in Hamming space, TF-IDF weights) in DBoW2's text format. ORB-SLAM3 is never a
dependency of this package; it is imported only here.
"""
from __future__ import annotations

from collections.abc import Iterator
import contextlib
import math
import os
from pathlib import Path
import statistics
import sys
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera

__all__ = ['available', 'train_vocabulary', 'write_settings', 'run_orbslam3']


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """ORB-SLAM3 prints on the C stdout: keep the benchmark's JSON on stdout clean."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def available() -> bool:
    import importlib.util
    return importlib.util.find_spec('pyorbslam3') is not None


def _kmeans_binary(desc: NDArray[np.uint8], k: int, rng: np.random.Generator,
                   iterations: int = 8) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
    """k-medians of 256-bit descriptors (bitwise majority centroids, Hamming assignment)."""
    bits = np.unpackbits(desc, axis=1)
    centres = bits[rng.choice(len(bits), size=min(k, len(bits)), replace=False)]
    for _ in range(iterations):
        d = (bits[:, None, :] != centres[None, :, :]).sum(axis=2)
        lab = np.argmin(d, axis=1)
        for c in range(len(centres)):
            m = bits[lab == c]
            if len(m):
                centres[c] = (m.mean(axis=0) >= 0.5).astype(np.uint8)
    d = (bits[:, None, :] != centres[None, :, :]).sum(axis=2)
    return np.packbits(centres, axis=1), np.argmin(d, axis=1)


def train_vocabulary(images: list[NDArray[np.uint8]], out: Path, k: int = 8, levels: int = 4,
                     per_image: int = 400, seed: int = 0) -> Path:
    """Write a DBoW2 text vocabulary (``k levels scoring weighting`` then one node a line)."""
    orb = cv2.ORB_create(per_image)
    all_desc, owner = [], []
    for i, img in enumerate(images):
        _, d = orb.detectAndCompute(img, None)
        if d is not None:
            all_desc.append(d)
            owner.append(np.full(len(d), i))
    desc = np.vstack(all_desc)
    img_of = np.concatenate(owner)
    rng = np.random.default_rng(seed)
    nodes: list[tuple[int, int, NDArray[np.uint8], float]] = []  # parent, leaf, desc, weight

    def split(idx: NDArray[np.int64], parent: int, level: int) -> None:
        if len(idx) == 0:
            return
        kk = min(k, len(idx))
        centres, lab = _kmeans_binary(desc[idx], kk, rng)
        for c in range(len(centres)):
            members = idx[lab == c]
            node_id = len(nodes) + 1
            leaf = level + 1 >= levels or len(members) <= k
            weight = 0.0
            if leaf:
                n_img = len(np.unique(img_of[members])) if len(members) else 1
                weight = math.log(len(images) / max(1, n_img))
            nodes.append((parent, int(leaf), centres[c], weight))
            if not leaf:
                split(members, node_id, level + 1)

    split(np.arange(len(desc)), 0, 0)
    lines = [f'{k} {levels} 0 0']
    for parent, leaf, d, w in nodes:
        lines.append(f'{parent} {leaf} ' + ' '.join(str(int(v)) for v in d) + f' {w:.6f}')
    out.write_text('\n'.join(lines) + '\n')
    return out


def write_settings(camera: PinholeCamera, out: Path, fps: float = 10.0) -> Path:
    text = f"""%YAML:1.0
File.version: "1.0"
Camera.type: "PinHole"
Camera1.fx: {camera.fx:.6f}
Camera1.fy: {camera.fy:.6f}
Camera1.cx: {camera.cx:.6f}
Camera1.cy: {camera.cy:.6f}
Camera1.k1: 0.0
Camera1.k2: 0.0
Camera1.p1: 0.0
Camera1.p2: 0.0
Camera.width: {camera.width}
Camera.height: {camera.height}
Camera.newWidth: {camera.width}
Camera.newHeight: {camera.height}
Camera.fps: {int(round(fps))}
Camera.RGB: 1
ORBextractor.nFeatures: 1000
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
Viewer.KeyFrameSize: 0.05
Viewer.KeyFrameLineWidth: 1.0
Viewer.GraphLineWidth: 0.9
Viewer.PointSize: 2.0
Viewer.CameraSize: 0.08
Viewer.CameraLineWidth: 3.0
Viewer.ViewpointX: 0.0
Viewer.ViewpointY: -0.7
Viewer.ViewpointZ: -1.8
Viewer.ViewpointF: 500.0
"""
    out.write_text(text)
    return out


def run_orbslam3(frames: list[tuple[int, NDArray[np.uint8]]], camera: PinholeCamera,
                 workdir: Path) -> dict[str, Any]:
    """Monocular ORB-SLAM3 on gray frames; poses (camera in world) of the tracked frames."""
    import pyorbslam3
    workdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    vocab = train_vocabulary([g for _, g in frames[::3]], workdir / 'vocabulary.txt')
    train_s = time.perf_counter() - t0
    settings = write_settings(camera, workdir / 'settings.yaml')
    with _stdout_to_stderr():
        return _track(pyorbslam3, vocab, settings, frames, train_s)


def _track(pyorbslam3: Any, vocab: Path, settings: Path,
           frames: list[tuple[int, NDArray[np.uint8]]], train_s: float) -> dict[str, Any]:
    slam = pyorbslam3.Slam(vocab, settings, pyorbslam3.Sensor.MONOCULAR)
    segments: list[dict[int, NDArray[np.float64]]] = [{}]
    times = []
    valid = 0
    try:
        for t, g in frames:
            a = time.perf_counter()
            r = slam.track_monocular(g, t / 1e9)
            times.append((time.perf_counter() - a) * 1e3)
            if r.pose_valid and r.pose_wc is not None:
                segments[-1][t] = np.asarray(r.pose_wc, dtype=np.float64)
                valid += 1
            elif segments[-1]:
                segments.append({})  # lost or reset: a later pose may be in another map
    finally:
        slam.shutdown()
    longest = max(segments, key=len)
    return {'poses': longest, 'valid_frames': valid, 'segments': sum(1 for x in segments if x),
            'median_ms': statistics.median(times) if times else None,
            'vocabulary_training_s': round(train_s, 1)}
