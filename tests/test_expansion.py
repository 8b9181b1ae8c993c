"""The compiled exact signs (expansion arithmetic) against Python's exact integers."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from esovg_drive.expansion import OUT_OF_RANGE, signs
from esovg_drive.predicates import cross_sign, dot_sign


def _nudged(draw, x: float) -> float:
    for _ in range(draw(st.integers(0, 3))):
        x = math.nextafter(x, draw(st.sampled_from([-math.inf, math.inf])))
    return x


@st.composite
def near_degenerate(draw):
    """Rows ``(a, b, c, d)`` with ``c = a`` half the time and ``d`` on the line ``a b`` (a
    float point of it, a few ulps off), at offsets up to 1e6: where the float filter
    cannot decide."""
    scale = draw(st.sampled_from([1.0, 1e-3, 1e3, 1e6]))
    origin = draw(st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)))
    a = (origin[0] + scale * draw(st.floats(-1, 1)), origin[1] + scale * draw(st.floats(-1, 1)))
    b = (origin[0] + scale * draw(st.floats(-1, 1)), origin[1] + scale * draw(st.floats(-1, 1)))
    t = draw(st.floats(-2, 2))
    d = (_nudged(draw, a[0] + t * (b[0] - a[0])), _nudged(draw, a[1] + t * (b[1] - a[1])))
    c = a if draw(st.booleans()) else (_nudged(draw, a[0]), _nudged(draw, a[1]))
    return (*a, *b, *c, *d)


wide = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=400, deadline=None)
@given(rows=st.lists(near_degenerate(), min_size=1, max_size=20), is_dot=st.booleans())
def test_signs_match_integers_near_degenerate(rows, is_dot) -> None:
    coords = np.array(rows)
    got = signs(coords, is_dot)
    want = (dot_sign if is_dot else cross_sign)(*coords.T)
    tiny = np.any((coords != 0) & (np.abs(coords) < 1e-100), axis=1)  # an ulp off 0
    assert not np.any((got == OUT_OF_RANGE) & ~tiny)  # moderate magnitudes: in range
    known = got != OUT_OF_RANGE
    np.testing.assert_array_equal(got[known], want[known])


@settings(max_examples=300, deadline=None)
@given(rows=st.lists(st.tuples(*[wide] * 8), min_size=1, max_size=20), is_dot=st.booleans())
def test_signs_are_exact_or_say_out_of_range(rows, is_dot) -> None:
    """Any doubles (1e-300 and 1e300 included): the exact sign, or OUT_OF_RANGE."""
    coords = np.array(rows)
    got = signs(coords, is_dot)
    want = (dot_sign if is_dot else cross_sign)(*coords.T)
    known = got != OUT_OF_RANGE
    np.testing.assert_array_equal(got[known], want[known])


def test_exactly_collinear_and_one_ulp_off() -> None:
    a, b = (0.1, 0.1), (0.3, 0.3)
    on = (0.7, 0.7)  # on the diagonal, exactly
    off = (0.7, math.nextafter(0.7, 1.0))
    rows = np.array([[*a, *b, *a, *on], [*a, *b, *a, *off]])
    np.testing.assert_array_equal(signs(rows, False), cross_sign(*rows.T))
    assert signs(rows, False).tolist() == [0, 1]
