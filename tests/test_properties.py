"""Property-based tests over random obstacle fields (hypothesis).

Integer-grid fields (boxes, triangles, non-convex star polygons, overlapping and touching
freely) are mapped exactly by integer translations and quarter turns, so those change
nothing; float-coordinate convex polygons (raw doubles) exercise the general case. Paths are
checked in exact arithmetic (``conftest.assert_valid_path``), and the widening of ESOVG is
checked against its definition with the exact reference (``tests/exact_reference.py``).
"""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
import shapely
from conftest import assert_valid_path, float_convex
from exact_reference import reference_plan
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from shapely.affinity import affine_transform
from shapely.geometry import Polygon, box

from esovg_drive import METHODS, PlanStatus, equilateral_space, plan

GRID = 16
SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}

coord = st.integers(0, GRID)


@st.composite
def grid_box(draw) -> Polygon:
    x0, y0 = draw(coord), draw(coord)
    w, h = draw(st.integers(1, 5)), draw(st.integers(1, 5))
    return box(x0, y0, x0 + w, y0 + h)


@st.composite
def grid_triangle(draw) -> Polygon:
    x0, y0 = draw(coord), draw(coord)
    d = st.integers(-5, 5)
    pts = [(x0, y0), (x0 + draw(d), y0 + draw(d)), (x0 + draw(d), y0 + draw(d))]
    (ax, ay), (bx, by), (cx, cy) = pts
    cross = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    if cross == 0:
        return box(x0, y0, x0 + 1, y0 + 1)
    return Polygon(pts)


@st.composite
def grid_star(draw) -> Polygon:
    """A star-shaped, usually non-convex polygon: integer points sorted by angle round a centre."""
    cx, cy = draw(coord), draw(coord)
    offsets = draw(
        st.lists(
            st.tuples(st.integers(-5, 5), st.integers(-5, 5)).filter(lambda t: t != (0, 0)),
            min_size=4,
            max_size=8,
        )
    )
    by_angle: dict[float, tuple[int, int]] = {}
    for dx, dy in offsets:
        by_angle.setdefault(math.atan2(dy, dx), (dx, dy))
    pts = [(cx + dx, cy + dy) for _, (dx, dy) in sorted(by_angle.items())]
    poly = Polygon(pts) if len(pts) >= 3 else Polygon()
    if poly.is_empty or not poly.is_valid or poly.area <= 0:
        return box(cx, cy, cx + 2, cy + 1)
    return poly


grid_obstacle = st.one_of(grid_box(), grid_triangle(), grid_star())
grid_fields = st.lists(grid_obstacle, min_size=0, max_size=8)
dense_fields = st.lists(grid_obstacle, min_size=6, max_size=14)


@st.composite
def walled_fields(draw, base=dense_fields) -> list[Polygon]:
    """A dense field, often with a tall wall across the middle that forces long detours
    out of a narrow equilateral space, where the other obstacles may block them."""
    obstacles = draw(base)
    if draw(st.integers(0, 3)):
        x0 = draw(st.integers(5, 10))
        wall = box(
            x0,
            draw(st.integers(-6, 6)),
            x0 + draw(st.integers(1, 2)),
            draw(st.integers(10, GRID + 6)),
        )
        obstacles.insert(draw(st.integers(0, len(obstacles))), wall)
    return obstacles


float_fields = st.lists(float_convex(), min_size=0, max_size=6)
float_coordinate = st.floats(-2, GRID + 2)


@st.composite
def grid_region(draw):
    """None, or a box with integer notches cut into its edges and integer holes."""
    if draw(st.booleans()):
        return None
    region = box(-1, -1, GRID + 1, GRID + 1)
    cuts = []
    for _ in range(draw(st.integers(0, 2))):  # notches across the outline
        side = draw(st.integers(0, 3))
        a = draw(st.integers(0, GRID - 3))
        w, depth = draw(st.integers(1, 4)), draw(st.integers(1, 5))
        if side == 0:
            cuts.append(box(a, -2, a + w, -1 + depth))
        elif side == 1:
            cuts.append(box(a, GRID + 1 - depth, a + w, GRID + 2))
        elif side == 2:
            cuts.append(box(-2, a, -1 + depth, a + w))
        else:
            cuts.append(box(GRID + 1 - depth, a, GRID + 2, a + w))
    for _ in range(draw(st.integers(0, 2))):  # holes
        x0, y0 = draw(st.integers(0, GRID - 2)), draw(st.integers(0, GRID - 2))
        cuts.append(box(x0, y0, x0 + draw(st.integers(1, 3)), y0 + draw(st.integers(1, 3))))
    if cuts:
        region = region.difference(shapely.union_all(cuts))
    return region


