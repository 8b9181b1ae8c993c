"""Every method against the exact reference (``tests/exact_reference.py``) on raw doubles.

The first part checks the reference itself on hand-made cases. The second draws small
scenes built to land on rounding: endpoints at float midpoints and float points of edges,
at vertices, obstacles sharing a float edge, touching at a float point or a vertex,
vertices a few ulps off a line, regions through an endpoint or flush with an obstacle,
around the origin and at offsets of about 1e6 where ulps are coarse. Every method, at the
default and at drawn opening angles, must give the reference's status, its length to 1e-9
and a path from exactly the start to exactly the goal that avoids the forbidden set.

Run time (2-core VM, ``python -m pytest -q tests/test_exact.py``): 55 s on an idle
machine at 58731d1 and 71 s at fb1d40c with the other core busy, for the 1,300 drawn
examples and 31 other tests (about 45 ms per example, three quarters of it in ``plan``,
3 ms in the reference). Against db9cef9 the drawn tests fail within seconds (40 to 65 of
the 1,300 examples fail), and hypothesis then shrinks each failing test for up to five
minutes.
"""

from __future__ import annotations

import math
from fractions import Fraction as Q

import numpy as np
import pytest
import shapely
from exact_reference import FORBIDDEN, FREE, OUTSIDE, ExactScene, reference_plan
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon, box

from esovg_drive import METHODS, plan

SETTINGS = {
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}

# The repro of a float midpoint: ``START`` is the double nearest the midpoint of A's edge
# A[2]-A[3], 4.8e-16 (twice the area) to the right of it, i.e. just outside A (A is
# counter-clockwise). The shortest path runs along the outside of that edge to A[3] and up
# A's edge A[3]-A[0] to the goal: |START A3| + |A3 A0| = 3.9195...
REPRO_A = [
    [2.8528606872133664, 3.9035658150015977],
    [2.932556563551738, 5.546347017504494],
    [0.1575079280983247, 4.6122162071174735],
    [3.864941339150633, 2.4477965598809357],
]
REPRO_B = [
    [2.309447617290363, 1.5292080784026247],
    [-0.8627990909306158, -0.8991400839738446],
    [0.7931981481887527, 0.18621409652546306],
    [1.7226275483389524, 0.2257886725000957],
]
REPRO_START = (
    (REPRO_A[2][0] + REPRO_A[3][0]) / 2,
    (REPRO_A[2][1] + REPRO_A[3][1]) / 2,
)
REPRO_GOAL = tuple(REPRO_A[0])
REPRO_LENGTH = math.dist(REPRO_START, REPRO_A[3]) + math.dist(REPRO_A[3], REPRO_A[0])


# --- the reference on hand-made cases ------------------------------------------------------

S2 = math.sqrt(2.0)


