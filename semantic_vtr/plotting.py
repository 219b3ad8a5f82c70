"""Top-down plots (matplotlib, Agg backend): maps, paths, objects — like the paper's figures."""
from __future__ import annotations

from collections.abc import Sequence
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.teach_map import TeachMap

__all__ = ['plot_teach_map', 'plot_top_down']


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_top_down(out: str | os.PathLike[str], *, objects: Sequence[tuple[str, NDArray[Any]]] = (),
                  paths: Sequence[tuple[str, NDArray[Any], str]] = (),
                  poses: Sequence[tuple[str, float, float, float, str]] = (),
                  title: str = '', units: str = 'm',
                  extent: tuple[float, float, float, float] | None = None) -> Path:
    """Draw objects (label, xy), paths (name, (N,2) xy, colour) and poses (name, x, y, yaw, colour).

    Returns the written PNG path.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    if extent is not None:
        x0, x1, y0, y1 = extent
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.5, ec='0.3'))
    labels = sorted({lbl for lbl, _ in objects})
    cmap = plt.get_cmap('tab20')
    colour = {lbl: cmap(i % 20) for i, lbl in enumerate(labels)}
    for lbl, xy in objects:
        ax.scatter([xy[0]], [xy[1]], s=60, color=colour[lbl], edgecolors='k', zorder=3)
        ax.annotate(lbl, (xy[0], xy[1]), textcoords='offset points', xytext=(4, 4), fontsize=7)
    for name, xy, col in paths:
        xy = np.asarray(xy)
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1], '-', color=col, lw=1.8, label=name)
            ax.plot(xy[0, 0], xy[0, 1], 'o', color=col, ms=5)
            ax.plot(xy[-1, 0], xy[-1, 1], 's', color=col, ms=5)
    for name, x, y, yaw, col in poses:
        ax.arrow(x, y, 0.35 * np.cos(yaw), 0.35 * np.sin(yaw), head_width=0.12, color=col,
                 length_includes_head=True, zorder=4)
        if name:
            ax.annotate(name, (x, y), textcoords='offset points', xytext=(-8, -12), fontsize=7,
                        color=col)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel(f'x [{units}]')
    ax.set_ylabel(f'y [{units}]')
    ax.grid(True, lw=0.3)
    if paths:
        ax.legend(loc='best', fontsize=8)
    if title:
        ax.set_title(title)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def plot_teach_map(teach_map: TeachMap, out: str | os.PathLike[str], title: str = '') -> Path:
    """Top-down view of a teach map: labelled objects and the keyframe path."""
    units = 'm' if teach_map.metric_scale else 'map units'
    scale = teach_map.metric_scale or 1.0
    objects = [(o.label, o.xyz[:2] * scale) for o in teach_map.objects]
    path = teach_map.keyframe_positions[:, :2] * scale
    return plot_top_down(out, objects=objects, paths=[('teach keyframes', path, 'tab:blue')],
                         title=title or f'teach map: {len(teach_map.objects)} objects, '
                                        f'{len(teach_map.keyframes)} keyframes', units=units)
