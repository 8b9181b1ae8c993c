"""Runs at scale: worker processes, Ray, faults, resume and the soak benchmark."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import pytest
from fault_agents import FAULTS, PidObserverFactory, faulty_agent_preset
from test_run_cli import read_csv, run_cli, small_env_preset, without_timings

from esovg_drive.backends import BackendError
from esovg_drive.cli import main
from esovg_drive.presets import load_agent_preset, load_env_preset
from esovg_drive.runner import run

EPISODES, MAX_STEPS, SEED = 4, 10, 5


def same_rows(a: Path, b: Path) -> None:
    """Both runs' CSVs hold the same columns and rows, timing columns aside."""
    for name in ("episodes.csv", "steps.csv"):
        columns_a, rows_a = read_csv(a / name)
        columns_b, rows_b = read_csv(b / name)
        assert columns_a == columns_b, name
        assert without_timings(rows_a) == without_timings(rows_b), name


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("serial") / "out"
    assert run_cli(out, "--episodes", str(EPISODES), "--max-steps", str(MAX_STEPS),
                   "--seed", str(SEED), "--workers", "1") == 0  # fmt: skip
    return out


# --- workers ------------------------------------------------------------------------------------


def test_two_workers_write_the_serial_files(serial_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "parallel"
    summary = run(
        load_env_preset("highway"),
        load_agent_preset("esovg"),
        EPISODES,
        SEED,
        out,
        progress=False,
        max_steps=MAX_STEPS,
        observer=PidObserverFactory(),
        workers=2,
    )
    assert (summary.episodes, summary.failed, summary.workers) == (EPISODES, 0, 2)
    same_rows(serial_run, out)
    _, episodes = read_csv(out / "episodes.csv")
    assert [int(r["episode"]) for r in episodes] == list(range(EPISODES))
    settings = json.loads((out / "run.json").read_text())["settings"]
    assert (settings["workers"], settings["backend"], settings["in_process"]) == (2, "local", False)
    assert settings["latency_under_load"] is True
    # the observer factory went to the workers: each episode observed, none in this process
    notes = [(out / f"observer-{i}.txt").read_text().split() for i in range(EPISODES)]
    assert all(int(steps) == MAX_STEPS for _, steps in notes)
    pids = {int(pid) for pid, _ in notes}
    assert os.getpid() not in pids
    assert 1 <= len(pids) <= 2  # each worker kept its env and agent between episodes


def test_the_cli_notes_that_latencies_are_measured_under_load(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert run_cli(out, "--episodes", "2", "--max-steps", "3", "--workers", "2",
                   env=str(small_env_preset(tmp_path))) == 0  # fmt: skip
    captured = capsys.readouterr()
    assert "measured under load" in captured.err
    assert "2 worker processes" in captured.out


# --- faults -------------------------------------------------------------------------------------


def test_raising_exiting_and_killed_workers_are_recorded_and_the_run_goes_on(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    agent = faulty_agent_preset(tmp_path)
    code = run_cli(out, "--episodes", "5", "--max-steps", "5", "--seed", "10", "--workers", "2",
                   env=str(small_env_preset(tmp_path)), agent=str(agent))  # fmt: skip
    assert code == 1
    _, episodes = read_csv(out / "episodes.csv")
    assert [int(r["episode"]) for r in episodes] == [0, 1, 2, 3, 4]
    assert [int(r["seed"]) for r in episodes] == [10, 11, 12, 13, 14]
    assert [r["failed"] for r in episodes] == ["False", "True", "True", "True", "False"]
    assert FAULTS[11] == "raise" and "RuntimeError: planner exploded" in episodes[1]["error"]
    assert FAULTS[12] == "exit" and "WorkerDied" in episodes[2]["error"]
    assert "exit code 3" in episodes[2]["error"]
    assert FAULTS[13] == "sigkill" and "SIGKILL" in episodes[3]["error"]
    assert episodes[4]["steps"] == "5"  # played by a replacement worker
    _, steps = read_csv(out / "steps.csv")
    assert sorted({int(s["episode"]) for s in steps}) == [0, 4]


def test_an_episode_past_its_time_limit_is_recorded(tmp_path: Path) -> None:
    out = tmp_path / "out"
    agent = faulty_agent_preset(tmp_path)
    code = run_cli(out, "--episodes", "3", "--max-steps", "4", "--seed", "20", "--workers", "1",
                   "--episode-timeout", "10", env=str(small_env_preset(tmp_path)),
                   agent=str(agent))  # fmt: skip
    assert code == 1
    _, episodes = read_csv(out / "episodes.csv")
    assert FAULTS[21] == "hang"
    assert [r["failed"] for r in episodes] == ["False", "True", "False"]
    assert "EpisodeTimeout" in episodes[1]["error"] and "10 s" in episodes[1]["error"]
    assert episodes[1]["seed"] == "21"
    assert episodes[2]["steps"] == "4"
    settings = json.loads((out / "run.json").read_text())["settings"]
    assert (settings["episode_timeout_s"], settings["in_process"]) == (10.0, False)


# --- resume -------------------------------------------------------------------------------------


def raw_lines(path: Path) -> list[str]:
    with path.open(newline="") as f:
        return f.readlines()


def write_raw(path: Path, text: str) -> None:
    with path.open("w", newline="") as f:
        f.write(text)


def interrupt(full: Path, into: Path, finished: int) -> None:
    """``into``: the files of ``full`` as a run killed while writing episode ``finished``
    would leave them, torn half-rows at the ends of both CSVs."""
    shutil.copytree(full, into)
    lines = raw_lines(full / "episodes.csv")
    torn = lines[1 + finished][: len(lines[1 + finished]) // 2]
    write_raw(into / "episodes.csv", "".join(lines[: 1 + finished]) + torn)
    steps = raw_lines(full / "steps.csv")
    keep = 1 + (finished + 1) * MAX_STEPS - 3  # part of the next episode's steps, then torn
    write_raw(into / "steps.csv", "".join(steps[:keep]) + steps[keep][:9])


def test_resume_after_an_interruption_gives_the_uninterrupted_files(
    serial_run: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    interrupt(serial_run, out, finished=2)
    code = run_cli(out, "--episodes", str(EPISODES), "--max-steps", str(MAX_STEPS),
                   "--seed", str(SEED), "--workers", "2", "--resume")  # fmt: skip
    assert code == 0
    assert "2 episodes resumed" in capsys.readouterr().out
    same_rows(serial_run, out)
    # the kept rows are the old ones, timings included
    _, old = read_csv(serial_run / "episodes.csv")
    _, new = read_csv(out / "episodes.csv")
    assert new[:2] == old[:2]
    assert json.loads((out / "run.json").read_text())["settings"]["n_resumed"] == 2
    # resuming a finished run plays nothing and changes no row
    before = (out / "episodes.csv").read_text(), (out / "steps.csv").read_text()
    assert run_cli(out, "--episodes", str(EPISODES), "--max-steps", str(MAX_STEPS),
                   "--seed", str(SEED), "--resume") == 0  # fmt: skip
    assert ((out / "episodes.csv").read_text(), (out / "steps.csv").read_text()) == before


def test_resume_refuses_other_settings_naming_them(
    serial_run: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    shutil.copytree(serial_run, out)
    before = (out / "episodes.csv").read_text()
    code = run_cli(out, "--episodes", str(EPISODES), "--max-steps", "7", "--seed", "99",
                   "--resume", agent="vg")  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "resume" in err
    for key in ("seed", "max_steps", "agent.settings.planning.method", "agent.name"):
        assert key in err
    assert (out / "episodes.csv").read_text() == before


def test_resume_refuses_fewer_episodes_than_the_folder_holds(
    serial_run: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    shutil.copytree(serial_run, out)
    before = (out / "episodes.csv").read_text()
    code = run_cli(out, "--episodes", str(EPISODES - 1), "--max-steps", str(MAX_STEPS),
                   "--seed", str(SEED), "--resume", "--workers", "1")  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "--episodes" in err
    assert f"--episodes {EPISODES} or more" in err
    assert (out / "episodes.csv").read_text() == before


# --- ray ----------------------------------------------------------------------------------------


def test_the_ray_backend_gives_the_serial_episode_rows(serial_run: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason='ray is not installed (pip install "esovg-drive[ray]")')
    out = tmp_path / "ray"
    summary = run(
        load_env_preset("highway"),
        load_agent_preset("esovg"),
        EPISODES,
        SEED,
        out,
        progress=False,
        max_steps=MAX_STEPS,
        workers=2,
        backend="ray",
    )
    assert (summary.failed, summary.backend) == (0, "ray")
    same_rows(serial_run, out)
    settings = json.loads((out / "run.json").read_text())["settings"]
    assert settings["backend"] == "ray"


# --- bad arguments ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--workers", "0"], "--workers"),
        (["--workers", "two"], "--workers"),
        (["--backend", "dask"], "--backend"),
        (["--episode-timeout", "-1"], "--episode-timeout"),
        (["--address", "auto"], "--address"),
    ],
)
def test_bad_scale_flags_exit_2_naming_the_flag(args, flag, tmp_path: Path, capsys) -> None:
    out = tmp_path / "o"
    try:
        code = main(["run", "--out", str(out), "--no-progress", *args])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    assert flag in capsys.readouterr().err
    assert not out.exists()


def test_the_ray_backend_without_ray_names_the_flag(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    out = tmp_path / "o"
    assert run_cli(out, "--backend", "ray", "--episodes", "1") == 2
    err = capsys.readouterr().err
    assert "--backend ray" in err and "esovg-drive[ray]" in err
    assert not out.exists()


def test_run_rejects_bad_workers_and_backend() -> None:
    env, agent = load_env_preset("highway"), load_agent_preset("esovg")
    with pytest.raises(ValueError, match="workers"):
        run(env, agent, 1, 0, Path("unused"), workers=0)
    with pytest.raises(BackendError, match="backend"):
        run(env, agent, 1, 0, Path("unused"), backend="threads")
    assert not Path("unused").exists()


# --- the soak benchmark -------------------------------------------------------------------------


def test_bench_soak_writes_samples_header_and_plot(tmp_path: Path, capsys) -> None:
    out = tmp_path / "soak"
    args = ["bench", "soak", "--episodes", "4", "--max-steps", "3", "--workers", "1"]
    assert main([*args, "--sample-every", "2", "--out", str(out), "--no-progress"]) == 0
    columns, samples = read_csv(out / "soak.csv")
    assert columns[:3] == ["episode", "elapsed_s", "parent_rss_mb"]
    assert [int(s["episode"]) for s in samples] == [0, 1, 2, 4]
    assert all(float(s["parent_rss_mb"]) > 0 for s in samples)
    header = json.loads((out / "soak.json").read_text())
    assert header["settings"]["episodes"] == 4
    assert header["figures"]["peak_parent_rss_mb"] > 0
    assert (out / "soak.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _, episodes = read_csv(out / "run" / "episodes.csv")
    assert len(episodes) == 4
    assert "peak RSS" in capsys.readouterr().out
