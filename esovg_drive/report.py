"""Results pages from run folders: ``esovg-drive report DIR ...`` writes markdown to stdout.

Every number comes from the runs' ``episodes.csv`` (finished rows only) and every run is named
with the command, commit, machine and versions its ``run.json`` recorded, so a results page is
regenerated, never typed in.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


class ReportError(ValueError):
    """A run folder that cannot be reported; the message names it."""


@dataclass(frozen=True)
class Run:
    """One run folder: its record and its finished episodes."""

    path: Path
    record: dict[str, Any]
    episodes: list[dict[str, str]]

    @property
    def env(self) -> str:
        return str(self.record.get("settings", {}).get("env", {}).get("name", "?"))

    @property
    def agent(self) -> str:
        return str(self.record.get("settings", {}).get("agent", {}).get("name", "?"))

    def column(self, name: str) -> np.ndarray:
        """A numeric column over the episodes that did not fail (empty cells: nan)."""
        out = [
            float(row[name]) if row.get(name) not in (None, "") else math.nan
            for row in self.episodes
            if row.get("failed") != "True"
        ]
        return np.asarray(out, dtype=float)

    def flags(self, name: str) -> np.ndarray:
        return np.asarray(
            [row.get(name) == "True" for row in self.episodes if row.get("failed") != "True"]
        )


def load_run(path: Path) -> Run:
    """The run in folder ``path`` (its ``run.json`` and ``episodes.csv``)."""
    record_path, episodes_path = path / "run.json", path / "episodes.csv"
    if not record_path.is_file() or not episodes_path.is_file():
        raise ReportError(f"{path}: not a run folder (needs run.json and episodes.csv)")
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ReportError(f"{record_path}: unreadable run record: {exc}") from None
    with episodes_path.open(newline="", encoding="utf-8") as f:
        episodes = [row for row in csv.DictReader(f) if row.get("error") is not None]
    return Run(path, record, episodes)


def _mean(values: np.ndarray, digits: int) -> str:
    values = values[np.isfinite(values)]
    return f"{float(np.mean(values)):.{digits}f}" if len(values) else "-"


def _seeds(run: Run) -> str:
    seeds = sorted(int(row["seed"]) for row in run.episodes)
    return f"{seeds[0]}-{seeds[-1]}" if seeds else "-"


def outcome_row(run: Run) -> str:
    """One markdown row: outcomes, speed, lateral acceleration, time to the goal."""
    n = len(run.flags("crashed"))
    failed = len(run.episodes) - n
    success = run.flags("success") if run.episodes and "success" in run.episodes[0] else None
    rate = (
        f"{100.0 * success.mean():.0f} % ({int(success.sum())})"
        if success is not None and n
        else "-"
    )
    to_goal = _mean(run.column("time_to_goal_s"), 2) if success is not None else "-"
    lateral = run.column("lat_accel_p99_mps2") if success is not None else np.zeros(0)
    lat = f"{float(np.nanmax(lateral)):.2f}" if len(lateral) and np.isfinite(lateral).any() else "-"
    crashed, offroad = int(run.flags("crashed").sum()), int(run.flags("offroad").sum())
    speed = _mean(run.column("mean_speed_mps"), 2)
    return (
        f"| `{run.path.name}` | {run.env} | {run.agent} | {n} ({_seeds(run)}) | {failed} "
        f"| {crashed} | {offroad} "
        f"| {rate} | {_short(run, success)} | {to_goal} | {speed} | {lat} |"
    )


def _short(run: Run, success: np.ndarray | None) -> str:
    """Episodes that ended short of the goal without a crash or leaving the road, and (in
    brackets) how many of those ended with other vehicles crashed on the road."""
    if success is None or not len(success):
        return "-"
    short = ~success & ~run.flags("crashed") & ~run.flags("offroad")
    if "traffic_crashed" not in run.episodes[0]:
        return f"{int(short.sum())} (-)"
    piled = short & (np.nan_to_num(run.column("traffic_crashed")) > 0)
    return f"{int(short.sum())} ({int(piled.sum())})"


PASSES_NOTE = (
    "Counted by the env for evaluation (`esovg_drive.sim.passing`): a vehicle within 12 m to "
    "the side passes from ahead to behind the ego; the side gap is between the two boxes' "
    "long sides while abreast, negative where they overlapped sideways (met in one lane)."
)


OUTCOME_HEADER = (
    "| run | env | agent | episodes (seeds) | failed | crashed | off-road | success | "
    "short of the goal (with crashed traffic) | "
    "mean time to goal (s) | mean speed (m/s) | lateral accel., worst episode p99 (m/s²) |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


PASSES_HEADER = (
    "| run | env | agent | overtakes per episode | oncoming vehicles gone by | least side gap "
    "to one (m) | episodes where one went by overlapping sideways |\n"
    "|---|---|---|---|---|---|---|"
)


def passes_row(run: Run) -> str | None:
    """Overtakes and oncoming passes (``None`` for a run without those columns, or where
    nothing passed)."""
    if not run.episodes or "overtakes" not in run.episodes[0]:
        return None
    overtakes, passed = run.column("overtakes"), run.column("oncoming_passed")
    gaps = run.column("oncoming_gap_m")
    if not (np.nansum(overtakes) or np.nansum(passed)):
        return None
    least = f"{float(np.nanmin(gaps)):.2f}" if np.isfinite(gaps).any() else "-"
    met = int(np.sum(gaps < 0))
    return (
        f"| `{run.path.name}` | {run.env} | {run.agent} | {_mean(overtakes, 2)} "
        f"| {int(np.nansum(passed))} | {least} | {met} |"
    )


def latency_row(run: Run) -> str:
    """Planning p50 / p99 against ``env.step``'s median, pooled over the run's episodes
    (medians of the per-episode figures; a run with more than one worker says so)."""
    workers = run.record.get("settings", {}).get("workers", "?")
    p50, p99 = run.column("plan_p50_ms"), run.column("plan_p99_ms")
    env = run.column("env_step_p50_ms")
    if not len(env):
        return f"| `{run.path.name}` | {run.env} | {run.agent} | {workers} | - | - | - | - |"
    ratio = float(np.nanmedian(p99 / env)) if len(env) else math.nan
    return (
        f"| `{run.path.name}` | {run.env} | {run.agent} | {workers} "
        f"| {float(np.nanmedian(p50)):.2f} "
        f"| {float(np.nanmedian(p99)):.2f} | {float(np.nanmedian(env)):.2f} | {ratio:.3f} |"
    )


LATENCY_NOTE = (
    "Each figure is the median over the run's episodes of that episode's own figure (its p50, "
    "its p99, its `env.step` median, its p99 / `env.step` median), not a percentile of all steps "
    "pooled; `steps.csv` holds every step for that."
)
LATENCY_HEADER = (
    "| run | env | agent | workers | plan p50 (ms) | plan p99 (ms) | env.step p50 (ms) "
    "| plan p99 / env.step p50 |\n|---|---|---|---|---|---|---|---|"
)


def provenance_line(run: Run) -> str:
    """How the run was made: command, commit, machine, versions, date."""
    return record_line(run.path.name, run.record)


def record_line(name: str, r: dict[str, Any]) -> str:
    """A run's or benchmark's record (``run.json``, ``*_header.json``) as one line:
    command, commit, machine, versions, start and duration."""
    prov = r.get("provenance") or {}
    command = " ".join(prov.get("command") or []) or "(not recorded)"
    commit = prov.get("git_commit")
    state = (
        "not recorded"
        if commit is None
        else commit[:7] + (" (dirty)" if prov.get("git_dirty") else "")
    )
    packages = r.get("packages") or {}
    named = (
        ("python", r.get("python")), ("numpy", r.get("numpy")), ("shapely", r.get("shapely")),
        ("GEOS", r.get("geos")), ("highway-env", packages.get("highway-env")),
        *((name, packages.get(name)) for name in PEERS),
        ("compiled filters: Numba", r.get("jit")),
    )  # fmt: skip
    versions = ", ".join(f"{k} {v}" for k, v in named if v)
    machine = f"{r.get('host', '?')} ({r.get('cpu', '?')}, {r.get('cpu_count', '?')} cores)"
    duration = prov.get("duration_s")
    took = f", {float(duration) / 60.0:.1f} min" if isinstance(duration, int | float) else ""
    return (
        f"- `{name}`: `{command}` at commit {state}; {machine}; {versions}; "
        f"{prov.get('started_utc') or r.get('created_utc', '?')}{took}"
    )


def same_trajectories(a: Run, b: Run) -> tuple[int, int, bool]:
    """Episodes and steps that two runs share (by seed), and whether the ego's pose and
    speed agree exactly on every one of them."""

    def poses(run: Run) -> dict[tuple[int, int], tuple[str, ...]]:
        seed_of = {row["episode"]: int(row["seed"]) for row in run.episodes}
        out: dict[tuple[int, int], tuple[str, ...]] = {}
        with (run.path / "steps.csv").open(newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                if row["episode"] in seed_of:
                    key = (seed_of[row["episode"]], int(row["step"]))
                    out[key] = (row["x_m"], row["y_m"], row["heading_rad"], row["speed_mps"])
        return out

    pa, pb = poses(a), poses(b)
    shared = pa.keys() & pb.keys()
    seeds_a = {s for s, _ in pa}
    seeds_b = {s for s, _ in pb}
    episodes = len(seeds_a & seeds_b)
    lengths_agree = all(
        {k for k in pa if k[0] == s} == {k for k in pb if k[0] == s} for s in seeds_a & seeds_b
    )
    return episodes, len(shared), lengths_agree and all(pa[k] == pb[k] for k in shared)


#: Peers whose versions a benchmark header records.
PEERS = ("pyvisgraph", "extremitypathfinder", "numba")
#: A benchmark folder's markdown tables and record, by benchmark.
BENCHMARKS = {"static": ("static.md", "static_header.json"), "sim": ("sim.md", "sim_header.json")}


def bench_kind(path: Path) -> str | None:
    """``"static"`` or ``"sim"`` for a folder that ``esovg-drive bench`` wrote, else None."""
    for kind, (tables, header) in BENCHMARKS.items():
        if (path / tables).is_file() and (path / header).is_file():
            return kind
    return None


def bench_section(path: Path) -> str:
    """A benchmark folder's own markdown tables (its headings one level down) and the
    record of the run that wrote them."""
    kind = bench_kind(path)
    if kind is None:
        raise ReportError(f"{path}: not a benchmark folder (needs static.md and "
                          "static_header.json, or sim.md and sim_header.json)")  # fmt: skip
    tables, header = BENCHMARKS[kind]
    try:
        record = json.loads((path / header).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ReportError(f"{path / header}: unreadable benchmark record: {exc}") from None
    text = (path / tables).read_text(encoding="utf-8").strip()
    text = "\n".join("#" + line if line.startswith("#") else line for line in text.splitlines())
    title = f"### `esovg-drive bench {kind}`: {path.name}"
    return f"{title}\n\n{text}\n\n{record_line(path.name, record)}\n"


def report(paths: Sequence[Path], compare: Sequence[tuple[Path, Path]] = ()) -> str:
    """The markdown page for the folders in ``paths``: benchmark folders (``bench static``,
    ``bench sim``) as their own tables with their records, then the runs' tables (and the
    trajectory comparisons)."""
    benches = [Path(p) for p in paths if bench_kind(Path(p)) is not None]
    runs = [load_run(Path(p)) for p in paths if bench_kind(Path(p)) is None]
    head = [bench_section(p) for p in benches]
    if not runs:
        return "\n".join(head)
    lines = [*head, "### Outcomes", "", OUTCOME_HEADER, *(outcome_row(r) for r in runs), ""]
    passes = [row for row in (passes_row(r) for r in runs) if row is not None]
    if passes:
        lines += ["### Passes", "", PASSES_NOTE, "", PASSES_HEADER, *passes, ""]
    lines += ["### Planning cost", "", LATENCY_NOTE, "", LATENCY_HEADER]
    lines += [*(latency_row(r) for r in runs), ""]
    if compare:
        lines += ["### Same trajectories", ""]
        for pa, pb in compare:
            a, b = load_run(Path(pa)), load_run(Path(pb))
            episodes, steps, same = same_trajectories(a, b)
            verdict = "identical" if same else "DIFFERENT"
            lines.append(
                f"- {a.env}: `{a.agent}` and `{b.agent}` on {episodes} shared seeds, "
                f"{steps} steps: {verdict} (ego position, heading and speed as written)"
            )
        lines.append("")
    lines += ["### Runs", "", *(provenance_line(r) for r in runs)]
    return "\n".join(lines) + "\n"
