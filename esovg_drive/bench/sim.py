"""Closed-loop replanning latency: the planner inside highway-env, swept in one run.

Every configuration is one call of :func:`esovg_drive.runner.run` on the same seeds: an env
variant (the ``highway`` preset at each traffic density via ``vehicles_count``, and the other
env presets at their defaults) times a planner (ESOVG at each opening angle, and the full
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
* ``sim.md``: the pooled table, the density table, the pairs and the trajectory check;
* ``latency_vs_vehicles.png``, ``latency_cdf.png``, ``considered_vs_total.png``.

Both agents take the same shortcut: when the straight segment to a target is free it is the
shortest path, answered with no graph (``straight`` in ``steps.csv``). On such steps ESOVG
and VG do the same work, so the ratio over all steps mostly measures how often the shortcut
applies; the ratio over the graph steps is where the equilateral space can help.

Latencies are wall-clock times of one process running one episode at a time (``workers=1``,
the default):
a latency sweep must not share its cores with its own other episodes.
"""

from __future__ import annotations

import csv
import math
import os
import statistics
import time
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from esovg_drive.bench.records import (
    RowWriter,
    machine_header,
    write_json_atomic,
    write_text_atomic,
)
from esovg_drive.presets import (
    AgentPreset,
    EnvPreset,
    PresetError,
    load_agent_preset,
    load_env_preset,
)

FULL_VEHICLES = (10, 25, 50, 100, 150)
QUICK_VEHICLES = (10, 50, 150)
FULL_ENVS = ("merge", "roundabout", "highway-dense")
FULL_RHOS = (20.0, 30.0, 40.0)
QUICK_RHOS = (20.0,)
FULL_HORIZONS = (60.0, 120.0)
FULL_SEEDS = 3
QUICK_SEEDS = 1
FULL_MAX_STEPS = 150
QUICK_MAX_STEPS = 30

#: Step columns summarised as p50 and mean (milliseconds).
PHASES = ("cspace", "planner", "prepare", "filter", "graph", "search", "validate", "control")

FIELDS = (
    "config", "env", "env_preset", "vehicles", "planner", "method", "rho_deg", "horizon_m",
    "seed", "steps", "failed", "crashed", "offroad", "mean_speed_mps",
    "plan_p50_ms", "plan_p95_ms", "plan_p99_ms", "plan_max_ms", "plan_mean_ms",
    "env_step_p50_ms", "env_step_p99_ms",
    *(f"{p}_{s}_ms" for p in PHASES for s in ("p50", "mean")),
    "obstacles_total_mean", "obstacles_considered_mean", "considered_share", "widenings_mean",
    "straight_share", "graph_steps", "plan_graph_p50_ms", "plan_graph_p99_ms",
    "planner_graph_p50_ms",
    "plan_share_of_env_step", "plan_p99_over_p50", "same_trajectory_as_vg", "max_offset_m",
)  # fmt: skip

#: Columns of ``sim_pairs.csv``: an ESOVG configuration against VG in the same world, over
#: the steps both episodes of a seed made (paired by episode and step index).
PAIR_FIELDS = (
    "config", "vg_config", "env", "vehicles", "planner", "horizon_m", "steps",
    "esovg_straight_share", "vg_straight_share", "straight_agree",
    "esovg_p50_ms", "vg_p50_ms", "p50_ratio", "p99_ratio",
    "graph_steps", "esovg_graph_p50_ms", "vg_graph_p50_ms", "graph_p50_ratio",
    "esovg_graph_p99_ms", "vg_graph_p99_ms", "graph_p99_ratio", "planner_graph_p50_ratio",
)  # fmt: skip

_STEP_FLOATS = (
    "plan_ms", "env_step_ms", *(f"{p}_ms" for p in PHASES), "obstacles_total",
    "obstacles_considered", "widenings", "n_plans", "x_m", "y_m",
)  # fmt: skip
#: Boolean step columns, read as 1.0 / 0.0 (NaN when a log lacks them).
_STEP_BOOLS = ("straight",)


