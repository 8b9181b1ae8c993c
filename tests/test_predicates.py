"""The exact predicates against rational arithmetic, on inputs built to defeat doubles."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from esovg_drive.predicates import (
    cross_sign,
    cross_sign_scalar,
    dot_sign,
    dot_sign_scalar,
    orient,
)

SETTINGS = {"deadline": None, "max_examples": 400, "suppress_health_check": [HealthCheck.too_slow]}


def _exact(c: tuple[float, ...], dot: bool) -> int:
    ax, ay, bx, by, cx, cy, dx, dy = map(Fraction, c)
    if dot:
        v = (bx - ax) * (dx - cx) + (by - ay) * (dy - cy)
    else:
        v = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
    return (v > 0) - (v < 0)


finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)
scaled = st.builds(
    lambda m, e: math.ldexp(m, e), st.floats(-1, 1), st.integers(-1070, 1000)
)
coordinate = st.one_of(finite, scaled, st.sampled_from([0.0, -0.0, 1.0, 0.1, 5e-324]))


@st.composite
def degenerate(draw) -> tuple[float, ...]:
    """Eight coordinates where d sits on (or an ulp off) the line through c along b - a."""
    ax, ay, bx, by, cx, cy = (draw(coordinate) for _ in range(6))
    kind = draw(st.sampled_from(["random", "on_line", "nudged", "shared", "midpoint"]))
    event(kind)
    if kind == "random":
        return (ax, ay, bx, by, cx, cy, draw(coordinate), draw(coordinate))
    t = draw(st.floats(-4, 4))
    dx, dy = cx + t * (bx - ax), cy + t * (by - ay)
    if not (math.isfinite(dx) and math.isfinite(dy)):
        dx, dy = cx, cy
    if kind == "nudged":
        dx = math.nextafter(dx, draw(st.sampled_from([math.inf, -math.inf])))
    if kind == "shared":
        return (ax, ay, bx, by, ax, ay, bx, by) if draw(st.booleans()) else (
            ax, ay, bx, by, bx, by, ax, ay)
    if kind == "midpoint":
        return (ax, ay, bx, by, ax, ay, (ax + bx) / 2, (ay + by) / 2)
    return (ax, ay, bx, by, cx, cy, dx, dy)


@settings(**SETTINGS)
@given(st.lists(degenerate(), min_size=1, max_size=12))
def test_vector_predicates_are_exact(rows) -> None:
    cols = [np.array([r[k] for r in rows]) for k in range(8)]
    for dot, fn in ((False, cross_sign), (True, dot_sign)):
        got = fn(*cols).tolist()
        assert got == [_exact(r, dot) for r in rows]


@settings(**SETTINGS)
@given(degenerate())
def test_scalar_predicates_are_exact(c) -> None:
    a, b, p, q = (c[0], c[1]), (c[2], c[3]), (c[4], c[5]), (c[6], c[7])
    assert cross_sign_scalar(a, b, p, q) == _exact(c, False)
    assert dot_sign_scalar(a, b, p, q) == _exact(c, True)


def test_orient_on_float_midpoint() -> None:
    # The midpoint of two doubles is usually not exactly on their line once rounded.
    a, b = (2.8528606872133664, 3.9035658150015977), (0.1575079280983247, 4.6122162071174735)
    m = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
    got = int(orient(*map(np.array, ([a[0]], [a[1]], [b[0]], [b[1]], [m[0]], [m[1]])))[0])
    assert got == _exact((*a, *b, *a, *m), False)


def test_orient_of_collinear_diagonal_points_is_zero() -> None:
    x = np.array([0.1, 0.2, 0.3])
    # 0.1, 0.2 and 0.3 * 3 are not exactly collinear in doubles, but (k, k) always is.
    pts = np.array([1e-300, 3.0, 1e300])
    assert orient(pts[:1], pts[:1], pts[1:2], pts[1:2], pts[2:], pts[2:]).tolist() == [0]
    assert int(orient(x[:1], x[:1], x[1:2], x[1:2], x[2:], x[2:])[0]) == 0
