"""ESOVG and the full visibility graph: ``plan(start, goal, obstacles, ...)``.

ESOVG (Abdul Latip, Omar and Debnath, Figure 1) plans over the obstacles that lie fully or
partly inside the equilateral space Sp-C1-Tp-C2 and widens the opening angle rho when the
path is not valid. Here "valid" means free against *all* obstacles and inside the region:
fewer obstacles can only shorten the shortest path, so a path planned over a subset that is
valid against all of them is the true shortest path. Every ESOVG result therefore has the
length of the full visibility graph's, by construction.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.geometry import (
    FloatArray,
    IntArray,
    InvalidInputError,
    Rings,
    as_obstacles,
    as_point,
    as_region,
    build_rings,
    equilateral_space,
    merge_overlapping,
    polygon_edges,
)
from esovg_drive.search import astar_dense, dense_weights
from esovg_drive.visibility import visible_pairs

#: Planner methods: the paper's ESOVG, ESOVG that adds colliding obstacles instead of
#: widening, and the conventional full visibility graph.
METHODS = ("esovg", "esovg-add", "vg")


class PlanStatus(StrEnum):
    """Why a plan ended: a path was found, or the reason it could not be."""

    FOUND = "found"
    START_IN_OBSTACLE = "start_in_obstacle"
    GOAL_IN_OBSTACLE = "goal_in_obstacle"
    START_OUTSIDE_REGION = "start_outside_region"
    GOAL_OUTSIDE_REGION = "goal_outside_region"
    NO_PATH = "no_path"


@dataclass(frozen=True)
class PlanTimings:
    """Wall-clock seconds spent in each phase of one ``plan`` call."""

    prepare_s: float = 0.0
    """Input checks, merging overlapping obstacles, rings and the spatial index."""
    filter_s: float = 0.0
    """Equilateral-space queries (which obstacles are considered)."""
    graph_s: float = 0.0
    """Nodes and visibility edges of the graph (all iterations)."""
    search_s: float = 0.0
    """A* over the graph (all iterations)."""
    validate_s: float = 0.0
    """Checking planned paths against all obstacles."""

    @property
    def total_s(self) -> float:
        return self.prepare_s + self.filter_s + self.graph_s + self.search_s + self.validate_s


@dataclass(frozen=True)
class PlanResult:
    """The outcome of one ``plan`` call; lengths in the caller's unit, angles in degrees."""

    status: PlanStatus
    path: FloatArray
    """``(K, 2)`` vertices from start to goal; ``(0, 2)`` when no path was found."""
    length: float
    """Euclidean length of ``path``; ``inf`` when not found."""
    method: str
    rho: float
    """Final opening angle in degrees; 90.0 means the full graph (and for ``"vg"``)."""
    considered: int
    """Input obstacles considered by the final graph."""
    total: int
    """Input obstacles given."""
    widenings: int
    """Times the considered set grew (rho widened, or colliding obstacles added)."""
    n_nodes: int
    """Nodes of the final graph, start and goal included."""
    n_edges: int
    """Edges of the final graph."""
    considered_indices: IntArray = field(repr=False)
    """Indices of the considered input obstacles, ascending."""
    timings: PlanTimings = field(default_factory=PlanTimings, repr=False)

    @property
    def found(self) -> bool:
        return self.status is PlanStatus.FOUND


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass
class _Problem:
    """Everything about the obstacles and the region that does not depend on the query."""

    polygons: list[Polygon | MultiPolygon]
    """The checked input obstacles."""
    input_tree: shapely.STRtree | None
    region: Polygon | MultiPolygon | None
    """The region as given."""
    flush_region: Polygon | MultiPolygon | None
    """The region less the obstacles flush with its edge (``None`` when there are none)."""
    merged: list[Polygon]
    """Merged obstacles that lie in the region's interior: ESOVG chooses among these."""
    source: IntArray
    """Per input obstacle: its index in ``merged``, ``-1`` when it was merged into the
    region (it is flush with the region's boundary), ``-2`` when it lies outside the region."""
    originals: dict[int, tuple[FloatArray, FloatArray]]
    """Input edges of merged outlines (see ``build_rings``)."""
    tree: shapely.STRtree | None
    status_cache: dict[tuple[float, float], str | None] = field(default_factory=dict)
    _rings: Rings | None = None
    _usable: NDArray[np.bool_] | None = None

    @property
    def planning_region(self) -> Polygon | MultiPolygon | None:
        """The region the rings bound: the given one less the flush obstacles."""
        return self.flush_region if self.flush_region is not None else self.region

    @property
    def rings(self) -> Rings:
        """Oriented rings of the merged obstacles and the region (built on first use)."""
        if self._rings is None:
            region = self.planning_region
            rings = build_rings(self.merged, region, self.originals)
            usable = np.ones(rings.n_edges, dtype=bool)
            if region is not None and self.merged:
                # Obstacle vertices off the region are no graph nodes.
                obstacle_vertex = np.flatnonzero(rings.owner >= 0)
                xy = rings.vertex[obstacle_vertex]
                shapely.prepare(region)
                inside = shapely.intersects_xy(region, xy[:, 0], xy[:, 1])
                usable[obstacle_vertex[~inside]] = False
            self._rings, self._usable = rings, usable
        return self._rings

    @property
    def usable(self) -> NDArray[np.bool_]:
        """Per ring vertex: whether it may be a graph node."""
        if self._usable is None:
            _ = self.rings
        assert self._usable is not None
        return self._usable

    def blocking(self, path: FloatArray, first_only: bool = False) -> IntArray:
        """Merged obstacles whose interior the polyline ``path`` enters, and ``-1`` if it
        leaves the planning region (GEOS predicates; no rings needed).

        Merged obstacles act as their union, so a zero-width gap between touching ones is
        closed, and the planning region has the flush obstacles cut out. With
        ``first_only`` the answer stops at the first blocking obstacle found.
        """
        line = shapely.LineString(path)
        region = self.planning_region
        found: list[int] = []
        if region is not None and not region.covers(line):
            found.append(-1)
            if first_only:
                return np.asarray(found, dtype=np.intp)
        if self.merged:
            assert self.tree is not None
            hits = self.tree.query(line, predicate="intersects")
            if len(hits):
                candidates = np.asarray(self.merged, dtype=object)[hits]
                inside = shapely.relate_pattern(line, candidates, "T********")
                found.extend(hits[inside].tolist())
        return np.asarray(found, dtype=np.intp)


