"""Compiled (Numba) forms of the planner's hot loops, with the same answers.

* :func:`segment_edge_filter`: the segment tests of :mod:`esovg_drive.visibility`, pair
  by pair with the exact signs of :mod:`esovg_drive.expansion`. Where a polygon touches
  itself (the cones there decide) or a sign is out of the exact range, the pair is handed
  back to the numpy tests.
* :func:`locate_filter`: the crossing count of :func:`esovg_drive.location.locate_points`.
* :func:`tangent_pairs`: the graph's new node pairs less those certainly not tangent (the
  same certain signs: it keeps what the numpy filter keeps).
* :func:`astar`: the dense A* of :mod:`esovg_drive.search`, the same operations in order.

The tests compare each with its numpy form on inputs built to land on rounding.

This module imports Numba; :mod:`esovg_drive.jit` decides whether it is used.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from esovg_drive.expansion import OUT_OF_RANGE, cross, dot, orient
from esovg_drive.expansion import compiled as _jit
from esovg_drive.expansion import filtered as _sign
from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.predicates import ABS_FLOOR, ERROR_BOUND

#: Pair flags of :func:`segment_edge_filter`: the edge blocks the segment; only the exact
#: tests can tell; the edge lies along the segment (for the union test).
BLOCKED, UNSURE, ALONG = 1, 2, 4


def _f(a: Any) -> FloatArray:
    """C-ordered float64 (one compiled signature per kernel, whatever the caller's)."""
    return np.ascontiguousarray(a, dtype=np.float64)


def _i(a: Any) -> IntArray:
    return np.ascontiguousarray(a, dtype=np.intp)


def _b(a: Any) -> Any:
    return np.ascontiguousarray(a, dtype=np.bool_)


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
def _enters_code(
    fx: float, fy: float, tx: float, ty: float, vx: float, vy: float, nx: float, ny: float,
    rx: float, ry: float, convex: bool,
) -> int:
    """Whether direction ``t - f`` from ring vertex ``v`` (edges to ``n`` next and from
    ``r`` before) points into its polygon: BLOCKED or 0, UNSURE out of range."""
    c_out = cross(vx, vy, nx, ny, fx, fy, tx, ty)
    c_back = cross(vx, vy, rx, ry, fx, fy, tx, ty)
    if c_out == OUT_OF_RANGE or c_back == OUT_OF_RANGE:
        return UNSURE
    # a convex corner's interior lies between its two edges; a reflex one's is all but that
    inside = (c_out > 0 and c_back < 0) if convex else (c_out > 0 or c_back < 0)
    return BLOCKED if inside else 0


@_jit
def _inside_edge(ax: float, ay: float, bx: float, by: float, x: float, y: float) -> int:
    """1 when ``(x, y)``, on the line of edge ``a b``, lies strictly between its ends."""
    d1 = dot(ax, ay, x, y, ax, ay, bx, by)
    d2 = dot(bx, by, x, y, bx, by, ax, ay)
    if d1 == OUT_OF_RANGE or d2 == OUT_OF_RANGE:
        return OUT_OF_RANGE
    return 1 if d1 > 0 and d2 > 0 else 0


@_jit
def _pair_code(
    px: float, py: float, qx: float, qy: float, ax: float, ay: float, bx: float, by: float,
    rx: float, ry: float, convex: bool, pinch: bool, edge_pinch: bool,
) -> int:
    """Flags of edge ``a b`` (and its start vertex ``a``, entered from ``r``) against
    segment ``p q``, by the rules of :func:`esovg_drive.visibility._blocking` in the same
    order with exact signs: BLOCKED, ALONG (both ends on the segment's line), 0, or UNSURE
    where a polygon touches itself there or a sign is out of the exact range."""
    o_a, o_b = orient(px, py, qx, qy, ax, ay), orient(px, py, qx, qy, bx, by)
    if o_a == OUT_OF_RANGE or o_b == OUT_OF_RANGE:
        return UNSURE
    if o_a * o_b > 0:  # the edge strictly on one side of the segment's line
        return 0
    along = ALONG if o_a == 0 and o_b == 0 else 0
    o_p, o_q = orient(ax, ay, bx, by, px, py), orient(ax, ay, bx, by, qx, qy)
    if o_p == OUT_OF_RANGE or o_q == OUT_OF_RANGE:
        return UNSURE
    blocked = o_a * o_b < 0 and o_p * o_q < 0  # a proper crossing
    if blocked and edge_pinch:
        return UNSURE
    at_p, at_q = ax == px and ay == py, ax == qx and ay == qy
    inner = False  # vertex a inside the segment
    if o_a == 0 and not blocked and not at_p and not at_q:
        after_p = dot(px, py, ax, ay, px, py, qx, qy)
        before_q = dot(qx, qy, ax, ay, qx, qy, px, py)
        if after_p == OUT_OF_RANGE or before_q == OUT_OF_RANGE:
            return UNSURE
        inner = after_p >= 0 and before_q >= 0
    for ahead in (True, False):  # vertex a on the segment: its direction there decides
        if ((at_p if ahead else at_q) or inner) and not blocked:
            if pinch:
                return UNSURE
            if ahead:
                code = _enters_code(px, py, qx, qy, ax, ay, bx, by, rx, ry, convex)
            else:
                code = _enters_code(qx, qy, px, py, ax, ay, bx, by, rx, ry, convex)
            if code == UNSURE:
                return UNSURE
            blocked = code == BLOCKED
    # an end strictly inside the edge: blocked when the segment turns to its left side
    for first in (True, False):
        o_end = o_p if first else o_q
        x, y = (px, py) if first else (qx, qy)
        at_end = (at_p if first else at_q) or (bx == x and by == y)
        if o_end != 0 or blocked or at_end:
            continue
        inside = _inside_edge(ax, ay, bx, by, x, y)
        if inside == OUT_OF_RANGE:
            return UNSURE
        if inside == 0:
            continue
        side = cross(ax, ay, bx, by, px, py, qx, qy)
        if side == OUT_OF_RANGE:
            return UNSURE
        if (side if first else -side) > 0:
            if edge_pinch:
                return UNSURE
            blocked = True
    return (BLOCKED if blocked else 0) | along


@_jit
def _grow_rows(out: IntArray) -> IntArray:
    """``out`` with twice the rows, the first ones kept (output of unknown length)."""
    bigger = np.empty((2 * len(out), out.shape[1]), dtype=out.dtype)
    bigger[: len(out)] = out
    return bigger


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
    any_block: bool,
) -> tuple[IntArray, IntArray, Any]:
    """(segment, edge, code) of every pair the filter does not certainly clear; with
    ``any_block``, a segment found blocked keeps that one pair only. One loop on purpose:
    a helper call per edge costs more than the edge's test."""
    out = np.empty((64, 3), dtype=np.intp)  # segment, edge, code
    n = 0
    for m in range(len(p)):
        px, py, qx, qy = p[m, 0], p[m, 1], q[m, 0], q[m, 1]
        lo_x, hi_x = min(px, qx), max(px, qx)
        lo_y, hi_y = min(py, qy), max(py, qy)
        first = n  # this segment's pairs start here
        done = False
        for g in range(len(group_start)):
            if done:
                break
            x0, y0, x1, y1 = group_box[g, 0], group_box[g, 1], group_box[g, 2], group_box[g, 3]
            if lo_x > x1 or hi_x < x0 or lo_y > y1 or hi_y < y0:
                continue
            if _box_apart(px, py, qx - px, qy - py, x0, y0, x1, y1):
                continue
            for e in range(group_start[g], group_stop[g]):
                if (lo_x > edge_box[e, 2] or hi_x < edge_box[e, 0]
                        or lo_y > edge_box[e, 3] or hi_y < edge_box[e, 1]):
                    continue
                b = next_index[e]
                dx, dy = qx - px, qy - py
                s_a = _sign(dx * (vertex[e, 1] - py), dy * (vertex[e, 0] - px))
                if s_a != 0 and s_a == _sign(dx * (vertex[b, 1] - py), dy * (vertex[b, 0] - px)):
                    continue  # the edge certainly on one side of the segment's line
                r = prev_index[e]
                code = _pair_code(px, py, qx, qy, vertex[e, 0], vertex[e, 1], vertex[b, 0],
                                  vertex[b, 1], vertex[r, 0], vertex[r, 1], turn[e] > 0,
                                  pinch[e], edge_pinch[e])
                if code == 0:
                    continue
                if any_block and code & BLOCKED:
                    n = first
                    done = True
                if n == len(out):
                    out = _grow_rows(out)
                out[n, 0], out[n, 1], out[n, 2] = m, e, code
                n += 1
                if done:
                    break
    return out[:n, 0].copy(), out[:n, 1].copy(), out[:n, 2].astype(np.int8)


