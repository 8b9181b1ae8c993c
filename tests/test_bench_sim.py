"""The closed-loop latency harness on a tiny input: every promised file, column and check."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path
from typing import Any

import pytest

import esovg_drive.cli as cli
from esovg_drive.bench.sim import (
    FIELDS,
    SimReport,
    SimSettings,
    check_trajectories,
    compare_trajectories,
    configurations,
    read_steps,
    run_sim,
    trajectory_summary,
)
from esovg_drive.cli import main

TINY = {
    "vehicles": (5, 10),
    "envs": (),
    "rhos_deg": (20.0,),
    "horizons_m": (60.0,),
    "n_seeds": 1,
    "max_steps": 6,
}


NON_NEGATIVE = (
    "plan_p50_ms", "plan_p99_ms", "env_step_p50_ms", "cspace_mean_ms", "filter_p50_ms",
    "graph_p50_ms", "search_p50_ms", "validate_mean_ms", "obstacles_total_mean",
    "plan_share_of_env_step", "mean_speed_mps",
)  # fmt: skip


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    width, height = struct.unpack(">II", data[16:24])
    return width, height


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimSettings, SimReport, Path]:
    out = tmp_path_factory.mktemp("bench-sim")
    settings = SimSettings(**TINY)
    return settings, run_sim(settings, out, progress=False), out


def test_configurations_are_named_variants_of_the_presets() -> None:
    settings = SimSettings(vehicles=(5, 10), envs=("merge",), rhos_deg=(20.0, 30.0),
                           horizons_m=(60.0, 90.0))  # fmt: skip
    configs = configurations(settings)
    assert len(configs) == 3 * 2 * 3  # env variants x horizons x (two rhos + vg)
    assert len({c.name for c in configs}) == len(configs)
    by_name = {c.name: c for c in configs}
    c = by_name["highway-v10--esovg-r30--h90"]
    assert c.env.config["vehicles_count"] == 10 and c.env.name == "highway-v10"
    assert c.env.config["lanes_count"] == 4  # the rest of the preset's config is kept
    assert (c.agent.planner.method, c.agent.planner.rho_deg, c.agent.planner.horizon_m) == (
        "esovg", 30.0, 90.0,
    )  # fmt: skip
    assert c.is_density and c.env_preset == "highway"
    vg = by_name["merge--vg--h60"]
    assert vg.method == "vg" and vg.rho_deg is None and not vg.is_density
    assert vg.env.config == configurations(SimSettings(vehicles=(), envs=("merge",)))[0].env.config


def test_run_sim_writes_every_file(tiny_run: tuple[SimSettings, SimReport, Path]) -> None:
    settings, report, out = tiny_run
    configs = configurations(settings)
    fields, rows = read_csv(report.csv_path)
    assert tuple(fields) == FIELDS
    assert len(rows) == len(configs) * settings.n_seeds
    assert {r["config"] for r in rows} == {c.name for c in configs}
    for r in rows:
        assert r["failed"] == "False"
        assert int(r["steps"]) == settings.max_steps
        for key in NON_NEGATIVE:
            assert float(r[key]) >= 0.0, key
        assert float(r["plan_p50_ms"]) <= float(r["plan_p95_ms"]) <= float(r["plan_p99_ms"])
        assert float(r["plan_p99_ms"]) <= float(r["plan_max_ms"])
        assert float(r["obstacles_considered_mean"]) <= float(r["obstacles_total_mean"])
        expected = "" if r["method"] == "vg" else "True"
        assert r["same_trajectory_as_vg"] == expected
    summary_fields, pooled = read_csv(report.summary_path)
    assert tuple(summary_fields) == FIELDS
    assert [r["config"] for r in pooled] == [c.name for c in configs]
    assert all(r["seed"] == "all" for r in pooled)
    for c in configs:  # every configuration ran through runner.run into its own folder
        assert {p.name for p in (out / "runs" / c.name).iterdir()} >= {
            "episodes.csv", "steps.csv", "run.json",
        }  # fmt: skip

    header = json.loads(report.header_path.read_text())
    for key in ("host", "cpu", "python", "numpy", "shapely", "geos", "settings", "packages"):
        assert key in header
    assert {"gymnasium", "highway-env"} <= set(header["packages"])
    assert header["workers"] == 1 and header["seeds"] == [0]
    assert header["duration_s"] >= 0 and "load_average_start" in header
    assert header["settings"]["max_steps"] == settings.max_steps

    table = report.table_path.read_text()
    for c in configs:
        assert f"| {c.name} |" in table
    assert "Traffic density" in table and "| 5 | 60 |" in table and "| 10 | 60 |" in table
    assert "same trajectory in all 2 episodes" in table

    assert {p.name for p in report.plots} == {
        "latency_vs_vehicles.png", "latency_cdf.png", "considered_vs_total.png",
    }  # fmt: skip
    for plot in report.plots:
        assert plot.stat().st_size > 5000
        width, height = png_size(plot)
        assert 400 <= width <= 2000 and 300 <= height <= 1500


def test_trajectory_check_runs_and_matches(tiny_run: tuple[SimSettings, SimReport, Path]) -> None:
    settings, report, _ = tiny_run
    assert report.mismatches == 0 and report.failed == 0
    assert len(report.checks) == len(settings.vehicles) * settings.n_seeds
    for check in report.checks:
        assert check.matches and check.max_offset_m == 0.0 and check.first_offset_step is None
        assert check.vg_config.endswith("--vg--h60") and check.n_steps == check.n_steps_vg


def test_trajectory_check_reports_a_tampered_log(
    tiny_run: tuple[SimSettings, SimReport, Path],
) -> None:
    settings, _, out = tiny_run
    configs = configurations(settings)
    steps = {c.name: read_steps(out / "runs" / c.name) for c in configs}
    assert all(check.matches for check in check_trajectories(configs, steps, settings.seeds))

    victim = configs[0].name
    tampered: dict[str, Any] = dict(steps)
    episode = [dict(s) for s in steps[victim][0]]
    episode[3]["y_m"] += 0.01
    tampered[victim] = {0: episode}
    checks = check_trajectories(configs, tampered, settings.seeds)
    bad = [c for c in checks if not c.matches]
    assert [(c.config, c.seed, c.first_offset_step) for c in bad] == [(victim, 0, 3)]
    assert bad[0].max_offset_m == pytest.approx(0.01)
    assert "1 of 2 ESOVG episodes DIFFER" in trajectory_summary(checks)
    # The same offset is within a looser tolerance.
    assert all(c.matches for c in check_trajectories(configs, tampered, settings.seeds, 0.1))

    short = steps[victim][0][:-1]
    matches, offset, first = compare_trajectories(short, steps[victim][0])
    assert (matches, offset, first) == (False, 0.0, len(short))
    assert compare_trajectories([], [])[0] is False


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"vehicles": (0, 10)}, "vehicles"),
        ({"vehicles": (10, 10)}, "vehicles"),
        ({"vehicles": (), "envs": ()}, "vehicles"),
        ({"envs": ("nosuchenv",)}, "envs"),
        ({"density_env": "nosuchenv"}, "density_env"),
        ({"rhos_deg": (20.0, 95.0)}, "rhos_deg"),
        ({"rhos_deg": (), "vg": False}, "rhos_deg"),
        ({"rhos_deg": (20, 20.0)}, "rhos_deg"),
        ({"vg": "yes"}, "vg"),
        ({"horizons_m": ()}, "horizons_m"),
        ({"horizons_m": (60.0, 60.0)}, "horizons_m"),
        ({"horizons_m": (60.0, -1.0)}, "horizons_m"),
        ({"n_seeds": 0}, "n_seeds"),
        ({"max_steps": 0}, "max_steps"),
        ({"first_seed": 1.5}, "first_seed"),
        ({"position_tol_m": -1.0}, "position_tol_m"),
        ({"workers": 0}, "workers"),
        ({"esovg_agent": "nosuchagent"}, "esovg_agent"),
    ],
)
def test_settings_reject_bad_values(changes: dict[str, Any], field: str) -> None:
    with pytest.raises(ValueError, match=f"^{field}: "):
        SimSettings(**changes)


def test_quick_settings_are_small() -> None:
    quick = SimSettings.quick()
    full = SimSettings()
    assert len(configurations(quick)) < len(configurations(full))
    assert quick.n_seeds * quick.max_steps < full.n_seeds * full.max_steps
    assert SimSettings.quick(n_seeds=2).n_seeds == 2


def test_cli_bench_sim(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "sim", "--vehicles", "5", "--envs", "", "--rhos", "20", "--horizons"]
    args += ["60", "--seeds", "1", "--max-steps", "5", "--no-progress", "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "highway-v5--esovg-r20--h60" in out and "same trajectory in all 1 episodes" in out
    for name in ("sim.csv", "sim_summary.csv", "sim.md", "sim_header.json", "latency_cdf.png"):
        assert (tmp_path / name).exists(), name


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rhos", "95"], "rhos_deg"),
        (["--seeds", "0"], "n_seeds"),
        (["--envs", "nosuchenv"], "envs"),
        (["--vehicles", "0"], "vehicles"),
    ],
)
def test_cli_bench_sim_rejects_bad_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    code = main(["bench", "sim", "--no-progress", "--out", str(tmp_path), *args])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "sim.csv").exists()


@pytest.mark.parametrize(("extra", "quick"), [([], True), (["--full"], False)])
def test_cli_bench_runs_static_and_sim(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: list[str], quick: bool
) -> None:
    seen: list[tuple[str, bool, Path, bool]] = []

    def fake(name: str, code: int) -> Any:
        def run(args: Any) -> int:
            seen.append((name, args.quick, args.out, args.no_progress))
            return code

        return run

    monkeypatch.setattr(cli, "_run_static", fake("static", 0))
    monkeypatch.setattr(cli, "_run_sim", fake("sim", 1))
    code = main(["bench", "--out", str(tmp_path), "--no-progress", *extra])
    assert code == 1  # the worse of the two
    assert seen == [
        ("static", quick, tmp_path / "static", True),
        ("sim", quick, tmp_path / "sim", True),
    ]
