"""Lanes the ego keeps off: those running against its route alongside it (the map's rule of
keeping to one's own side of the road).

A lane is one when it is not on the route, the map does not share it with a lane going the
ego's way (a two-way road's passing lane is shared), and at a quarter, half and three
quarters of its length it runs the other way (within ``AGAINST_ANGLE_DEG`` of opposite)
beside a lane of the route (its centre line more than ``SHARED_LANE_M`` and at most a lane
width plus ``BESIDE_SLACK_M`` off the route lane's), and at none of them on a route lane.
Lanes that cross the route (an intersection's straight lanes) are not: the ego has to cross
them. World frame, m, rad.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.driving.world import LaneIndex
from esovg_drive.sim.road import SHARED_LANE_M, lanes_surface, memo, shared_with_oncoming

#: How far from opposite (degrees) a lane's heading may be to run against the route's lane.
AGAINST_ANGLE_DEG = 15.0
#: Beside means centre lines this far apart, beyond a lane's width (m).
BESIDE_SLACK_M = 0.5


def route_lanes(network: Any, route: Sequence[str]) -> list[LaneIndex]:
    """Every lane of every edge of ``route`` (a node list)."""
    out: list[LaneIndex] = []
    for a, b in itertools.pairwise(route):
        out += [(a, b, k) for k in range(len(network.graph.get(a, {}).get(b, [])))]
    return out


def lies_on(network: Any, point: Any, route: list[LaneIndex]) -> bool:
    """Whether ``point`` lies on the centre line of a lane of ``route`` (within
    ``SHARED_LANE_M``)."""
    for index in route:
        lane = network.get_lane(index)
        along, across = (float(c) for c in lane.local_coordinates(point))
        if 0.0 <= along <= float(lane.length) and abs(across) <= SHARED_LANE_M:
            return True
    return False


def _beside_against(network: Any, point: Any, heading: float, route: list[LaneIndex]) -> bool:
    """Whether a lane of ``route`` runs the other way beside ``point`` (not through it)."""
    for index in route:
        lane = network.get_lane(index)
        along, across = (float(c) for c in lane.local_coordinates(point))
        if not (0.0 <= along <= float(lane.length)):
            continue
        width = float(lane.width_at(along))
        if not (SHARED_LANE_M < abs(across) <= width + BESIDE_SLACK_M):
            continue
        turn = (float(lane.heading_at(along)) - heading + math.pi) % (2 * math.pi) - math.pi
        if abs(turn) >= math.pi - math.radians(AGAINST_ANGLE_DEG):
            return True
    return False


def _against(network: Any, route: tuple[str, ...]) -> tuple[LaneIndex, ...]:
    on_route = route_lanes(network, route)
    if not on_route:
        return ()
    taken = set(on_route)
    out: list[LaneIndex] = []
    for a, ends in network.graph.items():
        for b, lanes in ends.items():
            for k, lane in enumerate(lanes):
                index = (a, b, k)
                if index in taken or shared_with_oncoming(network, index):
                    continue
                length = float(lane.length)
                samples = [
                    (np.asarray(lane.position(s, 0.0), dtype=float), float(lane.heading_at(s)))
                    for s in (0.25 * length, 0.5 * length, 0.75 * length)
                ]
                if any(lies_on(network, p, on_route) for p, _ in samples):
                    continue  # it lies on the route's own lane: that lane is shared
                if all(_beside_against(network, p, h, on_route) for p, h in samples):
                    out.append(index)
    return tuple(out)


def lanes_against_route(network: Any, route: Sequence[str]) -> tuple[LaneIndex, ...]:
    """The lanes the ego keeps off on ``route`` (see the module docstring), once per route
    of a road network."""
    nodes = tuple(route)
    return memo(network, ("against", nodes), lambda: _against(network, nodes))  # type: ignore[no-any-return]


def keep_out_area(network: Any, route: Sequence[str]) -> Polygon | MultiPolygon | None:
    """The surface of :func:`lanes_against_route` (their lane polygons' union), ``None``
    when there is none; prepared for fast queries."""
    nodes = tuple(route)
    compute = lambda: lanes_surface(network, lanes_against_route(network, nodes))  # noqa: E731
    return memo(network, ("keep_out", nodes), compute)  # type: ignore[no-any-return]
