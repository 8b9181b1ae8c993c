"""Path tracking and speed control for highway-env's kinematic vehicle.

The controlled model is highway-env's ``Vehicle`` (explicit Euler, ``dt = 1/15`` s by
default), whose state is the centre ``(x, y)`` of its 5 x 2 m box, the heading ``psi``
(radians, counter-clockwise from the world x axis) and the speed ``v``::

    beta = arctan(tan(delta) / 2)                # l_r = l_f = LENGTH / 2
    x   += v cos(psi + beta) dt,   y += v sin(psi + beta) dt
    psi += v sin(beta) / (LENGTH / 2) dt,        v += a dt

Its rear axle, at ``centre - (LENGTH / 2) (cos psi, sin psi)``, moves along ``psi`` with
speed ``v cos(beta)`` and turns at ``v_rear tan(delta) / LENGTH``: a standard kinematic
bicycle with wheelbase ``LENGTH``, so rear-axle pure pursuit applies unchanged.

Everything is in one planar world frame, lengths in metres, angles in radians, speeds in
m/s and accelerations in m/s^2. This module imports numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Slack, in segment lengths, when accepting a circle-segment intersection at a segment's
#: end (rounding may put a root at a vertex a hair outside [0, 1]).
_EPS = 1e-12


def _is_number(value: Any) -> bool:
    """A real number: Python or numpy scalar, or a 0-d numeric array; never a bool."""
    if isinstance(value, np.ndarray) and value.shape == ():
        return value.dtype.kind in "iuf"
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)


def _number(value: Any, name: str, *, allow_inf: bool = False) -> float:
    """``value`` as a float; ``ValueError`` naming ``name`` when it is no number or NaN."""
    if type(value) is float:  # the common case, checked as below without the type tests
        if math.isnan(value) or (not allow_inf and math.isinf(value)):
            raise ValueError(f"{name}: must be finite, got {value}")
        return value
    if not _is_number(value):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    number = float(value)
    if math.isnan(number) or (not allow_inf and math.isinf(number)):
        raise ValueError(f"{name}: must be finite, got {number}")
    return number


def _check_fields(params: Any, rules: dict[str, tuple[float, bool, float, bool]]) -> None:
    """Check every field is a finite number in its ``(low, low_open, high, high_open)`` range."""
    for item in fields(params):
        value = _number(getattr(params, item.name), item.name)
        low, low_open, high, high_open = rules[item.name]
        too_low = value <= low if low_open else value < low
        too_high = value >= high if high_open else value > high
        if too_low or too_high:
            interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
            raise ValueError(f"{item.name}: must lie in {interval}, got {value}")


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _as_point(value: Any, name: str) -> FloatArray:
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an (x, y) pair of numbers, got {value!r}") from exc
    if point.shape != (2,):
        raise ValueError(f"{name}: expected an (x, y) pair, got shape {point.shape}")
    x, y = point.tolist()
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name}: coordinates must be finite, got {point.tolist()}")
    return point


def _as_path(value: Any) -> FloatArray:
    try:
        path = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError("path: expected a (K, 2) array of points") from exc
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 1:
        raise ValueError(f"path: expected a (K, 2) array with K >= 1, got shape {path.shape}")
    if not np.isfinite(path).all():
        raise ValueError("path: coordinates must be finite")
    return path


def wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` wrapped into ``(-pi, pi]``.

    Examples
    --------
    >>> wrap_angle(3 * math.pi / 2), wrap_angle(-math.pi)
    (-1.5707963267948966, 3.141592653589793)
    """
    wrapped = math.remainder(angle_rad, math.tau)
    return math.pi if wrapped <= -math.pi else wrapped


# --- geometry -------------------------------------------------------------------------------


