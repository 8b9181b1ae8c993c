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

from esovg_drive.convex import HalfPlanes, half_planes
from esovg_drive.geometry import FloatArray, IntArray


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


#: How the ego's footprint is summed: exactly, as its bounding box in each other
#: vehicle's frame (a conservative bound with 4 instead of 8 vertices per polygon), or
#: ``"auto"``: the bounding box where it exceeds the exact sum by at most ``max_excess_m``,
#: exactly elsewhere (a cone or a car at an angle to the ego).
FOOTPRINTS = ("exact", "aligned", "auto")
#: The default ``max_excess_m`` of ``"auto"`` (m).
MAX_EXCESS_M = 0.1


def aligned_excess(others: Boxes, ego: Boxes, margin_m: float = 0.0) -> FloatArray:
    """``(N,)`` how far (m) the ``"aligned"`` polygons reach beyond the exact ones: the
    Hausdorff distance of the ego's grown footprint to its bounding box in the other's
    frame, ``L |sin 2d| / 2`` for the ego's grown length ``L`` and heading difference ``d``
    (a Minkowski sum with the same box keeps it)."""
    grown = float(max(ego.length[0], ego.width[0])) + 2 * margin_m
    d = float(ego.heading[0]) - np.asarray(others.heading, dtype=float)
    return 0.5 * grown * np.abs(np.sin(2 * d))  # type: ignore[no-any-return]


def _check_cspace_args(
    ego: Boxes, margin_m: float, horizon_s: float, footprint: str, max_excess_m: float = 0.0
) -> None:
    if not (math.isfinite(max_excess_m) and max_excess_m >= 0):
        raise ValueError(f"max_excess_m: must be a finite number >= 0, got {max_excess_m}")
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
    max_excess_m: float = MAX_EXCESS_M,
) -> FloatArray:
    """``(N, V, 2)`` vertex rings of the convex C-space obstacles of :func:`cspace_polygons`.

    ``V`` is 4 (``"aligned"``, no sweep), 6 (``"aligned"``, swept), 8 (``"exact"``) or
    10 (``"exact"``, swept); ``"auto"`` gives 4 or 6 where every ring is aligned, else 8 or
    10, repeating the last vertex of its aligned rings. Rings may repeat a vertex (a sweep
    along an edge direction). Either orientation; see
    :func:`esovg_drive.convex.half_planes` for queries on them.
    """
    _check_cspace_args(ego, margin_m, horizon_s, footprint, max_excess_m)
    if footprint != "exact":
        obstacles = cspace_obstacles(others, ego, margin_m, horizon_s, footprint, max_excess_m)
        return obstacles.swept_rings
    n = len(others)
    ego_length = float(ego.length[0]) + 2 * margin_m
    ego_width = float(ego.width[0]) + 2 * margin_m
    centers = np.asarray(others.center, dtype=float)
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


@dataclass(frozen=True)
class CSpaceObstacles:
    """Convex C-space obstacles of ``N`` vehicles for the ego's centre, now and swept over
    the prediction horizon, as vertex rings (for shapely) and as half-planes (for the
    array queries of :mod:`esovg_drive.convex`). World frame, metres."""

    present_rings: FloatArray
    """``(N, V, 2)`` rings at the present positions (:func:`cspace_vertices`, horizon 0)."""
    swept_rings: FloatArray
    """``(N, W, 2)`` rings swept over the horizon (the present ones when it is 0)."""
    present: HalfPlanes
    swept: HalfPlanes


def cspace_obstacles(
    others: Boxes,
    ego: Boxes,
    margin_m: float = 0.0,
    horizon_s: float = 0.0,
    footprint: str = "exact",
    max_excess_m: float = MAX_EXCESS_M,
) -> CSpaceObstacles:
    """The obstacles of :func:`cspace_vertices` at horizon 0 and ``horizon_s``, with their
    half-planes; for ``footprint="aligned"`` the half-planes come in closed form (the box's
    four sides, and for a sweep the two sides along the displacement), so all of it costs
    about as much as the rings alone. ``"auto"`` replaces the aligned rows whose
    :func:`aligned_excess` is above ``max_excess_m`` by exact ones."""
    _check_cspace_args(ego, margin_m, horizon_s, footprint, max_excess_m)
    if footprint == "aligned":
        return _aligned_obstacles(others, ego, margin_m, horizon_s)
    if footprint == "auto":
        return _auto_obstacles(others, ego, margin_m, horizon_s, max_excess_m)
    present_rings = cspace_vertices(others, ego, margin_m, 0.0, footprint)
    present = half_planes(present_rings)
    if horizon_s <= 0:
        return CSpaceObstacles(present_rings, present_rings, present, present)
    swept_rings = cspace_vertices(others, ego, margin_m, horizon_s, footprint)
    return CSpaceObstacles(present_rings, swept_rings, present, half_planes(swept_rings))


