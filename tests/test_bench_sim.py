"""The closed-loop latency harness on a tiny input: every promised file, column and check."""

from __future__ import annotations

import argparse
import csv
import json
import math
import struct
from pathlib import Path
from typing import Any

import pytest

import esovg_drive.cli_bench as cli_bench
from esovg_drive.bench.sim import (
    CLUTTER_START_M,
    FIELDS,
    FULL_ENVS,
    FULL_HORIZONS,
    FULL_OBSTACLES,
    PAIR_FIELDS,
    QUICK_OBSTACLES,
    SimReport,
    SimSettings,
    check_trajectories,
    compare_trajectories,
    config_rows,
    configurations,
    env_variants,
    latency_stats,
    markdown_tables,
    needs_graph,
    obstacle_rows,
    pair_rows,
    read_steps,
    run_sim,
    trajectory_summary,
)
from esovg_drive.cli import main
from esovg_drive.presets import list_presets, load_env_preset

TINY = {
    "vehicles": (5, 10),
    "obstacles": (400,),  # the clutter within reach from the first step: graph steps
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
    settings = SimSettings(vehicles=(5, 10), obstacles=(), envs=("merge",),
                           rhos_deg=(20.0, 30.0), horizons_m=(60.0, 90.0))  # fmt: skip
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
    merge_alone = SimSettings(vehicles=(), obstacles=(), envs=("merge",))
    assert vg.env.config == configurations(merge_alone)[0].env.config


def test_obstacle_variants_move_the_clutter_within_reach() -> None:
    settings = SimSettings(vehicles=(10,), obstacles=(50, 400), envs=("merge", "obstacles"),
                           rhos_deg=(20.0,), horizons_m=(60.0,))  # fmt: skip
    variants = env_variants(settings)
    assert [v.name for v in variants] == [
        "highway-v10", "obstacles-o50", "obstacles-o400", "merge", "obstacles",
    ]  # fmt: skip
    assert [v.kind for v in variants] == ["density", "clutter", "clutter", "preset", "preset"]
    preset = load_env_preset("obstacles")
    by_name = {c.name: c for c in configurations(settings)}
    for n in (50, 400):
        c = by_name[f"obstacles-o{n}--esovg-r20--h60"]
        assert (
            c.is_clutter and not c.is_density and c.obstacles == n and c.env_preset == "obstacles"
        )
        assert c.env.name == f"obstacles-o{n}" and c.env.id == preset.id
        assert c.env.config["obstacles_count"] == n
        assert c.env.config["obstacles_start_m"] == CLUTTER_START_M
        # Only the count and the start change: the stretch, goal and traffic are the preset's.
        for key in ("obstacles_length_m", "goal_distance_m", "vehicles_count", "duration"):
            assert c.env.config[key] == preset.config[key], key
        assert c.vehicles == preset.config["vehicles_count"]
        assert by_name[f"obstacles-o{n}--vg--h60"].pair_key == c.pair_key
    # The start is lowered from the preset's run-up to within the shortest target horizon.
    assert preset.config["obstacles_start_m"] > CLUTTER_START_M
    assert min(FULL_HORIZONS) > CLUTTER_START_M
    # The preset in ``envs`` runs at its defaults and is no clutter variant.
    own = by_name["obstacles--vg--h60"]
    assert not own.is_clutter and own.obstacles == 400 and own.env.config == preset.config
    assert by_name["merge--vg--h60"].obstacles is None and not by_name["merge--vg--h60"].is_clutter
    assert not by_name["highway-v10--vg--h60"].is_clutter
    moved = SimSettings(vehicles=(), obstacles=(100,), envs=(), clutter_start_m=10.0)
    assert env_variants(moved)[0].env.config["obstacles_start_m"] == 10.0


def test_obstacle_defaults_and_clutter_env_checked_only_when_used() -> None:
    assert SimSettings().obstacles == FULL_OBSTACLES == (50, 100, 200, 400)
    assert SimSettings.quick().obstacles == QUICK_OBSTACLES == (100, 400)
    assert SimSettings(obstacles=[100, 200]).obstacles == (100, 200)  # any sequence: a tuple
    SimSettings(obstacles=(), clutter_env="nosuchenv")  # not loaded without obstacle counts
    SimSettings(vehicles=(), obstacles=(50,), envs=())  # obstacle counts alone are a sweep


def test_quick_runs_every_scenario_preset() -> None:
    quick = SimSettings.quick()
    assert quick.envs == FULL_ENVS and quick.obstacles == QUICK_OBSTACLES
    # Every shipped env preset is swept: as an ``envs`` entry, as the density base or as the
    # clutter base. roundabout-empty is roundabout without traffic, the reference of a
    # driving run rather than a scenario to time.
    covered = {*quick.envs, quick.density_env, quick.clutter_env}
    assert covered == set(list_presets("envs")) - {"roundabout-empty"}
    names = {c.env_name for c in configurations(quick)}
    assert names >= {"merge", "intersection", "exit", "racetrack", "two-way", "u-turn"}
    assert {"obstacles-o100", "obstacles-o400"} <= names
    # One configuration per variant and planner: one horizon, ESOVG at one angle and VG.
    variants = len(quick.vehicles) + len(quick.obstacles) + len(quick.envs)
    assert len(configurations(quick)) == variants * 2
    assert set(SimSettings().envs) == set(quick.envs)


def _episode_steps(
    n: int, plan_ms: float, total: float, considered: float
) -> list[dict[str, float]]:
    """``n`` graph steps of a synthetic log, at ``plan_ms`` each, with the obstacle counts."""
    steps = []
    for k in range(n):
        step = _step(plan_ms, 0)
        step.update(obstacles_total=total, obstacles_considered=considered, x_m=float(k))
        steps.append(step)
    return steps


def test_obstacle_table_from_pooled_rows() -> None:
    settings = SimSettings(vehicles=(), obstacles=(50, 400), envs=(), rhos_deg=(20.0,),
                           horizons_m=(60.0, 120.0), n_seeds=1)  # fmt: skip
    configs = configurations(settings)
    assert [c.env_name for c in configs if c.method == "vg"] == [
        "obstacles-o50", "obstacles-o50", "obstacles-o400", "obstacles-o400",
    ]  # fmt: skip
    steps: dict[str, dict[int, list[dict[str, float]]]] = {}
    for c in configs:
        n = c.obstacles or 0
        # VG's steps cost n / 10 ms; ESOVG's half of that with a quarter of the obstacles.
        vg_ms = n / 10 * (c.horizon_m / 60)
        if c.method == "vg":
            steps[c.name] = {0: _episode_steps(4, vg_ms, n / 5, n / 5)}
        else:
            steps[c.name] = {0: _episode_steps(4, vg_ms / 2, n / 5, n / 20)}
    # One ESOVG episode strays from VG's trajectory: the check must say so in its row.
    strayed = "obstacles-o400--esovg-r20--h120"
    steps[strayed][0][2]["y_m"] = 1.0
    checks = check_trajectories(configs, steps, settings.seeds)
    episode = {"failed": "False", "crashed": "False", "offroad": "False", "mean_speed_mps": "9"}
    pooled = [
        config_rows(c, steps[c.name], {0: episode}, settings.seeds, checks)[1] for c in configs
    ]
    pairs = pair_rows(configs, steps, settings.seeds)

    rows = obstacle_rows(pooled, settings, pairs)
    assert [(r["obstacles"], r["horizon_m"]) for r in rows] == [
        (50, 60.0), (400, 60.0), (50, 120.0), (400, 120.0),
    ]  # fmt: skip
    o400 = rows[1]
    assert (o400["esovg_p50_ms"], o400["vg_p50_ms"]) == (20.0, 40.0)
    assert o400["p50_ratio"] == pytest.approx(0.5) and o400["p99_ratio"] == pytest.approx(0.5)
    assert (o400["considered_mean"], o400["total_mean"]) == (20.0, 80.0)
    assert o400["graph_steps"] == 4 and o400["graph_p50_ratio"] == pytest.approx(0.5)
    assert [r["same_trajectory_as_vg"] for r in rows] == [True, True, True, False]

    table = markdown_tables(pooled, checks, settings, pairs)
    assert "Traffic density" not in table  # no vehicle counts in this sweep
    title, section = table[table.index("**ESOVG vs VG by obstacle count") :].split("\n\n")[:2]
    assert f"clutter from {CLUTTER_START_M:g} m ahead" in title
    lines = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line]
    assert lines[0].startswith("| obstacles | horizon (m) | ESOVG p50 | VG p50 | ESOVG / VG p50")
    body = lines[1:]
    assert [line.split(" | ")[:2] for line in body] == [
        ["| 50", "60"], ["| 400", "60"], ["| 50", "120"], ["| 400", "120"],
    ]  # fmt: skip
    assert body[1].startswith("| 400 | 60 | 20.000 | 40.000 | 0.500 |")
    assert "| 20.0 / 80.0 |" in body[1] and body[1].endswith("| yes |")
    assert body[3].endswith("| NO |")
    # Without VG there is nothing to compare with: no section.
    no_vg = SimSettings(vehicles=(), obstacles=(50,), envs=(), vg=False)
    assert obstacle_rows(pooled, no_vg, pairs) == []
    assert obstacle_rows(pooled, SimSettings(obstacles=()), pairs) == []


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
    assert "ESOVG vs VG by obstacle count" in table and "| 400 | 60 |" in table
    assert "same trajectory in all 3 episodes" in table
    # The clutter starts within reach: the obstacle variant plans among obstacles at once.
    _, pooled = read_csv(report.summary_path)
    clutter = {r["config"]: r for r in pooled if r["env"] == "obstacles-o400"}
    assert set(clutter) == {"obstacles-o400--esovg-r20--h60", "obstacles-o400--vg--h60"}
    for r in clutter.values():
        assert r["obstacles"] == "400" and int(r["graph_steps"]) > 0
        assert float(r["obstacles_total_mean"]) >= 10

    assert {p.name for p in report.plots} == {
        "latency_vs_vehicles.png", "latency_cdf.png", "considered_vs_total.png",
        "latency_vs_obstacles.png",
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
    variants = len(settings.vehicles) + len(settings.obstacles)
    assert len(report.checks) == variants * settings.n_seeds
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
    assert "1 of 3 ESOVG episodes DIFFER" in trajectory_summary(checks)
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
        ({"vehicles": (), "obstacles": (), "envs": ()}, "vehicles"),
        ({"obstacles": (0, 100)}, "obstacles"),
        ({"obstacles": (100, 100)}, "obstacles"),
        ({"obstacles": (True,)}, "obstacles"),
        ({"obstacles": 100}, "obstacles"),
        ({"clutter_env": "nosuchenv"}, "clutter_env"),
        ({"clutter_start_m": -1.0}, "clutter_start_m"),
        ({"clutter_start_m": math.inf}, "clutter_start_m"),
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
    args = ["bench", "sim", "--vehicles", "5", "--obstacles", "", "--envs", "", "--rhos", "20"]
    args += ["--horizons"]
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
        (["--obstacles", "0"], "--obstacles"),
        (["--obstacles", "100,100"], "--obstacles"),
    ],
)
def test_cli_bench_sim_rejects_bad_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    code = main(["bench", "sim", "--no-progress", "--out", str(tmp_path), *args])
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "sim.csv").exists()


