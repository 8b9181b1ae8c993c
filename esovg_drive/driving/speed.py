"""Speed: IDM on the nearer of what the path meets, held to what the curves ahead allow.

What the path meets is the *leader* (the first present obstacle on the path, extended along
its last segment) or the first point where the ego would meet traffic to *yield* to (crossing
its way, or beside it in another lane, both forecast along their lanes), which ahead of a
junction is its stop line. World frame, m, m/s, m/s^2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import shapely
from numpy.typing import NDArray

from esovg_drive.control import SpeedParams, curve_speed_limit, idm_acceleration
from esovg_drive.convex import HalfPlanes, contains, deepest, first_contact
from esovg_drive.cspace import Boxes, boxes_overlap, polygons_from_vertices
from esovg_drive.driving.perception import Percept, Region
from esovg_drive.driving.prediction import Obstacles, along_lanes, forecast_times
from esovg_drive.driving.settings import PredictionSettings, SpeedSettings
from esovg_drive.driving.world import World
from esovg_drive.geometry import FloatArray
from esovg_drive.rings import build_rings
from esovg_drive.visibility import blocking_pairs


@dataclass(frozen=True)
class Blocking:
    """What the ego slows for: the gap to it along the path (m) and the closing speed (m/s);
    ``inf`` and 0 when nothing is in the way."""

    gap_m: float = math.inf
    closing_mps: float = 0.0


def idm_params(settings: SpeedSettings, target_speed_mps: float | None = None) -> SpeedParams:
    """The IDM parameters of ``settings``, with another desired speed when given."""
    return SpeedParams(
        target_speed_mps=settings.target_speed_mps
        if target_speed_mps is None
        else target_speed_mps,
        max_accel_mps2=settings.max_accel_mps2,
        comfortable_decel_mps2=settings.comfortable_decel_mps2,
        max_decel_mps2=settings.max_decel_mps2,
        time_headway_s=settings.time_headway_s,
        min_gap_m=settings.min_gap_m,
    )


def proper_segments(path: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``path`` without its zero-length segments: its vertices, segment vectors, lengths."""
    segment = path[1:] - path[:-1]
    length = np.hypot(segment[:, 0], segment[:, 1])
    keep = length > 0
    if keep.all():
        return path, segment, length
    return np.concatenate([path[:1], path[1:][keep]]), segment[keep], length[keep]


#: A path this deep (m) inside a polygon by the float estimate enters it for sure (the
#: estimate's rounding error is some 1e-12 m at road coordinates).
SURELY_INSIDE_M = 1e-6


def entered(
    rings: FloatArray, path: FloatArray, planes: HalfPlanes | None = None
) -> NDArray[np.bool_]:
    """``(N,)`` whether ``path`` passes through the interior of each convex ring of
    ``rings`` (``(N, V, 2)``), decided by the planner's exact predicates: a path that only
    touches a polygon, at a corner or along an edge (a shortest path round it does),
    does not enter it. With the rings' ``planes``, a path found deeper than
    ``SURELY_INSIDE_M`` inside by the float estimate is taken as entering without them."""
    out = np.zeros(len(rings), dtype=bool)
    if planes is not None:
        out = deepest(planes, path) > SURELY_INSIDE_M
        rest = np.flatnonzero(~out)
        if len(rest):
            out[rest] = entered(rings[rest], path)
        return out
    boundary = build_rings(polygons_from_vertices(rings, check=True), None)
    keep = np.any(path[1:] != path[:-1], axis=1)
    _, edge, _ = blocking_pairs(path[:-1][keep], path[1:][keep], boundary)
    out[boundary.owner[edge]] = True
    return out


