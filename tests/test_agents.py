"""The agents (``esovg_drive.agents``) driving the registered environments of highway-env."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
import shapely
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle
from shapely.geometry import LineString, Point

import esovg_drive  # noqa: F401  (registers the ids)
from esovg_drive.agents import (
    BESIDE_AHEAD_M,
    BESIDE_BEHIND_M,
    BESIDE_MIN_OFFSET_M,
    CLIP_MIN_VERTICES,
    NO_PATH_DECEL_MPS2,
    IdmAgent,
    PlanningAgent,
    _action_scale,
    make_agent,
)
from esovg_drive.planner import PlanStatus
from esovg_drive.presets import load_agent_preset
from esovg_drive.sim import ENV_IDS

HIGHWAY = "esovg_drive/Highway-v0"
SMALL = {HIGHWAY: {"vehicles_count": 15}}


def make(env_id: str, **config):
    return gym.make(env_id, config={**SMALL.get(env_id, {}), **config})


def planning_agent(name: str = "esovg") -> PlanningAgent:
    agent = make_agent(load_agent_preset(name))
    assert isinstance(agent, PlanningAgent)
    return agent


def crosses_interior(path: np.ndarray, polygon) -> bool:
    keep = np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]
    path = path[keep]
    geom = LineString(path) if len(path) > 1 else Point(path[0])
    return bool(geom.relate_pattern(polygon, "T********"))


def check_report(agent: PlanningAgent, centre: np.ndarray) -> None:
    """The step report's path starts at the ego and, once out of any polygon that covers
    the ego already, enters no C-space polygon's interior."""
    report = agent.last
    assert report is not None
    assert report.obstacles_total == len(report.polygons)
    if not report.path_found:
        return
    path = np.asarray(report.path)
    assert path.ndim == 2
    assert path.shape[1] == 2
    np.testing.assert_array_equal(path[0], centre)
    assert np.isfinite(report.path_length_m)
    polygons = np.asarray(report.polygons, dtype=object)
    if len(polygons) == 0:
        return
    covering = shapely.contains_xy(polygons, centre[0], centre[1])
    # an ego inside a polygon's margin first leaves it: check the path from there on
    planned = path[1:] if covering.any() else path
    for k, polygon in enumerate(report.polygons):
        assert not crosses_interior(planned, polygon), f"path enters C-space polygon {k}"


# --- the planning agent drives every environment ------------------------------------------------


@pytest.mark.parametrize("footprint", ["aligned", "exact"])
@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_planning_agent_drives_40_steps(env_id: str, footprint: str) -> None:
    env = make(env_id)
    agent = planning_agent()
    agent.planner = dataclasses.replace(agent.planner, footprint=footprint)
    env.reset(seed=0)
    agent.reset(env)
    u = env.unwrapped
    n_found = 0
    for _ in range(40):
        centre = np.array(u.vehicle.position, dtype=float)
        action = agent.act(env)
        assert isinstance(action, np.ndarray)
        assert action.dtype == np.float32
        assert action.shape == (2,)
        assert np.all(np.abs(action) <= 1.0)
        assert env.action_space.contains(action)
        check_report(agent, centre)
        n_found += agent.last.path_found
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert n_found > 0
    env.close()


def test_first_step_on_an_open_road_plans_a_path_from_the_ego() -> None:
    env = make(HIGHWAY)
    agent = planning_agent()
    env.reset(seed=1)
    agent.reset(env)
    centre = np.array(env.unwrapped.vehicle.position, dtype=float)
    agent.act(env)
    report = agent.last
    assert report.path_found
    assert report.status == "found"
    np.testing.assert_array_equal(report.path[0], centre)
    # its length is the path's polyline length, at least the straight line to its end
    path = np.asarray(report.path)
    length = float(np.sum(np.hypot(*np.diff(path, axis=0).T)))
    assert report.path_length_m == pytest.approx(length, rel=1e-9)
    assert length >= float(np.hypot(*(path[-1] - path[0]))) - 1e-9
    assert report.region is not None
    assert report.region.buffer(1e-6).covers(LineString(path))
    check_report(agent, centre)
    env.close()


