"""The free space of one obstacle set: exact point status, graph nodes and path checks.

Free space is the plane less the forbidden set, the interior of the union of the closed
obstacles and of the closed complement of the region. Everything here is decided by the
exact predicates, on the rings of the input polygons; subsets of the obstacles (ESOVG's
considered set) are masks over the input indices, the region always included.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.cones import Cone, covers_neighbourhood, local_cones
from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.location import PointLocation, locate_points
from esovg_drive.rings import Rings, build_rings, raw_edges
from esovg_drive.visibility import blocking_pairs, straight_check


class Place(Enum):
    """Where a point lies: free, inside an obstacle (or a zero-width gap), off the region."""

    FREE = 0
    INSIDE = 1
    OUTSIDE = 2


@dataclass(frozen=True)
class Nodes:
    """Graph nodes of a subset: one ring vertex per point, with its tangency rule."""

    vertex: IntArray
    """Ring vertex standing for each node."""
    tangent: NDArray[np.bool_]
    """Whether the node's edges must be tangent to its ring there (one polygon's corner,
    nothing else touching it)."""


def _cones(
    rings: Rings, x: tuple[float, float], edges: IntArray, is_vertex: NDArray[np.bool_]
) -> list[tuple[int, Cone]]:
    """The cones at ``x`` of the contacts ``edges`` (ring vertices where ``is_vertex``,
    else edges with ``x`` inside), each with its polygon."""
    vx = rings.vertex
    cones: list[tuple[int, Cone]] = []
    for f, at in zip(edges.tolist(), is_vertex.tolist(), strict=True):
        out = (float(vx[rings.next_index[f], 0]), float(vx[rings.next_index[f], 1]))
        if at:
            back = (float(vx[rings.prev_index[f], 0]), float(vx[rings.prev_index[f], 1]))
        else:
            back = (float(vx[f, 0]), float(vx[f, 1]))
        cones.append((int(rings.owner[f]), ((x, out), (x, back))))
    return cones


@dataclass
class FreeSpace:
    """The rings of ``obstacles`` and ``region``, and where their vertices lie (on demand)."""

    obstacles: list[Polygon | MultiPolygon]
    region: Polygon | MultiPolygon | None
    _rings: Rings | None = field(default=None, init=False)
    _vertex_location: PointLocation | None = field(default=None, init=False)
    _located: NDArray[np.bool_] | None = field(default=None, init=False)
    _against: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool), init=False)
    _outside: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool), init=False)
    _parts: list[PointLocation] = field(default_factory=list, init=False)
    _places: dict[tuple[float, float], Place] = field(default_factory=dict, init=False)
    _covered: dict[tuple[int, tuple[int, ...]], bool] = field(default_factory=dict, init=False)

    @property
    def rings(self) -> Rings:
        """The oriented rings of the obstacles and the region (built on first use)."""
        if self._rings is None:
            self._rings = build_rings(self.obstacles, self.region)
        return self._rings

    @property
    def has_rings(self) -> bool:
        """Whether the rings are built yet."""
        return self._rings is not None

    def straight_check(self, start: FloatArray, goal: FloatArray) -> bool | None:
        """:func:`~esovg_drive.visibility.straight_check` on the raw edges (no rings)."""
        a, b, owner = raw_edges(self.obstacles, self.region)
        return straight_check(start, goal, a, b, owner, self.region is not None)

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)

    def _on(self, mask: NDArray[np.bool_] | None) -> NDArray[np.bool_]:
        """Per owner index (region last, at -1): whether it counts."""
        if mask is None:
            return np.ones(self.n_obstacles + 1, dtype=bool)
        return np.append(mask, True)

    def place(self, xy: FloatArray) -> list[Place]:
        """Where each point of ``xy`` lies against all obstacles and the region (kept per
        point: a query's ends are asked for by the straight check and by the plan)."""
        keys = [(float(x), float(y)) for x, y in xy]
        if all(k in self._places for k in keys):
            return [self._places[k] for k in keys]
        out = self._locate_places(xy)
        self._places.update(zip(keys, out, strict=True))
        return out

    def _locate_places(self, xy: FloatArray) -> list[Place]:
        loc = locate_points(xy, self.rings, self.region is not None)
        inside = np.zeros(len(xy), dtype=bool)
        inside[loc.inside_point] = True
        counts = loc.n_contacts(len(xy))
        out: list[Place] = []
        for k in range(len(xy)):
            if loc.outside_region[k]:
                out.append(Place.OUTSIDE)
            elif inside[k] or (counts[k] > 1 and self._covers(loc, k, xy[k], None)):
                out.append(Place.INSIDE)
            else:
                out.append(Place.FREE)
        return out

    def _covers(
        self, loc: PointLocation, k: int, x: FloatArray, on: NDArray[np.bool_] | None
    ) -> bool:
        sel = loc.contact_point == k
        edges, is_vertex = loc.contact_edge[sel], loc.contact_vertex[sel]
        if on is not None:
            keep = on[self.rings.owner[edges]]
            edges, is_vertex = edges[keep], is_vertex[keep]
        point = (float(x[0]), float(x[1]))
        return covers_neighbourhood(_cones(self.rings, point, edges, is_vertex))

    def vertex_location(self, on: NDArray[np.bool_]) -> PointLocation:
        """The ring vertices of the polygons ``on`` (per owner, region last) located
        against the polygons ``on`` (and any asked for before): each vertex against each
        polygon once, as polygons are asked for, so that ESOVG's subsets cost what they
        hold and a widening only locates the new pairs."""
        n = self.n_obstacles + 1
        if self._located is None:
            self._located = np.zeros(n, dtype=bool)
            self._against = np.zeros(n, dtype=bool)
            self._outside = np.zeros(self.rings.n_edges, dtype=bool)
        rings = self.rings
        against = self._against | on
        todo = on & ~self._located
        fresh = on & ~self._against
        if self._located.any() and fresh.any():  # the located vertices, against the new
            self._locate(np.flatnonzero(self._located[rings.owner]), fresh)
        if todo.any():
            self._locate(np.flatnonzero(todo[rings.owner]), against)
            self._located |= todo
        self._against = against
        if self._vertex_location is None:
            parts = self._parts
            self._vertex_location = PointLocation(
                inside_point=np.concatenate([x.inside_point for x in parts]),
                inside_owner=np.concatenate([x.inside_owner for x in parts]),
                outside_region=self._outside,
                contact_point=np.concatenate([x.contact_point for x in parts]),
                contact_edge=np.concatenate([x.contact_edge for x in parts]),
                contact_vertex=np.concatenate([x.contact_vertex for x in parts]),
            )
        return self._vertex_location

    def _locate(self, verts: IntArray, owners: NDArray[np.bool_]) -> None:
        """Locate ring vertices ``verts`` against the polygons ``owners`` (region last)."""
        rings = self.rings
        region = bool(owners[-1]) and self.region is not None
        sub = rings.select(owners[:-1], region=region)
        index = np.flatnonzero(owners[rings.owner])  # a vertex of ``sub`` -> of ``rings``
        loc = locate_points(rings.vertex[verts], sub, region, own=rings.owner[verts])
        if region:
            self._outside[verts] = loc.outside_region
        self._parts.append(
            PointLocation(
                inside_point=verts[loc.inside_point],
                inside_owner=loc.inside_owner,
                outside_region=self._outside,
                contact_point=verts[loc.contact_point],
                contact_edge=index[loc.contact_edge],
                contact_vertex=loc.contact_vertex,
            )
        )
        self._vertex_location = None

    def vertex_state(
        self, mask: NDArray[np.bool_] | None
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Per ring vertex, against the obstacles of ``mask`` (all for ``None``) and the
        region: whether it is forbidden, and whether anything but its own corner touches it
        (another polygon's boundary, or its own polygon elsewhere on its rings).
        """
        on = self._on(mask)
        rings, loc = self.rings, self.vertex_location(on)
        forbidden = loc.outside_region & (rings.owner >= 0)
        forbidden[loc.inside_point[on[loc.inside_owner]]] = True
        contact_on = on[rings.owner[loc.contact_edge]]
        others = np.bincount(loc.contact_point[contact_on], minlength=rings.n_edges)
        touched = (others > 0) | rings.pinch
        for e in np.flatnonzero(touched & ~forbidden & on[rings.owner]).tolist():
            sel = (loc.contact_point == e) & contact_on
            key = (e, tuple(loc.contact_edge[sel].tolist()))
            if key not in self._covered:
                x = (float(rings.vertex[e, 0]), float(rings.vertex[e, 1]))
                own = int(rings.owner[e])
                cones = [(own, c) for c in local_cones(x, rings, own)]
                cones += _cones(rings, x, loc.contact_edge[sel], loc.contact_vertex[sel])
                self._covered[key] = covers_neighbourhood(cones)
            forbidden[e] = self._covered[key]
        return forbidden, touched

    def nodes(self, mask: NDArray[np.bool_] | None, start: FloatArray, goal: FloatArray) -> Nodes:
        """Graph nodes over ``mask``: free convex corners and every free point where
        boundaries touch (a path may bend there at any angle), one per point."""
        rings = self.rings
        on = self._on(mask)
        forbidden, touched = self.vertex_state(mask)
        cand = np.flatnonzero(on[rings.owner] & ~forbidden & ((rings.turn > 0) | touched))
        if len(cand):
            cand = cand[np.unique(rings.location[cand], return_index=True)[1]]
            xy = rings.vertex[cand]
            cand = cand[~(np.all(xy == start, axis=1) | np.all(xy == goal, axis=1))]
        return Nodes(cand.astype(np.intp), ~touched[cand])

    def path_blockers(
        self, path: FloatArray, mask: NDArray[np.bool_], first_only: bool
    ) -> IntArray:
        """Obstacles outside ``mask`` that the polyline ``path`` (planned over ``mask``,
        ends free) runs into: at a vertex of the path or along a segment.

        The path is free among ``mask`` and the region already, so only the other
        obstacles are tested, and all rings only where a union with them could close it
        (a path vertex on one of their boundaries, a segment along one of their edges).
        """
        rings = self.rings
        other = rings.select(~mask, region=False)
        if other.n_edges == 0:
            return np.zeros(0, dtype=np.intp)
        found: list[int] = []
        vertices = path[1:-1]
        if len(vertices):
            loc = locate_points(vertices, other, has_region=False)
            found += loc.inside_owner.tolist()
            for k in np.unique(loc.contact_point).tolist():
                full = locate_points(vertices[k : k + 1], rings, self.region is not None)
                if full.n_contacts(1)[0] > 1 and self._covers(full, 0, vertices[k], None):
                    owners = rings.owner[full.contact_edge].tolist()
                    found += [o for o in owners if o >= 0 and not mask[o]]
            if first_only and found:
                return np.asarray(found[:1], dtype=np.intp)
        keep = np.any(path[1:] != path[:-1], axis=1)
        p, q = path[:-1][keep], path[1:][keep]
        seg, edge, along = blocking_pairs(p, q, other)
        found += other.owner[edge].tolist()
        again = np.flatnonzero(along & ~np.isin(np.arange(len(p)), seg))
        if len(again):
            _, edge, _ = blocking_pairs(p[again], q[again], rings)
            found += [k for k in rings.owner[edge].tolist() if k >= 0 and not mask[k]]
        return np.unique(np.asarray(found, dtype=np.intp))
