"""The controller core: geometry by hand, pure pursuit, IDM, and closed loops.

Closed loops run the controllers against ``kinematic_step`` (highway-env's explicit-Euler
kinematic bicycle) at highway-env's ``dt = 1/15`` s, so no simulator is needed. Every
expected number is worked out by hand in the comment next to it.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from esovg_drive import control
from esovg_drive.control import (
    PurePursuitParams,
    SpeedParams,
    SteeringCommand,
    VehicleState,
    idm_acceleration,
    kinematic_step,
    lookahead_point,
    no_reverse,
    pure_pursuit,
    rear_axle,
    wrap_angle,
)

DT = 1.0 / 15.0  # highway-env's default simulation frequency
L = 5.0  # highway-env's vehicle length = wheelbase of the equivalent rear-axle bicycle
SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}
STRAIGHT = np.array([[-50.0, 0.0], [3000.0, 0.0]])

finite = st.floats(allow_nan=False, allow_infinity=False)
coord = st.floats(-100.0, 100.0, allow_nan=False)


def _raises_naming(name: str, call) -> None:
    """``call()`` raises a ValueError whose message starts with ``name:``."""
    with pytest.raises(ValueError, match="^" + re.escape(name) + ":"):
        call()


# --- module hygiene -----------------------------------------------------------------------


def test_control_imports_numpy_and_the_standard_library_only() -> None:
    tree = ast.parse(Path(control.__file__).read_text())
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    assert roots - set(sys.stdlib_module_names) == {"numpy"}


# Importing the package without the simulator, and the doctests: tests/test_packaging.py.


# --- geometry -----------------------------------------------------------------------------


def test_wrap_angle() -> None:
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi  # the interval is (-pi, pi]
    assert math.isclose(wrap_angle(3 * math.pi / 2), -math.pi / 2)
    assert math.isclose(wrap_angle(-0.3 + 6 * math.pi), -0.3)


def test_rear_axle_by_hand() -> None:
    assert rear_axle((10.0, 0.0), 0.0, 5.0).tolist() == [7.5, 0.0]
    np.testing.assert_allclose(rear_axle((10.0, 0.0), math.pi / 2, 5.0), [10.0, -2.5], atol=1e-12)
    np.testing.assert_allclose(rear_axle((0.0, 0.0), math.pi, 4.0), [2.0, 0.0], atol=1e-12)
    # 3-4-5 triangle: heading atan2(4, 3), half wheelbase 5 -> 3 back in x, 4 back in y.
    np.testing.assert_allclose(
        rear_axle((3.0, 4.0), math.atan2(4, 3), 10.0), [0.0, 0.0], atol=1e-12
    )


@settings(max_examples=50, **SETTINGS)
@given(coord, coord, st.floats(-10.0, 10.0), st.floats(0.1, 10.0))
def test_rear_axle_lies_half_a_wheelbase_behind(x, y, heading, wheelbase) -> None:
    rear = rear_axle((x, y), heading, wheelbase)
    back = np.array([x, y]) - rear
    assert math.isclose(float(np.hypot(*back)), wheelbase / 2, rel_tol=1e-9, abs_tol=1e-9)
    # Along the heading, not against it.
    assert back @ [math.cos(heading), math.sin(heading)] > 0


# --- look-ahead point ---------------------------------------------------------------------


def test_lookahead_on_a_straight_path() -> None:
    point = lookahead_point([[0, 0], [100, 0]], [10, 0], 6.0)
    assert point.tolist() == [16.0, 0.0]  # ahead, not (4, 0) behind


@settings(max_examples=100, **SETTINGS)
@given(
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 80.0),
    st.floats(-3.0, 3.0),
    st.floats(3.5, 15.0),
    coord,
    coord,
)
def test_lookahead_on_a_straight_path_is_ahead_at_the_distance(
    angle, along, offset, distance, x0, y0
) -> None:
    """A 100 m line in any direction, any position within +-3 m of it: the point lies on
    the line, ahead of the position's foot, at exactly ``distance``."""
    u = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-u[1], u[0]])
    origin = np.array([x0, y0])
    path = np.array([origin, origin + 100.0 * u])
    position = origin + along * u + offset * n
    point = lookahead_point(path, position, distance)
    assert math.isclose(float(np.hypot(*(point - position))), distance, rel_tol=1e-9)
    assert abs((point - origin) @ n) < 1e-9  # on the line
    ahead = (point - origin) @ u - along
    # By hand: the foot is at `along`, the circle meets the line sqrt(d^2 - h^2) ahead.
    assert math.isclose(ahead, math.sqrt(distance**2 - offset**2), rel_tol=1e-7, abs_tol=1e-7)


def test_lookahead_round_a_corner() -> None:
    corner = [[0, 0], [10, 0], [10, 10]]
    # From (2, 0) the 5 m circle meets the first leg at (7, 0).
    assert lookahead_point(corner, [2, 0], 5.0).tolist() == [7.0, 0.0]
    # From (7, 0) it reaches past the corner: 3 to the side, so 4 up the second leg.
    assert lookahead_point(corner, [7, 0], 5.0).tolist() == [10.0, 4.0]
    # From (8, 0): 2 to the side, sqrt(25 - 4) up.
    np.testing.assert_allclose(lookahead_point(corner, [8, 0], 5.0), [10.0, math.sqrt(21.0)])
    # Exactly at the corner's distance: the corner itself.
    np.testing.assert_allclose(lookahead_point(corner, [5, 0], 5.0), [10.0, 0.0], atol=1e-12)


