"""Vertex rings of the C-space obstacles (``esovg_drive.cspace.cspace_vertices``).

The references are built with shapely alone: the aligned rectangle as the other box grown
by the bounds of the ego's grown box turned into the other box's frame, the exact polygon
as the hull of all pairwise vertex sums, and a sweep over the horizon as the hull of the
horizon-0 polygon's corners and the same corners shifted by the relative displacement
``(v_other - v_ego) * horizon``. Polygons are compared by Hausdorff distance and area (GEOS
3.14's overlay can misreport the difference of two nearly identical polygons).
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

from esovg_drive.convex import contains, half_planes
from esovg_drive.cspace import Boxes, cspace_polygons, cspace_vertices, polygons_from_vertices

SETTINGS = {"deadline": None}


def displacement(other: tuple, ego: tuple, horizon: float) -> np.ndarray:
    """``(v_other - v_ego) * horizon`` from the rows' headings and speeds."""
    (_, _, oh, _, _, ov), (_, _, eh, _, _, ev) = other, ego
    vo = ov * np.array([math.cos(oh), math.sin(oh)])
    ve = ev * np.array([math.cos(eh), math.sin(eh)])
    return (vo - ve) * horizon


def swept_hull(corners: np.ndarray, shift: np.ndarray) -> Polygon:
    """The hull of ``corners`` and ``corners + shift``: a convex polygon swept along a
    straight displacement."""
    return MultiPoint(np.vstack([corners, corners + shift])).convex_hull


def reference_aligned_rectangle(other: tuple, ego: tuple, margin: float) -> Polygon:
    """The other box grown by the bounding box, in its own frame, of the ego's box grown by
    the margin."""
    ox, oy, oh, ol, ow, _ = other
    _, _, eh, el, ew, _ = ego
    minx, miny, maxx, maxy = shapely_box(0, 0, eh - oh, el + 2 * margin, ew + 2 * margin).bounds
    local = box(-ol / 2 + minx, -ow / 2 + miny, ol / 2 + maxx, ow / 2 + maxy)
    return affinity.translate(affinity.rotate(local, oh, origin=(0, 0), use_radians=True), ox, oy)


def reference_exact(other: tuple, ego: tuple, margin: float) -> Polygon:
    """Minkowski sum of two convex boxes: the hull of all pairwise vertex sums."""
    ox, oy, oh, ol, ow, _ = other
    _, _, eh, el, ew, _ = ego
    a = np.asarray(shapely_box(ox, oy, oh, ol, ow).exterior.coords)[:-1]
    b = np.asarray(shapely_box(0, 0, eh, el + 2 * margin, ew + 2 * margin).exterior.coords)[:-1]
    return MultiPoint((a[:, None, :] + b[None, :, :]).reshape(-1, 2)).convex_hull


def assert_same_polygon(actual: Polygon, expected: Polygon, tol: float = 1e-9) -> None:
    assert isinstance(actual, Polygon)
    assert actual.is_valid, shapely.is_valid_reason(actual)
    distance = actual.hausdorff_distance(expected)
    assert distance < tol, f"Hausdorff distance {distance}: {actual.wkt} vs {expected.wkt}"
    assert math.isclose(actual.area, expected.area, rel_tol=1e-12, abs_tol=tol), (
        actual.area,
        expected.area,
    )


def _probes(poly: Polygon, ring: np.ndarray, scale: float) -> np.ndarray:
    """The ring's vertices scaled about the polygon's centroid."""
    c = np.array([poly.centroid.x, poly.centroid.y])
    return c + scale * (ring - c)


def assert_half_planes_agree(vertices: np.ndarray, polygons: list[Polygon]) -> None:
    """The half-planes of the rings describe the same polygons: the centroid and points
    just inside every vertex are contained, points just beyond every vertex are not
    (checked with shapely first)."""
    planes = half_planes(vertices)
    for i, poly in enumerate(polygons):
        inner = np.vstack([_probes(poly, vertices[i], 0.999), _probes(poly, vertices[i], 0.0)])
        outer = _probes(poly, vertices[i], 1.001)
        assert shapely.contains_xy(poly, inner[:, 0], inner[:, 1]).all()
        assert not shapely.intersects_xy(poly, outer[:, 0], outer[:, 1]).any()
        got_inner = contains(planes.subset(np.array([i])), inner)[0]
        assert got_inner.all(), (i, vertices[i].tolist(), inner[~got_inner].tolist())
        assert not contains(planes.subset(np.array([i])), outer)[0].any(), i


