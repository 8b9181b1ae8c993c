"""Headless runs (``esovg_drive.runner``) through ``esovg-drive run`` (``esovg_drive.cli``)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import shapely

import esovg_drive.agents
from esovg_drive.cli import main
from esovg_drive.presets import list_presets, load_agent_preset, load_env_preset
from esovg_drive.runner import TIMING_FIELDS, make_env, run_episode

EPISODE_COLUMNS = {
    "episode", "seed", "steps", "crashed", "offroad", "distance_m", "mean_speed_mps",
    "plan_p50_ms", "plan_p99_ms", "plan_max_ms", "env_step_p50_ms", "mean_considered",
    "mean_total", "n_no_path",
}  # fmt: skip
STEP_COLUMNS = {
    "episode", "step", "plan_ms", "env_step_ms", "obstacles_total", "obstacles_considered",
    "rho_deg", "path_found", "path_length_m", "speed_mps", "crashed",
}  # fmt: skip


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def run_cli(out: Path, *extra: str, env: str = "highway", agent: str = "esovg") -> int:
    """``esovg-drive run`` in this process (``--workers 1``: monkeypatched agents apply)."""
    args = ["run", "--env", env, "--agent", agent, "--out", str(out), "--no-progress"]
    workers = [] if "--workers" in extra else ["--workers", "1"]
    return main([*args, *workers, *extra])


def small_env_preset(tmp_path: Path, vehicles: int = 5) -> Path:
    path = tmp_path / "tiny-highway.toml"
    path.write_text(
        'description = "a highway with little traffic"\n'
        'id = "esovg_drive/Highway-v0"\n'
        "[config]\n"
        f"vehicles_count = {vehicles}\n"
    )
    return path


def without_timings(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in TIMING_FIELDS} for row in rows]


@pytest.fixture(scope="module")
def highway_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    out = tmp_path_factory.mktemp("run") / "out"
    code = run_cli(out, "--episodes", "2", "--max-steps", "15", "--seed", "3")
    return code, out


# --- what a run writes --------------------------------------------------------------------------


def test_run_returns_0_and_writes_the_three_files(highway_run) -> None:
    code, out = highway_run
    assert code == 0
    assert {p.name for p in out.iterdir()} >= {"episodes.csv", "steps.csv", "run.json"}


def test_episodes_csv_has_one_row_per_episode(highway_run) -> None:
    _, out = highway_run
    columns, rows = read_csv(out / "episodes.csv")
    assert set(columns) >= EPISODE_COLUMNS
    assert [int(r["episode"]) for r in rows] == [0, 1]
    assert [int(r["seed"]) for r in rows] == [3, 4]
    for r in rows:
        assert r["failed"] == "False"
        assert 1 <= int(r["steps"]) <= 15


def test_steps_csv_has_one_row_per_step_and_agrees_with_episodes(highway_run) -> None:
    _, out = highway_run
    columns, steps = read_csv(out / "steps.csv")
    assert set(columns) >= STEP_COLUMNS
    _, episodes = read_csv(out / "episodes.csv")
    for ep in episodes:
        mine = [s for s in steps if s["episode"] == ep["episode"]]
        assert len(mine) == int(ep["steps"])
        assert [int(s["step"]) for s in mine] == list(range(len(mine)))
        if ep["truncated"] == "True" and ep["crashed"] == "False":
            assert len(mine) == 15  # the --max-steps cap
        speeds = [float(s["speed_mps"]) for s in mine]
        assert float(ep["mean_speed_mps"]) == pytest.approx(np.mean(speeds))
        total = [int(s["obstacles_total"]) for s in mine]
        considered = [int(s["obstacles_considered"]) for s in mine]
        assert float(ep["mean_total"]) == pytest.approx(np.mean(total))
        assert float(ep["mean_considered"]) == pytest.approx(np.mean(considered))
        assert all(c <= t for c, t in zip(considered, total, strict=True))
        assert int(ep["n_no_path"]) == sum(s["path_found"] == "False" for s in mine)
        assert ep["crashed"] == mine[-1]["crashed"]
        plan = [float(s["plan_ms"]) for s in mine]
        assert float(ep["plan_max_ms"]) == pytest.approx(max(plan), abs=1e-3)
        p50, p99, pmax = (float(ep[k]) for k in ("plan_p50_ms", "plan_p99_ms", "plan_max_ms"))
        assert 0 < p50 <= p99 <= pmax
        assert float(ep["env_step_p50_ms"]) > 0
        # distance: the logged positions, plus the first step from the start (< 40 m/s / 15)
        xy = np.array([[float(s["x_m"]), float(s["y_m"])] for s in mine])
        logged = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
        assert 0.0 <= float(ep["distance_m"]) - logged <= 40.0 / 15.0 + 1e-6
        for s in mine:
            if s["path_found"] == "True":
                assert math.isfinite(float(s["path_length_m"]))


def test_run_json_records_presets_and_versions(highway_run) -> None:
    _, out = highway_run
    record = json.loads((out / "run.json").read_text())
    assert record["python"] == sys.version.split()[0]
    assert record["numpy"] == np.__version__
    assert record["shapely"] == shapely.__version__
    for dist in ("gymnasium", "highway-env"):
        assert record["packages"][dist] == metadata.version(dist)
    settings = record["settings"]
    env, agent = settings["env"], settings["agent"]
    highway = load_env_preset("highway")
    assert env["name"] == "highway"
    assert env["id"] == highway.id
    assert env["config"] == dict(highway.config)
    esovg = load_agent_preset("esovg")
    assert agent["name"] == "esovg"
    assert agent["class"] == esovg.agent_class
    assert agent["settings"]["planning"]["method"] == "esovg"
    assert agent["settings"]["targets"]["horizon_m"] == esovg.settings.targets.horizon_m
    speed = agent["settings"]["speed"]["target_speed_mps"]
    assert speed == esovg.settings.speed.target_speed_mps
    assert (settings["episodes"], settings["seed"], settings["max_steps"]) == (2, 3, 15)


def test_the_same_seed_gives_the_same_files_apart_from_timings(highway_run, tmp_path) -> None:
    _, first = highway_run
    again = tmp_path / "again"
    assert run_cli(again, "--episodes", "2", "--max-steps", "15", "--seed", "3") == 0
    for name in ("episodes.csv", "steps.csv"):
        columns_a, rows_a = read_csv(first / name)
        columns_b, rows_b = read_csv(again / name)
        assert columns_a == columns_b
        assert without_timings(rows_a) == without_timings(rows_b)
    # and the check can fail: another seed gives other rows
    other = tmp_path / "other"
    assert run_cli(other, "--episodes", "1", "--max-steps", "15", "--seed", "4") == 0
    _, rows_first = read_csv(first / "steps.csv")
    _, rows_other = read_csv(other / "steps.csv")
    first_ep0 = [r for r in without_timings(rows_first) if r["episode"] == "0"]
    assert first_ep0 != without_timings(rows_other)


def test_an_env_preset_given_by_path(tmp_path: Path) -> None:
    preset = small_env_preset(tmp_path, vehicles=4)
    out = tmp_path / "out"
    assert run_cli(out, "--episodes", "1", "--max-steps", "5", env=str(preset)) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["settings"]["env"]["path"] == str(preset.resolve())
    assert record["settings"]["env"]["config"] == {"vehicles_count": 4}
    _, steps = read_csv(out / "steps.csv")
    assert len(steps) == 5
    assert all(int(s["obstacles_total"]) <= 4 for s in steps)  # only 4 others on the road


# --- errors -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("option", "kind"), [("--env", "envs"), ("--agent", "agents")])
def test_an_unknown_preset_name_exits_2_listing_the_choices(
    option: str, kind: str, tmp_path: Path, capsys
) -> None:
    code = main(["run", option, "no-such-preset", "--out", str(tmp_path / "o"), "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err
    assert "no-such-preset" in err
    choices = list_presets(kind)
    assert len(choices) >= 3
    for name in choices:
        assert name in err
    assert not (tmp_path / "o").exists()


def test_a_bad_env_preset_exits_2_naming_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('id = "esovg_drive/Highway-v0"\nvehicles = 3\n')
    assert run_cli(tmp_path / "o", env=str(bad)) == 2
    err = capsys.readouterr().err
    assert "vehicles" in err
    assert "unknown key" in err


def test_a_bad_agent_preset_exits_2_naming_the_dotted_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad-agent.toml"
    bad.write_text('inherits = "esovg"\n[targets]\nhorizon_metres = 50\n')
    assert run_cli(tmp_path / "o", agent=str(bad)) == 2
    assert "targets.horizon_metres" in capsys.readouterr().err


# --- failures during a run ----------------------------------------------------------------------


def fail_in_episode(monkeypatch, failing: int, exc: BaseException, seen: dict) -> None:
    """Make ``PlanningAgent.act`` raise ``exc`` in episode ``failing`` (counted by resets);
    just before raising, note what ``episodes.csv`` already holds on disk."""
    resets = {"n": -1}
    original_reset = esovg_drive.agents.PlanningAgent.reset
    original_act = esovg_drive.agents.PlanningAgent.act

    def reset(self, env):
        resets["n"] += 1
        return original_reset(self, env)

    def act(self, env):
        if resets["n"] == failing:
            path = seen["out"] / "episodes.csv"
            seen["on_disk"] = read_csv(path)[1] if path.exists() else None
            raise exc
        return original_act(self, env)

    monkeypatch.setattr(esovg_drive.agents.PlanningAgent, "reset", reset)
    monkeypatch.setattr(esovg_drive.agents.PlanningAgent, "act", act)


def test_an_episode_that_raises_is_recorded_and_the_run_goes_on(tmp_path, monkeypatch) -> None:
    out = tmp_path / "out"
    seen: dict = {"out": out}
    fail_in_episode(monkeypatch, 1, RuntimeError("planner exploded"), seen)
    preset = small_env_preset(tmp_path)
    code = run_cli(out, "--episodes", "3", "--max-steps", "5", "--seed", "10", env=str(preset))
    assert code == 1
    _, episodes = read_csv(out / "episodes.csv")
    assert [r["episode"] for r in episodes] == ["0", "1", "2"]
    assert [r["failed"] for r in episodes] == ["False", "True", "False"]
    assert episodes[1]["seed"] == "11"
    assert "RuntimeError" in episodes[1]["error"]
    assert "planner exploded" in episodes[1]["error"]
    assert episodes[2]["steps"] == "5"
    _, steps = read_csv(out / "steps.csv")
    assert sorted({s["episode"] for s in steps}) == ["0", "2"]
    # when episode 1 failed, episode 0's row was on disk already
    assert [r["episode"] for r in seen["on_disk"]] == ["0"]


def test_finished_episodes_stay_on_disk_when_a_run_is_aborted(tmp_path, monkeypatch) -> None:
    out = tmp_path / "out"
    seen: dict = {"out": out}
    fail_in_episode(monkeypatch, 1, KeyboardInterrupt(), seen)
    preset = small_env_preset(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        run_cli(out, "--episodes", "3", "--max-steps", "4", env=str(preset))
    assert [r["episode"] for r in seen["on_disk"]] == ["0"]
    _, episodes = read_csv(out / "episodes.csv")
    assert [(r["episode"], r["steps"], r["failed"]) for r in episodes] == [("0", "4", "False")]
    _, steps = read_csv(out / "steps.csv")
    assert [s["step"] for s in steps] == ["0", "1", "2", "3"]
    assert (out / "run.json").exists()


def test_episodes_csv_counts_the_dropped_polygons(tmp_path) -> None:
    """``n_dropped`` in a run's episode row must add up what the agent reported."""
    reported: list[int] = []

    class Trapped(esovg_drive.agents.PlanningAgent):
        """After each reset, put a car 0.5 m inside of the ego in the outer lane: its
        C-space covers the ego and the only way out crosses the road edge, so the agent
        drops it (see test_agents)."""

        def reset(self, env):
            super().reset(env)
            from highway_env.vehicle.kinematics import Vehicle

            u = env.unwrapped
            lane = u.road.network.get_lane(("0", "1", 0))
            u.vehicle.position = np.asarray(lane.position(300.0, 0.0), dtype=float)
            u.vehicle.heading = 0.0
            u.vehicle.on_state_update()
            other = Vehicle(u.road, np.asarray(lane.position(300.0, 0.5)), 0.0, u.vehicle.speed)
            u.road.vehicles[:] = [u.vehicle, other]

        def act(self, env):
            action = super().act(env)
            reported.append(self.last.n_dropped)
            return action

    env = make_env(load_env_preset(small_env_preset(tmp_path)))
    agent = Trapped(load_agent_preset("esovg").settings)
    result = run_episode(env, agent, episode=0, seed=0, max_steps=3)
    env.close()
    assert sum(reported) >= 1  # the agent did drop a polygon
    assert result.row["n_dropped"] == sum(reported)


# --- the console script -------------------------------------------------------------------------


def test_console_script_runs_from_another_directory(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("esovg-drive")
    assert exe.exists(), f"no console script next to {sys.executable}"
    proc = subprocess.run(
        [
            *(str(exe), "run", "--env", "merge", "--agent", "esovg", "--episodes", "1"),
            *("--max-steps", "5", "--seed", "0", "--out", "out", "--no-progress"),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    assert "merge / esovg" in proc.stdout
    _, steps = read_csv(tmp_path / "out" / "steps.csv")
    assert len(steps) == 5
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["settings"]["env"]["id"] == "esovg_drive/Merge-v0"