def closed_loop(name: str, seed: int, steps: int) -> tuple[np.ndarray, list, list]:
    """Ego states ``(x, y, heading, speed)`` after each step, the paths planned and the
    (considered, total) obstacle counts, in dense traffic."""
    env = make(HIGHWAY, vehicles_count=20, vehicles_density=2.0)
    agent = planning_agent(name)
    env.reset(seed=seed)
    agent.reset(env)
    u = env.unwrapped
    rows, paths, counts = [], [], []
    for _ in range(steps):
        action = agent.act(env)
        paths.append(np.asarray(agent.last.path).copy())
        counts.append((agent.last.obstacles_considered, agent.last.obstacles_total))
        _, _, terminated, truncated, _ = env.step(action)
        v = u.vehicle
        rows.append([v.position[0], v.position[1], v.heading, v.speed])
        if terminated or truncated:
            break
    env.close()
    return np.array(rows), paths, counts


def test_esovg_and_vg_agents_drive_the_same_trajectory() -> None:
    # Both planners return the exact shortest path, so the closed loops cannot drift apart.
    assert load_agent_preset("vg").planner.method == "vg"
    assert load_agent_preset("esovg").planner.method == "esovg"
    esovg, esovg_paths, esovg_counts = closed_loop("esovg", seed=1, steps=60)
    vg, vg_paths, vg_counts = closed_loop("vg", seed=1, steps=60)
    assert len(esovg) == len(vg) > 10
    np.testing.assert_array_equal(esovg, vg)
    for a, b in zip(esovg_paths, vg_paths, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.ptp(esovg[:, 0]) > 10.0  # it did drive
    # not a vacuous comparison: some paths bend around a car, and ESOVG left obstacles out
    assert sum(len(p) > 2 for p in esovg_paths) >= 1
    assert any(c < t for c, t in esovg_counts)
    assert all(c == t for c, t in vg_counts)


# --- the IDM baseline ---------------------------------------------------------------------------


def test_idm_agent_replaces_the_ego_and_drives() -> None:
    env = make(HIGHWAY, vehicles_count=10)
    agent = make_agent(load_agent_preset("idm"))
    assert isinstance(agent, IdmAgent)
    env.reset(seed=2)
    u = env.unwrapped
    old = u.vehicle
    state = (old.position.copy(), old.heading, old.speed)
    agent.reset(env)
    ego = u.vehicle
    assert isinstance(ego, IDMVehicle)
    assert ego is not old
    assert old not in u.road.vehicles
    assert u.road.vehicles.count(ego) == 1
    assert u.controlled_vehicles == [ego]
    np.testing.assert_array_equal(ego.position, state[0])
    assert (ego.heading, ego.speed) == (state[1], state[2])
    assert ego.target_speed == load_agent_preset("idm").controller.target_speed_mps
    start = ego.position.copy()
    for _ in range(30):
        action = agent.act(env)
        np.testing.assert_array_equal(action, np.zeros(2, np.float32))
        assert agent.last.status == "idm"
        _, _, terminated, truncated, _ = env.step(action)
        assert u.vehicle is ego
        if terminated or truncated:
            break
    assert ego.position[0] - start[0] > 10.0  # IDM drove it down the road
    env.close()


# --- hard cases ---------------------------------------------------------------------------------


def empty_highway(seed: int = 0):
    """A highway whose only vehicle is the ego, in lane ``("0", "1", 1)`` at 25 m/s."""
    env = make(HIGHWAY, vehicles_count=3)
    env.reset(seed=seed)
    u = env.unwrapped
    lane = u.road.network.get_lane(("0", "1", 1))
    ego = u.vehicle
    ego.position = np.asarray(lane.position(300.0, 0.0), dtype=float)
    ego.heading = 0.0
    ego.speed = 25.0
    ego.on_state_update()
    u.road.vehicles[:] = [ego]
    return env, u


def add_vehicle(u, x: float, y: float, speed: float = 0.0) -> Vehicle:
    v = Vehicle(u.road, np.array([x, y], dtype=float), heading=0.0, speed=speed)
    u.road.vehicles.append(v)
    return v


def test_a_vehicle_on_top_of_the_ego_does_not_break_the_agent() -> None:
    env, u = empty_highway()
    centre = np.array(u.vehicle.position, dtype=float)
    add_vehicle(u, *centre, speed=25.0)
    agent = planning_agent()
    agent.reset(env)
    action = agent.act(env)
    assert np.all(np.abs(action) <= 1.0)
    report = agent.last
    covering = [p for p in report.polygons if p.contains(Point(centre))]
    if report.n_dropped == 0:
        # the fallback: the polygon is kept and the path first leaves it
        assert len(covering) == 1
        assert report.path_found
        path = np.asarray(report.path)
        np.testing.assert_array_equal(path[0], centre)
        assert not covering[0].contains(Point(path[1]))
        assert covering[0].exterior.distance(Point(path[1])) < 0.1
    else:
        assert report.n_dropped == 1
        assert covering == []
    check_report(agent, centre)
    env.close()


def test_a_covering_polygon_with_no_way_out_is_dropped_and_counted() -> None:
    # ego in the outer lane 0, the other car 0.5 m to the inner side of it: the nearest way
    # out of its C-space is across the road edge, outside the region.
    env, u = empty_highway()
    lane0 = u.road.network.get_lane(("0", "1", 0))
    ego = u.vehicle
    ego.position = np.asarray(lane0.position(300.0, 0.0), dtype=float)
    ego.on_state_update()
    inward = np.asarray(lane0.position(300.0, 0.5), dtype=float)
    add_vehicle(u, *inward, speed=25.0)
    agent = planning_agent()
    agent.reset(env)
    centre = np.array(ego.position, dtype=float)
    action = agent.act(env)
    assert np.all(np.abs(action) <= 1.0)
    report = agent.last
    assert report.n_dropped == 1
    assert not any(p.contains(Point(centre)) for p in report.polygons)
    check_report(agent, centre)
    env.close()


def test_a_swept_polygon_over_the_ego_falls_back_to_the_present_one() -> None:
    # a faster car 9 m behind in the ego's lane: swept 1 s ahead it covers the ego's centre,
    # at present it does not, so the present polygon is planned around.
    env, u = empty_highway()
    centre = np.array(u.vehicle.position, dtype=float)
    add_vehicle(u, centre[0] - 9.0, centre[1], speed=40.0)
    agent = planning_agent()
    agent.reset(env)
    agent.act(env)
    report = agent.last
    assert report.n_dropped == 0
    assert len(report.polygons) == 1
    (polygon,) = report.polygons
    assert not polygon.contains(Point(centre))
    assert polygon.bounds[2] < centre[0]  # the present polygon ends behind the ego
    check_report(agent, centre)
    env.close()


def test_a_wall_of_stopped_cars_makes_the_agent_brake_short_of_it() -> None:
    # Every lane blocked 45 m ahead: no path leads past the wall. The ego's own lane still
    # gives a target short of it (the ego follows what is ahead), and the agent brakes.
    env, u = empty_highway()
    ego = u.vehicle
    x_wall = ego.position[0] + 45.0
    for lane in u.road.network.graph["0"]["1"]:
        s, _ = lane.local_coordinates(np.array([x_wall, 0.0]))
        add_vehicle(u, *lane.position(s, 0.0), speed=0.0)
    agent = planning_agent()
    agent.reset(env)
    action = agent.act(env)
    for _ in range(10):
        report = agent.last
        # Any target lies before the wall's cars (5 m long): no path goes through it.
        assert report.target is None or report.target[0] < x_wall - 2.5
        assert report.path_found == (report.status == "found")
        assert action[0] < 0.0 or ego.speed < 1e-6  # braking
        _, _, terminated, _, _ = env.step(action)
        assert not terminated
        action = agent.act(env)
    env.close()


def test_a_car_cutting_into_the_ego_lane_close_ahead_is_no_leader_to_follow() -> None:
    # A slower car two lanes over, 20 m ahead, heading 20 degrees into the ego's lane: its
    # polygon swept 1 s ahead crosses the ego's lane within min_horizon_m, its present one
    # does not. It is no leader (IDM would not see it on the path yet), so the ego's lane
    # is no candidate; with a car abreast in the lane to the right, nor is any other: the
    # agent brakes.
    env, u = empty_highway()
    ego = u.vehicle
    x, y = (float(c) for c in ego.position)
    car = add_vehicle(u, x + 20.0, y + 8.0, speed=15.0)
    car.heading = -0.35
    add_vehicle(u, x, y - 4.0, speed=float(ego.speed))
    agent = planning_agent()
    agent.reset(env)
    action = agent.act(env)
    report = agent.last
    swept = report.polygons[0]
    # across the ego's lane, between MIN_FREE_M and min_horizon_m ahead
    assert swept.intersects(LineString([(x + 4.0, y), (x + 15.0, y)]))
    assert not swept.intersects(LineString([(x, y), (x + 4.0, y)]))
    assert report.target is None
    assert action[0] < 0.0
    env.close()


def test_a_close_leader_with_the_other_lanes_blocked_is_followed() -> None:
    # A car 12 m ahead in the ego's lane (less than min_horizon_m free) and cars abreast
    # in the other lanes: the ego's lane is still a target, short of the leader.
    env, u = empty_highway()
    ego = u.vehicle
    x, y = (float(c) for c in ego.position)
    add_vehicle(u, x + 12.0, y, speed=float(ego.speed))
    for lane in u.road.network.graph["0"]["1"]:
        s, lateral = lane.local_coordinates(np.array([x, y]))
        if abs(lateral) > 1.0:  # another lane: a car abreast blocks it
            add_vehicle(u, *lane.position(s, 0.0), speed=float(ego.speed))
    agent = planning_agent()
    agent.reset(env)
    agent.act(env)
    report = agent.last
    assert report.status == "found"
    assert report.target is not None
    assert x < report.target[0] < x + 12.0
    assert abs(report.target[1] - y) < 0.5  # in the ego's lane
    env.close()


def test_a_centre_off_the_planning_region_plans_from_just_inside_it() -> None:
    region = shapely.box(0.0, 0.0, 100.0, 4.0)
    outside = np.array([10.0, -0.3])
    start = PlanningAgent._into_region(outside, region)
    assert shapely.intersects_xy(region, *start)
    assert start == pytest.approx([10.0, 0.05])
    inside = np.array([10.0, 1.0])
    assert PlanningAgent._into_region(inside, region) is inside
    assert PlanningAgent._into_region(outside, None) is outside


def test_ellipse_polygon_contains_its_ellipse() -> None:
    from esovg_drive.agents import _ellipse_polygon

    a, b, string = np.array([1.0, 2.0]), np.array([31.0, -8.0]), 45.0
    polygon = _ellipse_polygon(a, b, string)
    theta = np.linspace(0, 2 * np.pi, 400)
    centre, half = 0.5 * (a + b), 0.5 * np.hypot(*(b - a))
    major, minor = string / 2, np.sqrt((string / 2) ** 2 - half**2)
    angle = np.arctan2(*(b - a)[::-1])
    x, y = major * np.cos(theta), minor * np.sin(theta)
    points = centre + np.column_stack(
        [np.cos(angle) * x - np.sin(angle) * y, np.sin(angle) * x + np.cos(angle) * y]
    )
    assert np.allclose(np.hypot(*(points - a).T) + np.hypot(*(points - b).T), string)
    assert shapely.covers(polygon, shapely.points(points)).all()
    assert polygon.area < 1.05 * np.pi * major * minor


def test_roundabout_plans_in_the_clipped_region_equal_plans_in_the_whole_region() -> None:
    from esovg_drive.planner import prepare

    env = gym.make("esovg_drive/Roundabout-v0")
    agent = planning_agent("esovg")
    env.reset(seed=2)
    agent.reset(env)
    compared = clipped = 0
    for _ in range(45):
        action = agent.act(env)
        report = agent.last
        if report.path_found and report.region is not None:
            whole = prepare(list(report.polygons), report.region, check=False)
            result = whole.plan(report.start, report.target, method="vg")
            assert result.found
            assert report.path_length_m == pytest.approx(result.length, abs=1e-9)
            compared += 1
            # steps where the agent plans in the clipped region first
            clipped += shapely.get_num_coordinates(report.region) > CLIP_MIN_VERTICES
        env.step(action)
    assert compared > 10
    assert clipped > 10
    env.close()


def test_forecast_follows_curved_lanes() -> None:
    env = gym.make("esovg_drive/Roundabout-v0")
    env.reset(seed=0)
    u = env.unwrapped
    scene = u.planning_scene()
    times = np.array([0.0, 0.5, 1.0])
    poses = u.forecast(np.arange(len(scene.others)), times)
    assert poses.shape == (len(scene.others), 3, 3)
    np.testing.assert_allclose(poses[:, 0, :2], scene.others.center, atol=1e-6)
    # Moving vehicles advance by about speed * t (along their lanes' arcs, so a chord
    # can be a little shorter).
    moved = np.hypot(*(poses[:, 2, :2] - poses[:, 0, :2]).T)
    speed = scene.others.speed
    fast = speed > 1.0
    assert fast.any()
    assert np.all(moved[fast] <= speed[fast] * 1.0 + 1e-6)
    assert np.all(moved[fast] >= 0.8 * speed[fast])
    env.close()


def test_forecast_on_straight_lanes_is_highway_envs_prediction_exactly() -> None:
    # Route-less vehicles on straight lanes take an array shortcut: it must compute what
    # highway-env's own prediction does, bit for bit (the agent's trajectories depend on it).
    env = gym.make("esovg_drive/Highway-v0")
    env.reset(seed=3)
    u = env.unwrapped
    times = np.arange(1, 13) * 0.25
    for _ in range(20):
        env.step(np.zeros(2, dtype=np.float32))
    others = [v for v in u.road.vehicles if v is not u.vehicle]
    poses = u.forecast(np.arange(len(others)), times)
    assert len(others) > 10
    for row, o in enumerate(others):
        positions, headings = o.predict_trajectory_constant_speed(times)
        np.testing.assert_array_equal(poses[row, :, :2], np.asarray(positions))
        np.testing.assert_array_equal(poses[row, :, 2], np.asarray(headings))
    env.close()


class _CrossingEnv:
    """A stand-in for the env's ``forecast``: one car crossing the ego's way (+x) at x = d,
    driving +y at 3 m/s from y = -6 m."""

    def __init__(self, d: float) -> None:
        self.d = d

    def forecast(self, indices, times):
        times = np.asarray(times, dtype=float)
        out = np.zeros((len(indices), len(times), 3))
        out[:, :, 0] = self.d
        out[:, :, 1] = -6.0 + 3.0 * times
        out[:, :, 2] = np.pi / 2
        return out


def _boxes(rows):
    from esovg_drive.cspace import Boxes

    a = np.asarray(rows, dtype=float)
    return Boxes(a[:, :2], a[:, 2], a[:, 3], a[:, 4], a[:, 5])


@pytest.mark.parametrize("d", [4.0, 6.0, 10.0])
def test_a_standing_ego_yields_to_a_car_crossing_just_ahead(d: float) -> None:
    agent = planning_agent("esovg")
    ego = _boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 0.0)])
    other = _boxes([(d, -6.0, np.pi / 2, 5.0, 2.0, 3.0)])
    path = np.array([[0.0, 0.0], [60.0, 0.0]])
    gap, closing = agent._crossing(_CrossingEnv(d), path, ego, other, np.array([0]), 0.0)
    assert math.isfinite(gap)
    # the ego's centre may travel at most until its box (grown by the margin) meets the car's
    assert 0.0 <= gap < d - 1.0 - 0.3
    assert closing == 0.0