def test_lookahead_past_the_end_extends_the_last_segment() -> None:
    assert lookahead_point([[0, 0], [10, 0]], [8, 0], 6.0).tolist() == [14.0, 0.0]
    # Off the path near its end: 3 to the side, 4 ahead on the extension.
    np.testing.assert_allclose(lookahead_point([[0, 0], [10, 0]], [8, 3], 5.0), [12, 0])
    # The extension follows the last segment, round a corner too.
    np.testing.assert_allclose(lookahead_point([[0, 0], [10, 0], [10, 2]], [10, 1], 4.0), [10, 5])
    # Already past the goal: the position projects onto the extension, so the point lies
    # ahead of it at (25, 0), not behind it at (15, 0).
    assert lookahead_point([[0, 0], [10, 0]], [20, 0], 5.0).tolist() == [25.0, 0.0]
    np.testing.assert_allclose(lookahead_point([[0, 0], [10, 0]], [20, 3], 5.0), [24, 0])
    # ... but not past a goal reached by a zero-length last segment: the goal.
    assert lookahead_point([[0, 0], [10, 0], [10, 0]], [20, 0], 5.0).tolist() == [10.0, 0.0]


def test_lookahead_single_point_and_zero_length_last_segment() -> None:
    path = np.array([[3.0, 4.0]])
    point = lookahead_point(path, [0, 0], 1.0)
    assert point.tolist() == [3.0, 4.0]
    point[0] = 99.0
    assert path[0, 0] == 3.0  # a copy, never a view of the caller's path
    assert lookahead_point([[3, 4]], [0, 0], 50.0).tolist() == [3.0, 4.0]
    # The last segment has no direction: no extension, the goal itself.
    assert lookahead_point([[0, 0], [10, 0], [10, 0]], [8, 0], 6.0).tolist() == [10.0, 0.0]
    # Repeated vertices in the middle are skipped over.
    assert lookahead_point([[0, 0], [5, 0], [5, 0], [20, 0]], [3, 0], 6.0).tolist() == [9.0, 0.0]


def test_lookahead_off_the_path() -> None:
    # 3 m beside the path: the 5 m circle meets it 4 m ahead of the foot.
    np.testing.assert_allclose(lookahead_point([[0, 0], [100, 0]], [10, 3], 5.0), [14, 0])
    np.testing.assert_allclose(lookahead_point([[0, 0], [100, 0]], [10, -3], 5.0), [14, 0])
    # Farther from the path than the look-ahead: the closest point.
    assert lookahead_point([[0, 0], [100, 0]], [10, 20], 5.0).tolist() == [10.0, 0.0]


def test_lookahead_behind_the_start() -> None:
    assert lookahead_point([[0, 0], [100, 0]], [-3, 0], 6.0).tolist() == [3.0, 0.0]
    # (-3, 4) is 5 from the start: (x + 3)^2 + 16 = 36 -> x = sqrt(20) - 3.
    np.testing.assert_allclose(
        lookahead_point([[0, 0], [100, 0]], [-3, 4], 6.0), [math.sqrt(20.0) - 3.0, 0.0]
    )
    # The start is farther than the look-ahead: the start (the closest point).
    assert lookahead_point([[0, 0], [100, 0]], [-10, 0], 6.0).tolist() == [0.0, 0.0]


def test_lookahead_walks_forward_from_the_closest_point() -> None:
    # A U-turn 4 m wide; the position (20, 3) is nearest the return leg (y = 4). The circle
    # also meets the outbound leg at (16, 0) and (24, 0), earlier on the path but behind.
    u_turn = [[0, 0], [50, 0], [50, 4], [0, 4]]
    np.testing.assert_allclose(lookahead_point(u_turn, [20, 3], 5.0), [20 - math.sqrt(24), 4.0])
    np.testing.assert_allclose(lookahead_point(u_turn, [20, 1], 5.0), [20 + math.sqrt(24), 0.0])