@pytest.mark.parametrize(
    ("start", "goal", "obstacles", "region", "status", "length"),
    [
        # one box across the line: around a corner pair, 2 + 2 sqrt(2)
        ((0, 0), (4, 0), [box(1, -1, 3, 2)], None, "found", 2 + 2 * S2),
        # two boxes sharing the edge x = 2: the gap is closed, the same detour as one box
        ((0, 0.5), (4, 0.5), [box(1, -1, 2, 2), box(2, -1, 3, 2)], None, "found",
         2 + 2 * math.hypot(1, 1.5)),
        # touching at the point (2, 0.5): the straight line runs along both edges through it
        ((0, 0.5), (4, 0.5), [box(1, -1, 2, 0.5), box(2, 0.5, 3, 2)], None, "found", 4.0),
        # corner to corner at (1, 1): the diagonal through the pinch point is free
        ((0, 2), (2, 0), [box(0, 0, 1, 1), box(1, 1, 2, 2)], None, "found", 2 * S2),
        # flush with the region's edge y = 0: over the box, 2 sqrt(13) + 2
        ((1, 0), (9, 0), [box(4, 0, 6, 2)], box(0, 0, 10, 4), "found", 2 * math.sqrt(13) + 2),
        # a gap of 0.5 under the box: along the region's edge
        ((1, 0), (9, 0), [box(4, 0.5, 6, 2)], box(0, 0, 10, 4), "found", 8.0),
        # a box outside the region, flush from outside, closes nothing
        ((1, 0), (9, 0), [box(4, -2, 6, 0)], box(0, 0, 10, 4), "found", 8.0),
        # start on an edge (of the box's left side): up or down, then around
        ((1, 0.5), (4, 0.5), [box(1, -1, 3, 2)], None, "found", 3.5 + math.hypot(1, 1.5)),
        # start at a vertex
        ((1, -1), (4, 0.5), [box(1, -1, 3, 2)], None, "found", 2 + math.hypot(1, 1.5)),
        # start on the shared edge of two boxes: inside their union
        ((2, 0.5), (4, 3), [box(1, -1, 2, 2), box(2, -1, 3, 2)], None, "start_in_obstacle",
         math.inf),
        # start at the pinch point of two boxes: free
        ((1, 1), (3, -1), [box(0, 0, 1, 1), box(1, 1, 2, 2)], None, "found", 2 * S2),
        # the corner four boxes meet at is covered all round; three leave a quadrant
        ((1, 1), (3, 3), [box(0, 0, 1, 1), box(1, 0, 2, 1), box(0, 1, 1, 2), box(1, 1, 2, 2)],
         None, "start_in_obstacle", math.inf),
        ((1, 1), (3, 3), [box(0, 0, 1, 1), box(1, 0, 2, 1), box(0, 1, 1, 2)], None, "found",
         2 * S2),
        # an obstacle's hole: reachable from inside only
        ((5, 5), (5.5, 5.5), [Polygon(box(3, 3, 7, 7).exterior.coords,
                                      [box(4, 4, 6, 6).exterior.coords])], None, "found",
         S2 / 2),
        ((5, 5), (0, 0), [Polygon(box(3, 3, 7, 7).exterior.coords,
                                  [box(4, 4, 6, 6).exterior.coords])], None, "no_path", math.inf),
        # a hole whose vertex (4, 3) touches the outline: out of the hole through that point
        ((4.5, 3.5), (4, 1), [Polygon(box(3, 3, 7, 7).exterior.coords,
                                      [[(4, 3), (6, 4), (4, 5)]])], None, "found", S2 / 2 + 2),
        # region outside is checked before obstacles; a hole of the region is outside
        ((5, 5), (1, 1), [box(4, 4, 6, 6)],
         Polygon(box(0, 0, 10, 10).exterior.coords, [box(4.5, 4.5, 5.5, 5.5).exterior.coords]),
         "start_outside_region", math.inf),
        ((1, 1), (5, 5), [],
         Polygon(box(0, 0, 10, 10).exterior.coords, [box(4.5, 4.5, 5.5, 5.5).exterior.coords]),
         "goal_outside_region", math.inf),
        # on the hole's boundary: in the region
        ((1, 1), (4.5, 4.5), [],
         Polygon(box(0, 0, 10, 10).exterior.coords, [box(4.5, 4.5, 5.5, 5.5).exterior.coords]),
         "found", 3.5 * S2),
        # a region of two boxes touching at a corner: through the pinch point
        ((0.5, 0.5), (1.5, 1.5), [], MultiPolygon([box(0, 0, 1, 1), box(1, 1, 2, 2)]), "found",
         S2),
        # an obstacle outside it, at the pinch, closes nothing; one inside a part closes it
        ((0.5, 0.5), (1.5, 1.5), [box(0, 1, 1, 2), box(1, 0, 2, 1)],
         MultiPolygon([box(0, 0, 1, 1), box(1, 1, 2, 2)]), "found", S2),
        ((0.5, 0.5), (1.5, 1.5), [box(1, 1, 1.25, 1.25)],
         MultiPolygon([box(0, 0, 1, 1), box(1, 1, 2, 2)]), "no_path", math.inf),
        # an obstacle given as a vertex array, clockwise
        ((0, 0), (4, 0), [np.array([[1, -1], [1, 2], [3, 2], [3, -1]])], None, "found",
         2 + 2 * S2),
        # start == goal on a vertex
        ((1, -1), (1, -1), [box(1, -1, 3, 2)], None, "found", 0.0),
    ],
)  # fmt: skip
def test_reference_by_hand(start, goal, obstacles, region, status, length) -> None:
    for s, g, st_ in ((start, goal, status), (goal, start, _swap(status))):
        got_status, got_length = reference_plan(s, g, obstacles, region)
        assert got_status == st_
        assert got_length == pytest.approx(length, rel=1e-12, abs=1e-12)


def _swap(status: str) -> str:
    if status.startswith("start_"):
        return "goal_" + status[len("start_") :]
    if status.startswith("goal_"):
        return "start_" + status[len("goal_") :]
    return status


