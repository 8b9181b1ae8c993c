"""Tracking: rear-axle pure pursuit on the path, never cutting a corner of the road or of an
obstacle. World frame, m, rad."""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from shapely.geometry import LineString

from esovg_drive.control import PurePursuitParams, SteeringCommand, pure_pursuit
from esovg_drive.convex import HalfPlanes, crosses_interior
from esovg_drive.driving.perception import Region
from esovg_drive.driving.settings import TrackingSettings
from esovg_drive.geometry import FloatArray


def pursuit_params(settings: TrackingSettings) -> PurePursuitParams:
    return PurePursuitParams(
        wheelbase_m=settings.wheelbase_m,
        lookahead_gain_s=settings.lookahead_gain_s,
        lookahead_min_m=settings.lookahead_min_m,
    )


def _fixed(params: PurePursuitParams, reach_m: float) -> PurePursuitParams:
    return dataclasses.replace(params, lookahead_gain_s=0.0, lookahead_min_m=reach_m)


def steer(
    centre: FloatArray,
    heading_rad: float,
    speed_mps: float,
    path: FloatArray,
    planes: HalfPlanes,
    region: Region | None,
    settings: TrackingSettings,
) -> SteeringCommand:
    """Pure pursuit on ``path``. Where the chord to the look-ahead point would leave the
    region (on the inside of a curve, which shortest paths hug), the look-ahead shrinks by
    ``lookahead_shrink`` down to ``lookahead_floor_m`` until it stays inside. Where it would
    cut through an obstacle (around a corner of the path), the next path vertex is aimed at
    instead: its chord is a path segment, and so free."""
    params = pursuit_params(settings)
    command = pure_pursuit(centre, heading_rad, speed_mps, path, params)
    if len(path) < 2:
        return command
    if region is not None:
        # From the ego, or where the path re-enters the region when the ego is outside.
        inside = shapely.intersects_xy(region, centre[0], centre[1])
        anchor = centre if inside else path[1]
        reach = command.lookahead_m
        floor = settings.lookahead_floor_m
        while reach > floor and not region.covers(LineString([anchor, command.lookahead_point])):
            reach = max(settings.lookahead_shrink * reach, floor)
            command = pure_pursuit(centre, heading_rad, speed_mps, path, _fixed(params, reach))
    if len(path) < 3 or len(planes) == 0:
        return command
    if not crosses_interior(planes, centre, command.lookahead_point).any():
        return command
    gaps = np.hypot(*(path[1:] - centre).T)
    k = 1 + int(np.argmax(gaps >= 1.0)) if (gaps >= 1.0).any() else len(path) - 1
    rear = centre - 0.5 * params.wheelbase_m * np.array([np.cos(heading_rad), np.sin(heading_rad)])
    reach = max(float(np.hypot(*(path[k] - rear))), 1.0)
    return pure_pursuit(centre, heading_rad, speed_mps, path[k - 1 :], _fixed(params, reach))