def test_crossing_ignores_a_car_that_has_passed_and_one_driving_alongside() -> None:
    agent = planning_agent("esovg")
    ego = _boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 20.0)])
    path = np.array([[0.0, 0.0], [60.0, 0.0]])
    passed = _boxes([(30.0, 20.0, np.pi / 2, 5.0, 2.0, 3.0)])  # well past the ego's way
    env = _CrossingEnv(30.0)
    env.forecast = lambda idx, t: np.stack(  # type: ignore[method-assign]
        [np.full(len(t), 30.0), 20.0 + 3.0 * np.asarray(t), np.full(len(t), np.pi / 2)], -1
    )[None]
    assert agent._crossing(env, path, ego, passed, np.array([0]), 20.0) == (math.inf, 0.0)
    alongside = _boxes([(0.0, 4.0, 0.0, 5.0, 2.0, 20.0)])  # parallel: not crossing
    assert agent._crossing(env, path, ego, alongside, np.array([0]), 20.0) == (math.inf, 0.0)


class _LaneKeepingEnv:
    """A stand-in for the env's ``forecast``: every car keeps its heading and speed."""

    def __init__(self, boxes) -> None:
        self.boxes = boxes

    def forecast(self, indices, times):
        times = np.asarray(times, dtype=float)
        b = self.boxes
        out = np.zeros((len(indices), len(times), 3))
        for row, k in enumerate(np.asarray(indices, dtype=int)):
            direction = np.array([np.cos(b.heading[k]), np.sin(b.heading[k])])
            out[row, :, :2] = b.center[k] + b.speed[k] * times[:, None] * direction
            out[row, :, 2] = b.heading[k]
        return out


