"""Compiled floating-point filters for the segment tests (Numba, when installed).

The filter decides a (segment, edge) pair only where every sign it uses clears the same
Shewchuk error bound as :mod:`esovg_drive.predicates`, so each decision is the exact one;
every other pair (a sign it cannot certify, a contact, a crossing where a polygon touches
itself) is handed back for the exact numpy tests of :mod:`esovg_drive.visibility`. The
answers are therefore the same with or without Numba; only the time differs.

This module imports Numba; :mod:`esovg_drive.jit` decides whether it is used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.predicates import ABS_FLOOR, ERROR_BOUND

#: Pair flags of :func:`segment_edge_filter`: the edge blocks the segment; only the exact
#: tests can tell; the edge lies along the segment (for the union test).
BLOCKED, UNSURE, ALONG = 1, 2, 4


def _jit(func: Callable[..., Any]) -> Callable[..., Any]:
    """Numba's compiler: compiled on first call, cached on disk."""
    return numba.njit(cache=True, nogil=True)(func)  # type: ignore[no-any-return]


def _f(a: Any) -> FloatArray:
    """C-ordered float64 (one compiled signature per kernel, whatever the caller's)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _i(a: Any) -> IntArray:
    return np.ascontiguousarray(a, dtype=np.intp)


def _b(a: Any) -> Any:
    return np.ascontiguousarray(a, dtype=np.bool_)


@_jit
def _sign(left: float, right: float) -> int:
    """+1 / -1 when ``left - right`` certainly has that sign, 0 when undecided."""
    det = left - right
    bound = ERROR_BOUND * (abs(left) + abs(right)) + ABS_FLOOR
    if det > bound:
        return 1
    if det < -bound:
        return -1
    return 0  # also inf and nan


@_jit
def _box_apart(
    px: float, py: float, dx: float, dy: float, x0: float, y0: float, x1: float, y1: float
) -> bool:
    """Whether the box lies certainly on one side of the line through ``p`` along ``d``."""
    bx0, by0, bx1, by1 = x0 - px, y0 - py, x1 - px, y1 - py
    bound = abs(dx) * max(abs(by0), abs(by1)) + abs(dy) * max(abs(bx0), abs(bx1))
    bound = bound * ERROR_BOUND + ABS_FLOOR
    pos = neg = True
    for cx, cy in ((bx0, by0), (bx1, by0), (bx1, by1), (bx0, by1)):
        o = dx * cy - dy * cx
        pos = pos and o > bound
        neg = neg and o < -bound
    return pos or neg


@_jit
def _crossing_code(
    px: float, py: float, qx: float, qy: float,
    ax: float, ay: float, bx: float, by: float, pinch: bool,
) -> int:
    """Edge ``a b`` against segment ``p q``, no end of either at the other's ends."""
    dx, dy = qx - px, qy - py
    s_a = _sign(dx * (ay - py), dy * (ax - px))
    s_b = _sign(dx * (by - py), dy * (bx - px))
    if s_a == 0 or s_b == 0:
        return UNSURE
    if s_a == s_b:
        return 0
    ex, ey = bx - ax, by - ay
    s_p = _sign(ex * (py - ay), ey * (px - ax))
    s_q = _sign(ex * (qy - ay), ey * (qx - ax))
    if s_p == 0 or s_q == 0:
        return UNSURE
    if s_p == s_q:
        return 0
    return UNSURE if pinch else BLOCKED


