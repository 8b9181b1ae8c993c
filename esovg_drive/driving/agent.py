"""The planning agent: each step, perception -> prediction -> targets and planning ->
tracking -> speed, and a report of what each stage did.

The agent knows the world only through :class:`~esovg_drive.driving.world.World`. It
replans with ESOVG (or the full VG) every step and follows the path with pure pursuit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.control import SteeringCommand, no_reverse, pure_pursuit
from esovg_drive.driving.perception import Percept, RoadWindow, perceive
from esovg_drive.driving.planning import PlanChoice, Start, choose_path, start_point
from esovg_drive.driving.prediction import Obstacles, footprints
from esovg_drive.driving.settings import AgentSettings
from esovg_drive.driving.speed import (
    acceleration,
    box_clear,
    desired_speed,
    junction_span,
    leader,
    nearer,
    yield_point,
)
from esovg_drive.driving.targets import keep_lane_path
from esovg_drive.driving.tracking import hold_lateral, pursuit_params, steer
from esovg_drive.driving.world import ControlLimits, World
from esovg_drive.geometry import FloatArray
from esovg_drive.jit import warm_up


@dataclass(frozen=True)
class StepReport:
    """What an agent did in one step, for the step log (times in ms)."""

    path_found: bool
    path_length_m: float
    obstacles_total: int
    obstacles_considered: int
    rho_deg: float
    widenings: int
    status: str
    n_plans: int = 0
    n_dropped: int = 0
    cspace_ms: float = 0.0
    """Perception and prediction."""
    planner_ms: float = 0.0
    """Targets and plans (the phases below, summed over the step's plans, and the rest)."""
    control_ms: float = 0.0
    """Tracking and speed."""
    prepare_ms: float = 0.0
    filter_ms: float = 0.0
    graph_ms: float = 0.0
    search_ms: float = 0.0
    validate_ms: float = 0.0
    straight: bool = False
    """Every plan of the step was answered by the free straight segment to its target, with
    no graph (the same shortcut for every method, the full VG's included)."""
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    lookahead_point: np.ndarray | None = field(default=None, repr=False)
    polygons: tuple[Polygon, ...] = field(default=(), repr=False)
    considered_indices: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)
    region: Polygon | MultiPolygon | None = field(default=None, repr=False)
    target: np.ndarray | None = field(default=None, repr=False)
    start: np.ndarray | None = field(default=None, repr=False)
    """Where the plan started (the ego's centre, or just outside what covers it)."""
    slowed_for: str = ""
    """What the speed stage kept its gap to: ``leader`` (the first obstacle on the path),
    ``yield`` (where the ego stops for traffic), ``junction`` (the stop line, while the leader
    would leave the ego standing in the junction), or empty (nothing in the way)."""
    gap_m: float = math.inf
    """The gap along the path to it (m)."""
    desired_speed_mps: float = math.nan
    """The desired speed after the curve limits."""
    accel_mps2: float = math.nan
    """The acceleration commanded (after the no-reverse guard)."""


class _Speed(NamedTuple):
    """What the speed stage decided, for the report."""

    slowed_for: str
    gap_m: float
    desired_speed_mps: float
    accel_mps2: float


def _normalise(value: float, lo: float, hi: float) -> float:
    return float(np.clip(2.0 * (value - lo) / (hi - lo) - 1.0, -1.0, 1.0))


def action_of(accel_mps2: float, steering_rad: float, limits: ControlLimits) -> np.ndarray:
    """The env's normalised ``[acceleration, steering]`` action."""
    (a_lo, a_hi), (s_lo, s_hi) = limits.accel_range, limits.steering_range
    return np.array(
        [_normalise(accel_mps2, a_lo, a_hi), _normalise(steering_rad, s_lo, s_hi)],
        dtype=np.float32,
    )


def world_of(env: Any) -> World:
    """The :class:`World` behind a (wrapped) environment."""
    world = getattr(env, "unwrapped", env)
    if not isinstance(world, World):
        raise TypeError(f"env: {type(world).__name__} does not provide the driving World interface")
    return world