def _walks(path: np.ndarray, position: np.ndarray, step: float) -> list[np.ndarray]:
    """Points along the path from its point closest to ``position`` (onto the last
    segment's extension when that point is the goal), then along the extension, at most
    ``step`` apart, every vertex included. One walk per closest point: ties within 1e-9
    (a path that doubles back) each start one, since rounding decides between them."""
    a, b = path[:-1], path[1:]
    candidates = []
    for i, (p, q) in enumerate(zip(a, b, strict=True)):
        d = q - p
        dd = float(d @ d)
        t = 0.0 if dd == 0 else min(max(float((position - p) @ d) / dd, 0.0), 1.0)
        candidates.append((float(np.hypot(*(p + t * d - position))), i, t))
    best = min(c[0] for c in candidates)
    last = b[-1] - a[-1]
    walks = []
    for dist, start_seg, start_t in candidates:
        if dist > best + 1e-9:
            continue
        if start_seg == len(a) - 1 and start_t == 1.0 and np.any(last != 0):
            start_t = max(1.0, float((position - a[-1]) @ last) / float(last @ last))
        pieces = []
        for i in range(start_seg, len(a)):
            t0 = start_t if i == start_seg else 0.0
            p, d = a[i], b[i] - a[i]
            if t0 <= 1.0:
                n = max(2, math.ceil(float(np.hypot(*d)) * (1 - t0) / step) + 1)
                pieces.append(p + np.linspace(t0, 1.0, n)[:, None] * d)
        if np.any(last != 0):
            u = last / np.hypot(*last)
            begin = a[-1] + max(start_t, 1.0) * last if start_seg == len(a) - 1 else b[-1]
            reach = float(np.hypot(*(begin - position))) + 50.0
            n = math.ceil(reach / step) + 1
            pieces.append(begin + np.linspace(0.0, reach, n)[:, None] * u)
        walks.append(np.concatenate(pieces))
    return walks


small = st.integers(-10, 10)


@settings(max_examples=150, **SETTINGS)
@given(
    st.lists(st.tuples(small, small), min_size=2, max_size=6),
    st.tuples(st.floats(-12.0, 12.0), st.floats(-12.0, 12.0)),
    st.floats(0.5, 15.0),
)
def test_lookahead_matches_a_sampled_walk(vertices, position, distance) -> None:
    """Oracle: walk the path (and its extension) in steps of 1 mm from the closest point;
    the first sample at least ``distance`` away is within a step of the answer."""
    path = np.array(vertices, dtype=float)
    xy = np.array(position)
    walks = _walks(path, xy, 1e-3)
    start_dist = [float(np.hypot(*(w[0] - xy))) for w in walks]
    # Inside the circle: a crossing lies ahead, or the path ends inside it.
    assume(max(start_dist) < distance - 1e-6)
    point = lookahead_point(path, xy, distance)
    expected = []  # (point, whether it is a crossing) per walk
    for samples in walks:
        beyond = np.flatnonzero(np.hypot(*(samples - xy).T) >= distance)
        # No crossing: no extension (zero-length last segment), so the goal.
        expected.append((samples[beyond[0]], True) if len(beyond) else (path[-1], False))
    gaps = [float(np.hypot(*(point - e))) for e, _ in expected]
    k = int(np.argmin(gaps))
    assert gaps[k] <= 1.01e-3, (point, expected)
    if expected[k][1]:
        assert math.isclose(float(np.hypot(*(point - xy))), distance, rel_tol=1e-9, abs_tol=1e-9)
    else:
        assert point.tolist() == path[-1].tolist()


def test_lookahead_rejects_bad_input() -> None:
    _raises_naming("path", lambda: lookahead_point([1, 2], [0, 0], 1.0))
    _raises_naming("path", lambda: lookahead_point(np.zeros((0, 2)), [0, 0], 1.0))
    _raises_naming("path", lambda: lookahead_point([[0, 0], [math.nan, 1]], [0, 0], 1.0))
    _raises_naming("position", lambda: lookahead_point([[0, 0], [1, 0]], [0, 0, 0], 1.0))
    _raises_naming("position", lambda: lookahead_point([[0, 0], [1, 0]], [math.inf, 0], 1.0))
    _raises_naming("distance_m", lambda: lookahead_point([[0, 0], [1, 0]], [0, 0], -1.0))
    _raises_naming("distance_m", lambda: lookahead_point([[0, 0], [1, 0]], [0, 0], math.nan))


# --- pure pursuit -------------------------------------------------------------------------


def test_pure_pursuit_aligned_with_a_straight_path() -> None:
    command = pure_pursuit((0.0, 0.0), 0.0, 20.0, STRAIGHT)
    assert isinstance(command, SteeringCommand)
    assert command.steering_rad == 0.0
    assert command.alpha_rad == 0.0
    assert command.cross_track_m == 0.0
    assert command.lookahead_m == 0.6 * 20.0 + 6.0
    # The circle is centred on the rear axle (-2.5, 0): 18 m ahead of it.
    assert command.lookahead_point.tolist() == [15.5, 0.0]
    assert not command.lookahead_point.flags.writeable


def test_pure_pursuit_by_hand() -> None:
    # Rear axle at the origin, path y = 3: l_d = 6 at standstill, target (sqrt(27), 3),
    # sin(alpha) = 3 / 6, delta = atan(2 * 5 * 0.5 / 6).
    command = pure_pursuit((2.5, 0.0), 0.0, 0.0, [[-10, 3], [100, 3]])
    np.testing.assert_allclose(command.lookahead_point, [math.sqrt(27.0), 3.0])
    assert math.isclose(command.alpha_rad, math.pi / 6)
    assert math.isclose(command.steering_rad, math.atan(5.0 / 6.0))
    assert math.isclose(command.cross_track_m, -3.0)  # right of the path's direction


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_pure_pursuit_steers_toward_the_path(side) -> None:
    """Path to the left -> positive steering -> heading grows (counter-clockwise)."""
    path = [[-10.0, 2.0 * side], [200.0, 2.0 * side]]
    command = pure_pursuit((0.0, 0.0), 0.0, 15.0, path)
    assert math.copysign(1.0, command.steering_rad) == side
    assert math.copysign(1.0, command.alpha_rad) == side
    assert math.isclose(command.cross_track_m, -2.0 * side)
    state = kinematic_step(VehicleState(0.0, 0.0, 0.0, 15.0), 0.0, command.steering_rad, DT)
    assert math.copysign(1.0, state.heading_rad) == side
    assert math.copysign(1.0, state.y_m) == side


