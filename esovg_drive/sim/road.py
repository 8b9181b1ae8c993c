"""highway-env roads as planner geometry: the drivable area and target points along the route.

World frame of highway-env: metres, heading 0 along +x (y points down on screen, which
does not matter here: every formula is in the world frame).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.driving.world import LaneIndex, Target
from esovg_drive.geometry import FloatArray
from esovg_drive.sim.nearest_lane import closest_lane_index

#: A lane of the route holds the ego from this far before its start (m): a roundabout's
#: exit begins a few metres off the ring (see :func:`route_lane_index`).
LANE_ENTRY_M = 5.0


def lane_polygon(
    lane: Any, step_m: float = 1.0, extend_start_m: float = 0.0, extend_end_m: float = 0.0
) -> Polygon:
    """A lane's surface as a polygon: its borders sampled every ``step_m`` along it.

    Straight lanes need only their end points; sine and circular lanes are sampled. The
    lane may be extended past its start or end (its own geometry continued).
    """
    length = float(lane.length)
    left, right = _lane_borders(lane, -float(extend_start_m), length + float(extend_end_m), step_m)
    return Polygon(np.vstack([left, right[::-1]]))


def lanes_surface(network: Any, lanes: Sequence[LaneIndex]) -> Polygon | MultiPolygon | None:
    """The union of ``lanes``' polygons, prepared for fast queries; ``None`` for no lane."""
    if not lanes:
        return None
    area = shapely.union_all([lane_polygon(network.get_lane(i)) for i in lanes])
    shapely.prepare(area)
    return area  # type: ignore[no-any-return]


def _lane_borders(
    lane: Any, s_from: float, s_to: float, step_m: float
) -> tuple[FloatArray, FloatArray]:
    """``(K, 2)`` points of a lane's left and right borders from ``s_from`` to ``s_to`` (m
    along it; past its ends its geometry continues at its end width): a straight lane's two
    ends, a curved one's every ``step_m``."""
    from highway_env.road.lane import StraightLane

    if type(lane) is StraightLane:
        s = np.array([s_from, s_to])
    else:
        s = np.linspace(s_from, s_to, max(2, int(np.ceil((s_to - s_from) / step_m)) + 1))
    length = float(lane.length)
    half = np.array([lane.width_at(min(max(x, 0.0), length)) for x in s]) / 2.0
    left = np.array([lane.position(x, -w) for x, w in zip(s, half, strict=True)])
    right = np.array([lane.position(x, w) for x, w in zip(s, half, strict=True)])
    return left, right


def drivable_area(
    network: Any,
    step_m: float = 2.0,
    min_hole_m2: float = 1.0,
    junction_m: float = 2.0,
    fillet_m: float = 1.5,
) -> Polygon | MultiPolygon:
    """Union of every lane of a highway-env ``RoadNetwork``.

    Where a lane continues into another (its end node has successors, or its start node
    predecessors) it is extended by ``junction_m``: highway-env joins lanes end to end, and
    where an entry meets a roundabout's ring the two surfaces barely overlap, so that the
    area shrunk by half a car's width would otherwise fall apart at the junction. Curved
    lanes sampled side by side leave slivers along their common border, and where lanes
    meet at an angle traffic cuts the corner (highway-env's own drivers do, by up to a metre
    at a roundabout's entries): a morphological closing of ``fillet_m`` welds the slivers and
    rounds such inner corners, and holes smaller than ``min_hole_m2`` are dropped (the real
    holes, such as a roundabout's central island, are far larger).
    """
    graph = network.graph
    ends = {to for _from, tos in graph.items() for to in tos}
    polygons: list[Polygon] = []
    for _from, tos in graph.items():
        for _to, lanes in tos.items():
            before = junction_m if _from in ends else 0.0
            after = junction_m if graph.get(_to) else 0.0
            polygons.extend(lane_polygon(lane, step_m, before, after) for lane in lanes)
    union = shapely.union_all(polygons)
    union = union.buffer(fillet_m, join_style="mitre").buffer(-fillet_m, join_style="mitre")

    def clean(p: Polygon) -> Polygon:
        return Polygon(p.exterior, [r for r in p.interiors if Polygon(r).area >= min_hole_m2])

    parts = [clean(p) for p in getattr(union, "geoms", [union]) if isinstance(p, Polygon)]
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def junction_flares(
    network: Any, flare_m: float = 6.0, angle_deg: float = 10.0, step_m: float = 2.0
) -> list[Polygon]:
    """Flares at the junctions where a lane turns into a following one: with the lanes'
    union (:func:`drivable_area`), the road surface a car may not leave.

    highway-env joins lanes end to end, so where an entry meets a roundabout's ring the
    lanes leave a sharp inner corner that no car turning there stays clear of
    (highway-env's own drivers cut it by about a metre and would all count as leaving the
    road). Real entries and exits are flared: for every lane
    and every lane that follows it whose heading differs by more than ``angle_deg`` at the
    joint, the convex hull of the last ``flare_m`` of the one and the first ``flare_m`` of
    the other joins the road, a chamfer across the inner corner.
    """
    graph = network.graph
    threshold = np.radians(angle_deg)
    flares = []
    for tos in graph.values():
        for _to, lanes in tos.items():
            following = [nxt for nxt_lanes in graph.get(_to, {}).values() for nxt in nxt_lanes]
            for lane, nxt in itertools.product(lanes, following):
                end = float(lane.length)
                turn = (nxt.heading_at(0.0) - lane.heading_at(end) + np.pi) % (2 * np.pi) - np.pi
                if abs(turn) <= threshold:
                    continue
                ends = (
                    *_lane_borders(lane, max(end - flare_m, 0.0), end, step_m),
                    *_lane_borders(nxt, 0.0, min(flare_m, float(nxt.length)), step_m),
                )
                flares.append(shapely.MultiPoint(np.vstack(ends)).convex_hull)
    return [f for f in flares if isinstance(f, Polygon)]


