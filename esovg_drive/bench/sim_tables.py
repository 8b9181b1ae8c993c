"""The rows of ``sim.csv`` and the text of ``bench sim``: ``sim.md`` and the terminal summary.

:func:`config_rows` gives the per-seed and pooled rows of a configuration (:data:`FIELDS`);
:func:`markdown_tables` the tables of ``sim.md`` (per configuration, traffic density, obstacle
count, ESOVG against VG, the trajectory check); :func:`terminal_summary` the narrow summary
printed at the end. Re-exported by :mod:`esovg_drive.bench.sim`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from esovg_drive.bench.sim_configs import SimConfig, SimSettings, _fmt_num
from esovg_drive.bench.sim_pairs import TrajectoryCheck
from esovg_drive.bench.sim_steps import PHASES, _mean, _ratio, _round, latency_stats
from esovg_drive.presets import load_env_preset

FIELDS = (
    "config", "env", "env_preset", "vehicles", "obstacles", "planner", "method", "rho_deg",
    "horizon_m", "seed", "steps", "failed", "crashed", "offroad", "mean_speed_mps",
    "plan_p50_ms", "plan_p95_ms", "plan_p99_ms", "plan_max_ms", "plan_mean_ms",
    "env_step_p50_ms", "env_step_p99_ms",
    *(f"{p}_{s}_ms" for p in PHASES for s in ("p50", "mean")),
    "obstacles_total_mean", "obstacles_considered_mean", "considered_share", "widenings_mean",
    "straight_share", "graph_steps", "plan_graph_p50_ms", "plan_graph_p99_ms",
    "planner_graph_p50_ms",
    "plan_share_of_env_step", "plan_p99_over_p50", "same_trajectory_as_vg", "max_offset_m",
)  # fmt: skip


def _config_cells(c: SimConfig) -> dict[str, Any]:
    return {
        "config": c.name,
        "env": c.env_name,
        "env_preset": c.env_preset,
        "vehicles": c.vehicles if c.vehicles is not None else "",
        "obstacles": c.obstacles if c.obstacles is not None else "",
        "planner": c.planner,
        "method": c.method,
        "rho_deg": c.rho_deg if c.rho_deg is not None else "",
        "horizon_m": c.horizon_m,
    }


def config_rows(
    c: SimConfig,
    steps: Mapping[int, Sequence[Mapping[str, float]]],
    episodes: Mapping[int, Mapping[str, str]],
    seeds: Sequence[int],
    checks: Sequence[TrajectoryCheck],
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The per-seed rows of one configuration, and its pooled row (``seed`` = ``"all"``)."""
    by_seed = {ch.seed: ch for ch in checks if ch.config == c.name}
    rows = []
    for i, seed in enumerate(seeds):
        ep = episodes.get(i, {})
        failed = ep.get("failed", "True") == "True"
        row = {**_config_cells(c), "seed": seed, **latency_stats(steps.get(i, []))}
        check = by_seed.get(seed)
        row.update(
            steps=len(steps.get(i, [])),
            failed=failed,
            crashed=ep.get("crashed") == "True",
            offroad=ep.get("offroad") == "True",
            mean_speed_mps=float(ep["mean_speed_mps"]) if ep.get("mean_speed_mps") else math.nan,
            same_trajectory_as_vg="" if check is None else check.matches,
            max_offset_m="" if check is None else check.max_offset_m,
        )
        rows.append(_round(row))
    pooled_steps = [s for i in range(len(seeds)) for s in steps.get(i, [])]
    own = [ch for ch in checks if ch.config == c.name]
    speeds = [r["mean_speed_mps"] for r in rows if not math.isnan(r["mean_speed_mps"])]
    pooled = {
        **_config_cells(c),
        "seed": "all",
        **latency_stats(pooled_steps),
        "steps": len(pooled_steps),
        "failed": sum(bool(r["failed"]) for r in rows),
        "crashed": sum(bool(r["crashed"]) for r in rows),
        "offroad": sum(bool(r["offroad"]) for r in rows),
        "mean_speed_mps": _mean(speeds),
        "same_trajectory_as_vg": all(ch.matches for ch in own) if own else "",
        "max_offset_m": max((ch.max_offset_m for ch in own), default="") if own else "",
    }
    return rows, _round(pooled)