def test_cross_track_sign_follows_the_path_direction() -> None:
    # The same line driven the other way: the car at y = 2 is now right of it.
    forward = pure_pursuit((0.0, 2.0), 0.0, 10.0, [[-100, 0], [100, 0]])
    backward = pure_pursuit((0.0, 2.0), math.pi, 10.0, [[100, 0], [-100, 0]])
    assert math.isclose(forward.cross_track_m, 2.0)
    assert math.isclose(backward.cross_track_m, -2.0)
    assert forward.steering_rad < 0 < backward.steering_rad
    assert math.isclose(forward.steering_rad, -backward.steering_rad)


def test_pure_pursuit_clips_the_steering() -> None:
    # Target 6 m dead left of the rear axle: delta = atan(2 * 5 / 6) = 59 deg > 45 deg.
    path = [[0.0, 6.0], [0.0, 100.0]]
    command = pure_pursuit((2.5, 0.0), 0.0, 0.0, path)
    assert math.isclose(command.alpha_rad, math.pi / 2)
    assert command.steering_rad == math.pi / 4
    mirrored = pure_pursuit((2.5, 0.0), 0.0, 0.0, [[0.0, -6.0], [0.0, -100.0]])
    assert mirrored.steering_rad == -math.pi / 4
    tight = pure_pursuit(
        (0.0, 0.0), 0.0, 10.0, [[-10, 2], [100, 2]], PurePursuitParams(max_steering_rad=0.01)
    )
    assert tight.steering_rad == 0.01


def test_pure_pursuit_wraps_alpha() -> None:
    # Heading 3.1 rad (almost -x); the path runs along -x at y = -1, on the left of a car
    # facing -x. The target's bearing is just above -pi, so bearing - heading is near -2 pi
    # and wraps to a small positive alpha (steer left).
    heading = 3.1
    path = [[10.0, -1.0], [-100.0, -1.0]]
    center = rear_axle((0.0, 0.0), heading + math.pi, L)  # puts the rear axle at the origin
    command = pure_pursuit(center, heading, 0.0, path)
    target = command.lookahead_point
    bearing = math.atan2(target[1], target[0])
    assert bearing < -math.pi / 2  # the unwrapped difference is below -pi
    expected = bearing - heading + 2 * math.pi
    assert -math.pi < command.alpha_rad <= math.pi
    assert math.isclose(command.alpha_rad, expected)
    assert 0 < command.alpha_rad < 0.5
    assert command.steering_rad > 0
    # Headings are not wrapped by highway-env: whole turns change nothing.
    turned = pure_pursuit(center, heading + 4 * math.pi, 0.0, path)
    assert math.isclose(turned.alpha_rad, command.alpha_rad, abs_tol=1e-9)
    assert math.isclose(turned.steering_rad, command.steering_rad, abs_tol=1e-9)


def test_pure_pursuit_takes_numpy_numbers() -> None:
    plain = pure_pursuit((0.0, 1.0), 0.1, 20.0, STRAIGHT)
    for heading, speed in ((np.float64(0.1), np.float32(20.0)), (np.array(0.1), np.array(20))):
        command = pure_pursuit(np.array([0.0, 1.0]), heading, speed, STRAIGHT)
        assert math.isclose(command.steering_rad, plain.steering_rad, rel_tol=1e-6)
    _raises_naming("speed_mps", lambda: pure_pursuit((0, 0), 0.0, np.array([1.0]), STRAIGHT))
    _raises_naming("speed_mps", lambda: pure_pursuit((0, 0), 0.0, np.bool_(True), STRAIGHT))


def test_pure_pursuit_special_cases() -> None:
    # Negative speed: the minimum look-ahead.
    assert pure_pursuit((0, 0), 0.0, -5.0, STRAIGHT).lookahead_m == 6.0
    # A one-point path at the rear axle: nothing to steer toward.
    command = pure_pursuit((2.5, 0.0), 0.0, 10.0, [[0.0, 0.0]])
    assert command.steering_rad == 0.0
    assert command.alpha_rad == 0.0
    assert command.cross_track_m == 0.0