def route_lane_index(
    network: Any,
    closest: LaneIndex,
    position: FloatArray,
    heading: float,
    route: Sequence[str] = (),
) -> LaneIndex:
    """The ego's lane given its route: ``closest`` (highway-env's nearest lane) unless
    that lane's road is off the route while a lane of a road on it holds ``position``.

    Where a road leaves another (a roundabout's exit from its outer lane), the two lanes
    overlap at first and the nearest one is the road straight on: taken as the ego's
    lane, it would lose the route there and the ego would miss its exit. Among the route's
    lanes that hold ``position`` (within half their width, from ``LANE_ENTRY_M`` before
    their start, where highway-env's junctions leave gaps, to their end), the one nearest
    in position and heading (``lane.distance_with_heading``; the first in route order on
    ties) is returned. Where ``closest`` runs against the ego (more than 90 degrees off its
    heading: the ego is in an oncoming lane of another road, as when it cuts into the
    opposite lane before an intersection's left turn), a route lane holds it within one and
    a half of its widths: the lane the ego has borrowed the next lane from, so that its
    route does not turn back.
    """
    roads = list(itertools.pairwise(route))
    if not roads or (closest[0], closest[1]) in roads:
        return closest
    point = np.asarray(position, dtype=float)
    near = network.get_lane(closest)
    against = abs(near.local_angle(heading, near.local_coordinates(point)[0])) > np.pi / 2
    reach = 1.5 if against else 0.5  # lane widths from the centre line
    best: tuple[float, LaneIndex] | None = None
    for _from, _to in roads:
        for k, lane in enumerate(network.graph.get(_from, {}).get(_to, ())):
            s, r = lane.local_coordinates(point)
            if not (-LANE_ENTRY_M <= s <= lane.length and abs(r) <= reach * lane.width_at(s)):
                continue  # (not ``lane.on_lane``: that holds a lane 5 m past its end, too)
            cost = float(lane.distance_with_heading(point, heading))
            if best is None or cost < best[0]:
                best = (cost, (_from, _to, k))
    return closest if best is None else best[1]


#: A lane kept (``keep_lane``) follows the route's next road only where the lane it would
#: take there starts within this many lane widths of its end; farther (a highway lane
#: several lanes from an exit ramp) it goes straight on along the road it runs into.
ROUTE_JUMP_LANES = 1.5


def _next_lane(
    network: Any, index: LaneIndex, route: Sequence[str], keep_lane: bool = False
) -> LaneIndex | None:
    """:func:`_following`, computed once per lane and route of a road network."""
    key = ("next", index, tuple(route), keep_lane)
    return memo(network, key, lambda: _following(network, index, tuple(route), keep_lane))  # type: ignore[no-any-return]