# --- strategies -------------------------------------------------------------------------------

coord = st.floats(-50, 50, allow_nan=False)
#: Headings, with the axis directions (exact zeros of the sine or cosine, or nearly so)
#: drawn often.
heading = st.one_of(
    st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2, -math.pi]),
    st.floats(-math.pi, math.pi, allow_nan=False),
)
size = st.floats(0.5, 8.0, allow_nan=False)
speed = st.one_of(st.just(0.0), st.floats(0.0, 35.0, allow_nan=False))
row = st.tuples(coord, coord, heading, size, size, speed)
margin = st.floats(0.0, 1.0, allow_nan=False)
horizon = st.sampled_from([0.0, 0.5, 1.0, 2.5])


@st.composite
def scene(draw) -> tuple[list[tuple], tuple]:
    """Other boxes and an ego, the ego often at the heading (and speed) of one of them, so
    the relative displacement often lies along that box's axis, or vanishes."""
    others = draw(st.lists(row, min_size=1, max_size=4))
    ego = list(draw(row))
    k = draw(st.integers(0, len(others) - 1))
    mode = draw(st.sampled_from(["free", "same heading", "same velocity", "opposite"]))
    if mode != "free":
        ego[2] = others[k][2] + (math.pi if mode == "opposite" else 0.0)
    if mode == "same velocity":
        ego[5] = others[k][5]
    return others, tuple(ego)


# --- aligned footprint ------------------------------------------------------------------------


@settings(max_examples=200, **SETTINGS)
@given(scene=scene(), margin=margin, horizon=horizon)
@example(  # passing a stopped ego at equal headings: the sweep runs along the long sides
    scene=([(10.0, 0.0, 0.0, 5.0, 2.0, 10.0)], (0.0, 0.0, 0.0, 5.0, 2.0, 0.0)),
    margin=0.3,
    horizon=1.0,
)
def test_aligned_rings_are_the_swept_aligned_rectangle(scene, margin, horizon) -> None:
    others, ego = scene
    vertices = cspace_vertices(boxes(others), boxes([ego]), margin, horizon, "aligned")
    assert vertices.shape == (len(others), 6 if horizon > 0 else 4, 2)
    rectangles = cspace_vertices(boxes(others), boxes([ego]), margin, 0.0, "aligned")
    for i, other in enumerate(others):
        rectangle = reference_aligned_rectangle(other, ego, margin)
        assert_same_polygon(Polygon(rectangles[i]), rectangle)
        shift = displacement(other, ego, horizon)
        expected = swept_hull(np.asarray(rectangle.exterior.coords)[:-1], shift)
        # the raw ring is a simple polygon (no repair needed), the brief's construction too
        assert_same_polygon(Polygon(vertices[i]), expected)
        assert_same_polygon(Polygon(vertices[i]), swept_hull(rectangles[i], shift))


# --- exact footprint --------------------------------------------------------------------------


@settings(max_examples=200, **SETTINGS)
@given(scene=scene(), margin=margin, horizon=horizon)
def test_exact_rings_are_the_swept_minkowski_sum(scene, margin, horizon) -> None:
    others, ego = scene
    vertices = cspace_vertices(boxes(others), boxes([ego]), margin, horizon, "exact")
    assert vertices.shape == (len(others), 10 if horizon > 0 else 8, 2)
    present = cspace_vertices(boxes(others), boxes([ego]), margin, 0.0, "exact")
    polygons = polygons_from_vertices(vertices)
    for i, other in enumerate(others):
        assert_same_polygon(polygons_from_vertices(present[i : i + 1])[0],
                            reference_exact(other, ego, margin))  # fmt: skip
        shift = displacement(other, ego, horizon)
        expected = swept_hull(present[i], shift)
        assert_same_polygon(polygons[i], expected)
        # every ring vertex is a corner of the hull (the ring is the hull, repeats aside)
        assert_same_polygon(MultiPoint(vertices[i]).convex_hull, expected)
        if horizon == 0:
            assert_same_polygon(Polygon(vertices[i]), expected)