def _f(x: Any, digits: int = 2) -> str:
    if x in ("", None) or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{float(x):.{digits}f}"


def _intro(settings: SimSettings) -> str:
    """The paragraph above the tables: seeds, steps, workers, what the columns mean."""
    seeds = settings.seeds
    return (
        f"Closed-loop replanning latency, seeds {seeds[0]}..{seeds[-1]}, at most "
        f"{settings.max_steps} steps per episode, "
        + (
            "one episode at a time (workers=1). "
            if settings.workers == 1
            else f"{settings.workers} workers (latencies measured under load). "
        )
        + "Percentiles over the steps of all seeds; times in milliseconds; `plan` is the agent's "
        "whole step (C-space, planner, control). `straight` is the share of steps decided by "
        "the free straight segment (no graph, for ESOVG and VG alike); `graph steps` are the "
        "others that planned."
    )


def _config_table(pooled: Sequence[Mapping[str, Any]]) -> list[str]:
    """The pooled row of every configuration: latencies, phases, counts, outcome."""
    out = [
        "**Per configuration**",
        "",
        "| config | vehicles | steps | plan p50 | p95 | p99 | max | C-space p50 / mean "
        "| filter p50 / mean | graph p50 / mean | search p50 / mean | validate p50 / mean "
        "| considered / total | widenings | straight | graph steps | plan p50 / p99 on graph steps "
        "| env.step p50 | plan p50 / env p50 | p99 / p50 "
        "| crashed | off-road | mean speed (m/s) | same as VG |",
        "|---" * 24 + "|",
    ]
    for r in pooled:
        phases = " | ".join(
            f"{_f(r[f'{p}_p50_ms'], 3)} / {_f(r[f'{p}_mean_ms'], 3)}"
            for p in ("cspace", "filter", "graph", "search", "validate")
        )
        same = {True: "yes", False: "NO", "": "-"}[r["same_trajectory_as_vg"]]
        out.append(
            f"| {r['config']} | {r['vehicles'] or '-'} | {r['steps']} | {_f(r['plan_p50_ms'], 3)} "
            f"| {_f(r['plan_p95_ms'], 3)} | {_f(r['plan_p99_ms'], 3)} | {_f(r['plan_max_ms'])} "
            f"| {phases} | {_f(r['obstacles_considered_mean'], 1)} / "
            f"{_f(r['obstacles_total_mean'], 1)} | {_f(r['widenings_mean'])} "
            f"| {_f(r['straight_share'], 3)} | {r['graph_steps']} "
            f"| {_f(r['plan_graph_p50_ms'], 3)} / {_f(r['plan_graph_p99_ms'], 3)} "
            f"| {_f(r['env_step_p50_ms'])} | {_f(r['plan_share_of_env_step'], 3)} "
            f"| {_f(r['plan_p99_over_p50'])} | {r['crashed']} | {r['offroad']} "
            f"| {_f(r['mean_speed_mps'])} | {same} |"
        )
    return out


