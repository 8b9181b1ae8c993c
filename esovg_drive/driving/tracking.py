"""Tracking: rear-axle pure pursuit on the path, never cutting a corner of the road or of an
obstacle. World frame, m, rad."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely
from shapely.geometry import LineString

from esovg_drive.control import PurePursuitParams, SteeringCommand, pure_pursuit
from esovg_drive.convex import HalfPlanes, crosses_interior
from esovg_drive.driving.perception import Region
from esovg_drive.driving.settings import TrackingSettings
from esovg_drive.geometry import FloatArray


def pursuit_params(settings: TrackingSettings) -> PurePursuitParams:
    """The pure-pursuit parameters of ``settings``."""
    return PurePursuitParams(
        wheelbase_m=settings.wheelbase_m,
        lookahead_gain_s=settings.lookahead_gain_s,
        lookahead_min_m=settings.lookahead_min_m,
    )


def _fixed(params: PurePursuitParams, reach_m: float) -> PurePursuitParams:
    """``params`` with a look-ahead of ``reach_m`` whatever the speed."""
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


def yaw_rate(speed_mps: float, steering_rad: float, wheelbase_m: float) -> float:
    """Yaw rate (rad/s) of highway-env's kinematic bicycle, referenced to the box centre:
    ``v sin(beta) / (L / 2)`` with slip angle ``beta = atan(tan(delta) / 2)``."""
    beta = math.atan(0.5 * math.tan(steering_rad))
    return speed_mps * math.sin(beta) / (0.5 * wheelbase_m)


def hold_lateral(
    command: SteeringCommand, speed_mps: float, max_lateral_mps2: float, wheelbase_m: float
) -> tuple[SteeringCommand, float]:
    """The command with its steering held so that speed times yaw rate (the lateral
    acceleration as measured) stays within ``max_lateral_mps2`` at ``speed_mps``, and the
    speed (m/s) at which the command as asked would meet the limit (``inf`` when it does
    already): the speed stage slows down to it, so the hold lasts a few steps at most."""
    delta = command.steering_rad
    lateral = abs(speed_mps * yaw_rate(speed_mps, delta, wheelbase_m))
    if lateral <= max_lateral_mps2 or speed_mps <= 0:
        return command, math.inf
    lever = 0.5 * wheelbase_m * max_lateral_mps2
    beta = math.asin(min(1.0, lever / speed_mps**2))
    held = math.copysign(math.atan(2.0 * math.tan(beta)), delta)
    beta_asked = abs(math.atan(0.5 * math.tan(delta)))
    return dataclasses.replace(command, steering_rad=held), math.sqrt(lever / math.sin(beta_asked))
