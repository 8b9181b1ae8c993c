"""The driving pipeline's stages (``esovg_drive.driving``) on a fake world, without highway-env.

:class:`FakeWorld` implements the :class:`~esovg_drive.driving.world.World` protocol for a
straight road along +x: lanes 4 m wide centred at y = 0, 4, 8, ... (lane index ``("a", "b",
k)``), other vehicles given as boxes, and extra one-way lanes (:class:`Way`) that may fork,
for the lane forecasts of traffic that crosses or joins the road. Expected values are worked
out by hand or with shapely, never by calling the code under test twice.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import pickle
import subprocess
import sys
from dataclasses import dataclass, fields
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import shapely
from conftest import boxes
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely import affinity, unary_union
from shapely.geometry import LineString, Point, Polygon, box

from esovg_drive.control import VehicleState, kinematic_step
from esovg_drive.convex import contains, first_contact, half_planes
from esovg_drive.cspace import Boxes, cspace_obstacles, cspace_polygons
from esovg_drive.driving import (
    AgentSettings,
    ControlLimits,
    PlanningAgent,
    PlanningScene,
    Target,
    World,
)
from esovg_drive.driving.perception import RoadWindow, heading_difference, perceive
from esovg_drive.driving.planning import (
    PlanChoice,
    Planner,
    Start,
    choose_path,
    start_point,
)
from esovg_drive.driving.prediction import (
    Obstacles,
    along_lanes,
    along_polyline,
    footprints,
    forecast_times,
)
from esovg_drive.driving.settings import (
    STAGES,
    PerceptionSettings,
    PlanningSettings,
    PredictionSettings,
    SettingError,
    SpeedSettings,
    TargetSettings,
    TrackingSettings,
)
from esovg_drive.driving.speed import (
    Blocking,
    acceleration,
    desired_speed,
    entered,
    junction_span,
    leader,
    yield_point,
)
from esovg_drive.driving.targets import candidates, cost, pull_back
from esovg_drive.driving.tracking import steer
from esovg_drive.planner import PreparedObstacles, prepare

LANE_WIDTH_M = 4.0
EGO_LENGTH_M, EGO_WIDTH_M = 5.0, 2.0
CAR = (5.0, 2.0)  # length, width of every other car, m
# The default aligned C-space half sizes of a 5 x 2 m car for a 5 x 2 m ego at the same
# heading, grown by the 0.3 m safety margin: (5 + 5.6) / 2 along, (2 + 2.6) / 2 across.
HALF_ALONG_M, HALF_ACROSS_M = 5.3, 2.3


# --- the fake world --------------------------------------------------------------------------


@dataclass(frozen=True)
class Way:
    """A one-way lane off the main road: its centre line and the ways it forks into at its
    end (each starting where it ends)."""

    points: tuple[tuple[float, float], ...]
    branches: tuple[Way, ...] = ()


def _arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])


def _cut(points: np.ndarray, s0: float, s1: float) -> list[np.ndarray]:
    """The points of a polyline from arc ``s0`` to ``s1`` (clamped to its length)."""
    arc = _arc(points)
    s1 = min(s1, float(arc[-1]))

    def at(s: float) -> np.ndarray:
        k = min(int(np.searchsorted(arc, s, side="right")) - 1, len(points) - 2)
        t = (s - arc[k]) / (arc[k + 1] - arc[k])
        return points[k] + t * (points[k + 1] - points[k])

    inner = [points[k] for k in range(len(points)) if s0 < arc[k] < s1]
    return [at(s0), *inner, at(s1)]


def _project(points: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """Distance of ``p`` to a polyline, the arc of its foot and the heading there."""
    best = (math.inf, 0.0, 0.0)
    arc = _arc(points)
    for k in range(len(points) - 1):
        a, d = points[k], points[k + 1] - points[k]
        t = float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0))
        gap = float(np.hypot(*(a + t * d - p)))
        if gap < best[0]:
            best = (gap, float(arc[k] + t * (arc[k + 1] - arc[k])), math.atan2(d[1], d[0]))
    return best


class FakeWorld:
    """A straight road of ``n_lanes`` along +x from ``x_range[0]`` to ``x_range[1]``, the ego
    on it (a 5 x 2 m box) and ``others`` (rows ``x, y, heading, length, width, speed``).

    ``ways`` are extra one-way lanes for :meth:`lane_branches` only (traffic crossing or
    joining the road); a main lane never forks. The lanes of ``shared`` are shared with
    oncoming traffic (the map's word; traffic on them is the test's); ``exit_lane = (k, x)``:
    the route leaves the road by lane ``k`` at ``x``. The map holds a pose
    when its centre lies within a lane width of a lane's centre line, heading within 90
    degrees of it; the nearest such lane is the pose's.
    """

    def __init__(
        self,
        ego: tuple[float, float, float, float] = (0.0, 4.0, 0.0, 0.0),
        others: list[tuple[float, ...]] | Boxes = (),  # type: ignore[assignment]
        n_lanes: int = 3,
        x_range: tuple[float, float] = (-200.0, 800.0),
        ways: tuple[Way, ...] = (),
        drivable: Polygon | None = None,
        shared: frozenset[int] = frozenset(),
        exit_lane: tuple[int, float] | None = None,
        keep_out: Polygon | None = None,
        junction: Polygon | None = None,
    ) -> None:
        self.state = VehicleState(*ego)
        self.keep_out = keep_out  # the map's lanes to keep off
        self.junction = junction  # the map's lanes crossing or joining the route
        self.shared = shared  # lanes shared with oncoming traffic
        self.exit_lane = exit_lane  # the route leaves by this lane at this x
        self.others = others if isinstance(others, Boxes) else boxes(list(others))
        self.n_lanes = n_lanes
        self.x_range = x_range
        self.ways = ways
        top = LANE_WIDTH_M * n_lanes - 0.5 * LANE_WIDTH_M
        self.drivable = drivable or box(x_range[0], -0.5 * LANE_WIDTH_M, x_range[1], top)
        self.time_s = 0.0
        self.calls: dict[str, int] = {"targets": 0, "lane_path": 0, "lane_branches": 0}

    # the state, for the tests
    def lane(self) -> int:
        return int(np.clip(round(self.state.y_m / LANE_WIDTH_M), 0, self.n_lanes - 1))

    def ego_box(self) -> Boxes:
        s = self.state
        return boxes([(s.x_m, s.y_m, s.heading_rad, EGO_LENGTH_M, EGO_WIDTH_M, s.speed_mps)])

    def _abreast(self, position: np.ndarray | None) -> float:
        x = self.state.x_m if position is None else float(position[0])
        return float(np.clip(x, *self.x_range))

    # the World protocol
    def planning_scene(self) -> PlanningScene:
        return PlanningScene(
            ego=self.ego_box(),
            others=self.others,
            drivable=self.drivable,
            ego_lane=("a", "b", self.lane()),
            route=("a", "b"),
            time_s=self.time_s,
            keep_out=self.keep_out,
            junction=self.junction,
        )

    def targets(self, distance_m: float, lane_offsets: tuple[int, ...]) -> list[Target]:
        self.calls["targets"] += 1
        start = self._abreast(None)
        x = min(start + distance_m, self.x_range[1])
        out = []
        for offset in lane_offsets:
            k = self.lane() + offset
            if 0 <= k < self.n_lanes:
                point = np.array([x, LANE_WIDTH_M * k])
                to_go, room = 0, math.inf
                if self.exit_lane is not None and k != self.exit_lane[0]:
                    to_go, room = abs(k - self.exit_lane[0]), self.exit_lane[1] - x
                target = Target(point, ("a", "b", k), offset, x - start, k in self.shared)
                out.append(dataclasses.replace(target, lanes_to_route=to_go, route_room_m=room))
        return out

    def lane_path(
        self,
        distance_m: float,
        lane_index: tuple[str, str, int] | None = None,
        position: np.ndarray | None = None,
        keep_lane: bool = False,
    ) -> np.ndarray:
        self.calls["lane_path"] += 1
        k = self.lane() if lane_index is None else lane_index[2]
        x = self._abreast(position)
        y = LANE_WIDTH_M * k
        return np.array([[x, y], [min(x + distance_m, self.x_range[1]), y]])

    def lane_branches(
        self, position: np.ndarray, heading_rad: float, distance_m: float
    ) -> list[np.ndarray]:
        self.calls["lane_branches"] += 1
        x0, x1 = self.x_range
        lanes = [Way(((x0, LANE_WIDTH_M * k), (x1, LANE_WIDTH_M * k))) for k in range(self.n_lanes)]
        stack, every = [*lanes, *self.ways], []
        while stack:
            way = stack.pop()
            every.append(way)
            stack.extend(way.branches)
        best: tuple[float, Way, float] | None = None
        p = np.asarray(position, dtype=float)
        for way in every:
            gap, s, direction = _project(np.array(way.points), p)
            aligned = math.cos(heading_rad - direction) > 0
            if aligned and gap <= LANE_WIDTH_M and (best is None or gap < best[0]):
                best = (gap, way, s)
        if best is None:
            return []
        _, way, s = best
        return [np.array(b) for b in self._walk(way, s, distance_m, [])]

    def _walk(self, way: Way, s: float, left: float, prefix: list) -> list[list]:
        points = np.array(way.points)
        length = float(_arc(points)[-1])
        piece = _cut(points, s, s + left)
        if prefix and np.array_equal(prefix[-1], piece[0]):
            piece = piece[1:]
        line = prefix + piece
        left -= min(length, s + left) - s
        if left <= 0 or not way.branches:
            return [line]
        return [b for branch in way.branches for b in self._walk(branch, 0.0, left, line)]

    def control_limits(self) -> ControlLimits:
        return ControlLimits(1.0 / 15.0, (-5.0, 5.0), (-math.pi / 4, math.pi / 4))

    # a closed loop
    def step(self, action: np.ndarray) -> None:
        """Apply a normalised action to the ego (highway-env's kinematic bicycle); the
        others go on at constant velocity."""
        limits = self.control_limits()
        (a_lo, a_hi), (s_lo, s_hi) = limits.accel_range, limits.steering_range
        accel = a_lo + (float(action[0]) + 1.0) * 0.5 * (a_hi - a_lo)
        steering = s_lo + (float(action[1]) + 1.0) * 0.5 * (s_hi - s_lo)
        dt = limits.step_s
        self.state = kinematic_step(self.state, accel, steering, dt, EGO_LENGTH_M)
        o = self.others
        self.others = Boxes(o.center + o.velocity * dt, o.heading, o.length, o.width, o.speed)
        self.time_s += dt


def stalled(x: float, lane: int) -> tuple[float, ...]:
    """A standing car on a lane's centre."""
    return (x, LANE_WIDTH_M * lane, 0.0, *CAR, 0.0)


def percept_of(world: FakeWorld, horizon_m: float = 60.0, **perception):
    return perceive(
        world.planning_scene(),
        PerceptionSettings(**perception),
        horizon_m,
        RoadWindow(PerceptionSettings(**perception)),
    )


def obstacles_of(polygons: list[Polygon]) -> Obstacles:
    """Obstacles (present = swept) from convex shapely polygons."""
    rings = np.array([np.asarray(p.exterior.coords)[:-1] for p in polygons]).reshape(-1, 4, 2)
    planes = half_planes(rings)
    return Obstacles(list(polygons), planes, planes, rings)


def present_of(others: Boxes, ego: Boxes, margin: float, footprint: str) -> Obstacles:
    """The present C-space obstacles of ``others`` (no sweep)."""
    c = cspace_obstacles(others, ego, margin, 0.0, footprint)
    return Obstacles(list(shapely.polygons(c.present_rings)), c.present, c.present, c.present_rings)


def test_the_fake_world_is_a_world() -> None:
    world = FakeWorld(others=[stalled(30.0, 1)])
    assert isinstance(world, World)
    scene = world.planning_scene()
    assert scene.ego_lane == ("a", "b", 1)
    assert len(scene.others) == 1
    assert scene.drivable.bounds == (-200.0, -2.0, 800.0, 10.0)
    assert [t.lane_offset for t in world.targets(60.0, (0, -1, 1))] == [0, -1, 1]
    np.testing.assert_array_equal(world.lane_path(60.0), [[0.0, 4.0], [60.0, 4.0]])
    (branch,) = world.lane_branches(np.array([10.0, 8.5]), 0.1, 30.0)
    np.testing.assert_array_equal(branch, [[10.0, 8.0], [40.0, 8.0]])
    assert world.lane_branches(np.array([10.0, 30.0]), 0.0, 30.0) == []  # off the road
    assert world.lane_branches(np.array([10.0, 4.0]), math.pi, 30.0) == []  # wrong way


def test_the_fake_world_forks() -> None:
    # A way north along x = 15 from y = -40 to -10, where it forks: east, or on north.
    fork = Way(
        ((15.0, -40.0), (15.0, -10.0)),
        (
            Way(((15.0, -10.0), (60.0, -10.0))),
            Way(((15.0, -10.0), (15.0, 40.0))),
        ),
    )
    world = FakeWorld(ways=(fork,))
    east, north = world.lane_branches(np.array([15.5, -20.0]), math.pi / 2, 20.0)
    np.testing.assert_allclose(east, [[15.0, -20.0], [15.0, -10.0], [25.0, -10.0]])
    np.testing.assert_allclose(north, [[15.0, -20.0], [15.0, -10.0], [15.0, 0.0]])


# --- 1. settings -----------------------------------------------------------------------------


def _bounds(text: str) -> tuple[float, bool, float, bool]:
    lo, hi = text[1:-1].split(",")
    return float(lo), text[0] == "(", float(hi), text[-1] == ")"


def _outside(text: str, integer: bool) -> list[float]:
    """Values just outside an interval written ``"[lo, hi)"`` and the like."""
    lo, lo_open, hi, hi_open = _bounds(text)
    out: list[float] = []
    if math.isfinite(lo):
        if integer:
            out.append(int(lo) if lo_open else int(lo) - 1)
        else:
            out.append(lo if lo_open else math.nextafter(lo, -math.inf))
    if math.isfinite(hi):
        if integer:
            out.append(int(hi) if hi_open else int(hi) + 1)
        else:
            out.append(hi if hi_open else math.nextafter(hi, math.inf))
    return out


def _at_edge(text: str, integer: bool) -> list[float]:
    """Values on or just inside each finite end of the interval."""
    lo, lo_open, hi, hi_open = _bounds(text)
    out: list[float] = []
    if math.isfinite(lo):
        if integer:
            out.append(int(lo) + 1 if lo_open else int(lo))
        else:
            out.append(math.nextafter(lo, math.inf) if lo_open else lo)
    if math.isfinite(hi):
        if integer:
            out.append(int(hi) - 1 if hi_open else int(hi))
        else:
            out.append(math.nextafter(hi, -math.inf) if hi_open else hi)
    return out


NUMERIC = [
    (cls, item) for cls in STAGES.values() for item in fields(cls) if "bounds" in item.metadata
]
OUTSIDE = [
    pytest.param(cls, item.name, value, id=f"{cls.__name__}.{item.name}={value!r}")
    for cls, item in NUMERIC
    for value in [
        *_outside(item.metadata["bounds"], bool(item.metadata.get("integer"))),
        math.inf,
        -math.inf,
        math.nan,
    ]
]
AT_EDGE = [
    pytest.param(cls, item.name, value, id=f"{cls.__name__}.{item.name}={value!r}")
    for cls, item in NUMERIC
    for value in _at_edge(item.metadata["bounds"], bool(item.metadata.get("integer")))
]


def _consistent(cls: type, name: str, value: float) -> dict[str, float]:
    """Keyword arguments setting ``name`` to ``value`` and keeping the targets' order."""
    kwargs = {name: value}
    if cls is TargetSettings and name == "horizon_m":
        kwargs["min_horizon_m"] = min(value, TargetSettings().min_horizon_m)
    if cls is TargetSettings and name == "min_horizon_m" and value > TargetSettings().horizon_m:
        kwargs["horizon_m"] = value
    return kwargs


def test_the_defaults_load() -> None:
    agent = AgentSettings()
    table = agent.as_dict()
    assert list(table) == ["perception", "prediction", "targets", "planning", "tracking", "speed"]
    for name, cls in STAGES.items():
        assert isinstance(getattr(agent, name), cls)
        assert table[name] == {f.name: f.default for f in fields(cls)}
    every = [f for cls in STAGES.values() for f in fields(cls)]
    assert all("bounds" in f.metadata or "choices" in f.metadata for f in every)


@pytest.mark.parametrize(("cls", "name", "value"), OUTSIDE)
def test_a_setting_outside_its_range_is_rejected_by_name(
    cls: type, name: str, value: float
) -> None:
    with pytest.raises(SettingError) as caught:
        cls(**{name: value})
    assert caught.value.key == name
    assert str(caught.value).startswith(f"{name}: ")
    assert isinstance(caught.value, ValueError)


@pytest.mark.parametrize(("cls", "name", "value"), AT_EDGE)
def test_a_setting_at_the_edge_of_its_range_is_kept(cls: type, name: str, value: float) -> None:
    made = cls(**_consistent(cls, name, value))
    assert getattr(made, name) == value
    integer = bool(next(f for f in fields(cls) if f.name == name).metadata.get("integer"))
    assert type(getattr(made, name)) is (int if integer else float)


@pytest.mark.parametrize(
    ("cls", "name"),
    [(cls, f.name) for cls, f in NUMERIC if f.metadata.get("integer")],
)
def test_integer_settings_reject_floats_and_bools(cls: type, name: str) -> None:
    default = next(f.default for f in fields(cls) if f.name == name)
    for value in (float(default), default + 0.5, True, "12"):
        with pytest.raises(SettingError) as caught:
            cls(**{name: value})
        assert caught.value.key == name


def test_float_settings_take_ints_as_floats_and_reject_other_types() -> None:
    made = PerceptionSettings(safety_margin_m=1)
    assert made.safety_margin_m == 1.0
    assert type(made.safety_margin_m) is float
    for value in (True, "0.3", None):
        with pytest.raises(SettingError, match=r"^safety_margin_m: "):
            PerceptionSettings(safety_margin_m=value)  # type: ignore[arg-type]


def test_choices_are_checked() -> None:
    with pytest.raises(SettingError) as caught:
        PlanningSettings(method="astar")
    assert caught.value.key == "method"
    with pytest.raises(SettingError) as caught:
        PerceptionSettings(footprint="round")
    assert caught.value.key == "footprint"


def test_the_target_horizon_bounds_the_least_horizon() -> None:
    with pytest.raises(SettingError) as caught:
        TargetSettings(horizon_m=10.0, min_horizon_m=10.5)
    assert caught.value.key == "min_horizon_m"
    assert TargetSettings(horizon_m=10.0, min_horizon_m=10.0).min_horizon_m == 10.0
    with pytest.raises(SettingError):
        TargetSettings(horizon_m=12.0)  # the default min_horizon_m is 15


def test_the_agent_settings_check_their_stages() -> None:
    with pytest.raises(SettingError) as caught:
        AgentSettings(speed=TrackingSettings())  # type: ignore[arg-type]
    assert caught.value.key == "speed"


def test_a_setting_error_pickles() -> None:
    error = pickle.loads(pickle.dumps(SettingError("rho_deg", "must lie in (0, 90)")))
    assert (error.key, error.reason) == ("rho_deg", "must lie in (0, 90)")


def test_the_repeated_method_and_footprint_names_agree() -> None:
    from esovg_drive import cspace, planner
    from esovg_drive.driving import settings as module

    assert module.METHODS == planner.METHODS
    assert module.FOOTPRINTS == cspace.FOOTPRINTS
    choices = {
        f.name: f.metadata["choices"] for f in fields(PlanningSettings) if "choices" in f.metadata
    }
    assert choices == {"method": planner.METHODS}
    (footprint,) = [f for f in fields(PerceptionSettings) if f.name == "footprint"]
    assert footprint.metadata["choices"] == cspace.FOOTPRINTS


# --- 2. perception ---------------------------------------------------------------------------


def test_only_vehicles_within_the_horizon_and_window_margin_are_nearby() -> None:
    # horizon 60 + window margin 30: 90 m from the ego's centre, boundary included.
    reach = 90.0
    rows = [
        stalled(reach - 1e-6, 1),
        stalled(reach + 1e-6, 1),
        (0.0, 4.0 + reach, 0.0, *CAR, 0.0),  # straight above, just on the circle
        (reach / math.sqrt(2) + 0.01, 4.0 + reach / math.sqrt(2), 0.0, *CAR, 0.0),
        stalled(-50.0, 0),
    ]
    percept = percept_of(FakeWorld(ego=(0.0, 4.0, 0.0, 0.0), others=rows))
    assert percept.reach_m == reach
    assert percept.nearby_index.tolist() == [0, 2, 4]
    np.testing.assert_array_equal(percept.nearby.center, np.array(rows)[[0, 2, 4], :2])
    percept = percept_of(FakeWorld(others=rows), horizon_m=20.0, window_margin_m=0.0)
    assert percept.reach_m == 20.0
    assert percept.nearby_index.tolist() == []
    assert len(percept.nearby) == 0


def test_heading_differences_wrap_into_zero_to_pi() -> None:
    rows = [(10.0, 4.0, h, *CAR, 0.0) for h in (3.1, -3.1, math.pi, -math.pi / 2, 7.0)]
    percept = percept_of(FakeWorld(ego=(0.0, 4.0, -3.1, 0.0), others=rows))
    # 3.1 - (-3.1) = 6.2 rad is 2 pi - 6.2 the other way; 7 - (-3.1) = 10.1 rad is
    # 4 pi - 10.1 the other way.
    expected = [2 * math.pi - 6.2, 0.0, math.pi - 3.1, 3.1 - math.pi / 2, 4 * math.pi - 10.1]
    np.testing.assert_allclose(percept.turn_rad, expected, atol=1e-12)


@settings(deadline=None, max_examples=60)
@given(
    st.lists(st.floats(-50, 50, allow_nan=False), min_size=1, max_size=5),
    st.floats(-50, 50, allow_nan=False),
)
def test_heading_difference_is_the_least_turn(headings: list[float], heading: float) -> None:
    turn = heading_difference(np.array(headings), heading)
    assert ((turn >= 0) & (turn <= math.pi)).all()
    for h, t in zip(headings, turn.tolist(), strict=True):
        least = min(abs(h - heading + 2 * math.pi * k) for k in range(-20, 21))
        assert t == pytest.approx(least, abs=1e-9)


def test_the_region_is_the_road_shrunk_by_half_the_width_and_the_road_margin() -> None:
    # Road y in [-2, 10]; shrunk by 1 + 0.8 = 1.8 m: y in [-0.2, 8.2].
    percept = percept_of(FakeWorld(ego=(3.0, 4.0, 0.0, 0.0)))
    region = percept.region
    assert region is not None
    for x in (-80.0, 3.0, 90.0):  # the window reaches 90 m every way
        assert shapely.intersects_xy(region, x, -0.19)
        assert not shapely.intersects_xy(region, x, -0.21)
        assert shapely.intersects_xy(region, x, 8.19)
        assert not shapely.intersects_xy(region, x, 8.21)
    percept = percept_of(FakeWorld(ego=(3.0, 4.0, 0.0, 0.0)), road_margin_m=0.0)
    assert shapely.intersects_xy(percept.region, 3.0, -0.99)
    assert not shapely.intersects_xy(percept.region, 3.0, -1.01)
    minx, _, maxx, _ = percept.region.bounds
    assert minx <= 3.0 - 90.0
    assert maxx >= 3.0 + 90.0


def test_the_region_is_none_where_the_road_is_too_narrow() -> None:
    narrow = box(-200.0, -1.5, 800.0, 1.5)  # 3 m: less than 2 x 1.8
    percept = percept_of(FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), drivable=narrow))
    assert percept.region is None


