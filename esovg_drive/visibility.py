"""Exact segment tests against the forbidden set, vectorised with numpy.

The forbidden set is the interior of the union of the closed obstacles and of the closed
complement of the region. A segment ``p q`` whose endpoints are not forbidden is
*blocked* when some point of it is forbidden. Every decision is the exact sign of a
predicate of :mod:`esovg_drive.predicates` on input coordinates, so the answer is the one
exact arithmetic gives. Each polygon is judged on its own rings:

* the segment properly crosses one of its edges;
* it meets one of its vertices (or leaves an endpoint lying inside one of its edges) in
  a direction that points into the polygon's interior there;

and the union adds one case: the segment runs along edges that cover both of its sides
(two obstacles sharing an edge, an obstacle flush with the region's edge). Between such
contacts the open segment meets no boundary, so these tests decide it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from esovg_drive.cones import as_point, forbids, local_cones
from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.jit import jit_enabled
from esovg_drive.location import expand_groups
from esovg_drive.predicates import (
    ABS_FLOOR,
    ERROR_BOUND,
    certain_signs,
    cross_sign,
    dot_sign,
    orient,
    orient_along,
)
from esovg_drive.rings import Rings

#: Candidate (segment, edge) pairs evaluated per numpy batch; bounds peak memory.
BATCH_PAIRS = 1 << 18
#: Up to this many (segment, edge) pairs, all are tested without the bounding-box filter.
SMALL_PAIRS = 1 << 12


Point = tuple[float, float]


# ---------------------------------------------------------------------------------------
# Segments
# ---------------------------------------------------------------------------------------


def _candidate_pairs(p: FloatArray, q: FloatArray, rings: Rings) -> tuple[IntArray, IntArray]:
    """(segment, group) pairs whose boxes meet, less those whose group box lies certainly
    on one side of the segment's line."""
    n_groups = len(rings.group_box)
    if n_groups == 0 or len(p) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    lo = np.minimum(p, q)
    hi = np.maximum(p, q)
    box = rings.group_box
    seg_parts: list[IntArray] = []
    grp_parts: list[IntArray] = []
    step = max(1, BATCH_PAIRS // n_groups)
    for s in range(0, len(p), step):
        sl = slice(s, s + step)
        overlap = (
            (lo[sl, 0, None] <= box[None, :, 2])
            & (hi[sl, 0, None] >= box[None, :, 0])
            & (lo[sl, 1, None] <= box[None, :, 3])
            & (hi[sl, 1, None] >= box[None, :, 1])
        )
        m, g = np.nonzero(overlap)
        m = m + s
        d = q[m] - p[m]
        bx0, by0 = box[g, 0] - p[m, 0], box[g, 1] - p[m, 1]
        bx1, by1 = box[g, 2] - p[m, 0], box[g, 3] - p[m, 1]
        # One error bound for the four corners (each term's magnitude at most this).
        bound = np.abs(d[:, 0]) * np.maximum(np.abs(by0), np.abs(by1))
        bound += np.abs(d[:, 1]) * np.maximum(np.abs(bx0), np.abs(bx1))
        bound *= ERROR_BOUND
        bound += ABS_FLOOR
        all_pos = np.ones(len(m), dtype=bool)
        all_neg = np.ones(len(m), dtype=bool)
        with np.errstate(all="ignore"):
            for cx, cy in ((bx0, by0), (bx1, by0), (bx1, by1), (bx0, by1)):
                o = d[:, 0] * cy - d[:, 1] * cx
                all_pos &= o > bound
                all_neg &= o < -bound
        touch = ~(all_pos | all_neg)
        seg_parts.append(m[touch])
        grp_parts.append(g[touch])
    return np.concatenate(seg_parts), np.concatenate(grp_parts)


def _enters(rings: Rings, e: IntArray, frm: FloatArray, to: FloatArray) -> NDArray[np.bool_]:
    """Whether direction ``to - frm`` from vertex ``e`` points into its polygon's interior."""
    v = rings.vertex[e]
    n = rings.vertex[rings.next_index[e]]
    r = rings.vertex[rings.prev_index[e]]
    fx, fy, tx, ty = frm[:, 0], frm[:, 1], to[:, 0], to[:, 1]
    c_out = cross_sign(v[:, 0], v[:, 1], n[:, 0], n[:, 1], fx, fy, tx, ty)  # > 0: ccw of out
    c_back = cross_sign(v[:, 0], v[:, 1], r[:, 0], r[:, 1], fx, fy, tx, ty)  # < 0: cw of back
    convex = rings.turn[e] > 0
    inside = np.where(convex, (c_out > 0) & (c_back < 0), (c_out > 0) | (c_back < 0))
    for k in np.flatnonzero(rings.pinch[e]).tolist():
        x = as_point(v[k])
        cones = local_cones(x, rings, owner=int(rings.owner[e[k]]))
        inside[k] = forbids((as_point(frm[k]), as_point(to[k])), cones)
    return inside


def _pinch_at(rings: Rings, e: int, x: Point) -> bool:
    """Whether a vertex of edge ``e``'s own polygon sits at ``x`` (``x`` inside the edge)."""
    own = np.flatnonzero(rings.owner == rings.owner[e])
    return bool(np.any(np.all(rings.vertex[own] == x, axis=1)))


def _union_along(
    p: FloatArray, q: FloatArray, m: IntArray, e: IntArray, rings: Rings
) -> tuple[IntArray, IntArray]:
    """Pairs of edges along segment ``m`` that cover both of its sides at one point.

    ``(m, e)`` are (segment, edge) pairs with the edge on the segment's line. Positions on
    that line are compared on the coordinate along which the segment moves (exact: the
    points are exactly collinear).
    """
    a, b = rings.vertex[e], rings.vertex[rings.next_index[e]]
    axis = np.where(p[m, 0] != q[m, 0], 0, 1)
    rows = np.arange(len(m))
    s_lo = np.minimum(p[m, axis], q[m, axis])
    s_hi = np.maximum(p[m, axis], q[m, axis])
    lo = np.maximum(s_lo, np.minimum(a[rows, axis], b[rows, axis]))
    hi = np.minimum(s_hi, np.maximum(a[rows, axis], b[rows, axis]))
    overlap = lo < hi
    m, e, lo, hi = m[overlap], e[overlap], lo[overlap], hi[overlap]
    if len(m) < 2:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    a, b = rings.vertex[e], rings.vertex[rings.next_index[e]]
    left = dot_sign(a[:, 0], a[:, 1], b[:, 0], b[:, 1], p[m, 0], p[m, 1], q[m, 0], q[m, 1]) > 0
    out_m: list[int] = []
    out_e: list[int] = []
    both_sides = np.intersect1d(m[left], m[~left])
    for seg in both_sides.tolist():
        mine = m == seg
        ls, rs = np.flatnonzero(mine & left), np.flatnonzero(mine & ~left)
        if not len(rs):
            continue
        both = (np.maximum(lo[ls, None], lo[None, rs]) < np.minimum(hi[ls, None], hi[None, rs]))
        i, j = np.nonzero(both)
        if len(i):
            out_m += [seg, seg]
            out_e += [int(e[ls[i[0]]]), int(e[rs[j[0]]])]
    return np.asarray(out_m, dtype=np.intp), np.asarray(out_e, dtype=np.intp)


def _blocking(
    p: FloatArray, q: FloatArray, m: IntArray, e: IntArray, rings: Rings
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per (segment m, edge e) pair: does edge e or its start vertex block segment m on its
    own, and does the edge lie along the segment (for the union test)?"""
    blocked = np.zeros(len(m), dtype=bool)
    collinear = np.zeros(len(m), dtype=bool)
    # Boxes apart: no contact (exact comparisons).
    box = rings.edge_box[e]
    seg_box = np.concatenate([np.minimum(p, q), np.maximum(p, q)], axis=1)[m]
    meet = np.flatnonzero(
        (box[:, 0] <= seg_box[:, 2]) & (box[:, 2] >= seg_box[:, 0])
        & (box[:, 1] <= seg_box[:, 3]) & (box[:, 3] >= seg_box[:, 1])
    )
    m, e = m[meet], e[meet]
    a = rings.vertex[e]
    b = rings.vertex[rings.next_index[e]]
    pm, qm = p[m], q[m]
    o_a = orient_along(pm, qm, a)
    o_b = orient_along(pm, qm, b)
    collinear[meet] = (o_a == 0) & (o_b == 0)
    # An edge strictly on one side of the segment's line cannot meet it: done.
    near = np.flatnonzero(o_a * o_b <= 0)
    blocked_meet = np.zeros(len(m), dtype=bool)
    m, e, a, b, o_a, o_b = m[near], e[near], a[near], b[near], o_a[near], o_b[near]
    blocked_meet[near] = _blocking_near(p, q, m, e, a, b, o_a, o_b, rings)
    blocked[meet] = blocked_meet
    return blocked, collinear


def _blocking_near(
    p: FloatArray,
    q: FloatArray,
    m: IntArray,
    e: IntArray,
    a: FloatArray,
    b: FloatArray,
    o_a: NDArray[np.int8],
    o_b: NDArray[np.int8],
    rings: Rings,
) -> NDArray[np.bool_]:
    """:func:`_blocking` for pairs whose edge meets the segment's line."""
    px, py, qx, qy = p[m, 0], p[m, 1], q[m, 0], q[m, 1]
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    o_p = orient(ax, ay, bx, by, px, py)
    o_q = orient(ax, ay, bx, by, qx, qy)
    blocked = (o_a * o_b < 0) & (o_p * o_q < 0)
    # A crossing exactly where the edge's own polygon touches itself is judged there.
    for k in np.flatnonzero(blocked & rings.edge_pinch[e]).tolist():
        own = np.flatnonzero(rings.owner == rings.owner[e[k]])
        v = rings.vertex[own]
        inner = ~np.all(v == a[k], axis=1) & ~np.all(v == b[k], axis=1)
        v = v[inner]
        n = len(v)
        on_edge = orient(np.full(n, ax[k]), np.full(n, ay[k]), np.full(n, bx[k]),
                         np.full(n, by[k]), v[:, 0], v[:, 1]) == 0
        on_seg = orient(np.full(n, px[k]), np.full(n, py[k]), np.full(n, qx[k]),
                        np.full(n, qy[k]), v[:, 0], v[:, 1]) == 0
        if np.any(on_edge & on_seg):
            blocked[k] = False

    # Vertex a on the closed segment: the segment's direction there decides. A vertex at an
    # end is on it; any other vertex on the line is tested.
    at_p = (ax == px) & (ay == py)
    at_q = (ax == qx) & (ay == qy)
    c = np.flatnonzero((o_a == 0) & ~blocked & ~at_p & ~at_q)
    inner = np.zeros(len(m), dtype=bool)
    if len(c):
        after_p = dot_sign(px[c], py[c], ax[c], ay[c], px[c], py[c], qx[c], qy[c]) >= 0
        before_q = dot_sign(qx[c], qy[c], ax[c], ay[c], qx[c], qy[c], px[c], py[c]) >= 0
        inner[c[after_p & before_q]] = True
    for ahead, sel in ((True, at_p | inner), (False, at_q | inner)):
        k = np.flatnonzero(sel & ~blocked)
        if len(k):
            frm, to = (p[m[k]], q[m[k]]) if ahead else (q[m[k]], p[m[k]])
            blocked[k] = _enters(rings, e[k], frm, to)

    # An endpoint strictly inside edge a-b: the forbidden side is the half-plane left of it.
    # (An end at a or b is a vertex, judged above.)
    at_b_p = (bx == px) & (by == py)
    at_b_q = (bx == qx) & (by == qy)
    for o_end, end, sign, at_ends in ((o_p, p, 1, at_p | at_b_p), (o_q, q, -1, at_q | at_b_q)):
        c = np.flatnonzero((o_end == 0) & ~blocked & ~at_ends)
        if not len(c):
            continue
        ex, ey = end[m[c], 0], end[m[c], 1]
        inner = (dot_sign(ax[c], ay[c], ex, ey, ax[c], ay[c], bx[c], by[c]) > 0) & (
            dot_sign(bx[c], by[c], ex, ey, bx[c], by[c], ax[c], ay[c]) > 0
        )
        c = c[inner]
        if not len(c):
            continue
        turn = cross_sign(ax[c], ay[c], bx[c], by[c], px[c], py[c], qx[c], qy[c]) * sign
        hit = c[turn > 0]
        for k in np.flatnonzero(rings.edge_pinch[e[hit]]).tolist():
            if _pinch_at(rings, int(e[hit[k]]), as_point(end[m[hit[k]]])):
                hit[k] = -1  # judged at the polygon's own vertex there
        blocked[hit[hit >= 0]] = True
    return blocked


def blocking_pairs(
    p: FloatArray, q: FloatArray, rings: Rings, any_block: bool = False
) -> tuple[IntArray, IntArray, NDArray[np.bool_]]:
    """All (segment, edge) pairs where edge ``e`` (or its vertex) blocks ``p[m] q[m]``.

    ``p`` and ``q`` are ``(M, 2)`` segment ends, none of them forbidden, ``p[m] != q[m]``.
    Also returns an ``(M,)`` mask of the segments that run along some edge of ``rings``
    (where a union with other rings could block them). With ``any_block``, only whether
    a segment is blocked is asked: a blocked one may have fewer pairs (at least one) and
    its ``along`` may be false; free segments are answered in full.
    """
    along = np.zeros(len(p), dtype=bool)
    seg_out: list[IntArray] = []
    edge_out: list[IntArray] = []
    col_m: list[IntArray] = [np.zeros(0, np.intp)]
    col_e: list[IntArray] = [np.zeros(0, np.intp)]
    if jit_enabled() and len(p) and rings.n_edges:
        from esovg_drive.kernels import ALONG, BLOCKED, UNSURE, segment_edge_filter

        m, e, flags = segment_edge_filter(p, q, rings, any_block)
        sure = (flags & BLOCKED) > 0
        seg_out += [m[sure]]
        edge_out += [e[sure]]
        sure = (flags & ALONG) > 0
        col_m += [m[sure]]
        col_e += [e[sure]]
        sure = flags == UNSURE
        m, e = m[sure], e[sure]
        batches = [(m[k : k + BATCH_PAIRS], e[k : k + BATCH_PAIRS])
                   for k in range(0, len(m), BATCH_PAIRS)]
    elif len(p) * rings.n_edges <= SMALL_PAIRS:
        batches = [
            (np.repeat(np.arange(len(p)), rings.n_edges), np.tile(np.arange(rings.n_edges), len(p)))
        ]
    else:
        seg, grp = _candidate_pairs(p, q, rings)
        if len(seg) == 0:
            return np.zeros(0, np.intp), np.zeros(0, np.intp), along
        sizes = rings.group_stop[grp] - rings.group_start[grp]
        bounds = np.searchsorted(
            np.cumsum(sizes), np.arange(BATCH_PAIRS, int(sizes.sum()), BATCH_PAIRS)
        )
        batches = [
            expand_groups(sg, gg, rings)
            for sg, gg in zip(np.split(seg, bounds), np.split(grp, bounds), strict=True)
        ]
    for m, e in batches:
        hit, collinear = _blocking(p, q, m, e, rings)
        seg_out.append(m[hit])
        edge_out.append(e[hit])
        col_m.append(m[collinear])
        col_e.append(e[collinear])
    # (segment, edge) order, whichever pairs the compiled filter decided: the union test
    # reports the first covering edges it meets, and callers see the same pairs either way
    cm, ce = _sorted_pairs(np.concatenate(col_m), np.concatenate(col_e))
    along[cm] = True
    um, ue = _union_along(p, q, cm, ce, rings)
    seg, edge = _sorted_pairs(np.concatenate([*seg_out, um]), np.concatenate([*edge_out, ue]))
    return seg, edge, along


def _sorted_pairs(m: IntArray, e: IntArray) -> tuple[IntArray, IntArray]:
    order = np.lexsort((e, m))
    return m[order], e[order]


def segments_blocked(p: FloatArray, q: FloatArray, rings: Rings) -> NDArray[np.bool_]:
    """``(M,)`` mask of the segments ``p[m] q[m]`` that enter the forbidden set."""
    seg, _, _ = blocking_pairs(p, q, rings, any_block=True)
    blocked = np.zeros(len(p), dtype=bool)
    blocked[seg] = True
    return blocked


def straight_check(
    p: FloatArray, q: FloatArray, a: FloatArray, b: FloatArray, owner: IntArray, has_region: bool
) -> bool | None:
    """A float filter for the segment ``p q``: ``True`` when it is certainly free,
    ``False`` when it certainly crosses an edge, ``None`` when undecided.

    One pass over the edges ``a -> b`` (owner -1: the region's; any orientation); every
    sign used clears Shewchuk's error bound. True: the closed segment meets no edge and
    ``p`` is free by its crossing count, so the whole segment is free (exact). False: it
    properly crosses an edge, so it enters a polygon or leaves the region, unless it
    crosses exactly where a polygon touches itself (callers then lose only a shortcut).
    """
    d = q - p
    e = b - a
    with np.errstate(all="ignore"):
        ax, ay = a[:, 0] - p[0], a[:, 1] - p[1]
        bx, by = b[:, 0] - p[0], b[:, 1] - p[1]
        pos_a, neg_a = certain_signs(d[0] * ay, d[1] * ax)  # a against the line p -> q
        pos_b, neg_b = certain_signs(d[0] * by, d[1] * bx)
        pos_p, neg_p = certain_signs(e[:, 0] * (-ay), e[:, 1] * (-ax))  # p against a -> b
        qx, qy = q[0] - a[:, 0], q[1] - a[:, 1]
        pos_q, neg_q = certain_signs(e[:, 0] * qy, e[:, 1] * qx)
        if np.any(((pos_a & neg_b) | (neg_a & pos_b)) & ((pos_p & neg_q) | (neg_p & pos_q))):
            return False
        one_side = (pos_a & pos_b) | (neg_a & neg_b)
        apart = (pos_p & pos_q) | (neg_p & neg_q)
        if not np.all(one_side | apart):
            return None
        up = (a[:, 1] <= p[1]) & (b[:, 1] > p[1])
        down = (b[:, 1] <= p[1]) & (a[:, 1] > p[1])
        if np.any((up | down) & ~(pos_p | neg_p)):
            return None
    right = (up & pos_p) | (down & neg_p)
    odd = np.bincount(owner[right] + 1, minlength=1) % 2 == 1
    if np.any(odd[1:]):
        return False  # p inside an obstacle
    return not has_region or bool(odd[0])
