"""A lane shared with oncoming traffic: the map's flag, the oncoming sweep, the targets'
rule, and the pass counts (a two-way road's passing lane)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from test_driving import CAR, LANE_WIDTH_M, FakeWorld, percept_of

import esovg_drive  # noqa: F401  (registers the envs)
from esovg_drive.convex import first_contact
from esovg_drive.driving import PlanningAgent
from esovg_drive.driving.prediction import oncoming
from esovg_drive.driving.settings import AgentSettings, PerceptionSettings, PredictionSettings
from esovg_drive.driving.targets import charge
from esovg_drive.driving.world import Target
from esovg_drive.sim.passing import PassCounter
from esovg_drive.sim.road import shared_with_oncoming

SPEED = 25.0


def coming(x: float, speed: float = 20.0) -> tuple[float, ...]:
    """A car on the shared lane 0 heading the other way (-x)."""
    return (x, 0.0, math.pi, *CAR, speed)


def slow_leader(x: float = 30.0) -> tuple[float, ...]:
    """A slower car ahead in the ego's lane 1."""
    return (x, LANE_WIDTH_M, 0.0, *CAR, 15.0)


def planned_lane(world: FakeWorld, settings: AgentSettings | None = None) -> int:
    agent = PlanningAgent(settings or AgentSettings())
    agent.act(world)
    assert agent.last is not None and agent.last.target is not None
    return round(float(agent.last.target[1]) / LANE_WIDTH_M)


def test_the_two_way_roads_passing_lane_is_shared_and_no_other_lane_is() -> None:
    for name, expected in [
        ("TwoWay-v0", {("a", "b", 0), ("b", "a", 0)}),
        ("Highway-v0", set()),
        ("UTurn-v0", set()),
        ("Intersection-v0", set()),
        ("Roundabout-v0", set()),
        ("Merge-v0", set()),
        ("Exit-v0", set()),
        ("Racetrack-v0", set()),
    ]:
        env = gym.make(f"esovg_drive/{name}")
        env.reset(seed=0)
        network = env.unwrapped.road.network
        lanes = [(a, b, k) for a in network.graph for b in network.graph[a]
                 for k in range(len(network.graph[a][b]))]  # fmt: skip
        assert {i for i in lanes if shared_with_oncoming(network, i)} == expected, name
        env.close()


def test_the_oncoming_sweep_reaches_as_far_as_the_closing_speed_over_the_horizon() -> None:
    world = FakeWorld(
        (0.0, 4.0, 0.0, SPEED), [coming(200.0), slow_leader(), (150.0, 8.0, 0.0, *CAR, 0.0)]
    )
    percept = percept_of(world)
    assert len(percept.nearby) == 1  # the oncoming car is beyond reach of a plan ...
    horizon = 5.0
    planes = oncoming(percept, PerceptionSettings(), PredictionSettings(oncoming_horizon_s=horizon))
    assert len(planes) == 1  # ... but seen; the standing and the same-way cars are not oncoming
    lane = np.array([[-100.0, 0.0], [300.0, 0.0]])
    near_end = (
        200.0 - 0.5 * CAR[0] - (20.0 + SPEED) * horizon - 0.5 * 5.0 - 0.3
    )  # the ego's grown half length
    assert first_contact(planes, lane)[0] == pytest.approx(near_end - lane[0, 0], abs=1e-6)
    far = FakeWorld((0.0, 4.0, 0.0, SPEED), [coming(200.0)])
    assert (
        len(
            oncoming(
                percept_of(far, sensor_range_m=150.0), PerceptionSettings(), PredictionSettings()
            )
        )
        == 0
    )


@pytest.mark.parametrize(
    ("oncoming_x", "lane"),
    [
        (200.0, 1),  # it would meet the ego within 5 s: keep behind the slow car
        (100.0, 1),
        (-20.0, 0),  # gone by: overtake in the shared lane
        (400.0, 0),  # beyond what 5 s of closing speed reaches
    ],
)
def test_the_shared_lane_is_taken_only_while_no_oncoming_car_would_meet_the_ego(
    oncoming_x: float, lane: int
) -> None:
    world = FakeWorld(
        (0.0, 4.0, 0.0, SPEED),
        [slow_leader(), coming(oncoming_x)],
        n_lanes=2,
        shared=frozenset({0}),
    )
    assert planned_lane(world) == lane


def test_the_same_road_with_no_lane_shared_overtakes_whatever_comes() -> None:
    world = FakeWorld((0.0, 4.0, 0.0, SPEED), [slow_leader(), coming(200.0)], n_lanes=2)
    assert planned_lane(world) == 0  # the rule is the map's flag, nothing else


