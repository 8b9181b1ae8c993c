"""Convex polygons as numpy half-planes, for the queries an agent makes every step.

C-space obstacles of boxes are convex, so "where does this polyline first touch an
obstacle", "does this chord cross an obstacle's interior" and "is this point inside one"
reduce to a few array operations over all obstacles at once (Cyrus-Beck clipping), with
none of the per-call cost of building shapely geometries. Same frame and units as the
vertices given (world frame, metres).

These are plain floating-point predicates, not GEOS's robust ones: a point within rounding
(about 1e-15 relative) of an edge's line, a polygon's own vertex included, may be found on
either side of it. The agent uses them where a margin of centimetres or more makes that
immaterial (targets 1 m short of a polygon, the leader's gap, the steering chord).
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from esovg_drive.geometry import FloatArray

_all = np.logical_and.reduce
_max = np.maximum.reduce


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
    x, y = v[..., 0], v[..., 1]
    nx = np.concatenate([x[:, 1:], x[:, :1]], axis=1)
    ny = np.concatenate([y[:, 1:], y[:, :1]], axis=1)
    # Outward normals of a counter-clockwise ring are the edges turned clockwise; twice
    # the signed area (shoelace) tells the orientation.
    a, b = ny - y, x - nx
    if len(v):
        flip = np.sum(x * ny - nx * y, axis=1) < 0
        a[flip] *= -1.0
        b[flip] *= -1.0
    offset = a * x + b * y
    # Zero-length edges, and slivers of rounding (a Minkowski sum's ring can end with a
    # spike of 1e-16 m), bound nothing: a constraint every point meets.
    scale = 1.0 + float(np.abs(v).max()) if v.size else 1.0
    flat = np.hypot(a, b) <= 1e-9 * scale
    a[flat], b[flat], offset[flat] = 0.0, 0.0, 1.0
    normal = np.stack([a, b], axis=-1)
    return HalfPlanes(normal, offset)


def contains(planes: HalfPlanes, points: FloatArray) -> NDArray[np.bool_]:
    """``(N, P)``: whether each point lies in each polygon's interior (boundary excluded)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    side = planes.normal @ p.T  # (N, V, P)
    return _all(side < planes.offset[..., None], axis=1)


@functools.lru_cache(maxsize=16)
def _bounds_template(v: int, n: int, s: int) -> FloatArray:
    """``(V + 1, 2, N, S)`` starting bounds for :func:`_clip`: ``-inf`` for each edge and a
    last row ``(0, -1)``, the segment's own ends (read-only; copy it)."""
    template = np.full((v + 1, 2, n, s), -np.inf)
    template[v, 1] = -1.0
    template[v, 0] = 0.0
    template.setflags(write=False)
    return template


