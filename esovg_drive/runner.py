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

This module holds the episode loop, its rows and :func:`run`; the checks before a run are in
:mod:`esovg_drive.run_checks`, the output folder (earlier results, resuming) in
:mod:`esovg_drive.run_folder` and the progress bar in :mod:`esovg_drive.progress`.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from esovg_drive.bench.records import RowWriter, machine_header, set_duration, write_json_atomic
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

EPISODE_FIELDS = (
    "episode", "seed", "steps", "crashed", "offroad", "terminated", "truncated", "failed",
    "success", "time_to_goal_s", "traffic_crashed", "overtakes", "oncoming_passed",
    "oncoming_gap_m", "distance_m", "mean_speed_mps",
    "lat_accel_p99_mps2", "plan_p50_ms", "plan_p99_ms", "plan_max_ms", "env_step_p50_ms",
    "mean_considered", "mean_total", "n_no_path", "n_dropped", "error",
)  # fmt: skip
STEP_FIELDS = (
    "episode", "step", "plan_ms", "env_step_ms", "cspace_ms", "planner_ms", "prepare_ms",
    "filter_ms", "graph_ms", "search_ms", "validate_ms", "control_ms", "n_plans", "straight",
    "n_dropped", "obstacles_total", "obstacles_considered", "rho_deg", "widenings", "path_found",
    "path_length_m", "status", "slowed_for", "gap_m", "desired_speed_mps", "accel_mps2", "x_m",
    "y_m", "heading_rad", "speed_mps", "yaw_rate_radps", "lateral_accel_mps2", "crashed",
    "offroad",
)  # fmt: skip
#: Columns that hold wall-clock timings (they differ between otherwise identical runs).
TIMING_FIELDS = frozenset(
    {"plan_ms", "env_step_ms", "cspace_ms", "planner_ms", "prepare_ms", "filter_ms", "graph_ms",
     "search_ms", "validate_ms", "control_ms", "plan_p50_ms", "plan_p99_ms", "plan_max_ms",
     "env_step_p50_ms"}
)  # fmt: skip
#: Decimals of the real numbers written to the CSVs: wall-clock times (``*_ms``) to 0.1 us,
#: every other real number (s, m, m/s, rad, degrees, means) to 6 decimals.
MS_DECIMALS, DECIMALS = 4, 6


def _rounded(key: str, value: Any) -> Any:
    if isinstance(value, float) and math.isfinite(value):
        return round(float(value), MS_DECIMALS if key.endswith("_ms") else DECIMALS)
    return value


def csv_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """``row`` as written to a CSV: finite reals rounded to :data:`MS_DECIMALS` (``*_ms``
    columns) or :data:`DECIMALS`; nan, inf, integers, flags and text as they are."""
    return {key: _rounded(key, value) for key, value in row.items()}


class StepObserver(Protocol):
    """Watches one episode (snapshots, video); its time is not counted in any timing column."""

    def on_reset(self, env: Any, agent: Any, episode: int) -> None:
        """After ``env.reset`` and ``agent.reset``."""

    def on_step(self, env: Any, agent: Any, episode: int, step: int) -> None:
        """After ``agent.act`` and before ``env.step``: ``agent.last`` matches the env's state."""

    def on_end(self, env: Any, agent: Any, episode: int) -> None:
        """After the episode's last step (also when it raised)."""


class ObserverFactory(Protocol):
    """Plain, picklable settings that make one :class:`StepObserver` per episode."""

    render_mode: str | None
    """The render mode the env must be made with (``"rgb_array"`` for frames), or None."""

    def __call__(self, out: Path, episode: int) -> StepObserver:
        """The observer of ``episode`` of a run writing into ``out``."""


@dataclass(frozen=True)
class EpisodeResult:
    """One episode's row and its step rows."""

    row: dict[str, Any]
    steps: list[dict[str, Any]]
    trace: str = ""
    """The traceback of a failed episode that raised, for the console (not written)."""


