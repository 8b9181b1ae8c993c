"""The simulator glue (``esovg_drive.sim``): registration, the env contract, the planning scene,
the drivable area, target points, episode ends and rendering, on highway-env itself."""

from __future__ import annotations

import importlib
import itertools
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import shapely
from conftest import check_env_warnings
from highway_env.vehicle.kinematics import Vehicle
from shapely.geometry import MultiPolygon, Point, Polygon

import esovg_drive
from esovg_drive.agents import make_agent
from esovg_drive.presets import load_agent_preset
from esovg_drive.sim import ENV_IDS

IDS = sorted(ENV_IDS)
HIGHWAY = "esovg_drive/Highway-v0"
MERGE = "esovg_drive/Merge-v0"
ROUNDABOUT = "esovg_drive/Roundabout-v0"
#: Small traffic so that env.step stays cheap; merge and roundabout have 4 others anyway.
SMALL = {HIGHWAY: {"vehicles_count": 10}, MERGE: {}, ROUNDABOUT: {}}


def make(env_id: str, **config):
    return gym.make(env_id, config={**SMALL[env_id], **config})


def vehicle_state(road) -> np.ndarray:
    return np.array([[*v.position, v.heading, v.speed] for v in road.vehicles], dtype=float)


def rollout(env_id: str, seed: int, actions: np.ndarray) -> tuple[list[np.ndarray], list[float]]:
    env = make(env_id)
    env.reset(seed=seed)
    states, rewards = [vehicle_state(env.unwrapped.road)], []
    for a in actions:
        _, reward, terminated, truncated, _ = env.step(a)
        states.append(vehicle_state(env.unwrapped.road))
        rewards.append(float(reward))
        if terminated or truncated:
            break
    env.close()
    return states, rewards


def fixed_actions(n: int) -> np.ndarray:
    t = np.arange(n) / 15.0
    return np.column_stack([0.3 * np.sin(t), 0.05 * np.cos(2 * t)]).astype(np.float32)


def place_ego(u, lane_index, s: float, r: float = 0.0) -> None:
    """Move the ego to ``(s, r)`` of a lane, heading along it, and update its lane."""
    lane = u.road.network.get_lane(lane_index)
    u.vehicle.position = np.asarray(lane.position(s, r), dtype=float)
    u.vehicle.heading = float(lane.heading_at(s))
    u.vehicle.on_state_update()


# --- registration -----------------------------------------------------------------------------


def test_importing_the_package_registers_every_id() -> None:
    assert esovg_drive is not None
    for env_id in IDS:
        assert env_id in gym.registry


@pytest.mark.parametrize("env_id", IDS)
def test_make_builds_the_registered_class(env_id: str) -> None:
    module, _, name = ENV_IDS[env_id].partition(":")
    env = make(env_id)
    assert type(env.unwrapped) is getattr(importlib.import_module(module), name)
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["offroad"] is False
    env.close()


