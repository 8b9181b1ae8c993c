"""The free straight segment (``PreparedObstacles.straight``) and the lazy preparation.

``straight`` must return the segment exactly when it is free (it may touch obstacles and run
along their edges, not through a gap their union closes, and the region covers it), decided
in exact arithmetic on the doubles by ``tests/exact_reference.py``, and then be the shortest
path: the full visibility graph
(``method="vg"``, which never takes the shortcut) finds the same length. The obstacles it
reports as considered are those meeting the equilateral space and the region, found here
with shapely's ``intersects`` (exact on the corners' doubles).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import float_convex
from exact_reference import ExactScene, reference_plan
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from esovg_drive import PlanStatus, equilateral_space, plan, prepare

GRID = 16
SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}


# --- scenes -----------------------------------------------------------------------------------

coord = st.integers(0, GRID)


@st.composite
def grid_convex(draw) -> Polygon:
    """An integer box or triangle (touching and overlapping others freely)."""
    x0, y0 = draw(coord), draw(coord)
    if draw(st.booleans()):
        return box(x0, y0, x0 + draw(st.integers(1, 5)), y0 + draw(st.integers(1, 5)))
    d = st.integers(-5, 5)
    pts = [(x0, y0), (x0 + draw(d), y0 + draw(d)), (x0 + draw(d), y0 + draw(d))]
    poly = Polygon(pts)
    return poly if poly.area > 0 else box(x0, y0, x0 + 1, y0 + 1)


@st.composite
def rectangle_region(draw) -> Polygon | None:
    """None, or an integer rectangle that may leave out the start, the goal or obstacles."""
    if draw(st.booleans()):
        return None
    x0, y0 = draw(st.integers(-2, 3)), draw(st.integers(-2, 3))
    x1, y1 = draw(st.integers(GRID - 4, GRID + 2)), draw(st.integers(GRID - 4, GRID + 2))
    return box(x0, y0, x1, y1)


grid_point = st.tuples(st.integers(-1, GRID + 1), st.integers(-1, GRID + 1)).map(
    lambda p: (float(p[0]), float(p[1]))
)


coordinate = st.floats(-2, GRID + 2)
float_point = st.tuples(coordinate, coordinate)
rho = st.floats(5, 60)

#: A hand scene: a box across the x axis, one far above it, one below the axis.
BOXES = [box(1, -1, 3, 2), box(5, 6, 7, 8), box(4, -4, 6, -3)]


# --- references -------------------------------------------------------------------------------


def segment_is_free(start, goal, obstacles, region) -> bool:
    """The straight segment avoids the forbidden set (it may touch boundaries and run along
    edges, not through a gap a union closes), in exact arithmetic."""
    if start == goal:
        return False
    return ExactScene(list(obstacles), region, [start, goal]).segment_free(start, goal)


def expected_considered(start, goal, obstacles, region, rho_deg) -> list[int]:
    space = Polygon(equilateral_space(np.asarray(start, float), np.asarray(goal, float), rho_deg))
    return [
        k
        for k, o in enumerate(obstacles)
        if o.intersects(space) and (region is None or o.intersects(region))
    ]


def assert_direct(result, start, goal, obstacles, region, rho_deg, method) -> None:
    """``result`` is the straight segment from ``start`` to ``goal``, as documented."""
    assert result is not None
    assert result.found
    assert result.status is PlanStatus.FOUND
    np.testing.assert_array_equal(result.path, np.array([start, goal], dtype=float))
    assert not result.path.flags.writeable
    assert math.isclose(result.length, math.dist(start, goal), rel_tol=1e-12)
    assert result.method == method
    assert result.rho == rho_deg
    assert result.widenings == 0
    assert (result.n_nodes, result.n_edges) == (2, 1)
    assert result.total == len(obstacles)
    considered = expected_considered(start, goal, obstacles, region, rho_deg)
    assert result.considered_indices.tolist() == considered
    assert result.considered == len(considered)


def check_scene(obstacles, region, start, goal, rho_deg) -> None:
    scene = prepare(obstacles, region)
    direct = scene.straight(start, goal, "esovg", rho_deg)
    free = segment_is_free(start, goal, obstacles, region)
    assert (direct is not None) == free
    vg = plan(start, goal, obstacles, method="vg", region=region)
    event(f"straight: {direct is not None}, vg: {vg.status.value}")
    ref_status, ref_length = reference_plan(start, goal, obstacles, region)
    assert vg.status.value == ref_status
    if vg.found:
        assert math.isclose(vg.length, ref_length, rel_tol=1e-9, abs_tol=1e-12)
    if direct is not None:
        assert_direct(direct, start, goal, obstacles, region, rho_deg, "esovg")
        assert vg.found
        assert math.isclose(direct.length, vg.length, rel_tol=1e-9, abs_tol=1e-12)
    for method in ("esovg", "esovg-add"):
        result = plan(start, goal, obstacles, method=method, rho=rho_deg, region=region)
        assert result.status is vg.status
        if vg.found:
            assert math.isclose(result.length, vg.length, rel_tol=1e-9, abs_tol=1e-12)
        if direct is not None:
            # plan() takes the same shortcut
            assert_direct(result, start, goal, obstacles, region, rho_deg, method)


# --- property tests ---------------------------------------------------------------------------


@settings(max_examples=250, **SETTINGS)
@given(
    obstacles=st.lists(grid_convex(), max_size=7),
    region=rectangle_region(),
    start=grid_point,
    goal=grid_point,
    rho_deg=rho,
)
@example(obstacles=BOXES, region=None, start=(0.0, -1.0), goal=(4.0, -1.0), rho_deg=20.0)
@example(obstacles=BOXES, region=box(0, -2, 10, 10), start=(0.0, -2.0), goal=(9.0, -2.0),
         rho_deg=20.0)  # fmt: skip
@example(obstacles=BOXES, region=None, start=(0.0, 4.0), goal=(9.0, 4.0), rho_deg=45.0)
def test_straight_on_integer_scenes(obstacles, region, start, goal, rho_deg) -> None:
    """Integer scenes: segments along edges, through shared vertices and along the region's
    edge happen often, and GEOS decides them exactly."""
    check_scene(obstacles, region, start, goal, rho_deg)


@settings(max_examples=200, **SETTINGS)
@given(
    obstacles=st.lists(float_convex(), max_size=6),
    region=rectangle_region(),
    start=float_point,
    goal=float_point,
    rho_deg=rho,
)
def test_straight_on_float_scenes(obstacles, region, start, goal, rho_deg) -> None:
    check_scene(obstacles, region, start, goal, rho_deg)


@settings(max_examples=100, **SETTINGS)
@given(
    obstacles=st.lists(grid_convex(), max_size=6),
    start=grid_point,
    goal=grid_point,
    method=st.sampled_from(["esovg", "esovg-add"]),
)
def test_direct_queries_leave_the_scene_unprepared(obstacles, start, goal, method) -> None:
    scene = prepare(obstacles)
    result = scene.plan(start, goal, method=method)
    if segment_is_free(start, goal, obstacles, None):
        assert scene.prepare_s == scene.check_s
        assert result.timings.prepare_s == scene.check_s
    elif start != goal and obstacles:
        # plan() could not take the shortcut: it built the rings and the index
        assert scene.prepare_s > scene.check_s


# --- laziness by hand -------------------------------------------------------------------------


def test_straight_and_direct_plans_build_nothing() -> None:
    scene = prepare(BOXES)
    assert scene.prepare_s == scene.check_s
    assert scene.straight((0, -5), (10, -5)) is not None
    assert scene.prepare_s == scene.check_s
    result = scene.plan((0, -5), (10, -5))
    assert result.found
    assert scene.prepare_s == scene.check_s
    assert result.timings.prepare_s == scene.check_s
    assert scene.straight((0, 0), (4, 0)) is None  # blocked: still nothing built
    assert scene.prepare_s == scene.check_s


def test_a_blocked_query_prepares_once() -> None:
    scene = prepare(BOXES)
    blocked = scene.plan((0, 0), (4, 0))
    assert blocked.found
    assert blocked.length > 4.0
    prepared = scene.prepare_s
    assert prepared > scene.check_s
    assert blocked.timings.prepare_s == prepared
    again = scene.plan((0, 0.5), (4, 0.5), method="esovg-add")
    assert again.found
    assert scene.prepare_s == prepared  # rings and index built once only
    direct = scene.plan((0, -5), (10, -5))
    assert direct.timings.prepare_s == prepared


def test_a_segment_along_an_edge_is_straight() -> None:
    # The bottom edge of the first box: paths may run along an edge, so the straight
    # segment is free; deciding it exactly builds the rings (the float filter cannot).
    scene = prepare(BOXES)
    result = scene.straight((0, -1), (4, -1))
    assert_direct(result, (0, -1), (4, -1), BOXES, None, 20.0, "esovg")
    assert scene.prepare_s == scene.check_s  # the exact fallback is the check, not preparation
    planned = scene.plan((0, -1), (4, -1))
    np.testing.assert_array_equal(planned.path, [[0, -1], [4, -1]])


def test_a_shared_edge_is_not_straight() -> None:
    # Two boxes sharing the edge x = 3: the segment along it runs through their union.
    pair = [box(1, -1, 3, 2), box(3, -1, 5, 2)]
    scene = prepare(pair)
    assert scene.straight((3, -2), (3, 3)) is None
    result = scene.plan((3, -2), (3, 3))
    assert result.found
    assert result.length > 5.0


def test_vg_never_takes_the_shortcut() -> None:
    scene = prepare(BOXES)
    result = scene.plan((0, -5), (10, -5), method="vg")
    assert scene.prepare_s > scene.check_s
    assert result.found
    assert result.length == pytest.approx(10.0, rel=1e-12)
    assert result.considered_indices.tolist() == [0, 1, 2]  # the full graph
    assert result.rho == 90.0


# --- considered obstacles by hand -------------------------------------------------------------


def test_considered_are_the_obstacles_meeting_the_space_and_the_region() -> None:
    start, goal = (0.0, 0.0), (10.0, 0.0)
    # rho 45: the space is the square with corners (0, 0), (5, 5), (10, 0), (5, -5)
    obstacles = [
        box(4, 3, 6, 4),  # inside the space
        box(4, 4.5, 6, 6),  # over its top corner (5, 5)
        box(8, 4, 9, 5),  # outside, above the space's edge
        box(3, -3, 4, -2),  # inside, but outside the region below
    ]
    region = box(-1, -1.5, 11, 10)
    scene = prepare(obstacles, region)
    result = scene.straight(start, goal, "esovg-add", 45.0)
    assert_direct(result, start, goal, obstacles, region, 45.0, "esovg-add")
    assert result.considered_indices.tolist() == [0, 1]  # the reference, by hand
    unbounded = prepare(obstacles).straight(start, goal, rho=45.0)
    assert unbounded.considered_indices.tolist() == [0, 1, 3]
    narrow = prepare(obstacles).straight(start, goal, rho=10.0)  # apex height 0.88
    assert narrow.considered_indices.tolist() == []


# --- degenerate and bad queries ---------------------------------------------------------------


@pytest.mark.parametrize("obstacles", [[], BOXES], ids=["empty", "boxes"])
def test_start_equal_to_goal_is_not_straight(obstacles) -> None:
    scene = prepare(obstacles)
    assert scene.straight((0.0, -5.0), (0.0, -5.0)) is None
    result = scene.plan((0.0, -5.0), (0.0, -5.0))
    assert result.found
    assert result.length == 0.0


def test_no_obstacles_is_always_straight() -> None:
    result = prepare([]).straight((0, 0), (3, 4))
    assert result is not None
    assert result.length == 5.0
    assert result.considered_indices.tolist() == []
    assert result.total == 0


def test_straight_outside_the_region_is_none() -> None:
    region = box(0, 0, 10, 10)
    scene = prepare([], region)
    assert scene.straight((1, 1), (12, 1)) is None  # the goal is outside
    assert scene.straight((1, 1), (9, 9)) is not None
    assert scene.straight((0, 0), (10, 0)) is not None  # along the region's edge: covered


def test_straight_names_the_bad_point() -> None:
    scene = prepare(BOXES)
    with pytest.raises(ValueError, match=r"^start\b"):
        scene.straight((np.nan, 0.0), (1.0, 1.0))
    with pytest.raises(ValueError, match=r"^goal\b"):
        scene.straight((0.0, 0.0), (1.0, 2.0, 3.0))
