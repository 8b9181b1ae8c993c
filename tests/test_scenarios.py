"""The five scenarios of ``esovg_drive.sim.scenarios`` (intersection, exit, racetrack, two-way,
u-turn): the env contract, the route and its goal, the road surface along the route, and
what a planner reads (planning scene, targets, lane paths, branches, control limits)."""

from __future__ import annotations

import itertools
import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import shapely
from conftest import check_env_warnings
from highway_env.vehicle.kinematics import Vehicle

import esovg_drive  # noqa: F401  (registers the esovg_drive/* ids)
from esovg_drive.presets import load_env_preset
from esovg_drive.sim import ALL_ENV_IDS, SCENARIO_IDS

INTERSECTION = "esovg_drive/Intersection-v0"
EXIT = "esovg_drive/Exit-v0"
RACETRACK = "esovg_drive/Racetrack-v0"
TWO_WAY = "esovg_drive/TwoWay-v0"
U_TURN = "esovg_drive/UTurn-v0"
IDS = sorted(SCENARIO_IDS)
PRESETS = {
    "intersection": INTERSECTION, "exit": EXIT, "racetrack": RACETRACK,
    "two-way": TWO_WAY, "u-turn": U_TURN,
}  # fmt: skip
#: Less traffic where there is much, so that env.step stays cheap.
SMALL: dict[str, dict[str, object]] = {EXIT: {"vehicles_count": 8}}


def make(env_id: str, **config: object) -> Any:
    return gym.make(env_id, config={**SMALL.get(env_id, {}), **config})


def place_ego(u, lane_index, s: float, speed_mps: float | None = None) -> None:
    """Move the ego to ``s`` on a lane's centre, heading along it (at ``speed_mps``)."""
    lane = u.road.network.get_lane(lane_index)
    u.vehicle.position = np.asarray(lane.position(s, 0.0), dtype=float)
    u.vehicle.heading = float(lane.heading_at(s))
    if speed_mps is not None:
        u.vehicle.speed = speed_mps
    u.vehicle.on_state_update()


def vehicle_state(road) -> np.ndarray:
    return np.array([[*v.position, v.heading, v.speed] for v in road.vehicles], dtype=float)


def rollout(env_id: str, seed: int, n: int) -> tuple[list[np.ndarray], list[float]]:
    env = make(env_id)
    env.reset(seed=seed)
    t = np.arange(n) / 15.0
    actions = np.column_stack([0.3 * np.sin(t), 0.05 * np.cos(2 * t)]).astype(np.float32)
    states, rewards = [vehicle_state(env.unwrapped.road)], []
    for a in actions:
        _, reward, terminated, truncated, _ = env.step(a)
        states.append(vehicle_state(env.unwrapped.road))
        rewards.append(float(reward))
        if terminated or truncated:
            break
    env.close()
    return states, rewards


# --- registration and the env contract ----------------------------------------------------------