@pytest.mark.parametrize("behind", [0.0, 3.0, 10.0])
def test_a_car_beside_is_yielded_to_when_the_path_cuts_into_its_lane(behind: float) -> None:
    # The ego at 20 m/s; a car in the next lane (4 m to the side), abreast or a little
    # behind, at 22 m/s. A path into that lane meets it: the ego yields, though far too late
    # to stop before the conflict (the rule that lets crossing traffic be passed does not
    # apply beside: braking lets the car by). A path that keeps the lane does not meet it.
    agent = planning_agent("esovg")
    ego = _boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 20.0)])
    beside = _boxes([(-behind, 4.0, 0.0, 5.0, 2.0, 22.0)])
    env = _LaneKeepingEnv(beside)
    into = np.array([[0.0, 0.0], [12.0, 4.0], [60.0, 4.0]])
    gap, closing = agent._crossing(env, into, ego, beside, np.array([0]), 20.0)
    stopping = 20.0**2 / (2.0 * agent.speed.max_decel_mps2)
    assert 0.0 <= gap < stopping
    assert closing == 20.0
    keep = np.array([[0.0, 0.0], [60.0, 0.0]])
    assert agent._crossing(env, keep, ego, beside, np.array([0]), 20.0) == (math.inf, 0.0)


@pytest.mark.parametrize(
    ("x", "y", "speed"),
    [
        (BESIDE_AHEAD_M, 4.0, 15.0),  # just ahead, slower: the ego would run into it
        (-BESIDE_BEHIND_M, 4.0, 30.0),  # behind, faster: it would run into the ego
        (-2.0, BESIDE_MIN_OFFSET_M, 22.0),  # close to the side
    ],
)
def test_a_car_beside_is_one_within_the_thresholds_and_none_beyond(
    x: float, y: float, speed: float
) -> None:
    # The same conflicting car, with its position at a threshold (yielded to) and moved just
    # past it (left to the leader rule and the C-space: not yielded to here).
    agent = planning_agent("esovg")
    ego = _boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 20.0)])
    into = np.array([[0.0, 0.0], [12.0, 4.0], [60.0, 4.0]])
    past = {BESIDE_AHEAD_M: (x + 1e-6, y), -BESIDE_BEHIND_M: (x - 1e-6, y)}.get(
        x, (x, BESIDE_MIN_OFFSET_M - 1e-6)
    )
    for (cx, cy), yielded in (((x, y), True), (past, False)):
        car = _boxes([(cx, cy, 0.0, 5.0, 2.0, speed)])
        gap, _ = agent._crossing(_LaneKeepingEnv(car), into, ego, car, np.array([0]), 20.0)
        assert math.isfinite(gap) == yielded, (cx, cy)