# The aligned rings in a box's frame (along, across), counter-clockwise from the rear
# right: the present box's corners are (_BX * l, _BY * w). Swept along its motion relative
# to the ego it is the hull of the box now and the box shifted by the displacement, a
# hexagon; for a displacement (p, q) >= 0 (reflected otherwise) its corners are
# (_HX * l + _HP * p, _HY * w + _HQ * q): (-l,-w), (l,-w), (l+p,-w+q), (l+p,w+q),
# (-l+p,w+q), (-l,w).
_BX, _BY = _BOX[:, 0], _BOX[:, 1]
_HX = np.array([-1.0, 1.0, 1.0, 1.0, -1.0, -1.0])
_HP = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 0.0])
_HY = np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
_HQ = _HP
# Side normals in the box's frame, n = a * along + b * across: front, back, left, right.
_SA = np.array([1.0, -1.0, 0.0, 0.0])
_SB = np.array([0.0, 0.0, 1.0, -1.0])


def _aligned_obstacles(
    others: Boxes, ego: Boxes, margin_m: float, horizon_s: float
) -> CSpaceObstacles:
    """:func:`cspace_obstacles` for the aligned footprint, with few array operations (it
    runs every step). A half-plane ``n . x <= c . n + l |a| + w |b| + max(0, s . n)`` per
    side ``n = a u + b v`` (``u`` along the box, ``v`` across, ``c`` its centre, ``s`` the
    displacement): the box's four sides, and for a sweep the two along the displacement."""
    n = len(others)
    ego_length = float(ego.length[0]) + 2 * margin_m
    ego_width = float(ego.width[0]) + 2 * margin_m
    heading = np.asarray(others.heading, dtype=float)
    cos, sin = np.cos(heading)[:, None], np.sin(heading)[:, None]
    turn = float(ego.heading[0]) - heading
    tc, ts = np.abs(np.cos(turn)), np.abs(np.sin(turn))
    hl = (0.5 * (others.length + ego_length * tc + ego_width * ts))[:, None]
    hw = (0.5 * (others.width + ego_length * ts + ego_width * tc))[:, None]
    cx, cy = others.center[:, :1], others.center[:, 1:]

    def world(x: FloatArray, y: FloatArray) -> FloatArray:
        out = np.empty((*x.shape, 2))
        out[..., 0] = cx + x * cos - y * sin
        out[..., 1] = cy + x * sin + y * cos
        return out

    present_rings = world(_BX * hl, _BY * hw)
    cu = cx * cos + cy * sin
    cv = cy * cos - cx * sin
    if horizon_s > 0:
        ego_heading, ego_speed = float(ego.heading[0]), float(ego.speed[0])
        vx = others.speed[:, None] * cos - ego_speed * math.cos(ego_heading)
        vy = others.speed[:, None] * sin - ego_speed * math.sin(ego_heading)
        p = (vx * cos + vy * sin) * horizon_s
        q = (vy * cos - vx * sin) * horizon_s
        sp = np.where(p < 0, -1.0, 1.0)
        sq = np.where(q < 0, -1.0, 1.0)
        swept_rings = world((_HX * hl + _HP * np.abs(p)) * sp, (_HY * hw + _HQ * np.abs(q)) * sq)
        a = np.empty((n, 6))
        b = np.empty((n, 6))
        a[:, :4], b[:, :4] = _SA, _SB
        a[:, 4:5], b[:, 4:5] = q, -p
        a[:, 5:6], b[:, 5:6] = -q, p
    else:
        swept_rings = present_rings
        a = np.broadcast_to(_SA, (n, 4))
        b = np.broadcast_to(_SB, (n, 4))
    normal = np.empty((*a.shape, 2))
    normal[..., 0] = a * cos - b * sin
    normal[..., 1] = a * sin + b * cos
    base = cu * a + cv * b + hl * np.abs(a) + hw * np.abs(b)
    present = HalfPlanes(normal[:, :4], base[:, :4])
    if horizon_s <= 0:
        return CSpaceObstacles(present_rings, swept_rings, present, present)
    offset = base + np.maximum(a * p + b * q, 0.0)
    offset[(a == 0.0) & (b == 0.0)] = 1.0  # no displacement: no side along it
    return CSpaceObstacles(present_rings, swept_rings, present, HalfPlanes(normal, offset))


def _padded(rings: FloatArray, size: int) -> FloatArray:
    """Rings of ``size`` vertices, the last vertex repeated."""
    extra = size - rings.shape[1]
    if extra == 0:
        return rings
    return np.concatenate([rings, np.repeat(rings[:, -1:], extra, axis=1)], axis=1)


def padded_planes(planes: HalfPlanes, size: int) -> HalfPlanes:
    """``size`` half-planes per polygon, padded with ones every point meets."""
    extra = size - planes.offset.shape[1]
    if extra == 0:
        return planes
    normal = np.pad(planes.normal, ((0, 0), (0, extra), (0, 0)))
    offset = np.pad(planes.offset, ((0, 0), (0, extra)), constant_values=1.0)
    return HalfPlanes(normal, offset)


