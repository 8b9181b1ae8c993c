"""Headless episode runs: an env preset, an agent preset, seeds in, CSV logs out.

Files in the output folder:

* ``episodes.csv``: one row per episode (outcome, distance, speed, latency percentiles);
* ``steps.csv``: one row per simulation step;
* ``run.json``: the resolved presets and the versions of Python, numpy, shapely, GEOS,
  gymnasium and highway-env, so the run can be reproduced.

Rows are appended and flushed as each episode finishes, so an interrupted run keeps every
finished episode; an episode that raises is recorded as failed and the run goes on. The
same seeds give the same files apart from the timing columns.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from esovg_drive.bench.records import RowWriter, machine_header, write_json_atomic
from esovg_drive.presets import AgentPreset, EnvPreset, preset_record

EPISODE_FIELDS = (
    "episode", "seed", "steps", "crashed", "offroad", "terminated", "truncated", "failed",
    "distance_m", "mean_speed_mps", "plan_p50_ms", "plan_p99_ms", "plan_max_ms",
    "env_step_p50_ms", "mean_considered", "mean_total", "n_no_path", "n_dropped", "error",
)  # fmt: skip
STEP_FIELDS = (
    "episode", "step", "plan_ms", "env_step_ms", "cspace_ms", "planner_ms", "prepare_ms",
    "filter_ms", "graph_ms", "search_ms", "validate_ms", "control_ms", "n_plans", "n_dropped",
    "obstacles_total", "obstacles_considered", "rho_deg", "widenings", "path_found",
    "path_length_m", "status", "x_m", "y_m", "heading_rad", "speed_mps", "crashed", "offroad",
)  # fmt: skip
#: Columns that hold wall-clock timings (they differ between otherwise identical runs).
TIMING_FIELDS = frozenset(
    {"plan_ms", "env_step_ms", "cspace_ms", "planner_ms", "prepare_ms", "filter_ms", "graph_ms",
     "search_ms", "validate_ms", "control_ms", "plan_p50_ms", "plan_p99_ms", "plan_max_ms",
     "env_step_p50_ms"}
)  # fmt: skip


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


def make_env(preset: EnvPreset, render_mode: str | None = None) -> Any:
    """``gymnasium.make`` the preset's environment with its config."""
    import gymnasium as gym

    import esovg_drive  # noqa: F401  (registers the esovg_drive/* ids)

    return gym.make(preset.id, config=dict(preset.config), render_mode=render_mode)


@dataclass(frozen=True)
class EpisodeResult:
    """One episode's row and its step rows."""

    row: dict[str, Any]
    steps: list[dict[str, Any]]


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def run_episode(
    env: Any,
    agent: Any,
    episode: int,
    seed: int,
    max_steps: int | None,
    observer: StepObserver | None = None,
) -> EpisodeResult:
    """Run one seeded episode; exceptions propagate (the caller records them)."""
    env.reset(seed=seed)
    agent.reset(env)
    if observer is not None:
        observer.on_reset(env, agent, episode)
    try:
        return _episode_loop(env, agent, episode, seed, max_steps, observer)
    finally:
        if observer is not None:
            observer.on_end(env, agent, episode)


def _episode_loop(
    env: Any,
    agent: Any,
    episode: int,
    seed: int,
    max_steps: int | None,
    observer: StepObserver | None,
) -> EpisodeResult:
    u = env.unwrapped
    steps: list[dict[str, Any]] = []
    plan_ms: list[float] = []
    env_ms: list[float] = []
    distance = 0.0
    position = np.array(u.vehicle.position, dtype=float)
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
        report = agent.last
        plan_ms.append((t1 - t0) * 1e3)
        env_ms.append((t2 - t1b) * 1e3)
        steps.append(
            {
                "episode": episode,
                "step": k,
                "plan_ms": round(plan_ms[-1], 4),
                "env_step_ms": round(env_ms[-1], 4),
                "cspace_ms": round(report.cspace_ms, 4),
                "planner_ms": round(report.planner_ms, 4),
                "prepare_ms": round(report.prepare_ms, 4),
                "filter_ms": round(report.filter_ms, 4),
                "graph_ms": round(report.graph_ms, 4),
                "search_ms": round(report.search_ms, 4),
                "validate_ms": round(report.validate_ms, 4),
                "control_ms": round(report.control_ms, 4),
                "n_plans": report.n_plans,
                "n_dropped": report.n_dropped,
                "obstacles_total": report.obstacles_total,
                "obstacles_considered": report.obstacles_considered,
                "rho_deg": report.rho_deg,
                "widenings": report.widenings,
                "path_found": report.path_found,
                "path_length_m": report.path_length_m,
                "status": report.status,
                "x_m": float(ego.position[0]),
                "y_m": float(ego.position[1]),
                "heading_rad": float(ego.heading),
                "speed_mps": float(ego.speed),
                "crashed": bool(ego.crashed),
                "offroad": bool(info.get("offroad", False)),
            }
        )
        k += 1
    speeds = [s["speed_mps"] for s in steps]
    row = {
        "episode": episode,
        "seed": seed,
        "steps": len(steps),
        "crashed": bool(u.vehicle.crashed),
        "offroad": any(s["offroad"] for s in steps),
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "failed": False,
        "distance_m": round(distance, 4),
        "mean_speed_mps": float(np.mean(speeds)) if speeds else math.nan,
        "plan_p50_ms": _percentile(plan_ms, 50),
        "plan_p99_ms": _percentile(plan_ms, 99),
        "plan_max_ms": max(plan_ms) if plan_ms else math.nan,
        "env_step_p50_ms": _percentile(env_ms, 50),
        "mean_considered": float(np.mean([s["obstacles_considered"] for s in steps]))
        if steps
        else 0.0,
        "mean_total": float(np.mean([s["obstacles_total"] for s in steps])) if steps else 0.0,
        "n_no_path": sum(1 for s in steps if not s["path_found"]),
        "n_dropped": sum(s["n_dropped"] for s in steps),
        "error": "",
    }
    return EpisodeResult(row, steps)