@pytest.mark.parametrize(
    ("heading", "swept"), [(np.pi / 2, False), (-np.pi / 2, False), (0.3, True)]
)
def test_traffic_across_the_ego_way_is_not_swept(heading: float, swept: bool) -> None:
    # A car 30 m ahead two lanes over, crossing (90 degrees) or cutting in (17 degrees) at
    # 15 m/s: the one across the ego's way is planned around where it is (the yield predicts
    # its motion), the one cutting in is swept along its motion relative to the ego.
    areas = []
    for horizon in (1.0, 0.0):  # the default prediction horizon, and none
        env, u = empty_highway()
        ego = u.vehicle
        x, y = (float(c) for c in ego.position)
        car = add_vehicle(u, x + 30.0, y + 8.0, speed=15.0)
        car.heading = heading
        agent = planning_agent()
        agent.planner = dataclasses.replace(agent.planner, prediction_horizon_s=horizon)
        agent.reset(env)
        agent.act(env)
        (polygon,) = agent.last.polygons
        assert polygon.contains(Point(x + 30.0, y + 8.0))
        areas.append(polygon.area)
        env.close()
    assert (areas[0] > areas[1] + 1.0) == swept
    if not swept:
        assert areas[0] == pytest.approx(areas[1])


def _no_path_agent(monkeypatch) -> PlanningAgent:
    """A planning agent whose every plan fails (``no_path``)."""
    agent = planning_agent()
    original = agent._plan_to

    def failing(start, goal, polygons, region, full):
        result, spent, tried = original(start, goal, polygons, region, full)
        failed = dataclasses.replace(
            result, status=PlanStatus.NO_PATH, path=np.zeros((0, 2)), length=math.inf
        )
        return failed, spent, tried

    monkeypatch.setattr(agent, "_plan_to", failing)
    return agent


