"""The figures of ``bench sim``: latency against traffic density and against the obstacle
count, the latency distribution, and the obstacles ESOVG considered against the total.

:func:`write_plots` writes ``latency_vs_vehicles.png``, ``latency_cdf.png``,
``considered_vs_total.png`` and, when the sweep has obstacle counts,
``latency_vs_obstacles.png``. Figures are made without pyplot: they render with Agg and leave
the global backend alone (a notebook calling ``run_sim`` keeps its inline backend).
"""

from __future__ import annotations

import statistics
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from esovg_drive.bench.sim_configs import SimConfig, SimSettings
from esovg_drive.bench.sim_steps import _RunSteps


def _plain_log_ticks(axis: Any) -> None:
    """Tick labels 2, 5, 10, 20 rather than 2x10^0 on a log axis."""
    from matplotlib import ticker

    axis.set_major_formatter(ticker.LogFormatter())
    axis.set_minor_formatter(ticker.LogFormatter())


_Count = Callable[[SimConfig], int]
"""The x of a variant's point: its vehicles or its obstacles."""


def _vehicles(c: SimConfig) -> int:
    return c.vehicles or 0


def _obstacles(c: SimConfig) -> int:
    return c.obstacles or 0


def _latency_panel(
    ax: Any,
    names: Sequence[str],
    title: str,
    variants: Sequence[SimConfig],
    by: Mapping[str, Mapping[str, Any]],
    count: _Count,
    xlabel: str,
    h0: float,
) -> None:
    """p50 and p99 (ms) against ``count`` for each planner of ``names``, and env.step's p50."""
    env_line: dict[int, list[float]] = defaultdict(list)
    for k, name in enumerate(names):
        cs = sorted((c for c in variants if c.planner == name), key=count)
        xs = [count(c) for c in cs]
        colour = f"C{k}"
        ax.plot(
            xs, [by[c.name]["plan_p50_ms"] for c in cs], "o-", color=colour, label=f"{name} p50"
        )
        ax.plot(
            xs,
            [by[c.name]["plan_p99_ms"] for c in cs],
            "s--",
            color=colour,
            label=f"{name} p99",
        )
        for c in cs:
            env_line[count(c)].append(by[c.name]["env_step_p50_ms"])
    if env_line:
        counts = sorted(env_line)
        ax.plot(
            counts,
            [statistics.mean(env_line[x]) for x in counts],
            ":",
            color="grey",
            label="env.step p50",
        )
    ax.set_yscale("log")
    _plain_log_ticks(ax.yaxis)
    ax.set_xlabel(xlabel)
    ax.set_title(f"{title}, horizon {h0:g} m")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)


def _latency_vs_count(
    variants: Sequence[SimConfig],
    by: Mapping[str, Mapping[str, Any]],
    esovg_planners: Sequence[str],
    settings: SimSettings,
    h0: float,
    path: Path,
    count: _Count = _vehicles,
    xlabel: str = "",
) -> Path:
    """Latency versus the varied count of ``variants`` (vehicles by default): ESOVG (each
    rho) and VG side by side, p50 and p99."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, sharey=True)
    panels = [(axes[0], esovg_planners, "ESOVG"), (axes[1], ["vg"] if settings.vg else [], "VG")]
    xlabel = xlabel or f"vehicles ({settings.density_env})"
    for ax, names, title in panels:
        _latency_panel(ax, names, title, variants, by, count, xlabel, h0)
    axes[0].set_ylabel("per-step planning time (ms, log scale)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _latency_cdf(
    configs: Sequence[SimConfig],
    density: Sequence[SimConfig],
    steps: _RunSteps,
    settings: SimSettings,
    h0: float,
    path: Path,
) -> Path:
    """CDF of per-step plan_ms per planner, in the densest variant (else the first env)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    if density:
        top = max(c.vehicles or 0 for c in density)
        chosen = [c for c in density if c.vehicles == top]
        where = f"{settings.density_env}, {top} vehicles"
    else:
        first_env = configs[0].env_name
        chosen = [c for c in configs if c.env_name == first_env and c.horizon_m == h0]
        where = first_env
    for c in chosen:
        values = np.sort([s["plan_ms"] for ep in steps.get(c.name, {}).values() for s in ep])
        if values.size:
            ax.step(
                values, np.arange(1, values.size + 1) / values.size, where="post", label=c.planner
            )
    ax.set_xscale("log")
    _plain_log_ticks(ax.xaxis)
    ax.set_xlabel("per-step planning time (ms, log scale)")
    ax.set_ylabel("fraction of steps")
    ax.set_title(f"Planning time distribution ({where}, horizon {h0:g} m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def _considered_vs_total(
    configs: Sequence[SimConfig],
    esovg_planners: Sequence[str],
    steps: _RunSteps,
    path: Path,
) -> Path:
    """Obstacles considered versus total per step, ESOVG at each rho, all env variants."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 5))
    ax = fig.subplots()
    top_total = 1.0
    for k, name in enumerate(esovg_planners):
        tot: list[float] = []
        con: list[float] = []
        for c in configs:
            if c.planner == name:
                for ep in steps.get(c.name, {}).values():
                    tot.extend(s["obstacles_total"] for s in ep)
                    con.extend(s["obstacles_considered"] for s in ep)
        if tot:
            top_total = max(top_total, max(tot))
            # Counts are integers: a fixed jitter of +-0.2 shows how many steps share a point.
            jitter = np.random.default_rng(k).uniform(-0.2, 0.2, size=(2, len(tot)))
            ax.scatter(np.add(tot, jitter[0]), np.add(con, jitter[1]), s=6, alpha=0.25,
                       color=f"C{k}", label=name, edgecolors="none")  # fmt: skip
    ax.plot([0, top_total], [0, top_total], "k--", lw=1, label="y = x (VG)")
    ax.set_xlabel("obstacles in the window (total, jittered)")
    ax.set_ylabel("obstacles ESOVG considered (jittered)")
    ax.set_title("Obstacles considered versus total, per step")
    ax.grid(alpha=0.3)
    ax.legend(markerscale=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def write_plots(
    configs: Sequence[SimConfig],
    pooled: Sequence[Mapping[str, Any]],
    steps: _RunSteps,
    settings: SimSettings,
    out: Path,
) -> tuple[Path, ...]:
    """The figures of a sweep, into ``out``; returns their paths. ``latency_vs_obstacles.png``
    only when the sweep has obstacle-count variants (``SimSettings.obstacles``)."""
    h0 = float(settings.horizons_m[0])
    by = {r["config"]: r for r in pooled}
    density = [c for c in configs if c.is_density and c.horizon_m == h0]
    clutter = [c for c in configs if c.is_clutter and c.horizon_m == h0]
    planners = list(dict.fromkeys(c.planner for c in configs))
    esovg_planners = [p for p in planners if p != "vg"]
    plots = [
        _latency_vs_count(
            density, by, esovg_planners, settings, h0, out / "latency_vs_vehicles.png"
        ),
        _latency_cdf(configs, density, steps, settings, h0, out / "latency_cdf.png"),
        _considered_vs_total(configs, esovg_planners, steps, out / "considered_vs_total.png"),
    ]
    if clutter:
        where = f"obstacles_count ({settings.clutter_env}, from {settings.clutter_start_m:g} m)"
        path = out / "latency_vs_obstacles.png"
        plot = _latency_vs_count(clutter, by, esovg_planners, settings, h0, path, _obstacles, where)
        plots.append(plot)
    return tuple(plots)
