"""Agents that drive the ego of an ``esovg_drive`` environment, one action per simulation step.

:class:`PlanningAgent` replans with ``esovg_drive.plan`` every step and tracks the path with
pure pursuit; :class:`IdmAgent` hands the ego to highway-env's IDM/MOBIL driver (a baseline).
Both take the environment itself (wrapped or not) and return the env's action.

The planning agent, each step (world frame, m, s):

1. C-space: every other vehicle within ``horizon_m + 30`` m becomes a polygon, its footprint
   grown by the ego's (Minkowski sum at the ego's heading, or the conservative
   ``footprint="aligned"`` bound) and ``safety_margin_m``, swept along its velocity relative
   to the ego over ``prediction_horizon_s``; traffic across its way (heading more than
   ``UNSWEPT_ANGLE_DEG`` off the ego's) is not swept, the yield of step 4 predicts it
   along its lane instead. A swept polygon that already covers the ego's centre falls
   back to its present position; if polygons cover it even then (the ego is
   within the margin of a car), the plan starts just outside them, at the nearest point, and
   the path begins by leaving them; if that point is not free either, they are dropped
   (and counted).
2. Region: the drivable area shrunk by half the ego's width, cropped to a window around it.
3. Target Tp: the centre of the ego's lane, and of the lanes to either side, ``horizon_m``
   ahead along the route, each pulled back to just short of the first C-space polygon in
   that lane (another lane with less than ``min_horizon_m`` free is no candidate, the
   ego's own lane with less than ``MIN_FREE_M``: it follows what is ahead). The cheapest
   path wins; its cost is its length, plus ``lane_change_cost_m`` per lane changed, plus
   twice the distance its target falls short of ``horizon_m``. The
   ego's lane is planned first, and another lane only when the straight line to its target
   (a lower bound of its cost) could still beat the best path found.
4. Control: rear-axle pure pursuit on the path (look-ahead ``k v + L0``; where the chord to
   the look-ahead point would cut a polygon's corner, the next path vertex is aimed at
   instead), and IDM on the first polygon that the path, extended along its last segment,
   runs into (closing at the ego's speed less the other's along the path there), or on the
   first point of the path where the ego would meet crossing traffic or a vehicle beside it
   in another lane (both predicted along their lanes), whichever is nearer.
5. No path: keep the lane (pure pursuit on the lane's centre line) and brake: as IDM would
   (never speeding up) for the leader and the crossing traffic of step 4 on that line, so
   no harder than they need, or at the comfortable deceleration when there is neither.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from esovg_drive.control import (
    PurePursuitParams,
    SpeedParams,
    curve_speed_limit,
    idm_acceleration,
    no_reverse,
    pure_pursuit,
)
from esovg_drive.convex import (
    HalfPlanes,
    contains,
    crosses_interior,
    first_contact,
    point_along,
    polyline_length,
)
from esovg_drive.cspace import Boxes, boxes_overlap, cspace_obstacles, polygons_from_vertices
from esovg_drive.planner import PlanResult, PlanTimings, PreparedObstacles, prepare
from esovg_drive.presets import AgentPreset, ControllerSettings, PlannerSettings
from esovg_drive.sim.road import Target

#: Distance beyond the planning horizon within which other vehicles are kept, m.
WINDOW_MARGIN_M = 30.0
#: Grid step of the planning region's window (see ``PlanningAgent._planning_region``), m.
REGION_CELL_M = 25.0
#: With no path the ego brakes at least this much (m/s^2), harder where IDM needs it.
NO_PATH_DECEL_MPS2 = 1.0
#: Shortest pure-pursuit look-ahead distance used to keep the chord on the road, m.
MIN_LOOKAHEAD_M = 4.0
#: Crossing traffic (see ``PlanningAgent._crossing``): heading difference, deg; prediction
#: horizon, s, and its number of steps; the ego's least speed in the prediction, m/s.
CROSSING_ANGLE_DEG = 20.0
CROSSING_HORIZON_S = 3.0
CROSSING_STEPS = 12
CROSSING_MIN_SPEED_MPS = 5.0
#: Vehicles whose heading differs from the ego's by more than this (deg) cross its way and
#: are not swept (see ``PlanningAgent._cspace``).
UNSWEPT_ANGLE_DEG = 45.0
#: Vehicles beside the ego (see ``PlanningAgent._crossing``): heading within
#: ``CROSSING_ANGLE_DEG`` of the ego's, centre at least ``BESIDE_MIN_OFFSET_M`` to its side
#: (another lane) and from ``BESIDE_BEHIND_M`` behind to ``BESIDE_AHEAD_M`` ahead of it.
BESIDE_MIN_OFFSET_M = 2.0
BESIDE_BEHIND_M = 15.0
BESIDE_AHEAD_M = 5.0
#: Regions with more vertices than this are first clipped to an ellipse around each plan's
#: start and goal (see ``PlanningAgent._plan_to``): its string is ``CLIP_DETOUR`` times
#: their distance plus ``CLIP_SLACK_M``; the ellipse has ``ELLIPSE_SIDES`` sides.
CLIP_MIN_VERTICES = 60
CLIP_DETOUR = 1.25
CLIP_SLACK_M = 10.0
ELLIPSE_SIDES = 24
#: Shortest free stretch of the ego's own lane that still makes a target, m (another lane
#: needs ``min_horizon_m``).
MIN_FREE_M = 2.0
#: Candidate lanes for the target: the ego's, the one to its left and the one to its right.
LANE_OFFSETS = (0, -1, 1)


@dataclass(frozen=True)
class StepReport:
    """What an agent did in one step, for the step log."""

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
    planner_ms: float = 0.0
    control_ms: float = 0.0
    prepare_ms: float = 0.0
    """Planner phases: the shared preparation, then the others summed over the step's
    ``plan`` calls (``planner_ms`` holds them all, plus target selection)."""
    filter_ms: float = 0.0
    graph_ms: float = 0.0
    search_ms: float = 0.0
    validate_ms: float = 0.0
    straight: bool = False
    """Whether the step was decided by the free straight segment: it made at least one
    plan, and every plan was answered by the straight segment to its target, with no
    graph (the same shortcut for every method, the full VG's included)."""
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    lookahead_point: np.ndarray | None = field(default=None, repr=False)
    polygons: tuple[Polygon, ...] = field(default=(), repr=False)
    considered_indices: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False)
    region: Polygon | MultiPolygon | None = field(default=None, repr=False)
    target: np.ndarray | None = field(default=None, repr=False)
    start: np.ndarray | None = field(default=None, repr=False)
    """Where the plan started (the ego's centre, or just outside a polygon covering it)."""