@_jit
def _tangent_pairs(
    xy: FloatArray, tangent: Any, prev_pt: FloatArray, next_pt: FloatArray, n_kept: int,
    ends_fresh: bool,
) -> tuple[IntArray, IntArray]:
    n = len(xy)
    out = np.empty((max(64, 4 * n), 2), dtype=np.intp)
    count = 0
    for i in range(n):
        j0 = i + 1 if ends_fresh and i < 2 else max(i + 1, n_kept)
        for j in range(j0, n):
            dx, dy = xy[j, 0] - xy[i, 0], xy[j, 1] - xy[i, 1]
            keep = True
            for a in (i, j):
                if keep and tangent[a]:
                    x, y = xy[a, 0], xy[a, 1]
                    s_p = _sign(dx * (prev_pt[a, 1] - y), dy * (prev_pt[a, 0] - x))
                    s_n = _sign(dx * (next_pt[a, 1] - y), dy * (next_pt[a, 0] - x))
                    keep = s_p * s_n >= 0
            if not keep:
                continue
            if count == len(out):
                out = _grow_rows(out)
            out[count, 0], out[count, 1] = i, j
            count += 1
    return out[:count, 0].copy(), out[:count, 1].copy()


def tangent_pairs(
    xy: FloatArray, tangent: Any, prev_pt: FloatArray, next_pt: FloatArray, n_kept: int,
    ends_fresh: bool,
) -> tuple[IntArray, IntArray]:
    """The compiled form of :func:`esovg_drive.graph.new_pairs`: the same pairs in the same
    (row) order, generated without the ``(n^2 / 2)`` index arrays."""
    return _tangent_pairs(  # type: ignore[no-any-return]
        _f(xy), _b(tangent), _f(prev_pt), _f(next_pt), int(n_kept), bool(ends_fresh)
    )


