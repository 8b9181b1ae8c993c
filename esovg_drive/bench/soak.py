"""Soak benchmark: many short episodes through :func:`esovg_drive.runner.run`, watching memory.

The resident set size (RSS) of this process, of each worker and of the helper processes (the
fork server the workers are forked from, the resource tracker) is sampled as episodes finish;
a worker's RSS counts the pages it shares with the fork server. A leak shows as drift:
RSS that keeps growing after the first episodes have warmed the caches up.

Files in the output folder: ``soak.csv`` (one row per sample), ``soak.json`` (the machine
header with the settings and the figures), ``soak.png`` (RSS against episodes) and ``run/``
(the run's own ``episodes.csv``, ``steps.csv`` and ``run.json``).
"""

from __future__ import annotations

import math
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from esovg_drive.bench.records import RowWriter, machine_header, write_json_atomic

SOAK_FIELDS = (
    "episode", "elapsed_s", "parent_rss_mb", "workers_rss_mb", "max_worker_rss_mb", "n_workers",
    "helpers_rss_mb",
)  # fmt: skip
#: Share of the episodes taken as warm-up: drift is measured from their end on.
WARMUP_SHARE = 0.1


@dataclass(frozen=True)
class SoakReport:
    """Where the soak wrote its files, and its figures (MB, episodes, s)."""

    csv_path: Path
    header_path: Path
    plot_path: Path
    figures: dict[str, Any]

    @property
    def summary(self) -> str:
        f = self.figures
        return "\n".join(
            [
                "| episodes | failed | workers | wall (s) | peak RSS parent (MB) "
                "| peak RSS one worker (MB) | drift parent (MB) | drift one worker (MB) "
                "| drift all workers (MB) |",
                "|---|---|---|---|---|---|---|---|---|",
                f"| {f['episodes']} | {f['failed']} | {f['workers']} | {f['wall_s']:.0f} "
                f"| {f['peak_parent_rss_mb']:.1f} | {f['peak_worker_rss_mb']:.1f} "
                f"| {f['drift_parent_mb']:+.1f} | {f['drift_worker_mb']:+.1f} "
                f"| {f['drift_workers_mb']:+.1f} |",
            ]
        )


def _mb(n_bytes: float) -> float:
    return round(n_bytes / 2**20, 2)


class _Sampler:
    """RSS of this process and its descendants, sampled every ``every`` episodes."""

    def __init__(self, writer: RowWriter, every: int, episodes: int) -> None:
        import psutil

        self._psutil = psutil
        self._me = psutil.Process()
        self._writer = writer
        self._every = every
        self._episodes = episodes
        self._t0 = time.perf_counter()
        self.done = 0
        self.rows: list[dict[str, Any]] = []

    def sample(self) -> None:
        rss: list[int] = []
        helpers = 0
        for child in self._me.children(recursive=True):
            try:
                size = child.memory_info().rss
                helper = child.ppid() == self._me.pid and any(
                    "forkserver" in part or "resource_tracker" in part for part in child.cmdline()
                )
            except (self._psutil.NoSuchProcess, self._psutil.AccessDenied):
                continue  # a worker that was just replaced
            if helper:  # the fork server and the resource tracker: not workers
                helpers += size
            else:
                rss.append(size)
        row = {
            "episode": self.done,
            "elapsed_s": round(time.perf_counter() - self._t0, 3),
            "parent_rss_mb": _mb(self._me.memory_info().rss),
            "workers_rss_mb": _mb(sum(rss)),
            "max_worker_rss_mb": _mb(max(rss, default=0)),
            "n_workers": len(rss),
            "helpers_rss_mb": _mb(helpers),
        }
        self.rows.append(row)
        self._writer.write(row)

    def __call__(self, result: Any) -> None:
        self.done += 1
        if self.done == 1 or self.done % self._every == 0 or self.done == self._episodes:
            self.sample()


