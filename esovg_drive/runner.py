"""Headless episode runs: an env preset, an agent preset, seeds in, CSV logs out.

Files in the output folder:

* ``episodes.csv``: one row per episode (outcome, success and time to the goal, distance,
  speed, lateral acceleration p99, latency percentiles);
* ``steps.csv``: one row per simulation step (timings, the plan, the ego's pose, speed and
  measured yaw rate and lateral acceleration);
* ``run.json``: the resolved presets and the versions of Python, numpy, shapely, GEOS,
  gymnasium and highway-env, so the run can be reproduced.

Rows are appended and flushed as each episode finishes, so an interrupted run keeps every
finished episode, and ``resume=True`` continues it; an episode that raises is recorded as
failed (one line on stderr says so) and the run goes on. ``run.json`` is written before the
first episode and again at the end with the run's duration. Before anything is written, the
env preset is checked (its id and ``[config]`` keys, :func:`check_env_preset`) and the env
and the agent are built once in this process (:func:`preflight`), so that a preset that
cannot run fails at once instead of in every episode. Every column is described in
``docs/output.md``; real numbers are written rounded (:func:`csv_row`).

The same seeds give the same files apart from the timing columns, whether the episodes run
in this process, on local worker processes or on Ray (``workers``, ``backend``; see
:mod:`esovg_drive.backends`): rows are written in episode order. On worker processes an
episode past ``episode_timeout_s``, or whose worker dies, is a failed row too, and a new
worker takes over.

This module holds :func:`run`; the episode loop and its rows are in :mod:`esovg_drive.episode`,
the checks before a run in
:mod:`esovg_drive.run_checks`, the output folder (earlier results, resuming) in
:mod:`esovg_drive.run_folder` and the progress bar in :mod:`esovg_drive.progress`.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from esovg_drive.bench.records import RowWriter, machine_header, set_duration, write_json_atomic
from esovg_drive.episode import DECIMALS as DECIMALS
from esovg_drive.episode import EPISODE_FIELDS as EPISODE_FIELDS
from esovg_drive.episode import MS_DECIMALS as MS_DECIMALS
from esovg_drive.episode import STEP_FIELDS as STEP_FIELDS
from esovg_drive.episode import TIMING_FIELDS as TIMING_FIELDS
from esovg_drive.episode import EpisodeResult as EpisodeResult
from esovg_drive.episode import ObserverFactory as ObserverFactory
from esovg_drive.episode import StepObserver as StepObserver
from esovg_drive.episode import _percentile
from esovg_drive.episode import csv_row as csv_row
from esovg_drive.episode import plans as plans
from esovg_drive.episode import run_episode as run_episode
from esovg_drive.episode import yaw_rate_and_lateral_accel as yaw_rate_and_lateral_accel
from esovg_drive.presets import AgentPreset, EnvPreset, preset_record
from esovg_drive.progress import _Progress, _Totals
from esovg_drive.run_checks import BuildError as BuildError
from esovg_drive.run_checks import _check_run_args, preflight
from esovg_drive.run_checks import check_env_preset as check_env_preset
from esovg_drive.run_checks import episode_limit as episode_limit
from esovg_drive.run_checks import make_env as make_env
from esovg_drive.run_folder import RESULT_PATTERNS as RESULT_PATTERNS
from esovg_drive.run_folder import RESUME_KEYS as RESUME_KEYS
from esovg_drive.run_folder import ResumeError as ResumeError
from esovg_drive.run_folder import _check_folder, _open_folder
from esovg_drive.run_folder import complete_rows as complete_rows


@dataclass(frozen=True)
class RunSummary:
    """Aggregates of a run (finished episodes of earlier, resumed runs included), and where
    its files are."""

    out: Path
    episodes: int
    failed: int
    crashed: int
    offroad: int
    succeeded: int
    """Episodes that reached their goal without a crash or leaving the road."""
    mean_time_to_goal_s: float
    """Mean simulated time to the goal of the episodes that reached it, s (nan: none did)."""
    mean_speed_mps: float
    lat_accel_p99_mps2: float
    """p99 of the measured lateral acceleration's magnitude over every step, m/s^2."""
    plan_p50_ms: float
    plan_p99_ms: float
    env_step_p50_ms: float
    n_no_path: int
    workers: int = 1
    """Worker processes that played the episodes (1: this process)."""
    backend: str = "local"
    n_resumed: int = 0
    """Episodes already finished in ``out`` and kept by ``resume=True``."""

    @property
    def plan_p99_over_env_p50(self) -> float:
        """The p99 of every step's planning time over the median ``env.step``, pooled over
        the run's steps (``esovg-drive report`` gives the median of each episode's own)."""
        return self.plan_p99_ms / self.env_step_p50_ms if self.env_step_p50_ms else math.nan

    @property
    def success_rate(self) -> float:
        """Share of the episodes that did not fail that reached their goal (nan: none)."""
        ok = self.episodes - self.failed
        return self.succeeded / ok if ok else math.nan

    def table(self) -> str:
        ok = self.episodes - self.failed
        rate = 100.0 * self.crashed / ok if ok else math.nan
        lines = [
            "| episodes | failed | crashed | off-road | success | time to goal (s) "
            "| mean speed (m/s) | lat. accel p99 (m/s²) | plan p50 / p99, all steps (ms) "
            "| env.step p50 (ms) | plan p99 / env p50, all steps | steps without path |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            f"| {self.episodes} | {self.failed} | {self.crashed} ({rate:.1f} %) | {self.offroad} "
            f"| {self.succeeded} ({100.0 * self.success_rate:.1f} %) "
            f"| {self.mean_time_to_goal_s:.2f} | {self.mean_speed_mps:.2f} "
            f"| {self.lat_accel_p99_mps2:.2f} | {self.plan_p50_ms:.3f} / {self.plan_p99_ms:.3f} "
            f"| {self.env_step_p50_ms:.2f} | {self.plan_p99_over_env_p50:.3f} | {self.n_no_path} |",
        ]
        return "\n".join(lines)


