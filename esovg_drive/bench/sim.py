"""Closed-loop replanning latency: the planner inside highway-env, swept in one run.

Every configuration is one call of :func:`esovg_drive.runner.run` on the same seeds: an env
variant (the ``highway`` preset at each traffic density via ``vehicles_count``, the
``obstacles`` preset at each ``obstacles_count`` with its clutter moved to
``SimSettings.clutter_start_m`` ahead of the ego, and the other env presets at their
defaults) times a planner (ESOVG at each opening angle, and the full
visibility graph) times a target horizon (``TargetSettings.horizon_m``). Each run writes its
own ``episodes.csv``/``steps.csv``/``run.json`` under ``out/runs/<config>/``; this module
reduces the step logs to latency percentiles and the phase split, and checks that ESOVG and
VG, both exact planners, drive the same trajectory on the same seed.

Files in ``out``:

* ``sim.csv``: one row per configuration and seed (:data:`FIELDS`);
* ``sim_summary.csv``: the same columns, one row per configuration, steps of all seeds pooled
  (``seed`` is ``"all"``);
* ``sim_header.json``: host, CPU, versions (gymnasium and highway-env included), settings;
* ``sim_pairs.csv``: each ESOVG configuration against the VG one of the same world, step by
  step (:data:`PAIR_FIELDS`): the share of steps decided by the free straight segment, and
  the latency ratios over all steps and over the steps where both needed a graph;
* ``sim.md``: the pooled table, the density table, the obstacle-count table, the pairs and
  the trajectory check;
* ``latency_vs_vehicles.png``, ``latency_cdf.png``, ``considered_vs_total.png``, and
  ``latency_vs_obstacles.png`` when the sweep has obstacle counts.

Both agents take the same shortcut: when the straight segment to a target is free it is the
shortest path, answered with no graph (``straight`` in ``steps.csv``). On such steps ESOVG
and VG do the same work, so the ratio over all steps mostly measures how often the shortcut
applies; the ratio over the graph steps is where the equilateral space can help.

Latencies are wall-clock times of one process running one episode at a time (``workers=1``,
the default):
a latency sweep must not share its cores with its own other episodes.

This module runs the sweep (:func:`run_sim`) and re-exports the rest: the settings and
configurations (``sim_configs``), reading and reducing the step logs (``sim_steps``), ESOVG
against VG (``sim_pairs``), the rows and text (``sim_tables``) and the figures
(``sim_plots``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from esovg_drive.bench.records import (
    RowWriter,
    machine_header,
    write_json_atomic,
    write_text_atomic,
)
from esovg_drive.bench.sim_configs import CLUTTER_START_M as CLUTTER_START_M
from esovg_drive.bench.sim_configs import FULL_ENVS as FULL_ENVS
from esovg_drive.bench.sim_configs import FULL_HORIZONS as FULL_HORIZONS
from esovg_drive.bench.sim_configs import FULL_MAX_STEPS as FULL_MAX_STEPS
from esovg_drive.bench.sim_configs import FULL_OBSTACLES as FULL_OBSTACLES
from esovg_drive.bench.sim_configs import FULL_RHOS as FULL_RHOS
from esovg_drive.bench.sim_configs import FULL_SEEDS as FULL_SEEDS
from esovg_drive.bench.sim_configs import FULL_VEHICLES as FULL_VEHICLES
from esovg_drive.bench.sim_configs import QUICK_HORIZONS as QUICK_HORIZONS
from esovg_drive.bench.sim_configs import QUICK_MAX_STEPS as QUICK_MAX_STEPS
from esovg_drive.bench.sim_configs import QUICK_OBSTACLES as QUICK_OBSTACLES
from esovg_drive.bench.sim_configs import QUICK_RHOS as QUICK_RHOS
from esovg_drive.bench.sim_configs import QUICK_SEEDS as QUICK_SEEDS
from esovg_drive.bench.sim_configs import QUICK_VEHICLES as QUICK_VEHICLES
from esovg_drive.bench.sim_configs import EnvVariant as EnvVariant
from esovg_drive.bench.sim_configs import SimConfig, SimSettings, configurations
from esovg_drive.bench.sim_configs import env_variants as env_variants
from esovg_drive.bench.sim_pairs import PAIR_FIELDS, TrajectoryCheck, check_trajectories, pair_rows
from esovg_drive.bench.sim_pairs import compare_trajectories as compare_trajectories
from esovg_drive.bench.sim_plots import write_plots
from esovg_drive.bench.sim_steps import PHASES as PHASES
from esovg_drive.bench.sim_steps import latency_stats as latency_stats
from esovg_drive.bench.sim_steps import needs_graph as needs_graph
from esovg_drive.bench.sim_steps import read_episodes, read_steps
from esovg_drive.bench.sim_tables import FIELDS, config_rows, markdown_tables, terminal_summary
from esovg_drive.bench.sim_tables import density_rows as density_rows
from esovg_drive.bench.sim_tables import obstacle_rows as obstacle_rows
from esovg_drive.bench.sim_tables import trajectory_summary as trajectory_summary


@dataclass(frozen=True)
class SimReport:
    """Where ``bench sim`` wrote its files, and the summary it printed."""

    csv_path: Path
    summary_path: Path
    pairs_path: Path
    table_path: Path
    header_path: Path
    plots: tuple[Path, ...]
    summary: str
    checks: tuple[TrajectoryCheck, ...]
    mismatches: int
    """ESOVG episodes whose trajectory differs from VG's on the same seed."""
    failed: int
    """Episodes that raised (recorded by the runner as failed)."""
    duration_s: float