def test_every_scenario_is_registered() -> None:
    assert set(SCENARIO_IDS) == {INTERSECTION, EXIT, RACETRACK, TWO_WAY, U_TURN}
    for env_id in ALL_ENV_IDS:
        assert env_id in gym.registry


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes(env_id: str) -> None:
    env = make(env_id)
    assert check_env_warnings(env.unwrapped) == []
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_the_ego_is_a_plain_kinematic_vehicle_at_15_hz(env_id: str) -> None:
    env = make(env_id)
    _, info = env.reset(seed=0)
    u = env.unwrapped
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert type(u.vehicle) is Vehicle
    assert u.road.vehicles.count(u.vehicle) == 1
    assert u.config["policy_frequency"] == u.config["simulation_frequency"] == 15
    assert info["offroad"] is False and info["success"] is False  # on the road at the start
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_gives_the_same_rollout(env_id: str) -> None:
    states_a, rewards_a = rollout(env_id, 5, 20)
    states_b, rewards_b = rollout(env_id, 5, 20)
    assert len(states_a) == len(states_b) > 1
    for a, b in zip(states_a, states_b, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rewards_a == rewards_b
    other, _ = rollout(env_id, 6, 1)
    assert other[0].shape != states_a[0].shape or not np.array_equal(other[0], states_a[0])


@pytest.mark.parametrize("env_id", IDS)
def test_continuous_actions_step_with_finite_rewards(env_id: str) -> None:
    # highway-env's two-way and u-turn fail at reset with a plain ego (their TimeToCollision
    # observation, and two-way's reward, read a discrete-action vehicle's speed index), and
    # its racetrack's reward fails without the action.
    env = make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(float(reward))
        assert env.observation_space.contains(obs)
        assert "success" in info and "offroad" in info
        if terminated or truncated:
            break
    env.close()


# --- the route and its goal ---------------------------------------------------------------------


def test_each_scenario_has_its_route_goal_and_duration_by_default() -> None:
    configs = {env_id: gym.make(env_id).unwrapped.config for env_id in IDS}
    goals = {
        k: (c["goal_distance_m"], c["goal_on_last_edge_m"], c.get("goal_laps"), c["duration"])
        for k, c in configs.items()
    }
    assert goals == {
        INTERSECTION: (None, 25.0, None, 25),
        EXIT: (None, 40.0, None, 30),
        RACETRACK: (None, None, 1, 80),
        TWO_WAY: (500.0, None, None, 40),
        U_TURN: (None, 30.0, None, 40),
    }
    assert configs[INTERSECTION]["route"] == ["o0", "ir0", "il1", "o1"]  # the left turn
    assert configs[EXIT]["route"][-2:] == ["2", "exit"]  # ends on the exit ramp
    assert configs[U_TURN]["route"] == ["a", "b", "c", "d"]
    assert configs[TWO_WAY]["route"] == ["a", "b"]
    route = configs[RACETRACK]["route"]
    assert route[0] == route[-1] == "a" and len(set(route)) == len(route) - 1  # a closed lap


# (env id, the goal's lane, s on it where a step at `speed` reaches the goal, s short of it)
GOALS = [
    (INTERSECTION, ("il1", "o1", 0), 24.7, 8.0, 20.0),
    (EXIT, ("2", "exit", 0), 39.7, 20.0, 30.0),
    (U_TURN, ("c", "d", 1), 29.7, 8.0, 10.0),
]


@pytest.mark.parametrize(("env_id", "lane_index", "s", "speed", "short"), GOALS)
def test_a_step_onto_the_goal_terminates_as_a_success(env_id, lane_index, s, speed, short) -> None:
    env = make(env_id, other_vehicles=False)
    env.reset(seed=0)
    u = env.unwrapped
    assert lane_index[:2] == tuple(u.config["route"][-2:])  # the route ends at the goal
    place_ego(u, lane_index, short, speed)
    assert not u.goal_reached()
    place_ego(u, lane_index, s, speed)
    assert not u.goal_reached()
    _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert u.goal_reached()
    assert (terminated, truncated, info["success"], info["offroad"]) == (True, False, True, False)
    env.close()


def test_the_exit_goal_is_on_the_ramp_not_on_the_highway_beside_it() -> None:
    env = make(EXIT, other_vehicles=False)
    env.reset(seed=0)
    u = env.unwrapped
    ramp = u.road.network.get_lane(("2", "exit", 0))
    place_ego(u, ("2", "exit", 0), 45.0, 20.0)
    assert u.goal_reached()
    x = float(ramp.position(45.0, 0.0)[0])
    beside = u.road.network.get_lane(("2", "3", 5))  # the highway's rightmost lane, abreast
    place_ego(u, ("2", "3", 5), x - float(beside.position(0.0, 0.0)[0]), 20.0)
    assert not u.goal_reached()
    env.close()


def test_the_two_way_goal_is_500_m_along_the_road_from_the_start() -> None:
    env = make(TWO_WAY, other_vehicles=False)
    env.reset(seed=0)
    u = env.unwrapped
    lane, s0 = u._goal_start
    assert lane is u.road.network.get_lane(("a", "b", 1))
    place_ego(u, ("a", "b", 0), s0 + 498.0, 20.0)  # in the other lane (abreast counts)
    assert not u.goal_reached()
    _, _, terminated, _, info = env.step(np.zeros(2, np.float32))  # to 499.3 m
    assert not terminated
    place_ego(u, ("a", "b", 1), s0 + 499.8, 20.0)
    _, _, terminated, _, info = env.step(np.zeros(2, np.float32))
    assert terminated and info["success"]
    env.close()


def drive_the_lap(env, u, sections) -> None:
    """Teleport the ego to the middle of each road of ``sections`` in turn, one step each."""
    for _from, _to in sections:
        lane = u.road.network.get_lane((_from, _to, 0))
        place_ego(u, (_from, _to, 0), lane.length / 2, 8.0)
        _, _, terminated, _, info = env.step(np.zeros(2, np.float32))
        assert not terminated and not info["success"]


def test_the_racetrack_goal_is_one_lap_back_to_the_start_point() -> None:
    env = make(RACETRACK, other_vehicles=False)
    env.reset(seed=0)
    u = env.unwrapped
    start_lane = tuple(u.vehicle.lane_index)
    start_s = u._lap_start_s
    assert start_lane[:2] == ("a", "b")
    place_ego(u, start_lane, start_s + 5.0, 8.0)  # past the start, but no lap driven
    assert not u.goal_reached()
    sections = list(itertools.pairwise(u.config["route"]))[1:]  # b -> c ... i -> a
    drive_the_lap(env, u, sections[:4])
    place_ego(u, ("a", "b", 1 - start_lane[2]), start_s + 5.0, 8.0)  # a short cut
    assert not u.goal_reached()
    drive_the_lap(env, u, sections[4:])
    place_ego(u, ("a", "b", 1 - start_lane[2]), start_s - 5.0, 8.0)  # not yet abreast
    assert not u.goal_reached()
    place_ego(u, ("a", "b", 1 - start_lane[2]), start_s - 0.3, 8.0)  # the other lane counts
    _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert u.goal_reached()
    assert (terminated, truncated, info["success"], info["offroad"]) == (True, False, True, False)
    env.close()


def test_bad_racetrack_goal_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="goal_laps: set no other goal"):
        make(RACETRACK, goal_distance_m=100.0)
    with pytest.raises(ValueError, match="goal_laps: the route must be a closed loop"):
        make(RACETRACK, route=["a", "b", "c"])
    env = make(RACETRACK, goal_laps=None, route=["a", "b", "c"], goal_on_last_edge_m=5.0)
    env.reset(seed=0)
    assert not env.unwrapped.goal_reached()  # the other goals still work