point = st.tuples(st.integers(-1, GRID + 1), st.integers(-1, GRID + 1))


def _check_found(result, start, goal, obstacles, region) -> None:
    assert_valid_path(result, start, goal, obstacles, region)
    assert result.length >= math.dist(start, goal) - 1e-9


def _check_result(result, n_obstacles: int) -> None:
    """What every result must satisfy on its own."""
    assert result.found == (result.status is PlanStatus.FOUND)
    assert result.total == n_obstacles
    indices = result.considered_indices.tolist()
    assert indices == sorted(set(indices))
    assert all(0 <= k < n_obstacles for k in indices)
    assert result.considered == len(indices)
    assert not result.path.flags.writeable
    if not result.found:
        assert result.length == math.inf
        assert result.path.shape == (0, 2)


def _compare_methods(start, goal, obstacles, region, rho, rho_step) -> None:
    vg = plan(start, goal, obstacles, method="vg", region=region)
    esovg = plan(start, goal, obstacles, method="esovg", rho=rho, rho_step=rho_step, region=region)
    add = plan(start, goal, obstacles, method="esovg-add", rho=rho, region=region)
    event(f"status: {vg.status.value}")
    event(f"esovg widened: {esovg.widenings > 0}")
    for result in (vg, esovg, add):
        _check_result(result, len(obstacles))
        assert result.status is vg.status
        if result.found:
            assert math.isclose(result.length, vg.length, rel_tol=1e-9, abs_tol=1e-12)
            _check_found(result, start, goal, obstacles, region)
    if vg.status in (PlanStatus.FOUND, PlanStatus.NO_PATH) and start != goal:
        assert vg.rho == 90.0
        if region is None:
            assert vg.considered_indices.tolist() == list(range(len(obstacles)))
            # every obstacle meeting the initial equilateral space is considered
            meets = set(space_subset(start, goal, obstacles, rho))
            for result in (esovg, add):
                assert meets <= set(result.considered_indices.tolist())


def space_subset(start, goal, obstacles, rho_deg: float) -> list[int]:
    """S(rho): the obstacles meeting the equilateral space at ``rho_deg`` (GEOS decides
    ``intersects`` exactly on the corners' doubles)."""
    space = Polygon(equilateral_space(np.asarray(start, float), np.asarray(goal, float), rho_deg))
    return [k for k, o in enumerate(obstacles) if o.intersects(space)]


def _subset_reference(start, goal, obstacles, indices) -> tuple[str, float]:
    return reference_plan(start, goal, [obstacles[k] for k in indices])


def _same_length(a: float, b: float) -> bool:
    return a == b or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def check_esovg_widening(start, goal, obstacles, rho0, rho_step, full, result) -> None:
    """ESOVG's widening against its definition (no region).

    It plans over S(r) for r = rho0 + k rho_step, k = 0, 1, ..., skipping angles that add
    no obstacle, until the path is free against all obstacles (or there is none at all);
    at r >= 90 the graph is the full one. ``full`` is the exact reference's answer.
    """
    n = len(obstacles)
    considered = result.considered_indices.tolist()
    if result.rho == 90.0:
        event("esovg: widened to the full graph")
        assert considered == list(range(n))
        k_final = math.ceil((90.0 - rho0) / rho_step)
        earlier = [k for k in range(k_final + 1) if rho0 + k * rho_step < 90.0]
    else:
        k_final = round((result.rho - rho0) / rho_step)
        assert k_final >= 0
        assert math.isclose(result.rho, rho0 + k_final * rho_step, rel_tol=1e-12, abs_tol=1e-9)
        assert result.rho < 90.0
        final = space_subset(start, goal, obstacles, result.rho)
        assert considered == final
        if k_final > 0:  # the last widening added obstacles
            assert space_subset(start, goal, obstacles, rho0 + (k_final - 1) * rho_step) != final
        # the subset's shortest path is the answer: it was free against all obstacles
        sub_status, sub_length = _subset_reference(start, goal, obstacles, final)
        assert sub_status == full[0]
        assert _same_length(sub_length, full[1])
        earlier = range(k_final)
    event(f"esovg: {len(earlier)} earlier angles")
    tried = set()
    for k in earlier:
        subset = tuple(space_subset(start, goal, obstacles, rho0 + k * rho_step))
        if subset in tried:
            continue
        tried.add(subset)
        sub_status, sub_length = _subset_reference(start, goal, obstacles, subset)
        # no path among a subset: ESOVG must stop there with no_path
        assert sub_status == "found", f"no path over S({rho0 + k * rho_step}) = {subset}"
        if _same_length(sub_length, full[1]):
            event("esovg: tie at an earlier angle (not checked)")
            continue
        # shorter than the answer: its shortest path was not free, widening was right
        assert sub_length < full[1] * (1 - 1e-9) - 1e-12, (k, subset, sub_length, full)