def test_reference_segment_predicates_by_hand() -> None:
    halves = [(0, 2.5), (3, 2.5), (1.5, 0), (1.6, 0)]
    shared = ExactScene([box(1, -1, 2, 2), box(2, -1, 3, 2)], points=halves)
    assert shared.point_status((2, -1)) == FREE  # the foot of the shared edge
    assert shared.point_status((2, 0)) == FORBIDDEN
    assert not shared.segment_free((2, -1), (2, 2))  # along the shared edge
    assert shared.segment_free((1, -1), (1, 2))  # along an outer edge
    assert shared.segment_free((1, 2), (3, 2))  # along the top of both
    assert shared.segment_meets_obstacles((1, 2), (3, 2))
    assert not shared.segment_meets_obstacles((0, 2.5), (3, 2.5))
    assert shared.segment_meets_obstacles((1.5, 0), (1.6, 0))  # inside, meeting no edge
    pinch = ExactScene([box(0, 0, 1, 1), box(1, 1, 2, 2)])
    assert pinch.segment_free((0, 2), (2, 0))  # through the pinch point
    assert not pinch.segment_free((0, 0), (2, 2))
    assert pinch.segment_free((0, 1), (2, 1))  # along both edges, through the pinch point
    region = ExactScene([box(4, 0, 6, 2)], box(0, 0, 10, 4))
    assert not region.segment_free((1, 0), (9, 0))  # flush: the gap is closed
    assert region.segment_free((1, 0), (4, 0))
    assert region.point_status((5, 0)) == FORBIDDEN
    assert region.point_status((11, 0)) == OUTSIDE
    assert region.segment_in_region((0, 0), (10, 4))
    assert not region.segment_in_region((1, 1), (11, 1))
    with pytest.raises(ValueError, match="not registered"):
        region.point_status((0.5, 0))  # finer than the scene's scale: pass it in points


def test_reference_repro_of_a_float_midpoint() -> None:
    scene = ExactScene([Polygon(REPRO_A), Polygon(REPRO_B)], points=[REPRO_START, REPRO_GOAL])
    # exactly: START lies to the right of A[2] -> A[3], outside the counter-clockwise A
    a2, a3 = REPRO_A[2], REPRO_A[3]
    cross = (Q(a3[0]) - Q(a2[0])) * (Q(REPRO_START[1]) - Q(a2[1])) - (Q(a3[1]) - Q(a2[1])) * (
        Q(REPRO_START[0]) - Q(a2[0])
    )
    assert cross < 0
    assert shapely.is_ccw(Polygon(REPRO_A).exterior)
    assert scene.point_status(REPRO_START) == FREE
    assert scene.segment_free(REPRO_START, REPRO_A[3])
    assert scene.segment_free(REPRO_A[3], REPRO_GOAL)
    assert not scene.segment_free(REPRO_START, REPRO_GOAL)  # through A
    status, length, path = scene.solve(REPRO_START, REPRO_GOAL)
    assert status == "found"
    assert path == [REPRO_START, tuple(REPRO_A[3]), REPRO_GOAL]
    assert length == pytest.approx(3.919507633908543, rel=1e-12)
    assert length == pytest.approx(REPRO_LENGTH, rel=1e-12)


def test_reference_is_exact_at_any_scale() -> None:
    """The same scene scaled by powers of two and moved by multiples of its ulp answers the
    same, and a point an ulp inside a box is forbidden while one on its edge is not."""
    obstacles = [box(1, -1, 2, 2), box(2, -1, 3, 2)]
    base = reference_plan((0, 0.5), (4, 0.5), obstacles)
    for k in (-60, -3, 7, 40):
        f = 2.0**k
        moved = [affinity.scale(o, f, f, origin=(0, 0)) for o in obstacles]
        got = reference_plan((0, 0.5 * f), (4 * f, 0.5 * f), moved)
        assert got[0] == base[0]
        assert got[1] == pytest.approx(base[1] * f, rel=1e-12)
    x = 1e6
    up, down = math.nextafter(x, 2 * x), math.nextafter(x, 0)
    scene = ExactScene([box(x, x, x + 1, x + 1)], points=[(up, x + 0.5), (down, x + 0.5)])
    assert scene.point_status((x, x + 0.5)) == FREE
    assert scene.point_status((up, x + 0.5)) == FORBIDDEN
    assert scene.point_status((down, x + 0.5)) == FREE


# --- strategies aimed at rounding ----------------------------------------------------------

LARGE_ORIGINS = [(1e6, -1e6), (-3.7e6, 2.2e6), (123456.789, 98765.4321), (2.0**20 + 0.1, 1e6 / 3)]
origins = st.one_of(
    st.just((0.0, 0.0)),
    st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
    st.sampled_from(LARGE_ORIGINS),
)
unit = st.floats(-1, 1)