def _density_table(density: Sequence[Mapping[str, Any]], settings: SimSettings) -> list[str]:
    """ESOVG at the first opening angle against VG at each traffic density
    (:func:`density_rows`)."""
    out = [
        f"**Traffic density ({settings.density_env}, ESOVG at "
        f"rho={settings.rhos_deg[0]:g}° versus VG)**",
        "",
        "| vehicles | horizon (m) | ESOVG p50 | VG p50 | ESOVG / VG p50 | ESOVG p99 | VG p99 "
        "| ESOVG / VG p99 | straight | graph steps | ESOVG / VG p50 on graph steps "
        "| env.step p50 | ESOVG p50 / env p50 | VG p50 / env p50 |",
        "|---" * 14 + "|",
    ]
    for d in density:
        out.append(
            f"| {d['vehicles']} | {d['horizon_m']:g} | {_f(d['esovg_p50_ms'], 3)} "
            f"| {_f(d['vg_p50_ms'], 3)} | {_f(d['p50_ratio'], 3)} | {_f(d['esovg_p99_ms'], 3)} "
            f"| {_f(d['vg_p99_ms'], 3)} | {_f(d['p99_ratio'], 3)} "
            f"| {_f(d['straight_share'], 3)} | {d['graph_steps']} "
            f"| {_f(d['graph_p50_ratio'], 3)} | {_f(d['env_step_p50_ms'])} "
            f"| {_f(d['esovg_share'], 3)} | {_f(d['vg_share'], 3)} |"
        )
    return out


def _obstacles_table(rows: Sequence[Mapping[str, Any]], settings: SimSettings) -> list[str]:
    """ESOVG at the first opening angle against VG at each obstacle count
    (:func:`obstacle_rows`)."""
    out = [
        f"**ESOVG vs VG by obstacle count ({settings.clutter_env}, clutter from "
        f"{settings.clutter_start_m:g} m ahead, ESOVG at rho={settings.rhos_deg[0]:g}° versus "
        "VG; `considered / total`: ESOVG's mean obstacles per step)**",
        "",
        "| obstacles | horizon (m) | ESOVG p50 | VG p50 | ESOVG / VG p50 | ESOVG p99 | VG p99 "
        "| ESOVG / VG p99 | considered / total | straight | graph steps "
        "| ESOVG / VG p50 on graph steps | env.step p50 | same as VG |",
        "|---" * 14 + "|",
    ]
    for d in rows:
        same = {True: "yes", False: "NO", "": "-"}[d["same_trajectory_as_vg"]]
        out.append(
            f"| {d['obstacles']} | {d['horizon_m']:g} | {_f(d['esovg_p50_ms'], 3)} "
            f"| {_f(d['vg_p50_ms'], 3)} | {_f(d['p50_ratio'], 3)} | {_f(d['esovg_p99_ms'], 3)} "
            f"| {_f(d['vg_p99_ms'], 3)} | {_f(d['p99_ratio'], 3)} "
            f"| {_f(d['considered_mean'], 1)} / {_f(d['total_mean'], 1)} "
            f"| {_f(d['straight_share'], 3)} | {d['graph_steps']} "
            f"| {_f(d['graph_p50_ratio'], 3)} | {_f(d['env_step_p50_ms'])} | {same} |"
        )
    return out


def _pairs_table(pairs: Sequence[Mapping[str, Any]]) -> list[str]:
    """Every ESOVG configuration against VG on the same steps (:func:`pair_rows`)."""
    out = [
        "**ESOVG versus VG on the same steps** (paired by seed and step; `graph` columns: "
        "the steps where both built a graph; ratios are ESOVG / VG; `planner` leaves out "
        "the C-space and control, the same work for both)",
        "",
        "| config | steps | straight ESOVG / VG | p50 ratio, all steps | p99 ratio, all steps "
        "| graph steps | graph p50 ESOVG / VG | graph p50 ratio | graph p99 ESOVG / VG "
        "| graph p99 ratio | planner p50 ratio, graph steps |",
        "|---" * 11 + "|",
    ]
    for p in pairs:
        out.append(
            f"| {p['config']} | {p['steps']} | {_f(p['esovg_straight_share'], 3)} / "
            f"{_f(p['vg_straight_share'], 3)} | {_f(p['p50_ratio'], 3)} "
            f"| {_f(p['p99_ratio'], 3)} | {p['graph_steps']} "
            f"| {_f(p['esovg_graph_p50_ms'], 3)} / {_f(p['vg_graph_p50_ms'], 3)} "
            f"| {_f(p['graph_p50_ratio'], 3)} "
            f"| {_f(p['esovg_graph_p99_ms'], 3)} / {_f(p['vg_graph_p99_ms'], 3)} "
            f"| {_f(p['graph_p99_ratio'], 3)} | {_f(p['planner_graph_p50_ratio'], 3)} |"
        )
    return out


