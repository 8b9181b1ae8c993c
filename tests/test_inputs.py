"""Input checking: invalid inputs raise ``InvalidInputError`` naming the argument; the
accepted spellings of obstacles, points and numbers give the same plan."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
from shapely.geometry import (
    GeometryCollection,
    LinearRing,
    LineString,
    MultiPoint,
    MultiPolygon,
    Point,
    Polygon,
    box,
)

from esovg_drive import METHODS, InvalidInputError, PlanStatus, plan

NAN, INF = math.nan, math.inf
BOX = box(1, -1, 3, 2)
SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
BOWTIE = [(0, 0), (2, 2), (2, 0), (0, 2)]


def _nan_polygon(coords) -> Polygon:
    """A shapely polygon with non-finite coordinates (shapely warns when building it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Polygon(coords)


GOOD = {"start": (0, 0), "goal": (4, 0), "obstacles": [BOX]}


def _call(**overrides):
    args = {**GOOD, **overrides}
    return plan(args.pop("start"), args.pop("goal"), args.pop("obstacles"), **args)


def _raises(name: str, **overrides) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(name)) as info:
        _call(**overrides)
    assert isinstance(info.value, InvalidInputError)
    # The message names this argument, not a longer one sharing the prefix.
    message = str(info.value)
    assert message[len(name)] in ": ", message


def test_invalid_input_error_is_a_value_error() -> None:
    assert issubclass(InvalidInputError, ValueError)


@pytest.mark.parametrize(
    "value",
    [
        (NAN, 0.0),
        (0.0, INF),
        (-INF, 1.0),
        (0, 0, 0),
        [1.0],
        [[0, 0]],
        5.0,
        None,
        "ab",
        (1j, 0),
        np.zeros((2, 1)),
        (),
    ],
    ids=[
        "nan",
        "inf",
        "-inf",
        "len3",
        "len1",
        "nested",
        "scalar",
        "none",
        "str",
        "complex",
        "col",
        "empty",
    ],
)
@pytest.mark.parametrize("name", ["start", "goal"])
def test_bad_points(name: str, value) -> None:
    _raises(name, **{name: value})


@pytest.mark.parametrize(
    "bad",
    [
        np.array([[0, 0], [1, NAN], [1, 1]]),  # NaN vertex
        [[0, 0], [INF, 0], [1, 1]],  # inf vertex
        _nan_polygon([(0, 0), (NAN, 0), (1, 1)]),  # NaN in a shapely polygon
        _nan_polygon([(0, 0), (INF, 0), (1, 1)]),
        [[0, 0], [1, 1]],  # two vertices
        [[0, 0], [1, 1], [0, 0]],  # closed, two distinct
        [[0, 0], [1, 1], [1, 1], [0, 0]],
        np.zeros((4, 3)),  # (N, 3)
        [[0, 0, 0], [1, 0, 0], [1, 1, 0]],
        np.array([1.0, 2.0, 3.0]),  # 1-D
        [[0, 0], [1, 0, 3], [1, 1]],  # ragged
        None,
        "abc",
        Point(0, 0),  # not polygons
        LineString([(0, 0), (1, 1)]),
        LinearRing(SQUARE),
        MultiPoint([(0, 0), (1, 0), (1, 1)]),
        GeometryCollection([box(0, 0, 1, 1)]),
        Polygon(),  # empty
        Polygon(BOWTIE),  # self-intersecting
        BOWTIE,
        [[0, 0], [1, 0], [2, 0]],  # collinear: zero area
    ],
    ids=[
        "nan",
        "inf",
        "nan-shapely",
        "inf-shapely",
        "2-vertices",
        "2-distinct-closed",
        "2-distinct-repeated",
        "Nx3",
        "Nx3-list",
        "1d",
        "ragged",
        "none",
        "str",
        "point",
        "line",
        "ring",
        "multipoint",
        "collection",
        "empty",
        "bowtie",
        "bowtie-array",
        "collinear",
    ],
)
def test_bad_obstacle_is_named_by_index(bad) -> None:
    _raises("obstacles[1]", obstacles=[BOX, bad])
    _raises("obstacles[0]", obstacles=[bad])
    _raises("obstacles[2]", obstacles=(SQUARE, BOX, bad, BOX))