def _nudge(draw, p, tags, name):
    """``p`` moved by 1 to 3 ulps in x and/or y (half the time)."""
    if not draw(st.booleans()):
        return p
    out = list(p)
    for axis in range(2):
        steps = draw(st.integers(-3, 3))
        for _ in range(abs(steps)):
            out[axis] = math.nextafter(out[axis], math.copysign(math.inf, steps))
    if out != list(p):
        tags.append(f"{name}: nudged by ulps")
    return tuple(out)


def _valid(poly) -> bool:
    return isinstance(poly, Polygon) and poly.is_valid and poly.area > 0.0


def _outline(poly: Polygon) -> list[tuple[float, float]]:
    """The exterior's vertices, counter-clockwise, without the closing one."""
    ring = poly.exterior
    pts = [tuple(p) for p in np.asarray(ring.coords)[:-1].tolist()]
    return pts if shapely.is_ccw(ring) else pts[::-1]


def _frame(a, b):
    """Unit vector along a -> b and the unit normal to its right (outside of a ccw ring)."""
    ex, ey = b[0] - a[0], b[1] - a[1]
    n = math.hypot(ex, ey) or 1.0
    return (ex / n, ey / n), (ey / n, -ex / n)


def _on_edge(draw, a, b, tags, name):
    """A double on (or by rounding next to) the segment a-b."""
    how = draw(st.sampled_from(["mid", "t", "t-end"]))
    if how == "mid":
        tags.append(f"{name}: float edge midpoint")
        return ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    t = draw(st.floats(0, 1)) if how == "t" else draw(st.sampled_from([1e-17, 1e-9, 1 - 1e-16]))
    tags.append(f"{name}: a + t (b - a)")
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))


@st.composite
def convex(draw, centre, size=None):
    r = size if size is not None else draw(st.floats(0.3, 2.0))
    pts = draw(st.lists(st.tuples(unit, unit), min_size=3, max_size=6))
    hull = shapely.convex_hull(
        shapely.multipoints([(centre[0] + r * x, centre[1] + r * y) for x, y in pts])
    )
    if _valid(hull) and hull.area > 0.05 * r * r:
        return hull
    cx, cy = centre
    return Polygon([(cx - r, cy - r), (cx + r, cy - r), (cx, cy + r)])


@st.composite
def star(draw, centre):
    r = draw(st.floats(0.5, 2.0))
    angles = sorted(draw(st.lists(st.floats(0, 2 * math.pi), min_size=3, max_size=6, unique=True)))
    radii = [r * draw(st.floats(0.3, 1.0)) for _ in angles]
    pts = [
        (centre[0] + q * math.cos(t), centre[1] + q * math.sin(t))
        for q, t in zip(radii, angles, strict=True)
    ]
    poly = Polygon(pts)
    return poly if _valid(poly) else draw(convex(centre, r))


def _collinear_chain(draw, poly, tags):
    """``poly`` with a vertex inserted on (or a few ulps off) one of its edges."""
    pts = _outline(poly)
    i = draw(st.integers(0, len(pts) - 1))
    a, b = pts[i], pts[(i + 1) % len(pts)]
    t = draw(st.floats(0.05, 0.95))
    m = _nudge(draw, (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])), tags, "vertex")
    out = Polygon([*pts[: i + 1], m, *pts[i + 1 :]])
    if _valid(out):
        tags.append("obstacle: vertex nearly on its neighbours' line")
        return out
    return poly


