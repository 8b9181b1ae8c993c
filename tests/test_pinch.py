"""Points where a polygon touches itself: a hole touching its outline, judged as one polygon.

At such a pinch the polygon's cones are not disjoint wedges (a hole's ring says "outside the
hole", the outline's "inside the outline"): the planner must read them together. Expected
lengths are worked out by hand; the exact reference must agree.
"""

from __future__ import annotations

import math

import pytest
from exact_reference import reference_plan
from shapely.geometry import Polygon

from esovg_drive import METHODS, plan

# A 4 x 4 square whose triangular hole touches the bottom edge at (2, 0) (inside that edge).
HOLED = Polygon([(0, 0), (4, 0), (4, 4), (0, 4)], [[(2, 0), (3, 2), (1, 2)]])

OBSTACLE_CASES = [
    # From below, through the pinch point straight into the hole: 2.
    ((2.0, -1.0), (2.0, 1.0), 2.0),
    # Into the hole at an angle: the straight segment would cross the bottom edge at x = 2.2,
    # into the polygon, so the path bends at the pinch: 1 + |(0.5, 1.5)|.
    ((2.0, -1.0), (2.5, 1.5), 1.0 + math.hypot(0.5, 1.5)),
    # From the lower left, to the pinch then up: sqrt(10) + 1.
    ((-1.0, -1.0), (2.0, 1.0), math.sqrt(10.0) + 1.0),
    # Starting at the pinch point itself.
    ((2.0, 0.0), (2.0, 1.0), 1.0),
    # Along the bottom edge to the pinch, then up: 3 + 1.
    ((5.0, 0.0), (2.0, 1.0), 4.0),
]

# The same shape as a region: its hole touches the outline, so the region's two lobes
# beside the hole meet only through the pinch.
REGION_CASES = [
    ((1.0, 1.0), (3.0, 1.0), 2.0 * math.sqrt(2.0)),
    ((1.0, 3.0), (3.0, 3.0), 2.0),
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("start", "goal", "length"), OBSTACLE_CASES)
def test_path_through_a_hole_touching_its_outline(method, start, goal, length) -> None:
    assert HOLED.is_valid
    for s, g in ((start, goal), (goal, start)):
        result = plan(s, g, [HOLED], method=method)
        assert result.found
        assert math.isclose(result.length, length, rel_tol=1e-12)
        assert reference_plan(s, g, [HOLED]) == ("found", pytest.approx(length, rel=1e-12))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("start", "goal", "length"), REGION_CASES)
def test_region_whose_hole_touches_its_outline(method, start, goal, length) -> None:
    for s, g in ((start, goal), (goal, start)):
        result = plan(s, g, [], method=method, region=HOLED)
        assert result.found
        assert math.isclose(result.length, length, rel_tol=1e-12)
        assert reference_plan(s, g, [], HOLED) == ("found", pytest.approx(length, rel=1e-12))
