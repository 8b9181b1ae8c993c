"""The command line never loses data and fails fast (issue 15): an ``--out`` with an earlier
run is refused unless ``--resume`` or ``--overwrite``; a bad argument, preset key, preset id or
environment is one line on stderr and exit status 2, before anything is written; failures,
progress, provenance, number format and the output reference (``docs/output.md``)."""

from __future__ import annotations

import csv
import json
import re
import shutil
from datetime import datetime
from pathlib import Path

import pytest
from test_run_cli import fail_in_episode, read_csv, run_cli, small_env_preset

from esovg_drive import __version__, backends, runner
from esovg_drive.bench import records
from esovg_drive.cli import build_parser, main
from esovg_drive.planner import PlanStatus
from esovg_drive.presets import PresetError, list_presets, load_agent_preset, load_env_preset
from esovg_drive.runner import EPISODE_FIELDS, STEP_FIELDS, BuildError, check_env_preset, run

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "output.md"
RUN = ("--episodes", "1", "--max-steps", "3")


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def one_line_error(err: str, *names: str) -> str:
    """``err`` is one line that names each of ``names``; return it."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def exit_code(args: list[str]) -> int:
    """``main(args)``'s exit status, argparse's own errors included."""
    try:
        return main(args)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture(scope="module")
def earlier(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 1-episode, 3-step run (copy it before changing it)."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    assert run_cli(out, *RUN) == 0
    return out


# --- 1. an --out holding an earlier run ---------------------------------------------------------


def test_run_refuses_an_out_holding_an_earlier_run(earlier: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    shutil.copytree(earlier, out)
    before = snapshot(out)
    capsys.readouterr()
    assert run_cli(out, *RUN, "--seed", "5") == 2
    one_line_error(capsys.readouterr().err, "--out", str(out), "--resume", "--overwrite")
    assert snapshot(out) == before


def test_run_into_an_empty_existing_folder_is_fine(tmp_path: Path) -> None:
    out = tmp_path / "empty"
    out.mkdir()
    assert run_cli(out, *RUN) == 0
    assert (out / "episodes.csv").exists()


def test_overwrite_replaces_the_earlier_run(earlier: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    shutil.copytree(earlier, out)
    (out / "snapshots").mkdir()
    (out / "snapshots" / "ep007_step0001.png").write_bytes(b"old")
    (out / "notes.txt").write_text("mine")  # not a result: kept
    assert run_cli(out, *RUN, "--seed", "5", "--overwrite") == 0
    _, episodes = read_csv(out / "episodes.csv")
    assert [r["seed"] for r in episodes] == ["5"]
    assert not (out / "snapshots" / "ep007_step0001.png").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "run.json").read_text())["settings"]["seed"] == 5


def test_run_refuses_a_video_dir_holding_earlier_videos(tmp_path: Path, capsys) -> None:
    video = tmp_path / "video"
    video.mkdir()
    (video / "episode_000.gif").write_bytes(b"old")
    (video / "notes.txt").write_text("mine")
    out = tmp_path / "out"
    capsys.readouterr()
    assert run_cli(out, *RUN, "--video", str(video)) == 2
    one_line_error(capsys.readouterr().err, "--video", str(video), "--resume", "--overwrite")
    assert (video / "episode_000.gif").read_bytes() == b"old"
    assert not out.exists()
    # A file named as --video is one line too.
    assert run_cli(out, *RUN, "--video", str(video / "notes.txt")) == 2
    one_line_error(capsys.readouterr().err, "--video", "file")


def test_resume_and_overwrite_exclude_each_other(tmp_path: Path, capsys) -> None:
    args = ["run", "--out", str(tmp_path / "o"), "--resume", "--overwrite", "--no-progress"]
    assert exit_code(args) == 2
    one_line_error(capsys.readouterr().err, "--overwrite", "--resume")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("command", "result"),
    [
        (["bench", "static"], "static.csv"),
        (["bench", "sim"], "sim_header.json"),
        (["bench", "sim"], "runs/highway-v5--esovg-r20--h60/run.json"),
        (["bench", "soak"], "soak.json"),
        (["bench", "soak"], "run/episodes.csv"),
    ],
)
def test_benchmarks_refuse_an_out_holding_earlier_results(
    command: list[str], result: str, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    (out / result).parent.mkdir(parents=True)
    (out / result).write_text("earlier")
    before = snapshot(out)
    assert main([*command, "--out", str(out), "--no-progress"]) == 2
    one_line_error(capsys.readouterr().err, "--out", result, "--overwrite")
    assert snapshot(out) == before


def test_bench_refuses_before_either_benchmark_runs(tmp_path: Path, monkeypatch, capsys) -> None:
    from esovg_drive import cli_bench

    ran: list[str] = []
    monkeypatch.setattr(cli_bench, "_run_static", lambda args: ran.append("static") or 0)
    monkeypatch.setattr(cli_bench, "_run_sim", lambda args: ran.append("sim") or 0)
    (tmp_path / "sim").mkdir()
    (tmp_path / "sim" / "sim.csv").write_text("earlier")
    assert main(["bench", "--out", str(tmp_path), "--no-progress"]) == 2
    one_line_error(capsys.readouterr().err, "sim.csv", "--overwrite")
    assert ran == []
    assert main(["bench", "--out", str(tmp_path), "--no-progress", "--overwrite"]) == 0
    assert ran == ["static", "sim"]


def test_bench_static_overwrite_replaces_the_earlier_results(tmp_path: Path, capsys) -> None:
    (tmp_path / "static.csv").write_text("earlier\n")
    (tmp_path / "fig4_esovg_rho.png").write_bytes(b"earlier")
    args = ["bench", "static", "--sizes", "5", "--seeds", "1", "--repeats", "1", "--no-peers"]
    assert main([*args, "--no-progress", "--out", str(tmp_path), "--overwrite"]) == 0
    assert "earlier" not in (tmp_path / "static.csv").read_text()
    assert (tmp_path / "fig4_esovg_rho.png").read_bytes()[:4] == b"\x89PNG"
    header = json.loads((tmp_path / "static_header.json").read_text())
    assert header["provenance"]["duration_s"] > 0  # 9. filled in at the end
    datetime.fromisoformat(header["provenance"]["started_utc"])


# --- 2. an --out that is a file ------------------------------------------------------------------


@pytest.mark.parametrize(
    "command", [["run", *RUN, "--workers", "1"], ["bench", "static"], ["bench", "sim"]]
)
@pytest.mark.parametrize("below", [False, True])
def test_an_out_that_is_a_file_is_one_line(
    command: list[str], below: bool, tmp_path: Path, capsys
) -> None:
    file = tmp_path / "taken"
    file.write_text("keep")
    out = file / "sub" if below else file
    assert main([*command, "--out", str(out), "--no-progress"]) == 2
    one_line_error(capsys.readouterr().err, "--out", str(file), "is a file, not a folder")
    assert file.read_text() == "keep"


# --- 3 and 4. bad presets, bad environments, bad numbers ----------------------------------------


def env_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "preset.toml"
    path.write_text(text)
    return path


def test_a_typo_in_config_names_the_file_the_key_and_the_closest(tmp_path: Path, capsys) -> None:
    preset = env_file(tmp_path, 'id = "esovg_drive/Highway-v0"\n[config]\nvehicle_count = 20\n')
    out = tmp_path / "out"
    assert run_cli(out, *RUN, env=str(preset)) == 2
    one_line_error(
        capsys.readouterr().err, str(preset), "config.vehicle_count", "closest", "vehicles_count"
    )
    assert not out.exists()


def test_a_wrong_type_in_config_fails_once_before_the_first_episode(tmp_path: Path, capsys) -> None:
    preset = env_file(tmp_path, 'id = "esovg_drive/Highway-v0"\n[config]\nlanes_count = "four"\n')
    out = tmp_path / "out"
    assert run_cli(out, "--episodes", "3", "--max-steps", "3", env=str(preset)) == 2
    line = one_line_error(capsys.readouterr().err, "lanes_count")
    assert line.startswith(
        "esovg-drive: error: env preset preset: could not build the environment: TypeError: "
    )
    assert not out.exists()


def test_an_unregistered_id_names_the_key(tmp_path: Path, capsys) -> None:
    preset = env_file(tmp_path, 'id = "esovg_drive/Highwy-v0"\n')
    out = tmp_path / "out"
    assert run_cli(out, *RUN, env=str(preset)) == 2
    one_line_error(capsys.readouterr().err, str(preset), "id:", "esovg_drive/Highway-v0")
    assert not out.exists()


def test_an_agent_that_cannot_be_built_fails_once(tmp_path: Path, capsys) -> None:
    agent = tmp_path / "agent.toml"
    agent.write_text('inherits = "esovg"\nclass = "esovg_drive.planner:PlanResult"\n')
    out = tmp_path / "out"
    assert run_cli(out, *RUN, agent=str(agent)) == 2
    err = capsys.readouterr().err
    line = one_line_error(err, "agent preset agent", "could not build the agent")
    assert "from_preset" in line
    assert not out.exists()


def test_every_shipped_env_preset_passes_the_scenario_check() -> None:
    for name in list_presets("envs"):
        check_env_preset(load_env_preset(name))  # the project's own keys included


def test_run_raises_before_writing(tmp_path: Path) -> None:
    bad = env_file(tmp_path, 'id = "esovg_drive/Highway-v0"\n[config]\nlanes_count = "four"\n')
    agent = load_agent_preset("esovg")
    with pytest.raises(BuildError, match="could not build the environment"):
        run(load_env_preset(bad), agent, 1, 0, tmp_path / "a", progress=False)
    with pytest.raises(PresetError, match=r"config\.vehicle_count"):
        typo = env_file(tmp_path, 'id = "esovg_drive/Highway-v0"\n[config]\nvehicle_count = 2\n')
        run(load_env_preset(typo), agent, 1, 0, tmp_path / "b", progress=False)
    with pytest.raises(ValueError, match="seed"):
        run(load_env_preset("highway"), agent, 1, -1, tmp_path / "c", progress=False)
    assert not any((tmp_path / name).exists() for name in "abc")


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["run", "--seed", "-1"], "--seed"),
        (["run", "--episodes", "0"], "--episodes"),
        (["run", "--max-steps", "0"], "--max-steps"),
        (["run", "--workers", "0"], "--workers"),
        (["run", "--episodes", "ten"], "--episodes"),
        (["bench", "sim", "--seed", "-2"], "--seed"),
        (["bench", "soak", "--episodes", "0"], "--episodes"),
    ],
)
def test_bad_numbers_are_one_line_naming_the_flag(
    args: list[str], flag: str, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "o"
    assert exit_code([*args, "--out", str(out)]) == 2
    one_line_error(capsys.readouterr().err, f"argument {flag}")
    assert not out.exists()


# --- 5. failed episodes --------------------------------------------------------------------------


def test_a_failed_episode_is_one_line_on_stderr_without_progress(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    out = tmp_path / "out"
    seen: dict = {"out": out}
    fail_in_episode(monkeypatch, 1, RuntimeError("planner exploded\nsecond line"), seen)
    code = run_cli(out, "--episodes", "3", "--max-steps", "3", "--seed", "10",
                   env=str(small_env_preset(tmp_path)))  # fmt: skip
    assert code == 1
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        "episode 1 (seed 11) failed: RuntimeError: planner exploded second line"
    ]
    assert [r["episode"] for r in seen["on_disk"]] == ["0"]  # written before the failure
    _, episodes = read_csv(out / "episodes.csv")
    assert [r["failed"] for r in episodes] == ["False", "True", "False"]


# --- 6. progress per step ------------------------------------------------------------------------


def test_the_progress_bar_counts_steps(tmp_path: Path, monkeypatch, capsys) -> None:
    calls: list[tuple[int, int]] = []
    original = runner._Progress.step

    def step(self, episode: int, k: int) -> None:
        calls.append((episode, k))
        original(self, episode, k)

    monkeypatch.setattr(runner._Progress, "step", step)
    env = load_env_preset(small_env_preset(tmp_path))
    run(env, load_agent_preset("esovg"), 2, 0, tmp_path / "out", progress=True, max_steps=3)
    assert calls == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
    err = capsys.readouterr().err
    assert "6/6" in err and "step" in err
    assert "episodes=2/2" in err and "failed=0" in err


def test_the_step_limit_without_max_steps_is_the_env_duration(tmp_path: Path) -> None:
    env = runner.make_env(load_env_preset("merge"))
    try:
        assert runner.episode_limit(env, None) == 20 * 15  # 20 s at 15 steps per second
        assert runner.episode_limit(env, 7) == 7
    finally:
        env.close()


def test_worker_processes_report_their_steps(tmp_path: Path, monkeypatch) -> None:
    """What a pool worker does (here, in this process): it writes each episode's steps
    played into the shared array the parent's progress bar reads."""
    import multiprocessing

    monkeypatch.setattr(backends, "_worker", None)
    monkeypatch.setattr(backends, "_step_counts", None)
    env, agent = load_env_preset(small_env_preset(tmp_path)), load_agent_preset("esovg")
    counts = multiprocessing.RawArray("q", 3)
    backends.prepare_worker(env, agent, None, counts)
    try:
        job = backends.EpisodeJob(env, agent, 2, 7, 4, tmp_path)
        result = backends.play_job(job)
    finally:
        if backends._worker is not None:
            backends._worker.close()
    assert len(result.steps) == 4
    assert list(counts) == [0, 0, 4]