@st.composite
def scenes(draw, large: bool | None = None):
    """(start, goal, obstacles, region, tags)."""
    tags: list[str] = []
    if large is None:
        origin = draw(origins)
    elif large:
        origin = draw(st.sampled_from(LARGE_ORIGINS))
    else:
        origin = draw(st.tuples(st.floats(-5, 5), st.floats(-5, 5)))
    if abs(origin[0]) + abs(origin[1]) > 1e4:
        tags.append("scene at a large offset")
    ox, oy = origin

    def near(spread=3.0):
        return (ox + spread * draw(unit), oy + spread * draw(unit))

    obstacles: list[Polygon] = []
    for _ in range(draw(st.integers(2, 4))):
        kinds = ["convex", "star"]
        if obstacles:
            kinds += ["share", "touch-edge", "touch-vertex", "on-line", "overlap"]
        kind = draw(st.sampled_from(kinds))
        if kind == "convex":
            poly = draw(convex(near()))
        elif kind == "star":
            poly = draw(star(near()))
        else:
            other = _outline(draw(st.sampled_from(obstacles)))
            i = draw(st.integers(0, len(other) - 1))
            a, b = other[i], other[(i + 1) % len(other)]
            (ux, uy), (nx, ny) = _frame(a, b)  # along a -> b, and outwards
            s = draw(st.floats(0.3, 1.5))
            j1, j2 = draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5))
            if kind == "share":  # b, a copied, reversed; its other vertices outside
                poly = Polygon(
                    [b, a, (a[0] + s * nx + j1 * ux, a[1] + s * ny + j1 * uy),
                     (b[0] + s * nx + j2 * ux, b[1] + s * ny + j2 * uy)]
                )  # fmt: skip
                if not _valid(poly):
                    poly = Polygon([b, a, ((a[0] + b[0]) / 2 + s * nx, (a[1] + b[1]) / 2 + s * ny)])
            elif kind in ("touch-edge", "on-line"):
                if kind == "touch-edge":
                    x = _on_edge(draw, a, b, tags, "touch vertex")
                else:  # a float point of the edge's line, beyond its ends
                    t = draw(st.one_of(st.floats(-2, -0.05), st.floats(1.05, 3)))
                    x = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
                x = _nudge(draw, x, tags, "touch vertex")
                w1, w2 = 0.2 + abs(j1), 0.2 + abs(j2)
                poly = Polygon(
                    [x, (x[0] + s * nx + w1 * ux, x[1] + s * ny + w1 * uy),
                     (x[0] + s * nx - w2 * ux, x[1] + s * ny - w2 * uy)]
                )  # fmt: skip
            elif kind == "touch-vertex":  # at a vertex, pointing away from the other one
                c = shapely.centroid(Polygon(other))
                dx, dy = a[0] - c.x, a[1] - c.y
                n = math.hypot(dx, dy) or 1.0
                dx, dy = s * dx / n, s * dy / n
                half = draw(st.floats(0.2, 1.2))
                cs, sn = math.cos(half), math.sin(half)
                poly = Polygon(
                    [a, (a[0] + cs * dx - sn * dy, a[1] + sn * dx + cs * dy),
                     (a[0] + cs * dx + sn * dy, a[1] - sn * dx + cs * dy)]
                )  # fmt: skip
            else:  # overlap: around a vertex of the other one
                poly = draw(convex(a))
            if not _valid(poly):
                poly = draw(convex(near()))
            else:
                tags.append(f"obstacle: {kind}")
        if draw(st.integers(0, 3)) == 0:
            poly = _collinear_chain(draw, poly, tags)
        obstacles.append(poly)

    region_kind = draw(st.sampled_from(["none", "none", "box", "holed", "flush", "pinch"]))
    region = None
    if region_kind == "box":
        region = box(ox - draw(st.floats(2, 5)), oy - draw(st.floats(2, 5)),
                     ox + draw(st.floats(2, 5)), oy + draw(st.floats(2, 5)))  # fmt: skip
    elif region_kind == "holed":
        shell = box(ox - 5, oy - 5, ox + 5, oy + 5)
        hole = draw(convex(near(2.5), draw(st.floats(0.3, 1.5))))
        region = Polygon(shell.exterior.coords, [hole.exterior.coords])
    elif region_kind == "flush":  # a trapezoid sharing an edge of obstacle 0, on its inside
        pts = _outline(obstacles[0])
        i = draw(st.integers(0, len(pts) - 1))
        a, b = pts[i], pts[(i + 1) % len(pts)]
        (ux, uy), (nx, ny) = _frame(a, b)
        h, w1, w2 = draw(st.floats(3, 7)), draw(st.floats(0, 2)), draw(st.floats(0, 2))
        region = Polygon(
            [a, b, (b[0] - h * nx + w2 * h * ux, b[1] - h * ny + w2 * h * uy),
             (a[0] - h * nx - w1 * h * ux, a[1] - h * ny - w1 * h * uy)]
        )  # fmt: skip
    elif region_kind == "pinch":  # two boxes meeting at one corner
        mx, my = near(1.0)
        region = MultiPolygon(
            [box(mx - draw(st.floats(1, 5)), my - draw(st.floats(1, 5)), mx, my),
             box(mx, my, mx + draw(st.floats(1, 5)), my + draw(st.floats(1, 5)))]
        )  # fmt: skip
    if region is not None and not (region.is_valid and region.area > 0):
        region, region_kind = None, "none"
    tags.append(f"region: {region_kind}")

    obstacle_edges = [
        (p[i], p[(i + 1) % len(p)]) for o in obstacles for p in [_outline(o)] for i in range(len(p))
    ]
    region_rings = [] if region is None else [
        np.asarray(r.coords)[:-1].tolist()
        for part in getattr(region, "geoms", [region])
        for r in [part.exterior, *part.interiors]
    ]  # fmt: skip
    region_edges = [
        (tuple(r[i]), tuple(r[(i + 1) % len(r)])) for r in region_rings for i in range(len(r))
    ]

    def endpoint(name, edges):
        kinds = ["obstacle edge", "obstacle edge", "obstacle vertex", "free"]
        if region is not None:
            kinds += ["region edge", "region vertex"]
        kind = draw(st.sampled_from(kinds))
        if kind == "obstacle edge":
            p = _on_edge(draw, *draw(st.sampled_from(edges)), tags, name)
        elif kind == "region edge":
            p = _on_edge(draw, *draw(st.sampled_from(region_edges)), tags, name)
        elif kind == "obstacle vertex":
            p = draw(st.sampled_from(edges))[0]
        elif kind == "region vertex":
            p = draw(st.sampled_from(region_edges))[0]
        else:
            p = near(4.0)
        tags.append(f"{name}: {kind}")
        return _nudge(draw, p, tags, name)

    edges = obstacle_edges
    if draw(st.booleans()):  # both on one obstacle's outline: the path wraps round it
        pts = _outline(draw(st.sampled_from(obstacles)))
        edges = [(pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
        tags.append("start and goal on one obstacle")
    start, goal = endpoint("start", edges), endpoint("goal", edges)
    if region is None and draw(st.integers(0, 4)) == 0:  # a box through the start or goal
        px, py = start if draw(st.booleans()) else goal
        lo_x, lo_y = px - draw(st.floats(0, 6)), py - draw(st.floats(0, 6))
        hi_x, hi_y = px + draw(st.floats(0, 6)), py + draw(st.floats(0, 6))
        side = draw(st.integers(0, 3))
        lo_x, lo_y, hi_x, hi_y = [(px, lo_y, hi_x, hi_y), (lo_x, py, hi_x, hi_y),
                                  (lo_x, lo_y, px, hi_y), (lo_x, lo_y, hi_x, py)][side]  # fmt: skip
        if lo_x < hi_x and lo_y < hi_y:
            region = box(lo_x, lo_y, hi_x, hi_y)
            tags.append("region: box through an endpoint")
    return start, goal, obstacles, region, tags


@st.composite
def contacts(draw, large: bool = False):
    """(start, goal, obstacles, region, tags): an obstacle A and a second body (obstacle B,
    or the region) meeting it at a rounding-sized contact, with start and goal on either
    side of the contact so that the shortest path goes through it when it is open.

    - ``pinch``: a vertex x of B on A's edge (a float point of it, maybe a few ulps off):
      exactly on it or outside, the path passes through x; an ulp inside, it cannot.
    - ``corner``: B's vertex at A's vertex, maybe nudged.
    - ``shared``: B carries A's edge b, a reversed (its copies maybe nudged off it), and the
      endpoints sit on the edge's line beyond a and b: the zero-width gap is closed, a
      sliver of an ulp may be open.
    - ``flush``: the region carries A's edge (on A's side), endpoints as for ``shared``.
    """
    tags: list[str] = []
    ox, oy = draw(st.sampled_from(LARGE_ORIGINS)) if large else (0.0, 0.0)
    if large:
        tags.append("scene at a large offset")
    centre = (ox + draw(st.floats(-1, 1)), oy + draw(st.floats(-1, 1)))
    a_poly = draw(st.one_of(convex(centre, draw(st.floats(0.5, 2.0))), star(centre)))
    pts = _outline(a_poly)
    i = draw(st.integers(0, len(pts) - 1))
    a, b = pts[i], pts[(i + 1) % len(pts)]
    (ux, uy), (nx, ny) = _frame(a, b)  # along a -> b, and out of A
    length = math.dist(a, b)
    kind = draw(st.sampled_from(["pinch", "pinch", "corner", "shared", "flush"]))
    tags.append(f"contact: {kind}")
    s = draw(st.floats(0.2, 1.5))
    w1, w2 = draw(st.floats(0.05, 1.0)), draw(st.floats(0.05, 1.0))
    region = None
    obstacles = [a_poly]

    def side(p, along, out):
        return (p[0] + along * ux + out * nx, p[1] + along * uy + out * ny)

    if kind in ("pinch", "corner"):
        x = (
            _on_edge(draw, a, b, tags, "contact")
            if kind == "pinch"
            else draw(st.sampled_from([a, b]))
        )
        x = _nudge(draw, x, tags, "contact")
        obstacles.append(Polygon([x, side(x, w1, s), side(x, -w2, s)]))
        lift = draw(st.sampled_from([0.0, 0.01, 0.1])) * s  # how far out of A's edge line
        start = side(x, -draw(st.floats(0.3, 3)), lift * draw(st.floats(0, 1)))
        goal = side(x, draw(st.floats(0.3, 3)), lift * draw(st.floats(0, 1)))
    else:  # the endpoints on a-b's line beyond a and beyond b (rounded to doubles)
        t0, t1 = draw(st.floats(-2, -0.05)), draw(st.floats(1.05, 3))
        before = (a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1]))
        after = (a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1]))
        copy_a, copy_b = _nudge(draw, a, tags, "copy of a"), _nudge(draw, b, tags, "copy of b")
        if kind == "shared":  # B outside A, carrying b -> a
            far_a, far_b = side(copy_a, -w1 * length, s), side(copy_b, w2 * length, s)
            obstacles.append(Polygon([copy_b, copy_a, far_a, far_b]))
            start, goal = before, after
        else:  # the region's edge runs from before to after through (copies of) a and b
            h = draw(st.floats(2, 6))
            region = Polygon(
                [before, copy_a, copy_b, after, side(after, 0, -h), side(before, 0, -h)]
            )
            start = draw(
                st.sampled_from([before, ((before[0] + a[0]) / 2, (before[1] + a[1]) / 2)])
            )
            goal = draw(st.sampled_from([after, ((b[0] + after[0]) / 2, (b[1] + after[1]) / 2)]))
    start, goal = _nudge(draw, start, tags, "start"), _nudge(draw, goal, tags, "goal")
    if draw(st.booleans()):
        start, goal = goal, start
    if draw(st.integers(0, 2)) == 0:  # a bystander
        obstacles.append(
            draw(convex((centre[0] + draw(st.floats(-4, 4)), centre[1] + draw(st.floats(-4, 4)))))
        )
    if not all(_valid(o) for o in obstacles) or (region is not None and not _valid(region)):
        return draw(scenes(large=large))
    return start, goal, obstacles, region, tags


