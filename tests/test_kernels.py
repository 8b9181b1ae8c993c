"""The compiled filters (Numba) give exactly what the numpy tests give, on inputs built
to land on rounding; and they decide the common cases themselves.

Each comparison runs the same call twice, with the filters on and inside
``jit_disabled()``: the (segment, edge) pairs that block and the segments that run along
an edge, every field of a point location (order included), the node pairs kept as
tangent, and whole plans. The scenes are those of ``test_exact.py`` (float points of
edges, vertices a few ulps off a line, shared edges, offsets of 1e6) and hand-made
polygons that touch themselves, where the filters must hand the case back.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon, box
from test_exact import SETTINGS, contacts, scenes

from esovg_drive import kernels, prepare
from esovg_drive.freespace import FreeSpace
from esovg_drive.graph import _REGION_GRAPHS, new_pairs
from esovg_drive.jit import jit_disabled, jit_enabled, warm_up
from esovg_drive.location import locate_points
from esovg_drive.visibility import blocking_pairs, segments_blocked

PINCHED = [
    # a hole whose vertex touches the outline, and a hole sharing an outline vertex
    (Polygon(box(3, 3, 7, 7).exterior.coords, [[(4, 3), (6, 4), (4, 5)]]), None),
    (Polygon(box(3, 3, 7, 7).exterior.coords, [[(3, 3), (5, 4), (4, 5)]]), None),
    # a region of two boxes meeting at a corner, an obstacle at the pinch
    (box(0, 1, 1, 2), MultiPolygon([box(0, 0, 1, 1), box(1, 1, 2, 2)])),
    # a region with a hole, an obstacle flush with its edge
    (box(4, 0, 5, 1), Polygon(box(0, 0, 10, 10).exterior.coords,
                              [box(4.5, 4.5, 5.5, 5.5).exterior.coords])),
]  # fmt: skip


def test_filters_are_on_with_numba() -> None:
    """With Numba installed (the test extra has it), the filters run unless turned off;
    this module imports them, so without Numba it fails rather than skips."""
    assert jit_enabled()
    with jit_disabled():
        assert not jit_enabled()
    assert jit_enabled()


def _points(start, goal, rings) -> np.ndarray:
    """The ends, every ring vertex and the float midpoint of every edge (on it or an ulp
    off): the points where the tests take their exact branches."""
    mid = (rings.vertex + rings.vertex[rings.next_index]) / 2
    pts = np.vstack([[start, goal], rings.vertex, mid])
    return pts[np.unique(pts, axis=0, return_index=True)[1]]


def _segments(pts: np.ndarray, picks: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    pairs = [(a % len(pts), b % len(pts)) for a, b in picks]
    pairs = [(a, b) for a, b in pairs if a != b]
    i = np.array([a for a, _ in pairs], dtype=np.intp)
    j = np.array([b for _, b in pairs], dtype=np.intp)
    return pts[i], pts[j]


def _blocking_both(p, q, rings):
    on = blocking_pairs(p, q, rings)
    with jit_disabled():
        off = blocking_pairs(p, q, rings)
    return on, off


def _check_blocking(p, q, rings) -> None:
    (seg_on, edge_on, along_on), (seg_off, edge_off, along_off) = _blocking_both(p, q, rings)
    np.testing.assert_array_equal(seg_on, seg_off)  # the same pairs, in the same order
    np.testing.assert_array_equal(edge_on, edge_off)
    np.testing.assert_array_equal(along_on, along_off)
    # asked only whether each is blocked: the same segments, and along where free
    seg_any, edge_any, along_any = blocking_pairs(p, q, rings, any_block=True)
    assert set(seg_any.tolist()) == set(seg_off.tolist())
    assert set(zip(seg_any.tolist(), edge_any.tolist(), strict=True)) <= set(
        zip(seg_off.tolist(), edge_off.tolist(), strict=True)
    )
    free = np.ones(len(p), dtype=bool)
    free[seg_off] = False
    np.testing.assert_array_equal(along_any[free], along_off[free])


def _check_location(xy, rings, has_region, own=None) -> None:
    on = locate_points(xy, rings, has_region, own)
    with jit_disabled():
        off = locate_points(xy, rings, has_region, own)
    for name in ("inside_point", "inside_owner", "outside_region", "contact_point",
                 "contact_edge", "contact_vertex"):  # fmt: skip
        np.testing.assert_array_equal(getattr(on, name), getattr(off, name), err_msg=name)


def _check_scene(start, goal, obstacles, region, picks) -> None:
    rings = FreeSpace(list(obstacles), region).rings
    pts = _points(start, goal, rings)
    p, q = _segments(pts, picks)
    _check_blocking(p, q, rings)
    # every segment from a ring vertex to every other one: the graph's own pairs
    verts = rings.vertex
    i, j = np.triu_indices(len(verts), 1)
    keep = np.any(verts[i] != verts[j], axis=1)
    _check_blocking(verts[i][keep], verts[j][keep], rings)
    _check_location(pts, rings, region is not None)
    _check_location(verts, rings, region is not None, own=rings.owner)


picks = st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 10_000)), max_size=60)


@settings(max_examples=150, **SETTINGS)
@given(scene=scenes(), picks=picks)
def test_filters_match_numpy_on_rounding_scenes(scene, picks) -> None:
    start, goal, obstacles, region, _ = scene
    _check_scene(start, goal, obstacles, region, picks)


@settings(max_examples=150, **SETTINGS)
@given(scene=contacts(), picks=picks)
def test_filters_match_numpy_at_contacts(scene, picks) -> None:
    start, goal, obstacles, region, _ = scene
    _check_scene(start, goal, obstacles, region, picks)


@pytest.mark.parametrize(("obstacle", "region"), PINCHED)
def test_filters_match_numpy_where_boundaries_touch(obstacle, region) -> None:
    rings = FreeSpace([obstacle], region).rings
    pts = _points((0.5, 0.5), (9.5, 9.5), rings)
    i, j = np.triu_indices(len(pts), 1)
    _check_blocking(pts[i], pts[j], rings)
    _check_location(pts, rings, region is not None)
    _check_location(rings.vertex, rings, region is not None, own=rings.owner)


def test_union_along_edges_on_both_sides_is_the_same_with_the_filters() -> None:
    """Edges along both sides of a segment, one of a polygon that touches itself on the
    line: the union test must meet the covering edges in the same order either way, so
    that the same obstacles are reported as blocking (a review found they were not)."""
    obstacles = [MultiPolygon([box(0, -1, 1, 0), box(1, 0, 2, 1)]), box(0, 0, 3, 1),
                 box(0, -1, 3, 0)]  # fmt: skip
    space = FreeSpace(obstacles, None)
    p, q = np.array([[-1.0, 0.0]]), np.array([[4.0, 0.0]])
    _check_blocking(p, q, space.rings)
    path = np.vstack([p, q])
    none = np.zeros(3, dtype=bool)
    on = space.path_blockers(path, none, first_only=False)
    with jit_disabled():
        off = FreeSpace(obstacles, None).path_blockers(path, none, first_only=False)
    np.testing.assert_array_equal(on, off)


@st.composite
def extreme_scenes(draw):
    """The rounding scenes moved to magnitudes where the expansions are out of range or
    the products overflow (1e300, 1e-300, a 1e15 offset): the filters must hand those
    back, not decide them wrongly."""
    start, goal, obstacles, region, _ = draw(scenes(large=False))
    scale = draw(st.sampled_from([1e-300, 1e-160, 1e150, 1e300]))
    shift = draw(st.sampled_from([0.0, 1e15]))

    def move(g):
        return affinity.translate(affinity.scale(g, scale, scale, origin=(0, 0)), shift, shift)

    obstacles = [move(o) for o in obstacles]
    region = None if region is None else move(region)
    if not all(o.is_valid and o.area > 0 for o in obstacles):
        return draw(scenes(large=False))
    pts = [(x * scale + shift, y * scale + shift) for x, y in (start, goal)]
    return pts[0], pts[1], obstacles, region, []


@settings(max_examples=100, **SETTINGS)
@given(scene=extreme_scenes(), picks=picks)
def test_filters_match_numpy_at_extreme_magnitudes(scene, picks) -> None:
    start, goal, obstacles, region, _ = scene
    _check_scene(start, goal, obstacles, region, picks)


def test_filters_decide_ordinary_scenes_themselves() -> None:
    """On boxes and triangles at ordinary coordinates the compiled filters decide every
    pair and point: the comparisons above are not met by handing everything back."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        obstacles = [box(x, y, x + w, y + h) for x, y, w, h in rng.uniform(0, 5, (4, 4))]
        obstacles.append(Polygon(rng.uniform(0, 10, (3, 2))).buffer(0))
        rings = FreeSpace(obstacles, box(-1, -1, 11, 11)).rings
        v = rings.vertex
        i, j = np.triu_indices(len(v), 1)
        keep = np.any(v[i] != v[j], axis=1)
        _, _, flags = kernels.segment_edge_filter(v[i][keep], v[j][keep], rings)
        assert not np.any(flags == kernels.UNSURE)
        assert kernels.locate_filter(v, rings, rings.owner, None) is not None
        assert kernels.locate_filter(np.vstack([v, (v + v[rings.next_index]) / 2]), rings,
                                     None, None) is not None


