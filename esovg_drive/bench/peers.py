"""Peer planners timed on the same scenes: pyvisgraph and extremitypathfinder (extra ``[bench]``).

Both are optional; :func:`available_peers` lists those that import. Each peer is called the
way its own documentation says is fastest, and one call of a ``run_*`` function is one query
from scratch: the peer builds its graph of the scene, then answers the query on it. The two
parts are timed separately (``build_s`` and ``query_s``); ``time_s`` is their sum, the
counterpart of one :func:`esovg_drive.planner.plan` call, which prepares the obstacles and
answers the query. Converting the scene to the peer's input types is not timed.

* pyvisgraph: ``VisGraph().build(polygons, workers=1, status=False)`` (its docs: build the
  graph once, then query it; one worker, since our planners run on one core too), then
  ``shortest_path(start, goal)``, which adds the visibility edges of start and goal
  temporarily.
* extremitypathfinder: ``PolygonEnvironment().store(boundary, holes, validate=False)``,
  which computes its visibility graph (since 2.5.0 storing "automatically triggers the
  preparation of the visibility graph": no separate ``prepare()``), then
  ``find_shortest_path(start, goal, verify=False)`` on it, as its own speed benchmark times
  queries. With the ``numba`` extra installed (``[bench]`` installs
  ``extremitypathfinder[numba]``) it JIT-compiles its kernels; :func:`warm_up` runs every
  peer once on a throw-away scene so that no compilation falls inside a timer.
  Versions that take the polygons in the constructor (no ``store``) are called that way.
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry import box

from esovg_drive.bench.fields import Scene


@dataclass(frozen=True)
class PeerResult:
    """One peer's answer on one scene; ``length`` is ``inf`` when it found no path.

    ``build_s`` is the seconds spent building the peer's graph of the obstacles (reusable
    for further queries on the same scene), ``query_s`` the seconds answering the query on
    it, ``time_s`` their sum.
    """

    length: float
    build_s: float
    query_s: float

    @property
    def time_s(self) -> float:
        return self.build_s + self.query_s


def _path_length(points: list[tuple[float, float]]) -> float:
    if len(points) < 2:
        return math.inf
    xy = np.asarray(points, dtype=float)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def run_pyvisgraph(scene: Scene) -> PeerResult:
    """pyvisgraph: ``VisGraph.build`` (one worker), then ``shortest_path``."""
    import pyvisgraph as vg

    polygons = [[vg.Point(float(x), float(y)) for x, y in v] for v in scene.vertices()]
    start, goal = vg.Point(*scene.start), vg.Point(*scene.goal)
    t0 = time.perf_counter()
    graph = vg.VisGraph()
    graph.build(polygons, workers=1, status=False)
    t1 = time.perf_counter()
    path = graph.shortest_path(start, goal)
    t2 = time.perf_counter()
    return PeerResult(_path_length([(p.x, p.y) for p in path]), t1 - t0, t2 - t1)


def run_extremitypathfinder(scene: Scene) -> PeerResult:
    """extremitypathfinder: ``store`` (which builds the graph), then ``find_shortest_path``.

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
    if hasattr(PolygonEnvironment, "store"):
        env = PolygonEnvironment()
        env.store(boundary, holes, validate=False)
    else:  # newer versions take the polygons in the constructor
        env = PolygonEnvironment(boundary, holes, validate=False)
    t1 = time.perf_counter()
    path, length = env.find_shortest_path(scene.start, scene.goal, verify=False)
    t2 = time.perf_counter()
    if not path or length is None:
        return PeerResult(math.inf, t1 - t0, t2 - t1)
    return PeerResult(_path_length([tuple(p) for p in path]), t1 - t0, t2 - t1)


PEERS: dict[str, tuple[str, Callable[[Scene], PeerResult]]] = {
    "pyvisgraph": ("pyvisgraph", run_pyvisgraph),
    "extremitypathfinder": ("extremitypathfinder", run_extremitypathfinder),
}

#: What each peer's timers contain, for the CSV's ``timer`` column and the header.
PEER_TIMERS: dict[str, str] = {
    "pyvisgraph": "build = VisGraph().build(workers=1) (its whole graph); query = shortest_path",
    "extremitypathfinder": (
        "build = PolygonEnvironment().store (its whole graph); "
        "query = find_shortest_path(verify=False)"
    ),
}


def available_peers() -> list[str]:
    """Names of the peers whose package is installed."""
    return [name for name, (module, _) in PEERS.items() if importlib.util.find_spec(module)]


def extremitypathfinder_numba() -> bool:
    """Whether extremitypathfinder runs its kernels compiled by Numba (it uses Numba
    whenever Numba imports; without it, plain Python stand-ins of the same functions)."""
    try:
        from extremitypathfinder import utils_numba
    except ImportError:  # a layout without this module: it uses Numba if Numba imports
        return importlib.util.find_spec("numba") is not None
    return str(getattr(utils_numba.njit, "__module__", "")).startswith("numba")


def warm_up_scene() -> Scene:
    """A throw-away scene whose straight route is blocked, so a query takes every code
    path of a graph search (the free-straight-segment shortcuts would skip most of it)."""
    obstacles = (
        box(40.0, 30.0, 60.0, 70.0),
        box(20.0, 60.0, 30.0, 80.0),
        box(70.0, 20.0, 80.0, 45.0),
    )
    return Scene((0.0, 50.0), (100.0, 50.0), obstacles, seed=-1, size=100.0)


def warm_up(peers: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """Run each of ``peers`` once on :func:`warm_up_scene`, before any timer starts:
    imports, Numba's JIT compilation (or loading its cache) and first-call costs fall
    here. Returns each peer's seconds for that first call (imports excluded)."""
    scene = warm_up_scene()
    seconds: dict[str, Any] = {}
    for name in peers:
        module, run_peer = PEERS[name]
        importlib.import_module(module)  # extremitypathfinder compiles or loads its kernels
        t0 = time.perf_counter()
        run_peer(scene)
        seconds[name] = round(time.perf_counter() - t0, 4)
    return seconds
