"""Boundary rings of the forbidden set, as flat arrays of the input vertices.

The rings are the obstacles' and the region's own outlines, vertex for vertex as given:
nothing is merged or clipped, so no rounded crossing point ever enters a predicate.
Obstacles that overlap or touch act as their union through the tests in
:mod:`esovg_drive.visibility`, which judge each polygon on its own and add the one case
where only a union forbids (a segment along edges that cover both of its sides).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.predicates import orient

#: Edges of one ring are cut into groups of at most this many for the bounding-box filter.
GROUP_SIZE = 8


@dataclass(frozen=True)
class Rings:
    """Rings oriented so the forbidden side is on the left of every edge.

    Obstacle outlines run counter-clockwise and their holes clockwise; the region's
    outline runs clockwise and its holes counter-clockwise (outside the region is
    forbidden). Vertex ``e`` starts edge ``e``, which ends at vertex ``next_index[e]``.

    Attributes
    ----------
    vertex : (E, 2) vertex coordinates, exactly as given.
    next_index, prev_index : (E,) neighbours along the ring.
    turn : (E,) exact sign of the turn at each vertex: +1 where the forbidden side is a
        convex corner, -1 reflex, 0 straight.
    owner : (E,) input obstacle of each vertex, -1 for the region.
    group_start, group_stop, group_box, group_owner : bounding-box groups of consecutive
        edges of one ring (``xmin, ymin, xmax, ymax``).
    location : (E,) id of each vertex's coordinates; equal ids mean the same point.
    pinch : (E,) whether the vertex's own polygon touches itself there (another of its
        ring vertices at the point, or one of its edges through it).
    edge_pinch : (E,) whether a vertex of the edge's own polygon lies inside edge ``e``.
    edge_box : (E, 4) ``xmin, ymin, xmax, ymax`` of each edge.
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
    pinch: NDArray[np.bool_]
    edge_pinch: NDArray[np.bool_]
    edge_box: FloatArray

    @property
    def n_edges(self) -> int:
        return len(self.vertex)

    def select(self, owners: NDArray[np.bool_], region: bool = True) -> Rings:
        """The rings of obstacles ``k`` with ``owners[k]``, and the region's if ``region``."""
        keep_owner = np.append(owners, region)  # index -1 is the region
        mask = keep_owner[self.owner]
        if mask.all():
            return self
        new_index = np.cumsum(mask) - 1
        group_mask = keep_owner[self.group_owner]
        start = new_index[self.group_start[group_mask]]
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
            location=self.location[mask],
            pinch=self.pinch[mask],
            edge_pinch=self.edge_pinch[mask],
            edge_box=self.edge_box[mask],
        )