def _point_status(point: FloatArray, problem: _Problem) -> str | None:
    """``"outside"`` the region, ``"inside"`` an obstacle, or ``None`` when free (cached).

    Inside means in the interior of the union of the obstacles, judged on the input
    polygons themselves (a merged outline has rounded crossing points), or in a zero-width
    gap between an obstacle and the region's edge.
    """
    key = (float(point[0]), float(point[1]))
    if key in problem.status_cache:
        return problem.status_cache[key]
    geom = shapely.Point(point)
    status: str | None = None
    tree = problem.input_tree
    if problem.region is not None and not problem.region.covers(geom):
        status = "outside"
    elif tree is not None and len(tree.query(geom, predicate="within")):
        status = "inside"
    elif tree is not None and len(touching := tree.query(geom, predicate="intersects")) > 1:
        # On an edge shared by touching obstacles?
        union = shapely.union_all([problem.polygons[i] for i in touching])
        status = "inside" if union.contains(geom) else None
    flush = problem.flush_region
    if status is None and flush is not None and not flush.covers(geom):
        status = "inside"
    problem.status_cache[key] = status
    return status


def _endpoint_status(start: FloatArray, goal: FloatArray, problem: _Problem) -> PlanStatus | None:
    """Why the start or the goal is not free, or ``None`` when both are."""
    checks = (
        (start, PlanStatus.START_IN_OBSTACLE, PlanStatus.START_OUTSIDE_REGION),
        (goal, PlanStatus.GOAL_IN_OBSTACLE, PlanStatus.GOAL_OUTSIDE_REGION),
    )
    for point, in_obstacle, outside in checks:
        status = _point_status(point, problem)
        if status == "outside":
            return outside
        if status == "inside":
            return in_obstacle
    return None