def test_the_road_window_is_cached_per_cell_and_per_road() -> None:
    window = RoadWindow(PerceptionSettings(region_cell_m=25.0))
    road = box(-500.0, -2.0, 500.0, 10.0)
    first = window.region(road, 1.0, np.array([1.0, 4.0]), 90.0)
    assert window.region(road, 1.0, np.array([24.9, 0.1]), 90.0) is first  # the same cell
    other_cell = window.region(road, 1.0, np.array([25.1, 4.0]), 90.0)
    assert other_cell is not first
    assert other_cell.bounds[0] == pytest.approx(25.0 - 90.0)
    assert window.region(road, 1.0, np.array([1.0, 4.0]), 90.0) is first  # still cached
    # The same shape as a new object is another road: recomputed.
    again = box(-500.0, -2.0, 500.0, 10.0)
    fresh = window.region(again, 1.0, np.array([1.0, 4.0]), 90.0)
    assert fresh is not first
    assert fresh.equals(first)
    # Another half width is another shrinking.
    wider = window.region(again, 0.2, np.array([1.0, 4.0]), 90.0)
    assert wider.bounds[1] == pytest.approx(-2.0 + 0.2 + 0.8)  # half width + road margin
    # Lanes kept off are part of the key (by identity): another keep-out, another region.
    lane = box(-500.0, 2.0, 500.0, 6.0)
    kept = window.region(again, 0.2, np.array([1.0, 4.0]), 90.0, keep_out=lane)
    assert not kept.equals(wider) and not shapely.intersects_xy(kept, 0.0, 4.0)
    assert window.region(again, 0.2, np.array([1.0, 4.0]), 90.0, keep_out=lane) is kept
    assert window.region(again, 0.2, np.array([1.0, 4.0]), 90.0).equals(wider)