@_jit
def _enters_code(
    fx: float, fy: float, tx: float, ty: float, v: FloatArray, n: FloatArray,
    r: FloatArray, convex: bool, out_zero: bool, back_zero: bool,
) -> int:
    """A segment leaving ring vertex ``v`` (edges to ``n`` next and from ``r`` before) in
    direction ``t - f``: BLOCKED when it certainly points into the polygon, 0 when
    certainly not, UNSURE when a sign is undecided. ``out_zero`` / ``back_zero``: the
    segment ends at ``n`` / ``r``, so that cross product is exactly zero."""
    wx, wy = tx - fx, ty - fy
    c_out = 0 if out_zero else _sign((n[0] - v[0]) * wy, (n[1] - v[1]) * wx)
    c_back = 0 if back_zero else _sign((r[0] - v[0]) * wy, (r[1] - v[1]) * wx)
    if (c_out == 0 and not out_zero) or (c_back == 0 and not back_zero):
        return UNSURE
    # a convex corner's interior lies between the two edges; a reflex one's is all but that
    inside = (c_out > 0 and c_back < 0) if convex else (c_out > 0 or c_back < 0)
    return BLOCKED if inside else 0


@_jit
def _same(u: FloatArray, x: float, y: float) -> bool:
    return u[0] == x and u[1] == y


@_jit
def _pair_code(
    p: FloatArray, q: FloatArray, e: int, vertex: FloatArray, next_index: IntArray,
    prev_index: IntArray, turn: Any, pinch: Any, edge_pinch: Any,
) -> int:
    """Flags of edge ``e`` against segment ``p q``: 0 when it certainly neither blocks nor
    runs along it; otherwise BLOCKED and ALONG as the exact tests would find, or UNSURE.

    A segment from a ring vertex is the common case (a graph edge between corners): its
    start vertex decides by the segment's direction there, as the exact tests do, and an
    edge ending at it does not block (its end vertex is judged with the next edge).
    """
    a, b = vertex[e], vertex[next_index[e]]
    px, py, qx, qy = p[0], p[1], q[0], q[1]
    at_p, at_q = _same(a, px, py), _same(a, qx, qy)
    b_end = _same(b, px, py) or _same(b, qx, qy)
    if not (at_p or at_q or b_end):
        return _crossing_code(px, py, qx, qy, a[0], a[1], b[0], b[1], edge_pinch[e])
    dx, dy = qx - px, qy - py
    if at_p or at_q:
        tx, ty = (qx, qy) if at_p else (px, py)
        along = b_end  # the segment is this edge (either way round)
        if pinch[e] or (not along and _sign(dx * (b[1] - py), dy * (b[0] - px)) == 0):
            return UNSURE
        r = vertex[prev_index[e]]
        code = _enters_code(a[0], a[1], tx, ty, a, b, r, turn[e] > 0, along, _same(r, tx, ty))
        if code == UNSURE or not along:
            return code
        return code | ALONG
    # b at an end and a off the segment's line: no contact but at b.
    return 0 if _sign(dx * (a[1] - py), dy * (a[0] - px)) != 0 else UNSURE


@_jit
def _grow(a: IntArray, n: int) -> IntArray:
    out = np.empty(max(2 * len(a), n), dtype=np.intp)
    out[: len(a)] = a
    return out


@_jit
def _filter(
    p: FloatArray,
    q: FloatArray,
    vertex: FloatArray,
    next_index: IntArray,
    prev_index: IntArray,
    turn: Any,
    pinch: Any,
    edge_pinch: Any,
    edge_box: FloatArray,
    group_start: IntArray,
    group_stop: IntArray,
    group_box: FloatArray,
) -> tuple[IntArray, IntArray, Any]:
    """(segment, edge, code) of every pair the filter does not certainly clear."""
    cap = 64
    out_m = np.empty(cap, dtype=np.intp)
    out_e = np.empty(cap, dtype=np.intp)
    out_c = np.empty(cap, dtype=np.int8)
    n = 0
    for m in range(len(p)):
        px, py, qx, qy = p[m, 0], p[m, 1], q[m, 0], q[m, 1]
        lo_x, hi_x = min(px, qx), max(px, qx)
        lo_y, hi_y = min(py, qy), max(py, qy)
        for g in range(len(group_start)):
            x0, y0, x1, y1 = group_box[g, 0], group_box[g, 1], group_box[g, 2], group_box[g, 3]
            if lo_x > x1 or hi_x < x0 or lo_y > y1 or hi_y < y0:
                continue
            if _box_apart(px, py, qx - px, qy - py, x0, y0, x1, y1):
                continue
            for e in range(group_start[g], group_stop[g]):
                if (lo_x > edge_box[e, 2] or hi_x < edge_box[e, 0]
                        or lo_y > edge_box[e, 3] or hi_y < edge_box[e, 1]):
                    continue
                code = _pair_code(p[m], q[m], e, vertex, next_index, prev_index, turn,
                                  pinch, edge_pinch)
                if code == 0:
                    continue
                if n == len(out_m):
                    out_m, out_e = _grow(out_m, n + 1), _grow(out_e, n + 1)
                    grown_c = np.empty(len(out_m), dtype=np.int8)
                    grown_c[:n] = out_c[:n]
                    out_c = grown_c
                out_m[n], out_e[n], out_c[n] = m, e, code
                n += 1
    return out_m[:n], out_e[:n], out_c[:n]


