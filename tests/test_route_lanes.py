"""Keeping to the route across lanes (an exit ramp), and not cutting across a lane where a
car is beside the ego."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from test_driving import CAR, LANE_WIDTH_M, FakeWorld, stalled
from test_oncoming import planned_lane

import esovg_drive  # noqa: F401  (registers the envs)
from esovg_drive.driving.settings import AgentSettings, TargetSettings
from esovg_drive.driving.targets import charge
from esovg_drive.driving.world import Target
from esovg_drive.sim.road import ROUTE_JUMP_LANES, lane_centerline, lanes_to_route

SPEED = 20.0


def lanes_of(network) -> list[tuple[str, str, int]]:
    return [(a, b, k) for a in network.graph for b in network.graph[a]
            for k in range(len(network.graph[a][b]))]  # fmt: skip


def test_the_exit_ramp_is_reached_from_its_lane_only() -> None:
    env = gym.make("esovg_drive/Exit-v0")
    env.reset(seed=0)
    u = env.unwrapped
    network, route = u.road.network, u.config["route"]
    for k in range(6):  # six lanes up to x = 400 m, seven to 500 m, the ramp from the seventh
        assert lanes_to_route(network, ("0", "1", k), route) == (6 - k, 500.0)
    for k in range(7):
        assert lanes_to_route(network, ("1", "2", k), route) == (
            6 - k,
            100.0 if k < 6 else math.inf,
        )
    assert lanes_to_route(network, ("2", "exit", 0), route) == (0, math.inf)
    # off the route, or on a route that never asks for a lane: nothing to change
    assert lanes_to_route(network, ("2", "3", 0), route) == (0, math.inf)
    env.close()


@pytest.mark.parametrize("k", range(7))
def test_a_kept_lane_goes_straight_on_where_the_ramp_starts_lanes_away(k: int) -> None:
    # From lane k at x = 450 m, 100 m ahead: the route's own line runs into the ramp, which
    # starts at (500, 24) from the end of lane 6; kept, a lane more than 1.5 widths from the
    # ramp's start (lanes 0-4) goes on along its own lane of the road past the exit.
    env = gym.make("esovg_drive/Exit-v0")
    env.reset(seed=0)
    network, route = env.unwrapped.road.network, env.unwrapped.config["route"]
    start = np.array([450.0, LANE_WIDTH_M * k])
    routed = lane_centerline(network, ("1", "2", k), start, 100.0, route=route)
    kept = lane_centerline(network, ("1", "2", k), start, 100.0, route=route, keep_lane=True)
    ramp_start = np.array([500.0, 24.0])
    assert any(np.allclose(p, ramp_start) for p in routed)  # the route's line takes the ramp
    if np.hypot(*(ramp_start - [500.0, LANE_WIDTH_M * k])) > ROUTE_JUMP_LANES * LANE_WIDTH_M:
        np.testing.assert_allclose(kept[:, 1], LANE_WIDTH_M * k)  # straight on in its lane
        np.testing.assert_allclose(kept[-1], [550.0, LANE_WIDTH_M * k])
    else:
        np.testing.assert_array_equal(kept, routed)
    env.close()


@pytest.mark.parametrize(
    "name", ["Highway-v0", "Merge-v0", "Intersection-v0", "Racetrack-v0", "UTurn-v0", "TwoWay-v0"]
)
def test_on_roads_without_a_ramp_lanes_away_every_kept_lane_is_the_routed_one(name: str) -> None:
    # From the start of every lane of the map, past its end into what follows.
    env = gym.make(f"esovg_drive/{name}")
    env.reset(seed=0)
    u = env.unwrapped
    network, route = u.road.network, u.config["route"]
    for index in lanes_of(network):
        lane = network.get_lane(index)
        start = np.asarray(lane.position(0.0, 0.0), dtype=float)
        far = float(lane.length) + 300.0
        routed = lane_centerline(network, index, start, far, route=route)
        kept = lane_centerline(network, index, start, far, route=route, keep_lane=True)
        np.testing.assert_array_equal(kept, routed, err_msg=f"{name} {index}")
    env.close()


def test_the_inner_ring_lane_kept_goes_on_round_the_ring_at_the_exit() -> None:
    # The inner ring lane ends 7.7 m from the north exit's start (the outer one 5.6 m, within
    # 1.5 widths): kept, the inner one goes on round the ring; routed, it jumps to the exit.
    env = gym.make("esovg_drive/Roundabout-v0")
    env.reset(seed=0)
    network, route = env.unwrapped.road.network, env.unwrapped.config["route"]
    exit_start = np.asarray(network.get_lane(("nx", "nxs", 0)).position(0.0, 0.0), dtype=float)
    ring_on = np.asarray(network.get_lane(("nx", "ne", 0)).position(5.0, 0.0), dtype=float)
    for k, jumps in ((0, True), (1, False)):
        lane = network.get_lane(("ee", "nx", k))
        start = np.asarray(lane.position(float(lane.length) - 1.0, 0.0), dtype=float)
        routed = lane_centerline(network, ("ee", "nx", k), start, 10.0, route=route)
        kept = lane_centerline(network, ("ee", "nx", k), start, 10.0, route=route, keep_lane=True)
        assert any(np.allclose(p, exit_start) for p in routed)
        if jumps:
            assert not any(np.allclose(p, exit_start) for p in kept)
            assert min(np.hypot(*(p - ring_on)) for p in kept) < 1.0
        else:
            np.testing.assert_array_equal(kept, routed)
    env.close()


@pytest.mark.parametrize(
    "name", ["Highway-v0", "Roundabout-v0", "Racetrack-v0", "UTurn-v0", "TwoWay-v0"]
)
def test_routes_that_any_lane_can_follow_ask_for_no_change(name: str) -> None:
    env = gym.make(f"esovg_drive/{name}")
    env.reset(seed=0)
    u = env.unwrapped
    network, route = u.road.network, u.config["route"]
    assert all(lanes_to_route(network, i, route)[0] == 0 for i in lanes_of(network)), name
    env.close()


def test_lanes_still_to_change_are_charged_more_once_the_room_runs_short() -> None:
    settings = TargetSettings()
    relaxed = Target(np.zeros(2), ("a", "b", 0), 0, 60.0, False, 3, 3 * settings.route_change_m)
    urgent = Target(np.zeros(2), ("a", "b", 0), 0, 60.0, False, 3, 3 * settings.route_change_m - 1)
    assert charge(relaxed, settings) == 3 * settings.route_lane_cost_m
    assert charge(urgent, settings) == 3 * (settings.route_lane_cost_m + 2 * settings.horizon_m)
    # more than the shortfall charge of any other target
    assert charge(urgent, settings) - charge(relaxed, settings) > 2 * settings.horizon_m


def test_the_ego_heads_for_the_exit_lane_on_a_free_road() -> None:
    world = FakeWorld((0.0, 0.0, 0.0, SPEED), [], n_lanes=3, exit_lane=(2, 600.0))
    assert planned_lane(world) == 2
    assert planned_lane(FakeWorld((0.0, 0.0, 0.0, SPEED), [], n_lanes=3)) == 0


@pytest.mark.parametrize(
    ("beside_x", "speed", "clear_m", "across"),
    [
        (2.0, SPEED, 0.0, False),  # a car abreast in lane 1: not across it
        (10.0, SPEED, 0.0, True),  # ahead of abreast: allowed by default ...
        (10.0, SPEED, 15.0, False),  # ... but not with 15 m to keep clear
        (2.0, 0.0, 0.0, True),  # a standing one is planned round
        (60.0, SPEED, 15.0, True),  # well ahead: the way across is open
    ],
)
def test_a_lane_two_over_is_not_planned_to_across_a_car_beside(
    beside_x: float, speed: float, clear_m: float, across: bool
) -> None:
    # lane 0 blocked by a stalled car; the route asks for lane 2
    others = [stalled(25.0, 0), (beside_x, LANE_WIDTH_M, 0.0, *CAR, speed)]
    world = FakeWorld((0.0, 0.0, 0.0, SPEED), others, n_lanes=3, exit_lane=(2, 300.0))
    settings = AgentSettings(targets=TargetSettings(cross_clear_m=clear_m))
    assert (planned_lane(world, settings) == 2) is across
