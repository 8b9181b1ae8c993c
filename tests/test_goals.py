"""Every scenario's goal (``goal_reached``, ``info["success"]``), the empty roundabout, and
what the runner records of them: success, time to the goal, the measured lateral
acceleration, and resuming runs that hold these columns."""

from __future__ import annotations

import csv
import itertools
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import esovg_drive  # noqa: F401  (registers the esovg_drive/* ids)
from esovg_drive.presets import load_agent_preset, load_env_preset
from esovg_drive.runner import ResumeError, run, yaw_rate_and_lateral_accel

HIGHWAY = "esovg_drive/Highway-v0"
MERGE = "esovg_drive/Merge-v0"
ROUNDABOUT = "esovg_drive/Roundabout-v0"


def place_ego(u, lane_index, s: float, speed_mps: float) -> None:
    """Move the ego to ``s`` on a lane's centre, heading along it at ``speed_mps``."""
    lane = u.road.network.get_lane(lane_index)
    u.vehicle.position = np.asarray(lane.position(s, 0.0), dtype=float)
    u.vehicle.heading = float(lane.heading_at(s))
    u.vehicle.speed = speed_mps
    u.vehicle.on_state_update()


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


# --- the goals ----------------------------------------------------------------------------------


def test_each_scenario_has_its_goal_by_default() -> None:
    configs = {env_id: gym.make(env_id).unwrapped.config for env_id in (HIGHWAY, MERGE, ROUNDABOUT)}
    goals = {k: (c["goal_distance_m"], c["goal_on_last_edge_m"]) for k, c in configs.items()}
    assert goals == {HIGHWAY: (500.0, None), MERGE: (None, 60.0), ROUNDABOUT: (None, 0.0)}
    assert configs[ROUNDABOUT]["route"][-2:] == ["nxs", "nxr"]


# (env id, config, the goal's lane, where to place the ego on it (m), whose next step reaches it)
PLACES = [
    (MERGE, {}, ("c", "d", 1), 59.0, 30.0),  # lane c -> d starts at x = 310 m: goal x = 370 m
    (ROUNDABOUT, {"other_vehicles": False}, ("nxs", "nxr", 0), -0.3, 8.0),
]


@pytest.mark.parametrize(("env_id", "config", "lane_index", "s", "speed"), PLACES)
def test_a_step_onto_the_goal_terminates_as_a_success(env_id, config, lane_index, s, speed) -> None:
    env = gym.make(env_id, config=config)
    _, info = env.reset(seed=0)
    u = env.unwrapped
    assert info["success"] is False
    place_ego(u, lane_index, s, speed)
    assert not u.goal_reached()
    _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert u.goal_reached()
    assert (terminated, truncated, info["success"]) == (True, False, True)
    assert not u.vehicle.crashed and not info["offroad"]
    env.close()


def test_the_merge_goal_is_past_x_370_m_in_either_lane() -> None:
    env = gym.make(MERGE)
    env.reset(seed=0)
    u = env.unwrapped
    for lane_id in (0, 1):
        for x, reached in ((369.9, False), (370.1, True)):
            place_ego(u, ("c", "d", lane_id), x - 310.0, 20.0)
            assert u.goal_reached() is reached
    env.close()


def test_the_roundabout_goal_is_on_the_exit_road_not_beside_it() -> None:
    env = gym.make(ROUNDABOUT, config={"other_vehicles": False})
    env.reset(seed=0)
    u = env.unwrapped
    place_ego(u, ("nx", "nxs", 0), 10.0, 8.0)  # in the exit's S-bend: not yet
    assert not u.goal_reached()
    place_ego(u, ("nxs", "nxr", 0), 5.0, 8.0)
    assert u.goal_reached()
    place_ego(u, ("ner", "nes", 0), 120.0, 8.0)  # the entry road beside it, abreast
    assert not u.goal_reached()
    env.close()