# --- 7. small ones -------------------------------------------------------------------------------


def test_version(capsys) -> None:
    assert exit_code(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"esovg-drive {__version__}"


def subparsers(parser) -> list:
    import argparse

    found = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found += subparsers(sub)
    return found


def test_help_shows_every_default() -> None:
    import argparse

    for parser in subparsers(build_parser()):
        formatter = parser._get_formatter()
        for action in parser._actions:
            if not action.option_strings or action.default == argparse.SUPPRESS:
                continue  # --help, --version
            if action.default is None or isinstance(action.default, bool) or action.default == []:
                continue  # a flag, or no default to show
            shown = formatter._get_help_string(action) or ""
            assert "default" in shown, (parser.prog, action.dest)
    run_help = next(p for p in subparsers(build_parser()) if p.prog == "esovg-drive run")
    text = " ".join(run_help.format_help().split())
    for shown in ("(default: 10)", "(default: highway)", "(default: 0)", "(default: no limit)"):
        assert shown in text, shown


def test_one_worker_is_singular_and_not_under_load(tmp_path: Path, capsys) -> None:
    code = run_cli(tmp_path / "out", "--episodes", "1", "--max-steps", "2", "--workers", "2",
                   env=str(small_env_preset(tmp_path)))  # fmt: skip
    assert code == 0
    captured = capsys.readouterr()
    assert "(local backend, 1 worker process)" in captured.out
    assert "share" not in captured.err and "under load" not in captured.err


def decimals(text: str) -> int:
    return len(text.split(".")[1]) if re.fullmatch(r"-?\d+\.\d+", text) else 0


def test_real_numbers_are_rounded_per_column_kind(earlier: Path) -> None:
    assert (runner.MS_DECIMALS, runner.DECIMALS) == (4, 6)  # as docs/output.md says
    assert runner.csv_row({"plan_ms": 1.23456789, "x_m": 1.23456789, "n": 3}) == {
        "plan_ms": 1.2346, "x_m": 1.234568, "n": 3
    }
    for name in ("episodes.csv", "steps.csv"):
        _, rows = read_csv(earlier / name)
        for row in rows:
            for key, value in row.items():
                limit = runner.MS_DECIMALS if key.endswith("_ms") else runner.DECIMALS
                assert decimals(value) <= limit, (name, key, value)
    _, steps = read_csv(earlier / "steps.csv")
    assert any(decimals(s["x_m"]) > 4 for s in steps)  # more than the ms columns' 4


def test_an_agent_that_does_not_plan_leaves_the_path_columns_empty(tmp_path: Path) -> None:
    out = tmp_path / "idm"
    assert run_cli(out, *RUN, env=str(small_env_preset(tmp_path)), agent="idm") == 0
    _, steps = read_csv(out / "steps.csv")
    assert len(steps) == 3
    assert {(s["path_found"], s["path_length_m"], s["status"]) for s in steps} == {("", "", "idm")}
    _, episodes = read_csv(out / "episodes.csv")
    assert episodes[0]["n_no_path"] == ""


def test_a_planning_agent_fills_the_path_columns(earlier: Path) -> None:
    _, steps = read_csv(earlier / "steps.csv")
    assert all(s["path_found"] in ("True", "False") for s in steps)
    _, episodes = read_csv(earlier / "episodes.csv")
    assert episodes[0]["n_no_path"].isdigit()


# --- 8 and 9. the sim benchmark's terminal summary, and provenance -------------------------------


@pytest.fixture(scope="module")
def tiny_sim(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("sim")
    args = ["bench", "sim", "--vehicles", "5", "--envs", "", "--obstacles", ""]
    args += ["--rhos", "20", "--horizons", "60"]
    args += ["--seeds", "1", "--max-steps", "3", "--no-progress", "--out", str(out)]
    import contextlib
    import io

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(args) == 0
    return out, printed.getvalue()


def table_columns(text: str) -> list[int]:
    """Columns of each markdown table row in ``text``."""
    return [line.count("|") - 1 for line in text.splitlines() if line.startswith("|")]


def test_bench_sim_prints_a_narrow_summary(tiny_sim: tuple[Path, str]) -> None:
    out, printed = tiny_sim
    assert table_columns(printed) and max(table_columns(printed)) <= 8
    assert max(table_columns((out / "sim.md").read_text())) >= 20  # the wide table: in the file
    assert str(out / "sim_pairs.csv") in printed


def test_bench_sim_records_start_and_duration(tiny_sim: tuple[Path, str], capsys) -> None:
    out, _ = tiny_sim
    header = json.loads((out / "sim_header.json").read_text())
    prov = header["provenance"]
    datetime.fromisoformat(prov["started_utc"])
    assert prov["duration_s"] > 0
    run_record = json.loads(next((out / "runs").glob("*/run.json")).read_text())
    assert run_record["provenance"]["duration_s"] is not None
    # and running it again into the same folder is refused
    before = snapshot(out)
    assert main(["bench", "sim", "--out", str(out), "--no-progress"]) == 2
    one_line_error(capsys.readouterr().err, "--overwrite")
    assert snapshot(out) == before


def test_run_json_is_written_at_the_start_and_updated_at_the_end(tmp_path: Path) -> None:
    out = tmp_path / "out"
    during: list[dict] = []

    def look(result) -> None:
        during.append(json.loads((out / "run.json").read_text())["provenance"])

    env = load_env_preset(small_env_preset(tmp_path))
    run(env, load_agent_preset("esovg"), 1, 0, out, progress=False, max_steps=2, on_episode=look)
    assert during[0]["duration_s"] is None  # what an interrupted run keeps
    prov = json.loads((out / "run.json").read_text())["provenance"]
    assert prov["started_utc"] == during[0]["started_utc"]
    assert datetime.fromisoformat(prov["started_utc"]).utcoffset().total_seconds() == 0
    assert prov["duration_s"] > 0
    for key in ("version", "git_commit", "git_dirty", "command", "cwd"):
        assert key in prov


# --- 10. docs/output.md --------------------------------------------------------------------------


def doc_table(heading: str) -> list[str]:
    """The first cells (in backticks) of the table under ``## heading`` in docs/output.md."""
    text = DOC.read_text(encoding="utf-8")
    section = text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| `([^`]+)` \|", section, flags=re.MULTILINE)


def test_the_output_reference_lists_exactly_the_columns_written(earlier: Path) -> None:
    for name, fields in (("episodes.csv", EPISODE_FIELDS), ("steps.csv", STEP_FIELDS)):
        with (earlier / name).open(newline="") as f:
            header = next(csv.reader(f))
        assert doc_table(f"`{name}`") == header == list(fields), name


def test_the_output_reference_lists_every_status() -> None:
    logged = {status.value for status in PlanStatus}
    pattern = re.compile(r'status\s*=\s*"(\w+)"(?:\s+if\s.+\selse\s+"(\w+)")?')
    for path in (REPO / "esovg_drive").rglob("*.py"):
        for match in pattern.finditer(path.read_text(encoding="utf-8")):
            logged |= {g for g in match.groups() if g}
    assert {"found", "no_free_target", "idm"} <= logged
    assert set(doc_table("`status` values")) == logged


def test_the_earlier_run_patterns_are_the_files_a_run_writes(earlier: Path) -> None:
    assert records.earlier_results(earlier, runner.RESULT_PATTERNS) == sorted(
        earlier / name for name in ("episodes.csv", "run.json", "steps.csv")
    )