def point_ids(xy: FloatArray) -> IntArray:
    """Integer id per row of ``xy``; rows with equal coordinates get equal ids."""
    if len(xy) == 0:
        return np.zeros(0, dtype=np.intp)
    order = np.lexsort((xy[:, 1], xy[:, 0]))
    ordered = xy[order]
    new = np.ones(len(xy), dtype=bool)
    new[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    ids = np.empty(len(xy), dtype=np.intp)
    ids[order] = np.cumsum(new) - 1
    return ids


def _empty() -> Rings:
    f = np.zeros((0, 2))
    i = np.zeros(0, dtype=np.intp)
    b = np.zeros(0, dtype=bool)
    box = np.zeros((0, 4))
    return Rings(f, i, i, np.zeros(0, np.int8), i, i, i, box, i, i, b, b, box)


def _self_touching(
    coords: FloatArray, nxt: IntArray, owner: IntArray, location: IntArray, multi: NDArray[np.bool_]
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Vertices where their own polygon touches itself, and edges with such a vertex inside.

    Only polygons of several rings (holes, or several parts) can touch themselves.
    """
    pinch = np.zeros(len(coords), dtype=bool)
    edge_pinch = np.zeros(len(coords), dtype=bool)
    for k in np.unique(owner[multi[owner]]).tolist():
        idx = np.flatnonzero(owner == k)
        loc = location[idx]
        pinch[idx] = np.bincount(loc - loc.min())[loc - loc.min()] > 1
        v = coords[idx]
        a, b = coords[idx], coords[nxt[idx]]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        # Vertices against edges whose boxes hold them, sorted by x to bound the pairs.
        order = np.argsort(lo[:, 0], kind="stable")
        first = np.searchsorted(lo[order, 0], v[:, 0], side="right")
        reach = np.maximum.accumulate(hi[order, 0])
        start = np.searchsorted(reach, v[:, 0], side="left")
        sizes = np.maximum(first - start, 0)
        vi = np.repeat(np.arange(len(v)), sizes)
        ei = order[np.repeat(start, sizes) + np.arange(int(sizes.sum()))
                   - np.repeat(np.cumsum(sizes) - sizes, sizes)]
        inside = np.all((v[vi] >= lo[ei]) & (v[vi] <= hi[ei]), axis=1)
        vi, ei = vi[inside], ei[inside]
        not_end = np.any(v[vi] != a[ei], axis=1) & np.any(v[vi] != b[ei], axis=1)
        vi, ei = vi[not_end], ei[not_end]
        on = orient(a[ei, 0], a[ei, 1], b[ei, 0], b[ei, 1], v[vi, 0], v[vi, 1]) == 0
        pinch[idx[vi[on]]] = True
        edge_pinch[idx[ei[on]]] = True
    return pinch, edge_pinch


#: Rings of recent regions, by the region object (a region is often reused across plans).
_REGION_RINGS: dict[int, tuple[weakref.ref[Polygon | MultiPolygon], Rings]] = {}
_REGION_CACHE_SIZE = 32


def _region_rings(region: Polygon | MultiPolygon) -> Rings:
    hit = _REGION_RINGS.get(id(region))
    if hit is not None and hit[0]() is region:
        return hit[1]
    parts = list(getattr(region, "geoms", [region]))
    rings = _build(parts, [-1] * len(parts))
    if len(_REGION_RINGS) >= _REGION_CACHE_SIZE:
        _REGION_RINGS.clear()
    _REGION_RINGS[id(region)] = (weakref.ref(region), rings)
    return rings


#: Edges of recent regions, by the region object.
_REGION_EDGES: dict[int, tuple[weakref.ref[Polygon | MultiPolygon], tuple[FloatArray, ...]]] = {}


def _edge_arrays(
    geoms: Sequence[Polygon | MultiPolygon],
) -> tuple[FloatArray, FloatArray, IntArray]:
    parts, part_geom = shapely.get_parts(np.asarray(geoms, dtype=object), return_index=True)
    rings, ring_part = shapely.get_rings(parts, return_index=True)
    coords, ring = shapely.get_coordinates(rings, return_index=True)
    same = ring[1:] == ring[:-1]
    return coords[:-1][same], coords[1:][same], part_geom[ring_part[ring[:-1][same]]]


def raw_edges(
    obstacles: Sequence[Polygon | MultiPolygon], region: Polygon | MultiPolygon | None
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Every ring edge ``(a, b, owner)`` as given, unoriented (region edges: owner -1).

    Cheaper than :func:`build_rings`, for tests that need neither orientation nor index.
    """
    parts = [_edge_arrays(obstacles)] if len(obstacles) else []
    if region is not None:
        hit = _REGION_EDGES.get(id(region))
        if hit is None or hit[0]() is not region:
            a, b, _ = _edge_arrays([region])
            if len(_REGION_EDGES) >= _REGION_CACHE_SIZE:
                _REGION_EDGES.clear()
            hit = (weakref.ref(region), (a, b, np.full(len(a), -1, dtype=np.intp)))
            _REGION_EDGES[id(region)] = hit
        parts.append(hit[1])  # type: ignore[arg-type]
    if not parts:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.intp)
    return (
        np.concatenate([x[0] for x in parts]),
        np.concatenate([x[1] for x in parts]),
        np.concatenate([x[2] for x in parts]).astype(np.intp),
    )


def concat(first: Rings, second: Rings) -> Rings:
    """The rings of both (vertex indices of ``second`` shifted past ``first``'s)."""
    if second.n_edges == 0:
        return first
    if first.n_edges == 0:
        return second
    n = first.n_edges
    vertex = np.concatenate([first.vertex, second.vertex])
    return Rings(
        vertex=vertex,
        next_index=np.concatenate([first.next_index, second.next_index + n]),
        prev_index=np.concatenate([first.prev_index, second.prev_index + n]),
        turn=np.concatenate([first.turn, second.turn]),
        owner=np.concatenate([first.owner, second.owner]),
        group_start=np.concatenate([first.group_start, second.group_start + n]),
        group_stop=np.concatenate([first.group_stop, second.group_stop + n]),
        group_box=np.concatenate([first.group_box, second.group_box]),
        group_owner=np.concatenate([first.group_owner, second.group_owner]),
        location=point_ids(vertex),
        pinch=np.concatenate([first.pinch, second.pinch]),
        edge_pinch=np.concatenate([first.edge_pinch, second.edge_pinch]),
        edge_box=np.concatenate([first.edge_box, second.edge_box]),
    )


def build_rings(
    obstacles: Sequence[Polygon | MultiPolygon], region: Polygon | MultiPolygon | None
) -> Rings:
    """Rings of every obstacle (owner = its index) and of the region (owner -1)."""
    geoms: list[Polygon] = []
    owners: list[int] = []
    for k, obstacle in enumerate(obstacles):
        for part in getattr(obstacle, "geoms", [obstacle]):
            geoms.append(part)
            owners.append(k)
    rings = _build(geoms, owners)
    if region is None:
        return rings
    return concat(rings, _region_rings(region))


def _build(geoms: list[Polygon], owners: list[int]) -> Rings:
    if not geoms:
        return _empty()
    rings, ring_geom = shapely.get_rings(geoms, return_index=True)
    coords, coord_ring = shapely.get_coordinates(rings, return_index=True)
    counts = np.bincount(coord_ring, minlength=len(rings))
    keep = np.ones(len(coords), dtype=bool)
    keep[np.cumsum(counts) - 1] = False  # each ring's closing vertex
    coords, coord_ring = coords[keep], coord_ring[keep]
    counts = counts - 1
    # Repeated consecutive vertices (shapely allows them) are dropped.
    dup = np.zeros(len(coords), dtype=bool)
    dup[1:] = (coord_ring[1:] == coord_ring[:-1]) & np.all(coords[1:] == coords[:-1], axis=1)
    first = np.cumsum(counts) - counts
    last = np.cumsum(counts) - 1
    dup[last] |= np.all(coords[last] == coords[first], axis=1) & (last != first)
    coords, coord_ring = coords[~dup], coord_ring[~dup]
    counts = np.bincount(coord_ring, minlength=len(rings))
    starts = np.cumsum(counts) - counts
    # Orientation, exactly: at each ring's lowest-leftmost vertex, a convex corner of any
    # simple ring, the sign of the turn is the ring's.
    is_exterior = np.r_[True, ring_geom[1:] != ring_geom[:-1]]
    ring_owner = np.asarray(owners, dtype=np.intp)[ring_geom]
    pos = np.arange(len(coords)) - starts[coord_ring]
    nxt = starts[coord_ring] + (pos + 1) % counts[coord_ring]
    prv = starts[coord_ring] + (pos - 1) % counts[coord_ring]
    x, y = coords[:, 0], coords[:, 1]
    given_turn = orient(x[prv], y[prv], x, y, x[nxt], y[nxt])
    lowest = np.lexsort((x, y, coord_ring))[starts]
    ccw = given_turn[lowest] > 0
    want_ccw = is_exterior == (ring_owner >= 0)
    flip = ccw != want_ccw
    order = np.where(
        flip[coord_ring],
        starts[coord_ring] + (counts[coord_ring] - 1 - pos),
        np.arange(len(coords)),
    )
    coords = np.ascontiguousarray(coords[order])
    owner = ring_owner[coord_ring]
    turn = (given_turn[order] * np.where(flip[coord_ring], -1, 1)).astype(np.int8)
    location = point_ids(coords)
    ring_count = np.bincount(ring_owner + 1)
    multi = np.r_[ring_count[1:] > 1, ring_count[0] > 1]  # by owner, region last (-1)
    pinch, edge_pinch = _self_touching(coords, nxt, owner, location, multi)
    # Bounding-box groups of at most GROUP_SIZE consecutive edges of one ring.
    n_groups = -(-counts // GROUP_SIZE)
    g_ring = np.repeat(np.arange(len(rings)), n_groups)
    g_pos = np.arange(len(g_ring)) - np.repeat(np.cumsum(n_groups) - n_groups, n_groups)
    g_start = starts[g_ring] + g_pos * GROUP_SIZE
    g_stop = np.minimum(g_start + GROUP_SIZE, starts[g_ring] + counts[g_ring])
    lo = np.minimum(coords, coords[nxt])
    hi = np.maximum(coords, coords[nxt])
    g_box = np.concatenate(
        [np.minimum.reduceat(lo, g_start, axis=0), np.maximum.reduceat(hi, g_start, axis=0)],
        axis=1,
    )
    return Rings(
        vertex=coords,
        next_index=nxt.astype(np.intp),
        prev_index=prv.astype(np.intp),
        turn=turn,
        owner=owner,
        group_start=g_start.astype(np.intp),
        group_stop=g_stop.astype(np.intp),
        group_box=g_box,
        group_owner=ring_owner[g_ring],
        location=location,
        pinch=pinch,
        edge_pinch=edge_pinch,
        edge_box=np.concatenate([lo, hi], axis=1),
    )
