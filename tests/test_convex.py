"""Half-plane queries on convex polygons (``esovg_drive.convex``) against GEOS.

Every answer is compared with shapely's: ``contains_xy`` for the strict interior,
``intersects`` and ``line_locate_point`` for the first contact of a polyline, and the DE-9IM
pattern ``T********`` (the interiors meet) for an interior crossing. Small integer
coordinates keep the half-plane arithmetic exact, so there the booleans must agree on every
input, touching ones included; float polygons exercise the general case away from
near-touching configurations, where the rounding of either side decides.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
import shapely
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon

from esovg_drive.convex import (
    HalfPlanes,
    contains,
    crosses_interior,
    first_contact,
    half_planes,
    point_along,
)

SETTINGS = {"deadline": None}
#: Float inputs closer than this to a touch are left to the hand cases.
CLEARANCE = 1e-7


# --- strategies -------------------------------------------------------------------------------


def _hull_ring(points: list[tuple[float, float]]) -> np.ndarray | None:
    """Vertices (not closed) of the convex hull of ``points``; ``None`` if it has no area."""
    hull = shapely.convex_hull(shapely.multipoints(points))
    if not isinstance(hull, Polygon) or hull.area <= 0:
        return None
    return np.asarray(hull.exterior.coords)[:-1]


@st.composite
def convex_ring(draw, integer: bool) -> np.ndarray:
    """A convex vertex ring (``(M, 2)``, not closed) in either orientation, starting at any
    vertex, with some vertices repeated (zero-length edges)."""
    if integer:
        c = st.integers(-6, 6)
        pts = draw(st.lists(st.tuples(c, c), min_size=3, max_size=8))
        ring = _hull_ring([(float(x), float(y)) for x, y in pts])
        if ring is None:
            ring = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    else:
        cx = draw(st.floats(-10, 10, allow_nan=False))
        cy = draw(st.floats(-10, 10, allow_nan=False))
        radius = draw(st.floats(0.5, 5, allow_nan=False))
        # no angle within 1e-9 of 0 (GEOS's distances underflow on such slivers)
        angle = st.floats(0, 2 * math.pi, allow_nan=False).map(lambda a: 0.0 if a < 1e-9 else a)
        angles = draw(st.lists(angle, min_size=3, max_size=8))
        pts = [(cx + radius * math.cos(a), cy + radius * math.sin(a)) for a in angles]
        ring = _hull_ring(pts)
        if ring is None or Polygon(ring).area < 0.05:
            ring = np.array([cx, cy]) + radius * np.array([[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0]])
    if draw(st.booleans()):
        ring = ring[::-1]
    ring = np.roll(ring, draw(st.integers(0, len(ring) - 1)), axis=0)
    repeats = draw(st.lists(st.integers(1, 3), min_size=len(ring), max_size=len(ring)))
    return np.repeat(ring, repeats, axis=0)


@st.composite
def convex_batch(draw, integer: bool) -> tuple[np.ndarray, list[Polygon]]:
    """``(N, V, 2)`` rings padded to one ``V`` by repeating their last vertex, and the
    shapely polygons they describe."""
    rings = draw(st.lists(convex_ring(integer), min_size=1, max_size=4))
    v = max(len(r) for r in rings) + draw(st.integers(0, 2))
    padded = np.stack([np.vstack([r, np.repeat(r[-1:], v - len(r), axis=0)]) for r in rings])
    polygons = [Polygon(r) for r in rings]
    for poly in polygons:
        assert poly.is_valid  # the strategy's own check
    return padded, polygons


int_point = st.tuples(st.integers(-8, 8), st.integers(-8, 8)).map(
    lambda p: (float(p[0]), float(p[1]))
)
# no coordinate within 1e-9 of 0 but 0 itself (GEOS's distances underflow on tiny ones)
float_coord = st.floats(-16, 16, allow_nan=False).map(lambda x: 0.0 if abs(x) < 1e-9 else x)
float_point = st.tuples(float_coord, float_coord)


def _well_spaced(polyline: np.ndarray) -> bool:
    """Whether consecutive vertices are equal or far enough apart for GEOS's measures."""
    step = np.hypot(*np.diff(polyline, axis=0).T)
    return bool(np.all((step == 0) | (step > CLEARANCE)))