class PlanningAgent:
    """Replans with ESOVG (or the full VG) every step and follows the path with pure pursuit."""

    def __init__(self, settings: AgentSettings | None = None, name: str = "planning") -> None:
        self.settings = settings or AgentSettings()
        self.name = name
        self.last: StepReport | None = None
        self._window = RoadWindow(self.settings.perception)
        warm_up()  # the compiled filters load now, not in the first step's timing

    @classmethod
    def from_preset(cls, preset: Any) -> PlanningAgent:
        """The agent an agent preset describes (its stages' settings)."""
        return cls(preset.settings, name=preset.name)

    def reset(self, env: Any) -> None:
        """Forget the previous episode."""
        self.last = None
        self._window = RoadWindow(self.settings.perception)

    def act(self, env: Any) -> np.ndarray:
        """The action for the current state of ``env`` (also sets :attr:`last`)."""
        world = world_of(env)
        s = self.settings
        t0 = time.perf_counter()
        percept = perceive(world.planning_scene(), s.perception, s.targets.horizon_m, self._window)
        obstacles = footprints(percept, s.perception, s.prediction)
        start = start_point(percept.centre, obstacles, percept.region)
        t1 = time.perf_counter()
        choice = choose_path(world, start, percept.region, s.targets, s.planning)
        t2 = time.perf_counter()
        limits = world.control_limits()
        path, command, speed = self._control(world, percept, obstacles, start, choice, limits)
        accel = no_reverse(speed.accel_mps2, float(percept.ego.speed[0]), limits.step_s)
        action = action_of(accel, command.steering_rad, limits)
        t3 = time.perf_counter()
        speed = speed._replace(accel_mps2=accel)
        self.last = _report(choice, start, percept, path, command, speed, (t0, t1, t2, t3))
        return action

    def _control(
        self,
        world: World,
        percept: Percept,
        obstacles: Obstacles,
        start: Start,
        choice: PlanChoice,
        limits: ControlLimits,
    ) -> tuple[FloatArray, SteeringCommand, _Speed]:
        """Tracking and speed on the chosen path; with none, keep the lane and brake. The
        leader is looked for among all ``obstacles``, those dropped at the start too. The
        steering is held to the lateral limit at the fastest speed the step can reach."""
        s = self.settings
        centre, ego = percept.centre, percept.ego
        speed, heading = float(ego.speed[0]), float(ego.heading[0])
        margin = 2.0 * s.perception.safety_margin_m
        if choice.best is not None:
            path = np.asarray(choice.best.path)
            if not np.array_equal(start.point, centre):  # back into the region, out of obstacles
                path = np.vstack([centre, path])
            command = steer(
                centre, heading, speed, path, start.obstacles.planes, percept.region, s.tracking
            )
            desired = desired_speed(world, speed, np.asarray(choice.best.path), s.speed)
        else:
            path = keep_lane_path(world, max(s.targets.horizon_m, 10.0))
            command = pure_pursuit(centre, heading, speed, path, pursuit_params(s.tracking))
            path = np.vstack([centre, path[1:]])
            desired = desired_speed(world, speed, None, s.speed)
        fastest = max(speed, 0.0) + s.speed.max_accel_mps2 * limits.step_s
        command, curve_mps = hold_lateral(
            command, fastest, s.speed.max_lateral_accel_mps2, s.tracking.wheelbase_m
        )
        desired = min(desired, max(curve_mps, s.speed.min_curve_speed_mps))
        extend = s.perception.window_margin_m
        ahead = leader(path, obstacles, percept.nearby, speed, extend)
        span = junction_span(path, percept, s.speed)
        stop = yield_point(world, percept, path, margin, s.speed, s.prediction, span)
        box = box_clear(span, ahead, speed, s.speed)
        blocking = nearer(nearer(ahead, box), stop)
        accel = acceleration(speed, blocking, desired, s.speed, choice.best is not None)
        kind = "" if math.isinf(blocking.gap_m) else ("leader" if blocking is ahead else "yield")
        kind = "junction" if blocking is box and kind else kind
        return path, command, _Speed(kind, blocking.gap_m, desired, accel)


def _report(
    choice: PlanChoice,
    start: Start,
    percept: Percept,
    path: FloatArray,
    command: SteeringCommand,
    speed: _Speed,
    clock: tuple[float, float, float, float],
) -> StepReport:
    t0, t1, t2, t3 = clock
    result = choice.best if choice.best is not None else choice.last
    found = choice.best is not None
    obstacles: Obstacles = start.obstacles
    phases = choice.phases_s * 1e3
    status = "found" if found else "no_free_target"
    if not found and result is not None:
        status = result.status.value
    return StepReport(
        path_found=found,
        path_length_m=result.length if found and result is not None else math.inf,
        obstacles_total=len(obstacles.polygons),
        obstacles_considered=result.considered if result is not None else 0,
        rho_deg=result.rho if result is not None else math.nan,
        widenings=result.widenings if result is not None else 0,
        status=status,
        n_plans=choice.n_plans,
        n_dropped=start.n_dropped,
        cspace_ms=(t1 - t0) * 1e3,
        planner_ms=(t2 - t1) * 1e3,
        control_ms=(t3 - t2) * 1e3,
        prepare_ms=float(phases[0]),
        filter_ms=float(phases[1]),
        graph_ms=float(phases[2]),
        search_ms=float(phases[3]),
        validate_ms=float(phases[4]),
        straight=choice.n_plans > 0 and choice.n_straight == choice.n_plans,
        path=path,
        lookahead_point=command.lookahead_point,
        polygons=tuple(obstacles.polygons),
        considered_indices=result.considered_indices if result is not None else np.zeros(0, int),
        region=percept.region,
        target=choice.target.point if choice.target is not None else None,
        start=start.point,
        **speed._asdict(),
    )
