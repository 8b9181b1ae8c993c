"""ESOVG and the full visibility graph: ``plan(start, goal, obstacles, ...)``.

ESOVG (Abdul Latip, Omar and Debnath, Figure 1) plans over the obstacles that lie fully or
partly inside the equilateral space Sp-C1-Tp-C2 and widens the opening angle rho when the
path is not valid. Here "valid" means free against *all* obstacles and inside the region:
fewer obstacles can only shorten the shortest path, so a path planned over a subset that is
valid against all of them is the true shortest path. Every ESOVG result therefore has the
length of the full visibility graph's, by construction.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.freespace import FreeSpace, Place
from esovg_drive.geometry import (
    FloatArray,
    IntArray,
    InvalidInputError,
    as_obstacles,
    as_point,
    as_region,
    entry_angles,
    equilateral_space,
)
from esovg_drive.graph import VisibilityGraph
from esovg_drive.visibility import segments_blocked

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
    """Input checks, the rings and the spatial index (as built so far; the vertices are
    located as the graph needs them, in ``graph_s``)."""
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
    """The mutable part of :class:`PreparedObstacles`: what is built on first need."""

    __slots__ = ("array", "seconds", "space", "tree")

    def __init__(self) -> None:
        self.space: FreeSpace | None = None
        self.tree: shapely.STRtree | None = None
        self.array: NDArray[np.object_] | None = None
        self.seconds = 0.0


@dataclass(frozen=True)
class PreparedObstacles:
    """Obstacles and a region checked once, for several queries.

    Made by :func:`prepare`; :meth:`plan` answers one query like :func:`plan` does. The
    rings, the spatial index and the located vertices wait for the first query whose
    straight segment is not free (that check reads the raw edges).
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
    def space(self) -> FreeSpace:
        """The obstacles' and the region's free space; its rings are built by :meth:`build`
        or on first use (the straight-segment check reads the raw edges only)."""
        lazy = self._lazy
        if lazy.space is None:
            lazy.space = FreeSpace(self.polygons, self.region)
        return lazy.space

    @property
    def tree(self) -> shapely.STRtree | None:
        """A spatial index over the obstacles, for the equilateral-space queries."""
        lazy = self._lazy
        if lazy.tree is None and self.polygons:
            t0 = time.perf_counter()
            lazy.tree = shapely.STRtree(self.polygons)
            lazy.seconds += time.perf_counter() - t0
        return lazy.tree

    def build(self, index: bool) -> None:
        """Build the rings (and with ``index`` the spatial index) now, counted as
        preparation rather than in the phase that first needs them."""
        space = self.space
        if not space.has_rings:
            t0 = time.perf_counter()
            _ = space.rings
            self._lazy.seconds += time.perf_counter() - t0
        if index:
            _ = self.tree

    @property
    def prepare_s(self) -> float:
        """Seconds spent preparing so far: the checks, and rings and index once built for a
        graph (rings first built by a straight-segment check's exact tests count in that
        check's ``validate_s``); every result's ``timings.prepare_s`` is this at the time
        of its query."""
        return self.check_s + self._lazy.seconds

    def plan(
        self,
        start: Any,
        goal: Any,
        method: str = "esovg",
        rho: float = 20.0,
        rho_step: float = 5.0,
        length_hint: float = math.inf,
    ) -> PlanResult:
        """Shortest path from ``start`` to ``goal`` among the prepared obstacles.

        ``length_hint`` (same unit as the coordinates) is a guess of the shortest length
        that speeds up plans among many vertices far from the way (a roundabout's ring):
        the graph first keeps only corners within the ellipse of that string, and the plan
        is repeated in full if no path that short is found there. The result is the same.
        """
        _check_args(method, rho, rho_step)
        if not length_hint > 0:  # also NaN
            raise ValueError(f"length_hint: must be > 0, got {length_hint}")
        start_xy = as_point(start, "start")
        goal_xy = as_point(goal, "goal")
        if method != "vg":
            direct = _straight(self, start_xy, goal_xy, method, rho)
            if direct is not None:
                return direct
        return _solve(self, start_xy, goal_xy, method, rho, rho_step, float(length_hint))

    def straight(
        self, start: Any, goal: Any, method: str = "esovg", rho: float = 20.0
    ) -> PlanResult | None:
        """The straight segment from ``start`` to ``goal`` when it is free (its ends free,
        no point of it forbidden): the shortest path, found without a graph. ``None``
        otherwise. ``method`` is only reported.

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
    space = scene.space
    t1 = time.perf_counter()
    ends = np.array([start_xy, goal_xy])
    quick = space.straight_check(start_xy, goal_xy)
    if quick is False:
        return None
    if quick is None:
        if space.place(ends) != [Place.FREE, Place.FREE]:
            return None
        if segments_blocked(ends[:1], ends[1:], space.rings)[0]:
            return None
    t2 = time.perf_counter()
    array = scene.array
    considered = np.zeros(0, dtype=np.intp)
    if len(array):
        meets = shapely.intersects(
            shapely.polygons(equilateral_space(start_xy, goal_xy, rho)), array
        )
        if scene.region is not None:
            meets &= shapely.intersects(scene.region, array)
        considered = np.flatnonzero(meets)
    t3 = time.perf_counter()
    ends.setflags(write=False)
    return PlanResult(
        status=PlanStatus.FOUND,
        path=ends,
        length=math.hypot(*(goal_xy - start_xy).tolist()),
        method=method,
        rho=float(rho),
        considered=len(considered),
        total=len(array),
        widenings=0,
        n_nodes=2,
        n_edges=1,
        considered_indices=_readonly(considered),
        timings=PlanTimings(
            prepare_s=scene.prepare_s, filter_s=t3 - t2, validate_s=t2 - t1
        ),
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


class _Widening:
    """The opening angles ESOVG tries, ``rho + k * rho_step``, and the obstacles each holds.

    Instead of stepping blindly, the next angle is the first of these at or past the angle
    at which some obstacle not yet considered enters the equilateral space; the entry
    angles are float estimates, each confirmed with the space itself (a shapely query).
    """

    def __init__(
        self, scene: PreparedObstacles, start: FloatArray, goal: FloatArray, rho: float, step: float
    ) -> None:
        self.scene, self.start, self.goal = scene, start, goal
        self.rho0, self.step = rho, step
        self.k = 0
        self._entry: FloatArray | None = None

    @property
    def rho(self) -> float:
        return self.rho0 + self.k * self.step

    def at(self, k: int) -> NDArray[np.bool_]:
        """Obstacles meeting the equilateral space at ``rho + k * rho_step``."""
        n = self.scene.total
        rho = self.rho0 + k * self.step
        if rho >= 90.0:
            return np.ones(n, dtype=bool)
        mask = np.zeros(n, dtype=bool)
        tree = self.scene.tree
        if tree is not None:
            space = Polygon(equilateral_space(self.start, self.goal, rho))
            mask[tree.query(space, predicate="intersects")] = True
        return mask

    def _k_at_or_past(self, angle: float) -> int:
        return max(self.k + 1, math.ceil((angle - self.rho0) / self.step - 1e-9))

    def widen(self, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Move to the first angle past the current one whose obstacles are more than
        ``mask``; return them (with ``mask``)."""
        if self._entry is None:
            rings = self.scene.space.rings
            own = rings.owner >= 0
            a = rings.vertex[own]
            b = rings.vertex[rings.next_index[own]]
            self._entry = entry_angles(
                self.start, self.goal, a, b, rings.owner[own], self.scene.total
            )
        k_full = max(self.k + 1, math.ceil((90.0 - self.rho0) / self.step))
        for angle in np.unique(self._entry[~mask]).tolist():
            k = self._k_at_or_past(angle)
            if k >= k_full:
                break
            for trial in (k - 1, k, k + 1):
                if trial <= self.k:
                    continue
                grown = self.at(trial) | mask
                if grown.sum() > mask.sum():
                    self.k = trial
                    return grown
            self.k = k + 1
        self.k = k_full
        return np.ones(len(mask), dtype=bool)