def rear_axle(center: Any, heading_rad: float, wheelbase_m: float) -> FloatArray:
    """World position of the rear axle, ``wheelbase_m / 2`` behind the box centre.

    Parameters
    ----------
    center : ``(x, y)`` of the vehicle's box centre, world frame, metres.
    heading_rad : heading, radians counter-clockwise from the world x axis.
    wheelbase_m : wheelbase in metres (highway-env: the vehicle length, 5 m).

    Examples
    --------
    >>> rear_axle((10.0, 0.0), 0.0, 5.0).tolist()
    [7.5, 0.0]
    """
    c = _as_point(center, "center")
    psi = _number(heading_rad, "heading_rad")
    half = 0.5 * _number(wheelbase_m, "wheelbase_m")
    return c - half * np.array([math.cos(psi), math.sin(psi)])


#: A closest point of a path, as :func:`_project` gives it: ``(segment, t, x, y,
#: distance_m)``; ``segment`` is the index of the segment holding it (0 when the path is one
#: point), ``t`` its parameter on that segment (in [0, 1], or above 1 on the last segment's
#: extension past the goal), ``(x, y)`` the point.
_Projection = tuple[int, float, float, float, float]


def _project(points: list[list[float]], px: float, py: float) -> _Projection:
    """Closest point of the polyline ``points`` to ``(px, py)`` (first one on ties).

    When that point is the goal and the last segment has a direction, the projection
    continues along the segment's extension: a position past the goal projects onto the
    ray beyond it, never back onto the goal. (Treating the ray as part of the path for
    every position would let it steal the projection from earlier parts it passes near.)

    Plain floats: paths are a few vertices long, where numpy's per-call cost dominates.
    """
    if len(points) == 1:
        x0, y0 = points[0]
        return 0, 0.0, x0, y0, math.hypot(px - x0, py - y0)
    best = (math.inf, 0, 0.0, 0.0, 0.0, 0.0)  # distance, segment, t, clipped t, foot x, y
    for i in range(len(points) - 1):
        (ax, ay), (bx, by) = points[i], points[i + 1]
        dx, dy = bx - ax, by - ay
        length_sq = dx * dx + dy * dy
        t = ((px - ax) * dx + (py - ay) * dy) / length_sq if length_sq > 0 else 0.0
        c = min(max(t, 0.0), 1.0)
        fx, fy = ax + c * dx, ay + c * dy
        dist = math.hypot(px - fx, py - fy)
        if dist < best[0]:
            best = (dist, i, t, c, fx, fy)
    dist, i, t, c, fx, fy = best
    if i == len(points) - 2 and t > 1.0:  # past the goal: onto the extension
        (ax, ay), (bx, by) = points[i], points[i + 1]
        x, y = ax + t * (bx - ax), ay + t * (by - ay)
        return i, t, x, y, math.hypot(px - x, py - y)
    return i, c, fx, fy, dist


def _lookahead(
    points: list[list[float]], px: float, py: float, distance_m: float
) -> tuple[float, float, _Projection]:
    """The look-ahead point ``(x, y)`` of :func:`lookahead_point` and the projection."""
    projection = _project(points, px, py)
    if len(points) == 1:
        x0, y0 = points[0]
        return x0, y0, projection
    segment, t_projection, foot_x, foot_y, foot_m = projection
    last = len(points) - 2
    for j in range(segment, last + 1):
        (ax, ay), (bx, by) = points[j], points[j + 1]
        dx, dy = bx - ax, by - ay
        length_sq = dx * dx + dy * dy
        if length_sq <= 0:
            continue
        length = math.sqrt(length_sq)
        rx, ry = px - ax, py - ay
        # Circle-line intersection about the foot of the perpendicular: s = s_f +- w, with
        # the perpendicular offset from the cross product (no cancellation in
        # |f|^2 - (f.d)^2/|d|^2).
        s_foot = (rx * dx + ry * dy) / length_sq
        offset = (dx * ry - dy * rx) / length
        chord_sq = distance_m * distance_m - offset * offset
        if chord_sq < 0:
            continue
        half = math.sqrt(chord_sq) / length
        low = t_projection if j == segment else 0.0
        high = math.inf if j == last else 1.0  # extend the last segment beyond the goal
        for root in (s_foot - half, s_foot + half):
            if low - _EPS <= root <= high + _EPS:
                s = min(max(root, low), high)
                return ax + s * dx, ay + s * dy, projection
    # No point of the (extended) path ahead lies at distance_m: either the path ends inside
    # the circle without an extension, or the whole path is farther away.
    if foot_m < distance_m:
        x_end, y_end = points[-1]
        return x_end, y_end, projection
    return foot_x, foot_y, projection