def _clip(
    planes: HalfPlanes, a: FloatArray, b: FloatArray, strict: bool
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per polygon and segment ``a[s] -> b[s]``: the segment's parameter range inside the
    polygon as ``(N, S)`` arrays ``(enter, -exit)``, where ``enter = max(lo, 0)`` and ``exit
    = min(hi, 1)`` for the range ``(lo, hi)`` of the segment's line; ``enter`` is NaN
    where the line runs parallel to an edge outside it. The segment meets the polygon
    where ``enter <= exit``; also returns ``b - a``.

    Edge ``j`` bounds the parameter by ``slack / rate``: from below where ``rate < 0``,
    from above where ``rate > 0``. The upper bounds are taken negated, as ``slack / (-rate)``
    (the same quotient, negated exactly), so that one maximum over the edges and the
    segment's ends gives both; the arrays are edge-major, where numpy reduces fastest.

    The values are those of the former ``(S, N)`` formulation bit for bit: the same two
    matrix products (the per-polygon blocks only written with another row stride), the
    same quotients, and maxima and minima, which are exact. (A bound of ``-0.0`` may come
    out as ``0.0``; only comparisons and ``start + enter * length`` see it.)
    """
    d = b - a  # (S, 2)
    n, v = planes.offset.shape
    s = len(d)
    # planes.normal @ d.T and planes.normal @ a.T, stored edge-major (V, N, S).
    rates = np.empty((v, 2, n, s))  # [:, 0]: rate, [:, 1]: -rate
    rate = rates[:, 0]
    np.matmul(planes.normal, d.T, out=rate.transpose(1, 0, 2))
    np.negative(rate, out=rates[:, 1])
    normal_a = np.empty((v, n, s))
    np.matmul(planes.normal, a.T, out=normal_a.transpose(1, 0, 2))
    if v == 0:  # as the reductions over no edges did
        raise ValueError("zero-size array to reduction operation maximum which has no identity")
    slack = planes.offset.T[..., None] - normal_a  # (V, N, S)
    bounds = _bounds_template(v, n, s).copy()
    np.divide(slack[:, None], rates, out=bounds[:v], where=rates < 0)
    # Parallel to an edge and outside it (on it, if strict): no parameter is inside. NaN
    # (not inf) marks it: the maximum keeps it, every comparison fails, and NaN * length
    # raises no warning for a zero-length segment.
    inside = (slack > 0) if strict else (slack >= 0)
    np.copyto(bounds[:v, 0], np.nan, where=(rate == 0) > inside)
    clipped = _max(bounds, axis=0)
    return clipped[0], clipped[1], d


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
    enter, neg_exit, d = _clip(planes, line[:-1], line[1:], strict=False)
    meets = enter <= -neg_exit  # (N, S)
    length = np.hypot(d[:, 0], d[:, 1])
    # Distance to each segment's start: np.cumsum's sequential sums, in plain floats.
    start, total = [], 0.0
    for step in length.tolist():
        start.append(total)
        total += step
    along = np.array(start) + enter * length
    return np.minimum.reduce(along, axis=1, where=meets, initial=np.inf)


def deepest(planes: HalfPlanes, polyline: FloatArray) -> FloatArray:
    """``(N,)`` how deep (m) ``polyline`` goes into each polygon, as seen at the middle of
    each segment's stretch inside it (a lower bound of the deepest point; ``-inf`` where it
    stays outside): the least distance from there to the polygon's edge lines."""
    line = np.asarray(polyline, dtype=float)
    n = len(planes)
    if n == 0 or len(line) < 2:
        return np.full(n, -np.inf)
    with np.errstate(over="ignore"):  # a near-parallel edge: its bound is +-inf, as meant
        enter, neg_exit, d = _clip(planes, line[:-1], line[1:], strict=False)
    meets = enter <= -neg_exit  # (N, S)
    with np.errstate(invalid="ignore"):
        middle = np.where(meets, 0.5 * (enter - neg_exit), 0.0)  # (N, S)
    x = line[:-1][None] + middle[..., None] * d[None]  # (N, S, 2)
    norm = np.hypot(planes.normal[..., 0], planes.normal[..., 1])  # (N, V)
    slack = planes.offset[:, None, :] - np.einsum("nvk,nsk->nsv", planes.normal, x)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(norm[:, None, :] > 0, slack / norm[:, None, :], np.inf).min(axis=2)
    return np.where(meets, depth, -np.inf).max(axis=1)  # type: ignore[no-any-return]


def crosses_interior(planes: HalfPlanes, a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
    """``(N,)``: whether the segment ``a -> b`` passes through each polygon's interior
    (running along an edge or touching a vertex does not count)."""
    a2, b2 = np.asarray(a, float)[None], np.asarray(b, float)[None]
    enter, neg_exit, _ = _clip(planes, a2, b2, strict=True)
    # max(lo, 0) < min(hi, 1) is lo < hi, lo < 1 and hi > 0.
    return (enter < -neg_exit)[:, 0]


def polyline_length(polyline: FloatArray) -> float:
    """Length of a ``(K, 2)`` polyline (plain floats: the lines here have few points)."""
    total = 0.0
    pts = np.asarray(polyline, dtype=float).tolist()
    for (x0, y0), (x1, y1) in itertools.pairwise(pts):
        total += math.hypot(x1 - x0, y1 - y0)
    return total


def point_along(polyline: FloatArray, distance_m: float) -> FloatArray:
    """The point ``distance_m`` along ``polyline`` (``(K, 2)``), clamped to its ends.

    >>> point_along(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]), 5.0).tolist()
    [3.0, 2.0]
    """
    pts = np.asarray(polyline, dtype=float).tolist()
    left = float(distance_m)
    if left > 0:
        for (x0, y0), (x1, y1) in itertools.pairwise(pts):
            step = math.hypot(x1 - x0, y1 - y0)
            if left < step:
                t = left / step
                return np.array([x0 + t * (x1 - x0), y0 + t * (y1 - y0)])
            left -= step
        return np.array(pts[-1])
    return np.array(pts[0])
