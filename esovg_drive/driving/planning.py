"""Planning: the exact shortest path to each candidate target; the cheapest one wins.

World frame, m. Every plan first tries the straight segment (free: it is the shortest path,
for every method, the full VG's included), then ESOVG (or the full VG) in the planning
region, first over the corners within an ellipse around start and goal where the region
has many vertices (a roundabout's circles).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from esovg_drive.convex import contains, first_contact
from esovg_drive.driving.perception import Region
from esovg_drive.driving.prediction import Obstacles
from esovg_drive.driving.settings import PlanningSettings, TargetSettings
from esovg_drive.driving.targets import Candidate, candidates, cost, least_charge, pull_back
from esovg_drive.driving.world import Target, World
from esovg_drive.geometry import FloatArray
from esovg_drive.planner import PlanResult, PreparedObstacles, prepare


@dataclass(frozen=True)
class Start:
    """Where the plan starts and among which obstacles."""

    point: FloatArray
    """The ego's centre, or the nearest point just inside the region / outside obstacles."""
    obstacles: Obstacles
    n_dropped: int
    """Obstacles dropped because no free start could be found near the ego."""


@dataclass
class PlanChoice:
    """The outcome of planning to the candidate targets of one step."""

    best: PlanResult | None = None
    target: Target | None = None
    best_cost: float = math.inf
    last: PlanResult | None = None
    """The last plan made (reports a failure's status when no path was found)."""
    n_plans: int = 0
    n_straight: int = 0
    """Plans answered by the free straight segment."""
    phases_s: FloatArray = field(default_factory=lambda: np.zeros(5))
    """Seconds spent: prepare, filter, graph, search, validate."""


def _just_past(point: FloatArray, geometry: object, step_m: float = 0.05) -> FloatArray | None:
    """The point of ``geometry`` nearest to ``point``, moved ``step_m`` further on;
    ``None`` when ``point`` lies on it already."""
    nearest = shapely.get_coordinates(shapely.shortest_line(geometry, shapely.points(point)))[0]
    direction = nearest - point
    norm = float(np.hypot(*direction))
    if norm == 0:
        return None
    return nearest + direction / norm * step_m  # type: ignore[no-any-return]


def start_point(centre: FloatArray, obstacles: Obstacles, region: Region | None) -> Start:
    """Where to plan from. Outside the region (tracking errors on curves, which shortest
    paths hug), from 5 cm inside it; inside obstacles (within the margin of a car), from
    just outside them, or, if that point is not free either, among the others only."""
    start = centre
    if region is not None and not shapely.intersects_xy(region, centre[0], centre[1]):
        moved = _just_past(centre, region)
        if moved is not None and shapely.intersects_xy(region, moved[0], moved[1]):
            start = moved
    if not obstacles.polygons:
        return Start(start, obstacles, 0)
    inside = contains(obstacles.planes, start)[:, 0]
    if not inside.any():
        return Start(start, obstacles, 0)
    array = np.asarray(obstacles.polygons, dtype=object)
    out = _just_past(start, shapely.union_all(array[inside]).boundary)
    if out is not None:
        free = not contains(obstacles.planes, out).any()
        if free and (region is None or shapely.intersects_xy(region, out[0], out[1])):
            return Start(out, obstacles, 0)
    return Start(start, obstacles.without(~inside), int(inside.sum()))


