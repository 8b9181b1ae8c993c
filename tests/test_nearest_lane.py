"""The lane of a pose (``sim.nearest_lane``) is highway-env's own answer, on every shipped road,
at random poses and where lanes tie (midway between two centre lines, at lane ends)."""

from __future__ import annotations

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import esovg_drive  # noqa: F401  (registers the envs)
from esovg_drive.sim.nearest_lane import LaneBounds, closest_lane_index

ROADS = [
    "Highway-v0", "Merge-v0", "Roundabout-v0", "Intersection-v0", "Exit-v0",
    "Racetrack-v0", "TwoWay-v0", "UTurn-v0",
]  # fmt: skip

_NETWORKS: dict[str, object] = {}


def network_of(name: str) -> object:
    if name not in _NETWORKS:
        env = gym.make(f"esovg_drive/{name}")
        env.reset(seed=0)
        _NETWORKS[name] = env.unwrapped.road.network
    return _NETWORKS[name]


def lanes_of(network: object) -> list[object]:
    return [lane for ends in network.graph.values() for road in ends.values() for lane in road]


def special_points(network: object) -> list[np.ndarray]:
    """Lane ends and middles, points midway between two lanes' centre points (ties), and
    a lane width off each lane's ends."""
    points = []
    lanes = lanes_of(network)
    for lane in lanes:
        length = float(lane.length)
        for s in (0.0, 0.5 * length, length):
            for r in (0.0, 2.0, -2.0, 4.0):
                points.append(np.asarray(lane.position(s, r), dtype=float))
    for a, b in itertools.pairwise(lanes):
        pa = np.asarray(a.position(0.5 * float(a.length), 0.0), dtype=float)
        pb = np.asarray(b.position(0.5 * float(b.length), 0.0), dtype=float)
        points.append(0.5 * (pa + pb))
    return points


@pytest.mark.parametrize("name", ROADS)
def test_the_lane_is_highway_envs_at_lane_ends_middles_and_ties(name: str) -> None:
    network = network_of(name)
    for point in special_points(network):
        for heading in (0.0, math.pi / 2, math.pi, -math.pi / 2, 0.3, -2.9):
            expected = network.get_closest_lane_index(point, heading)
            assert closest_lane_index(network, point, heading) == expected, (point, heading)


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(ROADS),
    st.floats(-0.2, 1.2),
    st.floats(-0.2, 1.2),
    st.floats(-math.pi, math.pi),
)
def test_the_lane_is_highway_envs_anywhere_on_or_near_the_road(
    name: str, u: float, v: float, heading: float
) -> None:
    network = network_of(name)
    points = np.array([p for lane in lanes_of(network) for p in (lane.position(0, 0),
                       lane.position(float(lane.length), 0))])  # fmt: skip
    lo, hi = points.min(axis=0), points.max(axis=0)
    point = lo + np.array([u, v]) * (hi - lo)
    assert closest_lane_index(network, point, heading) == network.get_closest_lane_index(
        point, heading
    )


def test_every_bound_is_below_the_lanes_score() -> None:
    rng = np.random.default_rng(0)
    for name in ROADS:
        network = network_of(name)
        bounds = LaneBounds(network)
        for point in special_points(network)[::3]:
            point = point + rng.normal(0.0, 3.0, 2)
            heading = float(rng.uniform(-math.pi, math.pi))
            scores = [lane.distance_with_heading(point, heading) for lane in bounds.lanes]
            assert np.all(bounds.lower_bounds(point) <= np.array(scores) + 1e-9), name


def test_on_the_roundabout_most_lanes_are_ruled_out_without_scoring() -> None:
    network = network_of("Roundabout-v0")
    bounds = LaneBounds(network)
    lane = network.get_lane(("se", "ex", 0))
    point = np.asarray(lane.position(5.0, 0.0), dtype=float)
    heading = float(lane.heading_at(5.0))
    lower = bounds.lower_bounds(point)
    best = min(lane.distance_with_heading(point, heading) for lane in bounds.lanes)
    assert np.count_nonzero(lower <= best) < len(bounds.lanes) / 3


@pytest.mark.parametrize("heading", [None, math.nan])
def test_without_a_finite_heading_the_answer_is_still_highway_envs(heading: float | None) -> None:
    network = network_of("Roundabout-v0")
    for point in special_points(network)[::7]:
        assert closest_lane_index(network, point, heading) == network.get_closest_lane_index(
            point, heading
        )