@dataclass(frozen=True)
class SimSettings:
    """What ``bench sim`` runs: env variants x planners x horizons, on the same seeds.

    ``vehicles`` are ``vehicles_count`` values of the ``density_env`` preset; ``envs`` are
    further env presets run at their defaults. Episodes use seeds ``first_seed`` to
    ``first_seed + n_seeds - 1`` and stop after ``max_steps`` steps (or at their own end).
    ESOVG runs at each of ``rhos_deg`` (initial opening angles); ``vg`` adds the full
    visibility graph, the baseline that the trajectory check compares ESOVG with, to within
    ``position_tol_m`` metres per step.
    """

    vehicles: tuple[int, ...] = FULL_VEHICLES
    envs: tuple[str, ...] = FULL_ENVS
    density_env: str = "highway"
    rhos_deg: tuple[float, ...] = FULL_RHOS
    vg: bool = True
    horizons_m: tuple[float, ...] = FULL_HORIZONS
    n_seeds: int = FULL_SEEDS
    first_seed: int = 0
    max_steps: int = FULL_MAX_STEPS
    esovg_agent: str = "esovg"
    vg_agent: str = "vg"
    position_tol_m: float = 1e-6
    workers: int = 1
    """Episodes run at once by :func:`esovg_drive.runner.run`; 1 for honest latencies."""

    def __post_init__(self) -> None:
        for name in ("vehicles", "envs", "rhos_deg", "horizons_m"):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, Iterable):
                raise ValueError(f"{name}: expected a sequence, got {value!r}")
            object.__setattr__(self, name, tuple(value))
        if any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in self.vehicles):
            raise ValueError(f"vehicles: need positive vehicle counts, got {self.vehicles}")
        if len(set(self.vehicles)) != len(self.vehicles):
            raise ValueError(f"vehicles: counts repeat, got {self.vehicles}")
        if not self.vehicles and not self.envs:
            raise ValueError("vehicles: no env variant to run (vehicles and envs are both empty)")
        if len(set(self.envs)) != len(self.envs):
            raise ValueError(f"envs: names repeat, got {self.envs}")
        checked = [("density_env", self.density_env)] if self.vehicles else []
        for field_name, env_name in [*checked, *(("envs", e) for e in self.envs)]:
            try:
                load_env_preset(env_name)
            except PresetError as exc:
                raise ValueError(f"{field_name}: {exc}") from None
        if not all(_is_number(r) and 0.0 < r < 90.0 for r in self.rhos_deg):
            raise ValueError(f"rhos_deg: opening angles must lie in (0, 90), got {self.rhos_deg}")
        if len(set(self.rhos_deg)) != len(self.rhos_deg):
            raise ValueError(f"rhos_deg: angles repeat, got {self.rhos_deg}")
        if not isinstance(self.vg, bool):
            raise ValueError(f"vg: expected True or False, got {self.vg!r}")
        if not self.rhos_deg and not self.vg:
            raise ValueError("rhos_deg: no planner to run (no opening angle and vg is False)")
        if not self.horizons_m or not all(_is_number(h) and h > 0 for h in self.horizons_m):
            raise ValueError(f"horizons_m: need positive distances, got {self.horizons_m}")
        if len(set(self.horizons_m)) != len(self.horizons_m):
            raise ValueError(f"horizons_m: distances repeat, got {self.horizons_m}")
        for name in ("n_seeds", "max_steps", "workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {value!r}")
        if isinstance(self.first_seed, bool) or not isinstance(self.first_seed, int):
            raise ValueError(f"first_seed: expected an integer, got {self.first_seed!r}")
        if not _is_number(self.position_tol_m) or not self.position_tol_m >= 0:
            raise ValueError(f"position_tol_m: must be >= 0, got {self.position_tol_m!r}")
        for name in ("esovg_agent", "vg_agent"):
            try:
                load_agent_preset(getattr(self, name))
            except PresetError as exc:
                raise ValueError(f"{name}: {exc}") from None

    @classmethod
    def quick(cls, **overrides: Any) -> SimSettings:
        """The small sweep of ``bench sim --quick`` (about a minute on one core)."""
        base: dict[str, Any] = {
            "vehicles": QUICK_VEHICLES,
            "rhos_deg": QUICK_RHOS,
            "n_seeds": QUICK_SEEDS,
            "max_steps": QUICK_MAX_STEPS,
        }
        return cls(**{**base, **overrides})

    @property
    def seeds(self) -> tuple[int, ...]:
        return tuple(range(self.first_seed, self.first_seed + self.n_seeds))

    def run_kwargs(self) -> dict[str, Any]:
        """Keyword arguments passed on to :func:`esovg_drive.runner.run` beyond its defaults."""
        return {"workers": self.workers} if self.workers != 1 else {}


