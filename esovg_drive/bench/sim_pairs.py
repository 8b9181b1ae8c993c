"""ESOVG against VG in the same world: the trajectory check and the step-by-step pairs.

Both planners are exact, so on the same seed they must drive the same trajectory
(:func:`compare_trajectories`, :func:`check_trajectories`); :func:`pair_rows` pairs their
steps by seed and step index and compares the latencies (``sim_pairs.csv``,
:data:`PAIR_FIELDS`). Re-exported by :mod:`esovg_drive.bench.sim`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from esovg_drive.bench.sim_configs import SimConfig
from esovg_drive.bench.sim_steps import _mean, _pct, _ratio, _round, _RunSteps, needs_graph

#: Columns of ``sim_pairs.csv``: an ESOVG configuration against VG in the same world, over
#: the steps both episodes of a seed made (paired by episode and step index).
PAIR_FIELDS = (
    "config", "vg_config", "env", "vehicles", "obstacles", "planner", "horizon_m", "steps",
    "esovg_straight_share", "vg_straight_share", "straight_agree",
    "esovg_p50_ms", "vg_p50_ms", "p50_ratio", "p99_ratio",
    "graph_steps", "esovg_graph_p50_ms", "vg_graph_p50_ms", "graph_p50_ratio",
    "esovg_graph_p99_ms", "vg_graph_p99_ms", "graph_p99_ratio", "planner_graph_p50_ratio",
)  # fmt: skip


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


_Pair = tuple[Mapping[str, float], Mapping[str, float]]


def _vg_partners(configs: Sequence[SimConfig]) -> Iterator[tuple[SimConfig, SimConfig]]:
    """Every ESOVG configuration with the VG one of the same world, in order."""
    vg_of = {c.pair_key: c for c in configs if c.method == "vg"}
    for c in configs:
        vg = vg_of.get(c.pair_key)
        if c.method == "vg" or vg is None:
            continue
        yield c, vg


def check_trajectories(
    configs: Sequence[SimConfig],
    steps: _RunSteps,
    seeds: Sequence[int],
    tol_m: float = 1e-6,
) -> list[TrajectoryCheck]:
    """Compare every ESOVG configuration's episodes with VG's of the same world and seeds.

    ``steps`` maps a configuration's name to its episodes' step rows by episode index
    (episode ``i`` ran seed ``seeds[i]``).
    """
    checks = []
    for c, vg in _vg_partners(configs):
        for i, seed in enumerate(seeds):
            ours = steps.get(c.name, {}).get(i, [])
            ref = steps.get(vg.name, {}).get(i, [])
            matches, offset, first = compare_trajectories(ours, ref, tol_m)
            checks.append(
                TrajectoryCheck(c.name, vg.name, seed, matches, len(ours), len(ref), offset, first)
            )
    return checks


def _side_pct(chosen: Sequence[_Pair], side: int, q: float, key: str = "plan_ms") -> float:
    """Percentile ``q`` of ``key`` on one side of the pairs (0: ESOVG, 1: VG)."""
    return _pct([pair[side][key] for pair in chosen], q)


def _pair_row(c: SimConfig, vg: SimConfig, pairs: Sequence[_Pair]) -> dict[str, Any]:
    """The ``sim_pairs.csv`` row of ESOVG configuration ``c`` against ``vg`` (see
    :func:`pair_rows`)."""
    graph = [(a, b) for a, b in pairs if needs_graph(a) and needs_graph(b)]
    es50, vg50 = _side_pct(pairs, 0, 50), _side_pct(pairs, 1, 50)
    es_g50, vg_g50 = _side_pct(graph, 0, 50), _side_pct(graph, 1, 50)
    es_g99, vg_g99 = _side_pct(graph, 0, 99), _side_pct(graph, 1, 99)
    agree = [a.get("straight") == b.get("straight") for a, b in pairs]
    return _round(
        {
            "config": c.name,
            "vg_config": vg.name,
            "env": c.env_name,
            "vehicles": c.vehicles if c.vehicles is not None else "",
            "obstacles": c.obstacles if c.obstacles is not None else "",
            "planner": c.planner,
            "horizon_m": c.horizon_m,
            "steps": len(pairs),
            "esovg_straight_share": _mean([a.get("straight", math.nan) for a, _ in pairs]),
            "vg_straight_share": _mean([b.get("straight", math.nan) for _, b in pairs]),
            "straight_agree": _mean([float(x) for x in agree]),
            "esovg_p50_ms": es50,
            "vg_p50_ms": vg50,
            "p50_ratio": _ratio(es50, vg50),
            "p99_ratio": _ratio(_side_pct(pairs, 0, 99), _side_pct(pairs, 1, 99)),
            "graph_steps": len(graph),
            "esovg_graph_p50_ms": es_g50,
            "vg_graph_p50_ms": vg_g50,
            "graph_p50_ratio": _ratio(es_g50, vg_g50),
            "esovg_graph_p99_ms": es_g99,
            "vg_graph_p99_ms": vg_g99,
            "graph_p99_ratio": _ratio(es_g99, vg_g99),
            "planner_graph_p50_ratio": _ratio(
                _side_pct(graph, 0, 50, "planner_ms"), _side_pct(graph, 1, 50, "planner_ms")
            ),
        }
    )


def pair_rows(
    configs: Sequence[SimConfig],
    steps: _RunSteps,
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
    rows = []
    for c, vg in _vg_partners(configs):
        pairs: list[_Pair] = []
        for i in range(len(seeds)):
            ours = steps.get(c.name, {}).get(i, [])
            ref = steps.get(vg.name, {}).get(i, [])
            pairs.extend(zip(ours, ref, strict=False))
        rows.append(_pair_row(c, vg, pairs))
    return rows