def _just_past(point: np.ndarray, geometry: Any, step_m: float = 0.05) -> np.ndarray | None:
    """The point of ``geometry`` nearest to ``point``, moved ``step_m`` further in the same
    direction (world frame, m); ``None`` when ``point`` lies on ``geometry`` already."""
    nearest = shapely.get_coordinates(shapely.shortest_line(geometry, shapely.points(point)))[0]
    direction = nearest - point
    norm = float(np.hypot(*direction))
    if norm == 0:
        return None
    return nearest + direction / norm * step_m


def _ellipse_polygon(focus_a: np.ndarray, focus_b: np.ndarray, string_m: float) -> Polygon:
    """A polygon that contains the ellipse ``{p : |p - a| + |p - b| <= string_m}``.

    ``ELLIPSE_SIDES`` sides, circumscribed: the affine image of a regular polygon
    circumscribed about the unit circle.
    """
    centre = 0.5 * (focus_a + focus_b)
    half_focal = 0.5 * float(np.hypot(*(focus_b - focus_a)))
    major = 0.5 * string_m
    minor = math.sqrt(max(major * major - half_focal * half_focal, 0.0))
    axis = focus_b - focus_a
    angle = math.atan2(axis[1], axis[0]) if half_focal > 0 else 0.0
    theta = np.arange(ELLIPSE_SIDES) * (2 * np.pi / ELLIPSE_SIDES)
    scale = 1.0 / math.cos(math.pi / ELLIPSE_SIDES)
    x, y = major * scale * np.cos(theta), minor * scale * np.sin(theta)
    c, s = math.cos(angle), math.sin(angle)
    return Polygon(np.column_stack([centre[0] + c * x - s * y, centre[1] + s * x + c * y]))


