"""The reduced visibility graph of a growing obstacle subset, kept between widenings.

Nodes are the start, the goal, the free convex corners of the forbidden set and the free
points where boundaries touch; an edge is a free segment between two nodes, tangent to
the ring at every corner node it leaves (a shortest path bends only around corners).
When ESOVG's considered set grows, the graph is updated rather than rebuilt: the nodes
the new obstacles leave alone stay, their edges are tested against the new obstacles
only (and fully where they run along a new edge, where a union could close them), and
only the new nodes' edges are tested against every considered obstacle.

A region's own graph (its corners and the free tangent segments between them) is the same
for every plan in it, whatever the obstacles and ends: it is built once per region object
(:func:`region_graph`) and each plan's graph starts from it, as if the region had been
considered first and the obstacles and both ends were added.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from esovg_drive.freespace import FreeSpace, Nodes
from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.jit import jit_enabled
from esovg_drive.predicates import certain_signs
from esovg_drive.rings import Rings
from esovg_drive.search import astar_dense, dense_weights
from esovg_drive.visibility import blocking_pairs

#: Up to this many (pair, ring edge) combinations, old and new pairs are tested in one call.
ONE_CALL_WORK = 1 << 18
#: Region graphs kept, by the region object (a driving window's region serves many plans).
REGION_CACHE_SIZE = 32
_NOWHERE = np.full(2, np.nan)  # an end that equals no vertex


@dataclass(frozen=True)
class RegionGraph:
    """The visibility graph of a region alone, in the region's own ring indices."""

    vertex: IntArray
    """Ring vertex of each node, counted within the region's rings."""
    tangent: NDArray[np.bool_]
    edge_i: IntArray
    edge_j: IntArray
    """Free tangent segments between nodes (node positions)."""
    build_s: float


_REGION_GRAPHS: dict[int, tuple[weakref.ref[object], RegionGraph]] = {}


def region_graph(space: FreeSpace) -> RegionGraph | None:
    """The graph of ``space``'s region alone (``None`` without a region); built on first
    use for each region object, then kept."""
    region = space.region
    if region is None:
        return None
    hit = _REGION_GRAPHS.get(id(region))
    if hit is not None and hit[0]() is region:
        return hit[1]
    t0 = time.perf_counter()
    alone = FreeSpace([], region)
    rings = alone.rings
    nodes = alone.nodes(None, _NOWHERE, _NOWHERE)
    xy = rings.vertex[nodes.vertex]
    prev_pt = rings.vertex[rings.prev_index[nodes.vertex]]
    next_pt = rings.vertex[rings.next_index[nodes.vertex]]
    i, j = new_pairs(xy, nodes.tangent, prev_pt, next_pt, 0, False)
    seg, _, _ = blocking_pairs(xy[i], xy[j], rings, any_block=True)
    free = np.ones(len(i), dtype=bool)
    free[seg] = False
    graph = RegionGraph(
        nodes.vertex, nodes.tangent, i[free], j[free], time.perf_counter() - t0
    )
    if len(_REGION_GRAPHS) >= REGION_CACHE_SIZE:
        _REGION_GRAPHS.clear()
    _REGION_GRAPHS[id(region)] = (weakref.ref(region), graph)
    return graph


def _region_offset(rings: Rings) -> int:
    """Index of the region's first ring vertex (its rings come after every obstacle's)."""
    return int(rings.n_edges - np.count_nonzero(rings.owner < 0))


