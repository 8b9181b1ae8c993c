"""Gymnasium environments on highway-env scenarios, made for replanning agents.

Shared by all three: the ego is a plain kinematic vehicle driven by continuous
``[acceleration, steering]`` actions at the simulation frequency (15 Hz), so an agent
replans every simulation step; collisions and leaving the road end an episode; and
:meth:`planning_scene` gives, in the world frame, what a planner needs.

Description
-----------
``esovg_drive/Highway-v0`` (multi-lane straight highway, highway-env's ``highway-v0``),
``esovg_drive/Merge-v0`` (highway with a merging ramp, ``merge-v0``) and
``esovg_drive/Roundabout-v0`` (curved lanes, ``roundabout-v0``), with highway-env's IDM
and MOBIL traffic.

Action Space
------------
``Box(-1, 1, (2,), float32)``: ``[acceleration, steering]``, mapped to
``[-5, 5]`` m/s² and ``[-pi/4, pi/4]`` rad (highway-env's ``ContinuousAction``). The ego is
highway-env's kinematic bicycle referenced to its box centre (wheelbase 5 m).

Observation Space
-----------------
highway-env's default ``Kinematics`` observation of each scenario (``Box(-inf, inf,
(V, F), float32)``: the ego and the nearest vehicles, one row each).

Rewards
-------
Each scenario's own highway-env reward (speed, lane and collision terms), computed without
the discrete-action lane-change term, which a continuous action does not have.

Episode End
-----------
Terminated on a collision, or when the ego's footprint leaves the road surface (the lanes,
with the inner corners of junctions flared) by more than ``offroad_tolerance_m`` (config),
or for ``Merge`` past the merge zone (x > 370 m).
Truncated after ``duration`` seconds (highway 40 s, merge 20 s, roundabout 11 s; config).

Version History
---------------
v0: first version (highway-env 1.12). The ego's lane (``planning_scene().ego_lane``, and
so ``targets`` and ``lane_path``) keeps to the route where a roundabout's exit leaves the
ring (before, it took the ring straight on there, and the route was lost); the dynamics,
observations and rewards are unchanged, so the id stays v0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from highway_env.envs.highway_env import HighwayEnv
from highway_env.envs.merge_env import MergeEnv
from highway_env.envs.roundabout_env import RoundaboutEnv
from highway_env.road.lane import StraightLane
from highway_env.vehicle.controller import ControlledVehicle
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.cspace import Boxes
from esovg_drive.sim.road import (
    LaneIndex,
    Target,
    drivable_area,
    junction_flares,
    lane_centerline,
    route_lane_index,
    route_targets,
)

#: Config keys this package adds to highway-env's.
EXTRA_CONFIG = {
    "offroad_tolerance_m": 0.05,  # footprint may stick out of the road by this much
    "route": [],  # network nodes the ego follows (targets and lane keeping)
}


@dataclass(frozen=True)
class PlanningScene:
    """What a planner needs at one step, in the world frame (m, rad, m/s).

    ``others`` holds every other vehicle and static object (speed 0). ``drivable`` is the
    whole road surface (not shrunk); ``ego_lane`` is the ego's lane index in the road
    network along its route (:meth:`ego_lane_index`) and ``route`` the node list it follows.
    """

    ego: Boxes
    others: Boxes
    drivable: Polygon | MultiPolygon
    ego_lane: LaneIndex
    route: tuple[str, ...]
    time_s: float


class _ReplanningMixin:
    """Behaviour shared by the three environments (see the module docstring)."""

    config: dict[str, Any]
    road: Any
    vehicle: Any
    time: float
    steps: int

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config: dict[str, Any] = super().default_config()  # type: ignore[misc]
        config.update(
            {
                "action": {
                    "type": "ContinuousAction",
                    "speed_range": [0.0, 40.0],
                },
                "simulation_frequency": 15,
                "policy_frequency": 15,
                "offroad_terminal": True,
            }
        )
        config.update(EXTRA_CONFIG)
        return config

    # -- the road, cached per episode ------------------------------------------------------
    def _reset(self) -> None:
        super()._reset()  # type: ignore[misc]
        self._drivable = drivable_area(self.road.network)
        shapely.prepare(self._drivable)
        flares = junction_flares(self.road.network)
        self._road_surface = (
            shapely.union_all([self._drivable, *flares]) if flares else self._drivable
        )
        shapely.prepare(self._road_surface)

    @property
    def drivable(self) -> Polygon | MultiPolygon:
        """The lanes' surface of the current episode (world frame): where to plan."""
        return self._drivable

    @property
    def road_surface(self) -> Polygon | MultiPolygon:
        """The lanes' surface with the junctions' inner corners flared
        (:func:`~esovg_drive.sim.road.junction_flares`): what the ego may not leave."""
        return self._road_surface

    def ego_offroad(self) -> bool:
        """Whether the ego's footprint leaves the road surface (beyond the tolerance)."""
        footprint = Polygon(self.vehicle.polygon()[:-1])
        tol = float(self.config["offroad_tolerance_m"])
        shrunk = footprint.buffer(-tol, join_style="mitre") if tol > 0 else footprint
        return not bool(self._road_surface.covers(shrunk))

    # -- what a planner needs ----------------------------------------------------------------
    def _others(self) -> list[Any]:
        """Every other vehicle, then every static object (the rows of the scene's ``others``)."""
        ego = self.vehicle
        return [v for v in self.road.vehicles if v is not ego] + list(self.road.objects)

    def planning_scene(self) -> PlanningScene:
        """The ego, every other vehicle and object, and the road, now."""
        others = self._others()
        if others:
            state = np.array(
                [
                    [o.position[0], o.position[1], o.heading, o.speed, o.LENGTH, o.WIDTH]
                    for o in others
                ],
                dtype=float,
            )
        else:
            state = np.zeros((0, 6))
        boxes = Boxes(state[:, :2], state[:, 2], state[:, 4], state[:, 5], state[:, 3])
        ego = self.vehicle
        ego_box = Boxes(
            np.array([ego.position], dtype=float),
            np.array([ego.heading], dtype=float),
            np.array([ego.LENGTH], dtype=float),
            np.array([ego.WIDTH], dtype=float),
            np.array([ego.speed], dtype=float),
        )
        return PlanningScene(
            ego=ego_box,
            others=boxes,
            drivable=self._drivable,
            ego_lane=self.ego_lane_index(),
            route=tuple(self.config["route"]),
            time_s=float(self.time),
        )

    def forecast(self, indices: Any, times_s: Any) -> np.ndarray:
        """``(M, T, 3)`` predicted ``x, y, heading`` of ``planning_scene().others[indices]``
        at ``times_s`` from now (world frame, m, rad).

        Vehicles that follow lanes (highway-env's ``ControlledVehicle``, IDM vehicles
        included) keep their speed along their route (its ``predict_trajectory_constant_speed``,
        which follows curved lanes); other vehicles keep their velocity; static objects stay
        where they are.
        """
        others = self._others()
        times = np.asarray(times_s, dtype=float)
        out = np.zeros((len(indices), len(times), 3))
        for row, k in enumerate(np.asarray(indices, dtype=int).tolist()):
            o = others[k]
            lane = getattr(o, "lane", None)
            if isinstance(o, ControlledVehicle) and type(lane) is StraightLane and not o.route:
                # What highway-env's prediction computes for a vehicle with no route (it
                # follows its current lane, extended past its end), as one array operation.
                s0 = lane.local_coordinates(o.position)[0]
                arc = s0 + o.speed * times
                out[row, :, :2] = lane.start + arc[:, None] * lane.direction
                out[row, :, 2] = lane.heading
            elif isinstance(o, ControlledVehicle) and lane is not None:
                try:
                    positions, headings = o.predict_trajectory_constant_speed(times)
                except (IndexError, KeyError):
                    # highway-env 1.12 can pick a lane id the next road lacks: follow the
                    # current lane (its geometry continues past its end) instead.
                    s0 = float(lane.local_coordinates(o.position)[0])
                    arc = s0 + float(o.speed) * times
                    positions = [lane.position(float(a), 0.0) for a in arc]
                    headings = [lane.heading_at(float(a)) for a in arc]
                out[row, :, :2] = np.asarray(positions, dtype=float)
                out[row, :, 2] = np.asarray(headings, dtype=float)
            else:
                speed = float(getattr(o, "speed", 0.0))
                direction = np.array([np.cos(o.heading), np.sin(o.heading)])
                out[row, :, :2] = np.asarray(o.position, dtype=float) + np.outer(
                    times * speed, direction
                )
                out[row, :, 2] = float(o.heading)
        return out

    def ego_lane_index(self) -> LaneIndex:
        """The ego's lane along its route (:func:`~esovg_drive.sim.road.route_lane_index`):
        highway-env's nearest lane, unless that leaves the route where a lane on it holds
        the ego (at a roundabout's exit)."""
        ego = self.vehicle
        route = tuple(self.config["route"])
        key = (
            *(float(c) for c in ego.position), float(ego.heading), tuple(ego.lane_index),
            route, id(self.road),
        )  # fmt: skip
        cached = getattr(self, "_ego_lane", None)
        if cached is None or cached[0] != key:  # asked several times per step
            index = route_lane_index(
                self.road.network,
                key[3],  # type: ignore[arg-type]
                np.asarray(ego.position, dtype=float),
                key[2],
                route,
            )
            self._ego_lane = cached = (key, index)
        return cached[1]  # type: ignore[no-any-return]

    def targets(
        self, distance_m: float, lane_offsets: tuple[int, ...] = (-1, 0, 1)
    ) -> list[Target]:
        """Candidate target points ``distance_m`` ahead along the route, one per nearby lane."""
        return route_targets(
            self.road.network,
            self.ego_lane_index(),
            np.asarray(self.vehicle.position, dtype=float),
            distance_m,
            route=self.config["route"],
            lane_offsets=lane_offsets,
        )

    def lane_path(
        self, distance_m: float, lane_index: LaneIndex | None = None, position: Any = None
    ) -> np.ndarray:
        """``(K, 2)`` centre line ahead along the route, from abreast of ``position`` (the
        ego's by default) on ``lane_index`` (the ego's lane by default)."""
        return lane_centerline(
            self.road.network,
            lane_index or self.ego_lane_index(),
            np.asarray(self.vehicle.position if position is None else position, dtype=float),
            distance_m,
            route=self.config["route"],
        )

    # -- episode end and info ----------------------------------------------------------------
    def _is_terminated(self) -> bool:
        return bool(super()._is_terminated()) or (  # type: ignore[misc]
            bool(self.config["offroad_terminal"]) and self.ego_offroad()
        )

    def _is_truncated(self) -> bool:
        # Count steps: summing 1/15 s thirty times gives 1.9999999999999996 s, so highway-env's
        # ``time >= duration`` ends a step late.
        steps = round(float(self.config["duration"]) * float(self.config["policy_frequency"]))
        return bool(self.steps >= steps)

    def _info(self, obs: Any, action: Any = None) -> dict[str, Any]:
        info: dict[str, Any] = super()._info(obs, action)  # type: ignore[misc]
        info["offroad"] = self.ego_offroad()
        return info

    def _rewards(self, action: Any) -> dict[str, float]:
        # The scenarios' lane-change term compares the action with discrete indices.
        return super()._rewards(None)  # type: ignore[misc]


class EsovgHighwayEnv(_ReplanningMixin, HighwayEnv):
    """``esovg_drive/Highway-v0``: highway-env's multi-lane highway (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update({"vehicles_count": 50, "duration": 40})
        return config


class EsovgMergeEnv(_ReplanningMixin, MergeEnv):
    """``esovg_drive/Merge-v0``: highway-env's merge, with a time limit (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update({"duration": 20, "route": ["a", "b", "c", "d"]})
        return config


class EsovgRoundaboutEnv(_ReplanningMixin, RoundaboutEnv):
    """``esovg_drive/Roundabout-v0``: highway-env's roundabout, exit north (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {"duration": 11, "route": ["ser", "ses", "se", "ex", "ee", "nx", "nxs", "nxr"]}
        )
        return config