def _following(
    network: Any, index: LaneIndex, route: tuple[str, ...], keep_lane: bool
) -> LaneIndex | None:
    """The lane that follows ``index``: along ``route`` (a node list) when it goes on, else
    the first road leaving the end node, in lane ``min(id, lanes - 1)``; ``None`` at a dead
    end. With ``keep_lane``, where that lane of the route's next road starts more than
    ``ROUTE_JUMP_LANES`` lane widths from this lane's end and another road leaving the end
    node continues this lane (:func:`_joins`), that road's lane instead: the lane kept, not
    a jump across lanes to an exit ramp (with no such road, the jump)."""
    _from, _to, _id = index
    successors = network.graph.get(_to, {})
    if not successors:
        return None
    nxt = None
    if _to in route:
        k = route.index(_to)
        if k + 1 < len(route) and route[k + 1] in successors:
            nxt = route[k + 1]
    routed = nxt is not None
    if nxt is None:
        nxt = sorted(successors)[0]
    chosen = (_to, nxt, min(_id, len(successors[nxt]) - 1))
    if keep_lane and routed and not _within_reach(network, index, chosen):
        for road in sorted(successors):
            if road == nxt:
                continue
            joined = _joins(network, (_from, _to), road).get(_id)
            if joined is not None:
                return (_to, road, joined)
    return chosen


def _within_reach(network: Any, index: LaneIndex, following: LaneIndex) -> bool:
    """Whether lane ``following`` starts within ``ROUTE_JUMP_LANES`` lane widths of the end
    of lane ``index``."""
    lane = network.get_lane(index)
    length = float(lane.length)
    end = np.asarray(lane.position(length, 0.0), dtype=float)
    start = np.asarray(network.get_lane(following).position(0.0, 0.0), dtype=float)
    return float(np.hypot(*(start - end))) <= ROUTE_JUMP_LANES * float(lane.width_at(length))


def _joins(network: Any, road: tuple[str, str], nxt: str) -> dict[int, int]:
    """Lane ``k`` of ``road`` -> the lane of ``road[1] -> nxt`` that it runs into: the one
    whose start is nearest its end, if that start lies within half the lane's width of its
    centre line and a lane width of its end (highway-env's roads do not always meet
    exactly)."""
    lanes, after = network.graph[road[0]][road[1]], network.graph[road[1]][nxt]
    starts = [np.asarray(lane.position(0.0, 0.0), dtype=float) for lane in after]
    out: dict[int, int] = {}
    for k, lane in enumerate(lanes):
        length, width = float(lane.length), float(lane.width_at(float(lane.length)))
        end = np.asarray(lane.position(length, 0.0), dtype=float)
        j = int(np.argmin([np.hypot(*(start - end)) for start in starts]))
        along, across = (float(c) for c in lane.local_coordinates(starts[j]))
        if abs(across) < 0.5 * width and abs(along - length) <= width:
            out[k] = j
    return out


def _to_route(
    network: Any, index: LaneIndex, route: tuple[str, ...], lookahead_m: float
) -> tuple[int, float]:
    """Lanes still to change, from lane ``index``, to follow ``route`` for ``lookahead_m``
    past the lane's start, and where the first change is due: the distance (m from the
    lane's start) to the end of the first road whose lane does not run into the route's next
    road (``inf`` when none). The route is followed from the first place where it takes
    ``index``'s road; a lane off the route has none to change."""
    (_from, _to, k), nodes = index, list(route)
    legs = [j for j in range(len(nodes) - 1) if (nodes[j], nodes[j + 1]) == (_from, _to)]
    to_go, due, travelled = 0, math.inf, 0.0
    for j in range(legs[0] + 1, len(nodes) - 1) if legs else ():
        if travelled > lookahead_m or nodes[j + 1] not in network.graph.get(nodes[j], {}):
            break
        travelled += float(network.get_lane((nodes[j - 1], nodes[j], k)).length)
        joins = _joins(network, (nodes[j - 1], nodes[j]), nodes[j + 1])
        if not joins:
            break
        if k not in joins:
            nearest = min(joins, key=lambda i: (abs(i - k), i))
            to_go += abs(nearest - k)
            due = min(due, travelled)
            k = nearest
        k = joins[k]
    return to_go, due


#: Map facts computed once per road network: ``id(network) -> (network, {key: value})``
#: (the network is kept, so a new one never takes an old one's id while cached).
_PER_NETWORK: dict[int, tuple[Any, dict[tuple[Any, ...], Any]]] = {}


