"""Prediction: where the other vehicles will be, from what sensors and the map give.

Two forecasts, world frame (m, rad, s):

- *Swept footprints* for planning: each vehicle's C-space polygon swept along its velocity
  relative to the ego over ``sweep_horizon_s`` (:func:`footprints`).
- *Lane forecasts* for yielding: a vehicle keeps its speed along the lane it is on and,
  where the lane forks (a roundabout's exits, a merge), along every branch it could take
  (:func:`along_lanes`). Only pose, speed and the road map are used: no vehicle's route.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Polygon

from esovg_drive.convex import HalfPlanes, contains
from esovg_drive.cspace import (
    Boxes,
    CSpaceObstacles,
    cspace_obstacles,
    padded_planes,
    polygons_from_vertices,
    stack_rows,
    turned_ego,
)
from esovg_drive.driving.perception import Percept, heading_difference
from esovg_drive.driving.settings import PerceptionSettings, PredictionSettings
from esovg_drive.driving.world import World
from esovg_drive.geometry import FloatArray, IntArray


@dataclass(frozen=True)
class Obstacles:
    """The C-space obstacles of the nearby vehicles, row for row."""

    polygons: list[Polygon]
    """What the plan avoids: swept footprints, or the present ones (see :func:`footprints`)."""
    planes: HalfPlanes
    """The same polygons as half-planes."""
    present: HalfPlanes
    """Present footprints (what the leader search meets)."""
    present_rings: FloatArray
    """``(N, V, 2)`` the present footprints' vertex rings."""
    oncoming_of: Callable[[], HalfPlanes] | None = None
    """Makes :attr:`oncoming` when first asked (most roads have no lane to check)."""
    moving: NDArray[np.bool_] | None = None
    """Row for row, whether the vehicle moves (``None``: not known, none taken as moving)."""

    @functools.cached_property
    def oncoming(self) -> HalfPlanes:
        """Vehicles in sensor range coming the other way, swept over ``oncoming_horizon_s``
        (not row for row: what a lane shared with oncoming traffic is checked against)."""
        return _no_planes() if self.oncoming_of is None else self.oncoming_of()

    def moving_present(self) -> HalfPlanes:
        """The present footprints of the moving vehicles."""
        if self.moving is None:
            return self.present.subset(np.zeros(len(self.present), dtype=bool))
        return self.present.subset(self.moving)

    def without(self, keep: np.ndarray) -> Obstacles:
        """Only the rows where ``keep`` is true."""
        polygons = [p for p, k in zip(self.polygons, keep.tolist(), strict=True) if k]
        return Obstacles(
            polygons,
            self.planes.subset(keep),
            self.present.subset(keep),
            self.present_rings[keep],
            lambda: self.oncoming,
            None if self.moving is None else self.moving[keep],
        )


def _no_planes() -> HalfPlanes:
    return HalfPlanes(np.zeros((0, 4, 2)), np.zeros((0, 4)))


def oncoming(
    percept: Percept, perception: PerceptionSettings, prediction: PredictionSettings
) -> HalfPlanes:
    """The C-space polygons of the moving vehicles in sensor range heading more than ``180 -
    unswept_angle_deg`` off the ego's, swept along their velocity relative to the ego over
    ``oncoming_horizon_s``: where the ego would meet them if it kept to their lane."""
    seen = percept.in_range
    if len(seen) == 0 or prediction.oncoming_horizon_s <= 0:
        return _no_planes()
    turn = heading_difference(seen.heading, float(percept.ego.heading[0]))
    coming = np.flatnonzero(
        (turn > math.radians(180.0 - prediction.unswept_angle_deg))
        & (seen.speed > prediction.standing_speed_mps)
    )
    if len(coming) == 0:
        return _no_planes()
    swept = cspace_obstacles(
        seen.subset(coming),
        percept.ego,
        perception.safety_margin_m,
        prediction.oncoming_horizon_s,
        perception.footprint,
        perception.aligned_excess_m,
    )
    return swept.swept


def _cspace(
    percept: Percept, perception: PerceptionSettings, prediction: PredictionSettings
) -> CSpaceObstacles:
    """The C-space obstacles of the nearby vehicles; standing ones hold the ego turned by
    up to ``standing_heading_slack_deg`` (it steers round them at close range, where the
    C-space of its present heading is too tight)."""
    nearby, ego = percept.nearby, percept.ego
    args = (
        perception.safety_margin_m,
        prediction.sweep_horizon_s,
        perception.footprint,
        perception.aligned_excess_m,
    )
    slack = math.radians(prediction.standing_heading_slack_deg)
    standing = np.flatnonzero(nearby.speed <= prediction.standing_speed_mps)
    if slack == 0 or len(standing) == 0:
        return cspace_obstacles(nearby, ego, *args)
    turned_ego_box = turned_ego(ego, slack, perception.safety_margin_m)
    turned = cspace_obstacles(nearby.subset(standing), turned_ego_box, *args)
    if len(standing) == len(nearby):
        return turned
    moving = np.flatnonzero(nearby.speed > prediction.standing_speed_mps)
    parts = [(standing, turned), (moving, cspace_obstacles(nearby.subset(moving), ego, *args))]
    return stack_rows(parts, len(nearby))


