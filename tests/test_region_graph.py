"""A region's own graph, built once and reused by every plan in it, and the length hint
that first keeps only the corners near the way: both must leave every answer unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, box
from test_exact import scenes
from test_widening import _edges

import esovg_drive.graph as graph_module
from esovg_drive.freespace import FreeSpace, Place
from esovg_drive.graph import VisibilityGraph, region_graph
from esovg_drive.planner import prepare

SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}


def _nodes(graph: VisibilityGraph) -> list[tuple[float, float]]:
    return sorted(map(tuple, graph.xy.tolist()))


@settings(max_examples=300, **SETTINGS)
@given(scenes(), st.lists(st.booleans(), min_size=4, max_size=4), st.data())
def test_a_seeded_graph_equals_a_fresh_one(scene, first, data) -> None:
    # Grown to any subset, at once or in two steps, a graph that starts as the region's own
    # has the nodes and edges of one built from nothing: the region's edges, tested against
    # the region alone, are tested again against the obstacles added.
    start, goal, obstacles, region, _tags = scene
    if region is None:  # a far box with a round hole at obstacle 0 (its corners now covered,
        # now not, as obstacle 0 is considered or not)
        c = obstacles[0].centroid
        region = box(c.x - 1e3, c.y - 1e3, c.x + 1e3, c.y + 1e3).difference(c.buffer(0.4))
    space = FreeSpace(list(obstacles), region)
    if space.place(np.array([start, goal])) != [Place.FREE, Place.FREE]:
        return
    n = len(obstacles)
    m1 = np.array(first[:n])
    m2 = m1 | np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    fresh = VisibilityGraph(space, np.array(start), np.array(goal), seed=False)
    fresh.grow(m2)
    saved = graph_module.ONE_CALL_WORK
    try:
        for work in (0, saved):  # old edges against the new obstacles only, or all in one call
            graph_module.ONE_CALL_WORK = work
            for steps in ([m2], [m1, m2]):
                seeded = VisibilityGraph(space, np.array(start), np.array(goal))
                for mask in steps:
                    seeded.grow(mask)
                assert _edges(seeded) == _edges(fresh)
                assert _nodes(seeded) == _nodes(fresh)
    finally:
        graph_module.ONE_CALL_WORK = saved


def test_the_region_graph_is_built_once_per_region() -> None:
    def make_ring():
        return Point(0, 0).buffer(50.0).difference(Point(0, 0).buffer(40.0))

    ring = make_ring()
    cars = [box(44, -1, 47, 1), box(-47, -1, -44, 1)]
    first = region_graph(FreeSpace(cars[:1], ring))
    again = region_graph(FreeSpace(cars, ring))
    assert first is again  # the same region object: its graph is kept
    assert len(first.vertex) == 64  # the inner circle's corners (the outer's are reflex)
    other = region_graph(FreeSpace(cars, make_ring()))
    assert other is not first  # an equal but new region object is built again
    assert region_graph(FreeSpace(cars, None)) is None


@settings(max_examples=300, **SETTINGS)
@given(scenes(), st.floats(0.05, 3.0), st.sampled_from(["esovg", "esovg-add", "vg"]))
def test_a_length_hint_never_changes_the_answer(scene, scale, method) -> None:
    # Below the shortest length (the corners kept cannot carry it: planned again in full),
    # above it (the corners far off the way are left out), or where no path exists.
    start, goal, obstacles, region, _tags = scene
    prepared = prepare(obstacles, region)
    full = prepared.plan(start, goal, method=method)
    base = full.length if full.found else math.dist(start, goal) + 1.0
    hinted = prepare(obstacles, region).plan(
        start, goal, method=method, length_hint=max(base * scale, 1e-9)
    )
    assert hinted.status == full.status
    assert hinted.length == full.length


def test_a_short_hint_is_planned_again_in_full() -> None:
    # The way under the wall is 2 sqrt(17) + 2 ~ 10.25 long; within a hint of 10.1 lie
    # the wall's lower corners, but the path through them is longer than the hint.
    wall = [box(4, -1, 6, 5)]
    exact = prepare(wall).plan((0, 0), (10, 0), method="vg")
    short = prepare(wall).plan((0, 0), (10, 0), method="vg", length_hint=10.1)
    assert exact.length == pytest.approx(2 * math.sqrt(17) + 2)
    assert short.found and short.length == exact.length
    none = prepare(wall).plan((0, 0), (10, 0), method="vg", length_hint=9.0)
    assert none.found and none.length == exact.length  # no corner within: planned in full


@pytest.mark.parametrize("hint", [0.0, -1.0, math.nan])
def test_a_length_hint_must_be_positive(hint: float) -> None:
    with pytest.raises(ValueError, match="length_hint"):
        prepare([box(4, -1, 6, 1)]).plan((0, 0), (10, 0), length_hint=hint)