def test_with_no_path_the_agent_brakes_for_what_is_ahead_no_harder_than_it_needs(
    monkeypatch,
) -> None:
    # No path (forced): the agent always slows down, at least gently (NO_PATH_DECEL_MPS2),
    # as on an empty road and behind a car 55 m ahead pulling away at 30 m/s (IDM alone
    # would brake at 0.8 m/s^2), and as hard as IDM needs behind a car 40 m ahead at the
    # ego's 25 m/s (inside IDM's desired gap) and, harder still, a car standing 25 m ahead.
    decel = {}
    for case in ("moving", "far", "stopped", "empty"):
        env, u = empty_highway()
        ego = u.vehicle
        x, y = (float(c) for c in ego.position)
        if case == "moving":
            add_vehicle(u, x + 40.0, y, speed=float(ego.speed))
        elif case == "far":
            add_vehicle(u, x + 55.0, y, speed=30.0)
        elif case == "stopped":
            add_vehicle(u, x + 25.0, y, speed=0.0)
        agent = _no_path_agent(monkeypatch)
        agent.reset(env)
        action = agent.act(env)
        assert agent.last.status == "no_path"
        (a_lo, a_hi), _ = _action_scale(env)
        decel[case] = a_lo + (float(action[0]) + 1.0) * (a_hi - a_lo) / 2.0
        env.close()
    comfortable = agent.speed.comfortable_decel_mps2
    assert decel["empty"] == pytest.approx(-NO_PATH_DECEL_MPS2, abs=1e-5)
    assert decel["far"] == pytest.approx(-NO_PATH_DECEL_MPS2, abs=1e-5)
    assert -comfortable < decel["moving"] < -NO_PATH_DECEL_MPS2
    assert decel["stopped"] < decel["moving"]


