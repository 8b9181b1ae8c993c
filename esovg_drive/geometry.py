"""Plane geometry of the planner: input checking, the equilateral space, obstacle rings.

Every coordinate is in one planar world frame, in the caller's length unit (metres in
the simulator). Obstacles are closed sets whose interiors are forbidden; obstacles that
overlap or touch are merged, so the forbidden set is the interior of their union.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Edges of one ring are cut into groups of at most this many for the bounding-box filter.
GROUP_SIZE = 8


class InvalidInputError(ValueError):
    """Bad input to the planner; the message starts with the offending argument's name."""


def as_point(value: Any, name: str) -> FloatArray:
    """Return ``value`` as a finite ``(2,)`` float array or raise naming ``name``."""
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: expected an (x, y) pair of numbers, got {value!r}"
        ) from exc
    if point.shape != (2,):
        raise InvalidInputError(f"{name}: expected an (x, y) pair, got shape {point.shape}")
    if not np.all(np.isfinite(point)):
        raise InvalidInputError(f"{name}: coordinates must be finite, got {point.tolist()}")
    return point


def _polygon_from_vertices(value: Any, name: str) -> Polygon:
    try:
        vertices = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: expected a shapely Polygon or an (N, 2) array of vertices"
        ) from exc
    if vertices.ndim != 2 or vertices.shape[1] != 2:
        raise InvalidInputError(
            f"{name}: expected an (N, 2) array of vertices, got shape {vertices.shape}"
        )
    if not np.all(np.isfinite(vertices)):
        raise InvalidInputError(f"{name}: vertex coordinates must be finite")
    if len(np.unique(vertices, axis=0)) < 3:
        raise InvalidInputError(f"{name}: a polygon needs at least 3 distinct vertices")
    return Polygon(vertices)


def _check_polygonal(geom: BaseGeometry, name: str) -> Polygon | MultiPolygon:
    if not isinstance(geom, Polygon | MultiPolygon):
        raise InvalidInputError(f"{name}: expected a Polygon or MultiPolygon, got {geom.geom_type}")
    if geom.is_empty:
        raise InvalidInputError(f"{name}: the polygon is empty")
    coords = shapely.get_coordinates(geom)
    if not np.all(np.isfinite(coords)):
        raise InvalidInputError(f"{name}: vertex coordinates must be finite")
    for part in getattr(geom, "geoms", [geom]):
        if len(np.unique(np.asarray(part.exterior.coords), axis=0)) < 3:
            raise InvalidInputError(f"{name}: a polygon needs at least 3 distinct vertices")
    if not geom.is_valid:
        raise InvalidInputError(
            f"{name}: not a valid polygon ({shapely.is_valid_reason(geom)}); "
            "self-intersecting outlines are ambiguous, split them or use shapely.make_valid"
        )
    if geom.area <= 0.0:
        raise InvalidInputError(f"{name}: the polygon has zero area")
    return geom


def as_polygon(value: Any, name: str) -> Polygon | MultiPolygon:
    """Return ``value`` (a shapely polygon or an ``(N, 2)`` vertex array) as a checked polygon."""
    if isinstance(value, BaseGeometry):
        return _check_polygonal(value, name)
    return _check_polygonal(_polygon_from_vertices(value, name), name)