def test_the_highway_goal_is_a_distance_along_the_road_from_the_start() -> None:
    env = gym.make(HIGHWAY, config={"vehicles_count": 0, "goal_distance_m": 20.0})
    env.reset(seed=0)
    u = env.unwrapped
    x0 = float(u.vehicle.position[0])
    infos = []
    terminated = truncated = False
    while not (terminated or truncated) and len(infos) < 40:
        _, _, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        infos.append(info)
    assert terminated and not truncated
    assert [i["success"] for i in infos] == [False] * (len(infos) - 1) + [True]
    assert 20.0 <= u.vehicle.position[0] - x0 < 20.0 + u.vehicle.speed / 15.0 + 1e-9
    env.close()


def test_a_crash_on_the_goal_is_no_success() -> None:
    env = gym.make(MERGE)
    env.reset(seed=0)
    u = env.unwrapped
    place_ego(u, ("c", "d", 0), 65.0, 20.0)
    u.vehicle.crashed = True
    _, _, terminated, _, info = env.step(np.zeros(2, np.float32))
    assert terminated and u.goal_reached()
    assert info["success"] is False
    env.close()


def test_bad_goal_settings_are_refused_naming_the_keys() -> None:
    # (highway-env resets an env when it is made)
    with pytest.raises(ValueError, match="goal_distance_m, goal_on_last_edge_m"):
        gym.make(HIGHWAY, config={"vehicles_count": 0, "goal_on_last_edge_m": 5.0})
    with pytest.raises(ValueError, match="goal_on_last_edge_m: the route"):
        gym.make(HIGHWAY, config={"goal_distance_m": None, "goal_on_last_edge_m": 5.0})
    with pytest.raises(ValueError, match="goal_on_last_edge_m: the route"):
        gym.make(MERGE, config={"route": ["a", "b", "x"]})
    env = gym.make(HIGHWAY, config={"vehicles_count": 0, "goal_distance_m": None})
    env.reset(seed=0)
    assert env.unwrapped.goal_reached() is False  # no goal: never reached


# --- the empty roundabout -----------------------------------------------------------------------


def test_the_empty_roundabout_holds_the_ego_alone() -> None:
    preset = load_env_preset("roundabout-empty")
    assert preset.id == ROUNDABOUT
    assert preset.config["other_vehicles"] is False
    env = gym.make(preset.id, config=dict(preset.config))
    env.reset(seed=3)
    u = env.unwrapped
    assert u.road.vehicles == [u.vehicle]
    env.step(np.zeros(2, np.float32))
    assert len(u.planning_scene().others) == 0
    busy = gym.make(ROUNDABOUT)
    busy.reset(seed=3)
    assert len(busy.unwrapped.road.vehicles) > 1  # the default keeps the traffic
    for e in (env, busy):
        e.close()


# --- the runner's columns -----------------------------------------------------------------------


def test_yaw_rate_wraps_the_heading_change_across_pi() -> None:
    dt = 1 / 15
    yaw, lat = yaw_rate_and_lateral_accel(math.pi - 0.01, -math.pi + 0.01, 10.0, 12.0, dt)
    assert yaw == pytest.approx(0.02 * 15)
    assert lat == pytest.approx(11.0 * 0.02 * 15)  # the step's mean speed times the yaw rate
    yaw, lat = yaw_rate_and_lateral_accel(-math.pi + 0.01, math.pi - 0.01, 10.0, 10.0, dt)
    assert (yaw, lat) == (pytest.approx(-0.3), pytest.approx(-3.0))
    assert yaw_rate_and_lateral_accel(0.5, 0.5, 10.0, 10.0, dt) == (0.0, 0.0)
    yaw, _ = yaw_rate_and_lateral_accel(0.0, math.pi, 1.0, 1.0, 1.0)
    assert yaw == pytest.approx(math.pi)  # (-pi, pi]: a half turn counts as +pi


def short_highway(tmp_path: Path, goal_m: float = 15.0) -> Path:
    path = tmp_path / "short-highway.toml"
    path.write_text(
        'description = "an empty highway with a near goal"\n'
        'id = "esovg_drive/Highway-v0"\n'
        "[config]\n"
        f"vehicles_count = 0\ngoal_distance_m = {goal_m}\nduration = 5\n"
    )
    return path