def _is_number(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x)


# ---------------------------------------------------------------------------------------------
# The configurations.


@dataclass(frozen=True)
class SimConfig:
    """One configuration: an env variant, a planner and a horizon."""

    name: str
    """Folder name under ``runs/``, e.g. ``"highway-v50--esovg-r20--h60"``."""
    env: EnvPreset
    agent: AgentPreset
    env_name: str
    """The env variant, e.g. ``"highway-v50"`` or ``"merge"``."""
    env_preset: str
    """The preset file it was derived from (its stem), e.g. ``"highway"``."""
    vehicles: int | None
    """``vehicles_count`` of the env's config, if it sets one."""
    planner: str
    """``"esovg-r20"`` or ``"vg"``."""
    horizon_m: float
    is_density: bool = False
    """Whether this is a traffic-density variant of ``SimSettings.density_env``."""

    @property
    def method(self) -> str:
        return self.agent.settings.planning.method

    @property
    def rho_deg(self) -> float | None:
        return self.agent.settings.planning.rho_deg if self.method != "vg" else None

    @property
    def pair_key(self) -> tuple[str, float]:
        """Configurations with the same key drive the same seeds in the same world."""
        return (self.env_name, self.horizon_m)


def env_variants(settings: SimSettings) -> list[tuple[str, EnvPreset, int | None]]:
    """(variant name, preset, vehicles) of every env variant, densities first."""
    out: list[tuple[str, EnvPreset, int | None]] = []
    if settings.vehicles:
        base = load_env_preset(settings.density_env)
        for n in settings.vehicles:
            name = f"{base.name}-v{n}"
            config = {**base.config_dict(), "vehicles_count": n}
            out.append((name, replace(base, name=name, config=config), n))
    for env_name in settings.envs:
        preset = load_env_preset(env_name)
        count = preset.config.get("vehicles_count")
        out.append((preset.name, preset, count if isinstance(count, int) else None))
    return out


def _fmt_num(x: float) -> str:
    return f"{x:g}"


def configurations(settings: SimSettings) -> list[SimConfig]:
    """Every configuration, grouped so that ESOVG and VG of one world run back to back."""
    esovg = load_agent_preset(settings.esovg_agent)
    vg = load_agent_preset(settings.vg_agent)
    planners: list[tuple[str, AgentPreset, dict[str, Any]]] = [
        (f"esovg-r{_fmt_num(r)}", esovg, {"method": "esovg", "rho_deg": float(r)})
        for r in settings.rhos_deg
    ]
    if settings.vg:
        planners.append(("vg", vg, {"method": "vg"}))
    configs = []
    n_density = len(settings.vehicles)
    for k, (env_name, env, vehicles) in enumerate(env_variants(settings)):
        is_density = k < n_density
        for h in settings.horizons_m:
            for label, base, changes in planners:
                stages = base.settings
                targets = replace(
                    stages.targets,
                    horizon_m=float(h),
                    min_horizon_m=min(stages.targets.min_horizon_m, float(h)),
                )
                planning = replace(stages.planning, **changes)
                agent_name = f"{label}-h{_fmt_num(h)}"
                agent = replace(
                    base,
                    name=agent_name,
                    settings=replace(stages, targets=targets, planning=planning),
                )
                configs.append(
                    SimConfig(
                        name=f"{env_name}--{label}--h{_fmt_num(h)}",
                        env=env,
                        agent=agent,
                        env_name=env_name,
                        env_preset=env.path.stem,
                        vehicles=vehicles,
                        is_density=is_density,
                        planner=label,
                        horizon_m=float(h),
                    )
                )
    return configs


# ---------------------------------------------------------------------------------------------
# Reading a run's logs and reducing them.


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


# ---------------------------------------------------------------------------------------------
# ESOVG and VG drive the same trajectory.