# --- 3. prediction ---------------------------------------------------------------------------


def _box_polygon(x: float, y: float, heading: float, half_along: float, half_across: float):
    local = box(-half_along, -half_across, half_along, half_across)
    return affinity.translate(
        affinity.rotate(local, heading, use_radians=True, origin=(0, 0)), x, y
    )


@pytest.mark.parametrize("ego_speed", [0.0, 4.0])
def test_a_footprint_is_swept_along_the_relative_velocity(ego_speed: float) -> None:
    # A car in the next lane, 20 m ahead at 10 m/s, both heading +x: over 1 s it moves
    # 10 - ego_speed m relative to the ego.
    world = FakeWorld(ego=(0.0, 4.0, 0.0, ego_speed), others=[(20.0, 8.0, 0.0, *CAR, 10.0)])
    obstacles = footprints(percept_of(world), PerceptionSettings(), PredictionSettings())
    shift = 10.0 - ego_speed
    present = box(
        20.0 - HALF_ALONG_M, 8.0 - HALF_ACROSS_M, 20.0 + HALF_ALONG_M, 8.0 + HALF_ACROSS_M
    )
    swept = box(*present.bounds[:2], present.bounds[2] + shift, present.bounds[3])
    (polygon,) = obstacles.polygons
    assert polygon.symmetric_difference(swept).area < 1e-9
    inside = np.array([[20.0 + HALF_ALONG_M + shift - 0.01, 8.0]])  # in the sweep only
    assert contains(obstacles.planes, inside)[0, 0]
    assert not contains(obstacles.present, inside)[0, 0]
    no_sweep = footprints(
        percept_of(world), PerceptionSettings(), PredictionSettings(sweep_horizon_s=0.0)
    )
    assert no_sweep.polygons[0].symmetric_difference(present).area < 1e-9


def test_a_crossing_vehicle_is_not_swept() -> None:
    # Heading 90 degrees off the ego's: the aligned box in its frame is (5 + 2.6) / 2
    # along it and (2 + 5.6) / 2 across.
    world = FakeWorld(ego=(0.0, 4.0, 0.0, 0.0), others=[(20.0, 12.0, math.pi / 2, *CAR, 10.0)])
    percept = percept_of(world)
    obstacles = footprints(percept, PerceptionSettings(), PredictionSettings())
    (polygon,) = obstacles.polygons
    np.testing.assert_allclose(polygon.bounds, (16.2, 8.2, 23.8, 15.8), atol=1e-9)
    ahead = np.array([[20.0, 15.9], [20.0, 20.0]])  # where a sweep would reach
    assert not contains(obstacles.planes, ahead).any()
    # Just under the unswept angle, it is swept.
    tilted = FakeWorld(
        ego=(0.0, 4.0, 0.0, 0.0), others=[(20.0, 12.0, math.radians(44), *CAR, 10.0)]
    )
    swept = footprints(percept_of(tilted), PerceptionSettings(), PredictionSettings())
    assert swept.polygons[0].area > polygon.area + 10.0


def test_a_sweep_that_covers_the_ego_keeps_the_present_footprint() -> None:
    # A faster car 12 m behind in the ego's lane: swept 20 m forward it would cover the ego.
    world = FakeWorld(
        ego=(0.0, 4.0, 0.0, 0.0),
        others=[(-12.0, 4.0, 0.0, *CAR, 20.0), (20.0, 8.0, 0.0, *CAR, 10.0)],
    )
    obstacles = footprints(percept_of(world), PerceptionSettings(), PredictionSettings())
    behind, beside = obstacles.polygons
    np.testing.assert_allclose(behind.bounds, (-17.3, 1.7, -6.7, 6.3), atol=1e-9)
    assert beside.bounds[2] == pytest.approx(35.3)  # the other one is still swept
    assert not contains(obstacles.planes, np.array([[0.0, 4.0]])).any()


@settings(deadline=None, max_examples=25)
@given(
    st.lists(
        st.tuples(
            st.floats(-30, 30), st.floats(-4, 12), st.floats(-math.pi, math.pi), st.floats(0, 20)
        ),
        min_size=1,
        max_size=5,
    ),
    st.floats(0, 15),
    st.sampled_from(["aligned", "exact"]),
)
def test_footprint_half_planes_and_polygons_agree(rows, ego_speed: float, footprint: str) -> None:
    # Whatever was swept or kept present, the planes and the polygons are the same sets.
    world = FakeWorld(
        ego=(0.0, 4.0, 0.0, ego_speed), others=[(x, y, h, *CAR, v) for x, y, h, v in rows]
    )
    obstacles = footprints(
        percept_of(world, footprint=footprint),
        PerceptionSettings(footprint=footprint),
        PredictionSettings(),
    )
    rng = np.random.default_rng(0)
    for k, polygon in enumerate(obstacles.polygons):
        minx, miny, maxx, maxy = polygon.bounds
        points = rng.uniform((minx - 1, miny - 1), (maxx + 1, maxy + 1), size=(200, 2))
        boundary = shapely.distance(polygon.boundary, shapely.points(points)) < 1e-7
        inside = shapely.contains_xy(polygon, points[:, 0], points[:, 1])
        planes = contains(obstacles.planes.subset(np.array([k])), points)[0]
        assert (planes == inside)[~boundary].all()