def leader(
    path: FloatArray, obstacles: Obstacles, nearby: Boxes, speed_mps: float, extend_m: float
) -> Blocking:
    """The first present obstacle that ``path`` (extended ``extend_m`` along its last
    segment) enters: an obstacle's edge is where the ego's centre would touch the other
    vehicle, so the distance along the path to it is the bumper-to-bumper gap. One the
    path only touches (passing round it) is no leader. It closes at the ego's speed less
    the other's along the path where it is met (on a curve a car ahead heads along the path
    there, not along the ego)."""
    path, segment, length = proper_segments(path)
    present = obstacles.present
    if len(present) == 0 or len(length) == 0:
        return Blocking()
    path = np.concatenate([path, path[-1:] + segment[-1] / length[-1] * extend_m])
    along = first_contact(present, path)
    along[contains(present, path[0])[:, 0]] = math.inf  # alongside, not ahead on the path
    met = np.flatnonzero(np.isfinite(along))
    if len(met):
        inside = entered(obstacles.present_rings[met], path, present.subset(met))
        along[met[~inside]] = math.inf
    k = int(np.argmin(along))  # the first met (the first obstacle on ties)
    gap = float(along[k])
    if not math.isfinite(gap):
        return Blocking()
    _, segment, length = proper_segments(path)
    j = min(int(np.searchsorted(np.cumsum(length), gap)), len(segment) - 1)
    tangent = math.atan2(float(segment[j, 1]), float(segment[j, 0]))
    closing = speed_mps - float(nearby.speed[k]) * math.cos(float(nearby.heading[k]) - tangent)
    return Blocking(gap, closing)


def _to_yield_to(percept: Percept, settings: SpeedSettings) -> tuple[np.ndarray, np.ndarray]:
    """Indices (into ``nearby``) of the moving vehicles that cross the ego's way or drive
    beside it in another lane, and which of those are beside."""
    nearby, ego = percept.nearby, percept.ego
    moving = nearby.speed > settings.moving_speed_mps
    crosses = (percept.turn_rad > math.radians(settings.crossing_angle_deg)) & moving
    heading = float(ego.heading[0])
    offset = nearby.center - ego.center[0]
    c, s = math.cos(heading), math.sin(heading)
    ahead = offset[:, 0] * c + offset[:, 1] * s
    side = np.abs(offset[:, 1] * c - offset[:, 0] * s)
    beside = (
        ~crosses & moving & (side >= settings.beside_min_offset_m)
        & (ahead >= -settings.beside_behind_m) & (ahead <= settings.beside_ahead_m)
    )  # fmt: skip
    chosen = np.flatnonzero(crosses | beside)
    return chosen, beside[chosen]


