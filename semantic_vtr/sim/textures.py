"""Procedural, deterministic room textures (the project's own; no third-party images).

Walls get poster-like compositions (rectangles, discs, stripes, strokes) on a plaster background
and the floor gets planks with grain: rich in corners for ORB/FAST, different on every wall so the
SLAM front-end does not confuse places.
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ['wall_texture', 'floor_texture', 'tile_texture', 'ceiling_texture', 'write_textures']


def _noise(rng: np.random.Generator, h: int, w: int, scale: int) -> NDArray[np.float32]:
    small = rng.normal(size=(max(2, h // scale), max(2, w // scale))).astype(np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)


def wall_texture(seed: int, width: int = 1024, height: int = 384) -> NDArray[np.uint8]:
    """A plaster wall with framed posters and shapes, BGR uint8 ``(height, width, 3)``."""
    rng = np.random.default_rng(seed)
    base = np.array(rng.uniform(200, 240, 3), dtype=np.float32)
    img = np.clip(base + 10.0 * _noise(rng, height, width, 8)[..., None], 0, 255)
    img = img.astype(np.uint8)
    n_posters = int(rng.integers(4, 7))
    xs = np.linspace(0, width, n_posters + 1)
    for i in range(n_posters):
        pw = int((xs[i + 1] - xs[i]) * rng.uniform(0.55, 0.8))
        ph = int(height * rng.uniform(0.3, 0.5))
        x0 = int(xs[i] + rng.uniform(0.05, 0.4) * (xs[i + 1] - xs[i] - pw))
        y0 = int(rng.uniform(0.08, 0.5) * (height - ph))
        bg = tuple(int(c) for c in rng.integers(20, 235, 3))
        cv2.rectangle(img, (x0 - 4, y0 - 4), (x0 + pw + 4, y0 + ph + 4), (30, 30, 30), -1)
        cv2.rectangle(img, (x0, y0), (x0 + pw, y0 + ph), bg, -1)
        for _ in range(int(rng.integers(6, 14))):
            col = tuple(int(c) for c in rng.integers(0, 255, 3))
            kind = rng.integers(0, 4)
            cx, cy = int(x0 + rng.uniform(0, pw)), int(y0 + rng.uniform(0, ph))
            r = int(rng.uniform(0.05, 0.25) * min(pw, ph))
            if kind == 0:
                cv2.circle(img, (cx, cy), r, col, -1)
            elif kind == 1:
                cv2.rectangle(img, (cx - r, cy - r // 2), (cx + r, cy + r // 2), col, -1)
            elif kind == 2:
                pts = rng.uniform([x0, y0], [x0 + pw, y0 + ph], size=(3, 2)).astype(np.int32)
                cv2.fillPoly(img, [pts], col)
            else:
                cv2.line(img, (cx - r, cy), (cx + r, cy + r), col, max(2, r // 6))
        cv2.rectangle(img, (x0, y0), (x0 + pw, y0 + ph), (255, 255, 255), 2)
    # skirting board and a dado rail give horizontal structure near the floor
    cv2.rectangle(img, (0, height - 18), (width, height), (70, 60, 50), -1)
    cv2.line(img, (0, int(height * 0.72)), (width, int(height * 0.72)), (110, 100, 90), 3)
    return img


def floor_texture(seed: int, size: int = 1024) -> NDArray[np.uint8]:
    """Wooden planks with grain and knots, BGR uint8 ``(size, size, 3)``."""
    rng = np.random.default_rng(seed)
    img = np.zeros((size, size, 3), np.float32)
    plank_w = size // 8
    for i in range(8):
        tone = np.array([50, 95, 140], np.float32) * rng.uniform(0.75, 1.2)
        grain = 18.0 * _noise(rng, size, plank_w, 3)[..., None] * np.array([1, 1, 1])
        streak = 12.0 * np.sin(np.linspace(0, rng.uniform(20, 60), size))[:, None, None]
        img[:, i * plank_w:(i + 1) * plank_w] = tone + grain + streak
        for cut in rng.uniform(0, size, 2).astype(int):
            img[max(0, cut - 2):cut + 2, i * plank_w:(i + 1) * plank_w] *= 0.55
        img[:, i * plank_w:i * plank_w + 3] *= 0.5
    out = np.clip(img, 0, 255).astype(np.uint8)
    for _ in range(40):
        c = (int(rng.uniform(0, size)), int(rng.uniform(0, size)))
        cv2.ellipse(out, c, (int(rng.uniform(4, 12)), int(rng.uniform(2, 6))), 90, 0, 360,
                    (25, 45, 70), -1)
    return out


def tile_texture(seed: int, size: int = 1024) -> NDArray[np.uint8]:
    """Speckled grey-blue vinyl tiles with grout lines, BGR uint8 ``(size, size, 3)``."""
    rng = np.random.default_rng(seed)
    n = 4
    step = size // n
    img = np.zeros((size, size, 3), np.float32)
    for i in range(n):
        for j in range(n):
            tone = np.array([150, 140, 128], np.float32) * rng.uniform(0.85, 1.1)
            img[i * step:(i + 1) * step, j * step:(j + 1) * step] = tone
    img += 22.0 * _noise(rng, size, size, 2)[..., None]
    img += 10.0 * _noise(rng, size, size, 24)[..., None]
    out = np.clip(img, 0, 255).astype(np.uint8)
    dots = rng.uniform(0, size, size=(600, 2)).astype(int)
    for x, y in dots:
        shade = int(rng.uniform(40, 230))
        cv2.circle(out, (int(x), int(y)), int(rng.integers(1, 4)), (shade, shade, shade), -1)
    for k in range(0, size + 1, step):
        cv2.line(out, (k, 0), (k, size), (70, 70, 70), 4)
        cv2.line(out, (0, k), (size, k), (70, 70, 70), 4)
    return out


def ceiling_texture(seed: int, size: int = 256) -> NDArray[np.uint8]:
    rng = np.random.default_rng(seed)
    img = np.clip(225 + 6 * _noise(rng, size, size, 4)[..., None], 0, 255).astype(np.uint8)
    img = np.repeat(img, 3, axis=2) if img.shape[2] == 1 else img
    for k in range(0, size, size // 4):
        cv2.line(img, (k, 0), (k, size), (180, 180, 180), 2)
        cv2.line(img, (0, k), (size, k), (180, 180, 180), 2)
    return img


def write_textures(out_dir: Path, seed: int) -> dict[str, Path]:
    """Write the room's textures as PNG files (cached: kept when already present)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    makers = {
        'floor': lambda: tile_texture(seed),
        'ceiling': lambda: ceiling_texture(seed + 1),
        'wall_north': lambda: wall_texture(seed + 11),
        'wall_south': lambda: wall_texture(seed + 12),
        'wall_east': lambda: wall_texture(seed + 13),
        'wall_west': lambda: wall_texture(seed + 14),
    }
    paths = {}
    for name, make in makers.items():
        path = out_dir / f'{name}_{seed}.png'
        if not path.is_file():
            # a name of this process's own: two processes filling one cache (two benchmarks
            # started together) must not rename each other's file away
            tmp = path.with_name(f'.{path.stem}.{os.getpid()}.tmp.png')
            cv2.imwrite(str(tmp), make())
            tmp.replace(path)
        paths[name] = path
    return paths
