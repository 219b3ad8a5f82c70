"""Top-down plots (matplotlib, Agg backend): maps, paths, objects — like the paper's figures."""
from __future__ import annotations

from collections.abc import Sequence
import os
from pathlib import Path
from typing import Any, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.teach_map import TeachMap

if TYPE_CHECKING:
    from semantic_vtr.io.bag_view import BagView
    from semantic_vtr.sim.scenario import Scenario

__all__ = ['plot_bag_view', 'plot_scenario', 'plot_teach_map', 'plot_top_down']


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(plt: Any, fig: Any, out: str | os.PathLike[str]) -> Path:
    """Write the figure as a PNG (its folder made) and close it."""
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_top_down(out: str | os.PathLike[str], *, objects: Sequence[tuple[str, NDArray[Any]]] = (),
                  paths: Sequence[tuple[str, NDArray[Any], str]] = (),
                  poses: Sequence[tuple[str, float, float, float, str]] = (),
                  title: str = '', units: str = 'm',
                  extent: tuple[float, float, float, float] | None = None,
                  boxes: Sequence[tuple[float, float, float, float, float]] = ()) -> Path:
    """Draw objects (label, xy), paths (name, (N,2) xy, colour), poses (name, x, y, yaw,
    colour) and boxes (x, y, size x, size y, yaw: props).

    Returns the written PNG path.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    if extent is not None:
        x0, x1, y0, y1 = extent
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.5, ec='0.3'))
    for bx, by, bsx, bsy, byaw in boxes:  # props (x, y, size x, size y, yaw): grey boxes
        from matplotlib.transforms import Affine2D
        patch = plt.Rectangle((bx - bsx / 2, by - bsy / 2), bsx, bsy, fc='0.75', ec='0.4')
        patch.set_transform(Affine2D().rotate_around(bx, by, byaw) + ax.transData)
        ax.add_patch(patch)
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
    return _save(plt, fig, out)


def plot_teach_map(teach_map: TeachMap, out: str | os.PathLike[str], title: str = '') -> Path:
    """Top-down view of a teach map: labelled objects, the keyframe path and, with a metric
    scale, the stretches of it where a repeat can relocalise (:mod:`~semantic_vtr.core.
    coverage`)."""
    from semantic_vtr.core.coverage import route_coverage
    units = 'm' if teach_map.metric_scale else 'map units'
    scale = teach_map.metric_scale or 1.0
    objects = [(o.label, o.xyz[:2] * scale) for o in teach_map.objects]
    path = teach_map.keyframe_positions[:, :2] * scale
    paths = [('teach keyframes', path, 'tab:blue')]
    cov = route_coverage(teach_map)
    if cov is not None:  # each run of covered keyframes, one legend entry for all
        edges = np.flatnonzero(np.diff(np.r_[0, cov.covered.astype(int), 0]))
        for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            paths.append((f'relocalisable ({100 * cov.fraction:.0f} %)' if k == 0 else
                          '_nolegend_', path[a:b], 'tab:green'))
    return plot_top_down(out, objects=objects, paths=paths,
                         title=title or f'teach map: {len(teach_map.objects)} objects, '
                                        f'{len(teach_map.keyframes)} keyframes', units=units)


def plot_bag_view(view: BagView, out: str | os.PathLike[str], title: str = '') -> Path:
    """A recorded run as RViz shows it in the fixed frame: the taught route, the robot's TF
    path and final pose, and the map markers in their own colours with their labels."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    for dot in view.markers:
        live = dot.ns == 'live'
        ax.scatter([dot.xy[0]], [dot.xy[1]], s=30 if live else 70, color=dot.rgba[:3],
                   marker='x' if live else 'o', edgecolors=None if live else 'k', zorder=3)
        if not live and dot.label:
            ax.annotate(dot.label, dot.xy, textcoords='offset points', xytext=(4, 4), fontsize=7)
    if len(view.route):
        ax.plot(view.route[:, 0], view.route[:, 1], '-', color='tab:blue', lw=1.8,
                label='vtr/route (taught base_link)')
    if len(view.robot):
        r = view.robot
        ax.plot(r[:, 1], r[:, 2], '-', color='tab:red', lw=1.4,
                label=f'{view.fixed_frame} -> base_link (TF)')
        ax.arrow(r[-1, 1], r[-1, 2], 0.35 * np.cos(r[-1, 3]), 0.35 * np.sin(r[-1, 3]),
                 head_width=0.12, color='tab:red', length_includes_head=True, zorder=4)
    ax.scatter([], [], marker='o', color='0.5', edgecolors='k', label='teach objects')
    ax.scatter([], [], marker='x', color='0.5', label='live objects (placed by the fix)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel(f'x [m] ({view.fixed_frame})')
    ax.set_ylabel('y [m]')
    ax.grid(True, lw=0.3)
    ax.legend(loc='best', fontsize=7)
    ax.set_title(title or f'TF tree: {" -> ".join(view.tree.chain("camera_optical_frame"))}',
                 fontsize=9)
    return _save(plt, fig, out)


def plot_scenario(sc: Scenario, out: str | os.PathLike[str],
                  poses: Sequence[tuple[str, float, float, float, str]], title: str) -> Path:
    """A scenario's room (walls, props), its objects by label and its teach route, with
    ``poses`` (name, x, y, yaw, colour) on it: its starts, or where runs from them ended."""
    from semantic_vtr.share import config_path
    from semantic_vtr.sim.assets import load_model_specs
    specs = load_model_specs(config_path('sim_models.yaml'))
    sx, sy = sc.room_size
    return plot_top_down(out, objects=[(specs[o.model].label, np.array([o.x, o.y]))
                                       for o in sc.objects],
                         paths=[('teach route', np.array(sc.teach_waypoints), 'tab:blue')],
                         poses=poses, title=title, extent=(-sx / 2, sx / 2, -sy / 2, sy / 2),
                         boxes=[(p.x, p.y, p.size[0], p.size[1], p.yaw_rad) for p in sc.props])