#: (method, rho, rho_step) runs on top of every method at the default angles
rhos = st.tuples(st.sampled_from(["esovg", "esovg-add"]), st.floats(1, 80), st.floats(0.5, 30))


def check_against_reference(start, goal, obstacles, region, drawn_rhos) -> str:
    """Every method at the default and at the drawn angles: the reference's status and
    length, and an exact path from ``start`` to ``goal`` that avoids the forbidden set.
    Returns the reference's status."""
    ref_status, ref_length = reference_plan(start, goal, obstacles, region)
    runs = [(m, {}) for m in METHODS]
    runs += [(m, {"rho": r, "rho_step": step}) for m, r, step in drawn_rhos]
    for method, kwargs in runs:
        result = plan(start, goal, obstacles, method=method, region=region, **kwargs)
        where = f"{method} {kwargs}"
        assert result.status.value == ref_status, where
        if ref_status != "found":
            assert result.length == math.inf, where
            assert result.path.shape == (0, 2), where
            continue
        assert math.isclose(result.length, ref_length, rel_tol=1e-9, abs_tol=1e-12), where
        path = np.asarray(result.path)
        assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 2, where
        assert tuple(path[0].tolist()) == tuple(map(float, start)), where
        assert tuple(path[-1].tolist()) == tuple(map(float, goal)), where
        seg_sum = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
        assert math.isclose(result.length, seg_sum, rel_tol=1e-9, abs_tol=1e-12), where
        points = path.tolist()
        assert ExactScene(obstacles, region, points).path_free(points), f"{where}: path in F"
    return ref_status