@_jit
def _tangent_keep(
    xy: FloatArray, tangent: Any, prev_pt: FloatArray, next_pt: FloatArray,
    i: IntArray, j: IntArray,
) -> Any:
    keep = np.ones(len(i), dtype=np.bool_)
    for k in range(len(i)):
        dx, dy = xy[j[k], 0] - xy[i[k], 0], xy[j[k], 1] - xy[i[k], 1]
        for a in (i[k], j[k]):
            if not tangent[a]:
                continue
            x, y = xy[a, 0], xy[a, 1]
            s_p = _sign(dx * (prev_pt[a, 1] - y), dy * (prev_pt[a, 0] - x))
            s_n = _sign(dx * (next_pt[a, 1] - y), dy * (next_pt[a, 0] - x))
            if s_p * s_n < 0:
                keep[k] = False
    return keep


def tangent_keep(
    xy: FloatArray, tangent: Any, prev_pt: FloatArray, next_pt: FloatArray,
    i: IntArray, j: IntArray,
) -> Any:
    """The compiled form of :func:`esovg_drive.graph._tangent_pairs`' filter: per node
    pair ``(i, j)``, false where a corner node it leaves certainly has both ring
    neighbours on opposite sides of its line (the same certain signs)."""
    return _tangent_keep(_f(xy), _b(tangent), _f(prev_pt), _f(next_pt), _i(i), _i(j))


@_jit
def _locate(
    xy: FloatArray, vertex: FloatArray, next_index: IntArray, owner: IntArray,
    group_start: IntArray, group_stop: IntArray, group_box: FloatArray,
    group_owner: IntArray, own: IntArray, owner_box: FloatArray, use_own: bool,
) -> tuple[bool, list[int], list[int], Any, list[int], list[int]]:
    """Located points: see :func:`locate_filter` (the first item false when unsure)."""
    width = 1
    for g in range(len(group_owner)):
        width = max(width, group_owner[g] + 2)
    count = np.zeros(width, dtype=np.intp)
    boundary = np.zeros(width, dtype=np.bool_)
    seen = np.zeros(width, dtype=np.bool_)
    in_region = np.zeros(len(xy), dtype=np.bool_)
    ins_p, ins_o = [0], [0]
    con_p, con_e = [0], [0]
    for k in range(len(xy)):
        x, y = xy[k, 0], xy[k, 1]
        touched = [0]
        touched.pop()
        for g in range(len(group_start)):
            go = group_owner[g]
            if not (group_box[g, 1] <= y and group_box[g, 3] >= y and group_box[g, 2] >= x):
                continue
            if use_own and (go == own[k] or (go != -1 and not (
                    owner_box[go, 0] <= x and owner_box[go, 2] >= x
                    and owner_box[go, 1] <= y and owner_box[go, 3] >= y))):
                continue
            for e in range(group_start[g], group_stop[g]):
                ax, ay = vertex[e, 0], vertex[e, 1]
                bx, by = vertex[next_index[e], 0], vertex[next_index[e], 1]
                slot = owner[e] + 1
                if not seen[slot]:
                    seen[slot] = True
                    touched.append(slot)
                at_a = ax == x and ay == y
                if at_a:
                    boundary[slot] = True
                    con_p.append(k)
                    con_e.append(e)
                    continue
                if bx == x and by == y:
                    continue
                up = ay <= y and by > y
                down = by <= y and ay > y
                in_box = min(ax, bx) <= x and max(ax, bx) >= x and min(ay, by) <= y and (
                    max(ay, by) >= y)
                if not (up or down or in_box):
                    continue
                o = _sign((bx - ax) * (y - ay), (by - ay) * (x - ax))
                if o == 0:  # maybe on the edge: for the exact tests
                    return False, con_p, con_e, in_region, ins_p, ins_o
                if (up and o > 0) or (down and o < 0):
                    count[slot] += 1
        touched.sort()
        for slot in touched:
            odd = count[slot] % 2 == 1
            if slot == 0:
                in_region[k] = odd or boundary[slot]
            elif odd and not boundary[slot]:
                ins_p.append(k)
                ins_o.append(slot - 1)
            count[slot] = 0
            boundary[slot] = False
            seen[slot] = False
    return True, con_p[1:], con_e[1:], in_region, ins_p[1:], ins_o[1:]