def test_prefixed_make_works_in_a_fresh_interpreter(tmp_path: Path) -> None:
    code = (
        "import sys, gymnasium\n"
        "assert 'esovg_drive' not in sys.modules\n"
        "env = gymnasium.make('esovg_drive:esovg_drive/Highway-v0', config={'vehicles_count': 3})\n"
        "env.reset(seed=0)\n"
        "u = env.unwrapped\n"
        "print(type(u).__module__, type(u).__name__, len(u.road.vehicles))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["esovg_drive.sim.envs", "EsovgHighwayEnv", "4"]


# --- the env contract ---------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes(env_id: str) -> None:
    env = make(env_id, vehicles_count=5) if env_id == HIGHWAY else make(env_id)
    assert check_env_warnings(env.unwrapped) == []
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_gives_the_same_rollout(env_id: str) -> None:
    actions = fixed_actions(30)
    states_a, rewards_a = rollout(env_id, 5, actions)
    states_b, rewards_b = rollout(env_id, 5, actions)
    assert len(states_a) == len(states_b) > 1
    for a, b in zip(states_a, states_b, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rewards_a == rewards_b


@pytest.mark.parametrize("env_id", IDS)
def test_different_seeds_give_different_traffic(env_id: str) -> None:
    states_a, _ = rollout(env_id, 1, fixed_actions(5))
    states_b, _ = rollout(env_id, 2, fixed_actions(5))
    assert states_a[0].shape != states_b[0].shape or not np.array_equal(states_a[0], states_b[0])


@pytest.mark.parametrize("env_id", IDS)
def test_the_ego_is_a_plain_kinematic_vehicle(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=0)
    u = env.unwrapped
    assert type(u.vehicle) is Vehicle
    assert u.road.vehicles.count(u.vehicle) == 1
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_one_step_is_one_simulation_frame_at_15_hz(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=0)
    u = env.unwrapped
    assert u.config["policy_frequency"] == u.config["simulation_frequency"] == 15
    before, speed, t0 = u.vehicle.position.copy(), float(u.vehicle.speed), u.time
    env.step(np.zeros(2, np.float32))  # no acceleration, straight wheels
    moved = float(np.hypot(*(u.vehicle.position - before)))
    assert math.isclose(moved, speed / 15.0, rel_tol=1e-9)
    assert math.isclose(u.time - t0, 1.0 / 15.0, rel_tol=1e-12)
    env.close()


# --- the planning scene -------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_planning_scene_holds_the_ego_and_everything_else(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=3)
    for a in fixed_actions(10):
        env.step(a)
    u = env.unwrapped
    scene = u.planning_scene()
    ego = u.vehicle
    assert len(scene.ego) == 1
    np.testing.assert_array_equal(scene.ego.center, [ego.position])
    np.testing.assert_array_equal(scene.ego.heading, [ego.heading])
    np.testing.assert_array_equal(scene.ego.speed, [ego.speed])
    np.testing.assert_array_equal(scene.ego.length, [ego.LENGTH])
    np.testing.assert_array_equal(scene.ego.width, [ego.WIDTH])

    others = [v for v in u.road.vehicles if v is not ego] + list(u.road.objects)
    assert len(scene.others) == len(u.road.vehicles) - 1 + len(u.road.objects)
    assert scene.others.center.shape == (len(others), 2)
    for field in ("heading", "length", "width", "speed"):
        assert getattr(scene.others, field).shape == (len(others),)
    for k, o in enumerate(others):
        np.testing.assert_array_equal(scene.others.center[k], o.position)
        assert scene.others.heading[k] == o.heading
        assert scene.others.speed[k] == o.speed
        assert scene.others.length[k] == o.LENGTH
        assert scene.others.width[k] == o.WIDTH
    assert scene.ego_lane == tuple(ego.lane_index)
    assert scene.route == tuple(u.config["route"])
    assert scene.time_s == pytest.approx(u.time)
    assert scene.drivable is u.drivable
    env.close()


def test_planning_scene_boxes_match_highway_env_footprints() -> None:
    from esovg_drive.cspace import box_corners

    env = make(ROUNDABOUT)  # curved lanes: headings of every kind
    env.reset(seed=0)
    for a in fixed_actions(20):
        env.step(a)
    u = env.unwrapped
    scene = u.planning_scene()
    others = [v for v in u.road.vehicles if v is not u.vehicle]
    corners = box_corners(
        scene.others.center, scene.others.heading, scene.others.length, scene.others.width
    )
    for k, v in enumerate(others):
        mine = Polygon(corners[k])
        theirs = Polygon(v.polygon()[:-1])
        assert mine.symmetric_difference(theirs).area < 1e-9
    env.close()


def test_merge_scene_has_the_static_obstacle_at_rest() -> None:
    env = make(MERGE)
    env.reset(seed=0)
    u = env.unwrapped
    assert len(u.road.objects) >= 1
    scene = u.planning_scene()
    n = len(u.road.vehicles) - 1
    for k, obj in enumerate(u.road.objects):
        np.testing.assert_array_equal(scene.others.center[n + k], obj.position)
        assert scene.others.speed[n + k] == 0.0
    env.close()


# --- the drivable area --------------------------------------------------------------------------


def lane_points(lane, n: int = 60, r: float = 0.0) -> np.ndarray:
    s = np.linspace(0.0, float(lane.length), n)
    return np.array([lane.position(x, r) for x in s], dtype=float)


@pytest.mark.parametrize("env_id", IDS)
def test_drivable_area_covers_every_lane_centre_line(env_id: str) -> None:
    env = make(env_id)
    env.reset(seed=0)
    u = env.unwrapped
    area = u.drivable
    assert isinstance(area, Polygon | MultiPolygon)
    assert area.is_valid
    assert area.area > 0
    for lane in u.road.network.lanes_list():
        p = lane_points(lane)
        assert shapely.intersects_xy(area, p[:, 0], p[:, 1]).all()
    env.close()


def test_highway_drivable_area_ends_at_the_outer_lane_edges() -> None:
    env = make(HIGHWAY)
    env.reset(seed=0)
    u = env.unwrapped
    area = u.drivable
    lanes = u.road.network.graph["0"]["1"]
    assert len(lanes) == u.config["lanes_count"]
    # the lanes abut and do not overlap: the area is the sum of the lane areas
    expected = sum(float(lane.length) * float(lane.width_at(0.0)) for lane in lanes)
    assert area.area == pytest.approx(expected, rel=1e-9)
    first, last = lanes[0], lanes[-1]
    # which side of the first lane faces the others
    inward = np.sign(first.local_coordinates(lanes[1].position(100.0, 0.0))[1])
    for lane, outward in ((first, -inward), (last, inward)):
        w = float(lane.width_at(0.0))
        inside = lane_points(lane, r=outward * (w / 2 - 0.1))
        beyond = lane_points(lane, r=outward * (w / 2 + 3.0))
        assert shapely.intersects_xy(area, inside[:, 0], inside[:, 1]).all()
        assert not shapely.intersects_xy(area, beyond[:, 0], beyond[:, 1]).any()
    env.close()


def test_roundabout_drivable_area_has_the_central_island_as_a_hole() -> None:
    env = make(ROUNDABOUT)
    env.reset(seed=0)
    area = env.unwrapped.drivable
    assert not area.covers(Point(0.0, 0.0))
    polygons = list(getattr(area, "geoms", [area]))
    island = [ring for p in polygons for ring in p.interiors if Polygon(ring).covers(Point(0, 0))]
    assert len(island) == 1
    # and the ring road around it is drivable
    ring_lane = env.unwrapped.road.network.get_lane(("se", "ex", 0))
    assert area.covers(Point(ring_lane.position(1.0, 0.0)))
    env.close()


def test_road_surface_flares_only_turning_junctions() -> None:
    # Straight lanes that continue straight have no flares: the road surface is the lanes.
    env = make(HIGHWAY)
    env.reset(seed=0)
    u = env.unwrapped
    assert u.road_surface.equals(u.drivable)
    env.close()
    # A roundabout's entries and exits turn: the surface holds the lanes and adds a chamfer
    # across each inner corner, of a few square metres per junction.
    env = make(ROUNDABOUT)
    env.reset(seed=0)
    u = env.unwrapped
    surface, lanes = u.road_surface, u.drivable
    assert surface.is_valid
    assert lanes.difference(surface).area < 1e-6  # it holds the lanes (up to rounding)
    extra = surface.area - lanes.area
    assert 0 < extra < 0.05 * lanes.area
    assert not surface.covers(Point(0.0, 0.0))  # the central island stays a hole
    env.close()


def test_idm_ego_turning_into_the_roundabout_stays_on_the_road_surface() -> None:
    # highway-env's own driver cuts the inner corner where the entry meets the ring (by
    # 0.75 m^2 of its footprint on this seed): off the lanes, but on the flared surface.
    env = make(ROUNDABOUT)
    env.reset(seed=2)
    agent = make_agent(load_agent_preset("idm"))
    agent.reset(env)
    u = env.unwrapped
    cut = 0.0
    for _ in range(40):
        _, _, terminated, _, _ = env.step(agent.act(env))
        footprint = Polygon(u.vehicle.polygon()[:-1])
        cut = max(cut, footprint.difference(u.drivable).area)
        assert not u.ego_offroad()
        if terminated:
            break
    assert cut > 0.1  # it did leave the lanes' union
    env.close()


# --- targets ------------------------------------------------------------------------------------


@pytest.mark.parametrize("lane_id", [0, 1, 2, 3])
@pytest.mark.parametrize("lateral", [0.0, 1.2])
def test_highway_targets_are_lane_centres_60_m_ahead(lane_id: int, lateral: float) -> None:
    env = make(HIGHWAY)
    env.reset(seed=0)
    u = env.unwrapped
    n_lanes = u.config["lanes_count"]
    place_ego(u, ("0", "1", lane_id), 300.0, lateral)
    assert tuple(u.vehicle.lane_index) == ("0", "1", lane_id)
    targets = u.targets(60.0)
    expected_lanes = {lane_id + k for k in (-1, 0, 1) if 0 <= lane_id + k < n_lanes}
    assert {t.lane_index[2] for t in targets} == expected_lanes
    assert len(targets) == len(expected_lanes)
    for t in targets:
        assert t.lane_index[:2] == ("0", "1")
        assert t.lane_offset == t.lane_index[2] - lane_id
        lane = u.road.network.get_lane(t.lane_index)
        s_target, r_target = lane.local_coordinates(t.point)
        s_ego, _ = lane.local_coordinates(u.vehicle.position)
        assert s_target - s_ego == pytest.approx(60.0, abs=1e-9)
        assert r_target == pytest.approx(0.0, abs=1e-9)
        assert t.distance_m == pytest.approx(60.0, abs=1e-9)
    env.close()


def test_highway_targets_only_for_the_requested_existing_offsets() -> None:
    env = make(HIGHWAY)
    env.reset(seed=0)
    u = env.unwrapped
    place_ego(u, ("0", "1", 0), 300.0)
    assert [t.lane_offset for t in u.targets(60.0, (0,))] == [0]
    assert [t.lane_index[2] for t in u.targets(60.0, (-2, -1, 2, 3))] == [2, 3]
    env.close()


def test_roundabout_ego_keeps_its_route_where_the_exit_leaves_the_ring() -> None:
    # Just past the north node on the outer lane, the exit (a sine lane) still overlaps the
    # ring, and highway-env's nearest lane is the ring straight on, off the route: taken as
    # the ego's lane, the route would be lost and the ego would miss its exit.
    env = make(ROUNDABOUT)
    env.reset(seed=0)
    u = env.unwrapped
    route = u.config["route"]
    assert ("nx", "nxs") in set(itertools.pairwise(route))
    exit_lane = u.road.network.get_lane(("nx", "nxs", 0))
    place_ego(u, ("nx", "ne", 1), 3.0)  # on the outer ring lane, heading along it
    assert tuple(u.vehicle.lane_index) == ("nx", "ne", 1)  # highway-env's pick: off route
    s_exit, r_exit = exit_lane.local_coordinates(u.vehicle.position)
    assert -5.0 < s_exit < 0.0 and abs(r_exit) < 1.0  # the exit begins just ahead
    assert u.ego_lane_index() == ("nx", "nxs", 0)
    assert u.planning_scene().ego_lane == ("nx", "nxs", 0)
    # The centre line ahead and the targets follow the exit, not the ring.
    ahead = u.lane_path(30.0)
    s, r = u.road.network.get_lane(("nxs", "nxr", 0)).local_coordinates(ahead[-1])
    assert abs(r) < 1e-6 and s > 5.0  # on the straight after the 17 m exit
    assert all(t.lane_index[:2] in (("nx", "nxs"), ("nxs", "nxr")) for t in u.targets(60.0))
    env.close()


def test_route_lane_is_highway_envs_nearest_where_that_is_on_the_route() -> None:
    from esovg_drive.sim.road import route_lane_index

    env = make(ROUNDABOUT)
    env.reset(seed=0)
    u = env.unwrapped
    net, route = u.road.network, u.config["route"]
    # On a ring road of the route, and on ring lanes the route leaves (on the inner lane
    # the exit is 4 m away; the route's lane just behind holds no point past its end):
    # highway-env's nearest lane stands.
    for index, s in ((("se", "ex", 1), 5.0), (("nx", "ne", 0), 2.0), (("ne", "wx", 1), 3.0)):
        place_ego(u, index, s)
        closest = tuple(u.vehicle.lane_index)
        assert closest == index
        assert route_lane_index(net, closest, u.vehicle.position, u.vehicle.heading, route) == index
        # Without a route there is nothing to keep.
        assert route_lane_index(net, closest, u.vehicle.position, u.vehicle.heading, ()) == index
    env.close()


# --- episode ends -------------------------------------------------------------------------------


def test_full_steering_off_the_highway_terminates_offroad() -> None:
    env = gym.make(HIGHWAY, config={"vehicles_count": 0})  # nothing to crash into
    env.reset(seed=1)
    u = env.unwrapped
    lanes = u.road.network.graph["0"]["1"]
    y_min = min(float(lane.position(0.0, -lane.width_at(0.0) / 2)[1]) for lane in lanes)
    y_max = max(float(lane.position(0.0, lane.width_at(0.0) / 2)[1]) for lane in lanes)
    steer = -1.0 if u.vehicle.position[1] < 0.5 * (y_min + y_max) else 1.0  # nearest edge
    infos = []
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(np.array([0.0, steer], np.float32))
        infos.append(info)
        if terminated or truncated:
            break
    assert terminated
    assert not truncated
    assert not u.vehicle.crashed
    assert infos[-1]["offroad"] is True
    assert not any(i["offroad"] for i in infos[:-1])
    footprint = np.asarray(u.vehicle.polygon())
    assert footprint[:, 1].min() < y_min or footprint[:, 1].max() > y_max
    env.close()


@pytest.mark.parametrize("env_id", [MERGE, ROUNDABOUT])
def test_merge_and_roundabout_step_with_continuous_actions(env_id: str) -> None:
    # highway-env's own merge-v0 and roundabout-v0 fail here: their lane-change reward
    # compares a continuous action with discrete indices.
    env = make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(float(reward))
        assert env.observation_space.contains(obs)
        assert "offroad" in info
        if terminated or truncated:
            break
    env.close()


def run_until_truncated(env) -> tuple[int, bool]:
    for k in range(1, 200):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        if terminated or truncated:
            return k, bool(truncated)
    return -1, False


def test_merge_truncates_at_its_duration() -> None:
    env = make(MERGE, duration=2)
    env.reset(seed=0)
    u = env.unwrapped
    _, truncated = run_until_truncated(env)
    assert truncated
    assert not u.vehicle.crashed
    assert abs(u.time - 2.0) < 1e-9  # ends at the duration (time is a float sum of 1/15 s)
    assert make(MERGE).unwrapped.config["duration"] == 20
    env.close()


def test_merge_episode_of_2_s_is_30_steps() -> None:
    # 2 s at 15 Hz are 30 steps; summing 1/15 thirty times gives 1.9999999999999996 < 2,
    # so `time >= duration` truncates one step late.
    env = make(MERGE, duration=2)
    env.reset(seed=0)
    steps, truncated = run_until_truncated(env)
    assert truncated
    assert steps == 2 * 15, f"truncated after {steps} steps ({steps / 15:.4f} s)"
    env.close()


# --- rendering ----------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", IDS)
def test_rgb_array_rendering_is_not_blank(env_id: str) -> None:
    env = gym.make(env_id, config=SMALL[env_id], render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8
    assert frame.ndim == 3
    assert frame.shape[2] == 3
    assert min(frame.shape[:2]) > 10
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 2
    env.close()


@pytest.mark.parametrize("env_id", ["esovg_drive/Merge-v0", "esovg_drive/Roundabout-v0"])
def test_a_lane_path_that_ends_on_its_lane_stays_on_it(env_id: str) -> None:
    # A centre line ahead that ends on the lane it starts on (a nanometre short of the
    # lane's end, or well within it) is that lane's alone and ends as far along it as asked (in the
    # lane's own coordinate, which on a sine lane is not the arc length): it never jumps to
    # the next lane's start. Starts at every metre of every route lane.
    from esovg_drive.sim.road import lane_centerline

    env = gym.make(env_id)
    env.reset(seed=0)
    u = env.unwrapped
    network, route = u.road.network, u.config["route"]
    for _from, _to in itertools.pairwise(route):
        for k, lane in enumerate(network.graph[_from][_to]):
            for s in np.arange(0.0, lane.length, 1.0):
                position = lane.position(float(s), 0.0)
                to_end = float(lane.length) - float(s)
                for distance in (to_end - 1e-9, min(7.3, to_end - 1e-9), min(0.1, to_end)):
                    line = lane_centerline(network, (_from, _to, k), position, distance, route)
                    end, _ = lane.local_coordinates(line[-1])
                    assert end == pytest.approx(s + distance, abs=1e-6), (_from, _to, k, s)
                    for point in line:
                        along, across = lane.local_coordinates(point)
                        assert abs(across) < 1e-6 and -1e-6 <= along <= lane.length + 1e-6
    env.close()