def test_float_midpoint_repro() -> None:
    """The double nearest an edge's midpoint, an ulp outside it: every method must find
    the path along that edge, 3.9195... (today: 6.719 for ESOVG, 5.602 for VG)."""
    obstacles = [Polygon(REPRO_A), Polygon(REPRO_B)]
    drawn = [("esovg", 20.0, 5.0), ("esovg-add", 20.0, 5.0), ("esovg", 45.0, 1e-3)]
    check_against_reference(REPRO_START, REPRO_GOAL, obstacles, None, drawn)


# Two failures of db9cef9 found by the strategies below, shrunk and checked by hand.
# PINCH: B touches A's edge (2, -2)-(0, 2) at its midpoint (1, 0) exactly; the start is
# the double nearest (1, 0) + 3 (1, -2) / sqrt 5, 8.9e-16 (cross product) outside A's edge
# line, the goal the double nearest (1, 0) + (-1, 2) / sqrt 5, also outside: the path runs
# along A's edge through the pinch point, 3 + 1 = 4 (db9cef9: 5.549 round B).
# LARGE: B touches A's edge (1e6 + 1, -1e6)-(1e6, -1e6 + 0.5) at its midpoint; the start
# lies on that edge's line beyond it, the goal 5.8e-11 (cross product) off it, outside A:
# the straight segment passes 2.5e-11 into B at the pinch point, the path bends there
# (db9cef9's ESOVG returned the straight segment).
PINCH = (
    (2.341640786499874, -2.6832815729997477),
    (0.5527864045000421, 0.8944271909999159),
    [Polygon([(-2, -2), (2, -2), (0, 2)]), Polygon([(1, 0), (1.5, 1.5), (2.5, -0.5)])],
)
LARGE = (
    (1000001.394427191, -1000000.1972135955),
    (999999.4937694102, -999999.246884705),
    [
        Polygon([(1e6, -1e6), (1e6, -999999.5), (1000001, -1e6)]),
        Polygon([(1000000.5, -999999.75), (1e6, -999998.5), (1000002, -999999.5)]),
    ],
)


