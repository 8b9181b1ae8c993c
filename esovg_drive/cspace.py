"""Configuration space (C-space) of a rectangular vehicle among rectangular vehicles.

World frame, metres, radians (heading 0 along +x, counter-clockwise positive), speeds in
metres per second. The ego is reduced to its centre: each other vehicle's footprint grows
by the ego's footprint (an exact Minkowski sum for the ego's current heading) and a safety
margin, and is swept along its motion relative to the ego over a prediction horizon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from esovg_drive.geometry import FloatArray


@dataclass(frozen=True)
class Boxes:
    """Oriented rectangles, one row per vehicle: centres, headings, sizes and speeds."""

    center: FloatArray
    """``(N, 2)`` box centres, m."""
    heading: FloatArray
    """``(N,)`` headings, rad."""
    length: FloatArray
    """``(N,)`` lengths along the heading, m."""
    width: FloatArray
    """``(N,)`` widths, m."""
    speed: FloatArray
    """``(N,)`` speeds along the heading, m/s."""

    def __len__(self) -> int:
        return len(self.heading)

    @property
    def velocity(self) -> FloatArray:
        """``(N, 2)`` velocity vectors, m/s."""
        return self.speed[:, None] * np.column_stack([np.cos(self.heading), np.sin(self.heading)])

    def subset(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> Boxes:
        return Boxes(
            self.center[index],
            self.heading[index],
            self.length[index],
            self.width[index],
            self.speed[index],
        )


def box_corners(
    center: FloatArray, heading: FloatArray, length: FloatArray, width: FloatArray
) -> FloatArray:
    """``(N, 4, 2)`` corners of oriented boxes, counter-clockwise from the rear right.

    >>> box_corners(np.zeros((1, 2)), np.zeros(1), np.array([4.0]), np.array([2.0]))[0]
    array([[-2., -1.],
           [ 2., -1.],
           [ 2.,  1.],
           [-2.,  1.]])
    """
    hl = 0.5 * np.asarray(length, dtype=float)[:, None]
    hw = 0.5 * np.asarray(width, dtype=float)[:, None]
    local = np.stack(
        [np.hstack([-hl, -hw]), np.hstack([hl, -hw]), np.hstack([hl, hw]), np.hstack([-hl, hw])],
        axis=1,
    )
    c, s = np.cos(heading), np.sin(heading)
    x = c[:, None] * local[..., 0] - s[:, None] * local[..., 1]
    y = s[:, None] * local[..., 0] + c[:, None] * local[..., 1]
    return np.stack([x, y], axis=-1) + np.asarray(center, dtype=float)[:, None, :]


def _box_edges(heading: FloatArray, length: FloatArray, width: FloatArray) -> FloatArray:
    """``(N, 4, 2)`` edge vectors of boxes, counter-clockwise."""
    c, s = np.cos(heading), np.sin(heading)
    along = np.stack([c, s], axis=-1) * np.asarray(length, dtype=float)[:, None]
    across = np.stack([-s, c], axis=-1) * np.asarray(width, dtype=float)[:, None]
    return np.stack([along, across, -along, -across], axis=1)


def minkowski_sum_symmetric(centers: FloatArray, edges: FloatArray) -> FloatArray:
    """Vertices ``(N, E, 2)`` of Minkowski sums of centrally symmetric convex shapes.

    ``edges[n]`` holds the edge vectors of all the shapes summed for row ``n`` (boxes give
    four, a segment from ``-d/2`` to ``d/2`` gives ``d`` and ``-d``). The sum's edges are
    those vectors sorted by angle; being centrally symmetric, it is centred on the sum of
    the shapes' centres, ``centers[n]``. Zero vectors give repeated vertices.
    """
    angle = np.mod(np.arctan2(edges[..., 1], edges[..., 0]), 2 * np.pi)
    order = np.argsort(angle, axis=1, kind="stable")
    ordered = np.take_along_axis(edges, order[..., None], axis=1)
    vertices = np.cumsum(ordered, axis=1)
    # A centrally symmetric polygon is centred on its bounding box's middle (the mean of
    # the vertices is not: ties and the wrap of the angle order can unpair them).
    middle = 0.5 * (vertices.min(axis=1, keepdims=True) + vertices.max(axis=1, keepdims=True))
    return vertices - middle + centers[:, None, :]


#: How the ego's footprint is summed: exactly, or as its bounding box in each other
#: vehicle's frame (a conservative bound with 4 instead of 8 vertices per polygon).
FOOTPRINTS = ("exact", "aligned")


def _check_cspace_args(ego: Boxes, margin_m: float, horizon_s: float, footprint: str) -> None:
    if footprint not in FOOTPRINTS:
        raise ValueError(f"footprint: expected one of {', '.join(FOOTPRINTS)}, got {footprint!r}")
    if len(ego) != 1:
        raise ValueError(f"ego: expected exactly one box, got {len(ego)}")
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"margin_m: must be a finite number >= 0, got {margin_m}")
    if not (math.isfinite(horizon_s) and horizon_s >= 0):
        raise ValueError(f"horizon_s: must be a finite number >= 0, got {horizon_s}")


#: Corners of the unit box, counter-clockwise from the rear right, as (along, across).
_BOX = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def cspace_vertices(
    others: Boxes,
    ego: Boxes,
    margin_m: float = 0.0,
    horizon_s: float = 0.0,
    footprint: str = "exact",
) -> FloatArray:
    """``(N, V, 2)`` vertex rings of the convex C-space obstacles of :func:`cspace_polygons`.

    ``V`` is 4 (``"aligned"``, no sweep), 6 (``"aligned"``, swept), 8 (``"exact"``) or
    10 (``"exact"``, swept); rings may repeat a vertex (a sweep along an edge direction).
    Either orientation; see :func:`esovg_drive.convex.half_planes` for queries on them.
    """
    _check_cspace_args(ego, margin_m, horizon_s, footprint)
    n = len(others)
    ego_length = float(ego.length[0]) + 2 * margin_m
    ego_width = float(ego.width[0]) + 2 * margin_m
    centers = np.asarray(others.center, dtype=float)
    if footprint == "aligned":
        d = ego.heading[0] - others.heading
        c, s = np.abs(np.cos(d)), np.abs(np.sin(d))
        half_length = 0.5 * (others.length + ego_length * c + ego_width * s)
        half_width = 0.5 * (others.width + ego_length * s + ego_width * c)
        along = np.column_stack([np.cos(others.heading), np.sin(others.heading)])
        across = np.column_stack([-along[:, 1], along[:, 0]])
        if horizon_s > 0:
            # The box swept along its motion relative to the ego: the hull of the box now
            # and the box shifted by ``shift``, a hexagon. In the box's frame, with the
            # shift's components (p, q) >= 0 (reflected otherwise), counter-clockwise:
            # (-l,-w), (l,-w), (l+p,-w+q), (l+p,w+q), (-l+p,w+q), (-l,w).
            shift = (others.velocity - ego.velocity) * horizon_s
            p = np.sum(shift * along, axis=1)
            q = np.sum(shift * across, axis=1)
            sp = np.where(p < 0, -1.0, 1.0)[:, None]
            sq = np.where(q < 0, -1.0, 1.0)[:, None]
            hl, hw = half_length[:, None], half_width[:, None]
            ap, aq = np.abs(p)[:, None], np.abs(q)[:, None]
            x = np.hstack([-hl, hl, hl + ap, hl + ap, -hl + ap, -hl]) * sp
            y = np.hstack([-hw, -hw, -hw + aq, hw + aq, hw + aq, hw]) * sq
        else:
            x = _BOX[:, 0] * half_length[:, None]
            y = _BOX[:, 1] * half_width[:, None]
        return (
            centers[:, None, :]
            + x[..., None] * along[:, None, :]
            + y[..., None] * across[:, None, :]
        )
    parts = [
        _box_edges(others.heading, others.length, others.width),
        np.broadcast_to(
            _box_edges(ego.heading, np.array([ego_length]), np.array([ego_width])), (n, 4, 2)
        ),
    ]
    if horizon_s > 0:
        shift = (others.velocity - ego.velocity) * horizon_s
        parts.append(np.stack([shift, -shift], axis=1))
        centers = centers + 0.5 * shift
    return minkowski_sum_symmetric(centers, np.concatenate(parts, axis=1))


def polygons_from_vertices(vertices: FloatArray, check: bool = True) -> list[Polygon]:
    """Shapely polygons of convex vertex rings ``(N, V, 2)``. With ``check``, a ring that
    rounding made invalid (a sliver of self-overlap at a zero-length or parallel edge)
    becomes the hull of its vertices, the same convex polygon; without, the rings must be
    simple already (as the ``"aligned"`` rings of :func:`cspace_vertices` are)."""
    if len(vertices) == 0:
        return []
    polygons = shapely.polygons(vertices)
    if not check:
        return list(polygons)
    bad = ~shapely.is_valid(polygons)
    if bad.any():
        k = np.flatnonzero(bad)
        rows = np.repeat(np.arange(len(k)), vertices.shape[1])
        polygons[k] = shapely.convex_hull(
            shapely.multipoints(vertices[k].reshape(-1, 2), indices=rows)
        )
    return list(polygons)


def cspace_polygons(
    others: Boxes,
    ego: Boxes,
    margin_m: float = 0.0,
    horizon_s: float = 0.0,
    footprint: str = "exact",
) -> list[Polygon]:
    """C-space obstacles of ``others`` for the centre of the single box ``ego``.

    Each polygon is the Minkowski sum of the other vehicle's footprint and the ego's
    footprint grown by ``margin_m`` on every side, at the ego's current heading, swept along
    the other vehicle's motion relative to the ego over ``horizon_s`` at constant velocity
    (the region it covers in a frame moving with the ego, from now to ``horizon_s``). With
    ``horizon_s = 0`` it is the exact C-space obstacle of a translating ego. All the shapes
    are centrally symmetric, so the sum is computed exactly from sorted edge vectors.

    ``footprint="aligned"`` sums the ego's bounding box in each other vehicle's frame
    instead of its footprint: a rectangle (a hexagon when swept) that contains the exact
    polygon and exceeds it by at most ``L sin|d|`` for a heading difference ``d`` (9 cm at 1
    degree for a 5 m car), with half the vertices, so half the graph nodes.
    """
    vertices = cspace_vertices(others, ego, margin_m, horizon_s, footprint)
    return polygons_from_vertices(vertices, check=footprint != "aligned")


def boxes_overlap(
    center_a: FloatArray,
    heading_a: FloatArray,
    size_a: FloatArray,
    center_b: FloatArray,
    heading_b: FloatArray,
    size_b: FloatArray,
) -> NDArray[np.bool_]:
    """Whether oriented boxes A and B overlap (interiors), element-wise with broadcasting.

    ``center_*`` are ``(..., 2)``, ``heading_*`` ``(...)`` in radians and ``size_*``
    ``(..., 2)`` as ``(length, width)`` in metres. Separating-axis test on the four edge
    normals; boxes that only touch do not overlap.

    >>> a = (np.zeros(2), 0.0, np.array([4.0, 2.0]))
    >>> bool(boxes_overlap(*a, np.array([2.9, 0.0]), np.pi / 2, np.array([4.0, 2.0])))
    True
    >>> bool(boxes_overlap(*a, np.array([3.0, 0.0]), np.pi / 2, np.array([4.0, 2.0])))
    False
    """
    ha = np.asarray(heading_a, dtype=float)
    hb = np.asarray(heading_b, dtype=float)
    size_a = np.asarray(size_a, dtype=float)
    size_b = np.asarray(size_b, dtype=float)
    d = np.asarray(center_b, dtype=float) - np.asarray(center_a, dtype=float)
    ua = np.stack([np.cos(ha), np.sin(ha)], axis=-1)
    va = np.stack([-np.sin(ha), np.cos(ha)], axis=-1)
    ub = np.stack([np.cos(hb), np.sin(hb)], axis=-1)
    vb = np.stack([-np.sin(hb), np.cos(hb)], axis=-1)
    la, wa = 0.5 * size_a[..., 0], 0.5 * size_a[..., 1]
    lb, wb = 0.5 * size_b[..., 0], 0.5 * size_b[..., 1]

    def dot(x: FloatArray, y: FloatArray) -> FloatArray:
        return np.sum(x * y, axis=-1)

    separated = np.zeros(np.broadcast(d[..., 0], ha, hb).shape, dtype=bool)
    for axis in (ua, va, ub, vb):
        reach_a = la * np.abs(dot(ua, axis)) + wa * np.abs(dot(va, axis))
        reach_b = lb * np.abs(dot(ub, axis)) + wb * np.abs(dot(vb, axis))
        separated |= np.abs(dot(d, axis)) >= reach_a + reach_b
    return ~separated
