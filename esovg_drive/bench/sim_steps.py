"""Reading the logs of a ``bench sim`` run and reducing its steps to latency statistics.

:func:`read_steps` and :func:`read_episodes` read a run folder's ``steps.csv`` and
``episodes.csv``; :func:`latency_stats` reduces step rows to percentiles of the agent's step
and of ``env.step``, the phase split (:data:`PHASES`), obstacle counts, and the share of steps
decided by the free straight segment (:func:`needs_graph`). Re-exported by
:mod:`esovg_drive.bench.sim`.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Step columns summarised as p50 and mean (milliseconds).
PHASES = ("cspace", "planner", "prepare", "filter", "graph", "search", "validate", "control")

_STEP_FLOATS = (
    "plan_ms", "env_step_ms", *(f"{p}_ms" for p in PHASES), "obstacles_total",
    "obstacles_considered", "widenings", "n_plans", "x_m", "y_m",
)  # fmt: skip
#: Boolean step columns, read as 1.0 / 0.0 (NaN when a log lacks them).
_STEP_BOOLS = ("straight",)

#: A run's step rows: by configuration name, then by episode index.
_RunSteps = Mapping[str, Mapping[int, Sequence[Mapping[str, float]]]]


def read_steps(folder: Path) -> dict[int, list[dict[str, float]]]:
    """The step rows of the run in ``folder``, by episode index, the numeric columns only."""
    episodes: dict[int, list[dict[str, float]]] = defaultdict(list)
    path = folder / "steps.csv"
    if not path.exists():
        return {}
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            step = {k: float(row[k]) if row.get(k, "") != "" else math.nan for k in _STEP_FLOATS}
            for k in _STEP_BOOLS:
                value = row.get(k, "")
                step[k] = 1.0 if value == "True" else 0.0 if value == "False" else math.nan
            episodes[int(row["episode"])].append(step)
    return dict(episodes)


def read_episodes(folder: Path) -> dict[int, dict[str, str]]:
    """The episode rows of the run in ``folder``, by episode index."""
    path = folder / "episodes.csv"
    if not path.exists():
        return {}
    with path.open(newline="") as f:
        return {int(r["episode"]): r for r in csv.DictReader(f)}


def _pct(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else math.nan


def _ratio(a: float, b: float) -> float:
    return a / b if b and not math.isnan(a) and not math.isnan(b) else math.nan


def _round(row: dict[str, Any]) -> dict[str, Any]:
    return {k: round(v, 6) if isinstance(v, float) else v for k, v in row.items()}


def needs_graph(step: Mapping[str, float]) -> bool:
    """Whether a step built a graph: it planned, and not every plan was the free straight
    segment (a log without the ``straight`` column counts every planning step)."""
    return step.get("n_plans", 1.0) > 0 and step.get("straight", 0.0) != 1.0


def latency_stats(steps: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """Percentiles of ``plan_ms`` and ``env_step_ms``, p50 and mean of each phase, counts,
    the share of steps decided by the free straight segment and the latency of the others."""
    plan = [s["plan_ms"] for s in steps]
    env = [s["env_step_ms"] for s in steps]
    out: dict[str, float] = {
        "plan_p50_ms": _pct(plan, 50),
        "plan_p95_ms": _pct(plan, 95),
        "plan_p99_ms": _pct(plan, 99),
        "plan_max_ms": max(plan) if plan else math.nan,
        "plan_mean_ms": _mean(plan),
        "env_step_p50_ms": _pct(env, 50),
        "env_step_p99_ms": _pct(env, 99),
    }
    for p in PHASES:
        values = [s[f"{p}_ms"] for s in steps]
        out[f"{p}_p50_ms"] = _pct(values, 50)
        out[f"{p}_mean_ms"] = _mean(values)
    total = _mean([s["obstacles_total"] for s in steps])
    considered = _mean([s["obstacles_considered"] for s in steps])
    graph = [s for s in steps if needs_graph(s)]
    out.update(
        obstacles_total_mean=total,
        obstacles_considered_mean=considered,
        considered_share=_ratio(considered, total),
        widenings_mean=_mean([s["widenings"] for s in steps]),
        straight_share=_mean([s.get("straight", math.nan) for s in steps]),
        graph_steps=len(graph),
        plan_graph_p50_ms=_pct([s["plan_ms"] for s in graph], 50),
        plan_graph_p99_ms=_pct([s["plan_ms"] for s in graph], 99),
        planner_graph_p50_ms=_pct([s["planner_ms"] for s in graph], 50),
        plan_share_of_env_step=_ratio(out["plan_p50_ms"], out["env_step_p50_ms"]),
        plan_p99_over_p50=_ratio(out["plan_p99_ms"], out["plan_p50_ms"]),
    )
    return out
