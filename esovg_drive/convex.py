"""Convex polygons as numpy half-planes, for the queries an agent makes every step.

C-space obstacles of boxes are convex, so "where does this polyline first touch an
obstacle", "does this chord cross an obstacle's interior" and "is this point inside one"
reduce to a few array operations over all obstacles at once (Cyrus-Beck clipping), with
none of the per-call cost of building shapely geometries. Same frame and units as the
vertices given (world frame, metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from esovg_drive.geometry import FloatArray


@dataclass(frozen=True)
class HalfPlanes:
    """``N`` convex polygons, polygon ``i`` being ``{x : normal[i, j] . x <= offset[i, j]}``.

    Made by :func:`half_planes`. Zero-length edges (repeated vertices) give a zero normal
    and a positive offset, a constraint every point meets.
    """

    normal: FloatArray
    """``(N, V, 2)`` outward edge normals (not unit length)."""
    offset: FloatArray
    """``(N, V)`` right-hand sides."""

    def __len__(self) -> int:
        return len(self.offset)

    def subset(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> HalfPlanes:
        return HalfPlanes(self.normal[index], self.offset[index])


def half_planes(vertices: FloatArray) -> HalfPlanes:
    """Half-planes of convex polygons given as ``(N, V, 2)`` vertex rings (either
    orientation, not closed; repeated vertices allowed, e.g. to pad rings to one ``V``).

    >>> square = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]])
    >>> bool(contains(half_planes(square), np.array([[0.5, 0.5]]))[0, 0])
    True
    """
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 3 or v.shape[2] != 2:
        raise ValueError(f"vertices: expected an (N, V, 2) array, got shape {v.shape}")
    nxt = np.roll(v, -1, axis=1)
    edge = nxt - v
    # Twice the signed area (shoelace): positive for counter-clockwise rings.
    area = np.sum(v[..., 0] * nxt[..., 1] - nxt[..., 0] * v[..., 1], axis=1)
    sign = np.where(area < 0, -1.0, 1.0)[:, None]
    normal = np.stack([edge[..., 1], -edge[..., 0]], axis=-1) * sign[..., None]
    offset = np.sum(normal * v, axis=-1)
    flat = ~np.any(edge != 0.0, axis=-1)
    offset[flat] = 1.0
    return HalfPlanes(normal, offset)


def contains(planes: HalfPlanes, points: FloatArray) -> NDArray[np.bool_]:
    """``(N, P)``: whether each point lies in each polygon's interior (boundary excluded)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    side = planes.normal @ p.T  # (N, V, P)
    return np.all(side < planes.offset[..., None], axis=1)


def _clip(
    planes: HalfPlanes, a: FloatArray, b: FloatArray, strict: bool
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Per segment ``a[s] -> b[s]`` and polygon: the parameter range ``(lo, hi)`` of the
    segment's line inside the polygon, and whether the line meets it at all."""
    d = b - a  # (S, 2)
    rate = np.einsum("nvk,sk->snv", planes.normal, d)  # (S, N, V)
    slack = planes.offset[None] - np.einsum("nvk,sk->snv", planes.normal, a)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = slack / rate
    lo = np.max(np.where(rate < 0, ratio, -np.inf), axis=2)
    hi = np.min(np.where(rate > 0, ratio, np.inf), axis=2)
    parallel_ok = np.all((rate != 0) | ((slack > 0) if strict else (slack >= 0)), axis=2)
    return lo, hi, parallel_ok


def first_contact(planes: HalfPlanes, polyline: FloatArray) -> FloatArray:
    """``(N,)`` distance along ``polyline`` (``(K, 2)``, metres) to where it first touches
    each polygon (boundary included), ``inf`` where it never does.

    >>> square = half_planes(np.array([[[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]]]))
    >>> first_contact(square, np.array([[0.0, 0.0], [10.0, 0.0]])).tolist()
    [2.0]
    """
    line = np.asarray(polyline, dtype=float)
    n = len(planes)
    if n == 0 or len(line) < 2:
        return np.full(n, np.inf)
    a, b = line[:-1], line[1:]
    lo, hi, ok = _clip(planes, a, b, strict=False)
    enter = np.maximum(lo, 0.0)
    meets = ok & (enter <= np.minimum(hi, 1.0))
    length = np.hypot(*(b - a).T)
    start = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    along = np.where(meets, start[:, None] + enter * length[:, None], np.inf)
    return np.asarray(along.min(axis=0))


def crosses_interior(planes: HalfPlanes, a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
    """``(N,)``: whether the segment ``a -> b`` passes through each polygon's interior
    (running along an edge or touching a vertex does not count)."""
    lo, hi, ok = _clip(planes, np.asarray(a, float)[None], np.asarray(b, float)[None], True)
    lo, hi, ok = lo[0], hi[0], ok[0]
    return np.asarray(ok & (lo < hi) & (lo < 1.0) & (hi > 0.0))


def point_along(polyline: FloatArray, distance_m: float) -> FloatArray:
    """The point ``distance_m`` along ``polyline`` (``(K, 2)``), clamped to its ends.

    >>> point_along(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]), 5.0).tolist()
    [3.0, 2.0]
    """
    line = np.asarray(polyline, dtype=float)
    length = np.hypot(*np.diff(line, axis=0).T)
    cumulative = np.concatenate([[0.0], np.cumsum(length)])
    if len(line) < 2 or distance_m <= 0:
        return line[0].copy()
    if distance_m >= cumulative[-1]:
        return line[-1].copy()
    k = int(np.searchsorted(cumulative, distance_m, side="right") - 1)
    t = (distance_m - cumulative[k]) / length[k]
    return np.asarray(line[k] + t * (line[k + 1] - line[k]))