def test_the_leader_closing_speed_is_taken_along_the_path_where_it_is_met() -> None:
    # The ego at 10 m/s at the start of a quarter circle of radius 20 m; a car on the
    # circle 60 degrees on, driving along it at 10 m/s. Its heading is 60 degrees off the
    # ego's, but along the path where it is met it drives as fast as the ego: no closing.
    # The same car standing still closes at the ego's full speed.
    from esovg_drive.cspace import cspace_obstacles

    agent = planning_agent("esovg")
    angles = np.radians(np.linspace(-90.0, 0.0, 31))
    path = np.column_stack([20.0 * np.cos(angles), 20.0 + 20.0 * np.sin(angles)])  # from (0, 0)
    ego = _boxes([(0.0, 0.0, 0.0, 5.0, 2.0, 10.0)])
    phi = np.radians(-30.0)
    where = (20.0 * np.cos(phi), 20.0 + 20.0 * np.sin(phi))
    for speed, expected in ((10.0, 0.0), (0.0, 10.0)):
        car = _boxes([(*where, phi + np.pi / 2, 5.0, 2.0, speed)])
        present = cspace_obstacles(car, ego, 0.3, 0.0, "aligned").present
        gap, closing = agent._leader(path, present, car, 10.0)
        assert 10.0 < gap < 20.0 * np.radians(60.0)
        assert closing == pytest.approx(expected, abs=0.6)