@settings(max_examples=60, **SETTINGS)
@given(
    st.tuples(coord, coord),
    st.floats(-math.pi, math.pi),
    st.tuples(coord, coord),
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 35.0),
)
def test_pure_pursuit_is_invariant_under_rigid_motions(center, heading, shift, turn, speed):
    path = np.array([[0.0, 0.0], [30.0, 5.0], [60.0, -10.0], [120.0, 0.0]])
    before = pure_pursuit(center, heading, speed, path)
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, -s], [s, c]])

    def move(points):
        return np.asarray(points) @ rot.T + shift

    after = pure_pursuit(move(center), heading + turn, speed, move(path))
    assert math.isclose(after.steering_rad, before.steering_rad, abs_tol=1e-7)
    assert math.isclose(after.cross_track_m, before.cross_track_m, abs_tol=1e-7)
    np.testing.assert_allclose(after.lookahead_point, move(before.lookahead_point), atol=1e-7)
    mirrored = pure_pursuit(
        (center[0], -center[1]), -heading, speed, path * [1.0, -1.0]
    )  # reflection in the x axis: steering and cross-track change sign
    assert math.isclose(mirrored.steering_rad, -before.steering_rad, abs_tol=1e-7)
    assert math.isclose(abs(mirrored.cross_track_m), abs(before.cross_track_m), abs_tol=1e-7)
    # The side is undefined on the line of a segment (behind the start, or beyond a corner,
    # the nearest point is a vertex straight ahead or behind): positive there by convention.
    rear = rear_axle(center, heading, L)
    d, rel = np.diff(path, axis=0), rear - path[:-1]
    if np.all(np.abs(d[:, 0] * rel[:, 1] - d[:, 1] * rel[:, 0]) > 1e-6):
        assert math.isclose(mirrored.cross_track_m, -before.cross_track_m, abs_tol=1e-7)


def test_pure_pursuit_rejects_bad_input() -> None:
    _raises_naming("path", lambda: pure_pursuit((0, 0), 0.0, 1.0, [[0, 0, 0]]))
    _raises_naming("center", lambda: pure_pursuit((0, math.nan), 0.0, 1.0, STRAIGHT))
    _raises_naming("heading_rad", lambda: pure_pursuit((0, 0), math.inf, 1.0, STRAIGHT))
    _raises_naming("speed_mps", lambda: pure_pursuit((0, 0), 0.0, math.nan, STRAIGHT))
    _raises_naming("speed_mps", lambda: pure_pursuit((0, 0), 0.0, "fast", STRAIGHT))


# --- closed loop: pure pursuit on highway-env's kinematics --------------------------------


def _track(path, state: VehicleState, duration_s: float) -> tuple[VehicleState, list]:
    """Drive ``duration_s`` at constant speed; the states and commands of every step."""
    log = []
    for _ in range(round(duration_s / DT)):
        command = pure_pursuit(state.center, state.heading_rad, state.speed_mps, path)
        log.append((state, command))
        state = kinematic_step(state, 0.0, command.steering_rad, DT)
    return state, log


def _final_cross_track(state: VehicleState) -> float:
    return float(rear_axle(state.center, state.heading_rad, L)[1])  # path: the x axis


@pytest.mark.parametrize("heading", [0.2, -0.2], ids=["away", "toward"])
def test_straight_line_converges(heading) -> None:
    """Centre 1.5 m left of the x axis, 0.2 rad away from it or toward it, 20 m/s.

    Linearised, the rear axle's offset obeys e'' + (2v/l_d) e' + (2v^2/l_d^2) e = 0: damping
    ratio 1/sqrt(2) (4 % overshoot of a pure offset) and time constant l_d / v = 0.9 s, so
    15 s is ample. Heading toward the path adds lateral speed; the overshoot measured in
    the simulation is 0.11 m (away) and 0.39 m (toward), under the 0.5 m bound.
    """
    end, log = _track(STRAIGHT, VehicleState(0.0, 1.5, heading, 20.0), 15.0)
    assert abs(_final_cross_track(end)) < 0.05
    assert abs(end.heading_rad) < 0.01
    cross = np.array([command.cross_track_m for _, command in log])
    centre_y = np.array([state.y_m for state, _ in log])
    assert cross.min() > -0.5  # never more than 0.5 m past the path on the other side
    assert centre_y.min() > -0.5


@settings(max_examples=25, **SETTINGS)
@given(
    st.floats(5.0, 35.0),
    st.floats(-2.0, 2.0),
    st.floats(-0.3, 0.3),
)
def test_straight_line_converges_at_any_speed(speed, offset, heading) -> None:
    # The time constant l_d / v = 0.6 + 6 / v is at most 1.8 s (at 5 m/s): 15 s is over
    # eight of them, enough to shrink 2 m and 0.3 rad below 5 cm and 0.01 rad.
    end, log = _track(STRAIGHT, VehicleState(0.0, offset, heading, speed), 15.0)
    assert abs(_final_cross_track(end)) < 0.05
    assert abs(end.heading_rad) < 0.01
    assert all(math.isfinite(command.steering_rad) for _, command in log)