class VisibilityGraph:
    """The graph from ``start`` to ``goal`` over a subset of ``space``'s obstacles."""

    def __init__(
        self,
        space: FreeSpace,
        start: FloatArray,
        goal: FloatArray,
        seed: bool = True,
        bound: float = math.inf,
    ) -> None:
        """With ``seed`` (and a region), the graph starts as the region's own graph. With a
        finite ``bound``, only nodes on some path from start to goal no longer than it are
        kept (the ellipse ``|v - start| + |v - goal| <= bound``): every path of the graph
        no longer than ``bound`` is still in it."""
        self.space = space
        self.start = start
        self.goal = goal
        self.bound = bound
        self.mask = np.zeros(space.n_obstacles, dtype=bool)
        self.vertex = np.array([-1, -2], dtype=np.intp)  # ring vertex per node; -1, -2: ends
        self.tangent = np.zeros(2, dtype=bool)
        self.xy = np.array([start, goal], dtype=np.float64)
        self.prev_pt = self.xy.copy()
        self.next_pt = self.xy.copy()
        self.edge_i = np.zeros(0, dtype=np.intp)
        self.edge_j = np.zeros(0, dtype=np.intp)
        self.graph_s = 0.0
        self.search_s = 0.0
        self._built = False
        self._ends_fresh = False
        if seed and space.region is not None:
            self._seed()

    def _seed(self) -> None:
        t0 = time.perf_counter()
        region = region_graph(self.space)
        assert region is not None
        rings = self.space.rings
        vertex = region.vertex + _region_offset(rings)
        keep = self._within(rings.vertex[vertex])
        position = np.cumsum(keep) - 1
        edge_ok = keep[region.edge_i] & keep[region.edge_j]
        vertex = vertex[keep]
        self.vertex = np.concatenate([self.vertex, vertex])
        self.tangent = np.concatenate([self.tangent, region.tangent[keep]])
        self.xy = np.concatenate([self.xy, rings.vertex[vertex]])
        self.prev_pt = np.concatenate([self.prev_pt, rings.vertex[rings.prev_index[vertex]]])
        self.next_pt = np.concatenate([self.next_pt, rings.vertex[rings.next_index[vertex]]])
        self.edge_i = position[region.edge_i[edge_ok]] + 2
        self.edge_j = position[region.edge_j[edge_ok]] + 2
        self._built = self._ends_fresh = True
        self.graph_s += time.perf_counter() - t0

    @property
    def n_nodes(self) -> int:
        return len(self.xy)

    @property
    def n_edges(self) -> int:
        return len(self.edge_i)

    def _within(self, xy: FloatArray) -> NDArray[np.bool_]:
        """Points inside the ellipse of ``bound`` (with a margin far above rounding)."""
        if not math.isfinite(self.bound):
            return np.ones(len(xy), dtype=bool)
        reach = np.hypot(*(xy - self.start).T) + np.hypot(*(xy - self.goal).T)
        return reach <= self.bound * (1.0 + 1e-9)  # type: ignore[no-any-return]

    def _test(self, i: IntArray, j: IntArray, mask: NDArray[np.bool_], region: bool) -> NDArray:
        """Mask of pairs ``(i, j)`` of node positions whose segment is free among ``mask``,
        and of the free ones that run along an edge of ``mask``'s rings."""
        rings = self.space.rings.select(mask, region=region)
        p, q = self.xy[i], self.xy[j]
        seg, _, along = blocking_pairs(p, q, rings, any_block=True)
        free = np.ones(len(i), dtype=bool)
        free[seg] = False
        return np.stack([free, along])

    def grow(self, mask: NDArray[np.bool_]) -> None:
        """Bring the graph to the subset ``mask`` (a superset of the current one)."""
        t0 = time.perf_counter()
        new = mask & ~self.mask
        space, rings = self.space, self.space.rings
        nodes = space.nodes(mask, self.start, self.goal)
        if math.isfinite(self.bound):
            near = self._within(rings.vertex[nodes.vertex])
            nodes = Nodes(nodes.vertex[near], nodes.tangent[near])
        old = self.vertex[2:]
        same = np.isin(old, nodes.vertex[nodes.tangent]) & self.tangent[2:]
        same |= np.isin(old, nodes.vertex[~nodes.tangent]) & ~self.tangent[2:]
        keep = np.r_[True, True, same] if self._built else np.array([True, True])
        kept_vertices = self.vertex[keep]
        position = np.full(len(self.xy), -1, dtype=np.intp)
        position[keep] = np.arange(int(keep.sum()))
        ok = keep[self.edge_i] & keep[self.edge_j]
        ei, ej = position[self.edge_i[ok]], position[self.edge_j[ok]]

        added = nodes.vertex[~np.isin(nodes.vertex, kept_vertices)]
        added_tangent = nodes.tangent[~np.isin(nodes.vertex, kept_vertices)]
        self.vertex = np.concatenate([kept_vertices, added])
        self.tangent = np.concatenate([self.tangent[keep], added_tangent])
        self.xy = np.concatenate([self.xy[keep], rings.vertex[added]])
        self.prev_pt = np.concatenate([self.prev_pt[keep], rings.vertex[rings.prev_index[added]]])
        self.next_pt = np.concatenate([self.next_pt[keep], rings.vertex[rings.next_index[added]]])

        n_kept = int(keep.sum())
        # New edges: every pair with a new node, tested against everything considered.
        ends_fresh, self._ends_fresh = self._ends_fresh, False  # a seeded graph's ends are new
        i, j = new_pairs(self.xy, self.tangent, self.prev_pt, self.next_pt,
                         n_kept if self._built else 0, ends_fresh)
        retest = self._built and len(ei) > 0 and bool(new.any())
        if retest and (len(ei) + len(i)) * rings.n_edges <= ONE_CALL_WORK:
            # A small graph: one test of old and new pairs against everything considered
            # costs less than two calls (the answers are the same).
            i, j = np.concatenate([ei, i]), np.concatenate([ej, j])
            ei, ej = ei[:0], ej[:0]
        elif retest:
            # Old edges: only the new obstacles can block them, alone or with an old edge
            # along the same line.
            free, along = self._test(ei, ej, new, region=False)
            recheck = np.flatnonzero(free & along)
            if len(recheck):
                free[recheck] = self._test(ei[recheck], ej[recheck], mask, region=True)[0]
            ei, ej = ei[free], ej[free]
        free = self._test(i, j, mask, region=True)[0]
        self.edge_i = np.concatenate([ei, i[free]])
        self.edge_j = np.concatenate([ej, j[free]])
        self.mask = mask.copy()
        self._built = True
        self.graph_s += time.perf_counter() - t0

    def shortest_path(self) -> tuple[FloatArray, float]:
        """The shortest path over the graph, ``((K, 2), length)``; ``((0, 2), inf)`` if none."""
        t0 = time.perf_counter()
        weights = dense_weights(len(self.xy), self.edge_i, self.edge_j, self.xy)
        heuristic = np.hypot(*(self.xy - self.goal).T)
        order, length = astar_dense(weights, 0, 1, heuristic)
        self.search_s += time.perf_counter() - t0
        if not order:
            return np.zeros((0, 2)), float("inf")
        return self.xy[order], length