def as_obstacles(obstacles: Any) -> list[Polygon | MultiPolygon]:
    """Check a sequence of obstacles; each entry is a polygon or an ``(N, 2)`` vertex array."""
    if obstacles is None:
        return []
    if isinstance(obstacles, BaseGeometry) or (
        isinstance(obstacles, np.ndarray) and obstacles.ndim == 2
    ):
        raise InvalidInputError(
            "obstacles: expected a sequence of polygons, got a single geometry; wrap it in a list"
        )
    if not isinstance(obstacles, Sequence | np.ndarray):
        try:
            obstacles = list(obstacles)
        except TypeError as exc:
            raise InvalidInputError(
                f"obstacles: expected a sequence of polygons, got {type(obstacles).__name__}"
            ) from exc
    geoms: list[Polygon | MultiPolygon] = []
    for i, item in enumerate(obstacles):
        if isinstance(item, BaseGeometry):
            if not isinstance(item, Polygon | MultiPolygon):
                raise InvalidInputError(
                    f"obstacles[{i}]: expected a Polygon or MultiPolygon, got {item.geom_type}"
                )
            geoms.append(item)
        else:
            geoms.append(_polygon_from_vertices(item, f"obstacles[{i}]"))
    if not geoms:
        return geoms
    # Vectorised screening; the slow per-polygon check only runs to word an error.
    array = np.asarray(geoms, dtype=object)
    coords, owner = shapely.get_coordinates(array, return_index=True)
    finite = np.ones(len(geoms), dtype=bool)
    finite[owner[~np.all(np.isfinite(coords), axis=1)]] = False
    good = finite & shapely.is_valid(array) & (shapely.area(array) > 0.0)
    for i in np.flatnonzero(~good).tolist():
        _check_polygonal(geoms[i], f"obstacles[{i}]")
        raise InvalidInputError(f"obstacles[{i}]: not a valid polygon")  # pragma: no cover
    return geoms


def as_region(region: Any) -> Polygon | MultiPolygon | None:
    """Check the optional region the path must stay inside (``None``: the unbounded plane)."""
    if region is None:
        return None
    return as_polygon(region, "region")


def equilateral_space(start: FloatArray, goal: FloatArray, rho_deg: float) -> FloatArray:
    """Corners ``Sp, C1, Tp, C2`` of the paper's equilateral space, shape ``(4, 2)``.

    The lines leaving the start Sp and the target Tp at the opening angle ``rho_deg``
    (degrees) to the base line Sp-Tp meet on the mid-line at C1 and C2, at a distance
    ``|Sp Tp| / 2 * tan(rho)`` from the mid-point.

    >>> equilateral_space(np.array([0.0, 0.0]), np.array([2.0, 0.0]), 45.0).round(12)
    array([[ 0.,  0.],
           [ 1.,  1.],
           [ 2.,  0.],
           [ 1., -1.]])
    """
    # Plain floats (the same operations as on arrays, a tenth of the time at this size).
    (sx, sy), (gx, gy) = (
        np.asarray(start, dtype=float).tolist(),
        np.asarray(goal, dtype=float).tolist(),
    )
    nx, ny = -(gy - sy), gx - sx  # the base line Sp-Tp turned left
    mx, my = 0.5 * (sx + gx), 0.5 * (sy + gy)
    half = 0.5 * math.tan(math.radians(rho_deg))
    return np.array(
        [[sx, sy], [mx + half * nx, my + half * ny], [gx, gy], [mx - half * nx, my - half * ny]]
    )


def merge_overlapping(
    polygons: Sequence[Polygon | MultiPolygon],
    tree: shapely.STRtree | None = None,
) -> tuple[list[Polygon], IntArray, shapely.STRtree | None, dict[int, list[int]]]:
    """Merge obstacles that overlap or touch; return the merged polygons and their sources.

    Returns ``(merged, source, tree)``: ``merged`` holds plain polygons (holes allowed)
    whose interiors are pairwise disjoint, ``source[i]`` is the index in ``merged`` of the
    piece that input obstacle ``i`` belongs to (a MultiPolygon input maps to one of its
    pieces), and ``tree`` is an ``STRtree`` over ``merged`` (``None`` when empty).
    """
    n = len(polygons)
    if n == 0:
        return [], np.zeros(0, dtype=np.intp), None, {}
    if tree is None:
        tree = shapely.STRtree(polygons)
    left, right = tree.query(polygons, predicate="intersects")
    distinct = left != right
    plain = all(isinstance(p, Polygon) for p in polygons)
    if plain and not distinct.any():
        return list(polygons), np.arange(n, dtype=np.intp), tree, {}
    parent = np.arange(n)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = int(parent[i])
        return i

    for a, b in zip(left[distinct].tolist(), right[distinct].tolist(), strict=True):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([find(i) for i in range(n)])
    order = np.argsort(roots, kind="stable")
    cuts = np.flatnonzero(np.diff(roots[order])) + 1
    merged: list[Polygon] = []
    source = np.empty(n, dtype=np.intp)
    made_of: dict[int, list[int]] = {}
    for members in np.split(order, cuts):
        if len(members) == 1 and isinstance(polygons[members[0]], Polygon):
            source[members[0]] = len(merged)
            merged.append(polygons[members[0]])
            continue
        union = shapely.union_all([polygons[i] for i in members])
        pieces = [p for p in getattr(union, "geoms", [union]) if not p.is_empty]
        first = len(merged)
        merged.extend(pieces)
        for k in range(len(pieces)):
            made_of[first + k] = members.tolist()
        for i in members.tolist():
            # Pieces of a union that touch only at points stay separate: map each member
            # to the piece that holds a point of it.
            probe = polygons[i].representative_point()
            hits = [k for k, p in enumerate(pieces) if p.covers(probe)]
            source[i] = first + (hits[0] if hits else 0)
    return merged, source, shapely.STRtree(merged), made_of


