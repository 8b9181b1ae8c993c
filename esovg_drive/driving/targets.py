"""Targets: where each plan goes, the centre of a route lane ahead, and what reaching it costs.

The candidates are the ego's lane and up to ``max_lane_offset`` lanes to either side,
``horizon_m`` ahead along the route. Each target is pulled back to ``clearance_m`` short of
the first obstacle on its lane's centre line, so that a target never lies beyond a vehicle
in its lane. A lane the map shares with oncoming traffic (a two-way road's passing lane) is
a candidate only while no vehicle coming the other way would meet the ego on it within
``oncoming_horizon_s``. The cost of a path to a target is its length, plus
``lane_change_cost_m`` per lane changed, plus ``oncoming_cost_m`` in a shared lane, plus
``route_lane_cost_m`` per lane still to change to keep to the route (to an exit ramp; more
once the road left runs short, see :func:`charge`), plus twice the distance the target falls
short of ``horizon_m`` (the way still to go, and back).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import shapely

from esovg_drive.convex import HalfPlanes, contains, first_contact, point_along, polyline_length
from esovg_drive.driving.perception import Region
from esovg_drive.driving.prediction import Obstacles
from esovg_drive.driving.settings import TargetSettings
from esovg_drive.driving.world import Target, World
from esovg_drive.geometry import FloatArray


def lane_offsets(max_offset: int) -> tuple[int, ...]:
    """Candidate lanes, in the order they are planned: the ego's, then left before right,
    nearer before farther."""
    return (0, *(k for d in range(1, max_offset + 1) for k in (-d, d)))


@dataclass(frozen=True)
class Candidate:
    """A lane to plan to: its target ``horizon_m`` ahead and its centre line from abreast
    of the ego to there (``None`` where the lane does not exist abreast of the ego)."""

    far: Target
    ahead: FloatArray | None

    @property
    def lane_offset(self) -> int:
        return self.far.lane_offset

    def reach_bound(self, start: FloatArray) -> float:
        """A lower bound of the length of any path from ``start`` to this lane's target,
        wherever it is pulled back to: it lies on ``ahead`` at the free distance ``f``, so
        ``|p - start| >= |far - start| - |far - ahead[-1]| - (h - f)``, and the shortfall
        charge ``2 (h - f)`` of :func:`cost` more than makes up for the last term."""
        reach = float(np.hypot(*(self.far.point - start)))
        if self.ahead is not None:
            reach -= float(np.hypot(*(self.far.point - self.ahead[-1])))
        return reach


def candidates(world: World, start: FloatArray, settings: TargetSettings) -> Iterator[Candidate]:
    """The candidate lanes, the ego's first; the side lanes' centre lines are looked up
    only when asked for (most steps end with the ego's lane)."""
    h = settings.horizon_m
    offsets = lane_offsets(settings.max_lane_offset)
    far = {t.lane_offset: t for t in world.targets(h, offsets)}
    near: dict[int, Target] | None = None  # the lanes' points abreast of the ego
    for k in sorted(far, key=lambda k: (abs(k), k)):
        ahead = None
        if k == 0:
            ahead = np.vstack([start, world.lane_path(h)[1:]])  # the ego's lane starts at it
        else:
            if near is None:
                near = {t.lane_offset: t for t in world.targets(0.0, offsets)}
            if k in near:
                ahead = world.lane_path(h, near[k].lane_index, near[k].point)
        yield Candidate(far[k], ahead)


def cost(length_m: float, target: Target, settings: TargetSettings) -> float:
    """The cost of a path of ``length_m`` to ``target`` (see the module docstring)."""
    shortfall = max(0.0, settings.horizon_m - float(target.distance_m))
    return length_m + charge(target, settings) + 2 * shortfall


def least_charge(target: Target, settings: TargetSettings) -> float:
    """A lower bound of :func:`charge` for any target of ``target``'s lane, wherever it is
    pulled back to (nearer, it may have more room and no shared stretch): lanes changed and
    lanes still to change to keep to the route, without the urgent or the shared charge."""
    lanes = settings.lane_change_cost_m * abs(target.lane_offset)
    return lanes + settings.route_lane_cost_m * target.lanes_to_route


def charge(target: Target, settings: TargetSettings) -> float:
    """What a target costs beyond the path's length and its shortfall: lanes changed, a
    lane shared with oncoming traffic, and lanes still to change to keep to the route,
    charged ``2 horizon_m`` more each (more than any shortfall) once they need more than
    ``route_change_m`` of road each, beyond what is left before the first of them is due
    (conservative when later ones are due farther on)."""
    shared = settings.oncoming_cost_m if target.oncoming else 0.0
    to_go = target.lanes_to_route
    urgent = to_go * settings.route_change_m > target.route_room_m
    extra = 2.0 * settings.horizon_m * to_go if urgent else 0.0
    return least_charge(target, settings) + shared + extra


def pull_back(
    world: World,
    candidate: Candidate,
    obstacles: Obstacles,
    region: Region | None,
    settings: TargetSettings,
) -> Target | None:
    """The target in a candidate lane, or ``None`` when the lane is no candidate.

    A lane whose free stretch is shorter than ``min_horizon_m`` is none, nor is a target off
    the region or inside an obstacle, nor a lane shared with oncoming traffic that one of
    the ``obstacles.oncoming`` polygons meets (made only for such a lane). In the ego's own
    lane a vehicle that is on the lane now (its ``present`` polygon meets it too) is a
    leader to follow however close (``min_free_m``); one that only comes into the lane
    (entering a roundabout, merging) still needs ``min_horizon_m``, so that the ego brakes
    for it in time.
    """
    far, ahead = candidate.far, candidate.ahead
    planes, present = obstacles.planes, obstacles.present
    if far.oncoming and _meets(obstacles.oncoming, ahead, far.point):
        return None
    target = far
    if ahead is not None and len(planes):
        contact = first_contact(planes, ahead)
        j = int(np.argmin(contact))
        first = float(contact[j])
        if first < math.inf:
            free = first - settings.clearance_m
            least = settings.min_horizon_m
            if (
                far.lane_offset == 0
                and first_contact(present.subset(np.array([j])), ahead)[0] < math.inf
            ):
                least = settings.min_free_m  # a leader: the speed stage keeps the gap
            if free < least:
                return None
            if free < polyline_length(ahead):
                # The point of the centre line itself (distances along the route and along
                # the sampled line differ on curves and across lane joins).
                pulled = world.targets(free, (far.lane_offset,))
                if not pulled:
                    return None
                target = dataclasses.replace(
                    pulled[0], point=point_along(ahead, free), lane_offset=far.lane_offset,
                    distance_m=free,
                )  # fmt: skip
    if target.oncoming and not far.oncoming and _meets(obstacles.oncoming, ahead, target.point):
        return None  # pulled back onto a shared lane
    x, y = float(target.point[0]), float(target.point[1])
    if region is not None and not shapely.intersects_xy(region, x, y):
        return None
    if len(planes) and contains(planes, target.point).any():
        return None
    return target


def _meets(polygons: HalfPlanes, line: FloatArray | None, point: FloatArray) -> bool:
    """Whether any of ``polygons`` meets the centre line ``line`` (or holds ``point`` where
    there is no line)."""
    if len(polygons) == 0:
        return False
    if line is None or len(line) < 2:
        return bool(contains(polygons, point).any())
    return bool(np.isfinite(first_contact(polygons, line)).any())


def keep_lane_path(world: World, distance_m: float) -> FloatArray:
    """The centre line to keep to when no target has a path: the ego's lane ahead or, where
    the map shares that lane with oncoming traffic, the nearest lane beside it that it does
    not (braking in a passing lane would wait there for what comes). The lane is kept:
    where the route leaves by a ramp lanes away, the path goes straight on, not across."""
    here = world.targets(0.0, (0, -1, 1))
    if any(t.lane_offset == 0 and t.oncoming for t in here):
        for t in sorted(here, key=lambda t: (abs(t.lane_offset), t.lane_offset)):
            if not t.oncoming:
                return world.lane_path(distance_m, t.lane_index, t.point, keep_lane=True)
    return world.lane_path(distance_m, keep_lane=True)