@pytest.mark.parametrize("agent", ["esovg", "idm"])
def test_an_episode_that_reaches_the_goal_records_success_and_its_time(tmp_path, agent) -> None:
    out = tmp_path / "out"
    summary = run(
        load_env_preset(short_highway(tmp_path)), load_agent_preset(agent), 2, 0, out,
        progress=False, max_steps=None,
    )  # fmt: skip
    columns, episodes = read_csv(out / "episodes.csv")
    assert {"success", "time_to_goal_s", "lat_accel_p99_mps2"} <= set(columns)
    _, steps = read_csv(out / "steps.csv")
    for ep in episodes:
        assert (ep["success"], ep["terminated"], ep["crashed"]) == ("True", "True", "False")
        assert float(ep["time_to_goal_s"]) == pytest.approx(int(ep["steps"]) / 15)
        mine = [s for s in steps if s["episode"] == ep["episode"]]
        lat = [abs(float(s["lateral_accel_mps2"])) for s in mine]
        assert float(ep["lat_accel_p99_mps2"]) == pytest.approx(np.percentile(lat, 99))
        for before, after in itertools.pairwise(mine):
            yaw, accel = yaw_rate_and_lateral_accel(
                *(float(r["heading_rad"]) for r in (before, after)),
                *(float(r["speed_mps"]) for r in (before, after)),
                1 / 15,
            )
            assert float(after["yaw_rate_radps"]) == pytest.approx(yaw)
            assert float(after["lateral_accel_mps2"]) == pytest.approx(accel)
    assert (summary.succeeded, summary.success_rate) == (2, 1.0)
    times = [float(ep["time_to_goal_s"]) for ep in episodes]
    assert summary.mean_time_to_goal_s == pytest.approx(np.mean(times))
    assert "2 (100.0 %)" in summary.table()


def test_an_episode_cut_short_is_no_success(tmp_path: Path) -> None:
    out = tmp_path / "out"
    summary = run(
        load_env_preset(short_highway(tmp_path)), load_agent_preset("esovg"), 1, 0, out,
        progress=False, max_steps=3,
    )  # fmt: skip
    _, (row,) = read_csv(out / "episodes.csv")
    assert (row["success"], row["truncated"]) == ("False", "True")
    assert math.isnan(float(row["time_to_goal_s"]))
    assert summary.succeeded == 0 and math.isnan(summary.mean_time_to_goal_s)


def test_resume_counts_the_kept_successes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    env, agent = load_env_preset(short_highway(tmp_path)), load_agent_preset("idm")
    run(env, agent, 1, 0, out, progress=False)
    first = (out / "episodes.csv").read_text()
    summary = run(env, agent, 2, 0, out, progress=False, resume=True)
    assert summary.n_resumed == 1
    assert (out / "episodes.csv").read_text().startswith(first)
    assert (summary.episodes, summary.succeeded) == (2, 2)
    _, episodes = read_csv(out / "episodes.csv")
    assert summary.mean_time_to_goal_s == pytest.approx(
        np.mean([float(e["time_to_goal_s"]) for e in episodes])
    )
    assert math.isfinite(summary.lat_accel_p99_mps2)


def test_resume_refuses_a_run_written_without_the_goal_columns(tmp_path: Path) -> None:
    out = tmp_path / "out"
    env, agent = load_env_preset(short_highway(tmp_path)), load_agent_preset("idm")
    run(env, agent, 1, 0, out, progress=False)
    # the episodes.csv of an older version: no success, time_to_goal_s, lat_accel_p99_mps2
    header, rows = read_csv(out / "episodes.csv")
    old = [c for c in header if c not in ("success", "time_to_goal_s", "lat_accel_p99_mps2")]
    with (out / "episodes.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=old, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    before = (out / "episodes.csv").read_text()
    with pytest.raises(ResumeError, match="lacks success, time_to_goal_s, lat_accel_p99_mps2"):
        run(env, agent, 2, 0, out, progress=False, resume=True)
    assert (out / "episodes.csv").read_text() == before
