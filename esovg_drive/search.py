"""Shortest paths over a small dense graph (a few hundred nodes at most)."""

from __future__ import annotations

import numpy as np

from esovg_drive.geometry import FloatArray, IntArray
from esovg_drive.jit import jit_enabled


def astar_dense(
    weights: FloatArray, source: int, target: int, heuristic: FloatArray
) -> tuple[list[int], float]:
    """A* over a dense ``(N, N)`` weight matrix (``inf`` where there is no edge).

    ``heuristic`` must be consistent (the Euclidean distance to the target is), so the
    result is the exact shortest path. Returns ``(nodes, length)``, or ``([], inf)`` when
    ``target`` is unreachable.

    >>> w = np.array([[np.inf, 1.0, 5.0], [1.0, np.inf, 1.0], [5.0, 1.0, np.inf]])
    >>> astar_dense(w, 0, 2, np.zeros(3))
    ([0, 1, 2], 2.0)
    """
    if jit_enabled():
        from esovg_drive.kernels import astar

        return astar(weights, source, target, heuristic)
    n = len(weights)
    g = np.full(n, np.inf)
    g[source] = 0.0
    parent = np.full(n, -1, dtype=np.intp)
    open_f = np.full(n, np.inf)  # f = g + h of open nodes, inf when closed or unseen
    open_f[source] = heuristic[source]
    while True:
        node = int(np.argmin(open_f))
        if not np.isfinite(open_f[node]):
            return [], float("inf")
        if node == target:
            break
        open_f[node] = np.inf
        g_node = g[node]
        cand = g_node + weights[node]
        better = cand < g
        if better.any():
            g[better] = cand[better]
            parent[better] = node
            open_f[better] = cand[better] + heuristic[better]
    path = [target]
    while path[-1] != source:
        path.append(int(parent[path[-1]]))
    path.reverse()
    return path, float(g[target])


def dense_weights(n: int, i: IntArray, j: IntArray, nodes: FloatArray) -> FloatArray:
    """Symmetric ``(n, n)`` matrix of Euclidean edge lengths, ``inf`` off the edge set."""
    weights = np.full((n, n), np.inf)
    lengths = np.hypot(*(nodes[j] - nodes[i]).T)
    weights[i, j] = lengths
    weights[j, i] = lengths
    return weights