def _prepare(
    polygons: list[Polygon | MultiPolygon],
    region: Polygon | MultiPolygon | None,
) -> _Problem:
    given_region = region
    input_tree = shapely.STRtree(polygons) if polygons else None
    merged, source, tree, made_of = merge_overlapping(polygons, input_tree)
    originals = {k: polygon_edges([polygons[i] for i in v]) for k, v in made_of.items()}
    flush_region = None
    if region is not None and merged:
        # Obstacles flush with the region's boundary (sharing a piece of it) become part of
        # its outline, so no zero-width gap between an obstacle and the region's edge is
        # passable. Obstacles that cross the boundary stay obstacles; those wholly outside
        # the region cannot matter.
        array = np.asarray(merged, dtype=object)
        boundary = region.boundary
        shapely.prepare(boundary)
        shapely.prepare(region)
        on_edge = shapely.intersects(boundary, array)
        on_edge[on_edge] = shapely.relate_pattern(region, array[on_edge], "****1****")
        inside = shapely.intersects(region, array) & ~on_edge
        if on_edge.any():
            flush_region = region.difference(shapely.union_all(array[on_edge]))
            flush_members = np.flatnonzero(on_edge).tolist()
            originals[-1] = polygon_edges(
                [region]
                + [polygons[i] for k in flush_members for i in made_of.get(k, [])]
                + [merged[k] for k in flush_members if k not in made_of]
            )
        new_index = np.where(inside, np.cumsum(inside) - 1, np.where(on_edge, -1, -2))
        source = new_index[source]
        if not inside.all():
            originals = {
                int(new_index[k]): v for k, v in originals.items() if k >= 0 and inside[k]
            } | ({-1: originals[-1]} if -1 in originals else {})
            merged = [m for m, keep in zip(merged, inside.tolist(), strict=True) if keep]
            tree = shapely.STRtree(merged) if merged else None
    return _Problem(
        polygons, input_tree, given_region, flush_region, merged, source, originals, tree
    )


@dataclass
class _Graph:
    path: FloatArray
    length: float
    n_nodes: int
    n_edges: int
    graph_s: float
    search_s: float


def _shortest_path(
    problem: _Problem, start: FloatArray, goal: FloatArray, mask: NDArray[np.bool_]
) -> _Graph:
    """Shortest path over the merged obstacles selected by ``mask`` (and the region)."""
    t0 = time.perf_counter()
    rings = problem.rings.select(mask)
    usable = problem.usable[np.append(mask, True)[problem.rings.owner]]
    vertex = rings.vertex
    # Nodes: convex corners of the forbidden set, and vertices shared by several rings
    # (pinch points where obstacles or the region's outline touch), which a path can pass
    # through at any angle: those keep all free edges, no tangency filter.
    shared = rings.shared
    cand = np.flatnonzero(usable & ((rings.turn > 0) | shared))
    if len(cand):
        cand = cand[np.unique(rings.location[cand], return_index=True)[1]]
        at_end = np.all(vertex[cand] == start, axis=1) | np.all(vertex[cand] == goal, axis=1)
        cand = cand[~at_end]
    nodes = np.concatenate([start[None], goal[None], vertex[cand]])
    tangent = np.concatenate([[False, False], ~shared[cand]])
    prev_pt = np.concatenate([nodes[:2], vertex[rings.prev_index[cand]]])
    next_pt = np.concatenate([nodes[:2], vertex[rings.next_index[cand]]])
    i, j = visible_pairs(nodes, tangent, prev_pt, next_pt, rings)
    weights = dense_weights(len(nodes), i, j, nodes)
    t1 = time.perf_counter()
    heuristic = np.hypot(*(nodes - goal).T)
    order, length = astar_dense(weights, 0, 1, heuristic)
    t2 = time.perf_counter()
    path = nodes[order] if order else np.zeros((0, 2))
    return _Graph(path, length, len(nodes), len(i), t1 - t0, t2 - t1)


