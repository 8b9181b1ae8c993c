"""What the agent may know of the world: its sensors' scene and the road map, as one Protocol.

The agent sees other vehicles as boxes (position, heading, speed, size, as sensors give
them) and asks the map for lanes: the route's lanes ahead of the ego, and every lane
continuation from any pose (to forecast others along the road they are on). Nothing of
another vehicle's internals (its route, its controller) is part of it. The environments in
``esovg_drive.sim`` implement it; the tests use a fake world. World frame, m, rad, m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.cspace import Boxes
from esovg_drive.geometry import FloatArray

LaneIndex = tuple[str, str, int]
"""A lane of the road network: ``(from node, to node, lane id)``."""


@dataclass(frozen=True)
class PlanningScene:
    """What the sensors and the map give at one step.

    ``others`` holds every other vehicle and static object (speed 0) as boxes;
    ``drivable`` is the whole road surface (not shrunk); ``ego_lane`` is the ego's lane
    along its route and ``route`` the node list it follows; ``keep_out`` the surface of the
    lanes the map says the ego keeps off (running against its route beside it), if any;
    ``junction`` the surface of the lanes that cross or join its route (where others come
    across or into its way), if any.
    """

    ego: Boxes
    others: Boxes
    drivable: Polygon | MultiPolygon
    ego_lane: LaneIndex
    route: tuple[str, ...]
    time_s: float
    keep_out: Polygon | MultiPolygon | None = None
    junction: Polygon | MultiPolygon | None = None


@dataclass(frozen=True)
class Target:
    """A candidate target point Tp: a lane's centre a distance ahead along the route."""

    point: FloatArray
    """``(2,)`` world position, m."""
    lane_index: LaneIndex
    lane_offset: int
    """Lanes to the left (negative) or right (positive) of the ego's lane index."""
    distance_m: float
    """Distance along the route (on the ego's lane) from the ego's projection, m."""
    oncoming: bool = False
    """The lane is shared with traffic the other way (a two-way road's passing lane): the
    map has a lane of the opposite direction on its centre line."""
    lanes_to_route: int = 0
    """Lanes still to change from this one to keep to the route (to reach an exit ramp)."""
    route_room_m: float = math.inf
    """How far along the route from the target the first of those changes is due, m."""


@dataclass(frozen=True)
class ControlLimits:
    """The action's meaning: one step of ``step_s`` seconds, acceleration (m/s^2) and
    steering (rad) ranges that the normalised action ``[-1, 1]`` maps onto."""

    step_s: float
    accel_range: tuple[float, float]
    steering_range: tuple[float, float]


@runtime_checkable
class World(Protocol):
    """The agent's only view of the world (see the module docstring)."""

    def planning_scene(self) -> PlanningScene:
        """The ego, every other vehicle and object, and the road, now."""
        ...

    def targets(self, distance_m: float, lane_offsets: tuple[int, ...]) -> list[Target]:
        """Target points ``distance_m`` ahead along the route, one per lane of
        ``lane_offsets`` (relative to the ego's lane) that exists there."""
        ...

    def lane_path(
        self,
        distance_m: float,
        lane_index: LaneIndex | None = None,
        position: FloatArray | None = None,
        keep_lane: bool = False,
    ) -> FloatArray:
        """``(K, 2)`` centre line ahead along the route, from abreast of ``position`` (the
        ego's by default) on ``lane_index`` (the ego's lane by default). With ``keep_lane``
        the lane is kept where the route's next road starts lanes away from its end (an
        exit ramp across the lanes), instead of a jump across them."""
        ...

    def lane_branches(
        self, position: FloatArray, heading_rad: float, distance_m: float
    ) -> list[FloatArray]:
        """Every way along the road from the lane that a pose is on: ``(K, 2)`` centre
        lines of ``distance_m``, from abreast of ``position``, one per branch where lanes
        fork; empty when no lane holds the pose."""
        ...

    def control_limits(self) -> ControlLimits:
        """The step and the ranges of the action."""
        ...