# --- the road surface along the route -----------------------------------------------------------


def open_ends(network) -> tuple[set, set]:
    """Lanes whose start (end) no lane of the network leads into (out of) in its direction:
    the map's own ends, where half a car on the lane's centre line is off the map."""
    lanes = [(i, network.get_lane(i)) for i in network.lanes_dict()]

    def joined(a, b) -> bool:  # lane a's end meets lane b's start, heading on
        turn = (b.heading_at(0.0) - a.heading_at(a.length) + np.pi) % (2 * np.pi) - np.pi
        gap = np.hypot(*(a.position(a.length, 0.0) - b.position(0.0, 0.0)))
        return bool(gap < 0.5 and abs(turn) < np.radians(10))

    starts = {i for i, b in lanes if not any(joined(a, b) for _, a in lanes)}
    ends = {i for i, a in lanes if not any(joined(a, b) for _, b in lanes)}
    return starts, ends


@pytest.mark.parametrize("env_id", IDS)
def test_the_ego_on_its_route_lanes_centre_lines_is_on_the_road(env_id: str) -> None:
    env = make(env_id, other_vehicles=False)
    env.reset(seed=0)
    u = env.unwrapped
    net = u.road.network
    starts, ends = open_ends(net)
    half = u.vehicle.LENGTH / 2
    checked = 0
    for _from, _to in itertools.pairwise(u.config["route"]):
        for k, lane in enumerate(net.graph[_from][_to]):
            lo = half if (_from, _to, k) in starts else 0.0
            hi = lane.length - (half if (_from, _to, k) in ends else 0.0)
            for s in np.arange(lo, hi + 1e-9, 1.0):
                place_ego(u, (_from, _to, k), float(s))
                assert not u.ego_offroad(), f"off the road at {(_from, _to, k)}, s = {s} m"
                checked += 1
    assert checked > 200
    env.close()


# --- what a planner reads -----------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_planning_scene_and_targets_follow_the_route(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(2, np.float32))
    u = env.unwrapped
    roads = set(itertools.pairwise(u.config["route"]))
    scene = u.planning_scene()
    np.testing.assert_array_equal(scene.ego.center, [u.vehicle.position])
    assert len(scene.others) == len(u.road.vehicles) - 1 + len(u.road.objects)
    assert np.isfinite(scene.others.center).all() and np.isfinite(scene.others.speed).all()
    assert scene.route == tuple(u.config["route"])
    assert scene.ego_lane[:2] in roads
    assert scene.drivable.covers(shapely.Point(u.vehicle.position))
    targets = u.targets(30.0)
    assert 0 in [t.lane_offset for t in targets]
    for t in targets:
        assert t.lane_index[:2] in roads
        assert 0 < t.distance_m <= 30.0 + 1e-9
        assert scene.drivable.covers(shapely.Point(t.point))
    path = u.lane_path(30.0)
    assert path.shape[1] == 2
    assert np.hypot(*(path[0] - u.vehicle.position)) < 3.0  # abreast of the ego
    assert float(np.sum(np.hypot(*np.diff(path, axis=0).T))) == pytest.approx(30.0, abs=1.0)
    branches = u.lane_branches(u.vehicle.position, u.vehicle.heading, 30.0)
    assert branches and all(b.shape[1] == 2 for b in branches)
    limits = u.control_limits()
    assert limits.step_s == pytest.approx(1 / 15)
    assert limits.accel_range == (-5.0, 5.0)
    assert limits.steering_range == pytest.approx((-math.pi / 4, math.pi / 4))
    env.close()


