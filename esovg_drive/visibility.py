"""Exact segment visibility against oriented rings, vectorised with numpy.

A segment ``p q`` is *free* when no point of it lies in the forbidden set (the interior
of an obstacle, or outside the region). It may touch vertices and run along edges. The
test, for segments whose endpoints are not themselves forbidden, is exact up to the
sign of double-precision orientation determinants:

* the segment is blocked if it properly crosses an edge;
* otherwise it can only enter the forbidden set where it touches the boundary at a
  vertex, or at an endpoint lying inside an edge: there the direction of the segment
  is tested against the forbidden wedge (or half-plane) of that vertex.

Between such contacts the open segment never meets the boundary, so it is either all
free or all forbidden there, and the contact tests decide which.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from esovg_drive.geometry import FloatArray, IntArray, Rings

#: Candidate (segment, edge) pairs evaluated per numpy batch; bounds peak memory.
BATCH_PAIRS = 1 << 18
#: Up to this many (segment, edge) pairs, all are tested without the bounding-box filter.
SMALL_PAIRS = 1 << 13


def _cross(ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray) -> FloatArray:
    return ax * by - ay * bx


def _opposite(a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
    return ((a > 0) & (b < 0)) | ((a < 0) & (b > 0))


def _in_pinch(rings: Rings, e: int, ux: float, uy: float) -> bool:
    """Whether direction ``u`` from a point shared by several ring vertices is forbidden.

    Each polygon (a merged obstacle, or the region with all its parts) is judged on its own
    rings at the point, and the direction is forbidden when any of them forbids it. Within
    one polygon the edges at the point cut its neighbourhood into sectors: outgoing edges
    have the forbidden side counter-clockwise of them, incoming edges (reversed) clockwise,
    so the first edge met turning clockwise from ``u`` decides.
    """
    occurrences = np.flatnonzero(rings.location == rings.location[e])
    x = rings.vertex[e]
    for owner in np.unique(rings.owner[occurrences]).tolist():
        own = occurrences[rings.owner[occurrences] == owner]
        out = rings.vertex[rings.next_index[own]] - x
        back = rings.vertex[rings.prev_index[own]] - x
        dirs = np.concatenate([out, back])
        cross = dirs[:, 0] * uy - dirs[:, 1] * ux  # > 0: u counter-clockwise of the edge
        dot = dirs[:, 0] * ux + dirs[:, 1] * uy
        if np.any((cross == 0) & (dot > 0)):
            continue  # along an edge of this polygon: on its boundary
        ccw_angle = np.mod(np.arctan2(cross, dot), 2 * np.pi)  # from the edge to u
        if int(np.argmin(ccw_angle)) < len(out):
            return True
    return False


def _in_wedge(rings: Rings, e: IntArray, ux: FloatArray, uy: FloatArray) -> NDArray[np.bool_]:
    """Whether direction ``u`` from vertex ``e`` points strictly into the forbidden side."""
    inside = _in_single_wedge(rings, e, ux, uy)
    for k in np.flatnonzero(rings.shared[e]).tolist():
        inside[k] = _in_pinch(rings, int(e[k]), float(ux[k]), float(uy[k]))
    return inside


def _in_single_wedge(
    rings: Rings, e: IntArray, ux: FloatArray, uy: FloatArray
) -> NDArray[np.bool_]:
    v = rings.vertex[e]
    out = rings.vertex[rings.next_index[e]] - v
    back = rings.vertex[rings.prev_index[e]] - v
    c_out = _cross(out[:, 0], out[:, 1], ux, uy)  # > 0: u left of the outgoing edge
    c_back = _cross(ux, uy, back[:, 0], back[:, 1])  # > 0: u right of the reversed incoming edge
    convex = rings.turn[e] > 0
    return np.where(convex, (c_out > 0) & (c_back > 0), (c_out > 0) | (c_back > 0))


def _candidate_pairs(p: FloatArray, q: FloatArray, rings: Rings) -> tuple[IntArray, IntArray]:
    """(segment, group) pairs whose bounding boxes meet and whose group box the line touches."""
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
        # Drop pairs whose box lies strictly on one side of the segment's line.
        d = q[m] - p[m]
        all_pos = np.ones(len(m), dtype=bool)
        all_neg = np.ones(len(m), dtype=bool)
        for cx, cy in ((0, 1), (2, 1), (2, 3), (0, 3)):
            o = _cross(d[:, 0], d[:, 1], box[g, cx] - p[m, 0], box[g, cy] - p[m, 1])
            all_pos &= o > 0
            all_neg &= o < 0
        touch = ~(all_pos | all_neg)
        seg_parts.append(m[touch])
        grp_parts.append(g[touch])
    return np.concatenate(seg_parts), np.concatenate(grp_parts)


def _expand_groups(seg: IntArray, grp: IntArray, rings: Rings) -> tuple[IntArray, IntArray]:
    """Expand (segment, group) pairs into (segment, edge) pairs."""
    sizes = rings.group_stop[grp] - rings.group_start[grp]
    total = int(sizes.sum())
    offsets = np.arange(total) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    return np.repeat(seg, sizes), np.repeat(rings.group_start[grp], sizes) + offsets


def _blocking(
    p: FloatArray, q: FloatArray, m: IntArray, e: IntArray, rings: Rings
) -> NDArray[np.bool_]:
    """For each (segment m, edge e) pair: does edge e or its start vertex block segment m?"""
    px, py = p[m, 0], p[m, 1]
    dx, dy = q[m, 0] - px, q[m, 1] - py
    a = rings.vertex[e]
    b = rings.vertex[rings.next_index[e]]
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    o_a = _cross(dx, dy, ax - px, ay - py)
    o_b = _cross(dx, dy, bx - px, by - py)
    # Which side of the edge the segment's endpoints lie on, against the input edge's line.
    la = rings.line_start[e]
    ld = rings.line_end[e] - la
    o_p = _cross(ld[:, 0], ld[:, 1], px - la[:, 0], py - la[:, 1])
    o_q = _cross(ld[:, 0], ld[:, 1], q[m, 0] - la[:, 0], q[m, 1] - la[:, 1])
    blocked = _opposite(o_a, o_b) & _opposite(o_p, o_q)

    # Vertex a on the closed segment: test the segment's direction at that contact.
    along = (ax - px) * dx + (ay - py) * dy
    length2 = dx * dx + dy * dy
    on_seg = (o_a == 0) & (along >= 0) & (along <= length2)
    k = np.flatnonzero(on_seg & ~blocked)
    if len(k):
        at_p = (ax[k] == px[k]) & (ay[k] == py[k])
        at_q = (ax[k] == q[m[k], 0]) & (ay[k] == q[m[k], 1])
        fwd = _in_wedge(rings, e[k], dx[k], dy[k])
        bwd = _in_wedge(rings, e[k], -dx[k], -dy[k])
        blocked[k] = np.where(at_p, fwd, np.where(at_q, bwd, fwd | bwd))

    # An endpoint strictly inside edge a-b: the forbidden side is the half-plane left of it.
    ex, ey = bx - ax, by - ay
    elen2 = ex * ex + ey * ey
    s_p = (px - ax) * ex + (py - ay) * ey
    s_q = (q[m, 0] - ax) * ex + (q[m, 1] - ay) * ey
    c = _cross(ld[:, 0], ld[:, 1], dx, dy)
    blocked |= (o_p == 0) & (s_p > 0) & (s_p < elen2) & (c > 0)
    blocked |= (o_q == 0) & (s_q > 0) & (s_q < elen2) & (c < 0)
    return blocked


def blocking_pairs(p: FloatArray, q: FloatArray, rings: Rings) -> tuple[IntArray, IntArray]:
    """All (segment, edge) pairs where edge or vertex ``e`` blocks segment ``p[m] q[m]``.

    ``p`` and ``q`` are ``(M, 2)`` arrays of segment endpoints, none of them inside the
    forbidden set, with ``p[m] != q[m]``.
    """
    if len(p) * rings.n_edges <= SMALL_PAIRS:
        # Small problems: every pair at once is cheaper than the bounding-box filter.
        m = np.repeat(np.arange(len(p)), rings.n_edges)
        e = np.tile(np.arange(rings.n_edges), len(p))
        hit = _blocking(p, q, m, e, rings)
        return m[hit], e[hit]
    seg, grp = _candidate_pairs(p, q, rings)
    seg_out: list[IntArray] = []
    edge_out: list[IntArray] = []
    if len(seg) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    sizes = rings.group_stop[grp] - rings.group_start[grp]
    bounds = np.searchsorted(
        np.cumsum(sizes), np.arange(BATCH_PAIRS, int(sizes.sum()), BATCH_PAIRS)
    )
    for sg, gg in zip(np.split(seg, bounds), np.split(grp, bounds), strict=True):
        m, e = _expand_groups(sg, gg, rings)
        hit = _blocking(p, q, m, e, rings)
        seg_out.append(m[hit])
        edge_out.append(e[hit])
    return np.concatenate(seg_out), np.concatenate(edge_out)


def segments_blocked(p: FloatArray, q: FloatArray, rings: Rings) -> NDArray[np.bool_]:
    """``(M,)`` mask of the segments ``p[m] q[m]`` that enter the forbidden set."""
    seg, _ = blocking_pairs(p, q, rings)
    blocked = np.zeros(len(p), dtype=bool)
    blocked[seg] = True
    return blocked


def tangent_at(
    x: FloatArray, prev_pt: FloatArray, next_pt: FloatArray, ux: FloatArray, uy: FloatArray
) -> NDArray[np.bool_]:
    """Whether the line through vertex ``x`` along ``u`` has both ring neighbours on one side.

    A shortest path that bends at a vertex runs along such supporting lines on both sides
    of it, so segments that are not tangent at an intermediate path vertex can be dropped.
    """
    s_prev = _cross(ux, uy, prev_pt[:, 0] - x[:, 0], prev_pt[:, 1] - x[:, 1])
    s_next = _cross(ux, uy, next_pt[:, 0] - x[:, 0], next_pt[:, 1] - x[:, 1])
    return ~_opposite(s_prev, s_next)


def visible_pairs(
    nodes: FloatArray,
    tangent: NDArray[np.bool_],
    prev_pt: FloatArray,
    next_pt: FloatArray,
    rings: Rings,
) -> tuple[IntArray, IntArray]:
    """Edges ``(i, j)``, ``i < j``, of the reduced visibility graph over ``nodes``.

    Node ``k`` with ``tangent[k]`` true is a convex obstacle vertex with ring neighbours
    ``prev_pt[k]`` and ``next_pt[k]``; its edges must be tangent there. The other nodes
    (start, goal, vertices shared by several rings) keep every free edge.
    """
    n = len(nodes)
    i, j = np.triu_indices(n, 1)
    d = nodes[j] - nodes[i]
    keep = np.ones(len(i), dtype=bool)
    ti = tangent[i]
    keep[ti] &= tangent_at(nodes[i[ti]], prev_pt[i[ti]], next_pt[i[ti]], d[ti, 0], d[ti, 1])
    tj = tangent[j]
    keep[tj] &= tangent_at(nodes[j[tj]], prev_pt[j[tj]], next_pt[j[tj]], d[tj, 0], d[tj, 1])
    i, j = i[keep], j[keep]
    blocked = segments_blocked(nodes[i], nodes[j], rings)
    return i[~blocked], j[~blocked]