def test_crossing_at_a_pinch_is_left_to_the_exact_tests() -> None:
    """A segment crossing the outline exactly where a hole's vertex touches it goes from
    outside into the hole through that point: free, which only the cones there tell (the
    outline's edge alone looks like a proper crossing)."""
    rings = FreeSpace([PINCHED[0][0]], None).rings
    p, q = np.array([[3.5, 2.25]]), np.array([[4.5, 3.75]])
    assert not segments_blocked(p, q, rings)[0]
    _check_blocking(p, q, rings)
    _, _, flags = kernels.segment_edge_filter(p, q, rings)
    assert not np.any(flags & kernels.BLOCKED)


@settings(max_examples=100, **SETTINGS)
@given(scene=scenes(), kept=st.integers(0, 40), ends=st.booleans())
def test_new_pairs_match_numpy(scene, kept, ends) -> None:
    """The graph's new node pairs (a node from ``kept`` on, or an end) less those certainly
    not tangent: the same pairs in the same order."""
    _, _, obstacles, region, _ = scene
    rings = FreeSpace(list(obstacles), region).rings
    xy = rings.vertex
    tangent = rings.turn > 0
    prev_pt, next_pt = xy[rings.prev_index], xy[rings.next_index]
    on = new_pairs(xy, tangent, prev_pt, next_pt, kept, ends)
    with jit_disabled():
        off = new_pairs(xy, tangent, prev_pt, next_pt, kept, ends)
    np.testing.assert_array_equal(on[0], off[0])
    np.testing.assert_array_equal(on[1], off[1])