class Planner:
    """Plans of one step: the obstacles and region are prepared once, on the first plan."""

    def __init__(self, start: Start, region: Region | None, settings: PlanningSettings) -> None:
        self.start = start
        self.region = region
        self.settings = settings
        self._scene: PreparedObstacles | None = None

    def plan_to(self, goal: FloatArray, choice: PlanChoice) -> PlanResult:
        """The exact shortest path from the start to ``goal``; timings added to ``choice``.

        In a region of more than ``clip_min_vertices`` vertices the plan is first made over
        the graph's corners within the ellipse of string ``U = clip_detour |goal - start| +
        clip_slack_m`` (the planner's ``length_hint``): a path found there no longer than
        ``U`` is the shortest in the whole region, else the plan is made in full. ``"vg"``
        reports every obstacle as considered, as the full graph does, also for the
        straight segment.
        """
        s = self.settings
        start = self.start.point
        if self._scene is None:
            self._scene = prepare(self.start.obstacles.polygons, self.region, check=False)
        scene = self._scene
        before = scene.prepare_s
        choice.n_plans += 1
        direct = scene.straight(start, goal, s.method, s.rho_deg)
        if direct is not None:
            if s.method == "vg":
                every = np.arange(direct.total, dtype=np.intp)
                every.setflags(write=False)
                direct = dataclasses.replace(
                    direct, rho=90.0, considered=direct.total, considered_indices=every
                )
            choice.n_straight += 1
            self._add(choice, direct, scene.prepare_s - before)
            return direct
        hint = math.inf
        region = self.region
        if region is not None and shapely.get_num_coordinates(region) > s.clip_min_vertices:
            hint = s.clip_detour * float(np.hypot(*(goal - start))) + s.clip_slack_m
        result = scene.plan(
            start, goal, s.method, s.rho_deg, s.rho_step_deg, length_hint=hint  # type: ignore[arg-type]
        )
        self._add(choice, result, scene.prepare_s - before)
        return result

    @staticmethod
    def _add(choice: PlanChoice, result: PlanResult, prepare_s: float) -> None:
        t = result.timings
        choice.phases_s += (prepare_s, t.filter_s, t.graph_s, t.search_s, t.validate_s)


class Crossing:
    """Whether a lane two or more over may be planned to: not across a lane where a moving
    vehicle is within ``clear_m`` ahead of abreast of the ego (the path would cut in front
    of a car beside, which the plan, made in a frame moving with the ego, takes for room).
    Static obstacles in the lanes between do not stop it."""

    def __init__(self, obstacles: Obstacles, clear_m: float) -> None:
        self.moving = obstacles.moving_present()
        self.clear_m = clear_m
        self.lanes: dict[int, FloatArray | None] = {}

    def allows(self, candidate: Candidate) -> bool:
        k = candidate.lane_offset
        self.lanes[k] = candidate.ahead
        if abs(k) < 2 or len(self.moving) == 0:
            return True
        step = 1 if k > 0 else -1
        return not any(self._held(j) for j in range(step, k, step))

    def _held(self, k: int) -> bool:
        line = self.lanes.get(k)
        if line is None or len(line) < 2:
            return False
        return bool((first_contact(self.moving, line) <= self.clear_m).any())


def choose_path(
    world: World,
    start: Start,
    region: Region | None,
    targets: TargetSettings,
    planning: PlanningSettings,
) -> PlanChoice:
    """Plan to the candidate lanes' targets and keep the cheapest path. A lane is skipped
    when a lower bound of its cost (the straight line to where its target can be) cannot
    beat the best path found, so most steps make one plan."""
    choice = PlanChoice()
    planner = Planner(start, region, planning)
    obstacles = start.obstacles
    crossing = Crossing(obstacles, targets.cross_clear_m)
    for candidate in candidates(world, start.point, targets):
        if not crossing.allows(candidate):
            continue
        bound = candidate.reach_bound(start.point) + least_charge(candidate.far, targets)
        if choice.best_cost <= bound:
            continue
        target = pull_back(world, candidate, obstacles, region, targets)
        if target is None:
            continue
        if choice.best_cost <= cost(
            float(np.hypot(*(target.point - start.point))), target, targets
        ):
            continue  # no path to this target can beat the best one found
        result = planner.plan_to(target.point, choice)
        choice.last = result
        if result.found:
            value = cost(result.length, target, targets)
            if value < choice.best_cost:
                choice.best, choice.target, choice.best_cost = result, target, value
    return choice
