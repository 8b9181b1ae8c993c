"""The junction's stop line: where the ego gives way to crossing traffic.

The speed stage (fake world, no highway-env) and the map's junction surface on every
highway-env road (the lanes crossing or joining the route).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import shapely
import shapely.affinity
from hypothesis import example, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box
from test_driving import (
    CAR,
    CROSSING,
    STRAIGHT,
    FakeWorld,
    Way,
    _expected_zone_start,
    _yield,
    percept_of,
)

import esovg_drive  # noqa: F401  (registers the envs)
from esovg_drive.driving.settings import PredictionSettings, SpeedSettings
from esovg_drive.driving.speed import (
    Blocking,
    JunctionSpan,
    _near_junction,
    _until,
    box_clear,
    junction_span,
    yield_point,
)
from esovg_drive.sim.junctions import junction_area, lanes_crossing_route
from esovg_drive.sim.keep_out import lanes_against_route, route_lanes

HALF_LENGTH_M, HALF_WIDTH_M = 2.5, 1.0  # the fake world's ego
#: The crossing way's surface (4 m wide about x = 15): the junction of the fake road.
JUNCTION = box(13.0, -60.0, 17.0, 60.0)
CAR_SOUTH = (15.0, -22.0, math.pi / 2, *CAR, 8.0)  # meets the standing ego on the crossing


def _car_at(t: float) -> tuple[float, float, float]:
    return (15.0, -22.0 + 8.0 * t, math.pi / 2)


def _expected_line(path: np.ndarray, clearance_m: float, step_m: float = 0.001) -> float:
    """Half a length before the first arc (to ``step_m``) at which the centre on ``path``
    comes within half the width plus ``clearance_m`` of :data:`JUNCTION` (shapely's
    distance), at least 0."""
    line = LineString(path)
    for arc in np.arange(0.0, line.length, step_m):
        if line.interpolate(arc).distance(JUNCTION) <= HALF_WIDTH_M + clearance_m:
            return max(float(arc) - step_m - HALF_LENGTH_M, 0.0)
    return math.inf


def test_a_standing_ego_gives_way_at_the_stop_line_not_at_the_zone() -> None:
    world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), others=[CAR_SOUTH], ways=(CROSSING,))
    zone = _expected_zone_start(STRAIGHT, _car_at, CAR, 0.6)
    assert zone - 0.1 <= _yield(world, STRAIGHT).gap_m <= zone  # no junction: the zone
    world.junction = JUNCTION
    blocking = _yield(world, STRAIGHT)
    settings = SpeedSettings()
    expected = _expected_line(STRAIGHT, settings.junction_clearance_m)
    assert expected < zone - 1.0  # the line comes well before the others' way
    # A standing obstacle IDM's standstill gap past the line: the ego stops at the line.
    gap = blocking.gap_m - settings.min_gap_m
    assert expected - settings.zone_step_m - 1e-9 <= gap <= expected + 1e-3
    assert blocking.closing_mps == 0.0
    # The line moves with the clearance.
    wider = _yield(world, STRAIGHT, SpeedSettings(junction_clearance_m=2.0))
    assert wider.gap_m == pytest.approx(blocking.gap_m - 1.5, abs=0.11)


def test_the_line_alone_stops_nobody() -> None:
    # With no traffic to give way to, the junction is driven through.
    world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), junction=JUNCTION)
    assert _yield(world, STRAIGHT) == Blocking()
    # A car that has passed is not given way to either.
    passed = (15.0, 8.0, math.pi / 2, *CAR, 8.0)
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[passed], ways=(CROSSING,), junction=JUNCTION
    )
    assert _yield(world, STRAIGHT) == Blocking()


def test_inside_the_junction_the_stop_is_the_zone_again() -> None:
    # The ego's centre already within half its width plus the clearance of the junction:
    # no line is left, it stops before the others' way as without one.
    x0 = 11.8
    path = np.array([[x0, 0.0], [x0 + 60.0, 0.0]])
    y0 = -22.0 + 8.0 * (x0 / 5.0)  # the same meeting, the ego x0 further on
    car = (15.0, y0, math.pi / 2, *CAR, 8.0)
    plain = FakeWorld(ego=(x0, 0.0, 0.0, 0.0), others=[car], ways=(CROSSING,))
    with_line = FakeWorld(
        ego=(x0, 0.0, 0.0, 0.0), others=[car], ways=(CROSSING,), junction=JUNCTION
    )
    assert math.isfinite(_yield(plain, path).gap_m)
    assert _yield(with_line, path) == _yield(plain, path)


def test_a_moving_ego_that_cannot_stop_at_the_line_stops_at_the_zone() -> None:
    # At 8 m/s the ego needs 6.4 m to stop at 5 m/s^2: more than the line's 9 m less the
    # 3.5 m it is placed on, but less than the zone's distance.
    x0 = 3.5
    path = np.array([[x0, 0.0], [x0 + 60.0, 0.0]])
    y0 = -8.0 * (15.0 - x0) / 8.0  # on the crossing when the ego (at 8 m/s) is
    car = (15.0, y0, math.pi / 2, *CAR, 8.0)
    world = FakeWorld(ego=(x0, 0.0, 0.0, 8.0), others=[car], ways=(CROSSING,), junction=JUNCTION)
    line = _expected_line(path, SpeedSettings().junction_clearance_m)
    blocking = _yield(world, path)
    assert line + 0.3 < 8.0**2 / (2 * SpeedSettings().max_decel_mps2)  # too late for the line
    assert math.isfinite(blocking.gap_m)
    assert blocking.gap_m > line + 0.5
    plain = FakeWorld(ego=(x0, 0.0, 0.0, 8.0), others=[car], ways=(CROSSING,))
    assert _yield(world, path) == _yield(plain, path)


_percept = percept_of


@pytest.mark.parametrize("clearance", [0.0, 0.5, 3.0])
@pytest.mark.parametrize("bend", [0.0, 2.0, -3.0])
def test_the_line_is_half_a_length_before_the_first_near_point(clearance, bend) -> None:
    path = np.array([[0.0, 0.0], [6.0, bend], [40.0, bend]])
    world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), junction=JUNCTION)
    settings = SpeedSettings(junction_clearance_m=clearance, zone_step_m=0.01)
    span = junction_span(path, _percept(world), settings)
    expected = _expected_line(path, clearance)
    assert span is not None
    assert expected - 0.01 - 1e-9 <= span.line_m <= expected + 1e-3
    # Through the 4 m wide junction the centre is near from 11.5 - c to 18.5 + c (less
    # where the path runs slanted, more than the bend's few cm at most); the rear leaves
    # half a length later.
    beyond = 2 * (HALF_WIDTH_M + clearance) + 4.0
    assert span.exit_m - span.line_m == pytest.approx(beyond + 2 * HALF_LENGTH_M, abs=0.05)
    if bend == 0.0:  # straight through: both ends to the 0.01 m step
        exit_expected = 17.0 + HALF_WIDTH_M + clearance + HALF_LENGTH_M
        assert exit_expected <= span.exit_m <= exit_expected + 0.01 + 1e-9


def test_a_path_ending_in_the_junction_exits_at_its_end() -> None:
    world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), junction=JUNCTION)
    span = junction_span(np.array([[0.0, 0.0], [15.0, 0.0]]), _percept(world), SpeedSettings())
    assert span is not None
    assert span.exit_m == 15.0 + HALF_LENGTH_M


def test_no_span_without_a_junction_near_the_path_or_when_in_it() -> None:
    settings = SpeedSettings()
    assert junction_span(STRAIGHT, _percept(FakeWorld(ego=(0.0, 0.0, 0.0, 0.0))), settings) is None
    world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), junction=JUNCTION)
    away = np.array([[0.0, 0.0], [0.0, 40.0]])  # along x = 0, 11.5 m short of its reach
    assert junction_span(away, _percept(world), settings) is None
    inside = FakeWorld(ego=(12.0, 0.0, 0.0, 0.0), junction=JUNCTION)
    assert junction_span(np.array([[12.0, 0.0], [60.0, 0.0]]), _percept(inside), settings) is None
    assert junction_span(np.array([[0.0, 0.0], [0.0, 0.0]]), _percept(world), settings) is None


def test_ahead_of_a_junction_traffic_is_forecast_until_the_ego_is_through() -> None:
    # The standing ego 10 m further back: at 5 m/s its box is on the crossing from about
    # 4.2 to 5.8 s, beyond the lane forecasts' 3 s. A car that reaches the crossing at
    # 4.6 s is not seen to meet it without the junction, but is with it: the ego waits at
    # the line for it.
    path = np.array([[-10.0, 0.0], [60.0, 0.0]])
    car = (15.0, -8.0 * 4.6, math.pi / 2, *CAR, 8.0)
    plain = FakeWorld(ego=(-10.0, 0.0, 0.0, 0.0), others=[car], ways=(CROSSING,))
    assert _yield(plain, path) == Blocking()
    world = FakeWorld(ego=(-10.0, 0.0, 0.0, 0.0), others=[car], ways=(CROSSING,), junction=JUNCTION)
    blocking = _yield(world, path)
    line = _expected_line(path, SpeedSettings().junction_clearance_m)
    gap = blocking.gap_m - SpeedSettings().min_gap_m
    assert line - 0.1 - 1e-9 <= gap <= line + 1e-3
    # Forecasts held to the lane forecasts' own 3 s see nothing either.
    short = SpeedSettings(junction_horizon_s=3.0)
    assert _yield(world, path, short) == Blocking()


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(-10.0, 40.0),
    y=st.floats(-80.0, 80.0),
    clearance=st.floats(0.0, 3.0),
    turn=st.floats(0.0, math.pi),
)
@example(x=13.0, y=0.0, clearance=7.7e-222, turn=0.0)  # GEOS's buffer by that is empty
@example(x=13.0 - 1e-9, y=0.0, clearance=2e-9, turn=0.0)
def test_near_is_within_the_clearance_to_its_round_corners(x, y, clearance, turn) -> None:
    # The grown surface holds what lies within the clearance (to 0.2 % of it at corners),
    # down to clearances GEOS's buffer cannot grow by (then distances are measured).
    area = shapely.affinity.rotate(JUNCTION, turn, origin=(15.0, 0.0), use_radians=True)
    point = Point(x, y)
    near = bool(_near_junction(area, np.array([[x, y]]), clearance)[0])
    distance = area.distance(point)
    if distance <= clearance * (1 - 0.002):
        assert near
    if distance > clearance:
        assert not near


def test_the_line_beyond_the_zone_is_no_stop() -> None:
    # A car whose way begins before the junction does: the stop is before its way, with
    # no standstill gap added (that is for the line only).
    early = box(30.0, -60.0, 34.0, 60.0)  # the junction lies past the crossing at x = 15
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[CAR_SOUTH], ways=(CROSSING,), junction=early
    )
    plain = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), others=[CAR_SOUTH], ways=(CROSSING,))
    assert math.isfinite(_yield(plain, STRAIGHT).gap_m)
    assert _yield(world, STRAIGHT) == _yield(plain, STRAIGHT)


def test_a_car_beside_is_looked_at_over_the_lane_forecasts_only() -> None:
    # A car 14 m behind in the next lane, at 7 m/s, that the ego cutting into that lane
    # (at 5 m/s) would meet only after the lane forecasts' 3 s: not yielded to, with or
    # without a junction ahead (whose crossing traffic is forecast for longer).
    path = np.array([[0.0, 0.0], [20.0, 4.0], [80.0, 4.0]])
    car = (-14.0, 4.0, 0.0, *CAR, 7.0)
    junction = box(40.0, -60.0, 44.0, 60.0)
    plain = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), others=[car])
    with_junction = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), others=[car], junction=junction)
    assert _yield(plain, path) == Blocking()
    assert _yield(with_junction, path) == Blocking()
    # Forecast that long, it would be met (the case this test is about).
    percept = percept_of(with_junction)
    longer = PredictionSettings(lane_horizon_s=8.0, lane_steps=32)
    met = yield_point(with_junction, percept, path, 0.6, SpeedSettings(), longer, None)
    assert math.isfinite(met.gap_m)


def test_a_zero_least_speed_forecasts_to_the_cap_without_dividing_by_it() -> None:
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[CAR_SOUTH], ways=(CROSSING,), junction=JUNCTION
    )
    settings = SpeedSettings(yield_min_speed_mps=0.0)
    # A standing ego assumed to stay: only a car coming at it is met; this one is not.
    assert _yield(world, STRAIGHT, settings) == Blocking()
    toward = (2.0, -30.0, math.pi / 2, *CAR, 8.0)  # drives into the standing ego
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0),
        others=[toward],
        ways=(Way(((2.0, -60.0), (2.0, 60.0))),),
        junction=JUNCTION,
    )
    # Its way covers the ego where it stands, before the line: the stop is right here.
    assert _yield(world, STRAIGHT, settings) == Blocking(0.0, 0.0)


def test_the_forecasts_run_on_to_the_exit_at_most_to_the_cap() -> None:
    times = np.arange(1, 13) * 0.25
    assert np.array_equal(_until(times, 2.0, 8.0), times)  # within their own reach
    assert np.array_equal(_until(times, 5.1, 8.0), np.arange(1, 22) * 0.25)
    assert np.array_equal(_until(times, 20.0, 4.0), np.arange(1, 17) * 0.25)
    assert np.array_equal(_until(times, math.inf, 2.0), times)  # a cap below their reach


SPAN = JunctionSpan(line_m=9.0, exit_m=21.0)


def test_a_slow_leader_in_the_junction_holds_the_ego_at_the_line() -> None:
    settings = SpeedSettings()
    line = Blocking(9.0 + settings.min_gap_m, 0.0)
    standing = Blocking(gap_m=15.0, closing_mps=0.0)  # a standing ego, a standing leader
    assert box_clear(SPAN, standing, 0.0, settings) == line
    # Room for the ego past the exit with IDM's standstill gap: it may follow.
    room = 21.0 + settings.min_gap_m
    assert box_clear(SPAN, Blocking(room, 0.0), 0.0, settings) == Blocking()
    assert box_clear(SPAN, Blocking(room - 0.01, 0.0), 0.0, settings) == line
    # A leader going on at least as fast as a waiting ego is assumed to: followed.
    fast = settings.yield_min_speed_mps
    assert box_clear(SPAN, Blocking(15.0, 3.0 - fast), 3.0, settings) == Blocking()
    held = box_clear(SPAN, Blocking(15.0, 3.1 - fast), 3.0, settings)
    assert held == Blocking(9.0 + settings.min_gap_m, 3.0)
    # In the junction already, or too fast to stop at the line: no line.
    assert box_clear(None, standing, 0.0, settings) == Blocking()
    stopping = math.sqrt(2 * settings.max_decel_mps2 * 9.0)  # stops in exactly 9 m
    assert box_clear(SPAN, Blocking(15.0, stopping), stopping, settings).gap_m == line.gap_m
    assert box_clear(SPAN, Blocking(15.0, 10.0), stopping + 0.1, settings) == Blocking()


# --- the map ----------------------------------------------------------------------------------

ROADS = ("Intersection", "Roundabout", "Merge", "Exit", "Racetrack", "TwoWay", "UTurn")


def _env(name: str, **config):
    env = gym.make(f"esovg_drive/{name}-v0", config=config)
    env.reset(seed=0)
    return env.unwrapped


@pytest.mark.parametrize("name", ROADS)
def test_the_crossing_lanes_are_off_the_route_and_do_not_fork_from_it(name: str) -> None:
    u = _env(name)
    network, route = u.road.network, tuple(u.config["route"])
    crossing = set(lanes_crossing_route(network, route))
    on_route = set(route_lanes(network, route))
    assert not crossing & on_route
    assert not crossing & set(lanes_against_route(network, route))
    assert not {a for a, _, _ in crossing} & {a for a, _, _ in on_route}
    area = junction_area(network, route)
    assert (area is None) == (not crossing)


@pytest.mark.parametrize("name", ("Exit", "Racetrack", "TwoWay", "UTurn"))
def test_roads_without_a_junction_have_none(name: str) -> None:
    u = _env(name)
    assert junction_area(u.road.network, u.config["route"]) is None


def test_no_route_no_junction() -> None:
    u = _env("Highway")
    assert junction_area(u.road.network, ()) is None


def _clear(area, lane, s: float) -> float:
    """The distance from the point ``s`` along ``lane``'s centre to ``area``."""
    return float(Point(lane.position(s, 0.0)).distance(area))