@dataclass(frozen=True)
class Rings:
    """Boundary rings of the forbidden set, oriented so the forbidden side is on the left.

    Obstacle outlines run counter-clockwise and their holes clockwise; the region's
    outline runs clockwise and its holes counter-clockwise. Vertex ``e`` starts edge
    ``e``, which ends at vertex ``next_index[e]`` of the same ring.

    Attributes
    ----------
    vertex : (E, 2) vertex coordinates.
    next_index, prev_index : (E,) neighbours along the ring.
    turn : (E,) sign of the turn at each vertex: +1 where the forbidden side is a convex
        corner (a candidate path vertex), -1 reflex, 0 straight.
    owner : (E,) index of the merged obstacle of each vertex, -1 for the region.
    group_start, group_stop : (G,) edge ranges of the bounding-box groups.
    group_box : (G, 4) ``xmin, ymin, xmax, ymax`` of each group's edges.
    group_owner : (G,) owner of each group.
    location : (E,) id of each vertex's coordinates; equal ids mean the same point.
    shared : (E,) whether another ring vertex sits at the same point (a pinch point).
    line_start, line_end : (E, 2) the input edge that edge ``e`` lies on, in its direction.
        Points are tested against this line: a merged outline's crossing points are
        rounded, and a point exactly on an input edge must stay exactly on it.
    """

    vertex: FloatArray
    next_index: IntArray
    prev_index: IntArray
    turn: NDArray[np.int8]
    owner: IntArray
    group_start: IntArray
    group_stop: IntArray
    group_box: FloatArray
    group_owner: IntArray
    location: IntArray
    shared: NDArray[np.bool_]
    line_start: FloatArray
    line_end: FloatArray

    @property
    def n_edges(self) -> int:
        return len(self.vertex)

    def select(self, owners: NDArray[np.bool_]) -> Rings:
        """The rings whose owner ``k`` has ``owners[k]`` true, plus the region's (owner -1)."""
        keep_owner = np.append(owners, True)  # index -1 is the region
        mask = keep_owner[self.owner]
        if mask.all():
            return self
        new_index = np.cumsum(mask) - 1
        group_mask = keep_owner[self.group_owner]
        start = new_index[self.group_start[group_mask]]
        location = self.location[mask]
        return Rings(
            vertex=self.vertex[mask],
            next_index=new_index[self.next_index[mask]],
            prev_index=new_index[self.prev_index[mask]],
            turn=self.turn[mask],
            owner=self.owner[mask],
            group_start=start,
            group_stop=start + (self.group_stop - self.group_start)[group_mask],
            group_box=self.group_box[group_mask],
            group_owner=self.group_owner[group_mask],
            location=location,
            shared=_shared(location),
            line_start=self.line_start[mask],
            line_end=self.line_end[mask],
        )


