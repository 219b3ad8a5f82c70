"""What RViz or Foxglove would show of a recorded run, read from its bag for a picture
(``semantic-vtr bag plot``): the robot's path through the TF tree (``map -> base_link``), the
taught route (``vtr/route``), and the map markers (``vtr/map_markers``: spheres with their
colours and labels), all in the fixed frame."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.errors import BagError
from semantic_vtr.io.tf_tree import read_tf_tree, TfTree

__all__ = ['BagView', 'MarkerDot', 'read_bag_view']


@dataclass(frozen=True)
class MarkerDot:
    ns: str
    label: str
    xy: tuple[float, float]
    rgba: tuple[float, float, float, float]


@dataclass
class BagView:
    fixed_frame: str
    tree: TfTree
    robot: NDArray[np.float64]  # (N, 4) t, x, y, yaw of base_link in the fixed frame
    route: NDArray[np.float64]  # (M, 2) the taught route's base_link positions
    markers: list[MarkerDot] = field(default_factory=list)


def _markers(msgs: list) -> list[MarkerDot]:
    """The spheres of the last marker array, labelled by the text marker of the same object."""
    if not msgs:
        return []
    arr = msgs[-1].markers
    texts = {(m.ns, m.id - 1): m.text.split(' #')[0] for m in arr if m.type == m.TEXT_VIEW_FACING}
    return [MarkerDot(m.ns, texts.get((m.ns, m.id), ''), (m.pose.position.x, m.pose.position.y),
                      (m.color.r, m.color.g, m.color.b, m.color.a))
            for m in arr if m.type == m.SPHERE and m.action == m.ADD]


def read_bag_view(path: str | Path, fixed_frame: str = 'map', base_frame: str = 'base_link'
                  ) -> BagView:
    """BagError when the bag has no TF tree joining ``fixed_frame`` and ``base_frame``."""
    from semantic_vtr.io.bag import BagReader, deserialize
    tree = read_tf_tree(path)
    if base_frame not in tree.edges or tree.chain(base_frame)[0] != fixed_frame:
        raise BagError(f'{path}: {base_frame} does not hang from {fixed_frame} '
                       f'(the tree:\n{tree.format()})')
    reader = BagReader(path)
    present = [t for t in ('/vtr/route', '/vtr/map_markers') if t in reader.topics]
    by_topic: dict[str, list] = {t: [] for t in present}
    for m in reader.messages(present):
        by_topic[m.topic].append(deserialize(m))
    routes = by_topic.get('/vtr/route', [])
    route = np.array([[p.pose.position.x, p.pose.position.y] for p in routes[-1].poses]
                     ).reshape(-1, 2) if routes else np.zeros((0, 2))
    return BagView(fixed_frame, tree, tree.trajectory(fixed_frame, base_frame, every=5), route,
                   _markers(by_topic.get('/vtr/map_markers', [])))