def memo(network: Any, key: tuple[Any, ...], compute: Callable[[], Any]) -> Any:
    """``compute()``, once per ``key`` and road network."""
    cached = _PER_NETWORK.get(id(network))
    if cached is None or cached[0] is not network:
        if len(_PER_NETWORK) > 16:
            _PER_NETWORK.clear()
        cached = _PER_NETWORK[id(network)] = (network, {})
    if key not in cached[1]:
        cached[1][key] = compute()
    return cached[1][key]


def lanes_to_route(
    network: Any, index: LaneIndex, route: Sequence[str], lookahead_m: float = 1000.0
) -> tuple[int, float]:
    """:func:`_to_route`, computed once per lane and route of a road network."""
    nodes = tuple(route)
    key = ("route", index, nodes, float(lookahead_m))
    return memo(network, key, lambda: _to_route(network, index, nodes, lookahead_m))  # type: ignore[no-any-return]


#: Lanes whose centre lines lie within this of each other (m), running opposite ways, are one
#: lane shared by both directions (highway-env's two-way road draws its passing lane twice).
SHARED_LANE_M = 0.5


def _shared(network: Any, index: LaneIndex) -> bool:
    """Whether lane ``index`` is shared with traffic the other way: at its start, middle and
    end another lane runs the opposite way (more than 135 degrees off) within
    ``SHARED_LANE_M`` of its centre and within that lane's length."""
    lane = network.get_lane(index)
    samples = [
        (np.asarray(lane.position(s, 0.0), dtype=float), float(lane.heading_at(s)))
        for s in (0.0, 0.5 * float(lane.length), float(lane.length))
    ]
    for _from, ends in network.graph.items():
        for _to, road in ends.items():
            for k, other in enumerate(road):
                if (_from, _to, k) == index:
                    continue
                for point, heading in samples:
                    along, across = (float(c) for c in other.local_coordinates(point))
                    turn = (float(other.heading_at(along)) - heading + np.pi) % (2 * np.pi) - np.pi
                    if not (
                        abs(across) <= SHARED_LANE_M
                        and -SHARED_LANE_M <= along <= float(other.length) + SHARED_LANE_M
                        and abs(turn) > 0.75 * np.pi
                    ):
                        break
                else:
                    return True
    return False


def shared_with_oncoming(network: Any, index: LaneIndex) -> bool:
    """:func:`_shared`, computed once per lane of a road network (only lanes asked for)."""
    return memo(network, ("shared", index), lambda: _shared(network, index))  # type: ignore[no-any-return]


def route_targets(
    network: Any,
    lane_index: LaneIndex,
    position: FloatArray,
    distance_m: float,
    route: Sequence[str] = (),
    lane_offsets: Sequence[int] = (-1, 0, 1),
) -> list[Target]:
    """Target points ``distance_m`` ahead along the route, one per lane next to the ego's.

    The ego is projected on its lane; the route follows ``route`` (a list of network nodes)
    where it can and the lowest-sorted road otherwise; at a dead end the targets stop at
    the end of the last lane. Candidate lanes are the ego's lane index plus each of
    ``lane_offsets`` on the road where the target falls, when they exist.
    """
    lane = network.get_lane(lane_index)
    s, _ = lane.local_coordinates(position)
    s = start_s = max(float(s), 0.0)
    remaining = float(distance_m)
    index = lane_index
    travelled = 0.0
    while s + remaining > lane.length:
        nxt = _next_lane(network, index, route)
        if nxt is None:
            remaining = max(float(lane.length) - s, 0.0)
            break
        step = float(lane.length) - s
        travelled += step
        remaining -= step
        index, lane, s = nxt, network.get_lane(nxt), 0.0
    _from, _to, base = index
    n_lanes = len(network.graph[_from][_to])
    s_end = min(s + remaining, float(lane.length))
    anchor = np.asarray(lane.position(s_end, 0.0), dtype=float)
    distance = travelled + s_end - (start_s if index == lane_index else 0.0)
    targets = []
    for offset in lane_offsets:
        k = base + offset
        if 0 <= k < n_lanes:
            # Abreast of the point on the ego's lane (concentric lanes of a roundabout have
            # different lengths for the same angle).
            target_lane = network.get_lane((_from, _to, k))
            s_k = float(target_lane.local_coordinates(anchor)[0])
            s_k = float(min(max(s_k, 0.0), target_lane.length))
            to_go, due = lanes_to_route(network, (_from, _to, k), route)
            targets.append(
                Target(
                    point=np.asarray(target_lane.position(s_k, 0.0), dtype=float),
                    lane_index=(_from, _to, k),
                    lane_offset=offset,
                    distance_m=distance,
                    oncoming=shared_with_oncoming(network, (_from, _to, k)),
                    lanes_to_route=to_go,
                    route_room_m=due - s_k,
                )
            )
    return targets


