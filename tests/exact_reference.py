"""An exact brute-force shortest-path oracle among polygons (imports nothing from esovg_drive).

Every input coordinate is a double; a scene scales all of them (obstacle and region rings
and the points it is asked about) by one power of two into Python integers, exactly, and
decides every predicate with integer arithmetic. Shapely only hands over the rings (their
coordinates come back bit-exact); no GEOS predicate decides anything.

Semantics (the planner's promise). Obstacles are closed polygons, the optional region is a
closed set, and the forbidden set is ``F = int(union of obstacles  ∪  closure(complement of
region))``. A path may touch vertices, run along edges and pass a point where two obstacles
meet corner to corner, but not a zero-width gap (a shared edge, an obstacle flush with the
region's edge).

- A point is in ``F`` when it is strictly inside an obstacle or strictly outside the region;
  on boundaries only, when the closed sets through it cover every direction: the edge
  directions at the point are sorted by angle (exactly) and one direction strictly inside
  each sector between consecutive ones is tested against every obstacle's and the region's
  local cone.
- A segment p-q (p, q not in F) is free when no sub-interval between consecutive meeting
  points with ring edges (crossings, vertices on it, ends of collinear overlaps) has its
  midpoint in ``F``; a proper crossing of an obstacle's edge blocks it at once.
- The graph: start, goal and every ring vertex not in ``F``; A* (Euclidean heuristic) with
  float edge lengths; visibility is decided lazily, only for edges that would improve.

``reference_plan(start, goal, obstacles, region)`` returns ``(status, length)`` with the
``PlanStatus`` values as strings; ``ExactScene`` also answers point and segment questions
for checking a planner: ``point_status``, ``segment_free``, ``path_free``,
``segment_meets_obstacles`` (touching counts) and ``segment_in_region``.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Sequence
from fractions import Fraction
from functools import cmp_to_key
from itertools import pairwise

import numpy as np
import shapely

FREE, FORBIDDEN, OUTSIDE = "free", "forbidden", "outside"
_IN, _OUT, _ON = 0, 1, 2


def _float_rings(geom) -> list[list[np.ndarray]]:
    """The polygons (each a list of rings, exterior first) of an obstacle or a region."""
    if isinstance(geom, shapely.Geometry):
        polygons = []
        for part in shapely.get_parts(geom):
            if part.is_empty:
                continue
            if not isinstance(part, shapely.Polygon):
                raise TypeError(f"expected polygons, got {part.geom_type}")
            polygons.append([shapely.get_coordinates(r) for r in shapely.get_rings(part)])
        return polygons
    return [[np.asarray(geom, dtype=np.float64).reshape(-1, 2)]]


def _exponent(x: float) -> int:
    """k such that ``x * 2**k`` is an integer (the smallest such k >= 0)."""
    if not math.isfinite(x):
        raise ValueError(f"coordinates must be finite, got {x}")
    return x.as_integer_ratio()[1].bit_length() - 1


def _cross(ax: int, ay: int, bx: int, by: int) -> int:
    return ax * by - ay * bx


def _half(d: tuple[int, int]) -> int:
    """0 for angles in [0, pi), 1 for [pi, 2 pi)."""
    return 0 if d[1] > 0 or (d[1] == 0 and d[0] > 0) else 1


def _angle_cmp(a: tuple[int, int], b: tuple[int, int]) -> int:
    """Exact comparison of the angles of two nonzero integer vectors in [0, 2 pi)."""
    ha, hb = _half(a), _half(b)
    if ha != hb:
        return ha - hb
    c = _cross(a[0], a[1], b[0], b[1])
    return -1 if c > 0 else (1 if c < 0 else 0)


_ANGLE = cmp_to_key(_angle_cmp)


class _Polygon:
    """One closed polygon (holes allowed) in scaled integer coordinates, rings oriented so
    that its interior lies to the left of every edge."""

    def __init__(self, rings: list[list[tuple[int, int]]]):
        self.rings = []
        for k, ring in enumerate(rings):
            twice_area = sum(_cross(*ring[i], *ring[(i + 1) % len(ring)]) for i in range(len(ring)))
            if twice_area == 0:
                raise ValueError("a ring of zero area")
            if (twice_area > 0) != (k == 0):  # exterior counter-clockwise, holes clockwise
                ring = ring[::-1]
            self.rings.append(ring)
        self.edges = [edge for ring in self.rings for edge in _ring_edges(ring)]
        xs = [x for ring in self.rings for x, _ in ring]
        ys = [y for ring in self.rings for _, y in ring]
        self.bbox = (min(xs), min(ys), max(xs), max(ys))
        # A proper crossing of an edge enters the interior, unless another ring of this
        # polygon passes through the crossing point (rings may touch at points).
        self.rings_apart = not any(
            _on_closed_edge(edge, x, y, 1)
            for i, ring in enumerate(self.rings)
            for j, other in enumerate(self.rings)
            if i != j
            for edge in _ring_edges(other)
            for x, y in ring
        )

    def locate(self, xn: int, yn: int, w: int) -> tuple[int, list[tuple[int, int, bool]]]:
        """Where the point (xn/w, yn/w) is: ``_IN``, ``_OUT`` or ``_ON`` the boundary, and, on
        it, the edge directions leaving the point, each with whether the interior lies just
        counter-clockwise of it."""
        x0, y0, x1, y1 = self.bbox
        if xn < x0 * w or xn > x1 * w or yn < y0 * w or yn > y1 * w:
            return _OUT, []
        inside = False
        incident: list[tuple[int, int, bool]] = []
        for ax, ay, bx, by in self.edges:
            o = (bx - ax) * (yn - ay * w) - (by - ay) * (xn - ax * w)
            if o == 0 and _on_closed_edge((ax, ay, bx, by), xn, yn, w):
                if xn == ax * w and yn == ay * w:
                    incident.append((bx - ax, by - ay, True))
                elif xn == bx * w and yn == by * w:
                    incident.append((ax - bx, ay - by, False))
                else:
                    incident.append((bx - ax, by - ay, True))
                    incident.append((ax - bx, ay - by, False))
            elif (ay * w > yn) != (by * w > yn) and (o > 0) == (by > ay):
                inside = not inside  # the edge crosses the ray to +x
        if incident:
            return _ON, incident
        return (_IN if inside else _OUT), []


def _ring_edges(ring: list[tuple[int, int]]) -> list[tuple[int, int, int, int]]:
    return [(*ring[i], *ring[(i + 1) % len(ring)]) for i in range(len(ring))]


def _on_closed_edge(edge: tuple[int, int, int, int], xn: int, yn: int, w: int) -> bool:
    """Whether (xn/w, yn/w) lies on the closed segment ``edge``."""
    ax, ay, bx, by = edge
    if (bx - ax) * (yn - ay * w) != (by - ay) * (xn - ax * w):
        return False
    return min(ax, bx) * w <= xn <= max(ax, bx) * w and min(ay, by) * w <= yn <= max(ay, by) * w


def _inside_cone(incident: list[tuple[int, int, bool]], t: tuple[int, int]) -> bool:
    """Whether direction ``t`` (parallel to none of ``incident``) points into the polygon:
    the nearest edge direction clockwise of ``t`` says on which side its sector lies."""
    before = [d for d in incident if _angle_cmp((d[0], d[1]), t) < 0]
    nearest = max(before or incident, key=lambda d: _ANGLE((d[0], d[1])))
    return nearest[2]


def _sector_directions(dirs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """One direction strictly inside each sector between angularly consecutive ``dirs``."""
    dirs = sorted(set(dirs), key=_ANGLE)
    unique = [d for k, d in enumerate(dirs) if k == 0 or _angle_cmp(dirs[k - 1], d) != 0]
    if len(unique) == 1:
        return [(-unique[0][0], -unique[0][1])]
    out = []
    for k, (ax, ay) in enumerate(unique):
        bx, by = unique[(k + 1) % len(unique)]
        c = _cross(ax, ay, bx, by)
        if c > 0:  # the sector from a to b counter-clockwise is less than a half-turn
            t = (ax + bx, ay + by)
            assert _cross(ax, ay, *t) > 0 and _cross(*t, bx, by) > 0
        elif c < 0:  # more than a half-turn
            t = (-(ax + bx), -(ay + by))
            assert not (_cross(bx, by, *t) >= 0 and _cross(*t, ax, ay) >= 0)
        else:  # exactly a half-turn (b = -a)
            t = (-ay, ax)
            assert _cross(ax, ay, *t) > 0
        out.append(t)
    return out


class ExactScene:
    """Obstacles and a region in exact scaled integer coordinates.

    ``points``: every further coordinate pair the scene will be asked about (start, goal,
    path vertices); they fix, with the rings, the common power-of-two scale.
    """

    def __init__(self, obstacles: Sequence, region=None, points: Iterable = ()):
        obstacle_rings = [p for o in obstacles for p in _float_rings(o)]
        region_rings = [] if region is None else _float_rings(region)
        points = [tuple(map(float, p)) for p in points]
        coords = [
            float(v)
            for polys in (obstacle_rings, region_rings)
            for poly in polys
            for ring in poly
            for v in ring.ravel().tolist()
        ]
        coords += [v for p in points for v in p]
        self.shift = max((_exponent(v) for v in coords), default=0)
        self.obstacles = [self._polygon(p) for p in obstacle_rings]
        self.region = None if region is None else [self._polygon(p) for p in region_rings]
        self._polygons = self.obstacles + (self.region or [])
        # the region has one polygon with rings apart: its outline crossed is left behind
        single_region = self.region is not None and len(self.region) == 1
        self._blocking_crossing = [p.rings_apart for p in self.obstacles] + [
            single_region and p.rings_apart for p in self.region or []
        ]
        self._edges = [(edge, k) for k, poly in enumerate(self._polygons) for edge in poly.edges]
        # float bounding boxes of the edges, for a prefilter: the ring coordinates are
        # doubles, so these boxes and comparisons with them are exact
        boxes = [
            [min(ax, bx), min(ay, by), max(ax, bx), max(ay, by)]
            for (ax, ay, bx, by), _ in self._edges
        ]
        self._boxes = np.array([[self.to_float(v) for v in b] for b in boxes]).reshape(-1, 4)

    # --- coordinates ----------------------------------------------------------------------

    def to_int(self, x: float, y: float) -> tuple[int, int]:
        """The exact scaled integer coordinates of a double point."""
        out = []
        for v in (float(x), float(y)):
            num, den = v.as_integer_ratio()
            scaled, rest = divmod(num << self.shift, den)
            if rest:
                raise ValueError(f"{v!r} was not registered with the scene (finer than its scale)")
            out.append(scaled)
        return out[0], out[1]

    def to_float(self, v: int) -> float:
        """The double that a scaled integer coordinate came from (exact)."""
        return v / (1 << self.shift)  # int true division rounds correctly: exact here

    def _polygon(self, rings: list[np.ndarray]) -> _Polygon:
        out = []
        for ring in rings:
            pts = [self.to_int(x, y) for x, y in ring.tolist()]
            clean = [p for k, p in enumerate(pts) if p != pts[k - 1]] if len(pts) > 1 else pts
            out.append(clean)
        return _Polygon(out)

    # --- points ---------------------------------------------------------------------------

    def _region_cones(self, xn: int, yn: int, w: int) -> list | str | None:
        """``OUTSIDE`` the closed region, ``None`` strictly inside it (or no region), else
        the local cones of the region's polygons whose boundary holds the point."""
        if self.region is None:
            return None
        cones = []
        for poly in self.region:
            where, incident = poly.locate(xn, yn, w)
            if where == _IN:
                return None
            if where == _ON:
                cones.append(incident)
        return cones or OUTSIDE

    def _status(self, xn: int, yn: int, w: int = 1) -> str:
        """``OUTSIDE`` the closed region, else ``FORBIDDEN`` (in F) or ``FREE``."""
        region_cones = self._region_cones(xn, yn, w)
        if region_cones == OUTSIDE:
            return OUTSIDE
        cones = []
        for poly in self.obstacles:
            where, incident = poly.locate(xn, yn, w)
            if where == _IN:
                return FORBIDDEN
            if where == _ON:
                cones.append(incident)
        if not cones and not region_cones:
            return FREE
        dirs = [(d[0], d[1]) for inc in cones + (region_cones or []) for d in inc]
        for t in _sector_directions(dirs):
            covered = any(_inside_cone(inc, t) for inc in cones) or (
                region_cones is not None and not any(_inside_cone(inc, t) for inc in region_cones)
            )
            if not covered:
                return FREE
        return FORBIDDEN

    def point_status(self, p: Sequence[float]) -> str:
        """``"free"``, ``"forbidden"`` (in F) or ``"outside"`` (strictly outside the region)."""
        return self._status(*self.to_int(*p))

    # --- segments -------------------------------------------------------------------------

    def _cuts(self, fp, fq, stop_at_crossing: bool) -> tuple[list[Fraction], set[int]] | None:
        """The parameters t in [0, 1] (0 and 1 included, sorted) where the segment between
        the double points ``fp``, ``fq`` meets ring edges, and the indices of the polygons
        whose edges it meets; ``None`` when ``stop_at_crossing`` and it crosses an edge of an
        obstacle (or of a one-polygon region) inside both, which enters the forbidden set."""
        (px, py), (qx, qy) = self.to_int(*fp), self.to_int(*fq)
        dx, dy = qx - px, qy - py
        lo_x, hi_x = min(fp[0], fq[0]), max(fp[0], fq[0])
        lo_y, hi_y = min(fp[1], fq[1]), max(fp[1], fq[1])
        b = self._boxes  # an exact prefilter: the boxes and points are the input doubles
        near = np.flatnonzero(
            (b[:, 0] <= hi_x) & (b[:, 2] >= lo_x) & (b[:, 1] <= hi_y) & (b[:, 3] >= lo_y)
        )
        ts = {Fraction(0), Fraction(1)}
        met: set[int] = set()
        dd = dx * dx + dy * dy
        for i in near.tolist():
            (ax, ay, bx, by), k = self._edges[i]
            ex, ey = bx - ax, by - ay
            apx, apy = ax - px, ay - py
            denom = _cross(dx, dy, ex, ey)
            if denom:
                tn, sn = _cross(apx, apy, ex, ey), _cross(apx, apy, dx, dy)
                if denom < 0:
                    tn, sn, denom = -tn, -sn, -denom
                if 0 <= tn <= denom and 0 <= sn <= denom:
                    crossing = 0 < tn < denom and 0 < sn < denom
                    if crossing and stop_at_crossing and self._blocking_crossing[k]:
                        return None  # one side of the crossing is forbidden
                    ts.add(Fraction(tn, denom))
                    met.add(k)
            elif _cross(apx, apy, dx, dy) == 0:  # collinear: the overlap's ends
                for vx, vy in ((apx, apy), (bx - px, by - py)):
                    tv = vx * dx + vy * dy
                    if 0 <= tv <= dd:
                        ts.add(Fraction(tv, dd))
                        met.add(k)
                if (apx * dx + apy * dy < 0) != ((bx - px) * dx + (by - py) * dy < 0):
                    met.add(k)  # the edge covers the whole segment
        return sorted(ts), met

    def _midpoints(self, fp, fq, cuts: list[Fraction]):
        """The midpoints of the sub-intervals between consecutive ``cuts``, homogeneous."""
        (px, py), (qx, qy) = self.to_int(*fp), self.to_int(*fq)
        for t0, t1 in pairwise(cuts):
            mid = (t0 + t1) / 2
            n, w = mid.numerator, mid.denominator
            yield px * w + n * (qx - px), py * w + n * (qy - py), w

    def _segment_free(self, fp, fq) -> bool:
        """Whether the segment between the double points fp and fq (both not in F) avoids F."""
        if fp == fq:
            return True
        found = self._cuts(fp, fq, stop_at_crossing=True)
        return found is not None and all(
            self._status(*m) == FREE for m in self._midpoints(fp, fq, found[0])
        )

    def segment_free(self, p: Sequence[float], q: Sequence[float]) -> bool:
        """Whether the closed segment p-q avoids F (and stays in the region)."""
        fp, fq = tuple(map(float, p)), tuple(map(float, q))
        if self.point_status(fp) != FREE or self.point_status(fq) != FREE:
            return False
        return self._segment_free(fp, fq)

    def path_free(self, path: Sequence[Sequence[float]]) -> bool:
        """Whether every vertex and segment of a polyline avoids F."""
        pts = [tuple(map(float, v)) for v in path]
        if not pts or any(self.point_status(v) != FREE for v in pts):
            return False
        return all(self._segment_free(a, b) for a, b in pairwise(pts))

    def segment_meets_obstacles(self, p: Sequence[float], q: Sequence[float]) -> bool:
        """Whether the closed segment p-q meets some closed obstacle (touching counts)."""
        fp, fq = tuple(map(float, p)), tuple(map(float, q))
        _, met = self._cuts(fp, fq, stop_at_crossing=False)
        if any(k < len(self.obstacles) for k in met):
            return True  # it meets an obstacle's boundary
        xn, yn = self.to_int(*fp)  # no boundary met: inside an obstacle entirely, or outside
        return any(poly.locate(xn, yn, 1)[0] == _IN for poly in self.obstacles)

    def segment_in_region(self, p: Sequence[float], q: Sequence[float]) -> bool:
        """Whether the closed region covers the closed segment p-q (no region: True)."""
        fp, fq = tuple(map(float, p)), tuple(map(float, q))
        ends = [(*self.to_int(*v), 1) for v in (fp, fq)]
        cuts, _ = self._cuts(fp, fq, stop_at_crossing=False)
        middles = list(self._midpoints(fp, fq, cuts)) if fp != fq else []
        return all(self._region_cones(*m) != OUTSIDE for m in ends + middles)

    # --- shortest path --------------------------------------------------------------------

    def shortest(self, start: Sequence[float], goal: Sequence[float]) -> tuple[str, float]:
        """``(status, length)`` of the shortest path, status as ``PlanStatus`` values."""
        status, length, _ = self.solve(start, goal)
        return status, length

    def solve(
        self, start: Sequence[float], goal: Sequence[float]
    ) -> tuple[str, float, list[tuple[float, float]]]:
        """``(status, length, path)``: :meth:`shortest` with one shortest path (empty when
        there is none)."""
        start, goal = tuple(map(float, start)), tuple(map(float, goal))
        for name, p in (("start", start), ("goal", goal)):
            where = self.point_status(p)
            if where == OUTSIDE:
                return f"{name}_outside_region", math.inf, []
            if where == FORBIDDEN:
                return f"{name}_in_obstacle", math.inf, []
        if start == goal:
            return "found", 0.0, [start, goal]
        nodes = [start, goal]
        seen = {self.to_int(*start), self.to_int(*goal)}
        for poly in self._polygons:
            for ring in poly.rings:
                for v in ring:
                    if v in seen:
                        continue
                    seen.add(v)
                    if self._status(*v) == FREE:
                        node = (self.to_float(v[0]), self.to_float(v[1]))
                        assert self.to_int(*node) == v  # the input double, exactly
                        nodes.append(node)
        # A* with the Euclidean heuristic; an edge's visibility is decided when it improves
        h = [math.dist(v, goal) for v in nodes]
        dist = [math.inf] * len(nodes)
        dist[0] = 0.0
        before = [-1] * len(nodes)
        heap = [(h[0], 0.0, 0)]
        done = [False] * len(nodes)
        while heap:
            _, d, k = heapq.heappop(heap)
            if done[k]:
                continue
            if k == 1:
                path = [goal]
                while k:
                    k = before[k]
                    path.append(nodes[k])
                return "found", d, path[::-1]
            done[k] = True
            for m in range(len(nodes)):
                if done[m]:
                    continue
                dm = d + math.dist(nodes[k], nodes[m])
                if dm < dist[m] and self._segment_free(nodes[k], nodes[m]):
                    dist[m] = dm
                    before[m] = k
                    heapq.heappush(heap, (dm + h[m], dm, m))
        return "no_path", math.inf, []


def reference_plan(
    start: Sequence[float],
    goal: Sequence[float],
    obstacles: Sequence = (),
    region=None,
) -> tuple[str, float]:
    """``(status, shortest length)`` by exact brute force; status as ``PlanStatus`` values."""
    return ExactScene(list(obstacles), region, [start, goal]).shortest(start, goal)