@settings(max_examples=80, **SETTINGS)
@given(scene=contacts(), method=st.sampled_from(["vg", "esovg", "esovg-add"]))
def test_plans_are_identical_with_and_without_the_filters(scene, method) -> None:
    start, goal, obstacles, region, _ = scene
    _REGION_GRAPHS.clear()  # each side builds its own region graph
    on = prepare(obstacles, region).plan(start, goal, method)
    _REGION_GRAPHS.clear()
    with jit_disabled():
        off = prepare(obstacles, region).plan(start, goal, method)
    assert on.status == off.status
    assert on.length == off.length
    np.testing.assert_array_equal(on.path, off.path)
    assert (on.n_nodes, on.n_edges, on.widenings) == (off.n_nodes, off.n_edges, off.widenings)


def test_filter_decides_crossings_and_corners_itself() -> None:
    """A proper crossing is decided BLOCKED, a segment leaving a corner outwards clear
    and inwards BLOCKED, a segment along an edge ALONG: none of them left to numpy."""
    rings = FreeSpace([box(0, 0, 2, 2)], None).rings
    p = np.array([[-1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    q = np.array([[3.0, 1.0], [-1.0, -2.0], [1.0, 1.0], [2.0, 0.0]])
    m, _, flags = kernels.segment_edge_filter(p, q, rings)
    assert not np.any(flags == kernels.UNSURE)
    blocked = set(m[(flags & kernels.BLOCKED) > 0].tolist())
    assert blocked == {0, 2}
    assert set(m[(flags & kernels.ALONG) > 0].tolist()) == {3}


def test_filter_locates_points_on_edges_exactly() -> None:
    """A point inside an edge is a contact (not at a vertex), a point at a vertex a
    vertex contact, one inside the box inside it: as the numpy tests find."""
    rings = FreeSpace([box(0, 0, 2, 2)], None).rings
    xy = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0], [3.0, 1.0]])
    found = kernels.locate_filter(xy, rings, None, None)
    assert found is not None
    con_p, _, con_v, _, ins_p, ins_o = found
    assert con_p.tolist() == [0, 1] and con_v.tolist() == [False, True]
    assert ins_p.tolist() == [2] and ins_o.tolist() == [0]
    _check_location(xy, rings, False)


def test_one_compiled_signature_per_filter() -> None:
    """The callers' arrays always reach a filter with the same types, so a run never
    compiles again after :func:`warm_up`."""
    warm_up()
    scene = prepare([box(1, -1, 3, 2), box(4, 0, 5, 3)], box(-5, -5, 10, 10))
    for goal in [(6, 1), (2, 4), (4.5, -2)]:
        assert scene.plan((0, 0), goal, "vg").found
    for name in ("_filter", "_locate", "_tangent_pairs", "_astar"):
        assert len(getattr(kernels, name).signatures) == 1, name


def test_stale_filter_cache_is_dropped_when_the_exact_signs_change(tmp_path) -> None:
    """Numba's cache of the filters ignores changes to the expansion file they inline: the
    switch drops it then, and keeps it otherwise."""
    from esovg_drive.jit import _drop_stale_cache

    expansion, kernel_file = tmp_path / "expansion.py", tmp_path / "kernels.py"
    expansion.write_text("v1")
    kernel_file.write_text("")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    entry = cache / "kernels._filter-1.py311.nbi"
    other = cache / "expansion.cross-1.py311.nbi"
    for f in (entry, other):
        f.write_text("")
    _drop_stale_cache(expansion, kernel_file)  # no stamp yet: dropped
    assert not entry.exists() and other.exists()
    entry.write_text("")
    _drop_stale_cache(expansion, kernel_file)  # unchanged: kept
    assert entry.exists()
    expansion.write_text("v2")
    _drop_stale_cache(expansion, kernel_file)  # changed: dropped
    assert not entry.exists() and other.exists()