def test_along_polyline_follows_an_l_and_goes_straight_on_past_its_end() -> None:
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    arc = np.array([0.0, 4.0, 13.0, 20.0, 26.5])
    expected = [
        (0.0, 0.0, 0.0),
        (4.0, 0.0, 0.0),
        (10.0, 3.0, math.pi / 2),
        (10.0, 10.0, math.pi / 2),
        (10.0, 16.5, math.pi / 2),
    ]
    np.testing.assert_allclose(along_polyline(line, arc), expected, atol=1e-12)
    # Zero-length segments (repeated points) change nothing.
    repeated = np.array(
        [[0.0, 0.0], [0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [10.0, 10.0], [10.0, 10.0]]
    )
    np.testing.assert_allclose(along_polyline(repeated, arc), expected, atol=1e-12)
    # At the corner: the corner itself.
    np.testing.assert_allclose(along_polyline(line, np.array([10.0]))[0, :2], [10.0, 0.0])


def test_along_polyline_of_one_point_stays_there() -> None:
    for line in (np.array([[3.0, -4.0]]), np.array([[3.0, -4.0], [3.0, -4.0]])):
        poses = along_polyline(line, np.array([0.0, 5.0, 50.0]))
        np.testing.assert_array_equal(poses, [[3.0, -4.0, 0.0]] * 3)


FORK = Way(
    ((15.0, -40.0), (15.0, -10.0)),
    (
        Way(((15.0, -10.0), (60.0, -10.0))),  # turns off east, away from the road
        Way(((15.0, -10.0), (15.0, 40.0))),  # straight on north, across the road
    ),
)


def test_lane_forecasts_follow_every_branch() -> None:
    rows = [
        stalled(30.0, 0),  # standing: one row where it is
        (15.0, -20.0, math.pi / 2, *CAR, 10.0),  # on the fork: two rows
        (40.0, 8.0, 0.0, *CAR, 5.0),  # on lane 2: one row along it
        (40.0, 100.0, 0.3, *CAR, 5.0),  # on no lane: straight on at its velocity
    ]
    world = FakeWorld(others=rows, ways=(FORK,))
    times = np.array([0.5, 1.0, 2.0])
    poses, owner = along_lanes(world, world.others, times)
    assert owner.tolist() == [0, 1, 1, 2, 3]
    assert poses.shape == (5, 3, 3)
    np.testing.assert_allclose(poses[0], [[30.0, 0.0, 0.0]] * 3)
    # 5, 10, 20 m on: the first 10 m north to the fork, then east or north.
    q = math.pi / 2
    east = [[15.0, -15.0, q], [15.0, -10.0, 0.0], [25.0, -10.0, 0.0]]
    north = [[15.0, -15.0, q], [15.0, -10.0, q], [15.0, 0.0, q]]
    np.testing.assert_allclose(poses[1], east, atol=1e-12)  # in the world's order
    np.testing.assert_allclose(poses[2], north, atol=1e-12)
    np.testing.assert_allclose(poses[3], [[42.5, 8.0, 0.0], [45.0, 8.0, 0.0], [50.0, 8.0, 0.0]])
    direction = np.array([math.cos(0.3), math.sin(0.3)])
    expected = np.array([40.0, 100.0]) + np.outer(5.0 * times, direction)
    np.testing.assert_allclose(poses[4, :, :2], expected)
    np.testing.assert_allclose(poses[4, :, 2], 0.3)


def test_lane_forecasts_of_nothing_and_their_times() -> None:
    world = FakeWorld()
    poses, owner = along_lanes(world, world.others, np.array([1.0, 2.0]))
    assert poses.shape == (0, 2, 3)
    assert owner.shape == (0,)
    np.testing.assert_allclose(forecast_times(PredictionSettings()), np.arange(1, 13) * 0.25)


# --- 4. targets ------------------------------------------------------------------------------


def _pipeline(world: FakeWorld, agent: AgentSettings | None = None):
    """The percept and the obstacles of a world's scene, as the agent makes them."""
    s = agent or AgentSettings()
    percept = perceive(
        world.planning_scene(), s.perception, s.targets.horizon_m, RoadWindow(s.perception)
    )
    return percept, footprints(percept, s.perception, s.prediction)


#: The stalled cars' polygons without the turning slack (their sizes by hand, above).
NO_SLACK = AgentSettings(prediction=PredictionSettings(standing_heading_slack_deg=0.0))


def _targets(world: FakeWorld, settings: TargetSettings | None = None) -> dict[int, Target | None]:
    t = settings or TargetSettings()
    percept, obstacles = _pipeline(world, NO_SLACK)
    return {
        c.lane_offset: pull_back(world, c, obstacles, percept.region, t)
        for c in candidates(world, percept.centre, t)
    }


@pytest.mark.parametrize(
    ("n_lanes", "y", "reach", "offsets"),
    [
        (3, 4.0, 2, [0, -1, 1]),
        (3, 0.0, 2, [0, 1, 2]),
        (3, 0.0, 1, [0, 1]),
        (3, 8.0, 2, [0, -1, -2]),
        (1, 0.0, 2, [0]),
        (4, 8.0, 2, [0, -1, 1, -2]),
        (5, 8.0, 2, [0, -1, 1, -2, 2]),
        (5, 8.0, 0, [0]),
    ],
)
def test_candidates_come_own_lane_first_then_left_then_right(
    n_lanes: int, y: float, reach: int, offsets
) -> None:
    world = FakeWorld(ego=(2.0, y + 0.5, 0.0, 0.0), n_lanes=n_lanes)
    start = np.array([2.0, y + 0.5])
    found = list(candidates(world, start, TargetSettings(max_lane_offset=reach)))
    assert [c.lane_offset for c in found] == offsets
    own = round(y / LANE_WIDTH_M)
    for c in found:
        k = own + c.lane_offset
        assert c.far.lane_index == ("a", "b", k)
        np.testing.assert_array_equal(c.far.point, [62.0, LANE_WIDTH_M * k])
        # The own lane's line starts at the ego; the others' abreast of it on their centre.
        first = start if c.lane_offset == 0 else [2.0, LANE_WIDTH_M * k]
        np.testing.assert_array_equal(c.ahead[0], first)
        np.testing.assert_array_equal(c.ahead[-1], c.far.point)


def test_the_side_lanes_are_looked_up_only_when_asked_for() -> None:
    world = FakeWorld()
    lanes = candidates(world, np.array([0.0, 4.0]), TargetSettings())
    next(lanes)
    assert world.calls == {"targets": 1, "lane_path": 1, "lane_branches": 0}
    list(lanes)
    assert world.calls == {"targets": 2, "lane_path": 3, "lane_branches": 0}


@pytest.mark.parametrize("footprint", ["aligned", "exact", "auto"])
@pytest.mark.parametrize("slack_deg", [0.0, 10.0, 30.0])
def test_a_standing_polygon_holds_the_ego_turned_by_the_slack(footprint, slack_deg) -> None:
    # A stalled car 20 m ahead at 40 degrees and a moving one: the standing one's polygon
    # covers the exact C-space of the ego turned by up to the slack either way; the moving
    # one's is the plain C-space of the ego's heading.
    stalled_at_40 = (20.0, 4.0, math.radians(40.0), *CAR, 0.0)
    world = FakeWorld(others=[stalled_at_40, (40.0, 8.0, 0.0, *CAR, 9.0)])
    settings_ = AgentSettings(
        perception=PerceptionSettings(footprint=footprint),
        prediction=PredictionSettings(standing_heading_slack_deg=slack_deg),
    )
    percept, obstacles = _pipeline(world, settings_)
    ego, nearby = percept.ego, percept.nearby
    standing = int(np.flatnonzero(nearby.speed == 0.0)[0])
    moving = 1 - standing
    polygon = Polygon(obstacles.present_rings[standing])
    for turn in np.radians(np.linspace(-slack_deg, slack_deg, 9)):
        turned = Boxes(ego.center, ego.heading + turn, ego.length, ego.width, ego.speed)
        exact = cspace_polygons(nearby.subset([standing]), turned, 0.3, 0.0, "exact")[0]
        assert polygon.buffer(1e-9, join_style="mitre").covers(exact)
    if slack_deg > 0:  # larger than without the slack
        plain = cspace_polygons(nearby.subset([standing]), ego, 0.3, 0.0, footprint)[0]
        assert polygon.area > plain.area + 0.1
    plain = cspace_obstacles(nearby.subset([moving]), ego, 0.3, 1.0, footprint)
    np.testing.assert_allclose(
        obstacles.present_rings[moving][: plain.present_rings.shape[1]], plain.present_rings[0]
    )


def test_a_target_stops_clearance_short_of_a_stalled_car_in_its_lane() -> None:
    # Own lane: a car at x = 30, its C-space edge at 30 - 5.3; the target 1 m short.
    # Lane +1: a car at x = 22, edge at 16.7, target at 15.7 (>= 15 free). Lane -1: a car
    # at x = 20 leaves 13.7 free, less than min_horizon_m: no candidate.
    targets = _targets(FakeWorld(others=[stalled(30.0, 1), stalled(20.0, 0), stalled(22.0, 2)]))
    own, left, right = targets[0], targets[-1], targets[1]
    assert left is None
    np.testing.assert_allclose(own.point, [30.0 - HALF_ALONG_M - 1.0, 4.0])
    assert own.distance_m == pytest.approx(23.7)
    assert own.lane_index == ("a", "b", 1)
    np.testing.assert_allclose(right.point, [15.7, 8.0])
    assert right.distance_m == pytest.approx(15.7)
    assert right.lane_offset == 1
    # With clearance 3 the right lane falls below 15 m free too; the own lane stops 3 m short.
    targets = _targets(
        FakeWorld(others=[stalled(30.0, 1), stalled(22.0, 2)]), TargetSettings(clearance_m=3.0)
    )
    assert targets[1] is None
    np.testing.assert_allclose(targets[0].point, [21.7, 4.0])
    assert targets[-1].distance_m == 60.0  # free: the full horizon


@pytest.mark.parametrize(("x", "own"), [(10.0, 3.7), (7.31, 1.0 + 1e-2), (7.29, None), (8.0, 1.7)])
def test_the_own_lane_behind_a_leader_is_a_candidate_down_to_min_free(x: float, own) -> None:
    # Edge at x - 5.3, target 1 m short: candidate while x - 6.3 >= min_free_m (2 by
    # default, 1 here). A side lane with the same car is none (less than 15 m free).
    settings_ = TargetSettings(min_free_m=1.0)
    world = FakeWorld(others=[stalled(x, 1), stalled(x, 2)])
    targets = _targets(world, settings_)
    assert targets[1] is None
    if own is None:
        assert targets[0] is None
    else:
        np.testing.assert_allclose(targets[0].point, [x - 6.3, 4.0], atol=1e-12)
    default = _targets(world)[0]
    assert (default is None) == (x - 6.3 < 2.0)


def test_a_car_only_coming_into_the_own_lane_needs_min_horizon() -> None:
    # A car to the left ahead heading 25 degrees into the ego's lane: its present footprint
    # misses the lane's centre, its sweep over 1 s meets it. It is not a leader yet, so
    # the own lane needs 15 m free, which it lacks; standing there, it is no obstacle.
    car = (8.0, 10.5, -math.radians(25.0), *CAR, 10.0)
    world = FakeWorld(others=[car])
    percept, obstacles = _pipeline(world)
    lane = LineString([(0.0, 4.0), (60.0, 4.0)])
    present = shapely.polygons(cspace_obstacles(percept.nearby, percept.ego, 0.3).present_rings[0])
    assert not present.intersects(lane)
    contact = obstacles.polygons[0].intersection(lane).bounds[0]
    assert 2.0 < contact - 1.0 < 15.0
    assert _targets(world)[0] is None
    assert _targets(FakeWorld(others=[(*car[:5], 0.0)]))[0].distance_m == 60.0


def test_the_cost_is_length_lane_changes_and_twice_the_shortfall() -> None:
    s = TargetSettings(horizon_m=60.0, lane_change_cost_m=2.5)
    left = Target(np.array([40.0, 0.0]), ("a", "b", 0), -1, 40.0)
    assert cost(41.0, left, s) == 41.0 + 2.5 + 2 * 20.0
    own = Target(np.array([60.0, 4.0]), ("a", "b", 1), 0, 60.0)
    assert cost(60.25, own, s) == 60.25
    beyond = Target(np.array([70.0, 8.0]), ("a", "b", 2), 1, 70.0)  # no negative shortfall
    assert cost(70.0, beyond, s) == 72.5


@settings(deadline=None, max_examples=40)
@given(
    st.lists(
        st.tuples(st.floats(2.0, 90.0), st.integers(0, 2), st.floats(-1.5, 1.5), st.floats(0, 15)),
        max_size=6,
    ),
    st.floats(-1.5, 1.5),
    st.floats(0.0, 12.0),
    st.sampled_from([0.0, 0.5, 1.0]),
)
def test_the_reach_bound_with_the_shortfall_charge_bounds_every_target(
    cars, dy: float, ego_speed: float, clearance: float
) -> None:
    # reach_bound <= |p - start| + 2 (h - f) for the target p a lane's free distance f
    # ahead, wherever it is pulled back to: the cost of any path to it (less the lane
    # charge) is at least that. Where the target is not pulled back the straight distance
    # alone bounds it.
    world = FakeWorld(
        ego=(0.0, 4.0 + dy, 0.0, ego_speed),
        others=[(x, LANE_WIDTH_M * k + e, 0.0, *CAR, v) for x, k, e, v in cars],
    )
    t = TargetSettings(clearance_m=clearance)
    percept, obstacles = _pipeline(world)
    start = percept.centre
    for c in candidates(world, start, t):
        target = pull_back(world, c, obstacles, percept.region, t)
        if target is None:
            continue
        straight = float(np.hypot(*(target.point - start)))
        bound = c.reach_bound(start)
        if c.lane_offset == 0 and clearance < 2 * (shapely.length(LineString(c.ahead)) - 60.0):
            # Off the lane's centre the own lane's line (from the ego) is longer than the
            # horizon, by 2 cm at 1.5 m off; a target less than twice that short of its
            # end can beat the bound by as much. Harmless: the own lane is planned first,
            # when nothing is skipped yet.
            continue
        assert bound <= straight + 2 * (t.horizon_m - target.distance_m) + 1e-9
        assert cost(straight, target, t) >= bound + t.lane_change_cost_m * abs(c.lane_offset) - 1e-9
        if target.distance_m >= t.horizon_m:
            assert bound <= straight + 1e-9


# --- 5. planning -----------------------------------------------------------------------------

ROAD = box(-100.0, -0.2, 100.0, 8.2)  # three lanes, shrunk as perception does


def test_the_start_is_the_ego_itself_when_free() -> None:
    centre = np.array([0.0, 4.0])
    start = start_point(centre, obstacles_of([box(5.0, 3.0, 7.0, 5.0)]), ROAD)
    assert start.point is centre
    assert start.n_dropped == 0
    assert start_point(centre, obstacles_of([]), None).point is centre


def test_off_the_region_the_start_is_5_cm_inside() -> None:
    for centre, expected in (([3.0, -1.0], [3.0, -0.15]), ([3.0, 9.0], [3.0, 8.15])):
        start = start_point(np.array(centre), obstacles_of([]), ROAD)
        np.testing.assert_allclose(start.point, expected, atol=1e-12)
        assert shapely.intersects_xy(ROAD, *start.point)
    corner = start_point(np.array([-101.0, -1.0]), obstacles_of([]), ROAD)
    d = 0.05 / math.sqrt(1.0 + 0.8**2)  # along (1, 0.8) from the corner (-100, -0.2)
    np.testing.assert_allclose(corner.point, [-100.0 + d, -0.2 + 0.8 * d], atol=1e-12)


def test_in_an_obstacle_the_start_is_just_outside_it_or_the_obstacle_is_dropped() -> None:
    centre = np.array([0.5, 4.0])
    # The nearest side is x = 1: out 5 cm beyond it.
    start = start_point(centre, obstacles_of([box(-0.5, 3.0, 1.0, 5.0)]), ROAD)
    np.testing.assert_allclose(start.point, [1.05, 4.0], atol=1e-12)
    assert start.n_dropped == 0
    assert len(start.obstacles.polygons) == 1
    # Outside it, in another one: the covering one is dropped, the other kept.
    pair = [box(-0.5, 3.0, 1.0, 5.0), box(1.02, 3.0, 3.0, 5.0)]
    start = start_point(centre, obstacles_of(pair), ROAD)
    assert start.point is centre
    assert start.n_dropped == 1
    assert start.obstacles.polygons == [pair[1]]
    assert len(start.obstacles.planes) == len(start.obstacles.present) == 1
    # Outside it, off the region (the nearest side is the road's edge): dropped too.
    edge = box(-3.0, -1.0, 3.0, 4.5)
    start = start_point(np.array([0.0, -0.1]), obstacles_of([edge]), ROAD)
    assert start.n_dropped == 1
    assert start.obstacles.polygons == []


def test_a_free_straight_segment_is_the_plan_and_vg_considers_every_obstacle() -> None:
    # Start (0, 4) to (60, 4): the equilateral space at 20 degrees reaches 30 tan 20 =
    # 10.9 m off the base line at its middle. One obstacle inside it, beside the segment;
    # one behind the start; one far above.
    obstacles = obstacles_of(
        [box(28.0, 8.0, 32.0, 10.0), box(-20.0, 0.0, -10.0, 2.0), box(28.0, 30.0, 32.0, 32.0)]
    )
    start = start_point(np.array([0.0, 4.0]), obstacles, None)
    goal = np.array([60.0, 4.0])
    for method, considered in (("esovg", [0]), ("esovg-add", [0]), ("vg", [0, 1, 2])):
        choice = PlanChoice()
        result = Planner(start, None, PlanningSettings(method=method)).plan_to(goal, choice)
        assert result.found
        np.testing.assert_array_equal(result.path, [[0.0, 4.0], [60.0, 4.0]])
        assert result.length == 60.0
        assert (choice.n_plans, choice.n_straight) == (1, 1)
        assert result.considered_indices.tolist() == considered
        assert result.considered == len(considered)
        assert result.total == 3
        if method == "vg":
            assert result.rho == 90.0
    # Blocked: a graph plan, not counted as straight.
    blocked = start_point(np.array([0.0, 4.0]), obstacles_of([box(28.0, 3.0, 32.0, 5.0)]), None)
    choice = PlanChoice()
    planner = Planner(blocked, None, PlanningSettings())
    result = planner.plan_to(goal, choice)
    assert result.found
    assert result.length > 60.0
    assert (choice.n_plans, choice.n_straight) == (1, 0)
    planner.plan_to(np.array([20.0, 4.0]), choice)  # the same planner, another goal
    assert (choice.n_plans, choice.n_straight) == (2, 1)
    assert (choice.phases_s >= 0).all()


RING = Point(0.0, 0.0).buffer(50.0).difference(Point(0.0, 0.0).buffer(40.0))  # 130 vertices
RING_CARS = [affinity.rotate(box(44.0, -1.0, 47.0, 1.0), a, origin=(0, 0)) for a in (30, 100, 200)]


def _on_ring(angle_deg: float, radius: float) -> np.ndarray:
    return radius * np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))])


