"""The closed-loop latency harness on a tiny input: every promised file, column and check."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path
from typing import Any

import pytest

import esovg_drive.cli_bench as cli_bench
from esovg_drive.bench.sim import (
    FIELDS,
    PAIR_FIELDS,
    SimReport,
    SimSettings,
    check_trajectories,
    compare_trajectories,
    configurations,
    latency_stats,
    needs_graph,
    pair_rows,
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
    stages = c.agent.settings
    assert (stages.planning.method, stages.planning.rho_deg, stages.targets.horizon_m) == (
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


def test_straight_steps_are_logged_and_the_same_for_esovg_and_vg(
    tiny_run: tuple[SimSettings, SimReport, Path],
) -> None:
    settings, report, out = tiny_run
    configs = configurations(settings)
    for c in configs:
        fields, steps = read_csv(out / "runs" / c.name / "steps.csv")
        assert "straight" in fields
        for s in steps:
            assert s["straight"] in ("True", "False")
            if s["straight"] == "True":  # decided by the free straight segment: no graph
                assert int(s["n_plans"]) >= 1
                assert float(s["graph_ms"]) == 0.0 and float(s["search_ms"]) == 0.0
    _, pooled = read_csv(report.summary_path)
    by = {r["config"]: r for r in pooled}
    for r in pooled:
        share = float(r["straight_share"])
        assert 0.0 <= share <= 1.0
        graph_steps = int(r["graph_steps"])
        assert 0 <= graph_steps <= int(r["steps"])
        # a step took the shortcut, built a graph, or made no plan (no free target)
        assert graph_steps <= round((1.0 - share) * int(r["steps"]))
        if graph_steps == 0:
            assert r["plan_graph_p50_ms"] == "nan"
    # VG takes the same shortcut: on the open highway it decides steps too.
    assert any(float(by[c.name]["straight_share"]) > 0 for c in configs if c.method == "vg")
    # Same trajectories, so the same steps are decided by the straight segment.
    steps = {c.name: read_steps(out / "runs" / c.name) for c in configs}
    vg_of = {c.pair_key: c for c in configs if c.method == "vg"}
    for c in configs:
        if c.method != "vg":
            vg = vg_of[c.pair_key]
            assert by[c.name]["straight_share"] == by[vg.name]["straight_share"]
            ours = [s["straight"] for s in steps[c.name][0]]
            assert ours == [s["straight"] for s in steps[vg.name][0]]


def test_pairs_file_compares_esovg_with_vg(tiny_run: tuple[SimSettings, SimReport, Path]) -> None:
    settings, report, _ = tiny_run
    fields, pairs = read_csv(report.pairs_path)
    assert tuple(fields) == PAIR_FIELDS
    esovg = [c for c in configurations(settings) if c.method != "vg"]
    assert [p["config"] for p in pairs] == [c.name for c in esovg]
    for p in pairs:
        assert p["vg_config"].endswith("--vg--h60")
        assert int(p["steps"]) == settings.max_steps * settings.n_seeds
        assert float(p["straight_agree"]) == 1.0
        assert p["esovg_straight_share"] == p["vg_straight_share"]
        assert 0 <= int(p["graph_steps"]) <= int(p["steps"])
        for key in ("p50_ratio", "p99_ratio"):
            assert float(p[key]) > 0
    table = report.table_path.read_text()
    assert "ESOVG versus VG on the same steps" in table and "graph steps" in table
    # The terminal summary stays narrow; the wide per-configuration table is in sim.md.
    assert max(len(line) for line in report.summary.splitlines()) <= 120
    assert "Full tables:" in report.summary


def _step(plan_ms: float, straight: float, n_plans: float = 1.0) -> dict[str, float]:
    step = {k: 0.0 for k in ("env_step_ms", "obstacles_total", "obstacles_considered")}
    step.update(widenings=0.0, x_m=0.0, y_m=0.0, plan_ms=plan_ms, planner_ms=plan_ms / 2)
    step.update({f"{p}_ms": 0.0 for p in ("cspace", "prepare", "filter", "graph", "search")})
    step.update(validate_ms=0.0, control_ms=0.0, straight=straight, n_plans=n_plans)
    return step


def test_pair_rows_pair_steps_and_keep_graph_steps_apart() -> None:
    settings = SimSettings(**TINY)
    configs = [c for c in configurations(settings) if c.env_name == "highway-v5"]
    es, vg = (next(c for c in configs if c.method == m) for m in ("esovg", "vg"))
    # Steps 0-1 straight for both (same cost), step 2 a graph for both (ESOVG twice as
    # fast), step 3 a graph for ESOVG only, step 4 no plan at all (no free target).
    es_steps = [_step(1.0, 1), _step(1.0, 1), _step(5.0, 0), _step(6.0, 0), _step(1.0, 0, 0)]
    vg_steps = [_step(1.0, 1), _step(1.0, 1), _step(10.0, 0), _step(1.0, 1), _step(1.0, 0, 0)]
    [row] = pair_rows(configs, {es.name: {0: es_steps}, vg.name: {0: vg_steps}}, (0,))
    assert row["config"] == es.name and row["vg_config"] == vg.name
    assert row["steps"] == 5 and row["graph_steps"] == 1
    assert row["esovg_straight_share"] == pytest.approx(0.4)
    assert row["vg_straight_share"] == pytest.approx(0.6)
    assert row["straight_agree"] == pytest.approx(0.8)
    assert (row["esovg_graph_p50_ms"], row["vg_graph_p50_ms"]) == (5.0, 10.0)
    assert row["graph_p50_ratio"] == pytest.approx(0.5)
    assert row["planner_graph_p50_ratio"] == pytest.approx(0.5)
    assert row["p50_ratio"] == pytest.approx(1.0)
    stats = latency_stats(es_steps)
    assert stats["straight_share"] == pytest.approx(0.4) and stats["graph_steps"] == 2
    assert stats["plan_graph_p50_ms"] == pytest.approx(5.5)
    assert [needs_graph(s) for s in es_steps] == [False, False, True, True, False]


def test_read_steps_of_a_log_without_the_straight_column(tmp_path: Path) -> None:
    # Logs written before the column existed: every planning step counts as a graph step.
    (tmp_path / "steps.csv").write_text("episode,step,plan_ms,n_plans\n0,0,1.5,1\n")
    [step] = read_steps(tmp_path)[0]
    assert step["plan_ms"] == 1.5 and needs_graph(step)
    assert step["straight"] != step["straight"]  # NaN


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

    monkeypatch.setattr(cli_bench, "_run_static", fake("static", 0))
    monkeypatch.setattr(cli_bench, "_run_sim", fake("sim", 1))
    code = main(["bench", "--out", str(tmp_path), "--no-progress", *extra])
    assert code == 1  # the worse of the two
    assert seen == [
        ("static", quick, tmp_path / "static", True),
        ("sim", quick, tmp_path / "sim", True),
    ]