def _drift(episodes: np.ndarray, values: np.ndarray, warmup: float) -> float:
    """Median of the last tenth of the samples minus that of the tenth after warm-up, MB."""
    after = values[episodes >= warmup]
    if len(after) < 2:
        return math.nan
    k = max(1, len(after) // 10)
    return float(np.median(after[-k:]) - np.median(after[:k]))


def _plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    from matplotlib.figure import Figure  # no pyplot: headless, the caller's backend kept

    x = [r["episode"] for r in rows]
    fig = Figure(figsize=(7, 4), dpi=120)
    ax = fig.subplots()
    ax.plot(x, [r["parent_rss_mb"] for r in rows], label="parent")
    ax.plot(x, [r["max_worker_rss_mb"] for r in rows], label="largest worker")
    ax.plot(x, [r["workers_rss_mb"] for r in rows], label="all workers (sum)")
    ax.set_xlabel("episodes finished")
    ax.set_ylabel("RSS (MB)")
    ax.set_ylim(bottom=0)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)


def run_soak(
    out: Path,
    episodes: int = 1000,
    max_steps: int = 20,
    workers: int = 1,
    env: str = "highway",
    agent: str = "esovg",
    seed: int = 0,
    sample_every: int = 10,
    progress: bool = True,
) -> SoakReport:
    """Run ``episodes`` episodes of at most ``max_steps`` steps, sampling RSS, into ``out``."""
    from esovg_drive.presets import load_agent_preset, load_env_preset
    from esovg_drive.runner import run

    if sample_every < 1:
        raise ValueError(f"sample_every: must be at least 1, got {sample_every}")
    env_preset = load_env_preset(env)
    agent_preset = load_agent_preset(agent)
    out.mkdir(parents=True, exist_ok=True)
    settings = {
        "env": env_preset.name,
        "agent": agent_preset.name,
        "episodes": episodes,
        "max_steps": max_steps,
        "workers": workers,
        "seed": seed,
        "sample_every": sample_every,
        "warmup_share": WARMUP_SHARE,
    }
    csv_path = out / "soak.csv"
    t0 = time.perf_counter()
    with RowWriter(csv_path, SOAK_FIELDS) as writer:
        sampler = _Sampler(writer, sample_every, episodes)
        sampler.sample()  # before the run: the parent alone
        summary = run(
            env_preset,
            agent_preset,
            episodes,
            seed,
            out / "run",
            progress=progress,
            max_steps=max_steps,
            workers=workers,
            on_episode=sampler,
        )
    wall = time.perf_counter() - t0
    rows = sampler.rows
    ep = np.array([r["episode"] for r in rows], dtype=float)
    parent = np.array([r["parent_rss_mb"] for r in rows])
    worker = np.array([r["max_worker_rss_mb"] for r in rows])
    total = np.array([r["workers_rss_mb"] for r in rows])
    warmup = WARMUP_SHARE * episodes
    peak_self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    figures = {
        "episodes": summary.episodes,
        "failed": summary.failed,
        "workers": summary.workers,
        "wall_s": round(wall, 1),
        "n_samples": len(rows),
        "peak_parent_rss_mb": float(parent.max()),
        "peak_parent_maxrss_mb": _mb(peak_self_kb * (1 if sys.platform == "darwin" else 1024)),
        "peak_worker_rss_mb": float(worker.max()),
        "peak_workers_rss_mb": float(total.max()),
        "drift_parent_mb": _drift(ep, parent, warmup),
        "drift_worker_mb": _drift(ep, worker, warmup),
        "drift_workers_mb": _drift(ep, total, warmup),
    }
    header_path = out / "soak.json"
    header = machine_header(settings, extra_packages=("gymnasium", "highway-env", "psutil"))
    header["figures"] = figures
    write_json_atomic(header_path, header)
    plot_path = out / "soak.png"
    title = (
        f"{env_preset.name} / {agent_preset.name}: {episodes} episodes of <= {max_steps} steps, "
        f"{summary.workers} worker(s)"
    )
    _plot(rows, plot_path, title)
    return SoakReport(csv_path, header_path, plot_path, figures)
