"""The reduced visibility graph of a growing obstacle subset, kept between widenings.

Nodes are the start, the goal, the free convex corners of the forbidden set and the free
points where boundaries touch; an edge is a free segment between two nodes, tangent to
the ring at every corner node it leaves (a shortest path bends only around corners).
When ESOVG's considered set grows, the graph is updated rather than rebuilt: the nodes
the new obstacles leave alone stay, their edges are tested against the new obstacles
only (and fully where they run along a new edge, where a union could close them), and
only the new nodes' edges are tested against every considered obstacle.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from esovg_drive.freespace import FreeSpace
from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.predicates import certain_signs
from esovg_drive.search import astar_dense, dense_weights
from esovg_drive.visibility import blocking_pairs

#: Up to this many (pair, ring edge) combinations, old and new pairs are tested in one call.
ONE_CALL_WORK = 1 << 18


class VisibilityGraph:
    """The graph from ``start`` to ``goal`` over a subset of ``space``'s obstacles."""

    def __init__(self, space: FreeSpace, start: FloatArray, goal: FloatArray) -> None:
        self.space = space
        self.start = start
        self.goal = goal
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

    @property
    def n_nodes(self) -> int:
        return len(self.xy)

    @property
    def n_edges(self) -> int:
        return len(self.edge_i)

    def _test(self, i: IntArray, j: IntArray, mask: NDArray[np.bool_], region: bool) -> NDArray:
        """Mask of pairs ``(i, j)`` of node positions whose segment is free among ``mask``,
        and of those that run along an edge of ``mask``'s rings."""
        rings = self.space.rings.select(mask, region=region)
        p, q = self.xy[i], self.xy[j]
        seg, _, along = blocking_pairs(p, q, rings)
        free = np.ones(len(i), dtype=bool)
        free[seg] = False
        return np.stack([free, along])

    def grow(self, mask: NDArray[np.bool_]) -> None:
        """Bring the graph to the subset ``mask`` (a superset of the current one)."""
        t0 = time.perf_counter()
        new = mask & ~self.mask
        space, rings = self.space, self.space.rings
        nodes = space.nodes(mask, self.start, self.goal)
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

        n_kept, n = int(keep.sum()), len(self.xy)
        # New edges: every pair with a new node, tested against everything considered.
        i, j = np.triu_indices(n, 1)
        fresh = j >= n_kept if self._built else np.ones(len(i), dtype=bool)
        i, j = self._tangent_pairs(i[fresh], j[fresh])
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

    def _tangent_pairs(self, i: IntArray, j: IntArray) -> tuple[IntArray, IntArray]:
        """Drop pairs that are certainly not tangent at a corner node they leave.

        A float filter: a pair is dropped only when both ring neighbours of the corner lie
        on opposite sides of its line beyond Shewchuk's error bound (keeping a pair that
        is not tangent costs time, dropping one that is could cost the shortest path).
        """
        x, y = self.xy[:, 0], self.xy[:, 1]
        dx, dy = x[j] - x[i], y[j] - y[i]
        keep = np.ones(len(i), dtype=bool)
        with np.errstate(all="ignore"):
            for a in (i, j):
                t = np.flatnonzero(self.tangent[a])
                at = a[t]
                across = _across(
                    dx[t], dy[t],
                    self.prev_pt[at, 0] - x[at], self.prev_pt[at, 1] - y[at],
                    self.next_pt[at, 0] - x[at], self.next_pt[at, 1] - y[at],
                )
                keep[t[across]] = False
        return i[keep], j[keep]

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