@settings(deadline=None, max_examples=12)
@given(
    st.floats(-180, 180),
    st.floats(41, 49),
    st.floats(-180, 180),
    st.floats(41, 49),
    st.sampled_from(["esovg", "vg"]),
)
def test_a_hinted_plan_on_the_ring_is_the_shortest_in_the_whole(a, ra, b, rb, method) -> None:
    assert shapely.get_num_coordinates(RING) > PlanningSettings().clip_min_vertices
    start, goal = _on_ring(a, ra), _on_ring(b, rb)
    obstacles = obstacles_of(RING_CARS)
    hints = []
    plan = PreparedObstacles.plan

    def spy(self, *args, **kwargs):
        hints.append(kwargs.get("length_hint"))
        return plan(self, *args, **kwargs)

    with mock.patch.object(PreparedObstacles, "plan", spy):
        result = Planner(Start(start, obstacles, 0), RING, PlanningSettings(method=method)).plan_to(
            goal, PlanChoice()
        )
    whole = prepare(RING_CARS, RING).plan(start, goal, method="vg", length_hint=math.inf)
    assert result.status == whole.status
    if whole.found:
        assert result.length == pytest.approx(whole.length, rel=1e-9, abs=1e-9)
    if hints:  # not answered by the straight segment: hinted with the ellipse's string
        assert hints == [pytest.approx(1.25 * float(np.hypot(*(goal - start))) + 10.0)]


def test_a_hinted_plan_answers_a_short_query_on_the_ring_with_fewer_corners() -> None:
    start, goal = _on_ring(0.0, 45.0), _on_ring(60.0, 43.0)  # past the car at 30 degrees
    planner = Planner(Start(start, obstacles_of(RING_CARS), 0), RING, PlanningSettings())
    result = planner.plan_to(goal, PlanChoice())
    whole = prepare(RING_CARS, RING).plan(start, goal, method="esovg")
    assert result.length == pytest.approx(whole.length, rel=1e-12)
    assert result.length <= 1.25 * float(np.hypot(*(goal - start))) + 10.0
    assert result.n_nodes < whole.n_nodes / 2  # the corners far round the ring are left out


def test_a_free_lane_two_over_is_reached_across_a_blocked_one() -> None:
    # Four lanes; the ego in lane 0, stalled cars 12 m ahead in lanes 0 and 1: only lane 2
    # is free, two lane changes away (with max_lane_offset 1 there is no such candidate).
    blocked = [stalled(14.0, 0), stalled(14.0, 1)]
    world = FakeWorld(ego=(2.0, 0.0, 0.0, 0.0), n_lanes=4, others=blocked)
    percept, obstacles = _pipeline(world)
    start = start_point(percept.centre, obstacles, percept.region)
    choice = choose_path(world, start, percept.region, TargetSettings(), PlanningSettings())
    assert choice.best is not None and choice.target.lane_offset == 2
    near = choose_path(
        world, start, percept.region, TargetSettings(max_lane_offset=1), PlanningSettings()
    )
    assert near.target is None or near.target.lane_offset != 2


def test_a_stalled_car_close_ahead_sends_the_plan_to_another_lane() -> None:
    world = FakeWorld(others=[stalled(12.0, 1)])
    percept, obstacles = _pipeline(world)
    start = start_point(percept.centre, obstacles, percept.region)
    for method in ("esovg", "vg"):
        choice = choose_path(
            world, start, percept.region, TargetSettings(), PlanningSettings(method=method)
        )
        assert choice.best is not None
        assert choice.target.lane_offset in (-1, 1)
        np.testing.assert_array_equal(
            choice.target.point, [60.0, 4.0 + 4.0 * choice.target.lane_offset]
        )
        # Around the obstacle's near corner: longer than the straight line to the target.
        assert choice.best.length > math.hypot(60.0, 4.0) + 0.1
        assert choice.best_cost == pytest.approx(choice.best.length + 2.0)
        # The own lane's target (5.7 m ahead, charged 2 x 54.3) was planned and lost.
        assert choice.n_plans >= 2
        assert choice.n_straight >= 1


def test_with_the_road_open_one_straight_plan_is_made() -> None:
    world = FakeWorld()
    percept, obstacles = _pipeline(world)
    start = start_point(percept.centre, obstacles, percept.region)
    choice = choose_path(world, start, percept.region, TargetSettings(), PlanningSettings())
    assert (choice.n_plans, choice.n_straight) == (1, 1)  # the side lanes cannot beat 60 m
    assert choice.target.lane_offset == 0
    assert choice.best_cost == 60.0


# Headings of 1e-308 rad make the clipping's quotients overflow (a RuntimeWarning, no
# wrong answer): not a heading sensors give.
HEADINGS = st.one_of(st.just(0.0), st.floats(1e-3, 0.3), st.floats(-0.3, -1e-3))


@settings(deadline=None, max_examples=15)
@given(
    st.lists(
        st.tuples(
            st.floats(4.0, 70.0),
            st.integers(0, 2),
            st.floats(-1.0, 1.0),
            st.floats(0, 12),
            HEADINGS,
        ),
        min_size=1,
        max_size=6,
    ),
    st.floats(-1.0, 1.0),
    st.floats(0.0, 15.0),
)
def test_esovg_and_vg_choose_the_same_path(cars, dy: float, speed: float) -> None:
    world = FakeWorld(
        ego=(0.0, 4.0 + dy, 0.0, speed),
        others=[(x, LANE_WIDTH_M * k + e, h, *CAR, v) for x, k, e, v, h in cars],
    )
    percept, obstacles = _pipeline(world)
    start = start_point(percept.centre, obstacles, percept.region)
    chosen = [
        choose_path(world, start, percept.region, TargetSettings(), PlanningSettings(method=m))
        for m in ("esovg", "vg")
    ]
    esovg, vg = chosen
    assert (esovg.best is None) == (vg.best is None)
    if esovg.best is None:
        return
    assert esovg.best_cost == pytest.approx(vg.best_cost, rel=1e-9, abs=1e-9)
    assert esovg.best.length == pytest.approx(vg.best.length, rel=1e-9, abs=1e-9)
    if abs(esovg.best_cost - vg.best_cost) == 0:
        assert esovg.target.lane_offset == vg.target.lane_offset


# --- 6. tracking -----------------------------------------------------------------------------

NO_PLANES = half_planes(np.zeros((0, 4, 2)))


def test_on_a_straight_path_along_the_heading_the_steering_is_zero() -> None:
    for speed in (0.0, 10.0, 30.0):
        command = steer(
            np.array([0.0, 4.0]),
            0.0,
            speed,
            np.array([[0.0, 4.0], [60.0, 4.0]]),
            NO_PLANES,
            ROAD,
            TrackingSettings(),
        )
        assert abs(command.steering_rad) < 1e-12
        assert command.lookahead_point[1] == 4.0
        assert command.lookahead_m == pytest.approx(0.6 * speed + 6.0)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_path_turning_left_steers_left(side: float) -> None:
    # Rear axle at (-2.5, 0); the look-ahead 0.6 x 10 + 6 = 12 m from it meets the second
    # leg at (5, +-sqrt(144 - 7.5^2)). Positive steering turns left (counter-clockwise).
    path = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 30.0 * side]])
    command = steer(np.zeros(2), 0.0, 10.0, path, NO_PLANES, None, TrackingSettings())
    y = math.sqrt(144.0 - 7.5**2)
    np.testing.assert_allclose(command.lookahead_point, [5.0, side * y], atol=1e-12)
    alpha = math.atan2(side * y, 7.5)
    expected = math.atan(2 * 5.0 * math.sin(alpha) / 12.0)
    assert command.steering_rad == pytest.approx(expected, rel=1e-12)
    assert math.copysign(1.0, command.steering_rad) == side
    # And the kinematic bicycle turns that way.
    after = kinematic_step(VehicleState(0.0, 0.0, 0.0, 10.0), 0.0, command.steering_rad, 0.1)
    assert math.copysign(1.0, after.heading_rad) == side


CORNER = box(-50.0, -2.0, 10.0, 2.0).union(box(6.0, -2.0, 10.0, 50.0))  # east, then north