def lookahead_point(path: Any, position: Any, distance_m: float) -> FloatArray:
    """The first point of ``path`` ahead of ``position`` at distance ``distance_m`` from it.

    From the point of the path closest to ``position`` (first one on ties), walk forward
    along the path and return the first point whose Euclidean distance from ``position``
    is ``distance_m``. Past the goal the last segment is extended as a ray, both for the
    walk and for the closest point: when the goal is the closest point of the path, the
    position projects onto the ray beyond it.

    When no such point exists the fallback is: the last point, if the path ends within
    ``distance_m`` and cannot be extended (one point, or a zero-length last segment);
    otherwise the closest point of the path (the whole path is farther than ``distance_m``).

    Parameters
    ----------
    path : ``(K, 2)`` polyline from start to goal, K >= 1, world frame, metres.
    position : ``(x, y)``, world frame (the rear axle for pure pursuit).
    distance_m : look-ahead distance, metres, >= 0.

    Returns
    -------
    numpy.ndarray
        ``(2,)`` point in the world frame.

    Examples
    --------
    >>> lookahead_point([[0, 0], [10, 0], [10, 10]], [7, 0], 5.0).tolist()
    [10.0, 4.0]
    """
    polyline = _as_path(path)
    xy = _as_point(position, "position")
    distance = _number(distance_m, "distance_m")
    if distance < 0:
        raise ValueError(f"distance_m: must be >= 0, got {distance}")
    x, y = xy.tolist()
    target_x, target_y, _ = _lookahead(polyline.tolist(), x, y, distance)
    return np.array([target_x, target_y])


# --- pure pursuit ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PurePursuitParams:
    """Rear-axle pure pursuit; the look-ahead distance is ``l_d = k * v + L0``."""

    wheelbase_m: float = 5.0
    """Wheelbase ``L``, metres; highway-env's vehicle length."""
    lookahead_gain_s: float = 0.6
    """``k``: seconds of travel added to the look-ahead distance."""
    lookahead_min_m: float = 6.0
    """``L0``: look-ahead distance at standstill, metres."""
    max_steering_rad: float = math.pi / 4
    """Steering limit; highway-env's action space allows +-pi/4."""

    def __post_init__(self) -> None:
        inf = math.inf
        _check_fields(
            self,
            {
                "wheelbase_m": (0.0, True, inf, True),
                "lookahead_gain_s": (0.0, False, inf, True),
                "lookahead_min_m": (0.0, True, inf, True),
                "max_steering_rad": (0.0, True, math.pi / 2, True),
            },
        )


@dataclass(frozen=True)
class SteeringCommand:
    """One pure-pursuit decision; points in the world frame."""

    steering_rad: float
    """Front-wheel angle ``delta``, clipped to +-``max_steering_rad``; positive turns left."""
    lookahead_point: FloatArray
    """``(2,)`` target point on the path (read-only)."""
    lookahead_m: float
    """Look-ahead distance ``l_d`` asked for, metres."""
    alpha_rad: float
    """Angle from the heading to the target seen from the rear axle, in (-pi, pi]."""
    cross_track_m: float
    """Signed distance of the rear axle from its closest point on the path (past the goal:
    on the extension), positive left of that segment's direction; positive when the side
    is undefined (on the segment's line, beyond a vertex) and for a one-point path."""