def new_pairs(
    xy: FloatArray,
    tangent: NDArray[np.bool_],
    prev_pt: FloatArray,
    next_pt: FloatArray,
    n_kept: int,
    ends_fresh: bool,
) -> tuple[IntArray, IntArray]:
    """Node pairs ``i < j`` in row order with ``j >= n_kept`` (or ``i`` one of the two
    ends, with ``ends_fresh``), less those :func:`_tangent_pairs` drops."""
    if jit_enabled():
        from esovg_drive.kernels import tangent_pairs

        return tangent_pairs(xy, tangent, prev_pt, next_pt, n_kept, ends_fresh)
    i, j = np.triu_indices(len(xy), 1)
    fresh = j >= n_kept
    if ends_fresh:
        fresh |= i < 2
    return _tangent_pairs(xy, tangent, prev_pt, next_pt, i[fresh], j[fresh])


def _tangent_pairs(
    xy: FloatArray,
    tangent: NDArray[np.bool_],
    prev_pt: FloatArray,
    next_pt: FloatArray,
    i: IntArray,
    j: IntArray,
) -> tuple[IntArray, IntArray]:
    """Drop node pairs that are certainly not tangent at a corner node they leave.

    A float filter: a pair is dropped only when both ring neighbours of the corner lie
    on opposite sides of its line beyond Shewchuk's error bound (keeping a pair that
    is not tangent costs time, dropping one that is could cost the shortest path).
    """
    x, y = xy[:, 0], xy[:, 1]
    dx, dy = x[j] - x[i], y[j] - y[i]
    keep = np.ones(len(i), dtype=bool)
    with np.errstate(all="ignore"):
        for a in (i, j):
            t = np.flatnonzero(tangent[a])
            at = a[t]
            across = _across(
                dx[t], dy[t],
                prev_pt[at, 0] - x[at], prev_pt[at, 1] - y[at],
                next_pt[at, 0] - x[at], next_pt[at, 1] - y[at],
            )
            keep[t[across]] = False
    return i[keep], j[keep]


def _across(
    dx: FloatArray,
    dy: FloatArray,
    px: FloatArray,
    py: FloatArray,
    nx: FloatArray,
    ny: FloatArray,
) -> NDArray[np.bool_]:
    """Whether ``(px, py)`` and ``(nx, ny)`` lie certainly on opposite sides of ``(dx, dy)``."""
    pos_p, neg_p = certain_signs(dx * py, dy * px)
    pos_n, neg_n = certain_signs(dx * ny, dy * nx)
    return (pos_p & neg_n) | (neg_p & pos_n)