def _ego_along(path: FloatArray, arc_m: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """The ego's centres and headings at distances ``arc_m`` along ``path`` (past its end
    straight on); ``None`` for a path without length."""
    points, segment, length = proper_segments(path)
    if len(length) == 0:
        return None
    cumulative = np.concatenate([[0.0], np.cumsum(length)])
    k = np.clip(np.searchsorted(cumulative, arc_m, side="right") - 1, 0, len(length) - 1)
    along = (arc_m - cumulative[k]) / length[k]
    return points[k] + along[:, None] * segment[k], np.arctan2(segment[k, 1], segment[k, 0])


def yield_point(
    world: World,
    percept: Percept,
    path: FloatArray,
    margin_m: float,
    settings: SpeedSettings,
    prediction: PredictionSettings,
    span: JunctionSpan | None,
) -> Blocking:
    """Where the ego must stop for traffic to yield to (see :func:`_to_yield_to`), as a
    standing obstacle on ``path``. The ego goes along the path at its speed, but at least
    ``yield_min_speed_mps``; the others along every branch of their lanes
    (:func:`~esovg_drive.driving.prediction.along_lanes`); both boxes grow by ``margin_m``.
    For crossing traffic that the ego would meet within ``yield_time_gap_s`` (its box where
    the other's is, that long before or after), the stop is at the junction's stop line
    (``span``, :func:`junction_span`; placed ``min_gap_m`` past it, so that IDM's
    standstill gap stops the ego at the line itself), else (inside the junction already,
    or too fast to stop there) before the conflict zone (:func:`_zone_edge`); a moving ego
    that can stop at neither goes on. Ahead of a junction the crossing traffic is forecast
    until the ego would be through it (at most ``junction_horizon_s``): it goes in only when
    the forecasts let it through. For a vehicle beside, the stop is where the two would
    meet: braking lets it by."""
    speed = float(percept.ego.speed[0])
    chosen, beside = _to_yield_to(percept, settings)
    if len(chosen) == 0 or len(path) < 2:
        return Blocking()
    assumed = max(speed, settings.yield_min_speed_mps)
    times = forecast_times(prediction)
    n_lane = len(times)  # the lane forecasts' own instants
    if span is not None:  # ahead of the junction: forecast until the ego is through it
        through = span.exit_m / assumed if assumed > 0 else math.inf
        times = _until(times, through, settings.junction_horizon_s)
    arc = assumed * times
    ego_pose = _ego_along(path, arc)
    if ego_pose is None:
        return Blocking()
    poses, owner = along_lanes(world, percept.nearby.subset(chosen), times)
    ego, nearby = percept.ego, percept.nearby
    ego_size = np.array([float(ego.length[0]) + margin_m, float(ego.width[0]) + margin_m])
    other_size = np.stack([nearby.length[chosen] + margin_m, nearby.width[chosen] + margin_m], -1)
    gap_s = settings.yield_time_gap_s
    meets, overlap = _meets_within(ego_pose, ego_size, poses, other_size[owner], times, gap_s)
    if not meets.any():
        return Blocking()
    gap = math.inf
    crossing = np.flatnonzero(meets & ~beside[owner])
    if len(crossing):
        ways = (poses[crossing], other_size[owner[crossing]])
        here = _zone_edge(path, arc, ego_size, ways, settings)
        at_line = span is not None and span.line_m < here
        stops = (span.line_m, here) if span is not None and at_line else (here,)
        k, gap = _first_stoppable(stops, speed, margin_m, settings)
        if at_line and k == 0:
            gap += settings.min_gap_m  # IDM's standstill gap: the ego stops at the line
    rows = overlap[beside[owner]][:, :n_lane]  # beside: within the lane forecasts only
    if rows.any():
        gap = min(gap, _last_clear(arc, rows.any(axis=0)))
    return Blocking() if math.isinf(gap) else Blocking(gap, max(speed, 0.0))


def _until(times_s: FloatArray, end_s: float, cap_s: float) -> FloatArray:
    """``times_s`` (evenly spaced from one step) continued at the same step to ``end_s``,
    at most to ``cap_s``; as they are when they reach that far already."""
    step = float(times_s[0])
    end = min(end_s, cap_s)
    if end <= float(times_s[-1]):
        return times_s
    return np.arange(1, math.ceil(end / step - 1e-9) + 1) * step


def _meets_within(
    ego_pose: tuple[FloatArray, FloatArray],
    ego_size: FloatArray,
    poses: FloatArray,
    sizes: FloatArray,
    times_s: FloatArray,
    gap_s: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per forecast row: whether the ego's box at some instant overlaps the other's box at
    an instant at most ``gap_s`` before or after it (0: the same instant only); and the
    ``(R, T)`` overlaps at the same instants (the pairs with ``i == j``, in instant order)."""
    near = np.abs(times_s[:, None] - times_s[None, :]) <= gap_s + 1e-9
    i, j = np.nonzero(near)
    hit = boxes_overlap(
        ego_pose[0][i][None], ego_pose[1][i][None], ego_size,
        poses[:, j, :2], poses[:, j, 2], sizes[:, None, :],
    )  # fmt: skip
    return hit.any(axis=1), hit[:, i == j]


def _in_zone(
    path: FloatArray, arc_m: FloatArray, ego_size: FloatArray, ways: tuple[FloatArray, FloatArray]
) -> NDArray[np.bool_]:
    """Whether the ego's box at each of ``arc_m`` along ``path`` meets any of ``ways``
    (``(R, T, 3)`` poses and ``(R, 2)`` sizes of other vehicles) at any of their instants."""
    pose = _ego_along(path, arc_m)
    assert pose is not None
    poses, size = ways
    return boxes_overlap(  # type: ignore[no-any-return]
        pose[0][None, :, None], pose[1][None, :, None], ego_size,
        poses[:, None, :, :2], poses[:, None, :, 2], size[:, None, None, :],
    ).any(axis=(0, 2))  # fmt: skip


def _zone_edge(
    path: FloatArray,
    arc_m: FloatArray,
    ego_size: FloatArray,
    ways: tuple[FloatArray, FloatArray],
    settings: SpeedSettings,
) -> float:
    """Where the conflict zone of crossing traffic the ego would meet begins: the last
    point of the path (to ``zone_step_m``) whose box meets no vehicle's way at any instant
    (``inf`` when none does)."""
    zone = _in_zone(path, arc_m, ego_size, ways)
    if not zone.any():
        return math.inf
    first = int(np.argmax(zone))
    lo = float(arc_m[first - 1]) if first > 0 else 0.0
    steps = max(2, math.ceil((float(arc_m[first]) - lo) / settings.zone_step_m) + 1)
    fine = np.linspace(lo, float(arc_m[first]), steps)
    here = _last_clear(fine, _in_zone(path, fine, ego_size, ways))
    return lo if math.isinf(here) else here


class JunctionSpan(NamedTuple):
    """Where the ego meets the junction along its path (m along it, for its centre)."""

    line_m: float
    """Its stop line: half a length before the first point that comes near the junction."""
    exit_m: float
    """Where its rear has left the junction again: half a length past the last such point
    of the first stretch that comes near (the path's end, extended, if that is near)."""


#: Junction surfaces grown by a clearance: ``(id, clearance) -> (surface, grown)`` (the
#: surface is kept, so that a new one never takes an old one's id while cached).
_GROWN: dict[tuple[int, float], tuple[Region, Region | None]] = {}


def _grown(junction: Region, clearance_m: float) -> Region | None:
    """``junction`` grown by ``clearance_m`` (round joins: within 0.2 % of the clearance of
    the exact distance at its corners, exact along its edges), prepared; cached by
    identity. ``None`` where GEOS's buffer gives nothing (a clearance too small for it, some
    1e-13 m and less): :func:`_near_junction` measures distances then."""
    key = (id(junction), clearance_m)
    cached = _GROWN.get(key)
    if cached is None or cached[0] is not junction:
        if len(_GROWN) > 8:
            _GROWN.clear()
        grown = junction.buffer(clearance_m, quad_segs=16)
        if grown.is_empty or not grown.contains(junction):
            grown = None
        else:
            shapely.prepare(grown)
        cached = _GROWN[key] = (junction, grown)
    return cached[1]


def _near_junction(junction: Region, points: FloatArray, clearance_m: float) -> NDArray[np.bool_]:
    """Whether each of ``points`` (``(K, 2)``) lies within about ``clearance_m`` of
    ``junction`` (:func:`_grown`; its exact distance where that has no grown surface)."""
    grown = _grown(junction, clearance_m)
    geoms = shapely.points(points)
    if grown is None:
        return shapely.dwithin(junction, geoms, clearance_m)  # type: ignore[no-any-return]
    return shapely.intersects(grown, geoms)  # type: ignore[no-any-return]


#: The junction along a path is scanned at this step (m), then found to ``zone_step_m``
#: between the scanned points where nearness changes (a stretch shorter than this that
#: only grazes the junction may be missed).
JUNCTION_SCAN_M = 1.0


def junction_span(
    path: FloatArray, percept: Percept, settings: SpeedSettings
) -> JunctionSpan | None:
    """The junction (:attr:`Percept.junction`, the lanes crossing or joining the ego's
    route) along ``path``, to ``zone_step_m``: near means within half the ego's width plus
    ``junction_clearance_m`` of it. ``None`` when there is no junction, the path does not
    come near it, or its start (the ego's centre, in the agent's paths) is near already (the
    ego is in the junction: no line is left to stop at)."""
    junction = percept.junction
    if junction is None:
        return None
    _, _, length = proper_segments(path)
    total = float(length.sum())
    if not 0.0 < total < math.inf:  # no length, or a coordinate not finite
        return None
    clearance = 0.5 * float(percept.ego.width[0]) + settings.junction_clearance_m

    def near(arc: FloatArray) -> NDArray[np.bool_]:
        pose = _ego_along(path, arc)
        assert pose is not None
        return _near_junction(junction, pose[0], clearance)

    def refined(lo: float, hi: float) -> tuple[FloatArray, NDArray[np.bool_]]:
        fine = np.append(np.arange(lo, hi, settings.zone_step_m), hi)
        return fine, near(fine)

    scan = np.append(np.arange(0.0, total, JUNCTION_SCAN_M), total)
    scanned = near(scan)
    if scanned[0] or not scanned.any():
        return None
    k = int(np.argmax(scanned))
    fine, hit = refined(float(scan[k - 1]), float(scan[k]))
    first = float(fine[int(np.argmax(hit)) - 1])  # the last point not near
    half_length = 0.5 * float(percept.ego.length[0])
    after = np.flatnonzero(~scanned[k:])
    if not len(after):
        return JunctionSpan(max(first - half_length, 0.0), total + half_length)
    j = k + int(after[0])
    fine, hit = refined(float(scan[j - 1]), float(scan[j]))
    last = float(fine[int(np.argmin(hit))])  # the first point not near again
    return JunctionSpan(max(first - half_length, 0.0), last + half_length)


def box_clear(
    span: JunctionSpan | None, ahead: Blocking, speed_mps: float, settings: SpeedSettings
) -> Blocking:
    """The stop line (as a standing obstacle ``min_gap_m`` past it) when the leader
    ``ahead`` goes slower than ``yield_min_speed_mps`` where the ego, following it, would
    come to stand in the junction (less than its exit plus ``min_gap_m`` ahead): the ego
    does not enter a junction it cannot get through. Nothing when the ego is in the
    junction already or can no longer stop at the line (see :func:`_first_stoppable`)."""
    if span is None or ahead.gap_m >= span.exit_m + settings.min_gap_m:
        return Blocking()
    if speed_mps - ahead.closing_mps >= settings.yield_min_speed_mps:
        return Blocking()  # it goes through at least as fast as a waiting ego would
    _, line = _first_stoppable((span.line_m,), speed_mps, 0.0, settings)
    return Blocking() if math.isinf(line) else Blocking(line + settings.min_gap_m, speed_mps)


def _first_stoppable(
    stops_m: tuple[float, ...], speed_mps: float, margin_m: float, settings: SpeedSettings
) -> tuple[int, float]:
    """The first of ``stops_m`` (distances along the path) that the ego can still stop at,
    and its index: a standing ego at any, a moving one within half of ``margin_m`` past it
    at its hardest braking (both boxes are grown by the margin: half of it is kept);
    ``(-1, inf)`` (go on) when none is left."""
    stopping = max(speed_mps, 0.0) ** 2 / (2.0 * settings.max_decel_mps2)
    for k, stop in enumerate(stops_m):
        if math.isinf(stop):
            continue
        if speed_mps <= settings.moving_speed_mps or stop + 0.5 * margin_m >= stopping:
            return k, stop
    return -1, math.inf


def _last_clear(arc: FloatArray, hit: NDArray[np.bool_]) -> float:
    """The distance along the path of the last sample before the first hit (0 when the
    first sample hits already, ``inf`` when none does)."""
    if not hit.any():
        return math.inf
    first = int(np.argmax(hit))
    return float(arc[first - 1]) if first > 0 else 0.0


def desired_speed(
    world: World, speed_mps: float, path: FloatArray | None, settings: SpeedSettings
) -> float:
    """The desired speed held to the curves ahead: the lane's (within the braking distance
    at the comfortable deceleration plus ``curve_preview_m``) and the path's, whose
    corners (the circle through each vertex and its neighbours) are where it bends more
    than the lane, as leaving a roundabout."""
    decel = settings.comfortable_decel_mps2
    a_lat = settings.max_lateral_accel_mps2
    reach = max(speed_mps, 0.0) ** 2 / (2.0 * decel) + settings.curve_preview_m
    limit = curve_speed_limit(world.lane_path(reach), a_lat, decel)
    if path is not None and len(path) >= 3:
        limit = min(limit, curve_speed_limit(proper_segments(path)[0], a_lat, decel))
    if limit >= settings.target_speed_mps:
        return settings.target_speed_mps
    return max(limit, settings.min_curve_speed_mps)


def acceleration(
    speed_mps: float, blocking: Blocking, desired_mps: float, settings: SpeedSettings, found: bool
) -> float:
    """IDM towards ``desired_mps`` behind ``blocking``; with no path (``found`` false) at
    least ``no_path_decel_mps2`` of braking, harder where IDM needs it."""
    params = idm_params(settings, desired_mps)
    accel = idm_acceleration(speed_mps, blocking.gap_m, blocking.closing_mps, params)
    return accel if found else min(accel, -settings.no_path_decel_mps2)


def nearer(a: Blocking, b: Blocking) -> Blocking:
    """The one of two obstacles on the path that is nearer (the first on ties)."""
    return b if b.gap_m < a.gap_m else a