def _results(
    jobs: list[Any], bar: _Progress, in_process: bool, backend: str, address: str | None,
    info: dict[str, Any],
) -> Iterator[EpisodeResult]:  # fmt: skip
    """The results of ``jobs`` as the episodes end, from this process or ``backend``
    (``info["workers"]``: the workers that play them); ``bar`` follows their steps."""
    from esovg_drive.backends import EpisodeWorker, play_local, play_ray

    if not jobs:
        return
    first = jobs[0]
    if in_process:
        worker = EpisodeWorker(first.env_preset, first.agent_preset, first.observer)
        worker.on_step = bar.step if bar.per_step else None
        yield from _play_here(jobs, worker)
    elif backend == "ray":
        yield from play_ray(jobs, info["workers"], address, info)
    else:
        counts = multiprocessing.RawArray("q", bar.episodes) if bar.per_step else None
        halt = bar.watch(counts, [job.episode for job in jobs]) if counts is not None else None
        try:
            yield from play_local(jobs, info["workers"], first.timeout_s, counts)
        finally:
            if halt is not None:
                halt()


def _write_results(
    results: Iterator[EpisodeResult],
    out: Path,
    todo: list[int],
    append: bool,
    totals: _Totals,
    bar: _Progress,
    on_episode: Callable[[EpisodeResult], None] | None,
) -> None:
    """Write the rows of ``results`` in episode order (``todo``) as they come, each
    episode's flushed whole, its steps first; add them to ``totals``."""
    waiting: dict[int, EpisodeResult] = {}  # finished ahead of an earlier episode
    order = iter(todo)
    next_episode = next(order, None)
    with (
        RowWriter(out / "episodes.csv", EPISODE_FIELDS, append=append) as ep_writer,
        RowWriter(out / "steps.csv", STEP_FIELDS, append=append) as step_writer,
    ):
        try:
            for result in results:
                bar.end(result)
                waiting[int(result.row["episode"])] = result
                while next_episode in waiting:
                    ready = waiting.pop(next_episode)
                    step_writer.write_many(csv_row(step) for step in ready.steps)
                    ep_writer.write(csv_row(ready.row))
                    totals.add_steps(ready.steps)
                    totals.add_row(ready.row)
                    if on_episode is not None:
                        on_episode(ready)
                    next_episode = next(order, None)
        finally:
            close = getattr(results, "close", None)
            if close is not None:
                close()


def _summary(out: Path, totals: _Totals, workers: int, backend: str, n_resumed: int) -> RunSummary:
    """The :class:`RunSummary` of ``totals``."""
    return RunSummary(
        out=out,
        episodes=totals.episodes,
        failed=totals.failed,
        crashed=totals.crashed,
        offroad=totals.offroad,
        succeeded=totals.succeeded,
        mean_time_to_goal_s=float(np.mean(totals.times_to_goal))
        if totals.times_to_goal
        else math.nan,
        mean_speed_mps=float(np.mean(totals.speeds)) if totals.speeds else math.nan,
        lat_accel_p99_mps2=_percentile(totals.lat_accel, 99),
        plan_p50_ms=_percentile(totals.plan_ms, 50),
        plan_p99_ms=_percentile(totals.plan_ms, 99),
        env_step_p50_ms=_percentile(totals.env_ms, 50),
        n_no_path=totals.no_path,
        workers=workers,
        backend=backend,
        n_resumed=n_resumed,
    )


def _settings(
    env_preset: EnvPreset,
    agent_preset: AgentPreset,
    counts: tuple[int, int, int | None],
    scale: tuple[int, str, str | None, float | None],
    in_process: bool,
) -> dict[str, Any]:
    """The ``settings`` of ``run.json``."""
    episodes, seed, cap = counts
    workers, backend, address, episode_timeout_s = scale
    return {
        "env": preset_record(env_preset),
        "agent": preset_record(agent_preset),
        "episodes": episodes,
        "seed": seed,
        "max_steps": cap,
        "backend": backend,
        "workers": workers,
        "in_process": in_process,
        "address": address,
        "episode_timeout_s": episode_timeout_s,
        "latency_under_load": workers > 1,
    }


