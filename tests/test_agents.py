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
from esovg_drive.agents import IdmAgent, PlanningAgent, make_agent
from esovg_drive.driving.planning import Planner
from esovg_drive.driving.prediction import along_lanes
from esovg_drive.driving.settings import PlanningSettings, SpeedSettings
from esovg_drive.driving.speed import desired_speed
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
    base = planning_agent().settings
    perception = dataclasses.replace(base.perception, footprint=footprint)
    agent = PlanningAgent(dataclasses.replace(base, perception=perception))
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
    assert load_agent_preset("vg").settings.planning.method == "vg"
    assert load_agent_preset("esovg").settings.planning.method == "esovg"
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
    assert ego.target_speed == load_agent_preset("idm").settings.speed.target_speed_mps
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
            clipped += (
                shapely.get_num_coordinates(report.region) > PlanningSettings().clip_min_vertices
            )
        env.step(action)
    assert compared > 10
    assert clipped > 10
    env.close()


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
        base = planning_agent().settings
        prediction = dataclasses.replace(base.prediction, sweep_horizon_s=horizon)
        agent = PlanningAgent(dataclasses.replace(base, prediction=prediction))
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
    original = Planner.plan_to

    def failing(self, goal, choice):
        result = original(self, goal, choice)
        return dataclasses.replace(
            result, status=PlanStatus.NO_PATH, path=np.zeros((0, 2)), length=math.inf
        )

    monkeypatch.setattr(Planner, "plan_to", failing)
    return planning_agent()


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
        a_lo, a_hi = u.control_limits().accel_range
        decel[case] = a_lo + (float(action[0]) + 1.0) * (a_hi - a_lo) / 2.0
        env.close()
    comfortable = agent.settings.speed.comfortable_decel_mps2
    least = agent.settings.speed.no_path_decel_mps2
    assert decel["empty"] == pytest.approx(-least, abs=1e-5)
    assert decel["far"] == pytest.approx(-least, abs=1e-5)
    assert -comfortable < decel["moving"] < -least
    assert decel["stopped"] < decel["moving"]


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
    assert terminated and not truncated and info["success"]  # out by the exit: the goal
    assert ("nx", "nxs") in roads and roads[-1] == ("nxs", "nxr")
    assert ("nx", "ne") not in roads  # never on the ring past the exit
    yaw_rate = np.diff(np.unwrap(headings)) * u.config["simulation_frequency"]
    lateral = np.abs(np.asarray(speeds[1:]) * yaw_rate)
    limit = agent.settings.speed.max_lateral_accel_mps2
    # The limit is set on the lane's centre line and the path's vertices; the path hugs
    # the inside of the ring a little tighter (measured: up to 4.4 m/s^2 for 4).
    assert lateral.max() <= 1.15 * limit


def test_a_corner_of_the_planned_path_lowers_the_desired_speed() -> None:
    # On a straight lane the lane allows the target speed; a path that turns 40 degrees
    # 10 m ahead (as into a roundabout's exit) holds the desired speed to the circle
    # through the corner and its neighbours, with braking room to where that arc begins.
    from esovg_drive.control import curve_speed_limit

    env, u = empty_highway()
    settings = SpeedSettings()
    speed = 20.0
    free = desired_speed(u, speed, None, settings)
    assert free == settings.target_speed_mps
    x, y = (float(c) for c in u.vehicle.position)
    turn = math.radians(40.0)
    path = np.array(
        [[x, y], [x + 10.0, y], [x + 10.0 + 10.0 * math.cos(turn), y + 10.0 * math.sin(turn)]]
    )
    held = desired_speed(u, speed, path, settings)
    a_lat = settings.max_lateral_accel_mps2
    expected = curve_speed_limit(path, a_lat, settings.comfortable_decel_mps2)
    assert held == pytest.approx(expected)
    # The circle through the three points: radius |c - a| / (2 sin 40 deg), no braking room.
    radius = float(np.hypot(*(path[2] - path[0]))) / (2.0 * math.sin(turn))
    assert held == pytest.approx(math.sqrt(a_lat * radius))
    assert held < 0.5 * settings.target_speed_mps
    # A straight path changes nothing; zero-length segments are dropped.
    straight = np.array([[x, y], [x, y], [x + 30.0, y], [x + 60.0, y]])
    assert desired_speed(u, speed, straight, settings) == free
    env.close()