def test_circle_is_tracked() -> None:
    """A counter-clockwise circle of radius 60 m as a 200-vertex polyline, at 15 m/s.

    In continuous time, rear-axle pure pursuit on a circle has no steady-state error (the
    arc through the rear axle and a target on the circle, tangent to the heading, is the
    circle itself), so "pure pursuit cuts corners" does not apply here. Two small effects
    remain: highway-env's explicit Euler moves each step along the heading at the step's
    start, half a step's turn (w dt / 2, w = v / R) behind the chord's direction; pure
    pursuit balances that heading error with an outward offset e = (w dt / 2) l_d =
    v dt l_d / (2 R) = 15 * (1/15) * 15 / 120 = 0.125 m. The polyline's chords lie up to
    R (1 - cos(pi / 200)) = 7 mm inside the circle. Bound: 0.125 + 0.007 + margin = 0.15 m,
    after 8 s (about nine time constants l_d / v = 1 s) for a start 1 m off the circle.
    """
    radius, speed = 60.0, 15.0
    angles = np.linspace(0.0, 0.97 * 2 * math.pi, 201)  # open: the walk never wraps round
    circle = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    for start_radius in (radius - 1.0, radius, radius + 1.0):
        # Rear axle at (start_radius, 0) heading +y; 22 s cover 315 of the path's 349 deg.
        state = VehicleState(start_radius, L / 2, math.pi / 2, speed)
        _, log = _track(circle, state, 22.0)
        settled = log[round(8.0 / DT) :]
        off = np.array(
            [np.hypot(*rear_axle(s.center, s.heading_rad, L)) - radius for s, _ in settled]
        )
        assert np.abs(off).max() < 0.15
        # The offset is the predicted Euler lag, outward (not a cut corner).
        predicted = speed * DT * (0.6 * speed + 6.0) / (2 * radius)
        assert np.all(np.abs(off - predicted) < 0.02)


# --- vehicle model ------------------------------------------------------------------------


def test_kinematic_step_by_hand() -> None:
    state = VehicleState(1.0, 2.0, 0.5, 10.0)
    # Straight: move v dt along the heading, speed changes by a dt.
    straight = kinematic_step(state, 3.0, 0.0, 0.1)
    assert math.isclose(straight.x_m, 1.0 + math.cos(0.5))
    assert math.isclose(straight.y_m, 2.0 + math.sin(0.5))
    assert straight.heading_rad == 0.5
    assert math.isclose(straight.speed_mps, 10.3)
    # Full left lock: beta = atan(tan(pi/4) / 2) = atan(0.5); sin(beta) = 1/sqrt(5).
    beta = math.atan(0.5)
    turn = kinematic_step(state, -2.0, math.pi / 4, 0.1)
    assert math.isclose(turn.x_m, 1.0 + math.cos(0.5 + beta))
    assert math.isclose(turn.y_m, 2.0 + math.sin(0.5 + beta))
    assert math.isclose(turn.heading_rad, 0.5 + 10.0 / math.sqrt(5) / 2.5 * 0.1)
    assert math.isclose(turn.speed_mps, 9.8)
    # Other lengths: psi_dot = v sin(beta) / (length / 2).
    long = kinematic_step(state, 0.0, math.pi / 4, 0.1, length_m=10.0)
    assert math.isclose(long.heading_rad, 0.5 + 10.0 / math.sqrt(5) / 5.0 * 0.1)
    # Standing still: nothing moves.
    parked = kinematic_step(VehicleState(1.0, 2.0, 0.5, 0.0), 0.0, 0.3, DT)
    assert (parked.x_m, parked.y_m, parked.heading_rad) == (1.0, 2.0, 0.5)
    np.testing.assert_array_equal(parked.center, [1.0, 2.0])


@settings(max_examples=50, **SETTINGS)
@given(st.floats(-math.pi / 4, math.pi / 4), st.floats(1.0, 35.0), st.floats(-math.pi, math.pi))
def test_rear_axle_is_a_bicycle_with_the_vehicle_length_as_wheelbase(steering, speed, heading):
    """The rear axle moves along the heading at v cos(beta) and turns at v_r tan(delta) / L
    (to first order in dt, explicit Euler being first order)."""
    dt = 1e-6
    state = VehicleState(3.0, -4.0, heading, speed)
    after = kinematic_step(state, 0.0, steering, dt)
    move = rear_axle(after.center, after.heading_rad, L) - rear_axle(state.center, heading, L)
    beta = math.atan(0.5 * math.tan(steering))
    rear_speed = speed * math.cos(beta)
    np.testing.assert_allclose(
        move / dt, rear_speed * np.array([math.cos(heading), math.sin(heading)]), atol=1e-4
    )
    turn_rate = (after.heading_rad - heading) / dt
    assert math.isclose(turn_rate, rear_speed * math.tan(steering) / L, abs_tol=1e-6)


# --- speed: IDM ---------------------------------------------------------------------------


def test_idm_free_road() -> None:
    params = SpeedParams()
    assert idm_acceleration(0.0, math.inf, 0.0) == params.max_accel_mps2
    assert idm_acceleration(10.0, math.inf, 0.0) > 0
    assert abs(idm_acceleration(25.0, math.inf, 0.0)) < 1e-12
    assert idm_acceleration(30.0, math.inf, 0.0) < 0
    # By hand: 3 * (1 - (20/25)^4) = 3 * (1 - 0.4096).
    assert math.isclose(idm_acceleration(20.0, math.inf, 0.0), 3.0 * (1 - 0.4096))
    # The closing speed cannot matter without a leader.
    assert idm_acceleration(20.0, math.inf, 15.0) == idm_acceleration(20.0, math.inf, -15.0)