def check_esovg_add(start, goal, obstacles, rho0, full, result) -> None:
    """ESOVG with obstacle adding: S(rho0) plus the obstacles that blocked planned paths,
    and the path over those is the answer."""
    considered = result.considered_indices.tolist()
    assert set(space_subset(start, goal, obstacles, rho0)) <= set(considered)
    sub_status, sub_length = _subset_reference(start, goal, obstacles, considered)
    assert sub_status == full[0]
    assert _same_length(sub_length, full[1])


@settings(max_examples=350, **SETTINGS)
@given(
    obstacles=grid_fields,
    region=grid_region(),
    start=point,
    goal=point,
    rho=st.floats(5, 60),
    rho_step=st.floats(1, 20),
)
def test_esovg_equals_vg_on_grid(obstacles, region, start, goal, rho, rho_step) -> None:
    _compare_methods(start, goal, obstacles, region, rho, rho_step)


@settings(max_examples=150, **SETTINGS)
@given(
    obstacles=walled_fields(),
    region=grid_region(),
    y0=st.integers(-1, GRID + 1),
    y1=st.integers(-1, GRID + 1),
    rho=st.floats(5, 60),
    rho_step=st.floats(1, 20),
)
def test_esovg_equals_vg_across_dense_field(obstacles, region, y0, y1, rho, rho_step) -> None:
    """Start and goal on opposite sides of a crowded field: ESOVG usually has to widen."""
    _compare_methods((-1, y0), (GRID + 1, y1), obstacles, region, rho, rho_step)


@settings(max_examples=150, **SETTINGS)
@given(
    obstacles=walled_fields(st.lists(grid_obstacle, min_size=2, max_size=7)),
    y0=st.integers(-1, GRID + 1),
    y1=st.integers(-1, GRID + 1),
    rho=st.floats(5, 60),
    rho_step=st.floats(1, 20),
)
def test_widening_follows_its_definition(obstacles, y0, y1, rho, rho_step) -> None:
    """ESOVG widens rho0 + k rho_step until S(r) gives a path free against all obstacles;
    ESOVG with adding considers S(rho0) and what blocked; both give the exact length."""
    start, goal = (-1, y0), (GRID + 1, y1)
    full = reference_plan(start, goal, obstacles)
    event(f"reference: {full[0]}")
    esovg = plan(start, goal, obstacles, method="esovg", rho=rho, rho_step=rho_step)
    add = plan(start, goal, obstacles, method="esovg-add", rho=rho, rho_step=rho_step)
    vg = plan(start, goal, obstacles, method="vg")
    for result in (esovg, add, vg):
        _check_result(result, len(obstacles))
        assert result.status.value == full[0]
        assert _same_length(result.length, full[1])
    if full[0] in ("found", "no_path"):
        check_esovg_widening(start, goal, obstacles, rho, rho_step, full, esovg)
        check_esovg_add(start, goal, obstacles, rho, full, add)


# The long wall of tests/test_cases.py (WALL): posts outside the rho = 20 degree space block
# the detours over the wall alone, and they meet the space first when 2 tan(rho) >= 3.
WALL = [box(4, -10, 6, 10), box(1, 3, 2, 4), box(1, -4, 2, -3)]
WALL_LENGTH = math.sqrt(17) + math.sqrt(45) + 2 + math.sqrt(116)


def _alarm(seconds: float):
    def handler(signum, frame):
        raise TimeoutError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    return previous


@pytest.mark.parametrize("rho_step", [1e-6, 1e-3, 0.7])
def test_tiny_rho_step_widens_to_the_first_larger_space(rho_step: float) -> None:
    """rho_step = 1e-6 from rho0 = 20 to the posts' 56.31 degrees would be 36 million
    widenings: the answer must come at once (angles that add no obstacle are skipped
    without planning, and without visiting each), at the first such angle."""
    start, goal, rho0 = (0.0, 0.0), (10.0, 0.0), 20.0
    previous = _alarm(10.0)
    try:
        t = time.perf_counter()
        result = plan(start, goal, WALL, method="esovg", rho=rho0, rho_step=rho_step)
        elapsed = time.perf_counter() - t
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert elapsed < 2.0
    assert result.found
    assert math.isclose(result.length, WALL_LENGTH, rel_tol=1e-12)
    assert result.considered_indices.tolist() == [0, 1, 2]
    k = round((result.rho - rho0) / rho_step)
    assert math.isclose(result.rho, rho0 + k * rho_step, rel_tol=1e-12)
    assert space_subset(start, goal, WALL, result.rho) == [0, 1, 2]
    assert space_subset(start, goal, WALL, rho0 + (k - 1) * rho_step) == [0]
    enter = math.degrees(math.atan(1.5))  # where the posts' corners (2, +-3) meet the space
    assert enter - 1e-9 <= result.rho < enter + rho_step + 1e-9