def lane_centerline(
    network: Any,
    lane_index: LaneIndex,
    position: FloatArray,
    distance_m: float,
    route: Sequence[str] = (),
    step_m: float = 5.0,
    keep_lane: bool = False,
) -> FloatArray:
    """``(K, 2)`` points along the centre of the ego's lane (and its successors) ahead;
    ``keep_lane``: see :func:`_following`.

    Curved (sine, circular) lanes are sampled every ``step_m``; a straight lane needs only
    the point where its stretch begins.
    """
    from highway_env.road.lane import StraightLane

    lane = network.get_lane(lane_index)
    s, _ = lane.local_coordinates(position)
    s = max(float(s), 0.0)
    index = lane_index
    points: list[FloatArray] = []
    left = float(distance_m)
    if left <= 0:
        return np.asarray(points, dtype=float)
    while True:
        # Whether the stretch ends on this lane (decided once: subtracting what is left
        # could leave a rounding error of 1e-15 m, which would jump to the lane's end).
        final = s + left <= float(lane.length)
        end = s + left if final else float(lane.length)
        if type(lane) is StraightLane:
            if end > s:
                points.append(lane.position(s, 0.0))
        else:
            for x in np.arange(s, end, step_m):
                points.append(lane.position(float(x), 0.0))
        nxt = None if final else _next_lane(network, index, route, keep_lane)
        if nxt is None:
            points.append(lane.position(end, 0.0))
            break
        left = max(left - (end - s), 0.0)
        index, lane, s = nxt, network.get_lane(nxt), 0.0
    return np.asarray(points, dtype=float)


def _centre_points(lane: Any, s_from: float, s_to: float, step_m: float) -> list[FloatArray]:
    """Points of a lane's centre line from ``s_from`` to ``s_to`` (m along it): a straight
    lane's two ends, a curved one's every ``step_m``."""
    from highway_env.road.lane import StraightLane

    if type(lane) is StraightLane:
        s = [s_from, s_to]
    else:
        s = [*np.arange(s_from, s_to, step_m).tolist(), s_to]
    return [np.asarray(lane.position(float(x), 0.0), dtype=float) for x in s]


def lane_branches(
    network: Any,
    position: FloatArray,
    heading: float,
    distance_m: float,
    step_m: float = 5.0,
    max_branches: int = 8,
) -> list[FloatArray]:
    """Every way along the road network from the lane a pose is on, ``distance_m`` long.

    The lane is the network's nearest in position and heading; the pose must lie within a
    lane width of its centre line (from ``LANE_ENTRY_M`` before its start to its end),
    otherwise no lane holds it and the list is empty. Each branch starts abreast of
    ``position`` (at the lane's start for a pose before it) and follows one successor road
    at every fork (keeping the lane id where the road has it, its last lane otherwise);
    past ``max_branches`` branches the others are left out; a branch that reaches a dead
    end stops there.
    """
    point = np.asarray(position, dtype=float)
    index = closest_lane_index(network, point, heading)
    lane = network.get_lane(index)
    s0, r = (float(c) for c in lane.local_coordinates(point))
    if not (-LANE_ENTRY_M <= s0 <= lane.length and abs(r) <= lane.width_at(max(s0, 0.0))):
        return []
    out: list[FloatArray] = []
    stack: list[tuple[LaneIndex, float, float, list[FloatArray]]] = [
        (index, max(s0, 0.0), float(distance_m), [])
    ]
    while stack and len(out) < max_branches:
        (_from, _to, _id), s, left, points = stack.pop()
        lane = network.get_lane((_from, _to, _id))
        final = s + left <= float(lane.length)  # (see lane_centerline)
        end = s + left if final else float(lane.length)
        points = points + _centre_points(lane, s, end, step_m)
        left = max(left - (end - s), 0.0)
        successors = network.graph.get(_to, {})
        if final or not successors:
            out.append(np.asarray(points, dtype=float))
            continue
        for nxt in sorted(successors, reverse=True):
            lanes = successors[nxt]
            stack.append(((_to, nxt, min(_id, len(lanes) - 1)), 0.0, left, points))
    return out