def test_alone_on_the_roundabout_the_ego_takes_its_exit_within_the_lateral_limit() -> None:
    # The route leaves the ring at its north exit. The ego must keep its route where the
    # exit leaves the outer lane (highway-env's nearest lane there is the ring), stay on
    # the single-lane exit, and hold curves, the ring's and the path's own corners into
    # the exit, to max_lateral_accel_mps2 (measured: speed times yaw rate).
    env = gym.make("esovg_drive/Roundabout-v0", config={"duration": 15})
    env.reset(seed=0)
    u = env.unwrapped
    u.road.vehicles = [u.vehicle]
    agent = planning_agent()
    agent.reset(env)
    headings, speeds, roads = [], [], []
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(agent.act(env))
        assert not info["offroad"]
        headings.append(float(u.vehicle.heading))
        speeds.append(float(u.vehicle.speed))
        roads.append(u.ego_lane_index()[:2])
        done = terminated or truncated
    env.close()
    assert truncated and not terminated
    assert ("nx", "nxs") in roads and roads[-1] == ("nxs", "nxr")
    assert ("nx", "ne") not in roads  # never on the ring past the exit
    yaw_rate = np.diff(np.unwrap(headings)) * u.config["simulation_frequency"]
    lateral = np.abs(np.asarray(speeds[1:]) * yaw_rate)
    limit = agent.controller.max_lateral_accel_mps2
    # The limit is set on the lane's centre line and the path's vertices; the path hugs
    # the inside of the ring a little tighter (measured: up to 4.4 m/s^2 for 4).
    assert lateral.max() <= 1.15 * limit


def test_a_corner_of_the_planned_path_lowers_the_desired_speed() -> None:
    # On a straight lane the lane allows the target speed; a path that turns 40 degrees
    # 10 m ahead (as into a roundabout's exit) holds the desired speed to the circle
    # through the corner and its neighbours, with braking room to where that arc begins.
    from esovg_drive.control import curve_speed_limit

    env, u = empty_highway()
    agent = planning_agent()
    agent.reset(env)
    speed = 20.0
    free = agent._speed_params(u, speed)
    assert free.target_speed_mps == agent.speed.target_speed_mps
    x, y = (float(c) for c in u.vehicle.position)
    turn = math.radians(40.0)
    path = np.array(
        [[x, y], [x + 10.0, y], [x + 10.0 + 10.0 * math.cos(turn), y + 10.0 * math.sin(turn)]]
    )
    held = agent._speed_params(u, speed, path).target_speed_mps
    a_lat = agent.controller.max_lateral_accel_mps2
    expected = curve_speed_limit(path, a_lat, agent.controller.comfortable_decel_mps2)
    assert held == pytest.approx(expected)
    # The circle through the three points: radius |c - a| / (2 sin 40 deg), no braking room.
    radius = float(np.hypot(*(path[2] - path[0]))) / (2.0 * math.sin(turn))
    assert held == pytest.approx(math.sqrt(a_lat * radius))
    assert held < 0.5 * agent.speed.target_speed_mps
    # A straight path changes nothing; zero-length segments are dropped.
    straight = np.array([[x, y], [x, y], [x + 30.0, y], [x + 60.0, y]])
    assert agent._speed_params(u, speed, straight).target_speed_mps == free.target_speed_mps
    env.close()