@pytest.mark.parametrize("speed", [0.0, 5.0, 15.0, 25.0, 40.0])
def test_the_chord_never_leaves_the_region(speed: float) -> None:
    # The path hugs the inner corner (6, 2); a long look-ahead's chord would cut it.
    path = np.array([[0.0, 0.0], [6.0, 2.0], [8.0, 40.0]])
    settings_ = TrackingSettings()
    command = steer(np.zeros(2), 0.0, speed, path, NO_PLANES, CORNER, settings_)
    chord = LineString([(0.0, 0.0), tuple(command.lookahead_point)])
    asked = 0.6 * speed + 6.0
    assert command.lookahead_m <= asked
    assert CORNER.covers(chord) or command.lookahead_m == settings_.lookahead_floor_m
    if speed >= 15.0:  # this far ahead the full chord cuts the corner: it shrank
        assert command.lookahead_m < asked
        k = round(math.log(command.lookahead_m / asked) / math.log(0.7))
        assert command.lookahead_m == pytest.approx(max(asked * 0.7**k, 4.0))
    # Where not even the floor's chord stays in, the floor is used.
    tight = box(-50.0, -2.0, 6.1, 2.0).union(box(6.0, -2.0, 10.0, 50.0))
    narrow = steer(
        np.array([0.0, 1.9]),
        0.0,
        speed,
        np.array([[0.0, 1.9], [6.0, 1.95], [6.05, 40.0]]),
        NO_PLANES,
        tight,
        settings_,
    )
    chord = LineString([(0.0, 1.9), tuple(narrow.lookahead_point)])
    assert tight.covers(chord) or narrow.lookahead_m == settings_.lookahead_floor_m


@pytest.mark.parametrize("speed", [0.0, 5.0, 15.0])
def test_around_an_obstacle_corner_the_chord_aims_at_the_next_vertex(speed: float) -> None:
    # The path runs along the top of an obstacle; the look-ahead point beyond its corner
    # (3, 0.5) would make the chord cut through it: the corner is aimed at instead.
    from esovg_drive.convex import crosses_interior

    obstacle = box(3.0, -10.0, 8.0, 0.5)
    planes = obstacles_of([obstacle]).planes
    path = np.array([[0.0, 0.0], [3.0, 0.5], [8.0, 0.5], [30.0, 0.0]])
    command = steer(np.zeros(2), 0.0, speed, path, planes, None, TrackingSettings())
    np.testing.assert_allclose(command.lookahead_point, [3.0, 0.5], atol=1e-9)
    assert not crosses_interior(planes, np.zeros(2), command.lookahead_point).any()
    chord = LineString([(0.0, 0.0), tuple(command.lookahead_point)])
    assert not chord.relate_pattern(obstacle, "T********")  # no interior point in common
    assert command.lookahead_m == pytest.approx(math.hypot(5.5, 0.5))
    assert command.steering_rad > 0  # up over the corner
    # With no obstacle the same path's look-ahead goes further on.
    free = steer(np.zeros(2), 0.0, speed, path, NO_PLANES, None, TrackingSettings())
    assert free.lookahead_m == pytest.approx(0.6 * speed + 6.0)


# --- 7. speed --------------------------------------------------------------------------------


@pytest.mark.parametrize("margin", [0.0, 0.3])
@pytest.mark.parametrize("footprint", ["aligned", "exact"])
def test_the_leader_gap_is_bumper_to_bumper(margin: float, footprint: str) -> None:
    # Centres 20 m apart, both 5 m long: 20 - 2.5 - 2.5 = 15 m between bumpers, less the
    # margin the ego's footprint grows by.
    ego = boxes([(0.0, 0.0, 0.0, *CAR, 10.0)])
    car = boxes([(20.0, 0.0, 0.0, *CAR, 4.0)])
    present = present_of(car, ego, margin, footprint)
    for path in (
        [[0.0, 0.0], [60.0, 0.0]],
        [[0.0, 0.0], [5.0, 0.0]],
        [[0.0, 0.0], [0.0, 0.0], [5.0, 0.0]],
    ):
        blocking = leader(np.array(path), present, car, 10.0, 30.0)  # short paths: extended
        assert blocking.gap_m == pytest.approx(15.0 - margin, abs=1e-12)
        assert blocking.closing_mps == pytest.approx(6.0)
    # Beside (the ego's centre in its footprint now) is no leader; a path missing it neither.
    beside = boxes([(1.0, 0.5, 0.0, *CAR, 4.0)])
    near = present_of(beside, ego, margin, footprint)
    assert leader(np.array([[0.0, 0.0], [60.0, 0.0]]), near, beside, 10.0, 30.0) == Blocking()
    assert leader(np.array([[0.0, 5.0], [60.0, 5.0]]), present, car, 10.0, 30.0) == Blocking()
    assert leader(np.array([[0.0, 0.0], [10.0, 0.0]]), present, car, 10.0, 0.0) == Blocking()


@pytest.mark.parametrize("footprint", ["aligned", "exact"])
def test_a_path_round_an_obstacle_has_no_leader_in_it(footprint: str) -> None:
    # A stalled car rotated 30 degrees, 20 m ahead: the shortest path round its C-space
    # polygon bends at its corners and may run along its edges, touching it; the car is no
    # leader (the ego passes it). The same path extended into it, or a path through it, is.
    ego = boxes([(0.0, 0.0, 0.0, *CAR, 10.0)])
    car = boxes([(20.0, 0.5, math.radians(30.0), *CAR, 0.0)])
    obstacles = present_of(car, ego, 0.3, footprint)
    result = prepare(obstacles.polygons).plan((0.0, 0.0), (40.0, 0.0), method="vg")
    assert result.found and len(result.path) > 2  # bends round the car
    path = np.asarray(result.path)
    assert math.isfinite(first_contact(obstacles.present, path)[0])  # it touches the polygon
    assert leader(path, obstacles, car, 10.0, 0.0) == Blocking()
    for line in ([[0.0, 0.0], [10.0, 0.5]], [[0.0, 0.0], [40.0, 0.5]]):  # extended; through
        blocking = leader(np.array(line), obstacles, car, 10.0, 30.0)
        assert 10.0 < blocking.gap_m < 20.0


@settings(deadline=None, max_examples=200)
@given(
    cars=st.lists(
        st.tuples(st.floats(5, 40), st.floats(-6, 6), st.floats(-3.14, 3.14), st.floats(0, 9)),
        min_size=1,
        max_size=4,
    ),
    via=st.lists(st.tuples(st.floats(0, 50), st.floats(-8, 8)), min_size=1, max_size=3),
    footprint=st.sampled_from(["aligned", "exact", "auto"]),
)
def test_the_float_filter_of_entered_agrees_with_the_exact_test(cars, via, footprint) -> None:
    # Paths through, beside and round (touching) cars: the float filter only ever says
    # "entered" where the exact predicates do, and decides the rest the same way.
    assume(math.hypot(*via[0]) > 0)
    ego = boxes([(0.0, 0.0, 0.0, *CAR, 10.0)])
    others = boxes([(x, y, h, *CAR, v) for x, y, h, v in cars])
    obstacles = present_of(others, ego, 0.3, footprint)
    lines = [np.array([[0.0, 0.0], *via])]
    result = prepare(obstacles.polygons).plan((0.0, 0.0), (50.0, 0.0), method="vg")
    if result.found and len(result.path) > 2:
        lines.append(np.asarray(result.path))  # round the cars, touching them
    for line in lines:
        # As the leader search asks: proper segments, from a start outside every polygon.
        repeated = np.any(np.all(line[1:] == line[:-1], axis=1))
        if repeated or contains(obstacles.present, line[0]).any():
            continue
        exact = entered(obstacles.present_rings, line)
        fast = entered(obstacles.present_rings, line, obstacles.present)
        np.testing.assert_array_equal(fast, exact)
        if line is lines[-1] and len(lines) == 2:
            assert not exact.any()  # a shortest path enters no polygon


def test_a_path_ending_on_a_repeated_point_is_extended_along_its_last_proper_segment() -> None:
    ego = boxes([(0.0, 0.0, 0.0, *CAR, 10.0)])
    car = boxes([(20.0, 0.0, 0.0, *CAR, 4.0)])
    present = present_of(car, ego, 0.0, "aligned")
    blocking = leader(np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 0.0]]), present, car, 10.0, 30.0)
    assert blocking.gap_m == pytest.approx(15.0)


def test_the_leader_closing_speed_is_taken_along_the_path_where_it_is_met() -> None:
    # The ego at 10 m/s at the start of a quarter circle of radius 20 m; a car on the
    # circle 60 degrees on, driving along it at 10 m/s: heading 60 degrees off the ego's
    # but along the path where it is met: no closing. Standing: closing at the full 10.
    angles = np.radians(np.linspace(-90.0, 0.0, 31))
    path = np.column_stack([20.0 * np.cos(angles), 20.0 + 20.0 * np.sin(angles)])
    ego = boxes([(0.0, 0.0, 0.0, *CAR, 10.0)])
    phi = math.radians(-30.0)
    where = (20.0 * math.cos(phi), 20.0 + 20.0 * math.sin(phi))
    for speed, expected in ((10.0, 0.0), (0.0, 10.0)):
        car = boxes([(*where, phi + math.pi / 2, *CAR, speed)])
        present = present_of(car, ego, 0.3, "aligned")
        blocking = leader(path, present, car, 10.0, 30.0)
        assert 10.0 < blocking.gap_m < 20.0 * math.radians(60.0)
        assert blocking.closing_mps == pytest.approx(expected, abs=0.6)


def _ego_box_on(line: LineString, arc: float, margin: float) -> Polygon:
    """The ego's box (grown by ``margin``) at ``arc`` along ``line``, heading along it."""
    p = line.interpolate(min(arc, line.length))
    q = line.interpolate(min(arc, line.length) - 1e-6)
    heading = math.atan2(p.y - q.y, p.x - q.x)
    return _box_polygon(p.x, p.y, heading, (EGO_LENGTH_M + margin) / 2, (EGO_WIDTH_M + margin) / 2)


def _expected_zone_start(
    path: np.ndarray, other_at, size: tuple[float, float], margin: float
) -> float:
    """The arc (to 1 mm) at which the ego's box on ``path`` first overlaps the union of the
    other's boxes over the forecast instants 0.25, 0.5, ..., 3 s (shapely's boxes)."""
    line = LineString(path)
    way = unary_union([
        _box_polygon(*other_at(t), (size[0] + margin) / 2, (size[1] + margin) / 2)
        for t in np.arange(1, 13) * 0.25
    ])  # fmt: skip
    def meets(arc: float) -> bool:
        return _ego_box_on(line, arc, margin).intersection(way).area > 1e-9

    coarse = [arc for arc in np.arange(0.001, line.length, 0.05) if meets(arc)]
    if not coarse:
        return math.inf
    for arc in np.arange(max(coarse[0] - 0.05, 0.001), coarse[0] + 0.001, 0.001):
        if meets(arc):
            return float(arc)
    return float(coarse[0])


def _expected_yield_gap(
    path: np.ndarray, other_at, size: tuple[float, float], margin: float, speed: float = 5.0
) -> float:
    """The arc (at ``speed``, 5 m/s the least assumed) of the last forecast instant before
    the ego's box on ``path`` overlaps the other's at ``other_at(t) -> (x, y, heading)``;
    shapely's boxes, the forecast instants 0.25, 0.5, ..., 3 s."""
    line = LineString(path)
    for i, t in enumerate(np.arange(1, 13) * 0.25):
        ego = _ego_box_on(line, speed * t, margin)
        other = _box_polygon(*other_at(t), (size[0] + margin) / 2, (size[1] + margin) / 2)
        if ego.intersection(other).area > 1e-9:
            return speed * (t - 0.25) if i > 0 else 0.0
    return math.inf