def markdown_tables(
    pooled: Sequence[Mapping[str, Any]],
    checks: Sequence[TrajectoryCheck],
    settings: SimSettings,
    pairs: Sequence[Mapping[str, Any]] = (),
) -> str:
    """The pooled table per configuration, the density and obstacle-count tables, the
    ESOVG-VG pairs (see :func:`pair_rows`) and the trajectory check."""
    out = [_intro(settings), "", *_config_table(pooled)]
    density = density_rows(pooled, settings, pairs)
    if density:
        out += ["", *_density_table(density, settings)]
    clutter = obstacle_rows(pooled, settings, pairs)
    if clutter:
        out += ["", *_obstacles_table(clutter, settings)]
    if pairs:
        out += ["", *_pairs_table(pairs)]
    out += ["", trajectory_summary(checks)]
    return "\n".join(out) + "\n"


def terminal_summary(
    pooled: Sequence[Mapping[str, Any]],
    checks: Sequence[TrajectoryCheck],
    pairs: Sequence[Mapping[str, Any]] = (),
) -> str:
    """A narrow summary for the terminal (the full tables are in ``sim.md``): ESOVG against
    VG per pair of configurations, or, without VG, the latency per configuration."""
    if pairs:
        out = [
            "ESOVG / VG: the agent's whole step (ms), paired by seed and step.",
            "straight: share of steps with no graph (ESOVG / VG); graph: steps where both "
            "built one.",
            "",
            "| config | steps | straight | p50 ratio | graph | graph p50 ESOVG / VG | ratio "
            "| p99 ratio |",
            "|---" * 8 + "|",
        ]
        for p in pairs:
            out.append(
                f"| {p['config']} | {p['steps']} | {_f(p['esovg_straight_share'])} / "
                f"{_f(p['vg_straight_share'])} | {_f(p['p50_ratio'])} | {p['graph_steps']} "
                f"| {_f(p['esovg_graph_p50_ms'])} / {_f(p['vg_graph_p50_ms'])} "
                f"| {_f(p['graph_p50_ratio'])} | {_f(p['graph_p99_ratio'])} |"
            )
    else:
        out = [
            "Whole agent step (ms); straight: share of steps with no graph.",
            "",
            "| config | steps | plan p50 | p99 | straight | graph p50 |",
            "|---" * 6 + "|",
        ]
        for r in pooled:
            out.append(
                f"| {r['config']} | {r['steps']} | {_f(r['plan_p50_ms'])} "
                f"| {_f(r['plan_p99_ms'])} | {_f(r['straight_share'])} "
                f"| {_f(r['plan_graph_p50_ms'])} |"
            )
    out += ["", trajectory_summary(checks)]
    return "\n".join(out) + "\n"


