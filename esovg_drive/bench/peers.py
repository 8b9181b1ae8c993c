"""Peer planners timed on the same scenes: pyvisgraph and extremitypathfinder (extra ``[bench]``).

Both are optional; :func:`available_peers` lists those that import. Each peer returns the
path length and the seconds it took to build its graph and answer one query.
"""

from __future__ import annotations

import importlib.util
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from esovg_drive.bench.fields import Scene


@dataclass(frozen=True)
class PeerResult:
    """One peer's answer on one scene; ``length`` is ``inf`` when it found no path."""

    length: float
    time_s: float


def _path_length(points: list[tuple[float, float]]) -> float:
    if len(points) < 2:
        return math.inf
    xy = np.asarray(points, dtype=float)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def run_pyvisgraph(scene: Scene) -> PeerResult:
    """pyvisgraph: ``VisGraph.build`` (one worker) plus ``shortest_path``."""
    import pyvisgraph as vg

    polygons = [[vg.Point(float(x), float(y)) for x, y in v] for v in scene.vertices()]
    t0 = time.perf_counter()
    graph = vg.VisGraph()
    graph.build(polygons, workers=1, status=False)
    path = graph.shortest_path(vg.Point(*scene.start), vg.Point(*scene.goal))
    elapsed = time.perf_counter() - t0
    return PeerResult(_path_length([(p.x, p.y) for p in path]), elapsed)


def run_extremitypathfinder(scene: Scene) -> PeerResult:
    """extremitypathfinder: ``store``, ``prepare`` and ``find_shortest_path``.

    Its map needs an outer boundary; a box around the whole scene with a margin cannot
    change the shortest path, which stays in the convex hull of the obstacles, start and goal.
    """
    from extremitypathfinder import PolygonEnvironment

    holes = [v[::-1].tolist() for v in scene.vertices()]  # clockwise holes
    pts = np.vstack([*scene.vertices(), [scene.start, scene.goal]])
    lo = pts.min(axis=0) - 10.0
    hi = pts.max(axis=0) + 10.0
    boundary = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]  # ccw
    t0 = time.perf_counter()
    env = PolygonEnvironment()
    env.store(boundary, holes, validate=False)
    with warnings.catch_warnings():
        # Recent versions prepare inside store() and warn that prepare() has nothing to do.
        warnings.simplefilter("ignore", UserWarning)
        env.prepare()
    path, length = env.find_shortest_path(scene.start, scene.goal)
    elapsed = time.perf_counter() - t0
    if not path or length is None:
        return PeerResult(math.inf, elapsed)
    return PeerResult(_path_length([tuple(p) for p in path]), elapsed)


PEERS: dict[str, tuple[str, Callable[[Scene], PeerResult]]] = {
    "pyvisgraph": ("pyvisgraph", run_pyvisgraph),
    "extremitypathfinder": ("extremitypathfinder", run_extremitypathfinder),
}


def available_peers() -> list[str]:
    """Names of the peers whose package is installed."""
    return [name for name, (module, _) in PEERS.items() if importlib.util.find_spec(module)]