def test_idm_by_hand() -> None:
    # v = 20, dv = 5, s = 50: s* = 5 + 20 * 1.5 + 20 * 5 / (2 sqrt(15)) = 35 + 50 / sqrt(15).
    s_star = 35.0 + 50.0 / math.sqrt(15.0)
    expected = 3.0 * (1 - 0.4096 - (s_star / 50.0) ** 2)
    assert math.isclose(idm_acceleration(20.0, 50.0, 5.0), expected)
    # A leader pulling away fast: the dynamic term is clipped at 0, s* = s0.
    assert math.isclose(idm_acceleration(20.0, 50.0, -100.0), 3.0 * (1 - 0.4096 - 0.01))


@pytest.mark.parametrize("speed", [0.0, 5.0, 15.0, 24.0])
def test_idm_equilibrium_gap(speed) -> None:
    # Equal speeds, gap s_e = s*(v, 0) / sqrt(1 - (v/v0)^4): the bracket is exactly 0.
    params = SpeedParams()
    s_star = params.min_gap_m + speed * params.time_headway_s
    gap = s_star / math.sqrt(1 - (speed / params.target_speed_mps) ** 4)
    assert abs(idm_acceleration(speed, gap, 0.0, params)) < 1e-9
    assert idm_acceleration(speed, gap * 1.1, 0.0, params) > 0
    assert idm_acceleration(speed, gap * 0.9, 0.0, params) < 0


def test_idm_overlap_brakes_fully() -> None:
    params = SpeedParams(max_decel_mps2=4.0)
    for gap in (0.0, -3.0, -math.inf):
        assert idm_acceleration(10.0, gap, -5.0, params) == -4.0
    # A gap far below s* saturates at the limit too.
    assert idm_acceleration(30.0, 0.5, 10.0, params) == -4.0


@pytest.mark.parametrize(("speed", "gap"), [(25.0, 100.0), (30.0, 200.0), (10.0, 30.0)])
def test_idm_stops_behind_a_stopped_leader(speed, gap) -> None:
    """Leader at rest; the ego follows highway-env's longitudinal Euler step. It stops
    before the leader, settling at the IDM standstill gap s0 = 5 m (Euler undershoots it by
    a few cm), and never rolls backwards."""
    position, v = 0.0, speed
    gaps, speeds = [], []
    for _ in range(round(60.0 / DT)):
        accel = no_reverse(idm_acceleration(v, gap - position, v), v, DT)
        assert -5.0 <= accel <= 3.0
        position, v = position + v * DT, v + accel * DT
        gaps.append(gap - position)
        speeds.append(v)
    assert min(gaps) > 0
    assert min(speeds) >= 0
    assert speeds[-1] < 1e-3
    assert abs(gaps[-1] - 5.0) < 0.25


gaps = st.one_of(finite, st.just(math.inf), st.just(-math.inf))
positive = st.floats(min_value=5e-324, allow_nan=False, allow_infinity=False)
nonnegative = st.floats(min_value=0.0, allow_nan=False, allow_infinity=False)
any_params = st.builds(
    SpeedParams,
    target_speed_mps=positive,
    max_accel_mps2=positive,
    comfortable_decel_mps2=positive,
    max_decel_mps2=positive,
    time_headway_s=nonnegative,
    min_gap_m=nonnegative,
)


@settings(max_examples=400, **SETTINGS)
@given(finite, gaps, finite, st.one_of(st.just(SpeedParams()), any_params))
def test_idm_is_never_nan_and_stays_within_limits(speed, gap, closing, params) -> None:
    accel = idm_acceleration(speed, gap, closing, params)
    assert isinstance(accel, float)
    assert not math.isnan(accel)
    assert -params.max_decel_mps2 <= accel <= params.max_accel_mps2


@settings(max_examples=200, **SETTINGS)
@given(st.floats(0.0, 50.0), st.floats(0.01, 500.0), st.floats(0.01, 500.0), st.floats(-30, 30))
def test_idm_is_monotone(speed, gap_a, gap_b, closing) -> None:
    """More room never means less acceleration; closing in faster never means more."""
    near, far = sorted((gap_a, gap_b))
    assert idm_acceleration(speed, near, closing) <= idm_acceleration(speed, far, closing)
    assert idm_acceleration(speed, far, closing) <= idm_acceleration(speed, math.inf, closing)
    assert idm_acceleration(speed, near, closing + 1.0) <= idm_acceleration(speed, near, closing)


def test_idm_rejects_bad_input() -> None:
    _raises_naming("speed_mps", lambda: idm_acceleration(math.nan, 10.0, 0.0))
    _raises_naming("speed_mps", lambda: idm_acceleration(math.inf, 10.0, 0.0))
    _raises_naming("gap_m", lambda: idm_acceleration(10.0, math.nan, 0.0))
    _raises_naming("closing_speed_mps", lambda: idm_acceleration(10.0, 10.0, math.inf))


# --- speed: no reversing ------------------------------------------------------------------


