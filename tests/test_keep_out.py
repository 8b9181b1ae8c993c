"""Lanes the ego keeps off (running against its route beside it): the map's rule on every
shipped road, and the planning region it leaves (on a fake road, and at the intersection)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import shapely
from shapely.geometry import box
from test_driving import LANE_WIDTH_M, FakeWorld, percept_of, stalled

import esovg_drive  # noqa: F401  (registers the envs)
from esovg_drive.driving import PlanningAgent
from esovg_drive.driving.perception import RoadWindow
from esovg_drive.driving.settings import PerceptionSettings
from esovg_drive.sim.keep_out import keep_out_area, lanes_against_route, route_lanes


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("Highway-v0", set()),
        ("Merge-v0", set()),
        ("Exit-v0", set()),
        ("Racetrack-v0", set()),
        ("TwoWay-v0", set()),  # the passing lane is shared, not kept off
        ("UTurn-v0", set()),  # both ways are on the route
        # the exit lane beside the ego's entry, the entry lane beside its exit
        ("Roundabout-v0", {("sxs", "sxr", 0), ("ner", "nes", 0)}),
        # the other side of the road in and out, and the crossing road's right turn that
        # runs beside the ego's left turn the other way
        ("Intersection-v0", {("o1", "ir1", 0), ("il0", "o0", 0), ("ir1", "il0", 0)}),
    ],
)
def test_the_lanes_kept_off_on_each_road(name: str, expected: set[tuple[str, str, int]]) -> None:
    env = gym.make(f"esovg_drive/{name}")
    env.reset(seed=0)
    u = env.unwrapped
    against = set(lanes_against_route(u.road.network, u.config["route"]))
    assert against == expected
    assert (keep_out_area(u.road.network, u.config["route"]) is None) == (not expected)
    assert (u.planning_scene().keep_out is None) == (not expected)


def test_at_the_intersection_the_ego_keeps_to_its_side_and_may_turn_through_the_middle() -> None:
    env = gym.make("esovg_drive/Intersection-v0")
    env.reset(seed=0)
    agent = PlanningAgent()
    agent.act(env)
    region = agent.last.region
    margin = 0.5 * 2.0 + PerceptionSettings().keep_out_margin_m  # half the ego's width + margin
    inside = [(2.0, 60.0), (2.0, 20.0), (0.0, 0.0), (-40.0, -2.0)]  # own lanes, the middle
    outside = [(-2.0, 60.0), (0.0 + margin - 0.05, 60.0), (-40.0, 2.0), (-40.0, -margin + 0.05)]
    assert all(shapely.intersects_xy(region, x, y) for x, y in inside)
    assert not any(shapely.intersects_xy(region, x, y) for x, y in outside)


def test_the_region_leaves_half_the_width_and_the_margin_off_a_lane_kept_off() -> None:
    keep_off = box(-200.0, 0.5 * LANE_WIDTH_M, 800.0, 1.5 * LANE_WIDTH_M)  # lane 1
    world = FakeWorld((0.0, 0.0, 0.0, 10.0), keep_out=keep_off)
    for margin in (0.0, 0.2, 0.7):
        region = percept_of(world, keep_out_margin_m=margin).region
        edge = 0.5 * LANE_WIDTH_M - 1.0 - margin  # the ego is 2 m wide
        assert shapely.intersects_xy(region, 30.0, edge - 1e-6)
        assert not shapely.intersects_xy(region, 30.0, edge + 1e-6)
        own = [g for g in region.geoms if shapely.intersects_xy(g, 30.0, 0.0)]
        assert len(own) == 1 and not shapely.intersects_xy(own[0], 30.0, 2 * LANE_WIDTH_M)
    open_road = percept_of(FakeWorld((0.0, 0.0, 0.0, 10.0))).region
    assert shapely.intersects_xy(open_road, 30.0, LANE_WIDTH_M)


def test_a_car_stalled_ahead_is_not_passed_through_a_lane_kept_off() -> None:
    ahead = [stalled(25.0, 0)]
    world = FakeWorld((0.0, 0.0, 0.0, 10.0), ahead)
    agent = PlanningAgent()
    agent.act(world)
    assert agent.last.path_found and agent.last.target[1] == pytest.approx(LANE_WIDTH_M)
    keep_off = box(-200.0, 0.5 * LANE_WIDTH_M, 800.0, 1.5 * LANE_WIDTH_M)
    kept = FakeWorld((0.0, 0.0, 0.0, 10.0), ahead, keep_out=keep_off)
    agent.reset(kept)
    agent.act(kept)
    assert agent.last.target is None or agent.last.target[1] < 0.5 * LANE_WIDTH_M
    assert agent.last.path_found is False or np.all(agent.last.path[:, 1] < 0.5 * LANE_WIDTH_M)
    assert math.isfinite(agent.last.gap_m)  # it slows for the car instead


@pytest.mark.parametrize(
    ("name", "route"),
    [
        ("Roundabout-v0", None),
        ("Intersection-v0", None),
        ("Intersection-v0", ["o0", "ir0", "il2", "o2"]),  # straight on
        ("Intersection-v0", ["o0", "ir0", "il3", "o3"]),  # right
        ("TwoWay-v0", None),
        ("UTurn-v0", None),
    ],
)
def test_the_routes_own_lanes_stay_in_the_region(name: str, route: list[str] | None) -> None:
    # Every point of the route's lane centre lines that the shrunk road holds is in the
    # region with the lanes kept off cut out: keeping off never closes the ego's own way.
    env = gym.make(f"esovg_drive/{name}", config={"route": route} if route else {})
    env.reset(seed=0)
    u = env.unwrapped
    route = u.config["route"]
    keep_out = keep_out_area(u.road.network, route)
    settings = PerceptionSettings()
    half = 0.5 * float(u.vehicle.WIDTH)
    whole = RoadWindow(settings).region(u.drivable, half, np.zeros(2), 1e4)
    kept = RoadWindow(settings).region(u.drivable, half, np.zeros(2), 1e4, keep_out)
    checked = 0
    for index in route_lanes(u.road.network, route):
        lane = u.road.network.get_lane(index)
        for s in np.arange(0.0, float(lane.length), 2.0):
            x, y = (float(c) for c in lane.position(float(s), 0.0))
            if shapely.intersects_xy(whole, x, y):
                checked += 1
                assert shapely.intersects_xy(kept, x, y), (index, s)
    assert checked > 20