def _special_points(polygons: list[Polygon]) -> list[tuple[float, float]]:
    """Vertices and the midpoints of all vertex pairs (edges and diagonals): points on and
    inside the boundaries, exact in binary for integer vertices."""
    out: list[tuple[float, float]] = []
    for poly in polygons:
        ring = np.asarray(poly.exterior.coords)[:-1]
        mid = 0.5 * (ring[:, None, :] + ring[None, :, :])
        out.extend(map(tuple, np.unique(mid.reshape(-1, 2), axis=0).tolist()))
    return out


# --- references -------------------------------------------------------------------------------


def reference_first_contact(polyline: np.ndarray, polygon: Polygon) -> float:
    """Distance along ``polyline`` to its first point in the closed ``polygon`` (GEOS): on
    the first leg that meets it, the nearest point of their intersection to the leg's start
    (leg by leg, as a polyline may run back over itself). A zero-length leg is its point;
    a one-point polyline has no legs and touches nothing."""
    travelled = 0.0
    for a, b in itertools.pairwise(polyline):
        if np.array_equal(a, b):
            if polygon.intersects(Point(a)):
                return travelled
            continue
        leg = LineString([a, b])
        if leg.intersects(polygon):
            coords = shapely.get_coordinates(leg.intersection(polygon))
            return travelled + min(leg.line_locate_point(Point(c)) for c in coords)
        travelled += leg.length
    return math.inf


def reference_crosses(a, b, polygon: Polygon) -> bool:
    return bool(shapely.relate_pattern(LineString([a, b]), polygon, "T********"))


def _near_touch(polyline: np.ndarray, polygon: Polygon) -> bool:
    """Whether a polygon vertex lies near the polyline or a polyline vertex near the
    polygon's boundary: where a float answer may go either way."""
    keep = np.r_[True, np.any(np.diff(polyline, axis=0) != 0, axis=1)]
    points = polyline[keep]
    line = LineString(points) if len(points) > 1 else Point(points[0])
    corners = shapely.points(np.asarray(polygon.exterior.coords)[:-1])
    if np.min(shapely.distance(line, corners)) < CLEARANCE:
        return True
    return bool(np.min(shapely.distance(polygon.exterior, shapely.points(points))) < CLEARANCE)


# --- contains ---------------------------------------------------------------------------------


@settings(max_examples=150, **SETTINGS)
@given(batch=convex_batch(integer=True), extra=st.lists(int_point, max_size=12))
def test_contains_matches_shapely_on_integer_polygons(batch, extra) -> None:
    """Exact arithmetic: boundary points (vertices, edge midpoints) are outside, exactly."""
    vertices, polygons = batch
    points = np.array(_special_points(polygons) + extra)
    got = contains(half_planes(vertices), points)
    assert got.shape == (len(polygons), len(points))
    assert got.dtype == bool
    for i, poly in enumerate(polygons):
        expected = shapely.contains_xy(poly, points[:, 0], points[:, 1])
        np.testing.assert_array_equal(got[i], expected, err_msg=f"polygon {i}: {poly.wkt}")


@settings(max_examples=150, **SETTINGS)
@given(batch=convex_batch(integer=False), points=st.lists(float_point, min_size=1, max_size=12))
def test_contains_matches_shapely_on_float_polygons(batch, points) -> None:
    vertices, polygons = batch
    centres = [(p.centroid.x, p.centroid.y) for p in polygons]
    xy = np.array(points + centres)
    got = contains(half_planes(vertices), xy)
    for i, poly in enumerate(polygons):
        expected = shapely.contains_xy(poly, xy[:, 0], xy[:, 1])
        clear = shapely.distance(poly.exterior, shapely.points(xy)) > CLEARANCE
        np.testing.assert_array_equal(got[i][clear], expected[clear])
        assert got[i][len(points) + i]  # its own centroid is inside


def test_contains_by_hand() -> None:
    square = half_planes(np.array([[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]]))
    points = np.array([[1.0, 1.0], [0.0, 1.0], [2.0, 2.0], [3.0, 1.0], [1.0, 1e-300]])
    assert contains(square, points)[0].tolist() == [True, False, False, False, True]


def test_contains_accepts_a_single_point_and_both_orientations() -> None:
    ccw = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    planes = half_planes(np.stack([ccw, ccw[::-1]]))
    assert contains(planes, np.array([1.0, 1.0])).tolist() == [[True], [True]]
    assert contains(planes, np.array([5.0, 1.0])).tolist() == [[False], [False]]


# --- first_contact ----------------------------------------------------------------------------


