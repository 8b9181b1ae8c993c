"""Exact point location against rings: inside a polygon, outside the region, on a boundary."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.jit import jit_enabled
from esovg_drive.predicates import orient
from esovg_drive.rings import Rings

#: (point, group) pairs evaluated per numpy batch; bounds peak memory.
BATCH_PAIRS = 1 << 18


def expand_groups(seg: IntArray, grp: IntArray, rings: Rings) -> tuple[IntArray, IntArray]:
    """Expand (item, group) pairs into (item, edge) pairs."""
    sizes = rings.group_stop[grp] - rings.group_start[grp]
    total = int(sizes.sum())
    offsets = np.arange(total) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    return np.repeat(seg, sizes), np.repeat(rings.group_start[grp], sizes) + offsets


@dataclass(frozen=True)
class PointLocation:
    """Where points lie against the rings: exact, from a crossing count per polygon.

    ``inside_point, inside_owner``: pairs (point, obstacle) with the point in the
    obstacle's interior. ``outside_region``: per point, strictly outside the region (all
    false without one). ``contact_point, contact_edge, contact_vertex``: each place where a
    point lies on a boundary, a ring vertex (``contact_vertex`` true, the point is vertex
    ``contact_edge``) or the inside of edge ``contact_edge``.
    """

    inside_point: IntArray
    inside_owner: IntArray
    outside_region: NDArray[np.bool_]
    contact_point: IntArray
    contact_edge: IntArray
    contact_vertex: NDArray[np.bool_]

    def n_contacts(self, n_points: int) -> IntArray:
        return np.bincount(self.contact_point, minlength=n_points)


def locate_points(
    xy: FloatArray, rings: Rings, has_region: bool, own: IntArray | None = None
) -> PointLocation:
    """Locate every point of ``xy`` against every ring (see :class:`PointLocation`).

    A horizontal ray to the right of the point counts its crossings with each polygon's
    edges (half-open in y), and on-boundary contacts are found among the same edges.
    With ``own`` (the points are ring vertices of polygons ``own``), each point is
    located against the other polygons only, and against an obstacle only when inside
    its bounding box: ``outside_region`` is then only meaningful for obstacle vertices.
    """
    n = len(xy)
    box = rings.group_box
    g_owner = rings.group_owner
    owner_box = None
    if own is not None and len(box):
        width = int(g_owner.max(initial=-1)) + 2
        owner_box = np.empty((width, 4))
        owner_box[:, :2], owner_box[:, 2:] = np.inf, -np.inf
        np.minimum.at(owner_box[:, 0], g_owner, box[:, 0])
        np.minimum.at(owner_box[:, 1], g_owner, box[:, 1])
        np.maximum.at(owner_box[:, 2], g_owner, box[:, 2])
        np.maximum.at(owner_box[:, 3], g_owner, box[:, 3])
    if jit_enabled() and n and len(box):
        from esovg_drive.kernels import locate_filter

        fast = locate_filter(xy, rings, own, owner_box)
        if fast is not None:
            con_p, con_e, con_v, in_region, ins_p, ins_o = fast
            return PointLocation(
                inside_point=ins_p,
                inside_owner=ins_o,
                outside_region=~in_region if has_region else np.zeros(n, dtype=bool),
                contact_point=con_p,
                contact_edge=con_e,
                contact_vertex=con_v,
            )
    seg_parts, grp_parts = [], []
    step = max(1, BATCH_PAIRS // max(1, len(box)))
    for s in range(0, n, step):
        pts = xy[s : s + step]
        ray = (
            (box[None, :, 1] <= pts[:, 1, None])
            & (box[None, :, 3] >= pts[:, 1, None])
            & (box[None, :, 2] >= pts[:, 0, None])
        )
        if own is not None and owner_box is not None:
            mine = own[s : s + step]
            ob = owner_box[g_owner]
            ray &= g_owner[None, :] != mine[:, None]
            ray &= (g_owner[None, :] == -1) | (
                (ob[None, :, 0] <= pts[:, 0, None])
                & (ob[None, :, 2] >= pts[:, 0, None])
                & (ob[None, :, 1] <= pts[:, 1, None])
                & (ob[None, :, 3] >= pts[:, 1, None])
            )
        i, g = np.nonzero(ray)
        seg_parts.append(i + s)
        grp_parts.append(g)
    i, e = expand_groups(
        np.concatenate(seg_parts) if seg_parts else np.zeros(0, np.intp),
        np.concatenate(grp_parts) if grp_parts else np.zeros(0, np.intp),
        rings,
    )
    x, y = xy[i, 0], xy[i, 1]
    a, b = rings.vertex[e], rings.vertex[rings.next_index[e]]
    at_a = (a[:, 0] == x) & (a[:, 1] == y)
    at_b = (b[:, 0] == x) & (b[:, 1] == y)
    in_box = (
        (np.minimum(a[:, 0], b[:, 0]) <= x)
        & (np.maximum(a[:, 0], b[:, 0]) >= x)
        & (np.minimum(a[:, 1], b[:, 1]) <= y)
        & (np.maximum(a[:, 1], b[:, 1]) >= y)
    )
    up = (a[:, 1] <= y) & (b[:, 1] > y)
    down = (b[:, 1] <= y) & (a[:, 1] > y)
    need = np.flatnonzero((up | down | in_box) & ~at_a & ~at_b)
    o = np.zeros(len(i), dtype=np.int8)
    o[need] = orient(a[need, 0], a[need, 1], b[need, 0], b[need, 1], x[need], y[need])
    on_inner = in_box & (o == 0) & ~at_a & ~at_b
    right = (up & (o > 0)) | (down & (o < 0))
    owner = rings.owner[e]
    key = i * (int(owner.max(initial=-1)) + 2) + (owner + 1)
    keys, inverse = np.unique(key, return_inverse=True)
    crossings = np.bincount(inverse, weights=right, minlength=len(keys))
    boundary = np.bincount(inverse, weights=at_a | on_inner, minlength=len(keys)) > 0
    width = int(owner.max(initial=-1)) + 2
    k_point, k_owner = keys // width, keys % width - 1
    odd = crossings % 2 == 1
    obstacle = (k_owner >= 0) & odd & ~boundary
    outside = np.zeros(n, dtype=bool)
    if has_region:
        in_region = np.zeros(n, dtype=bool)
        reg = k_owner == -1
        in_region[k_point[reg]] = odd[reg] | boundary[reg]
        outside = ~in_region
    contact = at_a | on_inner
    return PointLocation(
        inside_point=k_point[obstacle].astype(np.intp),
        inside_owner=k_owner[obstacle].astype(np.intp),
        outside_region=outside,
        contact_point=i[contact].astype(np.intp),
        contact_edge=e[contact].astype(np.intp),
        contact_vertex=at_a[contact],
    )