@pytest.mark.parametrize(
    "value",
    [BOX, Polygon(SQUARE), MultiPolygon([box(0, 0, 1, 1)]), np.array(SQUARE), 5, 2.5, object()],
    ids=["box", "polygon", "multipolygon", "vertex-array", "int", "float", "object"],
)
def test_obstacles_not_a_sequence(value) -> None:
    _raises("obstacles", obstacles=value)


@pytest.mark.parametrize(
    "region",
    [
        _nan_polygon([(-10, -10), (10, NAN), (10, 10)]),
        [[-10, -10], [10, -10], [INF, 10]],
        Polygon([(-10, -10), (10, 10), (10, -10), (-10, 10)]),  # self-intersecting
        [[0, 0], [1, 1], [0, 0]],
        LineString([(0, 0), (1, 1)]),
        Point(0, 0),
        Polygon(),
        np.zeros((4, 3)),
        "region",
    ],
    ids=["nan", "inf", "bowtie", "2-vertices", "line", "point", "empty", "Nx3", "str"],
)
def test_bad_region(region) -> None:
    _raises("region", region=region)


@pytest.mark.parametrize("rho", [0, 0.0, 90, 90.0, -5, 100, NAN, INF, -INF, "20", None, True, [20]])
def test_bad_rho(rho) -> None:
    _raises("rho", rho=rho)


@pytest.mark.parametrize("rho_step", [0, 0.0, -1, -0.5, NAN, INF, "5", None, False])
def test_bad_rho_step(rho_step) -> None:
    _raises("rho_step", rho_step=rho_step)


@pytest.mark.parametrize("method", ["astar", "", "VG", "esovg ", None, 1, ["vg"]])
def test_bad_method(method) -> None:
    _raises("method", method=method)


@pytest.mark.parametrize("rho", [1e-6, 0.5, 20, 45.0, 89.999, np.float32(30), np.int64(10)])
@pytest.mark.parametrize("rho_step", [1e-3, 1, 5.0, 200.0, np.float64(7.5)])
def test_accepted_numbers(rho, rho_step) -> None:
    # box(1,-1,3,2) between (0,0) and (4,0): below it, 2 sqrt2 + 2.
    result = _call(rho=rho, rho_step=rho_step)
    assert result.found
    assert math.isclose(result.length, 2 * math.sqrt(2) + 2, rel_tol=1e-12)


def _signature(result):
    return result.status, round(result.length, 12), result.path.tolist()


def _square_variants():
    ccw = np.array([[1, -1], [3, -1], [3, 2], [1, 2]], dtype=float)
    cw = ccw[::-1]
    return {
        "shapely": BOX,
        "shapely-cw": Polygon(cw),
        "ccw-open": ccw,
        "ccw-closed": np.vstack([ccw, ccw[:1]]),
        "cw-open": cw,
        "cw-closed": np.vstack([cw, cw[:1]]),
        "rotated-start": np.roll(ccw, 2, axis=0),
        "int-array": ccw.astype(int),
        "list-of-tuples": [tuple(p) for p in ccw.tolist()],
        "list-of-lists": cw.tolist(),
        "multipolygon": MultiPolygon([BOX]),
        "repeated-vertex": np.vstack([ccw[:2], ccw[1:]]),
    }


@pytest.mark.parametrize("method", METHODS)
def test_obstacle_spellings_agree(method: str) -> None:
    expected = plan((0, 0), (4, 0), [BOX], method=method)
    assert expected.found
    for name, spelling in _square_variants().items():
        result = plan((0, 0), (4, 0), [spelling], method=method)
        assert _signature(result) == _signature(expected), name
        assert result.total == 1


