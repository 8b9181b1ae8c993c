"""ESOVG's widening: entry angles, the graph kept between widenings, the angles tried."""

from __future__ import annotations

import math

import numpy as np
import shapely
from conftest import float_convex
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

import esovg_drive.graph as graph_module
from esovg_drive import equilateral_space, plan
from esovg_drive.freespace import FreeSpace
from esovg_drive.geometry import entry_angles
from esovg_drive.graph import VisibilityGraph

SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}

endpoint = st.tuples(st.floats(-4, 20), st.floats(-4, 20))


def _meets(start, goal, obstacle: Polygon, rho: float) -> bool:
    if rho >= 90.0:
        return True
    return bool(obstacle.intersects(Polygon(equilateral_space(start, goal, rho))))


@settings(max_examples=150, **SETTINGS)
@given(float_convex(), endpoint, endpoint)
# A subnormal offset of the goal: the products of two tiny cross terms underflow to 0.
@example(box(0.0, 2.5, 1.5, 3.5), (0.0, 1.5), (5e-324, 0.0))
def test_entry_angle_is_where_the_space_first_meets_the_obstacle(obstacle, start, goal) -> None:
    # The angles are float estimates (the planner confirms each with the space itself):
    # checked to 1e-6 degrees where the geometry is not within rounding of an endpoint.
    start, goal = np.array(start), np.array(goal)
    assume(np.hypot(*(goal - start)) > 1e-3)
    assume(obstacle.distance(shapely.Point(start)) > 1e-6)
    assume(obstacle.distance(shapely.Point(goal)) > 1e-6)
    coords = np.asarray(obstacle.exterior.coords)[:-1]
    a, b = coords, np.roll(coords, -1, axis=0)
    angle = float(entry_angles(start, goal, a, b, np.zeros(len(a), np.intp), 1)[0])
    tol = 1e-6
    if angle < 89.0:
        assert _meets(start, goal, obstacle, angle + tol)
    if angle > tol:
        assert not _meets(start, goal, obstacle, min(angle, 89.9) - tol) or angle >= 89.9


def _edges(graph: VisibilityGraph) -> set[tuple[tuple[float, float], tuple[float, float]]]:
    out = set()
    for i, j in zip(graph.edge_i.tolist(), graph.edge_j.tolist(), strict=True):
        p, q = tuple(graph.xy[i].tolist()), tuple(graph.xy[j].tolist())
        out.add((min(p, q), max(p, q)))
    return out


@settings(max_examples=120, **SETTINGS)
@given(
    st.lists(float_convex(), min_size=2, max_size=7),
    st.lists(st.booleans(), min_size=7, max_size=7),
    st.lists(st.booleans(), min_size=7, max_size=7),
)
def test_grown_graph_equals_a_fresh_one(obstacles, first, second) -> None:
    start, goal = np.array([-3.0, 8.0]), np.array([19.0, 8.0])
    space = FreeSpace(list(obstacles), None)
    places = space.place(np.array([start, goal]))
    if any(p.value for p in places):
        return
    n = len(obstacles)
    m1 = np.array(first[:n])
    m2 = m1 | np.array(second[:n])
    fresh = VisibilityGraph(space, start, goal)
    fresh.grow(m2)
    saved = graph_module.ONE_CALL_WORK
    try:
        for work in (0, saved):  # old edges against the new obstacles only, or all in one call
            graph_module.ONE_CALL_WORK = work
            grown = VisibilityGraph(space, start, goal)
            grown.grow(m1)
            grown.grow(m2)
            assert _edges(grown) == _edges(fresh)
            assert sorted(map(tuple, grown.xy.tolist())) == sorted(map(tuple, fresh.xy.tolist()))
    finally:
        graph_module.ONE_CALL_WORK = saved


def test_grown_graph_closes_an_edge_along_a_new_shared_edge() -> None:
    # The old box's edge y = 0 carries a graph edge; a new box below shares that edge, and
    # together they close it (neither alone does).
    old, new = box(0, 0, 2, 2), box(0.5, -2, 1.5, 0)
    space = FreeSpace([old, new], None)
    start, goal = np.array([-1.0, 0.0]), np.array([3.0, 0.0])
    saved = graph_module.ONE_CALL_WORK
    graph_module.ONE_CALL_WORK = 0  # the old edge is retested against the new box alone
    try:
        graph = VisibilityGraph(space, start, goal)
        graph.grow(np.array([True, False]))
        assert ((-1.0, 0.0), (3.0, 0.0)) in _edges(graph)
        graph.grow(np.array([True, True]))
    finally:
        graph_module.ONE_CALL_WORK = saved
    assert ((-1.0, 0.0), (3.0, 0.0)) not in _edges(graph)
    fresh = VisibilityGraph(space, start, goal)
    fresh.grow(np.array([True, True]))
    assert _edges(graph) == _edges(fresh)


def test_tiny_rho_step_jumps_to_the_entry_angle() -> None:
    # A wall across the base line (considered at once); the path round its lower end runs
    # into a box far outside the space at 1 degree: ESOVG must widen, and each widening of
    # 1e-6 degrees would add nothing for millions of steps.
    obstacles = [box(4, -10, 6, 10), box(1, 3, 2, 4), box(1, -4.15, 2, -3.15)]
    result = plan((0, 0), (10, 0), obstacles, rho=1.0, rho_step=1e-6)
    vg = plan((0, 0), (10, 0), obstacles, method="vg")
    assert result.found and math.isclose(result.length, vg.length, rel_tol=1e-12)
    assert result.widenings >= 1
    k = (result.rho - 1.0) / 1e-6
    assert k > 1e6  # widened by tens of degrees
    assert abs(k - round(k)) < 1e-4  # a multiple of rho_step past rho (k's float error ~1e-8)
    considered = [
        i for i, o in enumerate(obstacles)
        if o.intersects(Polygon(equilateral_space((0, 0), (10, 0), result.rho)))
    ]
    assert result.considered_indices.tolist() == considered
    # One step less holds fewer obstacles: the final angle is the first that grows the set.
    before = Polygon(equilateral_space((0, 0), (10, 0), result.rho - 1e-6))
    assert sum(o.intersects(before) for o in obstacles) < len(considered)