def _versus_rows(
    pooled: Sequence[Mapping[str, Any]],
    settings: SimSettings,
    pairs: Sequence[Mapping[str, Any]],
    variants: Sequence[tuple[int, str]],
) -> list[tuple[int, float, Mapping[str, Any], Mapping[str, Any], dict[str, Any]]]:
    """(count, horizon, ESOVG row, VG row, common cells) for each ``(count, env name)`` of
    ``variants`` and each horizon (horizons outer), for the first opening angle; variants
    without both rows are left out. The cells: p50 and p99 (ms) of both and their ratios, the
    mean env.step p50, each planner's share of it, the straight share and, from ``pairs``
    (:func:`pair_rows`), the graph steps and the ESOVG / VG p50 ratio on them."""
    if not settings.rhos_deg or not settings.vg:
        return []
    first = f"esovg-r{_fmt_num(settings.rhos_deg[0])}"
    by = {(r["env"], r["horizon_m"], r["planner"]): r for r in pooled}
    paired = {p["config"]: p for p in pairs}
    out = []
    for h in settings.horizons_m:
        for n, env_name in variants:
            es, vg = by.get((env_name, float(h), first)), by.get((env_name, float(h), "vg"))
            if es is None or vg is None:
                continue
            pair = paired.get(es["config"], {})
            cells = {
                "horizon_m": float(h),
                "esovg_p50_ms": es["plan_p50_ms"],
                "vg_p50_ms": vg["plan_p50_ms"],
                "p50_ratio": _ratio(es["plan_p50_ms"], vg["plan_p50_ms"]),
                "esovg_p99_ms": es["plan_p99_ms"],
                "vg_p99_ms": vg["plan_p99_ms"],
                "p99_ratio": _ratio(es["plan_p99_ms"], vg["plan_p99_ms"]),
                "env_step_p50_ms": _mean([es["env_step_p50_ms"], vg["env_step_p50_ms"]]),
                "esovg_share": es["plan_share_of_env_step"],
                "vg_share": vg["plan_share_of_env_step"],
                "straight_share": es["straight_share"],
                "graph_steps": pair.get("graph_steps", ""),
                "graph_p50_ratio": pair.get("graph_p50_ratio", math.nan),
            }
            out.append((n, float(h), es, vg, cells))
    return out


def density_rows(
    pooled: Sequence[Mapping[str, Any]],
    settings: SimSettings,
    pairs: Sequence[Mapping[str, Any]] = (),
) -> list[dict[str, Any]]:
    """Vehicles x horizon: ESOVG (first opening angle) and VG p50/p99 and their ratios, and,
    from ``pairs`` (:func:`pair_rows`), the straight share and the ratio on graph steps."""
    if not settings.vehicles:
        return []
    prefix = f"{load_env_preset(settings.density_env).name}-v"
    variants = [(n, f"{prefix}{n}") for n in settings.vehicles]
    return [
        {"vehicles": n, **cells}
        for n, _, _, _, cells in _versus_rows(pooled, settings, pairs, variants)
    ]


def obstacle_rows(
    pooled: Sequence[Mapping[str, Any]],
    settings: SimSettings,
    pairs: Sequence[Mapping[str, Any]] = (),
) -> list[dict[str, Any]]:
    """Obstacle count x horizon, from the same pooled rows as :func:`density_rows`: ESOVG
    (first opening angle) and VG p50/p99 (ms) and their ratios, ESOVG's mean obstacles
    considered and total per step, the ratio on graph steps (from ``pairs``) and whether every
    ESOVG episode drove VG's trajectory (``""`` when not checked)."""
    if not settings.obstacles:
        return []
    prefix = f"{load_env_preset(settings.clutter_env).name}-o"
    variants = [(n, f"{prefix}{n}") for n in settings.obstacles]
    return [
        {
            "obstacles": n,
            **cells,
            "considered_mean": es["obstacles_considered_mean"],
            "total_mean": es["obstacles_total_mean"],
            "same_trajectory_as_vg": es["same_trajectory_as_vg"],
        }
        for n, _, es, _, cells in _versus_rows(pooled, settings, pairs, variants)
    ]


def trajectory_summary(checks: Sequence[TrajectoryCheck]) -> str:
    """One line per mismatch and a count, for the summary and ``sim.md``."""
    bad = [c for c in checks if not c.matches]
    if not checks:
        return "Trajectories: not checked (no VG configuration)."
    if not bad:
        return (
            f"Trajectories: ESOVG and VG drive the same trajectory in all {len(checks)} episodes."
        )
    lines = [f"Trajectories: {len(bad)} of {len(checks)} ESOVG episodes DIFFER from VG:"]
    for c in bad:
        lines.append(
            f"  {c.config} seed {c.seed}: {c.n_steps} vs {c.n_steps_vg} steps, first offset at "
            f"step {c.first_offset_step}, max offset {c.max_offset_m:.3g} m"
        )
    return "\n".join(lines)