def point_ids(xy: FloatArray) -> IntArray:
    """Integer id per row of ``xy``; rows with equal coordinates get equal ids."""
    order = np.lexsort((xy[:, 1], xy[:, 0]))
    ordered = xy[order]
    new = np.ones(len(xy), dtype=bool)
    new[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    ids = np.empty(len(xy), dtype=np.intp)
    ids[order] = np.cumsum(new) - 1
    return ids


def _shared(location: IntArray) -> NDArray[np.bool_]:
    if len(location) == 0:
        return np.zeros(0, dtype=bool)
    return np.bincount(location)[location] > 1


def polygon_edges(geoms: Sequence[Polygon | MultiPolygon]) -> tuple[FloatArray, FloatArray]:
    """Start and end points, ``(M, 2)`` each, of every ring edge of ``geoms``."""
    if not geoms:
        return np.zeros((0, 2)), np.zeros((0, 2))
    rings = shapely.get_rings(np.asarray(geoms, dtype=object))
    coords, ring = shapely.get_coordinates(rings, return_index=True)
    keep = (ring[1:] == ring[:-1]) & np.any(coords[1:] != coords[:-1], axis=1)
    return coords[:-1][keep], coords[1:][keep]


def _supporting_lines(
    a: FloatArray, b: FloatArray, orig_a: FloatArray, orig_b: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """For each edge a-b, the original edge it lies on (same direction), else a-b itself."""
    la, lb = a.copy(), b.copy()
    if len(orig_a) == 0 or len(a) == 0:
        return la, lb
    d = orig_b - orig_a
    length = np.hypot(d[:, 0], d[:, 1])
    tol = 1e-9 * max(1.0, float(np.abs(np.concatenate([orig_a, orig_b])).max()))

    def near(p: FloatArray) -> NDArray[np.bool_]:
        rel = p[:, None, :] - orig_a[None, :, :]
        off = np.abs(d[None, :, 0] * rel[..., 1] - d[None, :, 1] * rel[..., 0]) / length
        along = (rel[..., 0] * d[None, :, 0] + rel[..., 1] * d[None, :, 1]) / length
        return (off <= tol) & (along >= -tol) & (along <= length + tol)

    match = near(a) & near(b)
    found = match.any(axis=1)
    k = np.argmax(match, axis=1)[found]
    la[found], lb[found] = orig_a[k], orig_b[k]
    backwards = np.einsum("ij,ij->i", lb[found] - la[found], b[found] - a[found]) < 0
    idx = np.flatnonzero(found)[backwards]
    la[idx], lb[idx] = lb[idx].copy(), la[idx].copy()
    return la, lb


def build_rings(
    obstacles: Sequence[Polygon],
    region: Polygon | MultiPolygon | None,
    originals: dict[int, tuple[FloatArray, FloatArray]] | None = None,
) -> Rings:
    """Rings of merged obstacles (owner = index) and of the region (owner -1).

    ``originals`` maps an owner whose outline came out of a union or difference to the
    input edges it was made of (see :func:`polygon_edges`), so that its edges are tested
    on the input lines.
    """
    geoms: list[Polygon] = list(obstacles)
    owners = list(range(len(obstacles)))
    if region is not None:
        for part in getattr(region, "geoms", [region]):
            geoms.append(part)
            owners.append(-1)
    if not geoms:
        empty_f = np.zeros((0, 2))
        empty_i = np.zeros(0, dtype=np.intp)
        return Rings(
            empty_f,
            empty_i,
            empty_i,
            np.zeros(0, np.int8),
            empty_i,
            empty_i,
            empty_i,
            np.zeros((0, 4)),
            empty_i,
            empty_i,
            np.zeros(0, dtype=bool),
            empty_f,
            empty_f,
        )
    rings, ring_geom = shapely.get_rings(geoms, return_index=True)
    coords, coord_ring = shapely.get_coordinates(rings, return_index=True)
    # Drop each ring's closing vertex.
    counts = np.bincount(coord_ring, minlength=len(rings))
    ends = np.cumsum(counts)
    keep = np.ones(len(coords), dtype=bool)
    keep[ends - 1] = False
    coords, coord_ring = coords[keep], coord_ring[keep]
    counts = counts - 1
    # Drop repeated consecutive vertices (shapely allows them).
    dup = np.zeros(len(coords), dtype=bool)
    dup[1:] = (coord_ring[1:] == coord_ring[:-1]) & np.all(coords[1:] == coords[:-1], axis=1)
    first = np.cumsum(counts) - counts
    last = np.cumsum(counts) - 1
    dup[last] |= np.all(coords[last] == coords[first], axis=1) & (last != first)
    coords, coord_ring = coords[~dup], coord_ring[~dup]
    counts = np.bincount(coord_ring, minlength=len(rings))
    starts = np.cumsum(counts) - counts
    # Orientation: the forbidden side must be on the left.
    is_exterior = np.r_[True, ring_geom[1:] != ring_geom[:-1]]
    ring_owner = np.asarray(owners, dtype=np.intp)[ring_geom]
    x, y = coords[:, 0], coords[:, 1]
    pos = np.arange(len(coords)) - starts[coord_ring]
    nxt = starts[coord_ring] + (pos + 1) % counts[coord_ring]
    cross = x * y[nxt] - x[nxt] * y
    ccw = np.bincount(coord_ring, weights=cross, minlength=len(rings)) > 0
    want_ccw = is_exterior == (ring_owner >= 0)
    flip = ccw != want_ccw
    # Reverse flipped rings in place: position k of a ring takes position (n - 1 - k).
    order = np.where(
        flip[coord_ring],
        starts[coord_ring] + (counts[coord_ring] - 1 - pos),
        np.arange(len(coords)),
    )
    coords = coords[order]
    owner = ring_owner[coord_ring]
    nxt = starts[coord_ring] + (pos + 1) % counts[coord_ring]
    prv = starts[coord_ring] + (pos - 1) % counts[coord_ring]
    out_edge = coords[nxt] - coords
    in_edge = coords - coords[prv]
    turn = np.sign(in_edge[:, 0] * out_edge[:, 1] - in_edge[:, 1] * out_edge[:, 0]).astype(np.int8)
    location = point_ids(coords)
    line_start, line_end = coords, coords[nxt]
    if originals:
        line_start, line_end = line_start.copy(), line_end.copy()
        for own, (orig_a, orig_b) in originals.items():
            sel = np.flatnonzero(owner == own)
            line_start[sel], line_end[sel] = _supporting_lines(
                coords[sel], coords[nxt[sel]], orig_a, orig_b
            )
    # Bounding-box groups of at most GROUP_SIZE consecutive edges of one ring.
    n_groups = -(-counts // GROUP_SIZE)
    g_ring = np.repeat(np.arange(len(rings)), n_groups)
    g_pos = np.arange(len(g_ring)) - np.repeat(np.cumsum(n_groups) - n_groups, n_groups)
    g_start = starts[g_ring] + g_pos * GROUP_SIZE
    g_stop = np.minimum(g_start + GROUP_SIZE, starts[g_ring] + counts[g_ring])
    ends_xy = np.concatenate([coords, coords[nxt]], axis=1)  # edge: x0 y0 x1 y1
    lo = np.minimum(ends_xy[:, :2], ends_xy[:, 2:])
    hi = np.maximum(ends_xy[:, :2], ends_xy[:, 2:])
    g_box = np.concatenate(
        [np.minimum.reduceat(lo, g_start, axis=0), np.maximum.reduceat(hi, g_start, axis=0)],
        axis=1,
    )
    return Rings(
        vertex=np.ascontiguousarray(coords),
        next_index=nxt.astype(np.intp),
        prev_index=prv.astype(np.intp),
        turn=turn,
        owner=owner,
        group_start=g_start.astype(np.intp),
        group_stop=g_stop.astype(np.intp),
        group_box=g_box,
        group_owner=ring_owner[g_ring],
        location=location,
        shared=_shared(location),
        line_start=line_start,
        line_end=line_end,
    )
