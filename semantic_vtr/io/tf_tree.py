"""The TF tree of a bag (``/tf`` and ``/tf_static``): which frame hangs from which, how often
each transform came, and the chain of transforms between two frames (``semantic-vtr bag tf``).
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semantic_vtr.conversions import stamp_to_ns
from semantic_vtr.errors import BagError
from semantic_vtr.standard_msgs import transform_matrix

__all__ = ['TfEdge', 'TfTree', 'read_tf_tree']


@dataclass
class TfEdge:
    parent: str
    child: str
    static: bool
    stamps: list[int] = field(default_factory=list)  # every transform, in stamp order
    history: list[NDArray[np.float64]] = field(default_factory=list)

    def add(self, stamp_ns: int, T: NDArray[np.float64]) -> None:
        i = bisect.bisect_right(self.stamps, stamp_ns)
        self.stamps.insert(i, stamp_ns)
        self.history.insert(i, T)

    @property
    def count(self) -> int:
        return len(self.stamps)

    @property
    def first_ns(self) -> int:
        return self.stamps[0]

    @property
    def last_ns(self) -> int:
        return self.stamps[-1]

    @property
    def last(self) -> NDArray[np.float64]:
        """The newest transform (by stamp)."""
        return self.history[-1]

    def at(self, stamp_ns: int | None) -> NDArray[np.float64] | None:
        """The newest transform not after ``stamp_ns`` (the last one for None or a static
        edge); None before the first."""
        if stamp_ns is None or self.static:
            return self.last
        i = bisect.bisect_right(self.stamps, stamp_ns)
        return self.history[i - 1] if i else None

    def to_dict(self) -> dict[str, Any]:
        T = self.last
        return {'parent': self.parent, 'child': self.child, 'static': self.static,
                'count': self.count, 'first_s': self.first_ns * 1e-9,
                'last_s': self.last_ns * 1e-9, 'rate_hz': round(self.rate_hz, 2),
                'last_xyz': [round(float(v), 4) for v in T[:3, 3]],
                'last_yaw_deg': round(math.degrees(math.atan2(T[1, 0], T[0, 0])), 2)}

    @property
    def rate_hz(self) -> float:
        span = (self.last_ns - self.first_ns) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class TfTree:
    edges: dict[str, TfEdge] = field(default_factory=dict)  # by child frame
    conflicts: list[str] = field(default_factory=list)  # a child given two parents

    def add(self, msg: Any, static: bool) -> None:
        """The transforms of one tf2_msgs/TFMessage."""
        for t in msg.transforms:
            parent, child = t.header.frame_id.lstrip('/'), t.child_frame_id.lstrip('/')
            edge = self.edges.get(child)
            if edge is None:
                edge = self.edges[child] = TfEdge(parent, child, static)
            elif edge.parent != parent:
                self.conflicts.append(f'{child} has parents {edge.parent} and {parent}')
                continue
            edge.add(stamp_to_ns(t.header.stamp), transform_matrix(t))

    def roots(self) -> list[str]:
        return sorted({e.parent for e in self.edges.values()} - set(self.edges))

    def chain(self, frame: str) -> list[str]:
        """The frames from the root down to ``frame``."""
        out = [frame]
        while out[-1] in self.edges and len(out) <= len(self.edges):
            out.append(self.edges[out[-1]].parent)
        return out[::-1]

    def lookup(self, target: str, source: str, stamp_ns: int | None = None
               ) -> NDArray[np.float64]:
        """``target -> source`` (the source frame's pose in the target frame) from each edge's
        newest transform not after ``stamp_ns`` (the last ones for None). BagError when the
        two are not in one tree or an edge has nothing yet at ``stamp_ns``."""
        def to_root(frame: str) -> NDArray[np.float64]:
            T = np.eye(4)
            for child in self.chain(frame)[1:]:
                E = self.edges[child].at(stamp_ns)
                if E is None:
                    raise BagError(f'no {self.edges[child].parent} -> {child} yet at {stamp_ns}')
                T = T @ E
            return T
        if self.chain(target)[0] != self.chain(source)[0]:
            raise BagError(f'{target} and {source} are not in one TF tree')
        return np.linalg.inv(to_root(target)) @ to_root(source)

    def trajectory(self, target: str, source: str, every: int = 1) -> NDArray[np.float64]:
        """(N, 4) stamp_s, x, y, yaw of ``source`` in ``target`` at each ``every``-th stamp of
        the source's own edge where the whole chain is known."""
        rows = []
        for t in self.edges[source].stamps[::every] if source in self.edges else []:
            try:
                T = self.lookup(target, source, t)
            except BagError:
                continue
            rows.append((t * 1e-9, T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])))
        return np.array(rows, dtype=np.float64).reshape(-1, 4)

    def format(self) -> str:
        lines: list[str] = []

        def walk(frame: str, prefix: str) -> None:
            kids = sorted(e.child for e in self.edges.values() if e.parent == frame)
            for i, child in enumerate(kids):
                e, last = self.edges[child], i == len(kids) - 1
                d = e.to_dict()
                how = 'static' if e.static else f'{e.count} msgs, {e.rate_hz:.1f} Hz'
                lines.append(f'{prefix}{"└── " if last else "├── "}{child}  ({how}; last '
                             f'xyz {d["last_xyz"]}, yaw {d["last_yaw_deg"]} deg)')
                walk(child, prefix + ('    ' if last else '│   '))
        for root in self.roots():
            lines.append(root)
            walk(root, '')
        lines += [f'conflict: {c}' for c in sorted(set(self.conflicts))]
        return '\n'.join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {'roots': self.roots(), 'edges': [e.to_dict() for e in self.edges.values()],
                'conflicts': sorted(set(self.conflicts))}


def read_tf_tree(path: str | Path) -> TfTree:
    """The TF tree of a bag (BagError when it has no /tf and no /tf_static)."""
    from semantic_vtr.io.bag import BagReader, deserialize
    reader = BagReader(path)
    topics = [t for t in ('/tf', '/tf_static') if t in reader.topics]
    if not topics:
        raise BagError(f'{path}: no /tf or /tf_static in this bag')
    tree = TfTree()
    for m in reader.messages(topics):
        tree.add(deserialize(m), static=m.topic == '/tf_static')
    return tree