def _auto_obstacles(
    others: Boxes, ego: Boxes, margin_m: float, horizon_s: float, max_excess_m: float
) -> CSpaceObstacles:
    """Aligned obstacles, with the rows whose excess is above ``max_excess_m`` exact."""
    aligned = _aligned_obstacles(others, ego, margin_m, horizon_s)
    rotated = np.flatnonzero(aligned_excess(others, ego, margin_m) > max_excess_m)
    if len(rotated) == 0:
        return aligned
    exact = cspace_obstacles(others.subset(rotated), ego, margin_m, horizon_s, "exact")
    return stack_rows([(np.arange(len(others)), aligned), (rotated, exact)], len(others))


def turned_ego(ego: Boxes, slack_rad: float, margin_m: float = 0.0) -> Boxes:
    """The ego's box grown so that, grown by ``margin_m`` as the C-space does, it holds the
    ego's box grown by ``margin_m`` and turned by up to ``slack_rad`` either way (< pi/2):
    the bounding box, in its own frame, of that box rotated by every angle up to
    ``slack_rad`` (an extent ``a cos t + b sin t`` peaks at ``t = atan(b / a)``, its
    diagonal, when that angle is within the slack)."""
    grown_l, grown_w = ego.length + 2 * margin_m, ego.width + 2 * margin_m

    def extent(a: FloatArray, b: FloatArray) -> FloatArray:
        at_slack = a * math.cos(slack_rad) + b * math.sin(slack_rad)
        return np.where(np.arctan2(b, a) <= slack_rad, np.hypot(a, b), at_slack)

    length = extent(grown_l, grown_w) - 2 * margin_m
    width = extent(grown_w, grown_l) - 2 * margin_m
    return Boxes(ego.center, ego.heading, length, width, ego.speed)


def stack_rows(parts: list[tuple[IntArray, CSpaceObstacles]], n: int) -> CSpaceObstacles:
    """The obstacles of several calls as one, row ``rows[k]`` from part ``k``'s row ``k``
    (a later part's where rows repeat); rings padded (last vertex repeated) and half-planes
    padded (met everywhere) to the largest part's size."""
    v_present = max(p.present_rings.shape[1] for _, p in parts)
    v_swept = max(p.swept_rings.shape[1] for _, p in parts)
    e_present = max(p.present.offset.shape[1] for _, p in parts)
    e_swept = max(p.swept.offset.shape[1] for _, p in parts)
    present_rings = np.zeros((n, v_present, 2))
    swept_rings = np.zeros((n, v_swept, 2))
    present = HalfPlanes(np.zeros((n, e_present, 2)), np.ones((n, e_present)))
    swept = HalfPlanes(np.zeros((n, e_swept, 2)), np.ones((n, e_swept)))
    for rows, part in parts:
        present_rings[rows] = _padded(part.present_rings, v_present)
        swept_rings[rows] = _padded(part.swept_rings, v_swept)
        for out, mine, size in ((present, part.present, e_present), (swept, part.swept, e_swept)):
            padded = padded_planes(mine, size)
            out.normal[rows] = padded.normal
            out.offset[rows] = padded.offset
    return CSpaceObstacles(present_rings, swept_rings, present, swept)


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
    max_excess_m: float = MAX_EXCESS_M,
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
    polygon and exceeds it by ``L |sin 2d| / 2`` for a heading difference ``d`` and the
    ego's grown length ``L`` (9 cm at 1 degree for a 5 m car), with half the vertices, so
    half the graph nodes. ``"auto"`` uses it where that is at most ``max_excess_m``, the exact
    sum elsewhere.
    """
    vertices = cspace_vertices(others, ego, margin_m, horizon_s, footprint, max_excess_m)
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
    normals, in plain floating point: boxes that only touch do not overlap when their sides
    are axis-aligned, and are found either way within rounding otherwise.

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
    dx, dy = d[..., 0], d[..., 1]
    ca, sa, cb, sb = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    la, wa = 0.5 * size_a[..., 0], 0.5 * size_a[..., 1]
    lb, wb = 0.5 * size_b[..., 0], 0.5 * size_b[..., 1]
    # The axes' dot products through the heading difference: u_a . u_b = v_a . v_b = cos,
    # v_a . u_b = -(u_a . v_b) = sin.
    cos = np.abs(ca * cb + sa * sb)
    sin = np.abs(ca * sb - sa * cb)
    return (
        (np.abs(dx * ca + dy * sa) < la + lb * cos + wb * sin)  # along A
        & (np.abs(dy * ca - dx * sa) < wa + lb * sin + wb * cos)  # across A
        & (np.abs(dx * cb + dy * sb) < la * cos + wa * sin + lb)  # along B
        & (np.abs(dy * cb - dx * sb) < la * sin + wa * cos + wb)  # across B
    )
