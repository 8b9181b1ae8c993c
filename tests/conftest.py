"""Shared test setup: the tests folder on the path, boxes, strategies and path checks."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import Polygon, box

from esovg_drive.cspace import Boxes

sys.path.insert(0, str(Path(__file__).parent))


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
    """A convex polygon with raw float vertices within 3 of a centre in [0, grid]^2 (a
    1.5 x 1 box when the hull is degenerate)."""
    cx = draw(st.floats(0, grid, allow_nan=False))
    cy = draw(st.floats(0, grid, allow_nan=False))
    offset = st.floats(-3, 3, allow_nan=False)
    pts = draw(st.lists(st.tuples(offset, offset), min_size=3, max_size=7))
    hull = shapely.convex_hull(shapely.multipoints([(cx + x, cy + y) for x, y in pts]))
    if not isinstance(hull, Polygon) or hull.area < 0.5:
        return box(cx, cy, cx + 1.5, cy + 1.0)
    return hull


def assert_valid_path(result, start, goal, obstacles, region=None) -> None:
    """Check a found result's path independently of the planner, in exact arithmetic.

    The path must start exactly at ``start`` and end exactly at ``goal``, its length must be
    the sum of its segment lengths, and every vertex and segment must avoid the forbidden
    set (the interior of the union of the obstacles and of the closed complement of the
    region: zero-width gaps between obstacles and at the region's edge are not passable),
    decided by ``tests/exact_reference.py`` on the exact doubles, with no GEOS predicate.
    """
    from exact_reference import ExactScene  # tests/ is on sys.path (see the top)

    assert result.found
    path = np.asarray(result.path)
    assert path.ndim == 2
    assert path.shape[1] == 2
    assert len(path) >= 2
    assert np.array_equal(path[0], np.asarray(start, dtype=float))
    assert np.array_equal(path[-1], np.asarray(goal, dtype=float))
    seg_sum = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    assert math.isclose(result.length, seg_sum, rel_tol=1e-9, abs_tol=1e-12)
    points = path.tolist()
    scene = ExactScene(list(obstacles), region, points)
    assert scene.path_free(points), "the path meets the forbidden set or leaves the region"


@pytest.fixture
def valid_path():
    """The :func:`assert_valid_path` checker as a fixture."""
    return assert_valid_path


def check_env_warnings(env) -> list[str]:
    """gymnasium's ``check_env`` on ``env`` (unwrapped): the warnings it gives, less those
    expected of highway-env (its Kinematics observation is ``Box(-inf, inf)``) and the
    ResourceWarnings of sockets that earlier tests left to the garbage collector."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [
        str(w.message)
        for w in caught
        if "infinity" not in str(w.message) and not issubclass(w.category, ResourceWarning)
    ]