def run(
    env_preset: EnvPreset,
    agent_preset: AgentPreset,
    episodes: int,
    seed: int,
    out: Path,
    progress: bool = True,
    max_steps: int | None = None,
    observer: ObserverFactory | None = None,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    exist_ok: bool = True,
    episode_timeout_s: float | None = None,
    on_episode: Callable[[EpisodeResult], None] | None = None,
) -> RunSummary:
    """Run ``episodes`` seeded episodes (seeds ``seed, seed + 1, ...``) headless into ``out``.

    Before anything is written the arguments and ``out`` are checked and the env and the
    agent built once here (:func:`preflight`): a bad preset raises :class:`PresetError` or
    :class:`BuildError`, a bad ``out`` :class:`OutputError`.

    Parameters
    ----------
    observer
        Makes a :class:`StepObserver` per episode (snapshots, video), in the process that
        plays the episode.
    workers
        Processes that play episodes. With 1 and no time limit the episodes run in this
        process, as a plain loop; otherwise on ``backend``. Rows are written in episode
        order whatever the order the episodes end in, and the files are those of a run
        in this process apart from the timing columns (:data:`TIMING_FIELDS`).
    backend
        ``"local"``: a pool of local worker processes; ``"ray"``: Ray tasks, on a local Ray
        instance of ``workers`` CPUs or, with ``address``, on that cluster.
    resume
        Continue the run in ``out``: episodes in its ``episodes.csv`` are kept and skipped,
        a torn last line and the steps of unfinished episodes are dropped. Raises
        :class:`ResumeError` when ``out/run.json`` has other presets, seed or step cap.
    exist_ok
        Without ``resume``, whether an ``out`` that holds an earlier run (any of
        :data:`RESULT_PATTERNS`) may be replaced: its files are deleted first. False
        raises :class:`OutputError` instead (the CLI's default; ``--overwrite`` is True).
    episode_timeout_s
        Wall-clock limit of one episode, s: an episode past it is a failed row (its worker
        is replaced). A worker process that dies fails its episode in the same way.
    on_episode
        Called in this process with each episode's result, in episode order, after its
        rows are on disk.
    """
    from esovg_drive.backends import EpisodeJob

    started, clock = datetime.now(UTC), time.perf_counter()
    scale = (workers, backend, address, episode_timeout_s)
    _check_run_args(episodes, seed, scale)
    found = _check_folder(out, resume, exist_ok)
    cap = max_steps if max_steps is not None else env_preset.max_steps
    render_mode = observer.render_mode if observer is not None else None
    limit = preflight(env_preset, agent_preset, seed, cap, render_mode)
    in_process = backend == "local" and workers == 1 and episode_timeout_s is None
    settings = _settings(env_preset, agent_preset, (episodes, seed, cap), scale, in_process)
    header, totals, done = _open_run(out, settings, episodes, resume, found, started)
    todo = [i for i in range(episodes) if i not in done]
    jobs = [
        EpisodeJob(env_preset, agent_preset, i, seed + i, cap, out, observer, episode_timeout_s)
        for i in todo
    ]
    info: dict[str, Any] = {"workers": max(1, min(workers, len(jobs)))}
    label = f"{env_preset.name} / {agent_preset.name}"
    bar = _Progress(progress, label, episodes, limit, totals)
    try:
        results = _results(jobs, bar, in_process, backend, address, info)
        _write_results(results, out, todo, bool(done), totals, bar, on_episode)
    finally:
        bar.close()
    write_json_atomic(out / "run.json", set_duration(header, time.perf_counter() - clock))
    n_workers = 1 if in_process else int(info["workers"])
    return _summary(out, totals, n_workers, backend, len(done))


def _open_run(
    out: Path, settings: dict[str, Any], episodes: int, resume: bool, found: list[Path],
    started: datetime,
) -> tuple[dict[str, Any], _Totals, set[int]]:  # fmt: skip
    """Open ``out`` (:func:`~esovg_drive.run_folder._open_folder`), write the header of its
    ``run.json`` and count the finished episodes it keeps; return the header, the totals and
    the kept episodes."""
    kept_rows, kept_steps, done = _open_folder(out, settings, episodes, resume, found)
    header = machine_header(settings, ("gymnasium", "highway-env"), started=started)
    write_json_atomic(out / "run.json", header)
    totals = _Totals()
    totals.add_steps(kept_steps)
    for row in kept_rows:
        totals.add_row(row)
    return header, totals, done


def _play_here(jobs: list[Any], worker: Any) -> Iterator[EpisodeResult]:
    """Play ``jobs`` one after another in this process."""
    try:
        for job in jobs:
            yield worker.play(job.episode, job.seed, job.max_steps, job.out)
    finally:
        worker.close()