def locate_filter(
    xy: FloatArray, rings: Any, own: IntArray | None, owner_box: FloatArray | None
) -> tuple[IntArray, IntArray, Any, IntArray, IntArray] | None:
    """:func:`esovg_drive.location.locate_points`' crossing count, compiled: ``(contact
    point, contact edge, in region, inside point, inside owner)`` in the same order, every
    contact at a ring vertex. ``None`` when a point may lie inside an edge (a sign the
    filter cannot certify): the exact tests then locate the points."""
    use_own = own is not None and owner_box is not None
    found = _locate(
        _f(xy), _f(rings.vertex), _i(rings.next_index), _i(rings.owner),
        _i(rings.group_start), _i(rings.group_stop), _f(rings.group_box), _i(rings.group_owner),
        _i(own if own is not None else np.zeros(0, dtype=np.intp)),
        _f(owner_box if owner_box is not None else np.zeros((0, 4))), use_own,
    )
    if not found[0]:
        return None
    con_p, con_e, in_region, ins_p, ins_o = found[1:]
    return (np.asarray(con_p, dtype=np.intp), np.asarray(con_e, dtype=np.intp), in_region,
            np.asarray(ins_p, dtype=np.intp), np.asarray(ins_o, dtype=np.intp))


def segment_edge_filter(
    p: FloatArray, q: FloatArray, rings: Any
) -> tuple[IntArray, IntArray, Any]:
    """The compiled filter over every (segment ``p[m] q[m]``, edge of ``rings``) pair.

    Returns ``(m, e, flags)`` for the pairs not certainly clear: :data:`BLOCKED` and
    :data:`ALONG` where the filter is sure (as the exact tests would find), and
    :data:`UNSURE` alone where only the exact tests can tell.
    """
    return _filter(  # type: ignore[no-any-return]
        _f(p), _f(q), _f(rings.vertex), _i(rings.next_index), _i(rings.prev_index),
        np.ascontiguousarray(rings.turn, dtype=np.int8), _b(rings.pinch), _b(rings.edge_pinch),
        _f(rings.edge_box), _i(rings.group_start), _i(rings.group_stop), _f(rings.group_box),
    )


def warm_up() -> None:
    """Run every filter once: Numba loads (or compiles) each now."""
    from shapely.geometry import box

    from esovg_drive.rings import build_rings

    rings = build_rings([box(0.0, 0.0, 1.0, 1.0)], None)
    segment_edge_filter(np.array([[-1.0, 0.5]]), np.array([[2.0, 0.5]]), rings)
    locate_filter(np.array([[0.5, 0.5]]), rings, None, None)
    ends = np.arange(2, dtype=np.intp)
    tangent_keep(rings.vertex, np.ones(4, dtype=bool), rings.vertex, rings.vertex,
                 ends[:1], ends[1:])