def _load() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (other processes skew the latencies), if known."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _start_header(settings: SimSettings, configs: Sequence[SimConfig]) -> dict[str, Any]:
    """``sim_header.json`` before the runs: machine, versions, settings, load average."""
    record = {
        **asdict(settings),
        "seeds": list(settings.seeds),
        "configurations": [c.name for c in configs],
    }
    header = machine_header(record, extra_packages=("gymnasium", "highway-env"))
    header.update(seeds=list(settings.seeds), workers=settings.workers, load_average_start=_load())
    return header


def _run_configs(
    configs: Sequence[SimConfig], settings: SimSettings, out: Path, progress: bool
) -> tuple[dict[str, dict[int, list[dict[str, float]]]], dict[str, dict[int, dict[str, str]]]]:
    """Run every configuration into ``out/runs/<config>``; their step and episode rows."""
    from esovg_drive.runner import run

    steps: dict[str, dict[int, list[dict[str, float]]]] = {}
    episodes: dict[str, dict[int, dict[str, str]]] = {}
    bar = tqdm(
        total=len(configs) * settings.n_seeds,
        desc="bench sim",
        unit="episode",
        disable=not progress,
    )
    with bar:
        for c in configs:
            bar.set_postfix_str(c.name)
            folder = out / "runs" / c.name
            run(
                c.env,
                c.agent,
                settings.n_seeds,
                settings.first_seed,
                folder,
                progress=False,
                max_steps=settings.max_steps,
                **settings.run_kwargs(),
            )
            steps[c.name] = read_steps(folder)
            episodes[c.name] = read_episodes(folder)
            bar.update(settings.n_seeds)
    return steps, episodes


def _write_csv(path: Path, data: Sequence[dict[str, Any]], fields: Sequence[str]) -> None:
    """Rows into ``path`` through a temporary file (a killed run leaves no half table)."""
    tmp = path.with_suffix(".csv.tmp")
    with RowWriter(tmp, fields) as writer:
        writer.write_many(data)
    tmp.replace(path)


def run_sim(settings: SimSettings, out: Path, progress: bool = True) -> SimReport:
    """Run every configuration into ``out/runs/<config>``, then write the tables and plots."""
    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    configs = configurations(settings)
    header_path = out / "sim_header.json"
    header = _start_header(settings, configs)
    write_json_atomic(header_path, header)
    steps, episodes = _run_configs(configs, settings, out, progress)
    seeds = settings.seeds
    checks = check_trajectories(configs, steps, seeds, settings.position_tol_m)
    rows: list[dict[str, Any]] = []
    pooled: list[dict[str, Any]] = []
    for c in configs:
        seed_rows, pooled_row = config_rows(c, steps[c.name], episodes[c.name], seeds, checks)
        rows.extend(seed_rows)
        pooled.append(pooled_row)
    pairs = pair_rows(configs, steps, seeds)
    csv_path = out / "sim.csv"
    summary_path = out / "sim_summary.csv"
    pairs_path = out / "sim_pairs.csv"
    _write_csv(csv_path, rows, FIELDS)
    _write_csv(summary_path, pooled, FIELDS)
    _write_csv(pairs_path, pairs, PAIR_FIELDS)
    mismatches = sum(1 for ch in checks if not ch.matches)
    failed = sum(int(r["failed"]) for r in pooled)
    duration = time.perf_counter() - start
    header.update(load_average_end=_load(), duration_s=round(duration, 1))
    write_json_atomic(header_path, header)
    footer = f"\nEpisodes failed: {failed}. Duration: {duration:.0f} s.\n"
    table = markdown_tables(pooled, checks, settings, pairs)
    table_path = out / "sim.md"
    write_text_atomic(table_path, table + footer)
    summary = terminal_summary(pooled, checks, pairs) + footer + f"Full tables: {table_path}\n"
    plots = write_plots(configs, pooled, steps, settings, out)
    return SimReport(
        csv_path=csv_path,
        summary_path=summary_path,
        pairs_path=pairs_path,
        table_path=table_path,
        header_path=header_path,
        plots=plots,
        summary=summary,
        checks=tuple(checks),
        mismatches=mismatches,
        failed=failed,
        duration_s=duration,
    )