def test_lane_forecasts_follow_the_ring_and_cover_every_branch() -> None:
    # Seen from the map alone: each moving car on the roundabout advances about speed * t
    # along a lane it is on; where its lane forks within the horizon (an exit off the
    # ring), there is a row per branch, all starting on the same lane.
    env = gym.make("esovg_drive/Roundabout-v0")
    env.reset(seed=0)
    u = env.unwrapped
    for _ in range(15):
        env.step(np.zeros(2, dtype=np.float32))
    others = u.planning_scene().others
    times = np.arange(1, 13) * 0.25
    poses, owner = along_lanes(u, others, times)
    assert poses.shape == (len(owner), 12, 3)
    assert set(owner.tolist()) == set(range(len(others)))
    fast = np.flatnonzero(others.speed > 1.0)
    assert len(fast)
    for row in np.flatnonzero(np.isin(owner, fast)):
        k = owner[row]
        step = np.hypot(*np.diff(poses[row, :, :2], axis=0).T)
        # chords of arcs of speed * 0.25 s: a little shorter on curves, never longer
        assert np.all(step <= others.speed[k] * 0.25 + 1e-6)
        assert np.all(step >= 0.9 * others.speed[k] * 0.25)
        lane = u.road.network.get_closest_lane_index(poses[row, 0, :2], poses[row, 0, 2])
        _, lateral = u.road.network.get_lane(lane).local_coordinates(poses[row, 0, :2])
        # on the lane: the centre line is sampled every 5 m, and a 5 m chord of the ring
        # (radius >= 20 m) lies at most 25 / (8 * 20) = 0.16 m inside its arc
        assert abs(lateral) < 0.16
    forked = [k for k in fast.tolist() if np.count_nonzero(owner == k) > 1]
    assert forked, "no car had a fork within 3 s: the test scene needs one"
    env.close()


def test_lane_branches_fork_where_the_network_does() -> None:
    # From the ring's lane before the north exit, the map gives two ways on: the exit and
    # the ring; each branch is a centre line of the requested length.
    from esovg_drive.sim.road import lane_branches

    env = gym.make("esovg_drive/Roundabout-v0")
    env.reset(seed=0)
    network = env.unwrapped.road.network
    lane = network.get_lane(("ee", "nx", 0))
    s = lane.length - 5.0
    branches = lane_branches(network, lane.position(s, 0.0), lane.heading_at(s), 30.0)
    assert len(branches) == len(network.graph["nx"]) >= 2
    end = lane.position(lane.length, 0.0)
    for branch in branches:
        np.testing.assert_allclose(branch[0], lane.position(s, 0.0), atol=1e-9)
        length = float(np.sum(np.hypot(*np.diff(branch, axis=0).T)))
        # 30 m of lanes (chords of circles: a little under), plus the straight step across
        # the gap where highway-env starts the next lane away from this one's end
        starts = [network.get_lane(("nx", k, 0)).position(0.0, 0.0) for k in network.graph["nx"]]
        (gap,) = [float(np.hypot(*(p - end))) for p in starts if np.allclose(p, branch[2])]
        # (a sine lane's s runs along its base line: 30 m of s are a little more than
        # 30 m along the lane)
        assert 29.0 + gap <= length <= 1.1 * 30.0 + gap
    ends = {tuple(np.round(b[-1], 3)) for b in branches}
    assert len(ends) == len(branches)
    # Off every lane (in the central island): no branch.
    assert lane_branches(network, np.zeros(2), 0.0, 30.0) == []
    env.close()
