"""``esovg-drive report``: results pages made from run folders, never typed in."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from esovg_drive.cli import main
from esovg_drive.report import ReportError, load_run, report, same_trajectories

EPISODE = ("episode", "seed", "crashed", "offroad", "failed", "success", "time_to_goal_s",
           "mean_speed_mps", "lat_accel_p99_mps2", "plan_p50_ms", "plan_p99_ms",
           "env_step_p50_ms", "error")  # fmt: skip
STEP = ("episode", "step", "x_m", "y_m", "heading_rad", "speed_mps")


def make_run(
    folder: Path, agent: str, episodes: list[dict], steps: list[dict], fields: tuple = ()
) -> Path:
    folder.mkdir()
    record = {
        "host": "box", "cpu": "cpu", "cpu_count": 2, "python": "3.11", "numpy": "1",
        "shapely": "2", "packages": {"highway-env": "1.12"}, "created_utc": "2026-01-01",
        "provenance": {"command": ["esovg-drive", "run"], "git_commit": "a" * 40,
                       "git_dirty": True},
        "settings": {"env": {"name": "roundabout"}, "agent": {"name": agent}, "workers": 1},
    }  # fmt: skip
    (folder / "run.json").write_text(json.dumps(record))
    tables = (("episodes.csv", (*EPISODE, *fields), episodes), ("steps.csv", STEP, steps))
    for name, columns, rows in tables:
        with (folder / name).open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
    return folder


def episode(k: int, success: bool, crashed: bool = False, **extra) -> dict:
    row = dict.fromkeys(EPISODE, "")
    row.update(episode=k, seed=1000 + k, crashed=crashed, offroad=False, failed=False,
               success=success, time_to_goal_s=10.0 + k if success else "nan",
               mean_speed_mps=5.0 + k, lat_accel_p99_mps2=3.0 + k, plan_p50_ms=1.0,
               plan_p99_ms=2.0 + k, env_step_p50_ms=10.0)  # fmt: skip
    row.update(extra)
    return row


def steps(k: int, xs: list[float]) -> list[dict]:
    return [{"episode": k, "step": j, "x_m": x, "y_m": 0.0, "heading_rad": 0.0, "speed_mps": 1.0}
            for j, x in enumerate(xs)]  # fmt: skip


def test_the_tables_are_the_runs_figures(tmp_path: Path) -> None:
    run = make_run(tmp_path / "a", "esovg", [episode(0, True), episode(1, False, crashed=True),
                                             episode(2, True)], steps(0, [0.0, 1.0]))  # fmt: skip
    page = report([run])
    # 3 episodes, 1 crashed, 2 of 3 succeeded, mean time to goal of the successes (10, 12),
    # mean speed (5, 6, 7), the worst episode's lateral p99 (5)
    assert (
        "| `a` | roundabout | esovg | 3 (1000-1002) | 0 | 1 | 0 | 67 % (2) | 0 (-) | 11.00 | 6.00 "
        "| 5.00 |" in page
    )
    # median p99 / env ratio over episodes: (2, 3, 4) / 10
    assert "| `a` | roundabout | esovg | 1 | 1.00 | 3.00 | 10.00 | 0.300 |" in page
    assert "`esovg-drive run` at commit aaaaaaa (dirty); box (cpu, 2 cores)" in page


def test_episodes_short_of_the_goal_are_counted_with_those_crashed_traffic_blocked(
    tmp_path: Path,
) -> None:
    global EPISODE
    saved = EPISODE
    EPISODE = (*saved, "traffic_crashed")
    try:
        rows = [
            episode(0, True, traffic_crashed=2),  # reached the goal anyway
            episode(1, False, traffic_crashed=3),  # short, with a pile
            episode(2, False, traffic_crashed=0),  # short, no pile
            episode(3, False, crashed=True, traffic_crashed=1),  # crashed: not "short"
        ]
        page = report([make_run(tmp_path / "a", "esovg", rows, steps(0, [0.0]))])
    finally:
        EPISODE = saved
    assert "| 25 % (1) | 2 (1) |" in page


def test_trajectories_are_compared_step_by_step(tmp_path: Path) -> None:
    a = make_run(tmp_path / "a", "esovg", [episode(0, True)], steps(0, [0.0, 1.0, 2.0]))
    b = make_run(tmp_path / "b", "vg", [episode(0, True)], steps(0, [0.0, 1.0, 2.0]))
    c = make_run(tmp_path / "c", "vg", [episode(0, True)], steps(0, [0.0, 1.0, 2.5]))
    assert same_trajectories(load_run(a), load_run(b)) == (1, 3, True)
    assert same_trajectories(load_run(a), load_run(c)) == (1, 3, False)
    assert "identical" in report([a, b], [(a, b)])
    assert "DIFFERENT" in report([a, c], [(a, c)])


def test_a_folder_that_is_no_run_is_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    with pytest.raises(ReportError, match="not a run folder"):
        load_run(tmp_path)
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a run folder" in err
    run = make_run(tmp_path / "a", "esovg", [episode(0, True)], steps(0, [0.0]))
    assert main(["report", str(run), "--compare", str(run)]) == 2
    assert "--compare" in capsys.readouterr().err
    assert main(["report", str(run)]) == 0
    assert "### Outcomes" in capsys.readouterr().out


def test_a_benchmark_folder_is_its_own_tables_and_record(tmp_path: Path) -> None:
    bench = tmp_path / "bench-walls"
    bench.mkdir()
    (bench / "static.md").write_text("## Table 2\n\n| n | ms |\n|---|---|\n| 150 | 680.5 |\n")
    header = {
        "host": "box", "cpu": "cpu", "cpu_count": 2, "python": "3.11", "numpy": "1",
        "shapely": "2", "geos": "3.14", "packages": {"pyvisgraph": "0.2.1"},
        "provenance": {"command": ["esovg-drive", "bench", "static"], "git_commit": "b" * 40,
                       "git_dirty": False, "started_utc": "2026-01-02T03:04:05+00:00",
                       "duration_s": 960.0},
    }  # fmt: skip
    (bench / "static_header.json").write_text(json.dumps(header))
    run = make_run(tmp_path / "a", "esovg", [episode(0, True)], steps(0, [0.0]))
    page = report([bench, run])
    assert page.startswith("### `esovg-drive bench static`: bench-walls\n")
    assert "\n### Table 2\n" in page  # its headings one level down
    assert "| 150 | 680.5 |" in page
    assert (
        "- `bench-walls`: `esovg-drive bench static` at commit bbbbbbb; box (cpu, 2 cores); "
        "python 3.11, numpy 1, shapely 2, GEOS 3.14, pyvisgraph 0.2.1; "
        "2026-01-02T03:04:05+00:00, 16.0 min" in page
    )
    assert page.index("bench-walls") < page.index("### Outcomes")  # then the runs
    assert report([bench]).count("### `esovg-drive bench") == 1
    (bench / "static_header.json").write_text("{")
    with pytest.raises(ReportError, match="unreadable benchmark record"):
        report([bench])


def test_passes_are_tabled_for_runs_that_count_them(tmp_path: Path) -> None:
    counted = ("overtakes", "oncoming_passed", "oncoming_gap_m")
    rows = [
        episode(0, True, overtakes=2, oncoming_passed=1, oncoming_gap_m=1.5),
        episode(1, True, overtakes=0, oncoming_passed=2, oncoming_gap_m=-0.25),
        episode(2, True, overtakes=1, oncoming_passed=0, oncoming_gap_m="inf"),
    ]
    run = make_run(tmp_path / "a", "esovg", rows, steps(0, [0.0]), counted)
    plain = make_run(tmp_path / "b", "idm", [episode(0, True)], steps(0, [0.0]))
    page = report([run, plain])
    assert "| `a` | roundabout | esovg | 1.00 | 3 | -0.25 | 1 |" in page
    assert "| `b` |" not in page.split("### Passes")[1].split("###")[0]
