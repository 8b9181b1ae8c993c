"""Exact signs of the planner's two predicates in compiled code (Numba).

:mod:`esovg_drive.predicates` evaluates ``(b - a) x (d - c)`` and ``(b - a) . (d - c)``
with a float filter and falls back to Python integers. Here the fallback is Shewchuk's
expansion arithmetic instead: each difference is split exactly into two doubles
(``two_diff``), each product of two such pairs into eight (``two_product``, Dekker's
split), and the sixteen terms are summed without error (``two_sum``) into a
nonoverlapping expansion whose largest component has the sign of the exact value.

These steps are exact only without overflow or underflow, so they run only when every
part of the differences lies between ``2**-450`` and ``2**450`` (or is zero); otherwise
:data:`OUT_OF_RANGE` is returned and the caller hands the case to the integer fallback.
"""

from __future__ import annotations

import numba
import numpy as np

from esovg_drive.predicates import ABS_FLOOR, ERROR_BOUND

#: Returned by :func:`cross` and :func:`dot` when the exact steps could overflow or underflow.
OUT_OF_RANGE = 2
_SPLITTER = 134217729.0  # 2**27 + 1
_LO, _HI = 2.0**-450, 2.0**450

#: Numba's compiler as the compiled loops use it: compiled on first call, cached on disk.
compiled = numba.njit(cache=True, nogil=True)
_jit = compiled


@_jit
def _two_sum(a: float, b: float) -> tuple[float, float]:
    x = a + b
    bv = x - a
    av = x - bv
    return x, (a - av) + (b - bv)


@_jit
def _two_diff(a: float, b: float) -> tuple[float, float]:
    x = a - b
    bv = a - x
    av = x + bv
    return x, (a - av) + (bv - b)


@_jit
def _split(a: float) -> tuple[float, float]:
    c = _SPLITTER * a
    big = c - a
    hi = c - big
    return hi, a - hi


@_jit
def _two_product(a: float, b: float) -> tuple[float, float]:
    x = a * b
    a_hi, a_lo = _split(a)
    b_hi, b_lo = _split(b)
    err = x - a_hi * b_hi
    err -= a_lo * b_hi
    err -= a_hi * b_lo
    return x, a_lo * b_lo - err


@_jit
def _in_range(x: float) -> bool:
    return x == 0.0 or _LO <= abs(x) <= _HI


@_jit
def _grow(e: np.ndarray, n: int, b: float) -> int:
    """Add ``b`` to the nonoverlapping expansion ``e[:n]`` (ascending); its new length."""
    q = b
    for i in range(n):
        q, e[i] = _two_sum(q, e[i])
    e[n] = q
    return n + 1


@_jit
def _add_product(e: np.ndarray, n: int, u: tuple[float, float], w: tuple[float, float],
                 sign: float) -> int:
    for x in (u[0], u[1]):
        for y in (w[0], w[1]):
            hi, lo = _two_product(x, y)
            n = _grow(e, n, sign * lo)
            n = _grow(e, n, sign * hi)
    return n


@_jit
def _exact(
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float,
    is_dot: bool,
) -> int:
    u1, v1 = _two_diff(bx, ax), _two_diff(by, ay)
    wx, wy = _two_diff(dx, cx), _two_diff(dy, cy)
    for part in (u1[0], u1[1], v1[0], v1[1], wx[0], wx[1], wy[0], wy[1]):
        if not _in_range(part):
            return OUT_OF_RANGE
    e = np.empty(32)
    if is_dot:  # u1 wx + v1 wy
        n = _add_product(e, 0, u1, wx, 1.0)
        n = _add_product(e, n, v1, wy, 1.0)
    else:  # u1 wy - v1 wx
        n = _add_product(e, 0, u1, wy, 1.0)
        n = _add_product(e, n, v1, wx, -1.0)
    for i in range(n - 1, -1, -1):
        if e[i] > 0.0:
            return 1
        if e[i] < 0.0:
            return -1
    return 0


@_jit
def _sgn(x: float) -> int:
    return (x > 0.0) - (x < 0.0)


@_jit
def _one_product(a: float, b: float, c: float, d: float) -> int:
    """Sign of ``a b + c d`` when one of the four is zero. Each is a float difference of
    two inputs, which has the exact difference's sign (and is zero only when it is), so
    the zero product is exactly zero and the other's sign is the product of two signs."""
    if a == 0.0 or b == 0.0:
        return _sgn(c) * _sgn(d)
    return _sgn(a) * _sgn(b)


@_jit
def filtered(left: float, right: float) -> int:
    """+1 / -1 when ``left - right`` (two products of input differences) certainly has
    that sign by Shewchuk's bound, 0 when the float value cannot decide (also inf, nan)."""
    det = left - right
    bound = ERROR_BOUND * (abs(left) + abs(right)) + ABS_FLOOR
    if det > bound:
        return 1
    if det < -bound:
        return -1
    return 0


@_jit
def _exact_sign(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float,
                dy: float, is_dot: bool) -> int:
    u1, v1, w_x, w_y = bx - ax, by - ay, dx - cx, dy - cy
    if is_dot:  # u1 w_x + v1 w_y
        left, right, a, b, c, d = u1 * w_x, -(v1 * w_y), u1, w_x, v1, w_y
    else:  # u1 w_y - v1 w_x
        left, right, a, b, c, d = u1 * w_y, v1 * w_x, u1, w_y, -v1, w_x
    sign = filtered(left, right)
    if sign != 0:
        return sign
    if a == 0.0 or b == 0.0 or c == 0.0 or d == 0.0:
        return _one_product(a, b, c, d)
    return _exact(ax, ay, bx, by, cx, cy, dx, dy, is_dot)


@_jit
def cross(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float,
          dy: float) -> int:
    """Exact sign of ``(b - a) x (d - c)``; :data:`OUT_OF_RANGE` when it cannot tell."""
    return _exact_sign(ax, ay, bx, by, cx, cy, dx, dy, False)


@_jit
def dot(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float,
        dy: float) -> int:
    """Exact sign of ``(b - a) . (d - c)``; :data:`OUT_OF_RANGE` when it cannot tell."""
    return _exact_sign(ax, ay, bx, by, cx, cy, dx, dy, True)


@_jit
def orient(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> int:
    """Exact side of ``c`` against the line ``a -> b`` (+1 left); or OUT_OF_RANGE."""
    return cross(ax, ay, bx, by, ax, ay, cx, cy)


def signs(coords: np.ndarray, is_dot: bool) -> np.ndarray:
    """:func:`cross` or :func:`dot` of each row ``(ax, ay, bx, by, cx, cy, dx, dy)``
    (for the tests)."""
    return _signs(np.ascontiguousarray(coords, dtype=np.float64), is_dot)  # type: ignore[no-any-return]


@_jit
def _signs(coords: np.ndarray, is_dot: bool) -> np.ndarray:
    out = np.empty(len(coords), dtype=np.int8)
    for k in range(len(coords)):
        c = coords[k]
        if is_dot:
            out[k] = dot(c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7])
        else:
            out[k] = cross(c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7])
    return out