@settings(max_examples=150, **SETTINGS)
@given(batch=convex_batch(integer=True), polyline=st.lists(int_point, min_size=2, max_size=5))
@example(  # along an edge, then away
    batch=(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]]),
           [Polygon([(0, 0), (4, 0), (4, 4), (0, 4)])]),
    polyline=[(-2.0, 0.0), (6.0, 0.0), (6.0, 6.0)],
)  # fmt: skip
@example(  # through a vertex only
    batch=(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]]),
           [Polygon([(0, 0), (4, 0), (4, 4), (0, 4)])]),
    polyline=[(-1.0, 7.0), (5.0, 5.0), (7.0, 1.0), (6.0, -3.0)],
)  # fmt: skip
def test_first_contact_matches_shapely_on_integer_polygons(batch, polyline) -> None:
    vertices, polygons = batch
    line = np.array(polyline)
    got = first_contact(half_planes(vertices), line)
    assert got.shape == (len(polygons),)
    for i, poly in enumerate(polygons):
        expected = reference_first_contact(line, poly)
        assert math.isinf(got[i]) == math.isinf(expected), (i, poly.wkt, got[i], expected)
        if not math.isinf(expected):
            assert abs(got[i] - expected) < 1e-9, (i, poly.wkt, got[i], expected)


@settings(max_examples=200, **SETTINGS)
@given(batch=convex_batch(integer=False), polyline=st.lists(float_point, min_size=2, max_size=5))
def test_first_contact_matches_shapely_on_float_polygons(batch, polyline) -> None:
    vertices, polygons = batch
    line = np.array(polyline)
    assume(_well_spaced(line))
    got = first_contact(half_planes(vertices), line)
    for i, poly in enumerate(polygons):
        if _near_touch(line, poly):
            continue
        expected = reference_first_contact(line, poly)
        assert math.isinf(got[i]) == math.isinf(expected), (i, poly.wkt, got[i], expected)
        if not math.isinf(expected):
            assert abs(got[i] - expected) < 1e-9, (i, poly.wkt, got[i], expected)


def test_first_contact_by_hand() -> None:
    square = np.array([[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]])
    far = square + np.array([0.0, 10.0])
    planes = half_planes(np.stack([square, far]))
    got = first_contact(planes, np.array([[0.0, 0.0], [10.0, 0.0]]))
    assert got[0] == pytest.approx(2.0, abs=1e-12)
    assert math.isinf(got[1])
    # second leg: enters `far` from below at y = 9 after 10 + 9 m
    got = first_contact(planes, np.array([[0.0, 0.0], [2.5, 0.0], [2.5, 20.0]]))
    assert got[0] == pytest.approx(2.0, abs=1e-12)
    assert got[1] == pytest.approx(2.5 + 9.0, abs=1e-12)


def test_polyline_starting_inside_touches_at_zero() -> None:
    square = half_planes(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]]))
    assert first_contact(square, np.array([[1.0, 1.0], [9.0, 9.0]])).tolist() == [0.0]


def test_polyline_touching_only_a_vertex_or_an_edge_counts_as_contact() -> None:
    square = half_planes(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]]))
    # y = x + 4 touches the corner (0, 4) only, at 2 sqrt(2) along
    corner = first_contact(square, np.array([[-2.0, 2.0], [2.0, 6.0]]))[0]
    assert corner == pytest.approx(2 * math.sqrt(2), abs=1e-12)
    # along the bottom edge from x = -3
    edge = first_contact(square, np.array([[-3.0, 0.0], [8.0, 0.0]]))[0]
    assert edge == pytest.approx(3.0, abs=1e-12)
    # passing 1e-9 below it
    assert math.isinf(first_contact(square, np.array([[-3.0, -1e-9], [8.0, -1e-9]]))[0])


def test_zero_length_legs_are_skipped() -> None:
    square = half_planes(np.array([[[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]]]))
    line = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [10.0, 0.0]])
    assert first_contact(square, line)[0] == pytest.approx(2.0, abs=1e-12)


