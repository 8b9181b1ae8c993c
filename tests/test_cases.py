"""Hand-made planning cases with known answers, each run forwards and reversed, all methods.

Every expected length below is worked out by hand from the geometry in the comment next to
it (tangent segments and edges of the obstacles); no number is copied from the planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
import shapely
from reference import reference_plan
from shapely.geometry import MultiPolygon, Polygon, box

from esovg_drive import METHODS, PlanStatus, equilateral_space, plan

S2 = math.sqrt(2.0)
S5 = math.sqrt(5.0)

_SWAP = {
    PlanStatus.START_IN_OBSTACLE: PlanStatus.GOAL_IN_OBSTACLE,
    PlanStatus.GOAL_IN_OBSTACLE: PlanStatus.START_IN_OBSTACLE,
    PlanStatus.START_OUTSIDE_REGION: PlanStatus.GOAL_OUTSIDE_REGION,
    PlanStatus.GOAL_OUTSIDE_REGION: PlanStatus.START_OUTSIDE_REGION,
}


@dataclass(frozen=True)
class Case:
    name: str
    start: tuple[float, float]
    goal: tuple[float, float]
    obstacles: list = field(default_factory=list)
    region: Polygon | MultiPolygon | None = None
    status: PlanStatus = PlanStatus.FOUND
    length: float = math.inf
    path: list | None = None
    """The unique shortest path, start to goal, when it is unique."""
    reversed_status: PlanStatus | None = None
    """Status with start and goal swapped, when it is not the mirrored status."""


def _half_disk_detour(a: float, r: float) -> float:
    """Shortest path from (-a, 0) to (a, 0) above the half-disk of radius r < a at the origin.

    Two tangent segments of length sqrt(a^2 - r^2) and the arc between the tangent points,
    which spans pi - 2 * acos(r / a).
    """
    return 2.0 * math.sqrt(a * a - r * r) + r * (math.pi - 2.0 * math.acos(r / a))


def _annulus_sector(r_in: float, r_out: float, n: int) -> Polygon:
    """Upper half of an annulus, arcs approximated by n segments with vertices on the circles."""
    t = np.linspace(0.0, math.pi, n + 1)
    unit = np.column_stack([np.cos(t), np.sin(t)])
    unit[[0, -1]] = [[1.0, 0.0], [-1.0, 0.0]]  # exact ends: the radial edges lie on y = 0
    return Polygon(np.vstack([r_out * unit, r_in * unit[::-1]]))


U_OBSTACLE = Polygon([(0, 0), (6, 0), (6, 6), (4, 6), (4, 2), (2, 2), (2, 6), (0, 6)])
U_REGION = Polygon([(0, 0), (10, 0), (10, 10), (7, 10), (7, 3), (3, 3), (3, 10), (0, 10)])
L_REGION = Polygon([(0, 0), (10, 0), (10, 10), (8, 10), (8, 2), (0, 2)])
CORRIDOR = box(0, 0, 10, 2)
HOLED = Polygon(box(0, 0, 10, 10).exterior.coords, [box(3, 3, 7, 7).exterior.coords])
RING_OBSTACLE = Polygon(box(3, 3, 7, 7).exterior.coords, [box(4, 4, 6, 6).exterior.coords])

CASES = [
    # Empty field: the straight segment.
    Case("empty", (0, 0), (3, 4), [], length=5.0, path=[(0, 0), (3, 4)]),
    Case("empty-none", (1, 1), (4, 5), None, length=5.0, path=[(1, 1), (4, 5)]),
    # One box in the way: below it (1, -1), (3, -1) is sqrt2 + 2 + sqrt2; above it
    # (1, 2), (3, 2) is 2 sqrt5 + 2, longer.
    Case(
        "one-box",
        (0, 0),
        (4, 0),
        [box(1, -1, 3, 2)],
        length=2 * S2 + 2,
        path=[(0, 0), (1, -1), (3, -1), (4, 0)],
    ),
    # An obstacle that does not block: straight line.
    Case("box-aside", (0, 0), (4, 0), [box(1, 1, 3, 2)], length=4.0, path=[(0, 0), (4, 0)]),
    # Start on the middle of the left edge of box(1,-1,3,1): along the edge to a corner
    # (1), over the top (2), down to the goal (sqrt2).
    Case("start-on-edge", (1, 0), (4, 0), [box(1, -1, 3, 1)], length=3 + S2),
    # Start on a vertex: along the top edge (2), then sqrt2.
    Case(
        "start-on-vertex",
        (1, 1),
        (4, 0),
        [box(1, -1, 3, 1)],
        length=2 + S2,
        path=[(1, 1), (3, 1), (4, 0)],
    ),
    # Start on the edge facing the goal: straight away from the obstacle.
    Case(
        "start-on-edge-facing",
        (3, 0),
        (5, 0),
        [box(1, -1, 3, 1)],
        length=2.0,
        path=[(3, 0), (5, 0)],
    ),
    # Start on a vertex, leaving diagonally away from the box.
    Case(
        "start-on-vertex-away",
        (3, 1),
        (5, 3),
        [box(1, -1, 3, 1)],
        length=math.sqrt(8),
        path=[(3, 1), (5, 3)],
    ),
    # Goal on an edge facing the start, goal on a vertex.
    Case("goal-on-edge", (-2, 0), (1, 0), [box(1, -1, 3, 1)], length=3.0, path=[(-2, 0), (1, 0)]),
    Case(
        "goal-on-vertex",
        (-2, 4),
        (1, 1),
        [box(1, -1, 3, 1)],
        length=math.sqrt(18),
        path=[(-2, 4), (1, 1)],
    ),
    # Start and goal on the facing edges of two boxes.
    Case(
        "both-on-edges",
        (3, 0),
        (5, 0),
        [box(1, -1, 3, 1), box(5, -1, 7, 1)],
        length=2.0,
        path=[(3, 0), (5, 0)],
    ),
    # Start on the reflex vertex (2, 2) inside the pocket of a U-shaped obstacle, leaving
    # through the pocket's opening: straight, sqrt(1 + 36).
    Case(
        "start-on-reflex-vertex",
        (2, 2),
        (3, 8),
        [U_OBSTACLE],
        length=math.sqrt(37),
        path=[(2, 2), (3, 8)],
    ),
    # From the pocket of the U to below it: up to (2, 6) (sqrt5), along the arm's top (2),
    # down the outer side (6), to the goal (sqrt13); the right side is the mirror image.
    Case("out-of-pocket", (3, 4), (3, -2), [U_OBSTACLE], length=S5 + 2 + 6 + math.sqrt(13)),
    # Path running along an edge: the bottom edge of box(1,0,3,1) lies on the segment.
    Case("along-edge", (0, 0), (4, 0), [box(1, 0, 3, 1)], length=4.0),
    # Along the edges of two boxes on either side of the line.
    Case("between-edges", (0, 0), (6, 0), [box(1, 0, 3, 1), box(3, -1, 5, 0)], length=6.0),
    # Two boxes sharing the edge y = 0, x in [1, 2]: a wall; the shared edge is no gap.
    # Around it: (1, +-2), (2, +-2): 2 sqrt5 + 1.
    Case(
        "shared-edge-wall", (0, 0), (3, 0), [box(1, -2, 2, 0), box(1, 0, 2, 2)], length=2 * S5 + 1
    ),
    # Partly shared edge (x in [1.5, 2]): below via (1, -2), (2, -2) is 2 sqrt5 + 1; above
    # via (1.5, 2), (2.5, 2) is 2.5 + 1 + sqrt(4.25), longer.
    Case(
        "partly-shared-edge",
        (0, 0),
        (3, 0),
        [box(1, -2, 2, 0), box(1.5, 0, 2.5, 2)],
        length=2 * S5 + 1,
        path=[(0, 0), (1, -2), (2, -2), (3, 0)],
    ),
    # Overlapping boxes act as their union: (1, 1), (3, 1) on the top, then straight to the
    # goal over the lower box's corner (4, 0): sqrt2 + 2 + sqrt5.
    Case(
        "overlap-union",
        (0, 0),
        (5, 0),
        [box(1, -1, 3, 1), box(2, -2, 4, 0)],
        length=S2 + 2 + S5,
        path=[(0, 0), (1, 1), (3, 1), (5, 0)],
    ),
    # Corner-to-corner pinch: boxes touching only at (1, 1); the diagonal passes through.
    Case(
        "pinch-diagonal",
        (0, 2),
        (2, 0),
        [box(0, 0, 1, 1), box(1, 1, 2, 2)],
        length=2 * S2,
        path=[(0, 2), (2, 0)],
    ),
    # Along the edges of two boxes touching at the pinch (2, 0).
    Case("pinch-along", (0, 0), (4, 0), [box(1, -1, 2, 0), box(2, 0, 3, 1)], length=4.0),
    # Four boxes whose corners touch, enclosing the cell around the goal: the pinch
    # (-1, 1) lets the diagonal through.
    Case(
        "pinch-ring",
        (-3, 3),
        (0, 0),
        [box(-3, -1, -1, 1), box(1, -1, 3, 1), box(-1, 1, 1, 3), box(-1, -3, 1, -1)],
        length=3 * S2,
        path=[(-3, 3), (0, 0)],
    ),
    # Touching boxes sharing edges around the goal: a closed ring, no path.
    Case(
        "touching-ring",
        (-2, 3),
        (3, 3),
        [box(0, 0, 6, 1), box(0, 5, 6, 6), box(0, 1, 1, 5), box(5, 1, 6, 5)],
        status=PlanStatus.NO_PATH,
    ),
    # Overlapping boxes forming a ring around the goal: no path.
    Case(
        "overlapping-ring",
        (-2, 3),
        (3, 3),
        [box(0, 0, 6, 1), box(0, 5, 6, 6), box(0, 0, 1, 6), box(5, 0, 6, 6)],
        status=PlanStatus.NO_PATH,
    ),
    # Goal in the hole of a ring-shaped obstacle: no path.
    Case("ring-obstacle", (0, 0), (5, 5), [RING_OBSTACLE], status=PlanStatus.NO_PATH),
    # Region: slalom in a corridor y in [0, 2]; both boxes cross the corridor's edges.
    # Over the first at y = 1.5 and under the second at y = 0.5:
    # sqrt(4 + .25) + 2 + sqrt2 + 2 + sqrt(1 + .25).
    Case(
        "corridor-slalom",
        (1, 1),
        (9, 1),
        [box(3, -3, 5, 1.5), box(6, 0.5, 8, 5)],
        region=CORRIDOR,
        length=math.sqrt(4.25) + 2 + S2 + 2 + math.sqrt(1.25),
        path=[(1, 1), (3, 1.5), (5, 1.5), (6, 0.5), (8, 0.5), (9, 1)],
    ),
    # An obstacle wholly outside the region does not matter.
    Case(
        "obstacle-outside-region",
        (1, 1),
        (9, 1),
        [box(4, 3, 6, 5)],
        region=CORRIDOR,
        length=8.0,
        path=[(1, 1), (9, 1)],
    ),
    # Region with a hole: around the hole's corners (3, 7), (7, 7) (or the mirror image):
    # 2 sqrt8 + 4.
    Case("region-hole", (1, 5), (9, 5), [], region=HOLED, length=4 + 4 * S2),
    # L-shaped region: bend at the reflex vertex (8, 2): sqrt50 twice.
    Case(
        "region-L",
        (1, 1),
        (9, 9),
        [],
        region=L_REGION,
        length=2 * math.sqrt(50),
        path=[(1, 1), (8, 2), (9, 9)],
    ),
    # U-shaped region: bend at both reflex vertices (3, 3), (7, 3): 2 sqrt40 + 4.
    Case(
        "region-U",
        (1, 9),
        (9, 9),
        [],
        region=U_REGION,
        length=2 * math.sqrt(40) + 4,
        path=[(1, 9), (3, 3), (7, 3), (9, 9)],
    ),
    # An obstacle flush with the top edge of the region only: under it, 2 sqrt10 + 2.
    Case(
        "flush-one-side",
        (1, 2),
        (9, 2),
        [box(4, 1, 6, 4)],
        region=box(0, 0, 10, 4),
        length=2 * math.sqrt(10) + 2,
        path=[(1, 2), (4, 1), (6, 1), (9, 2)],
    ),
    # An obstacle flush with both edges of the region: the zero-width gaps along the
    # region's edges are not passable.
    Case(
        "flush-closes-gap",
        (1, 2),
        (9, 2),
        [box(4, 0, 6, 4)],
        region=box(0, 0, 10, 4),
        status=PlanStatus.NO_PATH,
    ),
    # Two touching obstacles, each flush with one edge: closed as well.
    Case(
        "flush-touching-pair",
        (1, 2),
        (9, 2),
        [box(4, 0, 6, 2), box(4, 2, 6, 4)],
        region=box(0, 0, 10, 4),
        status=PlanStatus.NO_PATH,
    ),
    # From the region's edge next to an obstacle flush with it, around the obstacle (not
    # along the zero-width gap under it): up to (2, 2) (sqrt5), over it (4), down (sqrt5).
    Case(
        "flush-around",
        (1, 0),
        (7, 0),
        [box(2, 0, 6, 2)],
        region=box(0, 0, 10, 4),
        length=2 * S5 + 4,
        path=[(1, 0), (2, 2), (6, 2), (7, 0)],
    ),
    # Start and goal both on the zero-width gap where an obstacle's edge lies on the
    # region's edge: the gap belongs to the obstacle (no free space touches them).
    Case(
        "endpoints-in-flush-gap",
        (3, 0),
        (5, 0),
        [box(2, 0, 6, 2)],
        region=box(0, 0, 10, 4),
        status=PlanStatus.START_IN_OBSTACLE,
        reversed_status=PlanStatus.START_IN_OBSTACLE,
    ),
    # The same round the corner of the region: box(0,0,3,2) fills the corner of
    # box(0,0,5,3); (1, 0) and (0, 1) lie on the gaps along the two edges. (The straight
    # segment between them crosses the obstacle's interior.)
    Case(
        "endpoints-in-corner-gap",
        (1, 0),
        (0, 1),
        [box(0, 0, 3, 2)],
        region=box(0, 0, 5, 3),
        status=PlanStatus.START_IN_OBSTACLE,
        reversed_status=PlanStatus.START_IN_OBSTACLE,
    ),
    # A wall across the corridor region: no path.
    Case(
        "wall-across-corridor",
        (1, 1),
        (9, 1),
        [box(4, -1, 6, 5)],
        region=CORRIDOR,
        status=PlanStatus.NO_PATH,
    ),
    # A diamond touching the region's edges at single points (5, 0) and (5, 4): the pinch
    # (5, 4) is passable, sqrt(16 + .25) twice.
    Case(
        "region-pinch",
        (1, 3.5),
        (9, 3.5),
        [Polygon([(5, 0), (6, 2), (5, 4), (4, 2)])],
        region=box(0, 0, 10, 4),
        length=2 * math.sqrt(16.25),
        path=[(1, 3.5), (5, 4), (9, 3.5)],
    ),
    # Region made of two squares touching at the corner (2, 2): through the pinch.
    Case(
        "region-multipolygon-pinch",
        (1, 1),
        (3, 3),
        [],
        region=MultiPolygon([box(0, 0, 2, 2), box(2, 2, 4, 4)]),
        length=2 * S2,
        path=[(1, 1), (3, 3)],
    ),
    # Region made of two separate squares: no path between them.
    Case(
        "region-disjoint",
        (1, 1),
        (4, 4),
        [],
        region=MultiPolygon([box(0, 0, 2, 2), box(3, 3, 5, 5)]),
        status=PlanStatus.NO_PATH,
    ),
    # Endpoints not free.
    Case(
        "start-in-obstacle", (2, 0), (5, 0), [box(1, -1, 3, 1)], status=PlanStatus.START_IN_OBSTACLE
    ),
    Case(
        "goal-in-obstacle",
        (-1, 0),
        (2, 0.5),
        [box(1, -1, 3, 1)],
        status=PlanStatus.GOAL_IN_OBSTACLE,
    ),
    # On the shared edge of two touching boxes: inside their union.
    Case(
        "start-on-shared-edge",
        (1.5, 0),
        (5, 0),
        [box(1, -2, 2, 0), box(1, 0, 2, 2)],
        status=PlanStatus.START_IN_OBSTACLE,
    ),
    # Inside the overlap of two obstacles, and inside one obstacle under another's vertex.
    Case(
        "start-in-overlap",
        (2.5, -0.5),
        (6, 0),
        [box(1, -1, 3, 1), box(2, -2, 4, 0)],
        status=PlanStatus.START_IN_OBSTACLE,
    ),
    Case(
        "start-outside-region",
        (-1, 1),
        (9, 1),
        [],
        region=CORRIDOR,
        status=PlanStatus.START_OUTSIDE_REGION,
    ),
    Case(
        "goal-outside-region",
        (1, 1),
        (9, 3),
        [],
        region=CORRIDOR,
        status=PlanStatus.GOAL_OUTSIDE_REGION,
    ),
    Case(
        "start-in-region-hole",
        (5, 5),
        (1, 1),
        [],
        region=HOLED,
        status=PlanStatus.START_OUTSIDE_REGION,
    ),
    # The region check comes first: a start inside an obstacle outside the region.
    Case(
        "start-in-obstacle-outside-region",
        (-2, 1),
        (9, 1),
        [box(-3, 0, -1, 2)],
        region=CORRIDOR,
        status=PlanStatus.START_OUTSIDE_REGION,
    ),
    # Start outside the region and goal in an obstacle: the start is reported; reversed,
    # the start (now in the obstacle) is reported.
    Case(
        "start-outside-goal-in-obstacle",
        (-1, 1),
        (5, 1),
        [box(4, 0.5, 6, 1.5)],
        region=CORRIDOR,
        status=PlanStatus.START_OUTSIDE_REGION,
        reversed_status=PlanStatus.START_IN_OBSTACLE,
    ),
    # start == goal.
    Case("same-point", (2, 2), (2, 2), [box(3, 3, 4, 4)], length=0.0),
    Case("same-point-on-boundary", (3, 3.5), (3, 3.5), [box(3, 3, 4, 4)], length=0.0),
    Case(
        "same-point-in-obstacle",
        (3.5, 3.5),
        (3.5, 3.5),
        [box(3, 3, 4, 4)],
        status=PlanStatus.START_IN_OBSTACLE,
        reversed_status=PlanStatus.START_IN_OBSTACLE,
    ),
    Case(
        "same-point-outside-region",
        (5, 5),
        (5, 5),
        [],
        region=CORRIDOR,
        status=PlanStatus.START_OUTSIDE_REGION,
        reversed_status=PlanStatus.START_OUTSIDE_REGION,
    ),
]

RUNS = [
    pytest.param(case, method, rev, id=f"{case.name}-{method}{'-reversed' if rev else ''}")
    for case in CASES
    for method in METHODS
    for rev in (False, True)
]


def _oriented(case: Case, rev: bool):
    if not rev:
        return case.start, case.goal, case.status, case.path
    status = case.reversed_status or _SWAP.get(case.status, case.status)
    path = None if case.path is None else case.path[::-1]
    return case.goal, case.start, status, path


def _check_common(result, method: str, obstacles) -> None:
    assert result.found == (result.status is PlanStatus.FOUND)
    assert result.method == method
    n = 0 if obstacles is None else len(obstacles)
    assert result.total == n
    assert 0 <= result.considered <= result.total
    assert result.considered == len(result.considered_indices)
    assert np.all(np.diff(result.considered_indices) > 0)
    assert not result.path.flags.writeable
    assert result.path.ndim == 2
    assert result.path.shape[1] == 2
    with pytest.raises(ValueError):
        result.path[0:1] = 7.0
    if method == "vg":
        assert result.rho == 90.0
        assert result.widenings == 0
    if not result.found:
        assert result.path.shape == (0, 2)
        assert result.length == math.inf
    else:
        # The path's vertices are graph nodes and its segments graph edges.
        assert result.n_nodes >= len(result.path)
        assert result.n_edges >= len(result.path) - 1
    timings = result.timings
    for name in ("prepare_s", "filter_s", "graph_s", "search_s", "validate_s"):
        assert getattr(timings, name) >= 0.0
    assert math.isclose(
        timings.total_s,
        timings.prepare_s
        + timings.filter_s
        + timings.graph_s
        + timings.search_s
        + timings.validate_s,
    )


@pytest.mark.parametrize(("case", "method", "rev"), RUNS)
def test_case(case: Case, method: str, rev: bool, valid_path) -> None:
    start, goal, status, path = _oriented(case, rev)
    result = plan(start, goal, case.obstacles, method=method, region=case.region)
    _check_common(result, method, case.obstacles)
    if result.found:  # whatever was expected, a returned path must be free
        valid_path(result, start, goal, case.obstacles or [], case.region)
    assert result.status is status
    if status is not PlanStatus.FOUND:
        return
    assert math.isclose(result.length, case.length, rel_tol=1e-12, abs_tol=1e-12)
    valid_path(result, start, goal, case.obstacles or [], case.region)
    if path is not None:
        np.testing.assert_allclose(result.path, np.asarray(path, dtype=float), rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_case_agrees_with_reference(case: Case) -> None:
    """The hand-computed answers also match the brute-force oracle (checks the oracle too)."""
    status, length = reference_plan(case.start, case.goal, case.obstacles or [], case.region)
    assert status == case.status.value
    if case.status is PlanStatus.FOUND:
        assert math.isclose(length, case.length, rel_tol=1e-12, abs_tol=1e-12)


@pytest.mark.parametrize("case", [c for c in CASES if c.region is None], ids=lambda c: c.name)
def test_vg_considers_everything(case: Case) -> None:
    """The full graph considers every obstacle (with a region: see the test below)."""
    result = plan(case.start, case.goal, case.obstacles, method="vg", region=case.region)
    if result.status in (PlanStatus.FOUND, PlanStatus.NO_PATH) and case.start != case.goal:
        n = 0 if case.obstacles is None else len(case.obstacles)
        assert result.considered == result.total == n
        assert result.considered_indices.tolist() == list(range(n))


@pytest.mark.parametrize("method", METHODS)
def test_obstacles_on_region_edge_are_considered(method: str) -> None:
    """Obstacles across or flush with the region's edge shape the path: they are considered.

    In the corridor y in [0, 2] from (1, 1) to (9, 1): box 0 crosses the lower edge and
    forces the path up to y = 1.5 over x in [4, 6]; box 1 lies wholly outside; box 2 floats
    on the base line and is passed over at y = 1.5 too; box 3 is flush with the lower edge
    and blocks the descent (6, 1.5) -> (9, 1) at x = 8 (y = 7/6 < 1.2), so the path bends
    at its corner (8, 1.2).
    """
    obstacles = [box(4, -1, 6, 1.5), box(4, 3, 6, 5), box(2, 0.5, 3, 1.5), box(7, 0, 8, 1.2)]
    result = plan((1, 1), (9, 1), obstacles, method=method, region=CORRIDOR)
    assert result.found
    expected = math.sqrt(1.25) + 4 + math.sqrt(4.09) + math.sqrt(1.04)
    assert math.isclose(result.length, expected, rel_tol=1e-12)
    np.testing.assert_array_equal(result.path, [(1, 1), (2, 1.5), (6, 1.5), (8, 1.2), (9, 1)])
    considered = set(result.considered_indices.tolist())
    assert {0, 2, 3} <= considered
    assert result.considered == len(considered)


# A long wall x in [4, 6], y in [-10, 10] between (0, 0) and (10, 0), and two posts outside
# the rho = 20 degree space that block the detours (0, 0) -> (4, +-10) planned over the wall
# alone (at x = 1.5 that segment is at |y| = 3.75, inside the posts' y range [3, 4]).
# The shortest path passes the post's corner (1, +-4): sqrt17 + sqrt(9 + 36) to the wall's
# corner, 2 along its end, sqrt(16 + 100) down to the goal (via (2, 3) it is
# sqrt13 + sqrt53 > sqrt17 + sqrt45 to the wall's corner). The posts reach into the space
# Sp-C1-Tp-C2, whose upper side is y = x tan(rho) for x <= 5, once 2 tan(rho) >= 3, first
# at rho = 60 with rho_step 5.
WALL = [box(4, -10, 6, 10), box(1, 3, 2, 4), box(1, -4, 2, -3)]
WALL_LENGTH = math.sqrt(17) + math.sqrt(45) + 2 + math.sqrt(116)


@pytest.mark.parametrize("rev", [False, True])
def test_long_wall_forces_widening(rev: bool, valid_path) -> None:
    start, goal = ((0.0, 0.0), (10.0, 0.0))[:: -1 if rev else 1]
    vg = plan(start, goal, WALL, method="vg")
    esovg = plan(start, goal, WALL, method="esovg", rho=20.0, rho_step=5.0)
    add = plan(start, goal, WALL, method="esovg-add", rho=20.0)
    for result in (vg, esovg, add):
        assert result.found
        assert math.isclose(result.length, WALL_LENGTH, rel_tol=1e-12)
        valid_path(result, start, goal, WALL)
    assert esovg.widenings >= 1
    assert esovg.rho > 20.0
    assert esovg.rho == pytest.approx(60.0)
    assert esovg.considered == 3
    assert add.widenings >= 1
    assert add.considered >= 2
    # At the first angle only the wall meets the equilateral space.
    first = plan(start, goal, WALL[:1], method="esovg", rho=20.0)
    assert first.widenings == 0
    assert first.rho == 20.0


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("rev", [False, True])
def test_endpoint_exactly_on_edge_of_overlapping_obstacle(method: str, rev: bool) -> None:
    """An endpoint exactly on an obstacle's edge is free, even where that obstacle overlaps
    another one.

    (15, 5) lies on the edge y = x - 10 of triangle T (orientation determinant exactly 0 in
    integers) and outside the thin triangle U, which crosses T's edges at points such as
    (17.2, 7.2) that doubles cannot represent. Along y = 5 the segment from (10, 5) meets
    T only at (15, 5) (T lies below y = x - 10 there) and U lies above y = 7, so the path
    is the straight segment of length 5.
    """
    t = Polygon([(14, 4), (18, 8), (14, 3)])
    u = Polygon([(14, 8), (18, 7), (14, 9)])
    assert t.touches(shapely.Point(15, 5))
    assert t.intersects(u)
    assert not u.intersects(shapely.Point(15, 5))
    start, goal = ((10.0, 5.0), (15.0, 5.0))[:: -1 if rev else 1]
    alone = plan(start, goal, [t], method=method)
    assert alone.found
    assert alone.length == 5.0
    result = plan(start, goal, [t, u], method=method)
    assert result.status is PlanStatus.FOUND
    assert result.length == 5.0


def test_esovg_considers_only_the_space_when_valid() -> None:
    # Obstacles far off the base line are not needed: the straight path is valid at once.
    obstacles = [box(4, -0.5, 6, 0.5), box(0, 50, 1, 51), box(9, -51, 10, -50)]
    result = plan((0, 0), (10, 0), obstacles, method="esovg", rho=20.0)
    assert result.found
    assert result.widenings == 0
    assert result.rho == 20.0
    assert result.considered_indices.tolist() == [0]
    # Around the box: (4, +-0.5), (6, +-0.5): 2 sqrt(16.25) + 2.
    assert math.isclose(result.length, 2 * math.sqrt(16.25) + 2, rel_tol=1e-12)


def test_annulus_sector_bends_at_inner_arc(valid_path) -> None:
    """A curved non-convex region: the path wraps the inner arc's (reflex) vertices."""
    n = 64
    region = _annulus_sector(5.0, 10.0, n)
    start, goal = (-7.5, 0.0), (7.5, 0.0)
    # The inner chain, with the diameter, bounds a convex set between the half-disks of
    # radius 5 cos(pi / 2n) and 5, so the detour length lies between theirs.
    low = _half_disk_detour(7.5, 5.0 * math.cos(math.pi / (2 * n)))
    high = _half_disk_detour(7.5, 5.0)
    ref_status, ref_length = reference_plan(start, goal, [], region)
    assert ref_status == "found"
    for method in METHODS:
        for s, g in ((start, goal), (goal, start)):
            result = plan(s, g, [], method=method, region=region)
            assert result.found
            assert low - 1e-9 <= result.length <= high + 1e-9
            assert math.isclose(result.length, ref_length, rel_tol=1e-9)
            valid_path(result, s, g, [], region)
            radius = np.hypot(*result.path[1:-1].T)
            assert len(radius) >= 2
            np.testing.assert_allclose(radius, 5.0, rtol=1e-12)