def pure_pursuit(
    center: Any,
    heading_rad: float,
    speed_mps: float,
    path: Any,
    params: PurePursuitParams = PurePursuitParams(),
) -> SteeringCommand:
    """Steering angle that puts the rear axle on an arc through the look-ahead point.

    ``l_d = k * max(v, 0) + L0``; the target is ``lookahead_point(path, rear, l_d)``;
    ``alpha = atan2(target - rear) - heading`` (wrapped) and
    ``delta = atan(2 L sin(alpha) / |target - rear|)``, clipped to +-``max_steering_rad``.
    As in the classic law, a target behind the rear axle (``|alpha| > pi/2``) gets less
    than full lock, and none at all dead behind.

    Parameters
    ----------
    center : ``(x, y)`` of the vehicle's box centre, world frame, metres.
    heading_rad : heading, radians counter-clockwise from the world x axis.
    speed_mps : speed, m/s (negative speeds use the minimum look-ahead).
    path : ``(K, 2)`` polyline from start to goal, world frame, K >= 1.
    params : controller settings.

    Examples
    --------
    >>> command = pure_pursuit((0.0, 0.0), 0.0, 20.0, [[0, 0], [100, 0]])
    >>> command.steering_rad, command.lookahead_point.tolist(), command.lookahead_m
    (0.0, [15.5, 0.0], 18.0)
    """
    polyline = _as_path(path)
    psi = _number(heading_rad, "heading_rad")
    speed = _number(speed_mps, "speed_mps")
    # rear_axle(center, psi, params.wheelbase_m) in plain floats (the same operations).
    cx, cy = _as_point(center, "center").tolist()
    half = 0.5 * float(params.wheelbase_m)  # a finite number: checked by the params
    rear_x, rear_y = cx - half * math.cos(psi), cy - half * math.sin(psi)
    lookahead = params.lookahead_gain_s * max(speed, 0.0) + params.lookahead_min_m
    points = polyline.tolist()
    target_x, target_y, projection = _lookahead(points, rear_x, rear_y, lookahead)
    chord_x, chord_y = target_x - rear_x, target_y - rear_y
    chord_m = float(np.hypot(chord_x, chord_y))  # numpy's hypot, as before: not math.hypot
    if chord_m > 0:
        alpha = wrap_angle(math.atan2(chord_y, chord_x) - psi)
        steering = math.atan(2.0 * params.wheelbase_m * math.sin(alpha) / chord_m)
    else:
        alpha = steering = 0.0
    limit = params.max_steering_rad
    steering = min(max(steering, -limit), limit)
    segment, _, foot_x, foot_y, cross_track = projection
    if len(points) > 1:
        (ax, ay), (bx, by) = points[segment], points[segment + 1]
        if (bx - ax) * (rear_y - foot_y) - (by - ay) * (rear_x - foot_x) < 0:
            cross_track = -cross_track
    return SteeringCommand(
        steering_rad=float(steering),
        lookahead_point=_readonly(np.array([target_x, target_y])),
        lookahead_m=float(lookahead),
        alpha_rad=float(alpha),
        cross_track_m=float(cross_track),
    )


# --- speed ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class SpeedParams:
    """Intelligent Driver Model settings and the command's limits."""

    target_speed_mps: float = 25.0
    """Desired free-road speed ``v0``, m/s."""
    max_accel_mps2: float = 3.0
    """IDM maximum acceleration ``a_max`` and the command's upper limit, m/s^2."""
    comfortable_decel_mps2: float = 5.0
    """IDM comfortable deceleration ``b``, m/s^2 (positive)."""
    max_decel_mps2: float = 5.0
    """Hard braking limit of the command, m/s^2 (positive); highway-env allows 5."""
    time_headway_s: float = 1.5
    """Desired time gap ``T``, seconds."""
    min_gap_m: float = 5.0
    """Jam distance ``s0``, metres: the bumper-to-bumper gap kept at standstill."""

    def __post_init__(self) -> None:
        inf = math.inf
        positive = (0.0, True, inf, True)
        _check_fields(
            self,
            {
                "target_speed_mps": positive,
                "max_accel_mps2": positive,
                "comfortable_decel_mps2": positive,
                "max_decel_mps2": positive,
                "time_headway_s": (0.0, False, inf, True),
                "min_gap_m": (0.0, False, inf, True),
            },
        )


