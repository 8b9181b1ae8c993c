"""Exact sign predicates on double-precision inputs: a floating-point filter, exact fallback.

Every geometric decision of the planner reduces to the sign of one of two expressions in
the coordinates of input points (doubles as given, never rounded results):

* ``cross_sign(a, b, c, d)`` = sign((b - a) x (d - c)), orientation when ``c = a``;
* ``dot_sign(a, b, c, d)`` = sign((b - a) . (d - c)).

Both are ``u1 * v2 -/+ v1 * u2`` of four differences of inputs. Evaluated in doubles, the
error is at most ``(3 + 16 eps) eps (|u1 v2| + |v1 u2|)`` (Shewchuk's ``ccwerrboundA``,
eps = 2^-53), which holds whatever points the differences are of. A sign is accepted
when the computed value exceeds that bound; the rest (exact zeros and near-degenerate
cases, usually a handful) are decided exactly: a difference that is exactly zero fixes
its product's sign at once, and the others are evaluated in Python integers.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
SignArray = NDArray[np.int8]

_EPS = 2.0**-53
#: Shewchuk's ccwerrboundA: relative error bound of the two-product determinant.
ERROR_BOUND = (3.0 + 16.0 * _EPS) * _EPS
#: Added to the bound: covers the absolute error of gradual underflow (a few 2^-1074).
ABS_FLOOR = 2.0**-1000


def _exact_sign(coords: tuple[float, ...], dot: bool) -> int:
    """Exact sign of ``(bx-ax)(dy-cy) - (by-ay)(dx-cx)`` (or the dot form) in integers."""
    ratios = [x.as_integer_ratio() for x in coords]
    shift = max(den.bit_length() for _, den in ratios) - 1
    ax, ay, bx, by, cx, cy, dx, dy = (
        num << (shift - den.bit_length() + 1) for num, den in ratios
    )
    if dot:
        value = (bx - ax) * (dx - cx) + (by - ay) * (dy - cy)
    else:
        value = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
    return (value > 0) - (value < 0)


def _signs(coords: tuple[FloatArray, ...], dot: bool) -> SignArray:
    """Exact sign of ``u1 w_y - v1 w_x`` (cross) or ``u1 w_x + v1 w_y`` (dot), where
    ``(u1, v1) = b - a`` and ``(w_x, w_y) = d - c``, for ``coords = (ax, ay, ..., dy)``."""
    ax, ay, bx, by, cx, cy, dx, dy = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in coords)
    )
    if ax.size == 0:
        return np.zeros(ax.shape, dtype=np.int8)
    with np.errstate(all="ignore"):
        u1, v1, w_x, w_y = bx - ax, by - ay, dx - cx, dy - cy
        if dot:
            left, right = u1 * w_x, -(v1 * w_y)
        else:
            left, right = u1 * w_y, v1 * w_x
        det = left - right
        bound = np.abs(left)
        bound += np.abs(right)
        bound *= ERROR_BOUND
        bound += ABS_FLOOR
        sign = (det > 0).view(np.int8) - (det < 0).view(np.int8)
        unsure = ~(np.abs(det) > bound)  # also catches inf and nan
    if not unsure.any():
        return sign
    k = np.flatnonzero(unsure)
    # A zero difference makes its product exactly zero; the other product's sign is then
    # the product of two exact difference signs.
    su, sv, sx, sy = (np.sign(v[k]) for v in (u1, v1, w_x, w_y))
    left_s, right_s = (su * sx, -(sv * sy)) if dot else (su * sy, sv * sx)
    left_zero, right_zero = left_s == 0, right_s == 0
    resolved = left_zero | right_zero
    sign[k[resolved]] = np.where(left_zero, -right_s, left_s)[resolved].astype(np.int8)
    if not dot:
        # The same two points twice (either way round): parallel, a zero cross product.
        same = (ax[k] == cx[k]) & (ay[k] == cy[k]) & (bx[k] == dx[k]) & (by[k] == dy[k])
        same |= (ax[k] == dx[k]) & (ay[k] == dy[k]) & (bx[k] == cx[k]) & (by[k] == cy[k])
        sign[k[same & ~resolved]] = 0
        resolved |= same
    rest = k[~resolved]
    if len(rest):
        cols = (ax, ay, bx, by, cx, cy, dx, dy)
        rows = zip(*(c[rest].tolist() for c in cols), strict=True)
        sign[rest] = [_exact_sign(row, dot) for row in rows]
    return sign


def cross_sign(
    ax: FloatArray,
    ay: FloatArray,
    bx: FloatArray,
    by: FloatArray,
    cx: FloatArray,
    cy: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
) -> SignArray:
    """Exact sign of the cross product ``(b - a) x (d - c)``, element-wise, as int8.

    ``+1`` when ``d - c`` points counter-clockwise of ``b - a``. Arguments broadcast.

    >>> z = np.zeros(1)
    >>> int(cross_sign(z, z, z + 1, z, z, z, z + 0.1, z + 1e-300)[0])
    1
    """
    return _signs((ax, ay, bx, by, cx, cy, dx, dy), dot=False)


def dot_sign(
    ax: FloatArray,
    ay: FloatArray,
    bx: FloatArray,
    by: FloatArray,
    cx: FloatArray,
    cy: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
) -> SignArray:
    """Exact sign of the dot product ``(b - a) . (d - c)``, element-wise, as int8."""
    return _signs((ax, ay, bx, by, cx, cy, dx, dy), dot=True)


def orient(
    ax: FloatArray, ay: FloatArray, bx: FloatArray, by: FloatArray, cx: FloatArray, cy: FloatArray
) -> SignArray:
    """Exact orientation of ``c`` against the line ``a -> b``: +1 left, -1 right, 0 on it."""
    return cross_sign(ax, ay, bx, by, ax, ay, cx, cy)


Point = tuple[float, float]


def _scalar_sign(a: Point, b: Point, c: Point, d: Point, dot: bool) -> int:
    if dot:
        left, right = (b[0] - a[0]) * (d[0] - c[0]), -((b[1] - a[1]) * (d[1] - c[1]))
    else:
        left, right = (b[0] - a[0]) * (d[1] - c[1]), (b[1] - a[1]) * (d[0] - c[0])
    det = left - right
    if abs(det) > ERROR_BOUND * (abs(left) + abs(right)) + ABS_FLOOR:  # false for inf, nan
        return 1 if det > 0 else -1
    return _exact_sign((*a, *b, *c, *d), dot)


def cross_sign_scalar(a: Point, b: Point, c: Point, d: Point) -> int:
    """:func:`cross_sign` for points given as plain float pairs (scalar, exact)."""
    return _scalar_sign(a, b, c, d, dot=False)


def dot_sign_scalar(a: Point, b: Point, c: Point, d: Point) -> int:
    """:func:`dot_sign` for points given as plain float pairs (scalar, exact)."""
    return _scalar_sign(a, b, c, d, dot=True)


def certain_signs(left: FloatArray, right: FloatArray) -> tuple[NDArray[np.bool_], ...]:
    """Where ``left - right`` is certainly positive and where certainly negative, for
    ``left``, ``right`` two products of differences of inputs (Shewchuk's bound, with
    the underflow floor). Neither mask holds where the float value cannot decide: for the
    filters that only save work, which then keep the case."""
    with np.errstate(all="ignore"):
        det = left - right
        bound = ERROR_BOUND * (np.abs(left) + np.abs(right)) + ABS_FLOOR
        return det > bound, det < -bound


def orient_along(p: FloatArray, q: FloatArray, c: FloatArray) -> SignArray:
    """:func:`orient` of points ``c`` against lines ``p -> q``, all ``(M, 2)`` arrays.

    The same filter and fallback, with the direction ``q - p`` shared: the hot path of
    the segment tests.
    """
    if len(p) == 0:
        return np.zeros(0, dtype=np.int8)
    with np.errstate(all="ignore"):
        dx: FloatArray = q[:, 0] - p[:, 0]
        dy: FloatArray = q[:, 1] - p[:, 1]
        left: FloatArray = dx * (c[:, 1] - p[:, 1])
        right: FloatArray = dy * (c[:, 0] - p[:, 0])
        det: FloatArray = left - right
        np.abs(left, out=left)
        np.abs(right, out=right)
        left += right
        left *= ERROR_BOUND
        left += ABS_FLOOR
        sign = (det > 0).view(np.int8) - (det < 0).view(np.int8)
        np.abs(det, out=det)
        unsure = np.flatnonzero(~(det > left))
    if len(unsure):
        k = unsure
        sign[k] = orient(p[k, 0], p[k, 1], q[k, 0], q[k, 1], c[k, 0], c[k, 1])
    return sign