def test_annulus_sector_with_obstacle(valid_path) -> None:
    region = _annulus_sector(5.0, 10.0, 48)
    obstacle = box(-1.0, 5.5, 1.0, 9.5)  # across the top of the sector, inside it
    start, goal = (-7.5, 0.0), (7.5, 0.0)
    ref_status, ref_length = reference_plan(start, goal, [obstacle], region)
    assert ref_status == "found"
    for method in METHODS:
        result = plan(start, goal, [obstacle], method=method, region=region)
        assert result.found
        assert math.isclose(result.length, ref_length, rel_tol=1e-9)
        valid_path(result, start, goal, [obstacle], region)


def test_equilateral_space_corners() -> None:
    # rho = 45: C1, C2 on the mid-line at half the base length from the mid-point.
    corners = equilateral_space(np.array([0.0, 0.0]), np.array([2.0, 0.0]), 45.0)
    np.testing.assert_allclose(corners, [[0, 0], [1, 1], [2, 0], [1, -1]], atol=1e-12)
    # rho = 30 on a vertical base of length 4: offset 2 tan(30) along the normal (-dy, dx).
    corners = equilateral_space(np.array([1.0, 1.0]), np.array([1.0, 5.0]), 30.0)
    off = 2 * math.tan(math.radians(30))
    np.testing.assert_allclose(corners, [[1, 1], [1 - off, 3], [1, 5], [1 + off, 3]], atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_not_found_fields(method: str) -> None:
    result = plan((0, 0), (5, 5), [RING_OBSTACLE], method=method)
    assert result.status is PlanStatus.NO_PATH
    assert not result.found
    assert result.length == math.inf
    assert result.path.shape == (0, 2)
    assert not result.path.flags.writeable