def idm_acceleration(
    speed_mps: float,
    gap_m: float,
    closing_speed_mps: float,
    params: SpeedParams = SpeedParams(),
) -> float:
    """Intelligent Driver Model acceleration, clipped to ``[-max_decel, max_accel]``.

    ``a = a_max [1 - (v / v0)^4 - (s* / s)^2]`` with
    ``s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b)))``.

    Parameters
    ----------
    speed_mps : ego speed ``v``, m/s; negative speeds count as standing still.
    gap_m : bumper-to-bumper gap ``s`` to the leader, metres; ``math.inf`` for a free road
        (no interaction term); ``<= 0`` (overlap) commands maximum braking.
    closing_speed_mps : ``dv``, ego speed minus leader speed, m/s; positive when approaching.
    params : model settings.

    Returns
    -------
    float
        Acceleration in m/s^2; never NaN for finite inputs (overflow saturates).

    Examples
    --------
    >>> idm_acceleration(0.0, math.inf, 0.0)
    3.0
    >>> idm_acceleration(25.0, math.inf, 0.0)
    0.0
    """
    speed = _number(speed_mps, "speed_mps")
    gap = _number(gap_m, "gap_m", allow_inf=True)
    closing = _number(closing_speed_mps, "closing_speed_mps")
    a_max, brake = params.max_accel_mps2, params.max_decel_mps2
    if gap <= 0:
        return -brake
    v = max(speed, 0.0)
    ratio = v / params.target_speed_mps
    ratio_sq = ratio * ratio
    free = ratio_sq * ratio_sq  # (v / v0)^4; products overflow to inf, ** would raise
    interaction = 0.0
    if not math.isinf(gap):
        # Each product and quotient below is NaN-free: 0 * inf and inf - inf are avoided.
        dynamic = 0.0
        if v > 0:
            denom = 2.0 * math.sqrt(a_max) * math.sqrt(params.comfortable_decel_mps2)
            if closing == 0:
                brake_term = 0.0
            elif denom > 0:
                brake_term = closing / denom
            else:
                brake_term = math.copysign(math.inf, closing)
            dynamic = v * (params.time_headway_s + brake_term)
        desired = params.min_gap_m + max(0.0, dynamic)
        ratio = desired / gap
        interaction = ratio * ratio
    accel = a_max * (1.0 - free - interaction)
    return float(min(max(accel, -brake), a_max))


def no_reverse(accel_mps2: float, speed_mps: float, dt_s: float) -> float:
    """``accel_mps2`` raised just enough that ``speed + accel * dt >= 0``.

    highway-env's speed limit is soft (its vehicles may roll backwards down to -40 m/s),
    so a braking command is clamped to stop the vehicle exactly instead. The result is not
    clipped to the action range: a vehicle already rolling backwards gets what it needs.

    Examples
    --------
    >>> no_reverse(-5.0, 0.2, 0.1), no_reverse(-5.0, 10.0, 0.1)
    (-2.0, -5.0)
    """
    accel = _number(accel_mps2, "accel_mps2")
    speed = _number(speed_mps, "speed_mps")
    dt = _number(dt_s, "dt_s")
    if dt <= 0:
        raise ValueError(f"dt_s: must be > 0, got {dt}")
    if speed + accel * dt >= 0:
        return accel
    accel = -speed / dt
    while math.isfinite(accel) and speed + accel * dt < 0:  # rounding: at most a few ulps
        accel = math.nextafter(accel, math.inf)
    return accel


