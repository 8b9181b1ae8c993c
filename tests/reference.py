"""Brute-force reference planner used as an oracle: shapely predicates and plain Dijkstra.

It shares no code with the package: every vertex of the free space is a node (no convexity
or tangency reduction) and visibility is decided by GEOS's robust predicates.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon


def _ring_vertices(geom: shapely.Geometry) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for part in getattr(geom, "geoms", [geom]):
        if part.is_empty:
            continue
        for ring in [part.exterior, *part.interiors]:
            out.extend(map(tuple, np.asarray(ring.coords)[:-1]))
    return out


def reference_plan(
    start: Sequence[float],
    goal: Sequence[float],
    obstacles: Sequence[Polygon],
    region: Polygon | None = None,
) -> tuple[str, float]:
    """(status, shortest length) by brute force; status as ``PlanStatus`` values."""
    union = shapely.union_all(list(obstacles)) if obstacles else Polygon()
    s, g = Point(start), Point(goal)
    free_region = region.difference(union) if region is not None and not union.is_empty else region
    for point, name in ((s, "start"), (g, "goal")):
        if region is not None and not region.covers(point):
            return f"{name}_outside_region", math.inf
        if not union.is_empty and union.contains(point):
            return f"{name}_in_obstacle", math.inf
        if free_region is not None and not free_region.covers(point):
            return f"{name}_in_obstacle", math.inf  # in a zero-width gap at the region's edge
    if s.equals(g):
        return "found", 0.0
    if region is not None:
        free = free_region
        vertices = _ring_vertices(free)
    else:
        free = None
        vertices = _ring_vertices(union) if not union.is_empty else []
    nodes = [tuple(map(float, start)), tuple(map(float, goal))]
    nodes += sorted(set(vertices) - set(nodes))

    def visible(a: tuple[float, float], b: tuple[float, float]) -> bool:
        line = LineString([a, b])
        if free is not None:
            return bool(free.covers(line))
        return union.is_empty or not line.relate_pattern(union, "T********")

    dist = {0: 0.0}
    heap = [(0.0, 0)]
    done: set[int] = set()
    while heap:
        d, k = heapq.heappop(heap)
        if k in done:
            continue
        if k == 1:
            return "found", d
        done.add(k)
        for m in range(len(nodes)):
            if m in done or m == k:
                continue
            w = math.dist(nodes[k], nodes[m])
            if d + w < dist.get(m, math.inf) and visible(nodes[k], nodes[m]):
                dist[m] = d + w
                heapq.heappush(heap, (d + w, m))
    return "no_path", math.inf