@pytest.mark.parametrize(("case", "length"), [(PINCH, 4.0), (LARGE, 2.1249999999621787)])
def test_shrunk_failures_of_db9cef9(case, length) -> None:
    start, goal, obstacles = case
    assert reference_plan(start, goal, obstacles) == ("found", pytest.approx(length, rel=1e-12))
    scene = ExactScene(obstacles, points=[start, goal])
    assert not scene.segment_free(start, goal)
    for s, g in ((start, goal), (goal, start)):
        check_against_reference(s, g, obstacles, None, [("esovg", 45.0, 1.0)])


@settings(max_examples=150, **SETTINGS)
@given(scene=st.one_of(contacts(), scenes()), swap=st.booleans())
def test_reference_is_invariant_under_exact_mirrors(scene, swap) -> None:
    """A self-check of the reference: mirroring x (or swapping x and y) maps every double
    exactly and reverses orientations; the answer must not change."""
    start, goal, obstacles, region, _ = scene

    def move(c):
        c = np.asarray(c, dtype=float)
        return c[..., ::-1] if swap else c * np.array([-1.0, 1.0])

    def moved(g):
        return None if g is None else shapely.transform(g, move)

    base = reference_plan(start, goal, obstacles, region)
    other = reference_plan(
        tuple(move(start)), tuple(move(goal)), [moved(o) for o in obstacles], moved(region)
    )
    assert other[0] == base[0]
    assert other[1] == pytest.approx(base[1], rel=1e-12)


def _run(scene, drawn) -> None:
    start, goal, obstacles, region, tags = scene
    for tag in sorted(set(tags)):
        event(tag)
    event(f"reference: {check_against_reference(start, goal, obstacles, region, drawn)}")


one_rho = st.lists(rhos, min_size=1, max_size=1)


@settings(max_examples=500, **SETTINGS)
@given(scene=contacts(), drawn=one_rho)
def test_contacts_match_reference(scene, drawn) -> None:
    """A second obstacle or the region meets an obstacle at a float point, a vertex or
    along a copied edge, and the path goes through the contact when it is open."""
    _run(scene, drawn)


@settings(max_examples=150, **SETTINGS)
@given(scene=contacts(large=True), drawn=one_rho)
def test_contacts_at_large_offsets_match_reference(scene, drawn) -> None:
    _run(scene, drawn)


@settings(max_examples=500, **SETTINGS)
@given(scene=scenes(large=False), drawn=one_rho)
def test_small_scenes_match_reference(scene, drawn) -> None:
    """2 to 4 obstacles sharing edges, touching, overlapping, with vertices nearly on
    their neighbours' lines; regions; endpoints on edges and at vertices."""
    _run(scene, drawn)


@settings(max_examples=150, **SETTINGS)
@given(scene=scenes(large=True), drawn=one_rho)
def test_large_offset_scenes_match_reference(scene, drawn) -> None:
    _run(scene, drawn)
