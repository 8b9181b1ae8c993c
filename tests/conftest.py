"""Shared test setup: make ``tests/reference.py`` importable and provide path checks."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from esovg_drive.cspace import Boxes

sys.path.insert(0, str(Path(__file__).parent))


def resolvable(x: float) -> float:
    """A float coordinate, with those within 1e-9 of zero made zero.

    Doubles cannot tell a point 1e-20 from a corner in a 10 m scene: the full visibility
    graph then errs (it treats them as one point) where GEOS's exact predicates do not, so
    property tests of "ESOVG equals VG" on float scenes keep coordinates resolvable.
    """
    return 0.0 if abs(x) < 1e-9 else x


def boxes(rows) -> Boxes:
    """Boxes from ``(x, y, heading, length, width, speed)`` rows."""
    a = np.array(rows, dtype=float).reshape(-1, 6)
    return Boxes(a[:, :2], a[:, 2], a[:, 3], a[:, 4], a[:, 5])


def shapely_box(x: float, y: float, heading: float, length: float, width: float) -> Polygon:
    """An oriented rectangle built by shapely alone (the oracles' footprint)."""
    local = box(-length / 2, -width / 2, length / 2, width / 2)
    turned = affinity.rotate(local, heading, origin=(0, 0), use_radians=True)
    return affinity.translate(turned, x, y)


@st.composite
def float_convex(draw, grid: float = 16) -> Polygon:
    """A convex polygon with float vertices within 3 of a centre in [0, grid]^2 (a 1.5 x 1
    box when the hull is degenerate), coordinates kept resolvable."""
    cx = draw(st.floats(0, grid, allow_nan=False).map(resolvable))
    cy = draw(st.floats(0, grid, allow_nan=False).map(resolvable))
    offset = st.floats(-3, 3, allow_nan=False).map(resolvable)
    pts = draw(st.lists(st.tuples(offset, offset), min_size=3, max_size=7))
    hull = shapely.convex_hull(shapely.multipoints([(cx + x, cy + y) for x, y in pts]))
    if not isinstance(hull, Polygon) or hull.area < 0.5:
        return box(cx, cy, cx + 1.5, cy + 1.0)
    return hull


def union_is_exact(obstacles, union=None) -> bool:
    """Whether GEOS's union of the obstacles (or ``union``, computed from them) has no
    rounded vertices.

    Overlapping edges cross at points that doubles may not represent; the union then moves
    its boundary by an ulp, and points exactly on an input edge can land inside it. The
    union is exact when each of its vertices is an input vertex or a point of the integer
    grid (the test fields are built on it).
    """
    if not len(obstacles):
        return True
    if union is None:
        union = shapely.union_all(list(obstacles))
    coords = shapely.get_coordinates(union)
    inputs = {tuple(c) for c in shapely.get_coordinates(list(obstacles)).tolist()}
    return all((x == round(x) and y == round(y)) or (x, y) in inputs for x, y in coords.tolist())


def assert_valid_path(result, start, goal, obstacles, region=None) -> None:
    """Check a found result's path independently of the planner, with GEOS predicates.

    The path must start exactly at ``start`` and end exactly at ``goal``, its length must be
    the sum of its segment lengths, no segment may meet the interior of the union of the
    obstacles and, with a region, the closed free space (region minus obstacles) must cover
    it, so zero-width gaps between obstacles and the region's edge are not used. Each
    obstacle is also checked on its own, which stays exact when their union is not.
    """
    assert result.found
    path = np.asarray(result.path)
    assert path.ndim == 2
    assert path.shape[1] == 2
    assert len(path) >= 2
    assert np.array_equal(path[0], np.asarray(start, dtype=float))
    assert np.array_equal(path[-1], np.asarray(goal, dtype=float))
    seg_sum = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    assert math.isclose(result.length, seg_sum, rel_tol=1e-9, abs_tol=1e-12)
    obstacles = list(obstacles)
    union = shapely.union_all(obstacles) if obstacles else Polygon()
    exact = union_is_exact(obstacles, union)
    if seg_sum == 0.0:
        point = Point(start)
        assert not any(o.contains(point) for o in obstacles)
        assert not exact or not union.contains(point)
        assert region is None or region.covers(point)
        return
    # Drop repeated consecutive vertices so the line is a proper LineString.
    keep = np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]
    line = LineString(path[keep])
    for k, obstacle in enumerate(obstacles):
        assert not line.relate_pattern(obstacle, "T********"), f"path crosses obstacle {k}"
    if exact and not union.is_empty:
        assert not line.relate_pattern(union, "T********"), "path crosses an obstacle interior"
    if region is not None:
        assert region.covers(line), "path leaves the region"
        free = region.difference(union)
        if union_is_exact([*obstacles, region], free):
            assert free.covers(line), "path uses a zero-width gap at the region's edge"


@pytest.fixture
def valid_path():
    """The :func:`assert_valid_path` checker as a fixture."""
    return assert_valid_path