@pytest.mark.parametrize("method", METHODS)
def test_non_convex_obstacle_spellings_agree(method: str) -> None:
    # A U open to the top; from inside its pocket to below it (see test_cases.py).
    u = np.array([(0, 0), (6, 0), (6, 6), (4, 6), (4, 2), (2, 2), (2, 6), (0, 6)], float)
    spellings = [
        Polygon(u),
        Polygon(u[::-1]),
        u,
        u[::-1],
        np.vstack([u, u[:1]]),
        np.roll(u, 3, axis=0),
    ]
    results = [plan((3, 4), (3, -2), [s], method=method) for s in spellings]
    expected = math.sqrt(5) + 2 + 6 + math.sqrt(13)
    for result in results:
        assert result.found
        assert math.isclose(result.length, expected, rel_tol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_point_spellings_agree(method: str) -> None:
    expected = plan((0, 0), (4, 0), [BOX], method=method)
    for start, goal in [
        ([0, 0], [4, 0]),
        (np.array([0, 0]), np.array([4.0, 0.0])),
        ((np.int64(0), np.float32(0)), (4.0, 0)),
        (np.zeros(2), (4, 0.0)),
    ]:
        assert _signature(plan(start, goal, [BOX], method=method)) == _signature(expected)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "empty",
    [[], (), None, np.zeros((0,)), iter([])],
    ids=["list", "tuple", "none", "array", "iterator"],
)
def test_empty_obstacles(method: str, empty) -> None:
    result = plan((0, 0), (3, 4), empty, method=method)
    assert result.status is PlanStatus.FOUND
    assert result.length == 5.0
    assert result.path.tolist() == [[0.0, 0.0], [3.0, 4.0]]
    assert result.total == 0
    assert result.considered == 0


@pytest.mark.parametrize("method", METHODS)
def test_generator_of_obstacles(method: str) -> None:
    boxes = [box(1, -1, 3, 2), box(5, -3, 6, 3), box(20, 20, 21, 21)]
    expected = plan((0, 0), (8, 0), boxes, method=method)
    result = plan((0, 0), (8, 0), (b for b in boxes), method=method)
    assert result.found
    assert _signature(result) == _signature(expected)
    assert result.total == 3
    assert result.considered_indices.tolist() == expected.considered_indices.tolist()
    mapped = plan(
        (0, 0), (8, 0), map(lambda b: np.asarray(b.exterior.coords), boxes), method=method
    )
    assert _signature(mapped) == _signature(expected)


@pytest.mark.parametrize("method", METHODS)
def test_multipolygon_obstacle_equals_its_parts(method: str) -> None:
    parts = [box(1, -1, 3, 2), box(5, -3, 6, 3)]
    split = plan((0, 0), (8, 0), parts, method=method)
    joined = plan((0, 0), (8, 0), [MultiPolygon(parts)], method=method)
    assert split.found
    assert joined.status is split.status
    assert math.isclose(joined.length, split.length, rel_tol=1e-12)
    assert joined.total == 1


@pytest.mark.parametrize("method", METHODS)
def test_region_spellings_agree(method: str) -> None:
    # U-shaped region: bend at its reflex vertices (3, 3), (7, 3): 2 sqrt40 + 4.
    u = np.array([(0, 0), (10, 0), (10, 10), (7, 10), (7, 3), (3, 3), (3, 10), (0, 10)], float)
    expected = 2 * math.sqrt(40) + 4
    for region in (Polygon(u), Polygon(u[::-1]), u, u[::-1].tolist(), MultiPolygon([Polygon(u)])):
        result = plan((1, 9), (9, 9), [], method=method, region=region)
        assert result.found
        assert math.isclose(result.length, expected, rel_tol=1e-12)


def test_inputs_are_not_modified() -> None:
    vertices = np.array([[1, -1], [3, -1], [3, 2], [1, 2]], dtype=float)
    before = vertices.copy()
    start = np.array([0.0, 0.0])
    obstacles = [vertices]
    plan(start, (4, 0), obstacles)
    assert np.array_equal(vertices, before)
    assert np.array_equal(start, [0.0, 0.0])
    assert len(obstacles) == 1
    assert obstacles[0] is vertices
