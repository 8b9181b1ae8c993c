"""One episode of a run: the loop of agent steps and env steps, and its rows.

``run_episode`` resets the env and the agent, steps them until the episode ends (or
``max_steps``), times the agent's step and the env's separately, and returns the
``episodes.csv`` row and the ``steps.csv`` rows (every column: ``docs/output.md``). The run
around it (folders, workers, progress) is :mod:`esovg_drive.runner`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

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
