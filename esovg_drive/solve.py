"""One query over prepared obstacles: the free straight segment, or the ESOVG loop of the
paper's Figure 1 (or the full graph).

ESOVG plans over the obstacles meeting the equilateral space at rho, checks the path
against all obstacles, and widens rho until the path is free against all of them: the
true shortest path, the full graph's length. With a finite length hint the graph first
keeps only the corners within that ellipse around start and goal.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from esovg_drive.freespace import Place
from esovg_drive.geometry import FloatArray, entry_angles, equilateral_space
from esovg_drive.graph import VisibilityGraph
from esovg_drive.plan_result import PlanResult, PlanStatus, PlanTimings, readonly
from esovg_drive.visibility import segments_blocked

if TYPE_CHECKING:
    from esovg_drive.planner import PreparedObstacles


def straight_result(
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
        considered_indices=readonly(considered),
        timings=PlanTimings(
            prepare_s=scene.prepare_s, filter_s=t3 - t2, validate_s=t2 - t1
        ),
    )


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
        path=readonly(np.array(path if found else np.zeros((0, 2)), dtype=np.float64)),
        length=length if found else math.inf,
        method=method,
        rho=rho,
        considered=len(considered),
        total=scene.total,
        widenings=widenings,
        n_nodes=size[0],
        n_edges=size[1],
        considered_indices=readonly(considered),
        timings=timings,
    )


_BAD_ENDS = {
    (0, Place.OUTSIDE): PlanStatus.START_OUTSIDE_REGION,
    (0, Place.INSIDE): PlanStatus.START_IN_OBSTACLE,
    (1, Place.OUTSIDE): PlanStatus.GOAL_OUTSIDE_REGION,
    (1, Place.INSIDE): PlanStatus.GOAL_IN_OBSTACLE,
}


def solve(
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
