"""Where the ego's route enters a junction: the surface of the lanes that cross or join it.

A lane crosses or joins the route when it is not on the route, does not leave it from a
node the route passes (a fork's other branch carries traffic the ego is with, not across
it), is not kept off (running against the route beside it: :mod:`.keep_out`), and does not
lie on a route lane's centre line (a two-way road's passing lane: at a quarter, half and
three quarters of its length). What is left is where
other traffic comes across or into the ego's way: an intersection's other approaches and
turns, a roundabout's ring before the ego's entry and its other entries. A driver who must
give way stops before that surface (a stop line), not where the others' paths begin inside
the junction. World frame, m.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.driving.world import LaneIndex
from esovg_drive.sim.keep_out import lanes_against_route, lies_on, route_lanes
from esovg_drive.sim.road import lanes_surface, memo


def _crossing(network: Any, route: tuple[str, ...]) -> tuple[LaneIndex, ...]:
    on_route = route_lanes(network, route)
    if not on_route:
        return ()
    skip = set(on_route) | set(lanes_against_route(network, route))
    forks = {a for a, _, _ in on_route}
    out: list[LaneIndex] = []
    for a, ends in network.graph.items():
        for b, lanes in ends.items():
            for k, lane in enumerate(lanes):
                index = (a, b, k)
                if index in skip or a in forks:
                    continue
                length = float(lane.length)
                quarters = (np.asarray(lane.position(f * length, 0.0), dtype=float)
                            for f in (0.25, 0.5, 0.75))  # fmt: skip
                if not all(lies_on(network, p, on_route) for p in quarters):
                    out.append(index)  # (one crossing the route lies on it at one point)
    return tuple(out)


def lanes_crossing_route(network: Any, route: Sequence[str]) -> tuple[LaneIndex, ...]:
    """The lanes that cross or join ``route`` (see the module docstring), once per route of
    a road network; none without a route."""
    nodes = tuple(route)
    compute = lambda: _crossing(network, nodes)  # noqa: E731
    return memo(network, ("crossing", nodes), compute)  # type: ignore[no-any-return]


def junction_area(network: Any, route: Sequence[str]) -> Polygon | MultiPolygon | None:
    """The surface of :func:`lanes_crossing_route` (their lane polygons' union), ``None``
    when there is none; prepared for fast queries."""
    nodes = tuple(route)
    compute = lambda: lanes_surface(network, lanes_crossing_route(network, nodes))  # noqa: E731
    return memo(network, ("junction", nodes), compute)  # type: ignore[no-any-return]