@settings(max_examples=200, **SETTINGS)
@given(
    obstacles=float_fields,
    start=st.tuples(float_coordinate, float_coordinate),
    goal=st.tuples(float_coordinate, float_coordinate),
    rho=st.floats(5, 60),
    rho_step=st.floats(1, 20),
)
def test_esovg_equals_vg_float_convex(obstacles, start, goal, rho, rho_step) -> None:
    _compare_methods(start, goal, obstacles, None, rho, rho_step)


@settings(max_examples=40, **SETTINGS)
@given(
    obstacles=st.lists(grid_box(), min_size=2, max_size=6),
    start=point,
    goal=point,
)
def test_wide_open_field_is_found(obstacles, start, goal) -> None:
    """Boxes far away from a start and goal outside the grid never block them completely."""
    start = (start[0] - 40, start[1])
    goal = (goal[0] + 40, goal[1])
    for method in METHODS:
        result = plan(start, goal, obstacles, method=method)
        assert result.found
        _check_found(result, start, goal, obstacles, None)


def _transform(geom, a, b, d, e, xoff, yoff):
    return None if geom is None else affine_transform(geom, [a, b, d, e, xoff, yoff])


def _map_point(p, a, b, d, e, xoff, yoff):
    return (a * p[0] + b * p[1] + xoff, d * p[0] + e * p[1] + yoff)


@settings(max_examples=100, **SETTINGS)
@given(
    obstacles=grid_fields,
    region=grid_region(),
    start=point,
    goal=point,
    turns=st.integers(0, 3),
    mirror=st.booleans(),
    shift=st.tuples(st.integers(-50, 50), st.integers(-50, 50)),
    method=st.sampled_from(METHODS),
)
def test_translation_rotation_invariance(
    obstacles, region, start, goal, turns, mirror, shift, method
):
    """Integer translations, quarter turns and mirror images map the grid exactly: the
    status and the length do not change."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][turns]
    m = -1 if mirror else 1  # mirror in the y axis after the turn
    matrix = (m * c, -m * s, s, c, shift[0], shift[1])
    base = plan(start, goal, obstacles, method=method, region=region)
    moved_obstacles = [_transform(o, *matrix) for o in obstacles]
    moved_region = _transform(region, *matrix)
    moved_start, moved_goal = _map_point(start, *matrix), _map_point(goal, *matrix)
    moved = plan(moved_start, moved_goal, moved_obstacles, method=method, region=moved_region)
    assert moved.status is base.status
    if base.found:
        assert math.isclose(moved.length, base.length, rel_tol=1e-9, abs_tol=1e-12)
        _check_found(moved, moved_start, moved_goal, moved_obstacles, moved_region)


@settings(max_examples=100, **SETTINGS)
@given(obstacles=st.lists(grid_obstacle, min_size=1, max_size=7), start=point, goal=point)
def test_removing_an_obstacle_never_lengthens(obstacles, start, goal) -> None:
    """Fewer obstacles leave more free space: the shortest path can only get shorter."""
    full = plan(start, goal, obstacles, method="vg")
    fewer = plan(start, goal, obstacles[:-1], method="vg")
    if full.found:
        assert fewer.found
        assert fewer.length <= full.length * (1 + 1e-12) + 1e-12


@settings(max_examples=100, **SETTINGS)
@given(
    obstacles=grid_fields,
    region=grid_region(),
    start=point,
    goal=point,
    method=st.sampled_from(METHODS),
)
def test_reversal_symmetry(obstacles, region, start, goal, method) -> None:
    forward = plan(start, goal, obstacles, method=method, region=region)
    backward = plan(goal, start, obstacles, method=method, region=region)
    assert forward.found == backward.found
    if forward.found:
        assert math.isclose(forward.length, backward.length, rel_tol=1e-9, abs_tol=1e-12)
    elif forward.status is PlanStatus.NO_PATH:
        assert backward.status is PlanStatus.NO_PATH
