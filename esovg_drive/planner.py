"""ESOVG and the full visibility graph: ``plan(start, goal, obstacles, ...)``.

ESOVG (Abdul Latip, Omar and Debnath, Figure 1) plans over the obstacles that lie fully or
partly inside the equilateral space Sp-C1-Tp-C2 and widens the opening angle rho when the
path is not valid. Here "valid" means free against *all* obstacles and inside the region:
fewer obstacles can only shorten the shortest path, so a path planned over a subset that is
valid against all of them is the true shortest path. Every ESOVG result therefore has the
length of the full visibility graph's, by construction.

This module holds the entry points and the prepared scene; one query is
:mod:`esovg_drive.solve`, its result :mod:`esovg_drive.plan_result`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.freespace import FreeSpace
from esovg_drive.geometry import as_obstacles, as_point, as_region
from esovg_drive.plan_result import METHODS, PlanResult, PlanStatus, PlanTimings, check_args
from esovg_drive.solve import solve, straight_result

__all__ = [
    "METHODS",
    "PlanResult",
    "PlanStatus",
    "PlanTimings",
    "PreparedObstacles",
    "plan",
    "plan_many",
    "prepare",
]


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
    check_args(method, rho, rho_step)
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
        check_args(method, rho, rho_step)
        if not length_hint > 0:  # also NaN
            raise ValueError(f"length_hint: must be > 0, got {length_hint}")
        start_xy = as_point(start, "start")
        goal_xy = as_point(goal, "goal")
        if method != "vg":
            direct = straight_result(self, start_xy, goal_xy, method, rho)
            if direct is not None:
                return direct
        return solve(self, start_xy, goal_xy, method, rho, rho_step, float(length_hint))

    def straight(
        self, start: Any, goal: Any, method: str = "esovg", rho: float = 20.0
    ) -> PlanResult | None:
        """The straight segment from ``start`` to ``goal`` when it is free (its ends free,
        no point of it forbidden): the shortest path, found without a graph. ``None``
        otherwise. ``method`` is only reported.

        The obstacles reported as considered are those meeting the equilateral space at
        ``rho`` degrees (and the region), as ESOVG would have chosen them.
        """
        check_args(method, rho, 5.0)
        return straight_result(self, as_point(start, "start"), as_point(goal, "goal"), method, rho)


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
    check_args(method, rho, rho_step)
    start_xy = as_point(start, "start")
    goal_list = [as_point(g, f"goals[{k}]") for k, g in enumerate(goals)]
    scene = prepare(obstacles, region)
    return [scene.plan(start_xy, g, method, rho, rho_step) for g in goal_list]