def _check_args(method: str, rho: float, rho_step: float) -> None:
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    for name, value in (("rho", rho), ("rho_step", rho_step)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise InvalidInputError(f"{name}: expected a number of degrees, got {value!r}")
    if not (math.isfinite(rho) and 0.0 < rho < 90.0):
        raise InvalidInputError(f"rho: the opening angle must lie in (0, 90) degrees, got {rho}")
    if not (math.isfinite(rho_step) and rho_step > 0.0):
        raise InvalidInputError(f"rho_step: must be a positive number of degrees, got {rho_step}")


def plan(
    start: Any,
    goal: Any,
    obstacles: Any,
    method: str = "esovg",
    rho: float = 20.0,
    rho_step: float = 5.0,
    region: Any = None,
) -> PlanResult:
    """Shortest collision-free path from ``start`` to ``goal`` among polygonal obstacles.

    Parameters
    ----------
    start, goal : ``(x, y)`` in the world frame.
    obstacles : sequence of shapely polygons or ``(N, 2)`` vertex arrays, any orientation,
        convex or not, possibly overlapping or touching. Their interiors are forbidden
        (touching or overlapping obstacles act as their union); a path may touch a vertex
        or run along an edge.
    method : ``"esovg"`` (the paper's algorithm), ``"esovg-add"`` (ESOVG that adds the
        obstacles a planned path collides with instead of widening rho) or ``"vg"`` (the
        full visibility graph). All three return the same, exact, shortest length.
    rho : initial opening angle of the equilateral space, degrees in (0, 90).
    rho_step : widening step of rho in degrees, > 0.
    region : optional shapely polygon (holes allowed) the path must stay inside.

    Returns
    -------
    PlanResult
        ``found`` is true exactly when a path exists; otherwise ``status`` says why.

    Raises
    ------
    InvalidInputError
        A ``ValueError`` whose message starts with the offending argument.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> result = plan((0, 0), (4, 0), [box(1, -1, 3, 2)])
    >>> result.found, round(result.length, 6), result.path.tolist()
    (True, 4.828427, [[0.0, 0.0], [1.0, -1.0], [3.0, -1.0], [4.0, 0.0]])
    """
    _check_args(method, rho, rho_step)
    start_xy = as_point(start, "start")
    goal_xy = as_point(goal, "goal")
    return prepare(obstacles, region).plan(start_xy, goal_xy, method, rho, rho_step)


class _Lazy:
    """The mutable part of :class:`PreparedObstacles`: the problem, built on first need."""

    __slots__ = ("array", "problem", "seconds")

    def __init__(self) -> None:
        self.problem: _Problem | None = None
        self.array: NDArray[np.object_] | None = None
        self.seconds = 0.0


@dataclass(frozen=True)
class PreparedObstacles:
    """Obstacles and a region checked once, for several queries.

    Made by :func:`prepare`; :meth:`plan` answers one query like :func:`plan` does. Merging
    the obstacles and indexing them waits for the first query whose straight segment is
    not free (a free one is the shortest path at once).
    """

    polygons: list[Polygon | MultiPolygon] = field(repr=False)
    """The checked input obstacles."""
    region: Polygon | MultiPolygon | None = field(repr=False)
    check_s: float
    """Seconds the input checks took."""
    _lazy: _Lazy = field(default_factory=_Lazy, repr=False, compare=False)

    @property
    def total(self) -> int:
        return len(self.polygons)

    @property
    def array(self) -> NDArray[np.object_]:
        """The input obstacles as a numpy array (for vectorised shapely calls)."""
        lazy = self._lazy
        if lazy.array is None:
            lazy.array = np.asarray(self.polygons, dtype=object).reshape(-1)
        return lazy.array

    @property
    def problem(self) -> _Problem:
        """Merged, indexed obstacles and the region's relations to them (built once)."""
        lazy = self._lazy
        if lazy.problem is None:
            t0 = time.perf_counter()
            lazy.problem = _prepare(self.polygons, self.region)
            lazy.seconds = time.perf_counter() - t0
        return lazy.problem

    @property
    def prepare_s(self) -> float:
        """Seconds spent preparing so far: the checks, and merging and indexing if done;
        every result's ``timings.prepare_s`` is this at the time of its query."""
        return self.check_s + self._lazy.seconds

    def plan(
        self,
        start: Any,
        goal: Any,
        method: str = "esovg",
        rho: float = 20.0,
        rho_step: float = 5.0,
    ) -> PlanResult:
        """Shortest path from ``start`` to ``goal`` among the prepared obstacles."""
        _check_args(method, rho, rho_step)
        start_xy = as_point(start, "start")
        goal_xy = as_point(goal, "goal")
        if method != "vg":
            direct = _straight(self, start_xy, goal_xy, method, rho)
            if direct is not None:
                return direct
        problem = self.problem
        return _solve(problem, start_xy, goal_xy, method, rho, rho_step, self.prepare_s)

    def straight(
        self, start: Any, goal: Any, method: str = "esovg", rho: float = 20.0
    ) -> PlanResult | None:
        """The straight segment from ``start`` to ``goal`` when it touches no obstacle and
        stays in the region: the shortest path, found without merging or indexing anything.
        ``None`` otherwise (:meth:`plan` then decides, also on paths that run along an edge
        or through a point where obstacles touch). ``method`` is only reported.

        The obstacles reported as considered are those meeting the equilateral space at
        ``rho`` degrees (and the region), as ESOVG would have chosen them.
        """
        _check_args(method, rho, 5.0)
        return _straight(self, as_point(start, "start"), as_point(goal, "goal"), method, rho)


def _straight(
    scene: PreparedObstacles, start_xy: FloatArray, goal_xy: FloatArray, method: str, rho: float
) -> PlanResult | None:
    if np.array_equal(start_xy, goal_xy):
        return None
    t0 = time.perf_counter()
    segment = np.array([start_xy, goal_xy])
    line = shapely.linestrings(segment)
    region = scene.region
    if region is not None and not region.covers(line):
        return None
    array = scene.array
    if len(array) and shapely.intersects(line, array).any():
        return None
    t1 = time.perf_counter()
    considered = np.zeros(0, dtype=np.intp)
    if len(array):
        meets = shapely.intersects(
            shapely.polygons(equilateral_space(start_xy, goal_xy, rho)), array
        )
        if region is not None:
            meets &= shapely.intersects(region, array)
        considered = np.flatnonzero(meets)
    t2 = time.perf_counter()
    segment.setflags(write=False)
    return PlanResult(
        status=PlanStatus.FOUND,
        path=segment,
        length=math.hypot(*(goal_xy - start_xy).tolist()),
        method=method,
        rho=float(rho),
        considered=len(considered),
        total=len(array),
        widenings=0,
        n_nodes=2,
        n_edges=1,
        considered_indices=_readonly(considered),
        timings=PlanTimings(prepare_s=scene.prepare_s, filter_s=t2 - t1, validate_s=t1 - t0),
    )


def prepare(obstacles: Any, region: Any = None, check: bool = True) -> PreparedObstacles:
    """Check ``obstacles`` and ``region`` (as in :func:`plan`) once, for several queries.

    ``check=False`` skips the input checks, for shapely polygons known to be valid (such
    as those of :func:`esovg_drive.cspace.cspace_polygons`); invalid input then gives
    undefined results instead of an error.

    >>> from shapely.geometry import box
    >>> scene = prepare([box(1, -1, 3, 2)])
    >>> [round(scene.plan((0, 0), g).length, 6) for g in [(4, 0), (0, 4)]]
    [4.828427, 4.0]
    """
    t0 = time.perf_counter()
    if check:
        polygons, checked = as_obstacles(obstacles), as_region(region)
    else:
        polygons, checked = list(obstacles), region
    if checked is not None:
        shapely.prepare(checked)
    return PreparedObstacles(polygons, checked, time.perf_counter() - t0)


def plan_many(
    start: Any,
    goals: Any,
    obstacles: Any,
    method: str = "esovg",
    rho: float = 20.0,
    rho_step: float = 5.0,
    region: Any = None,
) -> list[PlanResult]:
    """:func:`plan` from one start to each of several goals, sharing the preparation.

    >>> from shapely.geometry import box
    >>> [round(r.length, 6) for r in plan_many((0, 0), [(4, 0), (0, 4)], [box(1, -1, 3, 2)])]
    [4.828427, 4.0]
    """
    _check_args(method, rho, rho_step)
    start_xy = as_point(start, "start")
    goal_list = [as_point(g, f"goals[{k}]") for k, g in enumerate(goals)]
    scene = prepare(obstacles, region)
    return [scene.plan(start_xy, g, method, rho, rho_step) for g in goal_list]


def _solve(
    problem: _Problem,
    start_xy: FloatArray,
    goal_xy: FloatArray,
    method: str,
    rho: float,
    rho_step: float,
    t_prepare: float,
) -> PlanResult:
    """One query on a prepared problem: the ESOVG loop, or the full graph."""
    t0 = time.perf_counter()
    n_total = len(problem.polygons)
    n_merged = len(problem.merged)

    def result(
        status: PlanStatus,
        graph: _Graph | None,
        rho_final: float,
        mask: NDArray[np.bool_],
        widenings: int,
        timings: PlanTimings,
    ) -> PlanResult:
        chosen = np.append(mask, [False, True])[problem.source]  # -1: region, -2: outside
        considered = np.flatnonzero(chosen) if n_total else np.zeros(0, np.intp)
        found = status is PlanStatus.FOUND and graph is not None
        path = graph.path if found and graph is not None else np.zeros((0, 2))
        return PlanResult(
            status=status,
            path=_readonly(np.array(path, dtype=np.float64)),
            length=graph.length if found and graph is not None else math.inf,
            method=method,
            rho=rho_final,
            considered=len(considered),
            total=n_total,
            widenings=widenings,
            n_nodes=graph.n_nodes if graph is not None else 0,
            n_edges=graph.n_edges if graph is not None else 0,
            considered_indices=_readonly(considered.astype(np.intp)),
            timings=timings,
        )

    full = np.ones(n_merged, dtype=bool)
    bad = _endpoint_status(start_xy, goal_xy, problem)
    if bad is not None:
        return result(
            bad,
            None,
            rho if method != "vg" else 90.0,
            np.zeros(n_merged, bool),
            0,
            PlanTimings(prepare_s=t_prepare + time.perf_counter() - t0),
        )
    if np.array_equal(start_xy, goal_xy):
        trivial = _Graph(np.array([start_xy, goal_xy]), 0.0, 2, 1, 0.0, 0.0)
        return result(
            PlanStatus.FOUND,
            trivial,
            rho if method != "vg" else 90.0,
            np.zeros(n_merged, bool),
            0,
            PlanTimings(prepare_s=t_prepare),
        )

    if method == "vg":
        graph = _shortest_path(problem, start_xy, goal_xy, full)
        status = PlanStatus.FOUND if graph.path.size else PlanStatus.NO_PATH
        timings = PlanTimings(prepare_s=t_prepare, graph_s=graph.graph_s, search_s=graph.search_s)
        return result(status, graph, 90.0, full, 0, timings)

    filter_s = graph_s = search_s = validate_s = 0.0
    # A free straight segment is the shortest path, and ESOVG validates against every
    # obstacle anyway: check it first (its equilateral space would plan it at any rho).
    t = time.perf_counter()
    direct = len(problem.blocking(np.array([start_xy, goal_xy]), first_only=True)) == 0
    validate_s += time.perf_counter() - t
    if direct:
        t = time.perf_counter()
        mask = np.zeros(n_merged, dtype=bool)
        if problem.tree is not None:
            space = Polygon(equilateral_space(start_xy, goal_xy, float(rho)))
            mask[problem.tree.query(space, predicate="intersects")] = True
        filter_s += time.perf_counter() - t
        length = float(np.hypot(*(goal_xy - start_xy)))
        straight = _Graph(np.array([start_xy, goal_xy]), length, 2, 1, 0.0, 0.0)
        timings = PlanTimings(t_prepare, filter_s, 0.0, 0.0, validate_s)
        return result(PlanStatus.FOUND, straight, float(rho), mask, 0, timings)
    rho_now = float(rho)
    widenings = 0
    added = np.zeros(n_merged, dtype=bool)
    tried: NDArray[np.bool_] | None = None
    while True:
        t = time.perf_counter()
        if rho_now >= 90.0 or problem.tree is None:
            mask = full.copy()
        else:
            space = Polygon(equilateral_space(start_xy, goal_xy, rho_now))
            mask = np.zeros(n_merged, dtype=bool)
            mask[problem.tree.query(space, predicate="intersects")] = True
            mask |= added
        filter_s += time.perf_counter() - t
        if tried is not None and np.array_equal(mask, tried):
            # Same obstacles as the last, invalid, plan: widen until the set grows.
            rho_now += rho_step
            widenings += 1
            continue
        tried = mask
        graph = _shortest_path(problem, start_xy, goal_xy, mask)
        graph_s += graph.graph_s
        search_s += graph.search_s
        if not graph.path.size:
            # No path among a subset of the obstacles: none among all of them either.
            status = PlanStatus.NO_PATH
            break
        if mask.all():
            status = PlanStatus.FOUND
            break
        t = time.perf_counter()
        owners = problem.blocking(graph.path, first_only=method != "esovg-add")
        validate_s += time.perf_counter() - t
        if len(owners) == 0:
            status = PlanStatus.FOUND
            break
        widenings += 1
        if method == "esovg-add":
            added[owners[owners >= 0]] = True
        else:
            rho_now += rho_step
    timings = PlanTimings(t_prepare, filter_s, graph_s, search_s, validate_s)
    return result(status, graph, min(rho_now, 90.0), mask, widenings, timings)