@settings(max_examples=200, **SETTINGS)
@given(scene=scene(), margin=margin, horizon=horizon)
def test_cspace_polygons_are_the_polygons_of_the_vertices(scene, margin, horizon) -> None:
    others, ego = scene
    for footprint in ("exact", "aligned"):
        args = (boxes(others), boxes([ego]), margin, horizon, footprint)
        polygons = cspace_polygons(*args)
        from_vertices = polygons_from_vertices(cspace_vertices(*args))
        assert len(polygons) == len(from_vertices) == len(others)
        for got, expected in zip(polygons, from_vertices, strict=True):
            assert got.equals_exact(expected, tolerance=0.0), (got.wkt, expected.wkt)


# --- the half-planes of the rings --------------------------------------------------------------

#: Two cars with the same heading and speed (no relative motion), 1 s horizon.
PLATOON = ([(0.0, 0.0, math.pi, 5.0, 2.0, 5.0)], (0.0, 0.0, math.pi, 5.0, 2.0, 5.0))


@settings(max_examples=200, **SETTINGS)
@given(
    scene=scene(), margin=margin, horizon=horizon, footprint=st.sampled_from(["exact", "aligned"])
)
@example(scene=PLATOON, margin=0.0, horizon=1.0, footprint="exact")
def test_half_planes_of_the_rings_are_the_same_polygons(scene, margin, horizon, footprint) -> None:
    """:func:`cspace_vertices` rings are meant for :func:`esovg_drive.convex.half_planes`."""
    others, ego = scene
    vertices = cspace_vertices(boxes(others), boxes([ego]), margin, horizon, footprint)
    polygons = [
        swept_hull(
            cspace_vertices(boxes([o]), boxes([ego]), margin, 0.0, footprint)[0],
            displacement(o, ego, horizon),
        )
        for o in others
    ]
    assert_half_planes_agree(vertices, polygons)


# --- displacements along the box's axes, in every quadrant -------------------------------------

EGO_SIZE = (4.0, 1.8)
AXIS_CASES = {
    # (other heading, other speed, ego heading, ego speed): the displacement in the other
    # box's frame
    "no displacement, both stopped": (0.0, 0.0, 0.7, 0.0),
    "no displacement, same velocity": (0.0, 12.0, 0.0, 12.0),
    "along +x, same heading": (0.0, 15.0, 0.0, 5.0),
    "along -x, same heading": (0.0, 5.0, 0.0, 15.0),
    "along +x, ego stopped": (0.0, 8.0, 1.0, 0.0),
    "along -x, opposite heading": (0.0, 0.0, 0.0, 8.0),
    "along +y, ego backwards": (0.0, 0.0, -math.pi / 2, 6.0),
    "along -y, ego sideways": (0.0, 0.0, math.pi / 2, 6.0),
    "quadrant ++": (0.0, 0.0, -3 * math.pi / 4, 6.0),
    "quadrant -+": (0.0, 0.0, -math.pi / 4, 6.0),
    "quadrant --": (0.0, 0.0, math.pi / 4, 6.0),
    "quadrant +-": (0.0, 0.0, 3 * math.pi / 4, 6.0),
    "along the heading, turned box": (math.pi / 2, 15.0, math.pi / 2, 5.0),
    "against the heading, turned box": (math.pi, 5.0, math.pi, 15.0),
    "along the heading, box at -pi/2": (-math.pi / 2, 15.0, -math.pi / 2, 5.0),
}