def test_parallel_and_zero_length_legs_raise_no_warning() -> None:
    """Legs parallel to an edge outside it, and zero-length legs, are found to miss (or
    touch) without a floating-point warning (no 0 / 0, no inf * 0)."""
    square = half_planes(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]]))
    line = np.array([[-3.0, 5.0], [8.0, 5.0], [8.0, 5.0], [8.0, 4.0], [-3.0, 4.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert first_contact(square, line[:3]).tolist() == [math.inf]
        assert first_contact(square, line)[0] == pytest.approx(11.0 + 1.0 + 4.0, abs=1e-12)
        assert not crosses_interior(square, line[0], line[1])[0]
        assert not crosses_interior(square, line[1], line[2])[0]
        assert crosses_interior(square, np.array([2.0, 5.0]), np.array([2.0, 3.0]))[0]


# --- crosses_interior -------------------------------------------------------------------------


@settings(max_examples=200, **SETTINGS)
@given(
    batch=convex_batch(integer=True),
    a=int_point,
    b=int_point,
    pick=st.integers(0, 10**6),
    mode=st.sampled_from(["random", "edge", "diagonal", "vertex-out"]),
)
def test_crosses_interior_matches_shapely_on_integer_polygons(batch, a, b, pick, mode) -> None:
    """Exact arithmetic: edges, diagonals and segments leaving a vertex included."""
    vertices, polygons = batch
    ring = np.asarray(polygons[pick % len(polygons)].exterior.coords)[:-1]
    m = len(ring)
    k = pick % m
    if mode == "edge":  # along an edge, possibly extended beyond its ends
        a, b = tuple(ring[k]), tuple(ring[(k + 1) % m])
    elif mode == "diagonal" and m > 3:
        a, b = tuple(ring[k]), tuple(ring[(k + 2) % m])
    elif mode == "vertex-out":
        a = tuple(ring[k])
    assume(a != b)
    got = crosses_interior(half_planes(vertices), np.array(a), np.array(b))
    assert got.shape == (len(polygons),)
    for i, poly in enumerate(polygons):
        assert bool(got[i]) == reference_crosses(a, b, poly), (i, poly.wkt, a, b)


@settings(max_examples=200, **SETTINGS)
@given(batch=convex_batch(integer=False), a=float_point, b=float_point)
def test_crosses_interior_matches_shapely_on_float_polygons(batch, a, b) -> None:
    vertices, polygons = batch
    assume(a != b and _well_spaced(np.array([a, b])))
    got = crosses_interior(half_planes(vertices), np.array(a), np.array(b))
    for i, poly in enumerate(polygons):
        if _near_touch(np.array([a, b]), poly):
            continue
        assert bool(got[i]) == reference_crosses(a, b, poly), (i, poly.wkt, a, b)


def test_crosses_interior_by_hand() -> None:
    square = half_planes(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]]))

    def crosses(a, b) -> bool:
        return bool(crosses_interior(square, np.array(a, float), np.array(b, float))[0])

    assert crosses((-1, 2), (5, 2))  # through the middle
    assert crosses((1, 1), (2, 2))  # wholly inside
    assert crosses((-1, 2), (1, 2))  # ends inside
    assert not crosses((-1, 0), (5, 0))  # along the bottom edge, past both ends
    assert not crosses((1, 4), (3, 4))  # along part of the top edge
    assert not crosses((-2, 2), (2, 6))  # touches the corner (0, 4) only
    assert not crosses((4, 4), (6, 5))  # leaves from a corner
    assert not crosses((-1, 2), (0, 2))  # ends on the left edge
    assert not crosses((5, 5), (6, 9))  # far away
    assert crosses((0, 0), (4, 4))  # the diagonal
    assert crosses((0, 2), (4, 2))  # edge to edge, through the middle


# --- float vertices ---------------------------------------------------------------------------
#
# Planned paths bend at C-space vertices, so segments between a ring's own float vertices
# are common. The half-plane predicates are plain floating point (see the module's
# docstring): touching there may go either way by rounding, but a diagonal clearly crosses.

float_ring = convex_ring(integer=False)


def _distinct(ring: np.ndarray) -> np.ndarray:
    """The ring without its repeated vertices."""
    return ring[np.any(ring != np.roll(ring, 1, axis=0), axis=1)]


@settings(max_examples=100, **SETTINGS)
@given(ring=float_ring, k=st.integers(0, 20))
def test_diagonal_of_a_float_ring_crosses_its_interior(ring, k) -> None:
    corners = _distinct(ring)
    assume(len(corners) > 3)
    a, b, c = (corners[(k + j) % len(corners)] for j in range(3))
    assume(LineString([a, c]).distance(Point(b)) > CLEARANCE)  # no sliver a-b-c
    assert reference_crosses(a, c, Polygon(ring))
    assert crosses_interior(half_planes(ring[None]), a, c)[0]


# --- point_along ------------------------------------------------------------------------------