@pytest.mark.parametrize(
    "route",
    [["o0", "ir0", "il1", "o1"], ["o0", "ir0", "il2", "o2"], ["o0", "ir0", "il3", "o3"]],
)
def test_the_intersection_approach_is_clear_and_the_turn_crosses(route: list[str]) -> None:
    # The approach lane can be waited on up to a few metres before its end; inside the
    # junction every turn comes onto lanes of others (the left and straight turns cross
    # them, the right turn joins the crossing road's straight lane).
    u = _env("Intersection", route=route)
    network = u.road.network
    area = junction_area(network, route)
    assert area is not None
    approach = network.get_lane(("o0", "ir0", 0))
    clearance = HALF_WIDTH_M + SpeedSettings().junction_clearance_m
    for s in np.arange(0.0, float(approach.length) - 6.0, 2.0):
        assert _clear(area, approach, float(s)) > clearance, s
    turn = network.get_lane(("ir0", route[2], 0))
    assert min(_clear(area, turn, float(s)) for s in np.linspace(0, turn.length, 20)) == 0.0


def test_the_straight_route_crosses_the_lanes_that_cross_its_centre_line() -> None:
    # Going straight over, the other side's left turn and the east road's left turn cross
    # the ego's lane in the middle of the junction: a quarter point of theirs lies on it.
    u = _env("Intersection", route=["o0", "ir0", "il2", "o2"])
    crossing = lanes_crossing_route(u.road.network, u.config["route"])
    assert {("ir2", "il3", 0), ("ir3", "il0", 0), ("ir1", "il2", 0)} <= set(crossing)


def test_the_roundabout_entry_is_clear_until_the_ring() -> None:
    u = _env("Roundabout")
    network, route = u.road.network, u.config["route"]
    area = junction_area(network, route)
    assert area is not None
    clearance = HALF_WIDTH_M + SpeedSettings().junction_clearance_m
    entry = network.get_lane((route[0], route[1], 0))  # the straight approach
    for s in np.arange(0.0, float(entry.length), 2.0):
        assert _clear(area, entry, float(s)) > clearance, s
    # Where the entry meets the ring, the ring lane coming round (not on the route) is
    # there (within a few cm: highway-env's roads do not meet exactly), so the stop line
    # lies on the entry.
    joining = network.get_lane((route[1], route[2], 0))
    assert _clear(area, joining, float(joining.length)) < 0.1 < clearance
    assert ("sx", "se", 0) in lanes_crossing_route(network, route)