def _result(
    scene: PreparedObstacles,
    status: PlanStatus,
    method: str,
    rho: float,
    mask: NDArray[np.bool_],
    size: tuple[int, int],
    path: FloatArray,
    length: float,
    widenings: int,
    timings: PlanTimings,
) -> PlanResult:
    considered = np.flatnonzero(mask).astype(np.intp)
    found = status is PlanStatus.FOUND
    return PlanResult(
        status=status,
        path=_readonly(np.array(path if found else np.zeros((0, 2)), dtype=np.float64)),
        length=length if found else math.inf,
        method=method,
        rho=rho,
        considered=len(considered),
        total=scene.total,
        widenings=widenings,
        n_nodes=size[0],
        n_edges=size[1],
        considered_indices=_readonly(considered),
        timings=timings,
    )


_BAD_ENDS = {
    (0, Place.OUTSIDE): PlanStatus.START_OUTSIDE_REGION,
    (0, Place.INSIDE): PlanStatus.START_IN_OBSTACLE,
    (1, Place.OUTSIDE): PlanStatus.GOAL_OUTSIDE_REGION,
    (1, Place.INSIDE): PlanStatus.GOAL_IN_OBSTACLE,
}


def _solve(
    scene: PreparedObstacles,
    start_xy: FloatArray,
    goal_xy: FloatArray,
    method: str,
    rho: float,
    rho_step: float,
    length_hint: float = math.inf,
) -> PlanResult:
    """One query; with a finite ``length_hint``, first over the nodes within its ellipse
    only. A path found there no longer than the hint is the shortest (the shortest is no
    longer, so its corners lie in the ellipse); otherwise the query is made again in full,
    and the result's timings count both."""
    first = _solve_once(scene, start_xy, goal_xy, method, rho, rho_step, length_hint)
    if not math.isfinite(length_hint) or (first.found and first.length <= length_hint):
        return first
    if first.status in _BAD_ENDS.values():
        return first  # an end off the free space: no bound changes that
    full = _solve_once(scene, start_xy, goal_xy, method, rho, rho_step, math.inf)
    a, b = first.timings, full.timings
    timings = PlanTimings(
        b.prepare_s,
        a.filter_s + b.filter_s,
        a.graph_s + b.graph_s,
        a.search_s + b.search_s,
        a.validate_s + b.validate_s,
    )
    return dataclasses.replace(full, timings=timings)


