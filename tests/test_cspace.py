"""C-space of boxes among boxes (``esovg_drive.cspace``): hand cases and a brute-force oracle.

The oracle builds every box with shapely (``box`` rotated about its centre), takes the convex
hull of all pairwise vertex sums of the other box and the ego's box grown by the margin (a
Minkowski sum of convex sets is the hull of the vertex sums) and, with a horizon, the hull of
that polygon together with its copy shifted by the relative displacement.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from conftest import boxes, shapely_box
from hypothesis import example, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import MultiPoint, Polygon, box

from esovg_drive.convex import contains
from esovg_drive.cspace import (
    Boxes,
    aligned_excess,
    box_corners,
    cspace_obstacles,
    cspace_polygons,
    stack_rows,
    turned_ego,
)


def reference_cspace(other: tuple, ego: tuple, margin: float, horizon: float) -> Polygon:
    """Brute-force C-space polygon of one ``other`` row for the ego row (see module doc)."""
    ox, oy, oh, ol, ow, ov = other
    _, _, eh, el, ew, ev = ego
    a = np.asarray(shapely_box(ox, oy, oh, ol, ow).exterior.coords)[:-1]
    b = np.asarray(shapely_box(0.0, 0.0, eh, el + 2 * margin, ew + 2 * margin).exterior.coords)[:-1]
    sums = (a[:, None, :] + b[None, :, :]).reshape(-1, 2)
    shift = horizon * (
        ov * np.array([math.cos(oh), math.sin(oh)]) - ev * np.array([math.cos(eh), math.sin(eh)])
    )
    return MultiPoint(np.vstack([sums, sums + shift])).convex_hull


def rectangle(xmin: float, ymin: float, xmax: float, ymax: float) -> Polygon:
    return box(xmin, ymin, xmax, ymax)


def assert_same_region(actual: Polygon, expected: Polygon, tol: float = 1e-9) -> None:
    assert actual.is_valid
    diff = actual.symmetric_difference(expected).area
    assert diff < tol, f"symmetric difference {diff} between {actual.wkt} and {expected.wkt}"


# --- box_corners ------------------------------------------------------------------------------


def test_box_corners_axis_aligned_by_hand() -> None:
    corners = box_corners(np.array([[3.0, -1.0]]), np.zeros(1), np.array([6.0]), np.array([2.0]))
    expected = [[0.0, -2.0], [6.0, -2.0], [6.0, 0.0], [0.0, 0.0]]  # rear right first, ccw
    np.testing.assert_allclose(corners[0], expected, atol=1e-12)


def test_box_corners_rotated_by_a_quarter_turn_by_hand() -> None:
    # 4 x 2 box at (1, 2) facing +y: rear right (-2, -1) rotates to (1, -2), and so on.
    corners = box_corners(
        np.array([[1.0, 2.0]]), np.array([math.pi / 2]), np.array([4.0]), np.array([2.0])
    )
    np.testing.assert_allclose(corners[0], [[2, 0], [2, 4], [0, 4], [0, 0]], atol=1e-12)


def test_box_corners_are_counter_clockwise_and_vectorised() -> None:
    center = np.array([[0.0, 0.0], [5.0, 5.0], [-3.0, 2.0]])
    heading = np.array([0.3, -2.0, 3.0])
    length = np.array([5.0, 4.0, 2.0])
    width = np.array([2.0, 1.0, 2.0])
    corners = box_corners(center, heading, length, width)
    assert corners.shape == (3, 4, 2)
    for k in range(3):
        ring = Polygon(corners[k])
        assert ring.exterior.is_ccw
        assert math.isclose(ring.area, length[k] * width[k], rel_tol=1e-12)
        assert_same_region(ring, shapely_box(*center[k], heading[k], length[k], width[k]))


# --- cspace_polygons: hand cases --------------------------------------------------------------


def test_axis_aligned_cspace_is_the_11_by_5_rectangle() -> None:
    # other 5 x 2, ego 5 x 2 grown by 0.5 on every side = 6 x 3: the sum is 11 x 5.
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    (poly,) = cspace_polygons(other, ego, margin_m=0.5)
    assert_same_region(poly, rectangle(4.5, -2.5, 15.5, 2.5))
    assert math.isclose(poly.area, 55.0, rel_tol=1e-12)


def test_cspace_does_not_depend_on_the_ego_position() -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(-40.0, 7.0, 0.0, 5.0, 2.0, 0.0)])
    (poly,) = cspace_polygons(other, ego, margin_m=0.5)
    assert_same_region(poly, rectangle(4.5, -2.5, 15.5, 2.5))


def test_quarter_turned_ego_gives_an_8_by_8_square() -> None:
    # The grown ego, 6 x 3 facing +y, spans 3 in x and 6 in y: the sum is (5 + 3) x (2 + 6).
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, math.pi / 2, 5.0, 2.0, 0.0)])
    (poly,) = cspace_polygons(other, ego, margin_m=0.5)
    assert_same_region(poly, rectangle(6.0, -4.0, 14.0, 4.0))


def test_zero_margin_and_several_others() -> None:
    others = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0), (0.0, 8.0, math.pi / 2, 4.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 0.0, 4.0, 2.0, 0.0)])
    first, second = cspace_polygons(others, ego)
    assert_same_region(first, rectangle(10 - 4.5, -2.0, 10 + 4.5, 2.0))
    # second: 2 wide in x and 4 long in y, plus the ego's 4 x 2.
    assert_same_region(second, rectangle(-3.0, 8 - 3.0, 3.0, 8 + 3.0))


def test_horizon_along_the_road_stretches_the_rectangle() -> None:
    # other at 10 m/s, ego at 4 m/s, both along +x, 2 s: shifted by (10 - 4) * 2 = 12 m.
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 10.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 4.0)])
    (poly,) = cspace_polygons(other, ego, margin_m=0.5, horizon_s=2.0)
    assert_same_region(poly, rectangle(4.5, -2.5, 15.5 + 12.0, 2.5))


def test_horizon_with_a_slower_other_sweeps_backwards() -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 20.0)])
    (poly,) = cspace_polygons(other, ego, margin_m=0.5, horizon_s=0.5)
    assert_same_region(poly, rectangle(4.5 - 10.0, -2.5, 15.5, 2.5))


def test_diagonal_relative_motion_gives_the_hull_of_both_positions() -> None:
    # other crosses along +y at 3 m/s, ego drives along +x at 4 m/s: relative shift (-4, 3).
    other = boxes([(10.0, 0.0, math.pi / 2, 5.0, 2.0, 3.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 4.0)])
    (present,) = cspace_polygons(other, ego, margin_m=0.5)
    (swept,) = cspace_polygons(other, ego, margin_m=0.5, horizon_s=1.0)
    # present: other 2 (x) by 5 (y) plus the grown ego 6 x 3 gives 8 x 8 around (10, 0).
    square = rectangle(6.0, -4.0, 14.0, 4.0)
    assert_same_region(present, square)
    hull = shapely.union(square, affinity.translate(square, -4.0, 3.0)).convex_hull
    assert_same_region(swept, hull)
    # the hexagon: the square's area plus the band swept by it, |(-4, 3) x| = 8 * 4 + 8 * 3.
    assert math.isclose(swept.area, 64.0 + 8 * 4 + 8 * 3, rel_tol=1e-12)


def test_equal_velocities_give_the_present_polygon() -> None:
    other = boxes([(10.0, 3.0, 0.4, 5.0, 2.0, 12.0)])
    ego = boxes([(0.0, 0.0, 0.4, 5.0, 2.0, 12.0)])
    (present,) = cspace_polygons(other, ego, margin_m=0.3)
    (swept,) = cspace_polygons(other, ego, margin_m=0.3, horizon_s=3.0)
    assert swept.is_valid
    assert_same_region(swept, present)


@pytest.mark.parametrize(
    ("other", "ego", "margin", "horizon"),
    [
        # equal headings: the two boxes' edges are parallel
        ((0.0, 0.0, 1.0, 1.0, 1.0, 0.0), (0.0, 0.0, 1.0, 1.0, 1.0, 0.0), 1.0, 0.0),
        # the ego turned by pi: its edges are anti-parallel to the other's
        ((10.0, 0.0, 0.0, 5.0, 2.0, 0.0), (0.0, 0.0, math.pi, 5.0, 2.0, 0.0), 0.5, 0.0),
        # a static 2 x 2 box passed by the ego at 25 m/s: the sweep is parallel to the ego
        ((20.0, 0.0, 0.0, 2.0, 2.0, 0.0), (0.0, 0.0, 0.8, 5.0, 2.0, 25.0), 0.0, 1.0),
        # esovg_drive/Merge-v0, seed 0, step 17 of the esovg agent: the ramp-end obstacle
        (
            (310.0, 8.0, 0.0, 2.0, 2.0, 0.0),
            (
                61.639931283772185,
                2.581469699073944,
                -0.04992279167826875,
                5.0,
                2.0,
                26.518857553601272,
            ),
            0.3,
            1.0,
        ),
    ],
    ids=["equal-headings", "ego-turned-by-pi", "static-box-swept", "merge-ramp-end"],
)
def test_parallel_edges_keep_the_polygon_centred(other, ego, margin, horizon) -> None:
    """Parallel edge vectors (equal or opposite headings, a sweep along the ego's heading)
    must not move the polygon: it stays the Minkowski sum, centred on the other box (plus
    half the sweep)."""
    (poly,) = cspace_polygons(boxes([other]), boxes([ego]), margin, horizon)
    expected = reference_cspace(other, ego, margin, horizon)
    c, e = poly.centroid, expected.centroid
    assert math.hypot(c.x - e.x, c.y - e.y) < 1e-9, (c.wkt, e.wkt)
    assert_same_region(poly, expected)


def test_zero_relative_velocity_with_a_horizon_gives_a_valid_polygon() -> None:
    # both at rest, heading 1 rad: the sweep adds two zero edge vectors
    other = boxes([(0.0, 0.0, 1.0, 1.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 1.0, 1.0, 2.0, 0.0)])
    (swept,) = cspace_polygons(other, ego, margin_m=1.0, horizon_s=0.5)
    assert swept.is_valid, shapely.is_valid_reason(swept)


def test_no_others_gives_no_polygons() -> None:
    empty = Boxes(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 10.0)])
    assert cspace_polygons(empty, ego, 0.3, 1.0) == []


def test_boxes_velocity_and_subset() -> None:
    b = boxes([(0, 0, 0.0, 5, 2, 10.0), (1, 1, math.pi / 2, 4, 2, 2.0), (2, 2, math.pi, 5, 2, 3.0)])
    np.testing.assert_allclose(b.velocity, [[10, 0], [0, 2], [-3, 0]], atol=1e-12)
    sub = b.subset(np.array([2, 0]))
    assert len(sub) == 2
    np.testing.assert_array_equal(sub.center, [[2, 2], [0, 0]])
    np.testing.assert_array_equal(sub.speed, [3.0, 10.0])
    assert len(b.subset(np.array([False, True, False]))) == 1


# --- cspace_polygons: the brute-force oracle --------------------------------------------------

coord = st.floats(-50, 50, allow_nan=False)
heading = st.floats(-math.pi, math.pi, allow_nan=False)
size = st.floats(0.5, 8.0, allow_nan=False)
speed = st.floats(0.0, 35.0, allow_nan=False)
row = st.tuples(coord, coord, heading, size, size, speed)


@settings(max_examples=150, deadline=None)
@given(
    others=st.lists(row, min_size=1, max_size=4),
    ego=row,
    margin=st.floats(0.0, 1.0, allow_nan=False),
    horizon=st.sampled_from([0.0, 0.5, 1.0, 2.5]),
)
def test_cspace_matches_the_brute_force_hull(others, ego, margin, horizon) -> None:
    polygons = cspace_polygons(boxes(others), boxes([ego]), margin, horizon)
    assert len(polygons) == len(others)
    for poly, other in zip(polygons, others, strict=True):
        assert isinstance(poly, Polygon)
        assert poly.is_valid
        # convex: equal to its own hull
        assert abs(poly.convex_hull.area - poly.area) < 1e-9
        assert_same_region(poly, reference_cspace(other, ego, margin, horizon))


@settings(max_examples=60, deadline=None)
@given(other=row, ego=row, margin=st.floats(0.0, 1.0, allow_nan=False))
def test_cspace_boundary_is_where_the_boxes_touch(other, ego, margin) -> None:
    """Independent of any hull: just inside the polygon's boundary the grown ego box overlaps
    the other box, just outside it does not (probed at every vertex and edge midpoint)."""
    (poly,) = cspace_polygons(boxes([other]), boxes([ego]), margin)
    ox, oy, oh, ol, ow, _ = other
    _, _, eh, el, ew, _ = ego
    footprint = shapely_box(ox, oy, oh, ol, ow)
    c = np.array([poly.centroid.x, poly.centroid.y])
    ring = np.asarray(poly.exterior.coords)
    probes = np.vstack([ring[:-1], 0.5 * (ring[:-1] + ring[1:])])
    for p in probes:
        for eps, touches in ((-1e-6, True), (1e-6, False)):
            x, y = p + eps * (p - c)
            ego_box = shapely_box(x, y, eh, el + 2 * margin, ew + 2 * margin)
            assert footprint.intersects(ego_box) is touches, (p.tolist(), eps)


# --- the conservative "aligned" footprint ----------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(
    other=row,
    ego=row,
    turn=st.floats(-0.5, 0.5, allow_nan=False),
    margin=st.floats(0.0, 1.0, allow_nan=False),
    horizon=st.sampled_from([0.0, 1.0]),
)
# a car passing a stopped ego: the sweep is parallel to the aligned box's long edges
@example(
    other=(0.0, 0.0, -3.03125, 5.0, 2.0, 1.0),
    ego=(0.0, 0.0, 0.0, 5.0, 2.0, 0.0),
    turn=0.5,
    margin=0.3,
    horizon=1.0,
)
# equal headings, no motion: the two polygons are the same parallelogram, where GEOS 3.14's
# overlay once returned the whole of it as their difference
@example(
    other=(0.0, 0.0, 1.1735181920878412, 7.609375, 2.0, 0.0),
    ego=(0.0, 0.0, 0.0, 7.609375, 2.0, 0.0),
    turn=0.0,
    margin=0.3741146318485749,
    horizon=1.0,
)
def test_aligned_footprint_contains_the_exact_cspace(other, ego, turn, margin, horizon) -> None:
    ego = (*ego[:2], other[2] + turn, *ego[3:])
    (aligned,) = cspace_polygons(boxes([other]), boxes([ego]), margin, horizon, "aligned")
    assert aligned.is_valid
    exact = reference_cspace(other, ego, margin, horizon)
    # Containment by a predicate, with a rounding allowance (an overlay's difference of two
    # nearly equal polygons is not robust).
    assert aligned.buffer(1e-9, join_style="mitre").covers(exact)


@settings(max_examples=100, deadline=None)
@given(
    other=st.tuples(coord, coord, heading, st.just(5.0), st.just(2.0), speed),
    turn=st.floats(-0.5, 0.5, allow_nan=False),
    ego_speed=speed,
)
def test_aligned_footprint_of_cars_exceeds_the_exact_one_by_at_most_l_sin_d(
    other, turn, ego_speed
) -> None:
    # the docstring's bound, L the ego's grown length, for 5 x 2 m cars and a 0.3 m margin
    ego = (0.0, 0.0, other[2] + turn, 5.0, 2.0, ego_speed)
    (aligned,) = cspace_polygons(boxes([other]), boxes([ego]), 0.3, 1.0, "aligned")
    exact = reference_cspace(other, ego, 0.3, 1.0)
    assert aligned.hausdorff_distance(exact) <= 5.6 * abs(math.sin(turn)) + 1e-9


@settings(max_examples=150, deadline=None)
@given(
    other=st.tuples(coord, coord, heading, size, size, speed),
    ego=st.tuples(coord, coord, heading, size, size, speed),
    margin=st.sampled_from([0.0, 0.3]),
    horizon=st.sampled_from([0.0, 1.0]),
)
def test_aligned_excess_is_the_hausdorff_distance_to_the_exact_cspace(
    other, ego, margin, horizon
) -> None:
    # Summing the same convex set keeps the Hausdorff distance of two convex sets, so it is
    # the ego's grown box's to its bounding box in the other's frame, sweep or no sweep.
    (aligned,) = cspace_polygons(boxes([other]), boxes([ego]), margin, horizon, "aligned")
    exact = reference_cspace(other, ego, margin, horizon)
    excess = float(aligned_excess(boxes([other]), boxes([ego]), margin)[0])
    assert aligned.hausdorff_distance(exact) == pytest.approx(excess, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(
    others=st.lists(st.tuples(coord, coord, heading, size, size, speed), min_size=1, max_size=5),
    ego=st.tuples(coord, coord, heading, size, size, speed),
    horizon=st.sampled_from([0.0, 1.0]),
    max_excess=st.sampled_from([0.0, 0.1, 0.5, 100.0]),
    points=st.lists(st.tuples(coord, coord), min_size=20, max_size=20),
)
def test_auto_footprint_is_aligned_where_the_excess_is_small_and_exact_elsewhere(
    others, ego, horizon, max_excess, points
) -> None:
    o, e = boxes(others), boxes([ego])
    auto = cspace_obstacles(o, e, 0.3, horizon, "auto", max_excess)
    excess = aligned_excess(o, e, 0.3)
    for k, polygon in enumerate(cspace_polygons(o, e, 0.3, horizon, "auto", max_excess)):
        kind = "aligned" if excess[k] <= max_excess else "exact"
        (expected,) = cspace_polygons(o.subset([k]), e, 0.3, horizon, kind)
        assert_same_region(polygon, expected)
        # The half-planes hold the same polygon (points off its boundary by rounding).
        for x, y in points:
            point = shapely.Point(x, y)
            if expected.exterior.distance(point) > 1e-6:
                inside = bool(contains(auto.swept.subset(np.array([k])), np.array([x, y]))[0, 0])
                assert inside == expected.contains(point)


@settings(max_examples=150, deadline=None)
@given(
    ego=st.tuples(coord, coord, heading, size, size, speed),
    slack=st.floats(0.0, 1.5, allow_nan=False),
    margin=st.sampled_from([0.0, 0.3]),
    turn=st.floats(-1.0, 1.0, allow_nan=False),
)
def test_the_turned_ego_holds_the_ego_turned_within_the_slack(ego, slack, margin, turn) -> None:
    # Grown by the margin, the turned box covers the grown box rotated by any angle within
    # the slack, and is the smallest box of the ego's frame that does: its half extents are
    # the largest of the rotated boxes' (checked on a fine grid of angles).
    box_ = boxes([ego])
    turned = turned_ego(box_, slack, margin)
    (x, y, h, length, width, _) = ego
    outer = shapely_box(x, y, h, float(turned.length[0]) + 2 * margin,
                        float(turned.width[0]) + 2 * margin)  # fmt: skip
    inner = shapely_box(x, y, h + turn * slack, length + 2 * margin, width + 2 * margin)
    assert outer.buffer(1e-9, join_style="mitre").covers(inner)
    a, b = 0.5 * (length + 2 * margin), 0.5 * (width + 2 * margin)
    t = np.linspace(0.0, slack, 20001)
    along = np.max(a * np.cos(t) + b * np.sin(t))
    across = np.max(a * np.sin(t) + b * np.cos(t))
    step = slack / 20000 * math.hypot(a, b)  # the most an extent changes between samples
    assert along - 1e-9 <= 0.5 * float(turned.length[0]) + margin <= along + step + 1e-9
    assert across - 1e-9 <= 0.5 * float(turned.width[0]) + margin <= across + step + 1e-9


def test_stacked_rows_keep_each_part_in_its_rows() -> None:
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 10.0)])
    others = boxes([(20.0, 0.0, 0.0, 5.0, 2.0, 5.0), (30.0, 4.0, 0.7, 5.0, 2.0, 0.0),
                    (40.0, -4.0, 0.0, 0.5, 0.5, 0.0)])  # fmt: skip
    a_rows, b_rows = np.array([0, 2]), np.array([1])
    a = cspace_obstacles(others.subset(a_rows), ego, 0.3, 1.0, "aligned")
    b = cspace_obstacles(others.subset(b_rows), ego, 0.3, 1.0, "exact")
    both = stack_rows([(a_rows, a), (b_rows, b)], 3)
    for rows, part in ((a_rows, a), (b_rows, b)):
        for k, row in enumerate(rows.tolist()):
            assert_same_region(Polygon(both.swept_rings[row]), Polygon(part.swept_rings[k]))
            assert_same_region(Polygon(both.present_rings[row]), Polygon(part.present_rings[k]))
    points = np.random.default_rng(0).uniform([-5, -10], [50, 10], size=(400, 2))
    for rows, part in ((a_rows, a), (b_rows, b)):
        for planes_all, planes_part in ((both.swept, part.swept), (both.present, part.present)):
            for p in points:
                np.testing.assert_array_equal(
                    contains(planes_all.subset(rows), p)[:, 0], contains(planes_part, p)[:, 0]
                )


def test_aligned_footprint_at_equal_headings_is_the_exact_rectangle() -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    (poly,) = cspace_polygons(other, ego, 0.5, 0.0, "aligned")
    assert_same_region(poly, rectangle(4.5, -2.5, 15.5, 2.5))


def test_unknown_footprint_is_rejected_naming_footprint() -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    with pytest.raises(ValueError, match=r"^footprint\b"):
        cspace_polygons(other, ego, footprint="round")


# --- input validation -------------------------------------------------------------------------


def test_two_ego_boxes_are_rejected_naming_ego() -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    two = boxes([(0, 0, 0, 5, 2, 0), (1, 1, 0, 5, 2, 0)])
    with pytest.raises(ValueError, match=r"^ego\b"):
        cspace_polygons(other, two)


def test_no_ego_box_is_rejected_naming_ego() -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    none = Boxes(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match=r"^ego\b"):
        cspace_polygons(other, none)


@pytest.mark.parametrize("margin", [-0.1, math.nan, math.inf])
def test_bad_margin_is_rejected_naming_margin(margin: float) -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    with pytest.raises(ValueError, match=r"^margin_m\b"):
        cspace_polygons(other, ego, margin_m=margin)


@pytest.mark.parametrize("horizon", [math.nan, -1.0, math.inf])
def test_bad_horizon_is_rejected_naming_horizon(horizon: float) -> None:
    other = boxes([(10.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    with pytest.raises(ValueError, match=r"^horizon_s\b"):
        cspace_polygons(other, ego, horizon_s=horizon)


# --- overlap of oriented boxes -------------------------------------------------------------------

box_state = st.tuples(
    st.floats(-8, 8), st.floats(-8, 8), st.floats(-math.pi, math.pi),
    st.floats(0.5, 6), st.floats(0.5, 3),
)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(box_state, box_state)
def test_boxes_overlap_agrees_with_shapely(a: tuple, b: tuple) -> None:
    from esovg_drive.cspace import boxes_overlap

    def polygon(s: tuple) -> Polygon:
        corners = box_corners(np.array([[s[0], s[1]]]), np.array([s[2]]),
                              np.array([s[3]]), np.array([s[4]]))[0]  # fmt: skip
        return Polygon(corners)

    pa, pb = polygon(a), polygon(b)
    expected = pa.intersection(pb).area
    got = bool(boxes_overlap(np.array(a[:2]), a[2], np.array(a[3:]),
                             np.array(b[:2]), b[2], np.array(b[3:])))  # fmt: skip
    if expected > 1e-9:
        assert got
    elif not pa.intersects(pb):
        assert not got


def test_boxes_overlap_broadcasts_over_times_and_vehicles() -> None:
    from esovg_drive.cspace import boxes_overlap

    ego = np.column_stack([np.arange(5.0) * 2.0, np.zeros(5)])  # (T, 2): driving along +x
    others = np.stack(
        [
            np.column_stack([np.full(5, 8.0), np.zeros(5)]),  # stands at x = 8
            np.column_stack([np.zeros(5), np.full(5, 10.0)]),
        ]
    )  # far to the side
    size = np.array([4.0, 2.0])
    overlap = boxes_overlap(ego[None], np.zeros((1, 5)), size, others, np.zeros((2, 5)), size)
    assert overlap.shape == (2, 5)
    assert overlap[0].tolist() == [False, False, False, True, True]  # x = 4 only touches
    assert not overlap[1].any()