@settings(max_examples=200, **SETTINGS)
@given(
    polyline=st.lists(float_point, min_size=2, max_size=6),
    fraction=st.floats(-0.5, 1.5, allow_nan=False),
)
@example(polyline=[(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)], fraction=0.5)
@example(polyline=[(0.0, 0.0), (3.0, 0.0), (3.0, 0.0), (3.0, 4.0)], fraction=3 / 7)
@example(polyline=[(1.0, 1.0), (1.0, 1.0), (2.0, 1.0)], fraction=0.0)
def test_point_along_matches_shapely_interpolate(polyline, fraction) -> None:
    line = np.array(polyline)
    keep = np.r_[True, np.any(np.diff(line, axis=0) != 0, axis=1)]
    assume(keep.sum() >= 2 and _well_spaced(line))
    reference = LineString(line[keep])
    distance = fraction * reference.length
    got = point_along(line, distance)
    assert got.shape == (2,)
    # shapely reads a negative distance from the end: clamp below 0 by hand
    expected = reference.interpolate(max(distance, 0.0))
    assert math.dist(got, (expected.x, expected.y)) < 1e-9, (got, expected.wkt)
    if distance <= 0:
        np.testing.assert_array_equal(got, line[0])
    if distance > reference.length * (1 + 1e-12):  # clearly past the end (not by rounding)
        np.testing.assert_array_equal(got, line[-1])


def test_point_along_clamps_and_copies() -> None:
    line = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])
    assert point_along(line, -2.0).tolist() == [0.0, 0.0]
    assert point_along(line, 100.0).tolist() == [3.0, 4.0]
    assert point_along(line, 4.0).tolist() == [3.0, 1.0]
    end = point_along(line, 100.0)
    end[0] = 99.0
    assert line[-1, 0] == 3.0  # the result is not a view into the polyline
    assert point_along(np.array([[1.0, 2.0]]), 5.0).tolist() == [1.0, 2.0]


# --- HalfPlanes, bad and empty input ----------------------------------------------------------


@settings(max_examples=50, **SETTINGS)
@given(
    batch=convex_batch(integer=True),
    points=st.lists(int_point, min_size=1, max_size=8),
    mask=st.lists(st.booleans(), min_size=4, max_size=4),
)
def test_subset_equals_the_planes_of_the_subset(batch, points, mask) -> None:
    vertices, polygons = batch
    planes = half_planes(vertices)
    xy = np.array(points)
    chosen = np.array(mask[: len(polygons)])
    index = np.flatnonzero(chosen)[::-1].copy()  # any order, by integer index
    for selector, rows in ((chosen, np.flatnonzero(chosen)), (index, index)):
        sub = planes.subset(selector)
        assert isinstance(sub, HalfPlanes)
        assert len(sub) == len(rows)
        direct = half_planes(vertices[rows]) if len(rows) else half_planes(vertices[:0])
        np.testing.assert_array_equal(contains(sub, xy), contains(direct, xy))
        polyline = np.vstack([xy, xy[-1] + 1.0])
        np.testing.assert_array_equal(first_contact(sub, polyline), first_contact(direct, polyline))
        np.testing.assert_array_equal(
            contains(sub, xy), contains(planes, xy)[rows].reshape(len(rows), len(xy))
        )


@pytest.mark.parametrize(
    "shape", [(4, 2), (1, 4, 3), (4,), (1, 2, 4, 2)], ids=["2d", "3-coords", "1d", "4d"]
)
def test_half_planes_rejects_bad_shapes_naming_vertices(shape) -> None:
    with pytest.raises(ValueError, match=r"^vertices\b"):
        half_planes(np.zeros(shape))


def test_zero_polygons_give_empty_answers() -> None:
    planes = half_planes(np.zeros((0, 4, 2)))
    assert len(planes) == 0
    assert contains(planes, np.array([[0.0, 0.0], [1.0, 1.0]])).shape == (0, 2)
    assert first_contact(planes, np.array([[0.0, 0.0], [1.0, 1.0]])).shape == (0,)
    crossed = crosses_interior(planes, np.zeros(2), np.ones(2))
    assert crossed.shape == (0,)
    assert crossed.dtype == bool


def test_a_one_point_polyline_touches_nothing() -> None:
    square = half_planes(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]] * 2))
    got = first_contact(square, np.array([[1.0, 1.0]]))  # even inside
    assert got.shape == (2,)
    assert np.isinf(got).all()


def test_no_points_give_an_empty_column() -> None:
    square = half_planes(np.array([[[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]]))
    assert contains(square, np.zeros((0, 2))).shape == (1, 0)