def _solve_once(
    scene: PreparedObstacles,
    start_xy: FloatArray,
    goal_xy: FloatArray,
    method: str,
    rho: float,
    rho_step: float,
    bound: float,
) -> PlanResult:
    """One query: the ESOVG loop, or the full graph, over the nodes within ``bound``."""
    scene.build(index=method != "vg")
    t0 = time.perf_counter()
    space = scene.space
    n = scene.total
    rho_out = 90.0 if method == "vg" else float(rho)
    none = np.zeros(n, dtype=bool)
    places = space.place(np.array([start_xy, goal_xy]))
    for k, place in enumerate(places):
        if place is not Place.FREE:
            timings = PlanTimings(prepare_s=scene.prepare_s, validate_s=time.perf_counter() - t0)
            return _result(scene, _BAD_ENDS[k, place], method, rho_out, none, (0, 0),
                           np.zeros((0, 2)), math.inf, 0, timings)
    if np.array_equal(start_xy, goal_xy):
        return _result(scene, PlanStatus.FOUND, method, rho_out, none, (2, 1),
                       np.array([start_xy, goal_xy]), 0.0, 0, PlanTimings(scene.prepare_s))
    validate_s = time.perf_counter() - t0
    graph = VisibilityGraph(space, start_xy, goal_xy, bound=bound)
    filter_s = 0.0
    widenings = 0
    if method == "vg":
        mask = np.ones(n, dtype=bool)
        widening = None
    else:
        t = time.perf_counter()
        widening = _Widening(scene, start_xy, goal_xy, float(rho), float(rho_step))
        mask = widening.at(0)
        filter_s += time.perf_counter() - t
    while True:
        graph.grow(mask)
        path, length = graph.shortest_path()
        if not len(path):
            status = PlanStatus.NO_PATH  # none among a subset: none among all either
            break
        if mask.all() or widening is None:
            status = PlanStatus.FOUND
            break
        t = time.perf_counter()
        blockers = space.path_blockers(path, mask, first_only=method != "esovg-add")
        validate_s += time.perf_counter() - t
        if len(blockers) == 0:
            status = PlanStatus.FOUND
            break
        widenings += 1
        t = time.perf_counter()
        if method == "esovg-add":
            grown = mask.copy()
            grown[blockers] = True
        else:
            grown = widening.widen(mask)
        filter_s += time.perf_counter() - t
        mask = grown
    if widening is not None:
        rho_out = min(widening.rho, 90.0)
    timings = PlanTimings(scene.prepare_s, filter_s, graph.graph_s, graph.search_s, validate_s)
    size = (graph.n_nodes, graph.n_edges)
    return _result(scene, status, method, rho_out, mask, size, path, length, widenings, timings)