def _yield(world: FakeWorld, path, speed: SpeedSettings | None = None) -> Blocking:
    percept, _ = _pipeline(world)
    path = np.asarray(path, dtype=float)
    settings = speed or SpeedSettings()
    span = junction_span(path, percept, settings)
    return yield_point(world, percept, path, 0.6, settings, PredictionSettings(), span)


CROSSING = Way(((15.0, -60.0), (15.0, 60.0)))
STRAIGHT = np.array([[0.0, 0.0], [60.0, 0.0]])


def test_a_standing_ego_yields_to_a_car_crossing_just_ahead() -> None:
    # A car 22 m south of the ego's path driving north at 8 m/s crosses it at x = 15
    # after 2.75 s, when the ego (assumed at 5 m/s) would be about there.
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[(15.0, -22.0, math.pi / 2, *CAR, 8.0)], ways=(CROSSING,)
    )
    blocking = _yield(world, STRAIGHT)
    # They would meet (the ego's box overlaps the car's at one forecast instant) ...
    car_at = lambda t: (15.0, -22.0 + 8.0 * t, math.pi / 2)  # noqa: E731
    assert math.isfinite(_expected_yield_gap(STRAIGHT, car_at, CAR, 0.6))
    # ... so the ego stops where its box would first meet the car's way (at any instant),
    # found to zone_step_m.
    start = _expected_zone_start(STRAIGHT, car_at, CAR, 0.6)
    assert start - SpeedSettings().zone_step_m <= blocking.gap_m <= start
    assert blocking.closing_mps == 0.0


def test_a_car_that_has_passed_is_not_yielded_to() -> None:
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[(15.0, 8.0, math.pi / 2, *CAR, 8.0)], ways=(CROSSING,)
    )
    assert _yield(world, STRAIGHT) == Blocking()
    assert (
        _expected_yield_gap(STRAIGHT, lambda t: (15.0, 8.0 + 8.0 * t, math.pi / 2), CAR, 0.6)
        == math.inf
    )
    # One that clears the ego's lane at 0.5 s, 1.7 s before the ego (at 5 m/s) reaches the
    # crossing: farther apart than the default 1 s time gap, so not yielded to either.
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[(15.0, 0.1, math.pi / 2, *CAR, 8.0)], ways=(CROSSING,)
    )
    assert SpeedSettings().yield_time_gap_s == 1.0
    assert _yield(world, STRAIGHT) == Blocking()
    assert math.isfinite(_yield(world, STRAIGHT, SpeedSettings(yield_time_gap_s=2.0)).gap_m)


def test_a_crossing_conflict_too_close_to_stop_for_is_passed() -> None:
    # The same crossing, the ego at 15 m/s: the conflict at about 15 x 1.25 m is inside
    # its braking distance 15^2 / 10 = 22.5 m: it goes on.
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 15.0), others=[(15.0, -10.0, math.pi / 2, *CAR, 8.0)], ways=(CROSSING,)
    )
    assert _yield(world, STRAIGHT) == Blocking()
    # With a stronger brake (stopping in 15^2 / 40 = 5.6 m) it yields.
    blocking = _yield(world, STRAIGHT, SpeedSettings(max_decel_mps2=20.0))
    assert math.isfinite(blocking.gap_m)
    assert blocking.closing_mps == 15.0


def test_crossing_traffic_is_yielded_to_within_the_time_gap() -> None:
    # The standing ego (assumed at 5 m/s) has its box on the crossing's way (x = 15) from
    # about 2.2 s; the car (8 m/s north) has cleared the ego's lane by 1.5 s. They never
    # meet at one instant, but the ego would be where the car was 0.75 s before.
    car = (15.0, -7.9, math.pi / 2, *CAR, 8.0)
    world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), others=[car], ways=(CROSSING,))
    car_at = lambda t: (15.0, -7.9 + 8.0 * t, math.pi / 2)  # noqa: E731
    assert _expected_yield_gap(STRAIGHT, car_at, CAR, 0.6) == math.inf
    for gap_s, yields in ((0.0, False), (0.5, False), (1.0, True)):
        blocking = _yield(world, STRAIGHT, SpeedSettings(yield_time_gap_s=gap_s))
        assert math.isfinite(blocking.gap_m) == yields, gap_s


def test_the_stop_before_a_crossing_is_found_to_the_zone_step() -> None:
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[(15.0, -22.0, math.pi / 2, *CAR, 8.0)], ways=(CROSSING,)
    )
    car_at = lambda t: (15.0, -22.0 + 8.0 * t, math.pi / 2)  # noqa: E731
    start = _expected_zone_start(STRAIGHT, car_at, CAR, 0.6)
    for step in (1.0, 0.3, 0.01):
        gap = _yield(world, STRAIGHT, SpeedSettings(zone_step_m=step)).gap_m
        assert start - step <= gap <= start


def test_an_ego_braking_to_the_zone_keeps_its_stop_within_half_the_margin() -> None:
    # At 5 m/s the ego stops in 2.5 m at 5 m/s^2. Placed so that the zone begins 0.25 m
    # short of that (within half the 0.6 m margin), it still stops for a car timed to meet
    # it on the crossing; 0.4 m short, it cannot, and goes on.
    for short, yields in ((0.25, True), (0.4, False)):
        x0 = 10.0
        y0 = -8.0 * (15.0 - x0) / 5.0  # at 8 m/s, on the crossing when the ego is
        car_at = lambda t, y0=y0: (15.0, y0 + 8.0 * t, math.pi / 2)  # noqa: E731
        path = np.array([[0.0, 0.0], [60.0, 0.0]])
        start = _expected_zone_start(path, car_at, CAR, 0.6)
        x0 = start - (2.5 - short)
        path = np.array([[x0, 0.0], [x0 + 60.0, 0.0]])
        y0 = -8.0 * (15.0 - x0) / 5.0
        world = FakeWorld(
            ego=(x0, 0.0, 0.0, 5.0), others=[(15.0, y0, math.pi / 2, *CAR, 8.0)],
            ways=(CROSSING,),
        )
        assert math.isfinite(_expected_yield_gap(path, lambda t, y0=y0: (15.0, y0 + 8.0 * t,
                                                 math.pi / 2), CAR, 0.6))  # fmt: skip
        blocking = _yield(world, path, SpeedSettings(zone_step_m=0.01))
        assert math.isfinite(blocking.gap_m) == yields, short
        if yields:
            assert 2.5 - short - 0.01 <= blocking.gap_m <= 2.5 - short


CUT_IN = np.array([[0.0, 0.0], [20.0, 4.0], [60.0, 4.0]])  # from lane 0 into lane 1


@pytest.mark.parametrize(
    ("x", "beside"), [(-3.0, True), (4.9, True), (-14.9, True), (5.5, False), (-15.5, False)]
)
@pytest.mark.parametrize("ego_speed", [0.0, 12.0])
def test_a_car_beside_is_yielded_to_when_the_path_cuts_into_its_lane(
    x: float, beside: bool, ego_speed: float
) -> None:
    # A car in the next lane (4 m to the side), at the speed that brings it abreast of
    # where the ego, 12 m along a path cutting into that lane, would be. Beside means from
    # 15 m behind to 5 m ahead. Keeping the lane never yields to it; cutting into its lane
    # does, if beside (ahead of that it is a leader, for the leader search), and at 12 m/s
    # also where the conflict lies within the braking distance (14.4 m): braking lets it by.
    line = LineString(CUT_IN)
    meet = line.interpolate(12.0)
    car_speed = (meet.x - x) / (12.0 / max(ego_speed, 5.0))
    car = (x, 4.0, 0.0, *CAR, car_speed)
    world = FakeWorld(ego=(0.0, 0.0, 0.0, ego_speed), others=[car])
    assert _yield(world, STRAIGHT) == Blocking()
    blocking = _yield(world, CUT_IN)
    expected = _expected_yield_gap(
        CUT_IN, lambda t: (x + car_speed * t, 4.0, 0.0), CAR, 0.6, max(ego_speed, 5.0)
    )
    assert math.isfinite(expected)  # the boxes would overlap
    if not beside:
        assert blocking == Blocking()
        return
    assert blocking.gap_m == pytest.approx(expected)
    assert blocking.closing_mps == ego_speed
    if ego_speed > 0:
        assert expected < ego_speed**2 / (2 * SpeedSettings().max_decel_mps2)


def test_a_car_in_the_same_lane_or_standing_is_no_traffic_to_yield_to() -> None:
    for car in ((-3.0, 1.0, 0.0, *CAR, 5.0), (-3.0, 4.0, 0.0, *CAR, 0.2)):  # 1 m aside; standing
        world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), others=[car])
        assert _yield(world, CUT_IN) == Blocking()


# A car driving north at 8 m/s, 20 m south of the ego's path, on a way that forks 10 m
# on: east (away), or straight on north across the ego's path. And one on a road
# alongside to the right (y = -8) that forks 10 m on: straight on, or turning off into
# the ego's lane.
AWAY = Way(((15.0, -10.0), (60.0, -10.0)))
ACROSS = Way(((15.0, -10.0), (15.0, 40.0)))
ON = Way(((5.0, -8.0), (80.0, -8.0)))
INTO = Way(((5.0, -8.0), (20.0, 0.0), (80.0, 0.0)))


@pytest.mark.parametrize(
    ("car", "trunk", "safe", "conflict"),
    [
        ((15.0, -20.0, math.pi / 2, *CAR, 8.0), ((15.0, -40.0), (15.0, -10.0)), AWAY, ACROSS),
        ((-5.0, -8.0, 0.0, *CAR, 8.0), ((-40.0, -8.0), (5.0, -8.0)), ON, INTO),
    ],
    ids=["crossing, straight on conflicts", "alongside, turning off conflicts"],
)
def test_the_ego_yields_when_any_branch_conflicts(car, trunk, safe: Way, conflict: Way) -> None:
    gaps = {}
    for name, branches in (
        ("safe", (safe,)),
        ("conflict", (conflict,)),
        ("both", (safe, conflict)),
        ("reversed", (conflict, safe)),
    ):
        world = FakeWorld(ego=(0.0, 0.0, 0.0, 0.0), others=[car], ways=(Way(trunk, branches),))
        gaps[name] = _yield(world, STRAIGHT).gap_m
    assert gaps["safe"] == math.inf
    assert math.isfinite(gaps["conflict"])
    assert gaps["both"] == gaps["reversed"] == gaps["conflict"]
    # The conflict as shapely sees it, with the car driven along the branch by hand.
    line = LineString([trunk[0], *conflict.points])
    start = line.project(Point(car[:2]))

    def along(t: float) -> tuple[float, float, float]:
        p, q = line.interpolate(start + 8.0 * t), line.interpolate(start + 8.0 * t - 1e-6)
        return p.x, p.y, math.atan2(p.y - q.y, p.x - q.x)

    meet = _expected_yield_gap(STRAIGHT, along, CAR, 0.6)
    assert math.isfinite(meet)
    if car[2] == 0.0:  # alongside: the stop is where the two would meet
        assert gaps["conflict"] == pytest.approx(meet)
    else:  # crossing: before where the ego's box first meets the car's way, to zone_step_m
        zone = _expected_zone_start(STRAIGHT, along, CAR, 0.6)
        assert zone - SpeedSettings().zone_step_m <= gaps["conflict"] <= zone