@dataclass(frozen=True)
class TrajectoryCheck:
    """One ESOVG episode compared with the VG episode of the same world and seed."""

    config: str
    vg_config: str
    seed: int
    matches: bool
    n_steps: int
    n_steps_vg: int
    max_offset_m: float
    """Largest per-step distance between the two ego positions (over the common steps)."""
    first_offset_step: int | None
    """First step whose positions differ by more than the tolerance, or None."""


def compare_trajectories(
    steps: Sequence[Mapping[str, float]],
    reference: Sequence[Mapping[str, float]],
    tol_m: float = 1e-6,
) -> tuple[bool, float, int | None]:
    """Whether two step logs drive the same ego positions (``x_m``, ``y_m``) to ``tol_m``.

    Returns ``(matches, max_offset_m, first_offset_step)``; logs of different lengths never
    match (the first step one of them lacks counts as the first offset), nor do empty logs.

    >>> a = [{"x_m": 0.0, "y_m": 0.0}, {"x_m": 1.0, "y_m": 0.0}]
    >>> compare_trajectories(a, a)
    (True, 0.0, None)
    >>> compare_trajectories(a, [a[0], {"x_m": 1.0, "y_m": 0.5}])
    (False, 0.5, 1)
    """
    n = min(len(steps), len(reference))
    if n:
        xy = np.array([[s["x_m"], s["y_m"]] for s in steps[:n]], dtype=float)
        ref = np.array([[s["x_m"], s["y_m"]] for s in reference[:n]], dtype=float)
        offsets = np.hypot(*(xy - ref).T)
        offsets = np.where(np.isnan(offsets), np.inf, offsets)
        max_offset = float(offsets.max())
        bad = np.flatnonzero(offsets > tol_m)
        first: int | None = int(bad[0]) if bad.size else None
    else:
        max_offset, first = math.nan, None
    if first is None and len(steps) != len(reference):
        first = n
    matches = first is None and n > 0
    return matches, max_offset, first


def check_trajectories(
    configs: Sequence[SimConfig],
    steps: Mapping[str, Mapping[int, Sequence[Mapping[str, float]]]],
    seeds: Sequence[int],
    tol_m: float = 1e-6,
) -> list[TrajectoryCheck]:
    """Compare every ESOVG configuration's episodes with VG's of the same world and seeds.

    ``steps`` maps a configuration's name to its episodes' step rows by episode index
    (episode ``i`` ran seed ``seeds[i]``).
    """
    vg_of = {c.pair_key: c for c in configs if c.method == "vg"}
    checks = []
    for c in configs:
        vg = vg_of.get(c.pair_key)
        if c.method == "vg" or vg is None:
            continue
        for i, seed in enumerate(seeds):
            ours = steps.get(c.name, {}).get(i, [])
            ref = steps.get(vg.name, {}).get(i, [])
            matches, offset, first = compare_trajectories(ours, ref, tol_m)
            checks.append(
                TrajectoryCheck(c.name, vg.name, seed, matches, len(ours), len(ref), offset, first)
            )
    return checks