@pytest.mark.parametrize("footprint", ["aligned", "exact"])
@pytest.mark.parametrize("horizon", [0.0, 1.5])
@pytest.mark.parametrize("case", list(AXIS_CASES), ids=list(AXIS_CASES))
def test_displacement_along_the_axes(case: str, horizon: float, footprint: str) -> None:
    oh, ov, eh, ev = AXIS_CASES[case]
    other = (3.0, -2.0, oh, 5.0, 2.0, ov)
    ego = (0.0, 0.0, eh, *EGO_SIZE, ev)
    shift = displacement(other, ego, horizon)
    vertices = cspace_vertices(boxes([other]), boxes([ego]), 0.25, horizon, footprint)
    if footprint == "aligned":
        base = np.asarray(reference_aligned_rectangle(other, ego, 0.25).exterior.coords)[:-1]
        assert_same_polygon(Polygon(vertices[0]), swept_hull(base, shift))
    else:
        base = np.asarray(reference_exact(other, ego, 0.25).exterior.coords)[:-1]
        assert_same_polygon(polygons_from_vertices(vertices)[0], swept_hull(base, shift))
    (polygon,) = cspace_polygons(boxes([other]), boxes([ego]), 0.25, horizon, footprint)
    assert_same_polygon(polygon, swept_hull(base, shift))


@pytest.mark.parametrize("footprint", ["aligned", "exact"])
@pytest.mark.parametrize("case", list(AXIS_CASES), ids=list(AXIS_CASES))
def test_half_planes_along_the_axes(case: str, footprint: str) -> None:
    oh, ov, eh, ev = AXIS_CASES[case]
    other = (3.0, -2.0, oh, 5.0, 2.0, ov)
    ego = (0.0, 0.0, eh, *EGO_SIZE, ev)
    vertices = cspace_vertices(boxes([other]), boxes([ego]), 0.25, 1.5, footprint)
    assert_half_planes_agree(vertices, polygons_from_vertices(vertices))


def test_aligned_sweep_by_hand() -> None:
    # other 5 x 2 at the origin facing +x at 10 m/s, ego 3 x 1 facing +x stopped, 1 s: the
    # 8 x 3 rectangle stretched 10 m forward
    vertices = cspace_vertices(boxes([(0, 0, 0.0, 5, 2, 10.0)]), boxes([(0, 0, 0.0, 3, 1, 0)]),
                               0.0, 1.0, "aligned")  # fmt: skip
    assert_same_polygon(Polygon(vertices[0]), box(-4.0, -1.5, 14.0, 1.5))


# --- polygons_from_vertices -------------------------------------------------------------------


def test_polygons_from_vertices_repairs_an_invalid_ring_with_its_hull() -> None:
    # up the right side to the top corner, back down half-way, then to the top left:
    # a self-overlapping ring whose hull is the 2 x 2 square
    ring = np.array([[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [2.0, 1.0], [0.0, 2.0]]])
    raw = Polygon(ring[0])
    assert not raw.is_valid
    (checked,) = polygons_from_vertices(ring)
    assert_same_polygon(checked, box(0, 0, 2, 2))
    (unchecked,) = polygons_from_vertices(ring, check=False)
    assert unchecked.equals_exact(raw, tolerance=0.0)
    assert not unchecked.is_valid


def test_polygons_from_vertices_keeps_valid_rings_and_their_order() -> None:
    rings = np.array([
        [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        [[5.0, 5.0], [5.0, 7.0], [3.0, 7.0], [3.0, 5.0]],
    ])  # fmt: skip
    for check in (True, False):
        polygons = polygons_from_vertices(rings, check=check)
        assert len(polygons) == 2
        for polygon, ring in zip(polygons, rings, strict=True):
            assert polygon.equals_exact(Polygon(ring), tolerance=0.0)


def test_polygons_from_vertices_of_nothing_is_empty() -> None:
    assert polygons_from_vertices(np.zeros((0, 4, 2))) == []
    assert polygons_from_vertices(np.zeros((0, 4, 2)), check=False) == []
    empty = Boxes(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    ego = boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 10.0)])
    for footprint in ("exact", "aligned"):
        assert cspace_vertices(empty, ego, 0.3, 1.0, footprint).shape[0] == 0
        assert cspace_polygons(empty, ego, 0.3, 1.0, footprint) == []


@pytest.mark.parametrize("footprint", ["round", ""])
def test_cspace_vertices_rejects_an_unknown_footprint(footprint: str) -> None:
    with pytest.raises(ValueError, match=r"^footprint\b"):
        cspace_vertices(boxes([(10, 0, 0, 5, 2, 0)]), boxes([(0, 0, 0, 5, 2, 0)]),
                        footprint=footprint)  # fmt: skip
