"""``esovg_drive/Obstacles-v0`` (``esovg_drive.sim.obstacles``): the chicane's guarantee (a
free path from start to goal on many layouts), the placement rule, the env contract, the
goal, the obstacles as highway-env objects, the faster road and the traffic."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
import shapely
from conftest import check_env_warnings, shapely_box
from highway_env.road.road import Road
from highway_env.vehicle.objects import Obstacle
from shapely.geometry import Point, Polygon, box

import esovg_drive  # noqa: F401  (registers the esovg_drive/* ids)
from esovg_drive.driving.settings import PerceptionSettings, TargetSettings
from esovg_drive.presets import check_env_config, load_env_preset
from esovg_drive.sim.obstacles import (
    KINDS,
    ClutterSpec,
    EsovgObstaclesEnv,
    free_lane_at,
    place_clutter,
)

OBSTACLES = "esovg_drive/Obstacles-v0"

#: A short stretch with the default density (two slices), few cars: cheap resets and steps.
SMALL = {
    "obstacles_count": 100, "obstacles_length_m": 100.0, "obstacles_start_m": 40.0,
    "goal_distance_m": 160.0, "vehicles_count": 4, "duration": 20,
}  # fmt: skip
EGO_HALF_WIDTH, MARGIN = 1.0, 0.3  # m: highway-env's car is 2 m wide


def make(**config: object) -> gym.Env:
    return gym.make(OBSTACLES, config={**SMALL, **config})


def spec_of(seed: int, **config: object) -> tuple[ClutterSpec, int]:
    """A spec from the default config with ``config`` (ego at x = 150 m) and a start lane."""
    full = {**EsovgObstaclesEnv.default_config(), **config}
    lane = int(np.random.default_rng(10_000 + seed).integers(int(full["lanes_count"])))
    return ClutterSpec.from_config(full, 150.0), lane


def rectangles(boxes: np.ndarray) -> np.ndarray:
    """Shapely rectangles of rows ``x, y, heading, length, width`` (m, rad)."""
    x, y, h, length, width = boxes.T
    c, s = np.cos(h), np.sin(h)
    along, across = np.array([-1, -1, 1, 1]) / 2, np.array([-1, 1, 1, -1]) / 2
    u, v = length[:, None] * along, width[:, None] * across  # (N, 4) in each box's frame
    corners = np.stack([x[:, None] + c[:, None] * u - s[:, None] * v,
                        y[:, None] + s[:, None] * u + c[:, None] * v], axis=-1)  # fmt: skip
    return shapely.polygons(corners)


def free_space(spec: ClutterSpec, boxes: np.ndarray, x_to: float) -> shapely.Geometry:
    """Where the ego's centre may be: the road shrunk and every obstacle grown by the ego's
    half width plus a margin (mitred: a superset of the round growth), x from 140 m."""
    grow = EGO_HALF_WIDTH + MARGIN
    road = box(140.0, -2.0 + grow, x_to, 4.0 * (spec.lanes - 1) + 2.0 - grow)
    grown = shapely.buffer(rectangles(boxes), grow, join_style="mitre")
    return road.difference(shapely.union_all(grown)) if len(boxes) else road


#: (config, layouts): 200 layouts in all: the default stretch (9 slices), and shorter ones
#: (2 slices: 30 m, a 40 m band, 30 m) of the default density and of other widths and rules.
SHORT = {"obstacles_length_m": 100.0, "obstacles_count": 90}
VARIANTS = [
    ({}, 5),
    (SHORT, 85),
    ({**SHORT, "lanes_count": 3}, 30),
    ({**SHORT, "lanes_count": 2, "obstacles_count": 45}, 20),
    ({**SHORT, "lanes_count": 5, "obstacles_max_shift": 2, "obstacles_clearance_m": 0.0}, 30),
    ({**SHORT, "obstacles_gap_m": 25.0, "obstacles_mix": {"car": 1.0}}, 30),
]


@pytest.mark.parametrize(("config", "layouts"), VARIANTS)
def test_the_free_space_joins_start_and_goal_on_every_layout(config, layouts) -> None:
    assert sum(n for _, n in VARIANTS) == 200
    for seed in range(layouts):
        spec, lane = spec_of(seed, **config)
        clutter = place_clutter(np.random.default_rng(seed), spec, lane)
        goal_x = spec.end_x + 20.0
        free = free_space(spec, clutter.boxes, goal_x + 10.0)
        start, goal = Point(150.0, 4.0 * lane), Point(goal_x, 4.0 * clutter.slices[-1].free_lane)
        parts = list(getattr(free, "geoms", [free]))
        holding = [p for p in parts if p.covers(start)]
        assert len(holding) == 1, (config, seed)
        assert holding[0].covers(goal), (config, seed)


def test_the_free_space_check_finds_a_blocked_road() -> None:
    spec, lane = spec_of(0, **SHORT)
    clutter = place_clutter(np.random.default_rng(0), spec, lane)
    sl = clutter.slices[1]
    wall = np.array([[sl.x_lo + 5.0, 4.0 * sl.free_lane, 0.0, 0.4, 4.0]])  # across its free lane
    free = free_space(spec, np.vstack([clutter.boxes, wall]), spec.end_x + 30.0)
    start, goal = Point(150.0, 4.0 * lane), Point(spec.end_x + 20.0, 0.0)
    (holding,) = [p for p in free.geoms if p.covers(start)]
    assert not holding.covers(goal)


@pytest.mark.parametrize("seed", range(8))
def test_the_placement_rule_holds(seed) -> None:
    config = VARIANTS[seed % len(VARIANTS)][0]
    spec, lane = spec_of(seed, **config)
    clutter = place_clutter(np.random.default_rng(seed), spec, lane)
    polygons = [shapely_box(*row) for row in clutter.boxes]
    # no two obstacles overlap (touching is allowed)
    tree = shapely.STRtree(polygons)
    a, b = tree.query(polygons, predicate="intersects")
    pairs = a < b
    areas = shapely.area(
        shapely.intersection(np.take(polygons, a[pairs]), np.take(polygons, b[pairs]))
    )
    assert np.all(areas < 1e-9)
    # the chicane: free lanes shift by 1..max_shift lanes, the first from the start lane
    lanes = [lane] + [s.free_lane for s in clutter.slices]
    assert all(1 <= abs(p - q) <= spec.max_shift for p, q in itertools.pairwise(lanes))
    half = 2.0
    for polygon, row in zip(polygons, clutter.boxes, strict=True):
        x_lo, y_lo, x_hi, y_hi = polygon.bounds
        assert -half - 1e-9 <= y_lo and y_hi <= 4.0 * (spec.lanes - 1) + half + 1e-9  # on the road
        (sl,) = [s for s in clutter.slices if s.x_lo - 1e-9 <= x_lo and x_hi <= s.x_hi + 1e-9]
        free_y = 4.0 * sl.free_lane
        keep_out = box(sl.x_lo, free_y - half - spec.clearance_m, sl.x_hi,
                       free_y + half + spec.clearance_m)  # fmt: skip
        assert polygon.intersection(keep_out).area < 1e-9
        assert abs(row[1] - free_y) > half + 1.0  # traffic does not take it for a leader
    # the kinds' sizes
    for kind, row in zip(clutter.kinds, clutter.boxes, strict=True):
        (l_lo, l_hi), (w_lo, w_hi) = KINDS[kind]
        assert l_lo <= row[3] <= l_hi and w_lo <= row[4] <= w_hi


def test_the_default_clutter_puts_about_100_obstacles_within_the_agents_reach() -> None:
    reach = TargetSettings().horizon_m + PerceptionSettings().window_margin_m  # 90 m
    counts = []
    for seed in range(3):
        spec, lane = spec_of(seed)
        clutter = place_clutter(np.random.default_rng(seed), spec, lane)
        assert len(clutter.boxes) >= 0.97 * spec.count
        assert {"car", "cone", "debris"} <= set(clutter.kinds)
        for x in np.arange(spec.start_x, spec.end_x, 10.0):
            y = 4.0 * (free_lane_at(clutter.slices, x, 0.0) or 0)
            counts.append(int((np.hypot(*(clutter.boxes[:, :2] - [x, y]).T) <= reach).sum()))
    assert np.median(counts) >= 100


# --- the env ------------------------------------------------------------------------------------


def test_the_cluttered_road_is_registered_with_the_package() -> None:
    assert OBSTACLES in gym.registry
    assert gym.spec(OBSTACLES).entry_point == "esovg_drive.sim.obstacles:EsovgObstaclesEnv"


def test_check_env_passes() -> None:
    env = make()
    assert check_env_warnings(env.unwrapped) == []
    env.close()


def vehicle_state(road) -> np.ndarray:
    return np.array([[*v.position, v.heading, v.speed, v.crashed] for v in road.vehicles])


def rollout(seed: int, n: int, road_class: type | None = None, steer: float = 0.05, **config):
    """States of every vehicle over ``n`` steps of a fixed action sequence (with
    ``steer = 0`` the ego drives straight on, into the clutter of its lane)."""
    env = make(**config)
    env.reset(seed=seed)
    u = env.unwrapped
    if road_class is not None:
        u.road.__class__ = road_class
    states, infos = [vehicle_state(u.road)], []
    for k in range(n):
        action = np.array([0.2, steer * np.sin(k / 10)], dtype=np.float32)
        _, _, terminated, truncated, info = env.step(action)
        states.append(vehicle_state(u.road))
        infos.append(info)
        if terminated or truncated:
            break
    boxes = u.clutter.boxes.copy()
    env.close()
    return boxes, states, infos


def test_the_same_seed_gives_the_same_layout_and_rollout() -> None:
    boxes_a, states_a, _ = rollout(3, 25)
    boxes_b, states_b, _ = rollout(3, 25)
    np.testing.assert_array_equal(boxes_a, boxes_b)
    assert len(states_a) == len(states_b) > 1
    for a, b in zip(states_a, states_b, strict=True):
        np.testing.assert_array_equal(a, b)
    boxes_c, _, _ = rollout(4, 0)
    assert boxes_c.shape != boxes_a.shape or not np.array_equal(boxes_c, boxes_a)


def test_the_cluttered_road_behaves_as_highway_envs_road() -> None:
    # The ego drives into the clutter of its lane; the cars follow obstacles and each other.
    config = {"obstacles_start_m": 25.0, "vehicles_count": 6}
    _, fast, infos = rollout(1, 40, steer=0.0, **config)
    _, plain, _ = rollout(1, 40, road_class=Road, steer=0.0, **config)
    assert infos[-1]["crashed"]  # into an obstacle, as Road finds it too
    assert len(fast) == len(plain)
    for a, b in zip(fast, plain, strict=True):
        np.testing.assert_array_equal(a, b)
    # leaders and followers on every lane, of every car and of the ego along the stretch
    env = make(vehicles_count=6)
    env.reset(seed=2)
    u = env.unwrapped
    lanes = u.road.network.graph["0"]["1"]
    for x in np.arange(u.vehicle.position[0], u.clutter.slices[-1].x_hi + 20.0, 13.0):
        u.vehicle.position = np.array([x, u.vehicle.position[1]])
        u.vehicle.on_state_update()
        for v, k in itertools.product(u.road.vehicles, range(len(lanes))):
            expected = Road.neighbour_vehicles(u.road, v, ("0", "1", k))
            assert u.road.neighbour_vehicles(v, ("0", "1", k)) == expected
    env.close()


def test_obstacles_are_highway_env_objects_in_the_planning_scene() -> None:
    env = make()
    env.reset(seed=2)
    u = env.unwrapped
    objects = u.road.objects
    assert len(objects) == len(u.clutter.boxes) >= 0.97 * SMALL["obstacles_count"]
    assert all(type(o) is Obstacle for o in objects)
    sizes = np.array([[o.LENGTH, o.WIDTH, o.diagonal] for o in objects])
    np.testing.assert_array_equal(sizes[:, :2], u.clutter.boxes[:, 3:5])
    np.testing.assert_allclose(sizes[:, 2], np.hypot(sizes[:, 0], sizes[:, 1]))
    scene = u.planning_scene()
    n_cars = len(u.road.vehicles) - 1
    assert len(scene.others) == n_cars + len(objects)
    np.testing.assert_array_equal(scene.others.length[n_cars:], sizes[:, 0])
    np.testing.assert_array_equal(scene.others.speed[n_cars:], 0.0)
    # nothing overlaps the ego's start, nor a car an obstacle
    clutter = shapely.union_all([Polygon(o.polygon()[:-1]) for o in objects])
    for v in u.road.vehicles:
        assert not Polygon(v.polygon()[:-1]).intersects(clutter)
    assert u.clutter.slices[0].x_lo - u.vehicle.position[0] == pytest.approx(40.0)
    env.close()


def test_the_goal_past_the_clutter_is_a_success() -> None:
    env = make(vehicles_count=0)
    env.reset(seed=0)
    u = env.unwrapped
    x0 = float(u.vehicle.position[0])
    lane = u.road.network.get_lane(u.vehicle.lane_index)
    u.vehicle.position = np.asarray(lane.position(x0 + 159.5, 0.0))
    u.vehicle.speed = 15.0
    u.vehicle.on_state_update()
    assert not u.goal_reached()
    _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert (terminated, truncated, info["success"]) == (True, False, True)
    env.close()


def test_bad_settings_are_refused_naming_the_key() -> None:
    with pytest.raises(ValueError, match="obstacles_mix"):
        make(obstacles_mix={"piano": 1.0})
    with pytest.raises(ValueError, match="goal_distance_m: must lie past the stretch"):
        make(goal_distance_m=100.0)
    with pytest.raises(ValueError, match="obstacles_max_shift"):
        make(obstacles_max_shift=0)


def test_the_traffic_weaves_through_without_crashing() -> None:
    env = make(vehicles_count=6, duration=60)
    env.reset(seed=5)
    u = env.unwrapped
    before = [float(v.position[0]) for v in u.road.vehicles[1:]]
    for _ in range(120):  # 8 s; the ego brakes to a stop on the run-up
        _, _, terminated, _, info = env.step(np.array([-1.0, 0.0], np.float32))
        assert not terminated
    assert info["traffic_crashed"] == 0
    after = [float(v.position[0]) for v in u.road.vehicles[1:]]
    assert all(a >= b for a, b in zip(after, before, strict=True))  # nobody backs up
    first, second = u.clutter.slices[:2]
    # a car went from the first slice's free lane through the second's: it changed lanes
    assert any(b < first.x_hi and a > second.x_hi for a, b in zip(after, before, strict=True))
    env.close()


def test_the_preset_names_the_env_and_its_keys() -> None:
    preset = load_env_preset("obstacles")
    assert preset.id == OBSTACLES
    check_env_config(preset, EsovgObstaclesEnv.default_config(), "EsovgObstaclesEnv")
    config = {**EsovgObstaclesEnv.default_config(), **preset.config}
    end = config["obstacles_start_m"] + config["obstacles_length_m"]
    assert config["goal_distance_m"] > end
    # a careful driver: the goal at 750 m within the duration at a moderate 6.25 m/s
    assert config["goal_distance_m"] / config["duration"] <= 6.25