def pair_rows(
    configs: Sequence[SimConfig],
    steps: Mapping[str, Mapping[int, Sequence[Mapping[str, float]]]],
    seeds: Sequence[int],
) -> list[dict[str, Any]]:
    """Every ESOVG configuration against VG in the same world, step by step.

    Steps are paired by episode (seed) and step index, over the steps both episodes made
    (the same world states when the trajectories match). ``graph_steps`` are the pairs in
    which both agents built a graph (:func:`needs_graph`); the ``graph_*`` latencies and
    ratios are over those, ``p50_ratio``/``p99_ratio`` over all pairs. Ratios are ESOVG's
    percentile over VG's; ``planner_graph_p50_ratio`` uses the planner phase alone (the
    C-space and control are the same work for both).
    """
    vg_of = {c.pair_key: c for c in configs if c.method == "vg"}
    rows = []
    for c in configs:
        vg = vg_of.get(c.pair_key)
        if c.method == "vg" or vg is None:
            continue
        pairs: list[tuple[Mapping[str, float], Mapping[str, float]]] = []
        for i in range(len(seeds)):
            ours = steps.get(c.name, {}).get(i, [])
            ref = steps.get(vg.name, {}).get(i, [])
            pairs.extend(zip(ours, ref, strict=False))
        graph = [(a, b) for a, b in pairs if needs_graph(a) and needs_graph(b)]

        def pct(
            chosen: Sequence[tuple[Mapping[str, float], Mapping[str, float]]],
            side: int,
            q: float,
            key: str = "plan_ms",
        ) -> float:
            return _pct([pair[side][key] for pair in chosen], q)

        es50, vg50 = pct(pairs, 0, 50), pct(pairs, 1, 50)
        es_g50, vg_g50 = pct(graph, 0, 50), pct(graph, 1, 50)
        es_g99, vg_g99 = pct(graph, 0, 99), pct(graph, 1, 99)
        agree = [a.get("straight") == b.get("straight") for a, b in pairs]
        rows.append(
            _round(
                {
                    "config": c.name,
                    "vg_config": vg.name,
                    "env": c.env_name,
                    "vehicles": c.vehicles if c.vehicles is not None else "",
                    "planner": c.planner,
                    "horizon_m": c.horizon_m,
                    "steps": len(pairs),
                    "esovg_straight_share": _mean([a.get("straight", math.nan) for a, _ in pairs]),
                    "vg_straight_share": _mean([b.get("straight", math.nan) for _, b in pairs]),
                    "straight_agree": _mean([float(x) for x in agree]),
                    "esovg_p50_ms": es50,
                    "vg_p50_ms": vg50,
                    "p50_ratio": _ratio(es50, vg50),
                    "p99_ratio": _ratio(pct(pairs, 0, 99), pct(pairs, 1, 99)),
                    "graph_steps": len(graph),
                    "esovg_graph_p50_ms": es_g50,
                    "vg_graph_p50_ms": vg_g50,
                    "graph_p50_ratio": _ratio(es_g50, vg_g50),
                    "esovg_graph_p99_ms": es_g99,
                    "vg_graph_p99_ms": vg_g99,
                    "graph_p99_ratio": _ratio(es_g99, vg_g99),
                    "planner_graph_p50_ratio": _ratio(
                        pct(graph, 0, 50, "planner_ms"), pct(graph, 1, 50, "planner_ms")
                    ),
                }
            )
        )
    return rows


# ---------------------------------------------------------------------------------------------
# Rows, tables and plots.


def _config_cells(c: SimConfig) -> dict[str, Any]:
    return {
        "config": c.name,
        "env": c.env_name,
        "env_preset": c.env_preset,
        "vehicles": c.vehicles if c.vehicles is not None else "",
        "planner": c.planner,
        "method": c.method,
        "rho_deg": c.rho_deg if c.rho_deg is not None else "",
        "horizon_m": c.horizon_m,
    }


def _round(row: dict[str, Any]) -> dict[str, Any]:
    return {k: round(v, 6) if isinstance(v, float) else v for k, v in row.items()}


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