def _percentile(values: Any, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def run_episode(
    env: Any,
    agent: Any,
    episode: int,
    seed: int,
    max_steps: int | None,
    observer: StepObserver | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> EpisodeResult:
    """Run one seeded episode; exceptions propagate (the caller records them).

    ``on_step(episode, step)`` is called after each step, outside the timed parts (the
    progress bar)."""
    env.reset(seed=seed)
    agent.reset(env)
    if observer is not None:
        observer.on_reset(env, agent, episode)
    try:
        return _episode_loop(env, agent, episode, seed, max_steps, observer, on_step)
    finally:
        if observer is not None:
            observer.on_end(env, agent, episode)


def yaw_rate_and_lateral_accel(
    heading_rad: float, new_heading_rad: float, speed_mps: float, new_speed_mps: float, dt_s: float
) -> tuple[float, float]:
    """The measured yaw rate (rad/s) and lateral acceleration (m/s^2) over one step of ``dt_s``.

    The yaw rate is the heading change wrapped to (-pi, pi] over ``dt_s``; the lateral
    acceleration is the step's mean speed times it, signed as the yaw rate (highway-env's
    heading grows from +x towards +y). This is what the car does, not what its lane bends.

    >>> yaw, lat = yaw_rate_and_lateral_accel(3.13, -3.13, 10.0, 10.0, 0.1)
    >>> round(yaw, 6), round(lat, 5)
    (0.231853, 2.31853)
    """
    turn = math.pi - (math.pi - (new_heading_rad - heading_rad)) % (2 * math.pi)
    yaw_rate = turn / dt_s
    return yaw_rate, 0.5 * (speed_mps + new_speed_mps) * yaw_rate


def plans(agent: Any) -> bool:
    """Whether ``agent`` plans paths: its ``plans`` attribute, else whether it is a
    :class:`~esovg_drive.agents.PlanningAgent`. The rows of an agent that does not (the
    IDM baseline) leave ``path_found``, ``path_length_m`` and ``n_no_path`` empty."""
    from esovg_drive.agents import PlanningAgent

    flag = getattr(agent, "plans", None)
    return bool(flag) if isinstance(flag, bool) else isinstance(agent, PlanningAgent)


def _step_row(
    episode: int, k: int, timings_ms: tuple[float, float], report: Any, ego: Any, info: Any
) -> dict[str, Any]:
    """The ``steps.csv`` row of step ``k`` (without the yaw-rate columns)."""
    return {
        "episode": episode,
        "step": k,
        "plan_ms": round(timings_ms[0], 4),
        "env_step_ms": round(timings_ms[1], 4),
        "cspace_ms": round(report.cspace_ms, 4),
        "planner_ms": round(report.planner_ms, 4),
        "prepare_ms": round(report.prepare_ms, 4),
        "filter_ms": round(report.filter_ms, 4),
        "graph_ms": round(report.graph_ms, 4),
        "search_ms": round(report.search_ms, 4),
        "validate_ms": round(report.validate_ms, 4),
        "control_ms": round(report.control_ms, 4),
        "n_plans": report.n_plans,
        "straight": bool(getattr(report, "straight", False)),
        "n_dropped": report.n_dropped,
        "obstacles_total": report.obstacles_total,
        "obstacles_considered": report.obstacles_considered,
        "rho_deg": report.rho_deg,
        "widenings": report.widenings,
        "path_found": report.path_found,
        "path_length_m": report.path_length_m,
        "status": report.status,
        "slowed_for": getattr(report, "slowed_for", ""),
        "gap_m": getattr(report, "gap_m", math.inf),
        "desired_speed_mps": getattr(report, "desired_speed_mps", math.nan),
        "accel_mps2": getattr(report, "accel_mps2", math.nan),
        "x_m": float(ego.position[0]),
        "y_m": float(ego.position[1]),
        "heading_rad": float(ego.heading),
        "speed_mps": float(ego.speed),
        "crashed": bool(ego.crashed),
        "offroad": bool(info.get("offroad", False)),
    }


def _episode_loop(
    env: Any,
    agent: Any,
    episode: int,
    seed: int,
    max_steps: int | None,
    observer: StepObserver | None,
    on_step: Callable[[int, int], None] | None = None,
) -> EpisodeResult:
    u = env.unwrapped
    planning = plans(agent)
    dt_s = 1.0 / float(u.config["policy_frequency"])  # one env.step of simulated time
    steps: list[dict[str, Any]] = []
    timings: list[tuple[float, float]] = []
    distance = 0.0
    ego = u.vehicle
    position = np.array(ego.position, dtype=float)
    heading, speed = float(ego.heading), float(ego.speed)
    terminated = truncated = False
    info: dict[str, Any] = {}
    k = 0
    while not (terminated or truncated):
        if max_steps is not None and k >= max_steps:
            truncated = True
            break
        t0 = time.perf_counter()
        action = agent.act(env)
        t1 = time.perf_counter()
        if observer is not None:
            observer.on_step(env, agent, episode, k)
            t1b = time.perf_counter()
        else:
            t1b = t1
        _, _, terminated, truncated, info = env.step(action)
        t2 = time.perf_counter()
        ego = u.vehicle
        new_position = np.array(ego.position, dtype=float)
        distance += float(np.hypot(*(new_position - position)))
        position = new_position
        timings.append(((t1 - t0) * 1e3, (t2 - t1b) * 1e3))
        row = _step_row(episode, k, timings[-1], agent.last, ego, info)
        if not planning:
            row["path_found"] = row["path_length_m"] = ""
        yaw, lat = yaw_rate_and_lateral_accel(
            heading, row["heading_rad"], speed, row["speed_mps"], dt_s
        )
        row["yaw_rate_radps"], row["lateral_accel_mps2"] = yaw, lat
        heading, speed = row["heading_rad"], row["speed_mps"]
        steps.append(row)
        if on_step is not None:
            on_step(episode, k)
        k += 1
    row = _episode_row(episode, seed, steps, timings, u, (terminated, truncated))
    _set_outcome(row, info, len(steps) * dt_s, distance, planning)
    return EpisodeResult(row, steps)


def _set_outcome(
    row: dict[str, Any], info: Mapping[str, Any], duration_s: float, distance_m: float,
    planning: bool,
) -> None:  # fmt: skip
    """Complete the ``episodes.csv`` row of an episode that lasted ``duration_s`` (simulated)
    from the env's last ``info``: success, time to the goal, crashed traffic; its distance;
    ``n_no_path`` left empty for an agent that does not plan."""
    if not planning:
        row["n_no_path"] = ""
    success = bool(info.get("success", False)) and not (row["crashed"] or row["offroad"])
    row["success"] = success
    row["time_to_goal_s"] = round(duration_s, 6) if success else math.nan
    row["traffic_crashed"] = int(info.get("traffic_crashed", 0))
    row["overtakes"] = int(info.get("overtakes", 0))
    row["oncoming_passed"] = int(info.get("oncoming_passed", 0))
    row["oncoming_gap_m"] = float(info.get("oncoming_gap_m", math.inf))
    row["distance_m"] = distance_m


def _episode_row(
    episode: int,
    seed: int,
    steps: list[dict[str, Any]],
    timings: list[tuple[float, float]],
    u: Any,
    ends: tuple[bool, bool],
) -> dict[str, Any]:
    """The ``episodes.csv`` row of a finished episode (success, time to goal and distance
    are the caller's)."""
    plan_ms = [t[0] for t in timings]
    env_ms = [t[1] for t in timings]
    speeds = [s["speed_mps"] for s in steps]
    return {
        "episode": episode,
        "seed": seed,
        "steps": len(steps),
        "crashed": bool(u.vehicle.crashed),
        "offroad": any(s["offroad"] for s in steps),
        "terminated": bool(ends[0]),
        "truncated": bool(ends[1]),
        "failed": False,
        "success": False,
        "time_to_goal_s": math.nan,
        "traffic_crashed": 0,
        "overtakes": 0,
        "oncoming_passed": 0,
        "oncoming_gap_m": math.inf,
        "distance_m": math.nan,
        "mean_speed_mps": float(np.mean(speeds)) if speeds else math.nan,
        "lat_accel_p99_mps2": _percentile([abs(s["lateral_accel_mps2"]) for s in steps], 99),
        "plan_p50_ms": _percentile(plan_ms, 50),
        "plan_p99_ms": _percentile(plan_ms, 99),
        "plan_max_ms": max(plan_ms) if plan_ms else math.nan,
        "env_step_p50_ms": _percentile(env_ms, 50),
        "mean_considered": float(np.mean([s["obstacles_considered"] for s in steps]))
        if steps
        else 0.0,
        "mean_total": float(np.mean([s["obstacles_total"] for s in steps])) if steps else 0.0,
        "n_no_path": sum(1 for s in steps if s["path_found"] != "" and not s["path_found"]),
        "n_dropped": sum(s["n_dropped"] for s in steps),
        "error": "",
    }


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
            "| mean speed (m/s) | lat. accel p99 (m/s²) | plan p50 / p99 (ms) "
            "| env.step p50 (ms) | plan p99 / env p50 | steps without path |",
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