@_jit
def _locate(
    xy: FloatArray, vertex: FloatArray, next_index: IntArray, owner: IntArray,
    group_start: IntArray, group_stop: IntArray, group_box: FloatArray,
    group_owner: IntArray, own: IntArray, owner_box: FloatArray, use_own: bool,
) -> tuple[bool, list[int], list[int], list[bool], Any, list[int], list[int]]:
    """Located points: see :func:`locate_filter` (the first item false when unsure). One
    loop on purpose: a helper call per edge costs more than the edge's test."""
    width = 1
    for g in range(len(group_owner)):
        width = max(width, group_owner[g] + 2)
    count = np.zeros(width, dtype=np.intp)
    boundary = np.zeros(width, dtype=np.bool_)
    seen = np.zeros(width, dtype=np.bool_)
    in_region = np.zeros(len(xy), dtype=np.bool_)
    ins_p, ins_o = [0], [0]
    con_p, con_e, con_v = [0], [0], [True]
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
                    con_v.append(True)
                    continue
                if bx == x and by == y:
                    continue
                up = ay <= y and by > y
                down = by <= y and ay > y
                in_box = min(ax, bx) <= x and max(ax, bx) >= x and min(ay, by) <= y and (
                    max(ay, by) >= y)
                if not (up or down or in_box):
                    continue
                o = orient(ax, ay, bx, by, x, y)
                if o == OUT_OF_RANGE:
                    return False, con_p, con_e, con_v, in_region, ins_p, ins_o
                if o == 0 and in_box:  # inside the edge
                    boundary[slot] = True
                    con_p.append(k)
                    con_e.append(e)
                    con_v.append(False)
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
    return True, con_p[1:], con_e[1:], con_v[1:], in_region, ins_p[1:], ins_o[1:]