class _Ran(Exception):
    """Raised by a stand-in for ``run_sim``: the settings reached it, nothing ran."""


@pytest.mark.parametrize(
    ("args", "obstacles"),
    [
        (["--obstacles", "50,100"], (50, 100)),
        (["--obstacles", " 200 , 50 "], (200, 50)),
        (["--obstacles", ""], ()),
        ([], FULL_OBSTACLES),
        (["--quick"], QUICK_OBSTACLES),
        (["--quick", "--obstacles", "50"], (50,)),
    ],
)
def test_cli_bench_sim_obstacles_flag(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], obstacles: tuple[int, ...]
) -> None:
    import esovg_drive.bench.sim as sim

    seen: list[SimSettings] = []

    def fake_run_sim(settings: SimSettings, out: Path, progress: bool = True) -> SimReport:
        seen.append(settings)
        raise _Ran

    monkeypatch.setattr(sim, "run_sim", fake_run_sim)
    with pytest.raises(_Ran):
        main(["bench", "sim", "--no-progress", "--out", str(tmp_path), *args])
    [settings] = seen
    assert settings.obstacles == obstacles and settings.clutter_env == "obstacles"
    assert settings.clutter_start_m == CLUTTER_START_M


@pytest.mark.parametrize("value", ["x", "50,1e2", "100;200"])
def test_cli_bench_sim_obstacles_must_be_integers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "sim", "--no-progress", "--out", str(tmp_path), "--obstacles", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --obstacles: expected comma-separated integers" in err
    assert not (tmp_path / "sim.csv").exists()


def test_cli_bench_sim_help_states_the_defaults() -> None:
    sub = argparse.ArgumentParser().add_subparsers()
    cli_bench._add_sim_parser(sub)
    sim_parser = sub.choices["sim"]
    helps = {a.dest: a.help or "" for a in sim_parser._actions}
    assert f"default: {','.join(map(str, FULL_OBSTACLES))};" in helps["obstacles"]
    assert f"quick: {','.join(map(str, QUICK_OBSTACLES))})" in helps["obstacles"]
    assert f"{CLUTTER_START_M:g} m ahead" in helps["obstacles"]
    assert f"(default: {','.join(FULL_ENVS)})" in helps["envs"]
    assert "latency_vs_obstacles.png" in cli_bench.SIM_RESULTS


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