def curve_speed_limit(points: Any, max_lateral_accel_mps2: float, decel_mps2: float) -> float:
    """Highest speed now from which every curve of ``points`` ahead is taken in time.

    ``points`` is a ``(K, 2)`` polyline starting at the vehicle (world frame, metres),
    such as a lane's centre line sampled every few metres. Each interior vertex ``b``
    gets the Menger curvature ``k = 2 |(b - a) x (c - b)| / (|b - a| |c - b| |c - a|)`` of
    it and its neighbours, allowing ``sqrt(a_lat / k)`` on the arc ``a b c``; braking at
    ``decel_mps2`` over the arc length ``s`` to where that arc begins (``a``) raises that
    to ``sqrt(a_lat / k + 2 decel s)`` now. A vehicle already on a curve (the first vertex
    is where it is) is held to the curve's own limit. Returns ``inf`` for a straight (or
    too short) polyline.

    Examples
    --------
    >>> import numpy as np
    >>> arc = [[20 * np.sin(t), 20 - 20 * np.cos(t)] for t in np.linspace(0, 1, 5)]
    >>> round(curve_speed_limit(arc, 5.0, 0.0), 3)  # radius 20 m, no braking room: sqrt(5 * 20)
    10.0
    """
    path = _as_path(points)
    a_lat = _number(max_lateral_accel_mps2, "max_lateral_accel_mps2")
    decel = _number(decel_mps2, "decel_mps2")
    if a_lat <= 0:
        raise ValueError(f"max_lateral_accel_mps2: must be > 0, got {a_lat}")
    if decel < 0:
        raise ValueError(f"decel_mps2: must be >= 0, got {decel}")
    if len(path) < 3:
        return math.inf
    step = np.diff(path, axis=0)
    length = np.hypot(step[:, 0], step[:, 1])
    chord = np.hypot(*(path[2:] - path[:-2]).T)
    cross = np.abs(step[:-1, 0] * step[1:, 1] - step[:-1, 1] * step[1:, 0])
    denominator = length[:-1] * length[1:] * chord
    ok = denominator > 0
    curvature = np.zeros(len(cross))
    curvature[ok] = 2.0 * cross[ok] / denominator[ok]
    arc = np.concatenate([[0.0], np.cumsum(length)[:-2]])  # to each vertex's arc start
    bent = curvature > 0
    if not bent.any():
        return math.inf
    return float(np.sqrt(a_lat / curvature[bent] + 2.0 * decel * arc[bent]).min())


# --- vehicle model --------------------------------------------------------------------------


@dataclass(frozen=True)
class VehicleState:
    """Kinematic state of a highway-env vehicle, world frame."""

    x_m: float
    """Box centre x, metres."""
    y_m: float
    """Box centre y, metres."""
    heading_rad: float
    """Heading, radians counter-clockwise from the x axis (not wrapped)."""
    speed_mps: float
    """Speed along the heading-plus-slip direction, m/s."""

    @property
    def center(self) -> FloatArray:
        """``(2,)`` box centre, world frame."""
        return np.array([self.x_m, self.y_m])


def kinematic_step(
    state: VehicleState,
    accel_mps2: float,
    steering_rad: float,
    dt_s: float,
    length_m: float = 5.0,
) -> VehicleState:
    """One explicit-Euler step of highway-env's kinematic bicycle (``Vehicle.step``).

    Position and heading use the speed at the start of the step; no input is clipped.

    Parameters
    ----------
    state : current state.
    accel_mps2 : longitudinal acceleration, m/s^2.
    steering_rad : front-wheel angle ``delta``, radians, positive turns left.
    dt_s : step in seconds (highway-env: 1 / simulation_frequency = 1/15).
    length_m : vehicle length; ``l_r = l_f = length_m / 2``.

    Examples
    --------
    >>> kinematic_step(VehicleState(0.0, 0.0, 0.0, 15.0), 1.5, 0.0, 0.1)
    VehicleState(x_m=1.5, y_m=0.0, heading_rad=0.0, speed_mps=15.15)
    """
    beta = math.atan(0.5 * math.tan(steering_rad))
    v = state.speed_mps
    direction = state.heading_rad + beta
    return VehicleState(
        x_m=state.x_m + v * math.cos(direction) * dt_s,
        y_m=state.y_m + v * math.sin(direction) * dt_s,
        heading_rad=state.heading_rad + v * math.sin(beta) / (length_m / 2) * dt_s,
        speed_mps=v + accel_mps2 * dt_s,
    )