@dataclass(frozen=True)
class RunSummary:
    """Aggregates of a run, and where its files are."""

    out: Path
    episodes: int
    failed: int
    crashed: int
    offroad: int
    mean_speed_mps: float
    plan_p50_ms: float
    plan_p99_ms: float
    env_step_p50_ms: float
    n_no_path: int

    @property
    def plan_p99_over_env_p50(self) -> float:
        return self.plan_p99_ms / self.env_step_p50_ms if self.env_step_p50_ms else math.nan

    def table(self) -> str:
        ok = self.episodes - self.failed
        rate = 100.0 * self.crashed / ok if ok else math.nan
        lines = [
            "| episodes | failed | crashed | off-road | mean speed (m/s) | plan p50 / p99 (ms) "
            "| env.step p50 (ms) | plan p99 / env p50 | steps without path |",
            "|---|---|---|---|---|---|---|---|---|",
            f"| {self.episodes} | {self.failed} | {self.crashed} ({rate:.1f} %) | {self.offroad} "
            f"| {self.mean_speed_mps:.2f} | {self.plan_p50_ms:.3f} / {self.plan_p99_ms:.3f} "
            f"| {self.env_step_p50_ms:.2f} | {self.plan_p99_over_env_p50:.3f} | {self.n_no_path} |",
        ]
        return "\n".join(lines)


def run(
    env_preset: EnvPreset,
    agent_preset: AgentPreset,
    episodes: int,
    seed: int,
    out: Path,
    progress: bool = True,
    max_steps: int | None = None,
    observer: ObserverFactory | None = None,
) -> RunSummary:
    """Run ``episodes`` seeded episodes (seeds ``seed, seed + 1, ...``) headless into ``out``.

    ``observer`` makes a :class:`StepObserver` per episode (snapshots, video).
    """
    from esovg_drive.agents import make_agent

    if episodes < 1:
        raise ValueError(f"episodes: must be at least 1, got {episodes}")
    out.mkdir(parents=True, exist_ok=True)
    cap = max_steps if max_steps is not None else env_preset.max_steps
    write_json_atomic(
        out / "run.json",
        machine_header(
            {
                "env": preset_record(env_preset),
                "agent": preset_record(agent_preset),
                "episodes": episodes,
                "seed": seed,
                "max_steps": cap,
            },
            extra_packages=("gymnasium", "highway-env"),
        ),
    )
    render_mode = observer.render_mode if observer is not None else None
    env = make_env(env_preset, render_mode)
    agent = make_agent(agent_preset)
    plan_all: list[float] = []
    env_all: list[float] = []
    speeds: list[float] = []
    counts = {"failed": 0, "crashed": 0, "offroad": 0, "no_path": 0}
    with (
        RowWriter(out / "episodes.csv", EPISODE_FIELDS) as ep_writer,
        RowWriter(out / "steps.csv", STEP_FIELDS) as step_writer,
    ):
        bar = tqdm(
            range(episodes),
            desc=f"{env_preset.name} / {agent_preset.name}",
            unit="episode",
            disable=not progress,
        )
        for i in bar:
            episode_seed = seed + i
            try:
                watcher = observer(out, i) if observer is not None else None
                result = run_episode(env, agent, i, episode_seed, cap, watcher)
            except Exception as exc:  # an episode that raises is recorded; the run goes on
                row = {key: "" for key in EPISODE_FIELDS}
                row.update(
                    episode=i,
                    seed=episode_seed,
                    failed=True,
                    error=f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500],
                )
                ep_writer.write(row)
                counts["failed"] += 1
                if progress:
                    tqdm.write(
                        f"episode {i} (seed {episode_seed}) failed:\n"
                        + traceback.format_exc(limit=3)
                    )
                try:
                    env.close()
                finally:
                    env = make_env(env_preset, render_mode)
                continue
            step_writer.write_many(result.steps)
            ep_writer.write(result.row)
            plan_all.extend(s["plan_ms"] for s in result.steps)
            env_all.extend(s["env_step_ms"] for s in result.steps)
            speeds.append(result.row["mean_speed_mps"])
            counts["crashed"] += int(result.row["crashed"])
            counts["offroad"] += int(result.row["offroad"])
            counts["no_path"] += int(result.row["n_no_path"])
            bar.set_postfix(crashed=counts["crashed"], failed=counts["failed"])
    env.close()
    return RunSummary(
        out=out,
        episodes=episodes,
        failed=counts["failed"],
        crashed=counts["crashed"],
        offroad=counts["offroad"],
        mean_speed_mps=float(np.mean(speeds)) if speeds else math.nan,
        plan_p50_ms=_percentile(plan_all, 50),
        plan_p99_ms=_percentile(plan_all, 99),
        env_step_p50_ms=_percentile(env_all, 50),
        n_no_path=counts["no_path"],
    )