def markdown_tables(
    pooled: Sequence[Mapping[str, Any]],
    checks: Sequence[TrajectoryCheck],
    settings: SimSettings,
    pairs: Sequence[Mapping[str, Any]] = (),
) -> str:
    """The pooled table per configuration, the density table, the ESOVG-VG pairs (see
    :func:`pair_rows`) and the trajectory check."""
    seeds = settings.seeds
    out = [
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
        "others that planned.",
        "",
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
    density = density_rows(pooled, settings, pairs)
    if density:
        out += [
            "",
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
    if pairs:
        out += [
            "",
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


def density_rows(
    pooled: Sequence[Mapping[str, Any]],
    settings: SimSettings,
    pairs: Sequence[Mapping[str, Any]] = (),
) -> list[dict[str, Any]]:
    """Vehicles x horizon: ESOVG (first opening angle) and VG p50/p99 and their ratios, and,
    from ``pairs`` (:func:`pair_rows`), the straight share and the ratio on graph steps."""
    if not settings.rhos_deg or not settings.vg:
        return []
    first = f"esovg-r{_fmt_num(settings.rhos_deg[0])}"
    prefix = f"{load_env_preset(settings.density_env).name}-v"
    by = {(r["env"], r["horizon_m"], r["planner"]): r for r in pooled}
    paired = {p["config"]: p for p in pairs}
    rows = []
    for h in settings.horizons_m:
        for n in settings.vehicles:
            es, vg = (
                by.get((f"{prefix}{n}", float(h), first)),
                by.get((f"{prefix}{n}", float(h), "vg")),
            )
            if es is None or vg is None:
                continue
            pair = paired.get(es["config"], {})
            rows.append(
                {
                    "vehicles": n,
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
            )
    return rows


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


def _plots(
    configs: Sequence[SimConfig],
    pooled: Sequence[Mapping[str, Any]],
    steps: Mapping[str, Mapping[int, Sequence[Mapping[str, float]]]],
    settings: SimSettings,
    out: Path,
) -> tuple[Path, ...]:
    # Figures without pyplot render with Agg and leave the global backend alone (a notebook
    # calling run_sim keeps its inline backend).
    from matplotlib import ticker
    from matplotlib.figure import Figure

    def plain_log_ticks(axis: Any) -> None:  # 2, 5, 10, 20 rather than 2x10^0
        axis.set_major_formatter(ticker.LogFormatter())
        axis.set_minor_formatter(ticker.LogFormatter())

    h0 = float(settings.horizons_m[0])
    by = {r["config"]: r for r in pooled}
    density = [c for c in configs if c.is_density and c.horizon_m == h0]
    planners = list(dict.fromkeys(c.planner for c in configs))
    esovg_planners = [p for p in planners if p != "vg"]

    # Latency versus vehicles: ESOVG (each rho) and VG side by side, p50 and p99.
    fig = Figure(figsize=(10, 4))
    axes = fig.subplots(1, 2, sharey=True)
    panels = [(axes[0], esovg_planners, "ESOVG"), (axes[1], ["vg"] if settings.vg else [], "VG")]
    for ax, names, title in panels:
        env_line: dict[int, list[float]] = defaultdict(list)
        for k, name in enumerate(names):
            cs = sorted((c for c in density if c.planner == name), key=lambda c: c.vehicles or 0)
            xs = [c.vehicles for c in cs]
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
                env_line[c.vehicles or 0].append(by[c.name]["env_step_p50_ms"])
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
        plain_log_ticks(ax.yaxis)
        ax.set_xlabel(f"vehicles ({settings.density_env})")
        ax.set_title(f"{title}, horizon {h0:g} m")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("per-step planning time (ms, log scale)")
    fig.tight_layout()
    p1 = out / "latency_vs_vehicles.png"
    fig.savefig(p1, dpi=120)

    # CDF of per-step plan_ms per planner, in the densest variant.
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
    plain_log_ticks(ax.xaxis)
    ax.set_xlabel("per-step planning time (ms, log scale)")
    ax.set_ylabel("fraction of steps")
    ax.set_title(f"Planning time distribution ({where}, horizon {h0:g} m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    p2 = out / "latency_cdf.png"
    fig.savefig(p2, dpi=120)

    # Obstacles considered versus total per step, ESOVG at each rho, all env variants.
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
    p3 = out / "considered_vs_total.png"
    fig.savefig(p3, dpi=120)
    return p1, p2, p3


# ---------------------------------------------------------------------------------------------
# The run.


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


def run_sim(settings: SimSettings, out: Path, progress: bool = True) -> SimReport:
    """Run every configuration into ``out/runs/<config>``, then write the tables and plots."""
    from esovg_drive.runner import run

    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    configs = configurations(settings)
    header_path = out / "sim_header.json"
    record = {
        **asdict(settings),
        "seeds": list(settings.seeds),
        "configurations": [c.name for c in configs],
    }
    header = machine_header(record, extra_packages=("gymnasium", "highway-env"))
    header.update(seeds=list(settings.seeds), workers=settings.workers, load_average_start=_load())
    write_json_atomic(header_path, header)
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
    for path, data, fields in (
        (csv_path, rows, FIELDS),
        (summary_path, pooled, FIELDS),
        (pairs_path, pairs, PAIR_FIELDS),
    ):
        tmp = path.with_suffix(".csv.tmp")
        with RowWriter(tmp, fields) as writer:
            writer.write_many(data)
        tmp.replace(path)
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
    plots = _plots(configs, pooled, steps, settings, out)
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
