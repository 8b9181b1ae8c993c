"""Every method agrees with the exact brute-force oracle ``tests/exact_reference.py`` on
seeded cases (status, length to 1e-9, and a path that avoids the forbidden set exactly).

Integer-grid obstacles (boxes, triangles, star polygons) overlap and touch freely, and
start and goal sit on grid points, so they often lie on vertices and edges; some cases
have a region (a box with notches and holes). A second set uses float convex polygons.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from conftest import assert_valid_path
from exact_reference import reference_plan
from shapely.geometry import Polygon, box

from esovg_drive import METHODS, plan

GRID = 10
N_GRID_CASES = 250


def _grid_obstacle(rng: np.random.Generator) -> Polygon:
    kind = rng.integers(3)
    x0, y0 = (int(v) for v in rng.integers(0, GRID, 2))
    if kind == 0:
        w, h = (int(v) for v in rng.integers(1, 4, 2))
        return box(x0, y0, x0 + w, y0 + h)
    if kind == 1:
        for _ in range(20):
            d = rng.integers(-3, 4, (2, 2))
            if d[0, 0] * d[1, 1] - d[0, 1] * d[1, 0] != 0:
                return Polygon(
                    [(x0, y0), (x0 + d[0, 0], y0 + d[0, 1]), (x0 + d[1, 0], y0 + d[1, 1])]
                )
        return box(x0, y0, x0 + 1, y0 + 1)
    for _ in range(20):
        offsets = rng.integers(-3, 4, (int(rng.integers(4, 8)), 2))
        offsets = offsets[np.any(offsets != 0, axis=1)]
        angle = np.arctan2(offsets[:, 1], offsets[:, 0])
        _, first = np.unique(angle, return_index=True)
        if len(first) < 3:
            continue
        pts = offsets[first] + (x0, y0)  # sorted by angle round (x0, y0): star-shaped
        poly = Polygon(pts)
        if poly.is_valid and poly.area > 0:
            return poly
    return box(x0, y0, x0 + 2, y0 + 1)


def _grid_region(rng: np.random.Generator):
    u = rng.random()
    if u < 0.5:
        return None
    if u < 0.7:  # a strip across the field: obstacles often cut it
        y0 = int(rng.integers(0, GRID - 3))
        return box(-1, y0, GRID + 1, y0 + int(rng.integers(2, 4)))
    region = box(-1, -1, GRID + 1, GRID + 1)
    cuts = []
    for _ in range(int(rng.integers(0, 3))):  # notches across the outline
        a, w, depth = (
            int(rng.integers(0, GRID - 2)),
            int(rng.integers(1, 4)),
            int(rng.integers(1, 5)),
        )
        side = int(rng.integers(4))
        lo, hi = -2, -1 + depth
        top, far = GRID + 1 - depth, GRID + 2
        cuts.append(
            [
                box(a, lo, a + w, hi),
                box(a, top, a + w, far),
                box(lo, a, hi, a + w),
                box(top, a, far, a + w),
            ][side]
        )
    for _ in range(int(rng.integers(0, 3))):  # holes
        x0, y0 = (int(v) for v in rng.integers(0, GRID - 1, 2))
        cuts.append(box(x0, y0, x0 + int(rng.integers(1, 3)), y0 + int(rng.integers(1, 3))))
    if cuts:
        region = region.difference(shapely.union_all(cuts))
    return region


def _grid_case(seed: int):
    rng = np.random.default_rng(seed)
    obstacles = [_grid_obstacle(rng) for _ in range(int(rng.integers(0, 9)))]
    region = _grid_region(rng)
    lo, hi = (-1, -1), (GRID + 1, GRID + 1)
    if region is not None:
        x0, y0, x1, y1 = (int(v) for v in region.bounds)
        lo, hi = (x0, y0), (x1, y1)
    start = tuple(int(v) for v in rng.integers(lo, np.add(hi, 1), 2))
    goal = tuple(int(v) for v in rng.integers(lo, np.add(hi, 1), 2))
    return start, goal, obstacles, region


def _float_case(seed: int):
    rng = np.random.default_rng(10_000 + seed)
    obstacles = []
    for _ in range(int(rng.integers(0, 7))):
        centre = rng.uniform(0, GRID, 2)
        hull = shapely.convex_hull(shapely.multipoints(centre + rng.uniform(-2, 2, (6, 2))))
        if isinstance(hull, Polygon) and hull.area > 0.2:
            obstacles.append(hull)
    start = tuple(float(v) for v in rng.uniform(-1, GRID + 1, 2))
    goal = tuple(float(v) for v in rng.uniform(-1, GRID + 1, 2))
    return start, goal, obstacles, None


def _check(start, goal, obstacles, region, seed: int) -> None:
    ref_status, ref_length = reference_plan(start, goal, obstacles, region)
    rng = np.random.default_rng(seed)
    rho = float(rng.uniform(5, 60))
    rho_step = float(rng.uniform(1, 20))
    for method in METHODS:
        result = plan(
            start, goal, obstacles, method=method, rho=rho, rho_step=rho_step, region=region
        )
        assert result.status.value == ref_status, method
        if ref_status == "found":
            assert math.isclose(result.length, ref_length, rel_tol=1e-9, abs_tol=1e-12), method
            assert_valid_path(result, start, goal, obstacles, region)
        else:
            assert result.length == math.inf


@pytest.mark.parametrize("seed", range(N_GRID_CASES))
def test_grid_case_matches_reference(seed: int) -> None:
    _check(*_grid_case(seed), seed)


@pytest.mark.parametrize("seed", range(40))
def test_float_case_matches_reference(seed: int) -> None:
    _check(*_float_case(seed), seed)


def test_cases_are_varied() -> None:
    """The seeded grid cases cover found, no-path and blocked-endpoint outcomes, regions."""
    statuses = set()
    with_region = 0
    for seed in range(N_GRID_CASES):
        start, goal, obstacles, region = _grid_case(seed)
        statuses.add(reference_plan(start, goal, obstacles, region)[0])
        with_region += region is not None
    assert {"found", "no_path", "start_in_obstacle", "goal_in_obstacle"} <= statuses
    assert statuses & {"start_outside_region", "goal_outside_region"}
    assert N_GRID_CASES // 4 <= with_region <= 3 * N_GRID_CASES // 4