# (env id, lane path length from the start, the route's last road where it ends)
TURNS = [(INTERSECTION, 80.0, ("il1", "o1")), (U_TURN, 200.0, ("c", "d")), (EXIT, 420.0, None)]


@pytest.mark.parametrize(("env_id", "distance", "road"), TURNS)
def test_the_lane_path_ahead_takes_the_route(env_id: str, distance: float, road) -> None:
    env = make(env_id, other_vehicles=False)
    env.reset(seed=0)
    u = env.unwrapped
    road = road or tuple(u.config["route"][-2:])
    end = u.lane_path(distance)[-1]
    lanes = u.road.network.graph[road[0]][road[1]]
    assert any(abs(lane.local_coordinates(end)[1]) < 1e-6 for lane in lanes)
    env.close()


# --- scenario details ---------------------------------------------------------------------------


def test_the_intersection_spawns_at_highway_envs_rate_and_not_when_alone(monkeypatch) -> None:
    env = make(INTERSECTION)
    env.reset(seed=0)
    u = env.unwrapped
    tried: list[float] = []
    monkeypatch.setattr(u, "_spawn_vehicle", lambda **kw: tried.append(kw["spawn_probability"]))
    env.step(np.zeros(2, np.float32))
    assert tried == [pytest.approx(0.6 / 15)]  # highway-env: 0.6 per (1 s) step
    env.close()
    env = make(INTERSECTION, other_vehicles=False)
    env.reset(seed=0)
    u = env.unwrapped
    for _ in range(30):
        env.step(np.zeros(2, np.float32))
    assert u.road.vehicles == [u.vehicle]
    env.close()


def test_the_racetrack_has_other_cars() -> None:
    counts = []
    for seed in range(3):
        env = make(RACETRACK)
        env.reset(seed=seed)
        counts.append(len(env.unwrapped.road.vehicles) - 1)
        env.close()
    assert all(1 <= c <= 4 for c in counts) and max(counts) >= 2


def test_the_u_turn_ego_starts_with_all_of_it_on_the_road() -> None:
    env = make(U_TURN)
    env.reset(seed=0)
    u = env.unwrapped
    s, r = u.road.network.get_lane(("a", "b", 0)).local_coordinates(u.vehicle.position)
    assert (s, r) == (pytest.approx(u.vehicle.LENGTH / 2), pytest.approx(0.0))
    assert not u.ego_offroad()
    env.close()


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_each_preset_makes_its_scenario(name: str) -> None:
    preset = load_env_preset(name)
    assert preset.id == PRESETS[name]
    env = gym.make(preset.id, config=dict(preset.config))
    config = env.unwrapped.config
    assert {k: config[k] for k in preset.config} == dict(preset.config)
    env.close()


def test_the_intersection_leaves_other_scenarios_idm_cars_as_they_were() -> None:
    # highway-env's intersection sets jam distance and comfort accelerations on the class of
    # its other vehicles at every reset: a later highway in the same process would differ
    from highway_env.vehicle.behavior import IDMVehicle

    fields = ("DISTANCE_WANTED", "COMFORT_ACC_MAX", "COMFORT_ACC_MIN")
    before = [getattr(IDMVehicle, f) for f in fields]
    env = gym.make("esovg_drive/Intersection-v0")
    env.reset(seed=0)
    assert [getattr(IDMVehicle, f) for f in fields] == before
    kinds = {type(v) for v in env.unwrapped.road.vehicles if v is not env.unwrapped.vehicle}
    assert kinds and all(issubclass(k, IDMVehicle) for k in kinds)
    assert all(k.DISTANCE_WANTED == 7 for k in kinds)  # highway-env's own values
    env.close()