def test_no_reverse_by_hand() -> None:
    assert no_reverse(-5.0, 10.0, 0.1) == -5.0  # 10 - 0.5 >= 0: unchanged
    assert math.isclose(no_reverse(-5.0, 0.2, 0.1), -2.0)  # stops exactly
    assert no_reverse(-5.0, 0.0, DT) == 0.0
    assert math.isclose(no_reverse(-5.0, -1.0, 0.1), 10.0)  # rolling back: back to 0
    assert no_reverse(2.0, 0.0, DT) == 2.0
    _raises_naming("dt_s", lambda: no_reverse(-1.0, 1.0, 0.0))
    _raises_naming("accel_mps2", lambda: no_reverse(math.nan, 1.0, 0.1))
    _raises_naming("speed_mps", lambda: no_reverse(-1.0, math.inf, 0.1))


@settings(max_examples=300, **SETTINGS)
@given(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0), st.floats(1e-3, 1.0))
def test_no_reverse_never_leaves_a_negative_speed(accel, speed, dt) -> None:
    clamped = no_reverse(accel, speed, dt)
    assert clamped >= accel
    assert speed + clamped * dt >= 0
    if speed + accel * dt >= 0:
        assert clamped == accel
    else:  # the smallest change that stops the car: the new speed is ~0
        assert speed + clamped * dt < 1e-9


# --- parameters ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "name", "value"),
    [
        (PurePursuitParams, "wheelbase_m", 0.0),
        (PurePursuitParams, "wheelbase_m", math.inf),
        (PurePursuitParams, "lookahead_gain_s", -0.1),
        (PurePursuitParams, "lookahead_gain_s", math.nan),
        (PurePursuitParams, "lookahead_min_m", 0.0),
        (PurePursuitParams, "max_steering_rad", 0.0),
        (PurePursuitParams, "max_steering_rad", math.pi / 2),
        (PurePursuitParams, "max_steering_rad", "wide"),
        (PurePursuitParams, "max_steering_rad", True),
        (SpeedParams, "target_speed_mps", 0.0),
        (SpeedParams, "max_accel_mps2", -1.0),
        (SpeedParams, "comfortable_decel_mps2", 0.0),
        (SpeedParams, "max_decel_mps2", 0.0),
        (SpeedParams, "max_decel_mps2", math.inf),
        (SpeedParams, "time_headway_s", -1.0),
        (SpeedParams, "min_gap_m", -1.0),
        (SpeedParams, "min_gap_m", math.nan),
    ],
)
def test_params_reject_bad_values_naming_the_field(cls, name, value) -> None:
    _raises_naming(name, lambda: cls(**{name: value}))


def test_params_accept_edges_and_are_frozen() -> None:
    PurePursuitParams(lookahead_gain_s=0.0, max_steering_rad=1.5)
    SpeedParams(time_headway_s=0.0, min_gap_m=0.0)
    params = SpeedParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.min_gap_m = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        PurePursuitParams().wheelbase_m = 1.0  # type: ignore[misc]


# --- curve speed limit ------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [10.0, 20.0, 55.0])
def test_curve_speed_limit_on_a_circle_is_sqrt_of_lateral_accel_times_radius(
    radius: float,
) -> None:
    angles = np.linspace(0.0, 1.2, 25)
    arc = np.column_stack([radius * np.sin(angles), radius - radius * np.cos(angles)])
    # On the curve already: its own limit, whatever the braking room (the first arc starts
    # where the vehicle is). Before it, braking room to where it begins allows more now.
    assert control.curve_speed_limit(arc, 4.0, 0.0) == pytest.approx(math.sqrt(4.0 * radius))
    assert control.curve_speed_limit(arc, 4.0, 3.0) == pytest.approx(math.sqrt(4.0 * radius))
    before = np.vstack([[[-10.0, 0.0]], arc])
    expected = math.sqrt(4.0 * radius + 2.0 * 3.0 * 10.0)
    assert control.curve_speed_limit(before, 4.0, 3.0) == pytest.approx(expected, rel=1e-9)


def test_curve_speed_limit_sees_a_curve_ahead_of_a_straight() -> None:
    straight = np.column_stack([np.linspace(-100.0, 0.0, 21), np.zeros(21)])
    angles = np.linspace(0.0, 1.0, 11)[1:]
    bend = np.column_stack([20 * np.sin(angles), 20 - 20 * np.cos(angles)])
    path = np.vstack([straight, bend])
    limit = control.curve_speed_limit(path, 4.0, 3.0)
    # The bend (radius 20 m) starts 100 m ahead: its limit with 100 m of braking room
    # (the corner where it joins the straight is gentler).
    assert limit == pytest.approx(math.sqrt(80.0 + 2 * 3.0 * 100.0), rel=1e-9)
    assert control.curve_speed_limit(straight, 4.0, 3.0) == math.inf
    assert control.curve_speed_limit(straight[:2], 4.0, 3.0) == math.inf


@pytest.mark.parametrize(
    ("args", "name"),
    [(([[0, 0], [1, 0], [2, 1]], 0.0, 1.0), "max_lateral_accel_mps2"),
     (([[0, 0], [1, 0], [2, 1]], 1.0, -1.0), "decel_mps2"),
     (([[0, 0], [1, math.nan], [2, 1]], 1.0, 1.0), "path")],
)  # fmt: skip
def test_curve_speed_limit_names_a_bad_argument(args: tuple, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        control.curve_speed_limit(*args)