def _action_scale(env: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    """(acceleration range m/s², steering range rad) of the env's continuous action."""
    action_type = env.unwrapped.action_type
    acc = tuple(getattr(action_type, "acceleration_range", (-5.0, 5.0)))
    steer = tuple(getattr(action_type, "steering_range", (-math.pi / 4, math.pi / 4)))
    return (float(acc[0]), float(acc[1])), (float(steer[0]), float(steer[1]))


def _normalise(value: float, lo: float, hi: float) -> float:
    return float(np.clip(2.0 * (value - lo) / (hi - lo) - 1.0, -1.0, 1.0))


_CROSSING_TIMES = np.arange(1, CROSSING_STEPS + 1) * (CROSSING_HORIZON_S / CROSSING_STEPS)
_CROSSING_TIMES.flags.writeable = False


def _proper_segments(path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``path`` (``(K, 2)``, m) without its zero-length segments: its vertices, its
    segment vectors and their lengths."""
    segment = path[1:] - path[:-1]
    length = np.hypot(segment[:, 0], segment[:, 1])
    keep = length > 0
    if keep.all():
        return path, segment, length
    return np.concatenate([path[:1], path[1:][keep]]), segment[keep], length[keep]


def _turn(headings: np.ndarray, heading: float) -> np.ndarray:
    """``|headings - heading|`` wrapped into ``[0, pi]``, rad."""
    return np.abs((headings - heading + np.pi) % (2 * np.pi) - np.pi)


class PlanningAgent:
    """Replans with ESOVG (or the full VG) every step and follows the path with pure pursuit."""

    def __init__(
        self,
        planner: PlannerSettings | None = None,
        controller: ControllerSettings | None = None,
        name: str = "planning",
    ) -> None:
        self.planner = planner or PlannerSettings()
        self.controller = controller or ControllerSettings()
        self.name = name
        self.pursuit = PurePursuitParams(
            lookahead_gain_s=self.controller.lookahead_gain_s,
            lookahead_min_m=self.controller.lookahead_min_m,
        )
        self.speed = SpeedParams(
            target_speed_mps=self.controller.target_speed_mps,
            max_accel_mps2=self.controller.max_accel_mps2,
            comfortable_decel_mps2=self.controller.comfortable_decel_mps2,
            time_headway_s=self.controller.time_headway_s,
            min_gap_m=self.controller.min_gap_m,
        )
        self.last: StepReport | None = None
        self._region_key: int | None = None
        self._region: Polygon | MultiPolygon | None = None
        self._windows: dict[tuple[int, int], Polygon | MultiPolygon | None] = {}
        self._straight_plans = 0
        """Plans of the current step answered by the free straight segment (``_plan_to``)."""

    @classmethod
    def from_preset(cls, preset: AgentPreset) -> PlanningAgent:
        """The agent an agent preset describes (its planner and controller settings)."""
        return cls(preset.planner, preset.controller, name=preset.name)

    def reset(self, env: Any) -> None:
        """Forget the previous episode."""
        self.last = None
        self._region_key = None

    # -- geometry of one step -----------------------------------------------------------------
    def _shrunk_region(self, drivable: Polygon | MultiPolygon, half_width: float) -> Any:
        if self._region_key != id(drivable):
            self._region = drivable.buffer(-half_width, join_style="mitre")
            self._region_key = id(drivable)
            self._windows = {}
        return self._region

    def _planning_region(
        self, drivable: Polygon | MultiPolygon, half_width: float, centre: np.ndarray
    ) -> Polygon | MultiPolygon | None:
        """The shrunk drivable area within a square window around the ego.

        The window reaches at least ``horizon_m + WINDOW_MARGIN_M`` from the ego in every
        direction; its sides snap to a grid of ``REGION_CELL_M`` so that the clipped region
        (cached, and prepared) is reused while the ego stays in one cell.
        """
        shrunk = self._shrunk_region(drivable, half_width)
        reach = self.planner.horizon_m + WINDOW_MARGIN_M
        cell = (int(centre[0] // REGION_CELL_M), int(centre[1] // REGION_CELL_M))
        if cell not in self._windows:
            lo = np.array(cell, dtype=float) * REGION_CELL_M - reach
            hi = lo + REGION_CELL_M + 2 * reach
            region = shrunk.intersection(box(lo[0], lo[1], hi[0], hi[1]))
            if region.is_empty or region.geom_type not in ("Polygon", "MultiPolygon"):
                region = None
            else:
                shapely.prepare(region)
            if len(self._windows) > 64:
                self._windows.clear()
            self._windows[cell] = region
        return self._windows[cell]

    def _cspace(
        self, scene: Any
    ) -> tuple[list[Polygon], HalfPlanes, HalfPlanes, Boxes, np.ndarray, np.ndarray]:
        """C-space obstacles of the vehicles near the ego: the swept ones for planning (the
        present one where the swept one covers the ego's centre, and for traffic across
        its way, heading more than ``UNSWEPT_ANGLE_DEG`` off the ego's) as polygons and as
        half-planes, the present ones as half-planes (for the leader), the boxes they come
        from, their indices in ``scene.others`` and their heading differences from the
        ego's (rad, in [0, pi])."""
        ego = scene.ego
        others = scene.others
        centre = ego.center[0]
        reach = self.planner.horizon_m + WINDOW_MARGIN_M
        index = np.flatnonzero(np.hypot(*(others.center - centre).T) <= reach)
        nearby = others.subset(index)
        footprint = self.planner.footprint
        horizon = self.planner.prediction_horizon_s
        obstacles = cspace_obstacles(nearby, ego, self.planner.safety_margin_m, horizon, footprint)
        turn = _turn(nearby.heading, float(ego.heading[0]))
        now = obstacles.present
        # Closed-form rings of the aligned footprint are simple by construction.
        check = footprint != "aligned"
        if len(nearby) == 0 or horizon <= 0:
            polygons = polygons_from_vertices(obstacles.present_rings, check)
            return polygons, now, now, nearby, index, turn
        planes = obstacles.swept
        # Traffic across the ego's way (or oncoming) is not swept: a straight sweep across
        # it (off a roundabout's curve, too) would wall off the road; ``_crossing``
        # predicts it along its lane instead when it moves, and a standing car's present
        # polygon is a leader like any other. A car cutting in at a smaller angle is swept.
        crossing = turn > math.radians(UNSWEPT_ANGLE_DEG)
        covers = np.flatnonzero(contains(planes, centre)[:, 0] | crossing)
        polygons = polygons_from_vertices(obstacles.swept_rings, check)
        if len(covers):
            back = polygons_from_vertices(obstacles.present_rings[covers], check)
            for k, polygon in zip(covers.tolist(), back, strict=True):
                polygons[k] = polygon
            # The present half-planes, padded with constraints every point meets.
            extra = planes.offset.shape[1] - now.offset.shape[1]
            normal, offset = planes.normal.copy(), planes.offset.copy()
            normal[covers] = np.pad(now.normal[covers], ((0, 0), (0, extra), (0, 0)))
            offset[covers] = np.pad(now.offset[covers], ((0, 0), (0, extra)), constant_values=1)
            planes = HalfPlanes(normal, offset)
        return polygons, planes, now, nearby, index, turn

    def _crossing(
        self,
        u: Any,
        path: np.ndarray,
        ego: Boxes,
        nearby: Boxes,
        near_index: np.ndarray,
        speed: float,
        turn: np.ndarray | None = None,
    ) -> tuple[float, float]:
        """Yield to traffic whose way the path takes: the distance along ``path`` (m) to
        where the ego would first overlap such a vehicle, and the closing speed (m/s) of
        that point, treated as a standing leader; ``inf`` when there is none.

        Two kinds of vehicle are predicted along their lanes (:meth:`forecast`) for
        ``CROSSING_HORIZON_S``: those whose heading differs from the ego's by more than
        ``CROSSING_ANGLE_DEG`` (entering or circulating in a roundabout, merging), and
        those beside the ego in another lane (``BESIDE_*``), whose lane the path may cut
        into (leaving a roundabout's inner lane, changing lanes). The ego moves along
        ``path`` at its speed, but at least ``CROSSING_MIN_SPEED_MPS`` (so a waiting ego
        asks "may I go now?"). Both boxes grow by the safety margin; ``turn`` is each
        vehicle's heading difference from the ego's (rad, in [0, pi]) when known. A
        crossing conflict the ego can no longer stop before (at its maximum braking) is
        not yielded to (it is better passed); a vehicle beside is always yielded to, since
        braking lets it by. Both are standing points to IDM: a car beside is no leader
        (one coming from behind, faster, must be let by; closing at the ego's speed less
        its own along the path, the ego cut in front of such cars in 2 of 50 highway-dense
        episodes and was hit).
        """
        if len(nearby) == 0 or len(path) < 2 or not hasattr(u, "forecast"):
            return math.inf, 0.0
        heading = float(ego.heading[0])
        if turn is None:
            turn = _turn(nearby.heading, heading)
        moving = nearby.speed > 0.5
        crosses = (turn > math.radians(CROSSING_ANGLE_DEG)) & moving
        offset = nearby.center - ego.center[0]
        c, s = math.cos(heading), math.sin(heading)
        ahead = offset[:, 0] * c + offset[:, 1] * s
        side = np.abs(offset[:, 1] * c - offset[:, 0] * s)
        beside = (
            ~crosses
            & moving
            & (side >= BESIDE_MIN_OFFSET_M)
            & (ahead >= -BESIDE_BEHIND_M)
            & (ahead <= BESIDE_AHEAD_M)
        )
        chosen = np.flatnonzero(crosses | beside)
        if len(chosen) == 0:
            return math.inf, 0.0
        points, segment, length = _proper_segments(path)
        if len(length) == 0:
            return math.inf, 0.0
        times = _CROSSING_TIMES
        poses = u.forecast(near_index[chosen], times)  # (M, T, 3)
        v_plan = max(speed, CROSSING_MIN_SPEED_MPS)
        arc = v_plan * times
        cumulative = np.concatenate([[0.0], np.cumsum(length)])
        k = np.clip(np.searchsorted(cumulative, arc, side="right") - 1, 0, len(length) - 1)
        along = (arc - cumulative[k]) / length[k]  # > 1 past the end: straight on
        ego_xy = points[k] + along[:, None] * segment[k]
        ego_heading = np.arctan2(segment[k, 1], segment[k, 0])
        margin = 2.0 * self.planner.safety_margin_m
        ego_size = np.array([float(ego.length[0]) + margin, float(ego.width[0]) + margin])
        other_size = np.empty((len(chosen), 1, 2))
        other_size[:, 0, 0] = nearby.length[chosen] + margin
        other_size[:, 0, 1] = nearby.width[chosen] + margin
        overlap = boxes_overlap(
            ego_xy[None], ego_heading[None], ego_size,
            poses[..., :2], poses[..., 2], other_size,
        )  # fmt: skip
        if not overlap.any():
            return math.inf, 0.0
        # How far the ego's centre may travel along the path before the boxes overlap (the
        # last sampled position that is still clear), like the leader's gap.
        stopping = max(speed, 0.0) ** 2 / (2.0 * self.speed.max_decel_mps2)
        gap = math.inf
        for is_beside in (False, True):
            rows = overlap[beside[chosen] == is_beside]
            hit = np.flatnonzero(rows.any(axis=0)) if len(rows) else rows
            if len(hit) == 0:
                continue
            first = int(hit[0])
            here = float(arc[first - 1]) if first > 0 else 0.0
            if not is_beside and speed > 0.5 and here < stopping:
                continue  # too late to stop before it: go on
            gap = min(gap, here)
        if math.isinf(gap):
            return math.inf, 0.0
        return gap, max(speed, 0.0)

    @staticmethod
    def _into_region(centre: np.ndarray, region: Any) -> np.ndarray:
        """Where to plan from when the ego's centre lies outside the planning region.

        The region is the road shrunk by half the ego's width and ``road_margin_m``, and
        shortest paths hug its inner edge on curves, so tracking errors leave it at times:
        plan from the nearest point 5 cm inside it (the path then begins by going back).
        Returns ``centre`` itself when it is inside (or there is no region).
        """
        if region is None or shapely.intersects_xy(region, centre[0], centre[1]):
            return centre
        moved = _just_past(centre, region)
        if moved is not None and shapely.intersects_xy(region, moved[0], moved[1]):
            return moved
        return centre

    @staticmethod
    def _escape(
        centre: np.ndarray, polygons: list[Polygon], planes: HalfPlanes, region: Any
    ) -> tuple[np.ndarray, list[Polygon], NDArray[np.bool_], int]:
        """Where to plan from when C-space polygons cover the ego's centre already.

        The start moves to the nearest point just outside the covering polygons (the
        path then begins by leaving them); if that point is not free either, the covering
        polygons are dropped. Returns the start, the polygons to plan among, which of the
        given ones they are (a mask), and how many were dropped.
        """
        every = np.ones(len(polygons), dtype=bool)
        if not polygons:
            return centre, polygons, every, 0
        inside = contains(planes, centre)[:, 0]
        if not inside.any():
            return centre, polygons, every, 0
        array = np.asarray(polygons, dtype=object)
        start = _just_past(centre, shapely.union_all(array[inside]).boundary)
        if start is not None:
            free = not contains(planes, start).any()
            if free and (region is None or shapely.intersects_xy(region, start[0], start[1])):
                return start, polygons, every, 0
        kept = [p for p, k in zip(polygons, inside.tolist(), strict=True) if not k]
        return centre, kept, ~inside, int(inside.sum())

    def _lane_target(
        self,
        u: Any,
        far: Any,
        ahead: np.ndarray | None,
        planes: HalfPlanes,
        region: Any,
        present: HalfPlanes | None = None,
    ) -> Any | None:
        """The target in one lane, or ``None`` when the lane is no candidate.

        It is the lane's centre ``horizon_m`` ahead (``far``), pulled back to 1 m short of
        the first C-space polygon on the lane's centre line ``ahead`` (from abreast of the
        ego to it), so that a target never lies beyond a vehicle in its lane. A lane whose
        free stretch is shorter than ``min_horizon_m`` is no candidate, nor is a target off
        the region or inside a polygon. In the ego's own lane a vehicle that is on the
        lane now (its ``present`` polygon meets it too) is a leader to follow however
        close (``MIN_FREE_M``); one that only comes into the lane (entering a roundabout,
        merging) still needs ``min_horizon_m``, so that the ego brakes for it in time.
        """
        target = far
        if ahead is not None and len(planes):
            contact = first_contact(planes, ahead)
            j = int(np.argmin(contact))
            first = float(contact[j])
            if first < math.inf:
                free = first - 1.0
                least = self.planner.min_horizon_m
                if far.lane_offset == 0 and present is not None:
                    on_lane = first_contact(present.subset(np.array([j])), ahead)[0]
                    if on_lane < math.inf:
                        least = MIN_FREE_M  # a leader: IDM keeps the gap
                if free < least:
                    return None
                if free < polyline_length(ahead):
                    # The point of the centre line itself (distances along the route and
                    # along the sampled line differ on curves and across lane joins).
                    pulled = u.targets(free, (far.lane_offset,))
                    if not pulled:
                        return None
                    point = point_along(ahead, free)
                    target = Target(point, pulled[0].lane_index, far.lane_offset, free)
        x, y = float(target.point[0]), float(target.point[1])
        if region is not None and not shapely.intersects_xy(region, x, y):
            return None
        if len(planes) and contains(planes, target.point).any():
            return None
        return target

    # -- the step --------------------------------------------------------------------------------
    def act(self, env: Any) -> np.ndarray:
        """The action for the current state of ``env`` (also sets :attr:`last`)."""
        u = env.unwrapped
        t0 = time.perf_counter()
        scene = u.planning_scene()
        ego = scene.ego
        centre = ego.center[0]
        polygons, planes, present, nearby, near_index, turn = self._cspace(scene)
        region = self._planning_region(
            scene.drivable, 0.5 * float(ego.width[0]) + self.planner.road_margin_m, centre
        )
        inside = self._into_region(centre, region)
        start, polygons, kept, dropped = self._escape(inside, polygons, planes, region)
        if dropped:
            planes = planes.subset(kept)
        t1 = time.perf_counter()

        best: tuple[float, PlanResult, Any] | None = None
        last_result: PlanResult | None = None
        n_plans = 0
        self._straight_plans = 0
        phases = np.zeros(5)  # prepare, filter, graph, search, validate (s)
        present_kept = present.subset(kept) if dropped else present
        # Candidate lanes: the ego's, then left, then right. A lane is skipped, before its
        # target is pulled back, when a lower bound of its cost cannot beat the best path:
        # the pulled target p lies on ``ahead`` (no longer than horizon_m) at the free
        # distance f, so |p - start| >= |far - start| - |far - ahead[-1]| - (h - f), and
        # the shortfall charge 2 (h - f) more than makes up for the last term.
        h = self.planner.horizon_m
        far = {t.lane_offset: t for t in u.targets(h, LANE_OFFSETS)}
        near: dict[int, Any] | None = None  # the lanes' points abreast of the ego
        full: list[PreparedObstacles] = []
        for k in sorted(far, key=lambda k: (abs(k), k)):
            ahead = None
            if k == 0:
                ahead = u.lane_path(h)
                ahead = np.vstack([start, ahead[1:]])  # the ego's lane starts at the ego
            else:
                if near is None:
                    near = {t.lane_offset: t for t in u.targets(0.0, LANE_OFFSETS)}
                if k in near:
                    ahead = u.lane_path(h, near[k].lane_index, near[k].point)
            if best is not None:
                reach = float(np.hypot(*(far[k].point - start)))
                if ahead is not None:
                    reach -= float(np.hypot(*(far[k].point - ahead[-1])))
                if best[0] <= reach + self.planner.lane_change_cost_m * abs(k):
                    continue
            target = self._lane_target(u, far[k], ahead, planes, region, present_kept)
            if target is None:
                continue
            bound = self._cost(float(np.hypot(*(target.point - start))), target)
            if best is not None and best[0] <= bound:
                continue  # no path to this target can beat the best one found
            result, prepare_s, tried = self._plan_to(start, target.point, polygons, region, full)
            phases[0] += prepare_s
            n_plans += 1
            last_result = result
            for tm in tried:
                phases[1:] += (tm.filter_s, tm.graph_s, tm.search_s, tm.validate_s)
            if result.found:
                cost = self._cost(result.length, target)
                if best is None or cost < best[0]:
                    best = (cost, result, target)
        t2 = time.perf_counter()

        speed = float(ego.speed[0])
        heading = float(ego.heading[0])
        if best is not None:
            _, result, target = best
            path = np.asarray(result.path)
            if start is not centre:
                # First back into the region, or out of the polygons that cover the ego.
                path = np.vstack([centre, path])
            command = self._steer(centre, heading, speed, path, planes, region)
            gap, closing = self._blocking(u, path, present, ego, nearby, near_index, speed, turn)
            params = self._speed_params(u, speed, np.asarray(result.path))
            accel = idm_acceleration(speed, gap, closing, params)
            status = "found"
        else:
            result = last_result
            path = u.lane_path(max(self.planner.horizon_m, 10.0))
            command = pure_pursuit(centre, heading, speed, path, self.pursuit)
            lane = np.vstack([centre, path[1:]])
            gap, closing = self._blocking(u, lane, present, ego, nearby, near_index, speed, turn)
            # Slow down, at least gently, and as hard as what blocks the lane needs.
            accel = min(
                idm_acceleration(speed, gap, closing, self._speed_params(u, speed)),
                -NO_PATH_DECEL_MPS2,
            )
            status = result.status.value if result is not None else "no_free_target"
        accel = no_reverse(accel, speed, 1.0 / float(u.config["simulation_frequency"]))
        (a_lo, a_hi), (s_lo, s_hi) = _action_scale(env)
        action = np.array(
            [_normalise(accel, a_lo, a_hi), _normalise(command.steering_rad, s_lo, s_hi)],
            dtype=np.float32,
        )
        t3 = time.perf_counter()
        self.last = StepReport(
            path_found=best is not None,
            path_length_m=result.length if best is not None and result is not None else math.inf,
            obstacles_total=len(polygons),
            obstacles_considered=result.considered if result is not None else 0,
            rho_deg=result.rho if result is not None else math.nan,
            widenings=result.widenings if result is not None else 0,
            status=status,
            n_plans=n_plans,
            n_dropped=dropped,
            cspace_ms=(t1 - t0) * 1e3,
            planner_ms=(t2 - t1) * 1e3,
            control_ms=(t3 - t2) * 1e3,
            prepare_ms=float(phases[0]) * 1e3,
            filter_ms=float(phases[1]) * 1e3,
            graph_ms=float(phases[2]) * 1e3,
            search_ms=float(phases[3]) * 1e3,
            validate_ms=float(phases[4]) * 1e3,
            straight=n_plans > 0 and self._straight_plans == n_plans,
            path=path,
            lookahead_point=command.lookahead_point,
            polygons=tuple(polygons),
            considered_indices=(
                result.considered_indices if result is not None else np.zeros(0, int)
            ),
            region=region,
            target=best[2].point if best is not None else None,
            start=start,
        )
        return action

    def _steer(
        self,
        centre: np.ndarray,
        heading: float,
        speed: float,
        path: np.ndarray,
        planes: HalfPlanes,
        region: Any = None,
    ) -> Any:
        """Pure pursuit on ``path``, never cutting corners.

        Where the chord to the look-ahead point would leave the planning region (on the
        inside of a curve, which shortest paths hug), the look-ahead distance shrinks by
        steps of 30 % down to ``MIN_LOOKAHEAD_M`` until the chord stays inside. Where it
        would cut through a C-space polygon (around a corner of the path), the target is
        the next path vertex instead, whose chord is a path segment and so free.
        """
        command = pure_pursuit(centre, heading, speed, path, self.pursuit)
        if len(path) < 2:
            return command
        if region is not None:
            # From the ego, or where the path re-enters the region when the ego is outside.
            inside = shapely.intersects_xy(region, centre[0], centre[1])
            anchor = centre if inside else path[1]
            reach = command.lookahead_m
            while reach > MIN_LOOKAHEAD_M and not region.covers(
                LineString([anchor, command.lookahead_point])
            ):
                reach = max(0.7 * reach, MIN_LOOKAHEAD_M)
                params = dataclasses.replace(
                    self.pursuit, lookahead_gain_s=0.0, lookahead_min_m=reach
                )
                command = pure_pursuit(centre, heading, speed, path, params)
        if len(path) < 3 or len(planes) == 0:
            return command
        if not crosses_interior(planes, centre, command.lookahead_point).any():
            return command
        gaps = np.hypot(*(path[1:] - centre).T)
        k = 1 + int(np.argmax(gaps >= 1.0)) if (gaps >= 1.0).any() else len(path) - 1
        rear = centre - 0.5 * self.pursuit.wheelbase_m * np.array(
            [np.cos(heading), np.sin(heading)]
        )
        reach = max(float(np.hypot(*(path[k] - rear))), 1.0)
        params = dataclasses.replace(self.pursuit, lookahead_gain_s=0.0, lookahead_min_m=reach)
        return pure_pursuit(centre, heading, speed, path[k - 1 :], params)

    def _plan_to(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        polygons: list[Polygon],
        region: Any,
        full: list[PreparedObstacles],
    ) -> tuple[PlanResult, float, list[PlanTimings]]:
        """The exact shortest path from ``start`` to ``goal``, the seconds spent preparing
        obstacles for it, and the timings of every plan made for it.

        A region with many vertices (a roundabout's circles) makes every plan slow, since
        its vertices are graph nodes whatever the equilateral space. It is first clipped to
        an ellipse with foci ``start`` and ``goal`` and string length
        ``U = CLIP_DETOUR * |goal - start| + CLIP_SLACK_M``, every point of which is on some
        path of length at most ``U``. A path found in the clipped region no longer than
        ``U`` is the shortest in the whole region too: the shortest path there is no longer,
        so it lies within the ellipse, so in the clipped region. Otherwise (or for a simple
        region) the plan is made in the whole region, prepared once per step (``full``).

        First of all, for every method: a free straight segment from ``start`` to ``goal``
        is the shortest path (the full visibility graph would find that very segment), so
        it is returned at once, with no graph, and counted in ``_straight_plans``. For
        ``"vg"`` the result reports every obstacle as considered, as the full graph does.
        """
        kwargs = {
            "method": self.planner.method,
            "rho": self.planner.rho_deg,
            "rho_step": self.planner.rho_step_deg,
        }
        if not full:
            full.append(prepare(polygons, region, check=False))  # valid by construction
        scene = full[0]
        before = scene.prepare_s
        # A free straight segment needs no graph (nor clipping), whatever the method.
        direct = scene.straight(start, goal, self.planner.method, self.planner.rho_deg)
        if direct is not None:
            if self.planner.method == "vg":
                every = np.arange(direct.total, dtype=np.intp)
                every.setflags(write=False)
                direct = dataclasses.replace(
                    direct, rho=90.0, considered=direct.total, considered_indices=every
                )
            self._straight_plans += 1
            return direct, scene.prepare_s - before, [direct.timings]
        spent = 0.0
        tried: list[PlanTimings] = []
        if region is not None and shapely.get_num_coordinates(region) > CLIP_MIN_VERTICES:
            bound = CLIP_DETOUR * float(np.hypot(*(goal - start))) + CLIP_SLACK_M
            clipped = region.intersection(_ellipse_polygon(start, goal, bound))
            if clipped.geom_type in ("Polygon", "MultiPolygon") and not clipped.is_empty:
                small = prepare(polygons, clipped, check=False)
                result = small.plan(start, goal, **kwargs)
                spent += small.prepare_s
                tried.append(result.timings)
                if result.found and result.length <= bound:
                    return result, spent + scene.prepare_s - before, tried
        result = scene.plan(start, goal, **kwargs)
        tried.append(result.timings)
        return result, spent + scene.prepare_s - before, tried

    def _speed_params(self, u: Any, speed: float, path: np.ndarray | None = None) -> SpeedParams:
        """IDM settings with the desired speed held to what the curves ahead allow: the
        lane's (within braking distance at the comfortable deceleration, plus 20 m) and the
        planned ``path``'s, whose corners (taken as the circle through each vertex and its
        neighbours) are where it bends more than the lane, as leaving a roundabout."""
        decel = self.controller.comfortable_decel_mps2
        a_lat = self.controller.max_lateral_accel_mps2
        reach = max(speed, 0.0) ** 2 / (2.0 * decel) + 20.0
        limit = curve_speed_limit(u.lane_path(reach), a_lat, decel)
        if path is not None and len(path) >= 3:
            points, _, _ = _proper_segments(path)
            limit = min(limit, curve_speed_limit(points, a_lat, decel))
        if limit >= self.speed.target_speed_mps:
            return self.speed
        return dataclasses.replace(self.speed, target_speed_mps=max(limit, 1.0))

    def _cost(self, length_m: float, target: Any) -> float:
        """Path cost of the target rule: length, plus ``lane_change_cost_m`` per lane
        changed, plus twice the distance the target falls short of ``horizon_m`` (the way
        still to go, and back)."""
        shortfall = max(0.0, self.planner.horizon_m - float(target.distance_m))
        return length_m + self.planner.lane_change_cost_m * abs(target.lane_offset) + 2 * shortfall

    def _blocking(
        self,
        u: Any,
        path: np.ndarray,
        present: HalfPlanes,
        ego: Boxes,
        nearby: Boxes,
        near_index: np.ndarray,
        speed: float,
        turn: np.ndarray,
    ) -> tuple[float, float]:
        """Gap (m) and closing speed (m/s) of what the ego must slow for along ``path``:
        the nearer of the leader (:meth:`_leader`) and the traffic to yield to
        (:meth:`_crossing`)."""
        gap, closing = self._leader(path, present, nearby, speed)
        gap_x, closing_x = self._crossing(u, path, ego, nearby, near_index, speed, turn)
        return (gap_x, closing_x) if gap_x < gap else (gap, closing)

    def _leader(
        self,
        path: np.ndarray,
        present: HalfPlanes,
        nearby: Boxes,
        speed: float,
    ) -> tuple[float, float]:
        """Gap (m) along the path, extended along its last segment, to the first present
        C-space polygon it meets, and the closing speed (m/s): the ego's speed less the
        other vehicle's along the path where it is met; ``inf`` when clear.

        A C-space polygon's edge is where the ego's centre would touch the other vehicle,
        so the distance along the path to it is the bumper-to-bumper gap.
        """
        if len(path) < 2 or len(present) == 0:
            return math.inf, 0.0
        direction = path[-1] - path[-2]
        norm = float(np.hypot(*direction))
        if norm > 0:
            path = np.concatenate([path, path[-1:] + direction / norm * WINDOW_MARGIN_M])
        along = first_contact(present, path)
        # A vehicle whose C-space covers the ego is alongside, not ahead on the path.
        along[contains(present, path[0])[:, 0]] = math.inf
        k = int(np.argmin(along))  # the first met (the first polygon on ties)
        gap = float(along[k])
        if not math.isfinite(gap):
            return math.inf, 0.0
        # The leader's speed along the path where it is met (on a curve, a car ahead in
        # the lane heads along the path there, not along the ego).
        _, segment, length = _proper_segments(path)
        if len(length) == 0:
            return gap, speed  # a path of one point: no direction to project on
        j = min(int(np.searchsorted(np.cumsum(length), gap)), len(segment) - 1)
        tangent = math.atan2(float(segment[j, 1]), float(segment[j, 0]))
        closing = speed - float(nearby.speed[k]) * math.cos(float(nearby.heading[k]) - tangent)
        return gap, closing


class IdmAgent:
    """Baseline: highway-env's IDM (longitudinal) and MOBIL (lane changes) drive the ego.

    At reset the ego is replaced by an ``IDMVehicle`` with the same state; the env then
    ignores the actions, which are zeros.
    """

    def __init__(self, controller: ControllerSettings | None = None, name: str = "idm") -> None:
        self.controller = controller or ControllerSettings()
        self.name = name
        self.last: StepReport | None = None

    @classmethod
    def from_preset(cls, preset: AgentPreset) -> IdmAgent:
        """The baseline with an agent preset's controller settings."""
        return cls(preset.controller, name=preset.name)

    def reset(self, env: Any) -> None:
        from highway_env.vehicle.behavior import IDMVehicle

        u = env.unwrapped
        old = u.vehicle
        ego = IDMVehicle(
            u.road,
            np.array(old.position, dtype=float),
            heading=float(old.heading),
            speed=float(old.speed),
            target_speed=self.controller.target_speed_mps,
        )
        route = list(u.config.get("route", []))
        if route and hasattr(ego, "plan_route_to"):
            with contextlib.suppress(KeyError, ValueError, IndexError):
                ego.plan_route_to(route[-1])
        u.road.vehicles[u.road.vehicles.index(old)] = ego
        u.vehicle = ego
        if getattr(u, "controlled_vehicles", None):
            u.controlled_vehicles = [ego]
        self.last = None

    def act(self, env: Any) -> np.ndarray:
        self.last = StepReport(
            path_found=True,
            path_length_m=math.nan,
            obstacles_total=0,
            obstacles_considered=0,
            rho_deg=math.nan,
            widenings=0,
            status="idm",
        )
        return np.zeros(2, dtype=np.float32)


def make_agent(preset: AgentPreset) -> PlanningAgent | IdmAgent:
    """Build the agent a preset names (its ``class`` must offer ``from_preset``)."""
    from esovg_drive.presets import resolve_class

    cls = resolve_class(preset.agent_class)
    factory = getattr(cls, "from_preset", None)
    if factory is None:
        raise TypeError(f"{preset.agent_class}: an agent class needs a from_preset(preset) method")
    return factory(preset)  # type: ignore[no-any-return]