def test_the_oncoming_sweep_is_made_only_where_a_lane_is_shared(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import esovg_drive.driving.prediction as prediction

    calls: list[int] = []
    real = prediction.oncoming

    def counted(*args: object) -> object:
        calls.append(1)
        return real(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(prediction, "oncoming", counted)
    for shared, lane in [(frozenset(), 0), (frozenset({0}), 1)]:
        calls.clear()
        world = FakeWorld(
            (0.0, 4.0, 0.0, SPEED), [slow_leader(), coming(100.0)], n_lanes=2, shared=shared
        )
        assert planned_lane(world) == lane
        assert len(calls) == (1 if shared else 0)  # made once, and only for a shared lane


def test_in_the_shared_lane_the_ego_heads_back_when_a_car_comes() -> None:
    world = FakeWorld(
        (0.0, 0.0, 0.0, SPEED),
        [coming(150.0), (-30.0, 4.0, 0.0, *CAR, 15.0)],
        n_lanes=2,
        shared=frozenset({0}),
    )
    assert planned_lane(world) == 1
    alone = FakeWorld(
        (0.0, 0.0, 0.0, SPEED), [(-30.0, 4.0, 0.0, *CAR, 15.0)], n_lanes=2, shared=frozenset({0})
    )
    assert planned_lane(alone) == 1  # and on an open road too: a shared lane costs more


def test_a_shared_lane_is_charged_its_cost() -> None:
    target = Target(np.zeros(2), ("a", "b", 0), -1, 60.0, True)
    settings = AgentSettings().targets
    assert charge(target, settings) == settings.lane_change_cost_m + settings.oncoming_cost_m


def vehicle(x: float, y: float, heading: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(position=np.array([x, y]), heading=heading, LENGTH=5.0, WIDTH=2.0)


def moved(v: SimpleNamespace, x: float, y: float) -> SimpleNamespace:
    v.position = np.array([x, y])
    return v


def test_a_pass_counts_once_from_ahead_to_behind() -> None:
    counter = PassCounter()
    ego = vehicle(0.0, 4.0)
    same, other, far = vehicle(8.0, 0.0), vehicle(30.0, 1.0, math.pi), vehicle(8.0, 30.0)
    back, beside = vehicle(-8.0, 4.0), vehicle(0.0, 0.0)
    every = [same, other, far, back, beside]
    counter.update(ego, every)
    assert (counter.overtakes, counter.oncoming_passed, counter.oncoming_gap_m) == (0, 0, math.inf)
    # abreast (within half the two lengths): not yet passed, however it jitters
    for x in (4.0, -4.0, 3.0, -3.0):
        counter.update(ego, [moved(same, x, 0.0), moved(other, x, 1.0), far, back, beside])
    assert (counter.overtakes, counter.oncoming_passed) == (0, 0)
    moved(back, 8.0, 4.0)  # it passed the ego: not an overtake
    for x in (-6.0, -20.0):
        counter.update(
            ego, [moved(same, x, 0.0), moved(other, x, 1.0), moved(far, x, 30.0), back, beside]
        )
    assert counter.overtakes == 1  # ``far`` is too far to the side, ``beside`` was never ahead
    assert counter.oncoming_passed == 1
    assert counter.oncoming_gap_m == pytest.approx(3.0 - 2.0)  # the least |across| abreast
    counter.update(ego, every)
    assert (counter.overtakes, counter.oncoming_passed) == (1, 1)


def test_a_car_met_in_one_lane_has_a_negative_gap() -> None:
    counter = PassCounter()
    ego, other = vehicle(0.0, 0.0), vehicle(20.0, 0.5, math.pi)
    for x in (20.0, 2.0, -1.0, -20.0):
        counter.update(ego, [moved(other, x, 0.5)])
    assert counter.oncoming_passed == 1
    assert counter.oncoming_gap_m == pytest.approx(0.5 - 2.0)


def test_a_target_pulled_back_in_a_shared_lane_is_still_shared_and_checked() -> None:
    from test_driving import _targets

    # the ego in the shared lane 0 behind a slow car: its own lane's target is pulled back
    ego = (0.0, 0.0, 0.0, SPEED)
    leader = (30.0, 0.0, 0.0, *CAR, 15.0)
    world = FakeWorld(ego, [leader], n_lanes=2, shared=frozenset({0}))
    own = _targets(world)[0]
    assert own is not None and own.distance_m < 30.0
    assert own.oncoming  # and so charged oncoming_cost_m, like the far target
    coming_car = FakeWorld(ego, [leader, coming(150.0)], n_lanes=2, shared=frozenset({0}))
    assert _targets(coming_car)[0] is None


def test_without_a_plan_the_ego_keeps_to_the_nearest_lane_not_shared() -> None:
    from esovg_drive.driving.targets import keep_lane_path

    shared = FakeWorld((0.0, 0.0, 0.0, SPEED), [], n_lanes=2, shared=frozenset({0}))
    assert np.allclose(keep_lane_path(shared, 60.0)[:, 1], LANE_WIDTH_M)  # lane 1's centre
    plain = FakeWorld((0.0, 0.0, 0.0, SPEED), [], n_lanes=2)
    assert np.allclose(keep_lane_path(plain, 60.0)[:, 1], 0.0)
    # in the shared lane, an oncoming car ahead and a car abreast in lane 1: no target at all
    world = FakeWorld(
        (0.0, 0.0, 0.0, SPEED),
        [coming(120.0), (0.0, LANE_WIDTH_M, 0.0, *CAR, SPEED)],
        n_lanes=2,
        shared=frozenset({0}),
    )
    agent = PlanningAgent(AgentSettings())
    agent.act(world)
    assert agent.last is not None and not agent.last.path_found
    assert agent.last.path[-1][1] == pytest.approx(LANE_WIDTH_M)  # it steers for lane 1