def locate_filter(
    xy: FloatArray, rings: Any, own: IntArray | None, owner_box: FloatArray | None
) -> tuple[IntArray, IntArray, Any, Any, IntArray, IntArray] | None:
    """:func:`esovg_drive.location.locate_points`' crossing count, compiled with exact
    signs: ``(contact point, contact edge, contact at a vertex, in region, inside point,
    inside owner)`` in the same order. ``None`` when a sign is out of the exact range:
    the numpy tests then locate the points."""
    use_own = own is not None and owner_box is not None
    found = _locate(
        _f(xy), _f(rings.vertex), _i(rings.next_index), _i(rings.owner),
        _i(rings.group_start), _i(rings.group_stop), _f(rings.group_box), _i(rings.group_owner),
        _i(own if own is not None else np.zeros(0, dtype=np.intp)),
        _f(owner_box if owner_box is not None else np.zeros((0, 4))), use_own,
    )
    if not found[0]:
        return None
    con_p, con_e, con_v, in_region, ins_p, ins_o = found[1:]
    return (np.asarray(con_p, dtype=np.intp), np.asarray(con_e, dtype=np.intp),
            np.asarray(con_v, dtype=bool), in_region,
            np.asarray(ins_p, dtype=np.intp), np.asarray(ins_o, dtype=np.intp))


@_jit
def _astar(
    weights: FloatArray, source: int, target: int, heuristic: FloatArray
) -> tuple[IntArray, float]:
    n = len(weights)
    g = np.full(n, np.inf)
    g[source] = 0.0
    parent = np.full(n, -1, dtype=np.intp)
    open_f = np.full(n, np.inf)
    open_f[source] = heuristic[source]
    while True:
        node = 0
        for k in range(1, n):  # the first least, as numpy's argmin
            if open_f[k] < open_f[node]:
                node = k
        if not np.isfinite(open_f[node]):
            return np.zeros(0, dtype=np.intp), np.inf
        if node == target:
            break
        open_f[node] = np.inf
        for k in range(n):
            cand = g[node] + weights[node, k]
            if cand < g[k]:
                g[k] = cand
                parent[k] = node
                open_f[k] = cand + heuristic[k]
    count = 1
    k = target
    while k != source:
        k = parent[k]
        count += 1
    path = np.empty(count, dtype=np.intp)
    k = target
    for at in range(count - 1, -1, -1):
        path[at] = k
        k = parent[k]
    return path, g[target]


def astar(
    weights: FloatArray, source: int, target: int, heuristic: FloatArray
) -> tuple[list[int], float]:
    """:func:`esovg_drive.search.astar_dense`, compiled: the same operations in the same
    order (the same path and length, ties broken alike)."""
    path, length = _astar(_f(weights), source, target, _f(heuristic))
    return path.tolist(), float(length)


def segment_edge_filter(
    p: FloatArray, q: FloatArray, rings: Any, any_block: bool = False
) -> tuple[IntArray, IntArray, Any]:
    """The compiled filter over every (segment ``p[m] q[m]``, edge of ``rings``) pair.

    Returns ``(m, e, flags)`` for the pairs not certainly clear: :data:`BLOCKED` and
    :data:`ALONG` where the filter is sure (as the exact tests would find), and
    :data:`UNSURE` alone where only the exact tests can tell. With ``any_block``, a
    segment found blocked has that one pair only (enough to know it is blocked).
    """
    return _filter(  # type: ignore[no-any-return]
        _f(p), _f(q), _f(rings.vertex), _i(rings.next_index), _i(rings.prev_index),
        np.ascontiguousarray(rings.turn, dtype=np.int8), _b(rings.pinch), _b(rings.edge_pinch),
        _f(rings.edge_box), _i(rings.group_start), _i(rings.group_stop), _f(rings.group_box),
        any_block,
    )


def warm_up() -> None:
    """Run every filter once: Numba loads (or compiles) each now."""
    from shapely.geometry import box

    from esovg_drive.rings import build_rings

    rings = build_rings([box(0.0, 0.0, 1.0, 1.0)], None)
    segment_edge_filter(np.array([[-1.0, 0.5]]), np.array([[2.0, 0.5]]), rings)
    locate_filter(np.array([[0.5, 0.5]]), rings, None, None)
    astar(np.array([[np.inf, 1.0], [1.0, np.inf]]), 0, 1, np.zeros(2))
    tangent_pairs(rings.vertex, np.ones(4, dtype=bool), rings.vertex, rings.vertex, 0, False)
