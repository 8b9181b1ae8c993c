"""Local cones at a point: which directions enter a polygon, and what a union covers.

A direction is a pair ``(frm, to)`` of input points, meaning ``to - frm``, so that every
comparison of directions is an exact predicate on input coordinates. A polygon's boundary
features through a point (a ring vertex there, or an edge with the point inside it) are
cones ``(out, back)``: the polygon's interior lies counter-clockwise from ``out`` to ``back``.
"""

from __future__ import annotations

import functools

import numpy as np

from esovg_drive.geometry import FloatArray
from esovg_drive.predicates import cross_sign_scalar, dot_sign_scalar, orient
from esovg_drive.rings import Rings

Point = tuple[float, float]


def as_point(xy: FloatArray) -> Point:
    """A plain float pair from an array row."""
    return (float(xy[0]), float(xy[1]))


Direction = tuple[Point, Point]


def _cross(d1: Direction, d2: Direction) -> int:
    return cross_sign_scalar(d1[0], d1[1], d2[0], d2[1])


def _half(ref: Direction, d: Direction) -> int:
    """0 when ``d`` lies at an angle in [0, pi) counter-clockwise from ``ref``, else 1."""
    c = _cross(ref, d)
    if c:
        return 0 if c > 0 else 1
    return 0 if dot_sign_scalar(ref[0], ref[1], d[0], d[1]) > 0 else 1


def _compare(ref: Direction, d1: Direction, d2: Direction) -> int:
    """Sign of (angle of ``d1``) - (angle of ``d2``), counter-clockwise from ``ref``."""
    h1, h2 = _half(ref, d1), _half(ref, d2)
    if h1 != h2:
        return h1 - h2
    return -_cross(d1, d2)


Cone = tuple[Direction, Direction]


def forbids(u: Direction, cones: list[Cone]) -> bool:
    """Whether ``u`` points into the interior of the polygon whose boundary features at a
    point are ``cones`` (each ``(out, back)``: the interior lies counter-clockwise from
    ``out`` to ``back``).

    The features' sides cut the directions round the point into sectors that are in and
    out of the polygon by turns; the first side met turning clockwise from ``u`` decides
    (entering at an ``out``, leaving at a ``back``). This holds for one polygon whatever
    touches at the point: a corner, a hole or another part touching it, or the region's
    outline (whose interior is the outside). Along a side is on the boundary: not inside.
    """
    sides = [(d, True) for d, _ in cones] + [(d, False) for _, d in cones]
    best: tuple[Direction, bool] | None = None
    for d, is_out in sides:
        if _compare(u, d, u) == 0:
            return False  # along a side
        if best is None or _compare(u, d, best[0]) > 0:
            best = (d, is_out)
    return best is not None and best[1]


def covers_neighbourhood(cones: list[tuple[int, Cone]]) -> bool:
    """Whether the polygons with features ``(owner, cone)`` at one point cover a whole
    neighbourhood of it (the point is then inside their union).

    The sides of all features cut the directions into open sectors; a sector is covered
    when, for some owner, the last of its sides at or before the sector's start (counter-
    clockwise) is an ``out`` side (see :func:`forbids`).
    """
    if not cones:
        return False
    sides = [(k, d, True) for k, (d, _) in cones] + [(k, d, False) for k, (_, d) in cones]
    ref = sides[0][1]
    def by_angle(a: Direction, b: Direction) -> int:
        return _compare(ref, a, b)

    key = functools.cmp_to_key(by_angle)
    rays: list[Direction] = []
    for d in sorted((d for _, d, _ in sides), key=key):
        if not rays or _compare(ref, rays[-1], d) != 0:
            rays.append(d)

    def rank(d: Direction) -> int:
        return next(i for i, r in enumerate(rays) if _compare(ref, r, d) == 0)

    n = len(rays)
    covered = np.zeros(n, dtype=bool)
    for owner in {k for k, _ in cones}:
        mine = sorted((rank(d), is_out) for k, d, is_out in sides if k == owner)
        ranks = np.array([r for r, _ in mine])
        kinds = np.array([o for _, o in mine])
        for i in range(n):
            at_or_before = np.flatnonzero(ranks <= i)
            last = at_or_before[-1] if len(at_or_before) else len(ranks) - 1
            covered[i] |= bool(kinds[last])
    return bool(covered.all())


def local_cones(x: Point, rings: Rings, owner: int) -> list[Cone]:
    """The cones into the polygons whose boundary passes through ``x``.

    One per ring vertex at ``x`` (its ring neighbours) and per edge with ``x`` inside it
    (its ends); the polygon's interior lies counter-clockwise from ``out`` to ``back``.
    Only polygon ``owner``'s.
    """
    vx = rings.vertex
    sel = np.flatnonzero(rings.owner == owner)
    a, b = vx[sel], vx[rings.next_index[sel]]
    at = np.all(a == x, axis=1)
    cones = [
        ((x, as_point(vx[rings.next_index[e]])), (x, as_point(vx[rings.prev_index[e]])))
        for e in sel[at].tolist()
    ]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    k = np.flatnonzero(np.all((lo <= x) & (hi >= x), axis=1) & ~at & ~np.all(b == x, axis=1))
    if len(k):
        xs, ys = np.full(len(k), x[0]), np.full(len(k), x[1])
        on = orient(a[k, 0], a[k, 1], b[k, 0], b[k, 1], xs, ys) == 0
        for e in sel[k[on]].tolist():
            cones.append(((x, as_point(vx[rings.next_index[e]])), (x, as_point(vx[e]))))
    return cones