def footprints(
    percept: Percept, perception: PerceptionSettings, prediction: PredictionSettings
) -> Obstacles:
    """Swept C-space obstacles, except where sweeping misleads: a swept polygon that covers
    the ego's centre, and a vehicle crossing the ego's way (heading more than
    ``unswept_angle_deg`` off), keep their present polygon (the yield forecasts those
    along their lanes; a straight sweep across a curve would wall off the road)."""
    nearby = percept.nearby
    horizon = prediction.sweep_horizon_s
    obstacles = _cspace(percept, perception, prediction)
    now = obstacles.present
    check = perception.footprint != "aligned"  # closed-form aligned rings are simple
    coming = functools.partial(oncoming, percept, perception, prediction)
    moving = np.asarray(nearby.speed > prediction.standing_speed_mps, dtype=bool)
    if len(nearby) == 0 or horizon <= 0:
        rings = obstacles.present_rings
        return Obstacles(polygons_from_vertices(rings, check), now, now, rings, coming, moving)
    planes = obstacles.swept
    crossing = percept.turn_rad > math.radians(prediction.unswept_angle_deg)
    covers = np.flatnonzero(contains(planes, percept.centre)[:, 0] | crossing)
    polygons = polygons_from_vertices(obstacles.swept_rings, check)
    if len(covers):
        back = polygons_from_vertices(obstacles.present_rings[covers], check)
        for k, polygon in zip(covers.tolist(), back, strict=True):
            polygons[k] = polygon
        # The present half-planes, padded with constraints every point meets.
        back_planes = padded_planes(now.subset(covers), planes.offset.shape[1])
        normal, offset = planes.normal.copy(), planes.offset.copy()
        normal[covers], offset[covers] = back_planes.normal, back_planes.offset
        planes = HalfPlanes(normal, offset)
    return Obstacles(polygons, planes, now, obstacles.present_rings, coming, moving)


def forecast_times(settings: PredictionSettings) -> FloatArray:
    """The forecast instants: ``lane_steps`` evenly spaced up to ``lane_horizon_s``."""
    return np.arange(1, settings.lane_steps + 1) * (settings.lane_horizon_s / settings.lane_steps)


def along_polyline(polyline: FloatArray, arc_m: FloatArray) -> FloatArray:
    """``(T, 3)`` poses ``x, y, heading`` at distances ``arc_m`` along ``polyline``; past
    its end the last segment goes straight on. A polyline of one point stays there."""
    segment = polyline[1:] - polyline[:-1]
    length = np.hypot(segment[:, 0], segment[:, 1])
    keep = length > 0
    out = np.empty((len(arc_m), 3))
    if not keep.any():
        out[:, :2] = polyline[0]
        out[:, 2] = 0.0
        return out
    start, segment, length = polyline[:-1][keep], segment[keep], length[keep]
    cumulative = np.concatenate([[0.0], np.cumsum(length)])
    k = np.clip(np.searchsorted(cumulative, arc_m, side="right") - 1, 0, len(length) - 1)
    along = (arc_m - cumulative[k]) / length[k]
    out[:, :2] = start[k] + along[:, None] * segment[k]
    out[:, 2] = np.arctan2(segment[k, 1], segment[k, 0])
    return out


def along_lanes(world: World, boxes: Boxes, times_s: FloatArray) -> tuple[FloatArray, IntArray]:
    """Lane forecasts of ``boxes`` at ``times_s``: ``(R, T, 3)`` poses, one row per branch,
    and the box each row belongs to. A box on no lane (or standing) keeps its velocity
    (one row)."""
    rows: list[FloatArray] = []
    owner: list[int] = []
    for k in range(len(boxes)):
        speed = max(float(boxes.speed[k]), 0.0)
        arc = speed * times_s
        branches = (
            world.lane_branches(boxes.center[k], float(boxes.heading[k]), float(arc[-1]) + 1.0)
            if speed > 0
            else []
        )
        for branch in branches:
            rows.append(along_polyline(branch, arc))
            owner.append(k)
        if not branches:
            direction = np.array([math.cos(boxes.heading[k]), math.sin(boxes.heading[k])])
            pose = np.empty((len(times_s), 3))
            pose[:, :2] = boxes.center[k] + arc[:, None] * direction
            pose[:, 2] = float(boxes.heading[k])
            rows.append(pose)
            owner.append(k)
    if not rows:
        return np.zeros((0, len(times_s), 3)), np.zeros(0, np.intp)
    return np.stack(rows), np.asarray(owner, dtype=np.intp)