def test_the_desired_speed_is_held_to_a_corner_of_the_path() -> None:
    # A path turning 40 degrees after 10 m: the circle through the start, the corner and
    # the next vertex has R = |ac| / (2 sin 140 deg); the corner's arc starts at the ego.
    world = FakeWorld()
    turn = math.radians(40.0)
    path = np.array(
        [[0.0, 4.0], [10.0, 4.0], [10.0 + 10.0 * math.cos(turn), 4.0 + 10.0 * math.sin(turn)]]
    )
    chord = float(np.hypot(*(path[2] - path[0])))
    radius = chord / (2.0 * math.sin(math.pi - turn))
    s = SpeedSettings()
    assert radius == pytest.approx(14.619, abs=1e-3)
    assert desired_speed(world, 10.0, path, s) == pytest.approx(math.sqrt(4.0 * radius))
    assert desired_speed(
        world, 10.0, path, SpeedSettings(max_lateral_accel_mps2=1.0)
    ) == pytest.approx(math.sqrt(radius))
    # A straight path and no path: the target speed; a hairpin: the least curve speed.
    assert desired_speed(world, 10.0, np.array([[0.0, 4.0], [30.0, 4.0], [60.0, 4.0]]), s) == 25.0
    assert desired_speed(world, 10.0, None, s) == 25.0
    hairpin = np.array([[0.0, 4.0], [0.1, 4.0], [0.1, 4.1]])  # R = 0.07 m
    assert desired_speed(world, 10.0, hairpin, s) == s.min_curve_speed_mps
    # Zero-length segments do not make corners.
    repeated = np.array([[0.0, 4.0], [0.0, 4.0], [30.0, 4.0], [30.0, 4.0], [60.0, 4.0]])
    assert desired_speed(world, 10.0, repeated, s) == 25.0


def test_with_no_path_the_ego_brakes_at_least_the_no_path_deceleration() -> None:
    s = SpeedSettings()
    assert acceleration(0.0, Blocking(), 25.0, s, found=True) == s.max_accel_mps2  # free road
    assert acceleration(0.0, Blocking(), 25.0, s, found=False) == -s.no_path_decel_mps2
    assert (
        acceleration(20.0, Blocking(), 25.0, SpeedSettings(no_path_decel_mps2=2.5), found=False)
        == -2.5
    )
    close = Blocking(gap_m=3.0, closing_mps=10.0)
    assert acceleration(10.0, close, 25.0, s, found=False) == -s.max_decel_mps2  # IDM's harder
    assert acceleration(10.0, close, 25.0, s, found=True) == -s.max_decel_mps2
    # IDM by hand: v = 10, v0 = 25, gap 40, closing 2: s* = 5 + 10 (1.5 + 2 / (2 sqrt 15)).
    star = 5.0 + 10.0 * (1.5 + 2.0 / (2.0 * math.sqrt(15.0)))
    idm = 3.0 * (1.0 - (10.0 / 25.0) ** 4 - (star / 40.0) ** 2)
    assert acceleration(10.0, Blocking(40.0, 2.0), 25.0, s, found=True) == pytest.approx(idm)
    assert acceleration(10.0, Blocking(40.0, 2.0), 25.0, s, found=False) == pytest.approx(
        min(idm, -1.0)
    )


# --- 8. the agent ----------------------------------------------------------------------------


def _normalised(accel: float) -> float:
    return 2.0 * (accel + 5.0) / 10.0 - 1.0


def test_on_an_open_road_the_agent_drives_straight_to_its_lane_target() -> None:
    agent = PlanningAgent()
    world = FakeWorld(ego=(0.0, 4.0, 0.0, 10.0))
    action = agent.act(world)
    assert action.dtype == np.float32
    assert action.shape == (2,)
    assert ((action >= -1) & (action <= 1)).all()
    report = agent.last
    assert report.status == "found"
    assert report.path_found
    assert report.straight
    assert report.n_plans == 1
    assert report.path_length_m == 60.0
    np.testing.assert_array_equal(report.target, [60.0, 4.0])
    np.testing.assert_array_equal(report.path[0], [0.0, 4.0])
    np.testing.assert_array_equal(report.path[-1], [60.0, 4.0])
    assert report.obstacles_total == 0
    assert action[1] == 0.0  # no steering
    # IDM on a free road at 10 of 25 m/s: 3 (1 - 0.4^4) m/s^2, of the range (-5, 5).
    assert action[0] == pytest.approx(_normalised(3.0 * (1.0 - 0.4**4)), abs=1e-6)
    assert report.slowed_for == ""
    assert report.gap_m == math.inf
    assert report.desired_speed_mps == SpeedSettings().target_speed_mps
    assert report.accel_mps2 == pytest.approx(3.0 * (1.0 - 0.4**4))


def test_a_stalled_car_ahead_is_planned_around_in_another_lane() -> None:
    agent = PlanningAgent()
    world = FakeWorld(ego=(0.0, 4.0, 0.0, 10.0), others=[stalled(20.0, 1)])
    action = agent.act(world)
    report = agent.last
    assert report.status == "found"
    assert not report.straight
    assert report.target is not None
    assert report.target[1] in (0.0, 8.0)  # a neighbour lane's centre
    assert report.target[0] == 60.0
    straight = float(np.hypot(*(report.target - report.start)))
    assert report.path_length_m > straight
    # Steering towards the chosen side: right (negative) to y = 0, left to y = 8.
    assert math.copysign(1.0, float(action[1])) == (1.0 if report.target[1] > 4.0 else -1.0)
    assert report.obstacles_total == 1
    assert report.considered_indices.tolist() == [0]


def test_the_reported_path_repeats_no_vertex_when_the_plan_starts_at_the_ego() -> None:
    agent = PlanningAgent()
    agent.act(FakeWorld(ego=(0.0, 4.0, 0.0, 10.0)))
    path = agent.last.path
    assert (np.hypot(*np.diff(path, axis=0).T) > 0).all()


def test_with_every_lane_blocked_the_agent_reports_no_path_and_brakes() -> None:
    # Standing cars 2 m ahead (bumper to bumper) in every lane: less than min_free_m free
    # in the own lane, less than min_horizon_m in the others.
    agent = PlanningAgent()
    world = FakeWorld(ego=(0.0, 4.0, 0.0, 10.0), others=[stalled(7.0, k) for k in range(3)])
    action = agent.act(world)
    report = agent.last
    assert not report.path_found
    assert report.status == "no_free_target"
    assert report.path_length_m == math.inf
    assert report.target is None
    assert action[0] <= _normalised(-SpeedSettings().no_path_decel_mps2) + 1e-6
    assert action[0] == -1.0  # the car 2 m ahead at 10 m/s: the hardest braking
    assert report.slowed_for == "leader"
    assert 0.0 <= report.gap_m <= 2.0  # bumper to bumper, less the margins
    assert report.accel_mps2 == -SpeedSettings().max_decel_mps2
    assert abs(float(action[1])) < 1e-6  # keeping the lane
    # Also with nothing in the way but no target (a horizon past the road's end): braking.
    far = PlanningAgent(AgentSettings(targets=TargetSettings(min_horizon_m=1.0)))
    world = FakeWorld(ego=(0.0, 4.0, 0.0, 10.0), x_range=(-200.0, 0.0))
    action = far.act(world)
    assert not far.last.path_found
    assert action[0] <= _normalised(-SpeedSettings().no_path_decel_mps2) + 1e-6


def test_a_standing_ego_with_no_path_does_not_reverse() -> None:
    agent = PlanningAgent()
    action = agent.act(
        FakeWorld(ego=(0.0, 4.0, 0.0, 0.0), others=[stalled(7.0, k) for k in range(3)])
    )
    assert not agent.last.path_found
    assert action[0] == pytest.approx(_normalised(0.0))  # no_reverse: no braking below 0 m/s


def test_the_agent_rejects_what_is_no_world() -> None:
    with pytest.raises(TypeError, match="World"):
        PlanningAgent().act(object())


def _closed_loop(method: str, steps: int = 30):
    world = FakeWorld(
        ego=(0.0, 4.0, 0.0, 12.0),
        others=[
            stalled(45.0, 1),
            (15.0, 0.0, 0.0, *CAR, 9.0),
            (-15.0, 8.0, 0.0, *CAR, 16.0),
            stalled(90.0, 0),
        ],
    )
    agent = PlanningAgent(AgentSettings(planning=PlanningSettings(method=method)))
    actions, lengths, states = [], [], []
    for _ in range(steps):
        action = agent.act(world)
        actions.append(action)
        lengths.append(agent.last.path_length_m)
        world.step(action)
        states.append(world.state)
    return np.array(actions), np.array(lengths), states, agent


def test_esovg_and_vg_agents_act_alike_in_a_closed_loop() -> None:
    esovg, esovg_lengths, esovg_states, _ = _closed_loop("esovg")
    vg, vg_lengths, vg_states, agent = _closed_loop("vg")
    np.testing.assert_array_equal(esovg, vg)
    np.testing.assert_allclose(esovg_lengths, vg_lengths, rtol=1e-9)
    assert esovg_states == vg_states
    # 2 s on: it went on (first yielding to the car overtaking in lane 2, which it had
    # headed for, then behind the stalled car), on the road, always with a path.
    assert esovg_states[-1].x_m > 15.0
    assert all(-0.2 <= s.y_m <= 8.2 for s in esovg_states)
    assert np.isfinite(esovg_lengths).all()
    assert agent.last.path_found


# --- 9. import hygiene -----------------------------------------------------------------------


def test_the_driving_stages_import_without_highway_env() -> None:
    # esovg_drive registers its gymnasium ids on import when gymnasium is installed (names
    # only); highway-env is never imported, nor the environments' module.
    code = (
        "import importlib.util, sys\n"
        "import esovg_drive.driving\n"
        "has_gym = importlib.util.find_spec('gymnasium') is not None\n"
        "assert 'highway_env' not in sys.modules\n"
        "assert 'esovg_drive.sim.envs' not in sys.modules\n"
        "assert ('gymnasium' in sys.modules) == has_gym, sorted(sys.modules)\n"
        "print(has_gym)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() in ("True", "False")


def test_the_driving_stages_import_with_neither_gymnasium_nor_highway_env() -> None:
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None\n"  # an import of either now fails
        "sys.modules['highway_env'] = None\n"
        "import esovg_drive.driving\n"
        "from esovg_drive.driving import PlanningAgent\n"
        "print(type(PlanningAgent()).__name__)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "PlanningAgent"


def test_this_file_imports_no_simulator() -> None:
    tree = ast.parse(Path(__file__).read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not {m for m in names if m.split(".")[0] in ("gymnasium", "highway_env")}
    assert not {m for m in names if m.startswith("esovg_drive.sim")}


def test_the_settings_reference_in_the_docs_is_the_settings() -> None:
    # docs/agent.md's table is generated from the dataclasses: a new or changed setting
    # must regenerate it (the defaults are written in one place only).
    from esovg_drive.driving.settings import markdown_table

    docs = Path(__file__).resolve().parents[1] / "docs" / "agent.md"
    table = markdown_table()
    assert table in docs.read_text(encoding="utf-8")
    for stage, cls in STAGES.items():
        for item in fields(cls):
            assert f"`{stage}.{item.name}`" in table


def test_the_ego_stops_before_the_way_of_crossing_traffic_not_where_it_would_be_hit() -> None:
    # A slow car (3 m/s) crossing at x = 15 from 12.5 m south reaches the ego's lane at
    # about 3 s, when the ego (at 5 m/s assumed) would have its front across the car's way
    # for half a second already: the stop is before that way, not where the two would meet.
    car_at = lambda t: (15.0, -12.5 + 3.0 * t, math.pi / 2)  # noqa: E731
    world = FakeWorld(
        ego=(0.0, 0.0, 0.0, 0.0), others=[(15.0, -12.5, math.pi / 2, *CAR, 3.0)], ways=(CROSSING,)
    )
    blocking = _yield(world, STRAIGHT)
    meet = _expected_yield_gap(STRAIGHT, car_at, CAR, 0.6)
    zone = _expected_zone_start(STRAIGHT, car_at, CAR, 0.6)
    assert math.isfinite(meet) and zone < meet  # the case this test is about
    assert zone - SpeedSettings().zone_step_m <= blocking.gap_m <= zone
