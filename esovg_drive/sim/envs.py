"""Gymnasium environments on highway-env scenarios, made for replanning agents.

Shared by all three (and by the five of :mod:`esovg_drive.sim.scenarios`: intersection,
exit, racetrack, two-way, u-turn): the ego is a plain kinematic vehicle driven by continuous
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
Terminated on a collision, when the ego's footprint leaves the road surface (the lanes,
with the inner corners of junctions flared) by more than ``offroad_tolerance_m`` (config),
or when the ego reaches its goal (:meth:`goal_reached`), which is a success
(``info["success"]``, set on every step: the goal reached without a collision or leaving
the road). The goals, by the ego's centre (config):

* ``Highway``: 500 m along the road from where the ego starts (``goal_distance_m``; along
  its start lane, i.e. the x axis of the straight highway);
* ``Merge``: past the merge zone, 60 m along the road ``c -> d`` that follows it, i.e.
  x > 370 m where highway-env's ``merge-v0`` ends (``goal_on_last_edge_m``);
* ``Roundabout``: out of the roundabout by its exit, on the exit road ``nxs -> nxr`` past
  the exit's S-bend, the last edge of ``route`` (``goal_on_last_edge_m = 0``).

Truncated after ``duration`` seconds (highway 40 s, merge 20 s, roundabout 20 s; config).
``other_vehicles = False`` (config) removes every other vehicle after reset: the ego alone.
``info["traffic_crashed"]`` counts the other vehicles that have crashed so far (into each
other, mostly: highway-env's traffic does on the roundabout), for judging episodes whose
route such a pile blocks; ``info["overtakes"]`` the vehicles going the ego's way that it
passed, ``info["oncoming_passed"]`` those coming the other way that went by it and
``info["oncoming_gap_m"]`` the least side gap between the two boxes when one did
(:class:`~esovg_drive.sim.passing.PassCounter`); the agent reads no ``info``.

Version History
---------------
v0: first version (highway-env 1.12). The ego's lane (``planning_scene().ego_lane``, and
so ``targets`` and ``lane_path``) keeps to the route where a roundabout's exit leaves the
ring (before, it took the ring straight on there, and the route was lost); the dynamics,
observations and rewards are unchanged, so the id stays v0. Goals added: an episode also
ends, as a success, at its goal (``merge-v0``'s x > 370 m end became the merge's goal), and
the roundabout's ``duration`` is 20 s (highway-env's 11 s before).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from highway_env.envs.highway_env import HighwayEnv
from highway_env.envs.merge_env import MergeEnv
from highway_env.envs.roundabout_env import RoundaboutEnv
from shapely.geometry import MultiPolygon, Polygon

from esovg_drive.cspace import Boxes
from esovg_drive.driving.world import ControlLimits, PlanningScene
from esovg_drive.sim.junctions import junction_area
from esovg_drive.sim.keep_out import keep_out_area
from esovg_drive.sim.passing import PassCounter
from esovg_drive.sim.road import (
    LaneIndex,
    Target,
    drivable_area,
    junction_flares,
    lane_branches,
    lane_centerline,
    route_lane_index,
    route_targets,
)

#: Config keys this package adds to highway-env's.
EXTRA_CONFIG = {
    "offroad_tolerance_m": 0.05,  # footprint may stick out of the road by this much
    "route": [],  # network nodes the ego follows (targets and lane keeping)
    # The goal (at most one of the two; None: none): the ego's centre this far along the road
    # from its start (m, along its start lane), or this far along the last edge of `route`
    # (m, on one of that edge's lanes). Reaching it ends the episode as a success.
    "goal_distance_m": None,
    "goal_on_last_edge_m": None,
    "other_vehicles": True,  # False: every other vehicle is removed after reset (ego alone)
}


class _ReplanningMixin:
    """Behaviour shared by the environments (see the module docstring)."""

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
        if not self.config["other_vehicles"]:
            self.road.vehicles[:] = [self.vehicle]
        self._check_goal_config()
        lane = self.road.network.get_lane(self.vehicle.lane_index)
        self._goal_start = (lane, float(lane.local_coordinates(self.vehicle.position)[0]))
        self._drivable = drivable_area(self.road.network)
        shapely.prepare(self._drivable)
        flares = junction_flares(self.road.network)
        self._road_surface = (
            shapely.union_all([self._drivable, *flares]) if flares else self._drivable
        )
        shapely.prepare(self._road_surface)
        self._passes = PassCounter()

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

    # -- the goal ------------------------------------------------------------------------------
    def _check_goal_config(self) -> None:
        distance, along = self.config["goal_distance_m"], self.config["goal_on_last_edge_m"]
        if distance is not None and along is not None:
            raise ValueError("goal_distance_m, goal_on_last_edge_m: set at most one of the two")
        route = list(self.config["route"])
        if along is not None and (
            len(route) < 2 or route[-1] not in self.road.network.graph.get(route[-2], {})
        ):
            raise ValueError(
                f"goal_on_last_edge_m: the route must end on an edge of the road, got {route}"
            )

    def goal_reached(self) -> bool:
        """Whether the ego's centre has reached the goal: ``goal_distance_m`` along the road
        from its start, or ``goal_on_last_edge_m`` along the route's last edge (False when
        neither is set).

        Along a lane is its longitudinal coordinate (m; for a straight lane, the distance along
        its direction, so the highway's x axis); on the last edge, the centre must lie within
        one of its lanes' width.
        """
        position = np.asarray(self.vehicle.position, dtype=float)
        distance = self.config["goal_distance_m"]
        if distance is not None:
            start_lane, start_s = self._goal_start
            return bool(start_lane.local_coordinates(position)[0] - start_s >= float(distance))
        along = self.config["goal_on_last_edge_m"]
        if along is None:
            return False
        route = self.config["route"]
        for lane in self.road.network.graph[route[-2]][route[-1]]:
            s, lateral = lane.local_coordinates(position)
            if s >= float(along) and abs(lateral) <= lane.width_at(s) / 2:
                return True
        return False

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
            keep_out=keep_out_area(self.road.network, self.config["route"]),
            junction=junction_area(self.road.network, self.config["route"]),
        )

    def lane_branches(
        self, position: Any, heading_rad: float, distance_m: float
    ) -> list[np.ndarray]:
        """Every way along the road from the lane a pose is on (the map alone:
        :func:`~esovg_drive.sim.road.lane_branches`), ``(K, 2)`` centre lines."""
        return lane_branches(self.road.network, position, heading_rad, distance_m)

    def control_limits(self) -> ControlLimits:
        """How long one action lasts (one policy step) and the continuous action's ranges
        (m/s^2, rad)."""
        action_type = self.action_type  # type: ignore[attr-defined]
        acc = tuple(getattr(action_type, "acceleration_range", (-5.0, 5.0)))
        steer = tuple(getattr(action_type, "steering_range", (-np.pi / 4, np.pi / 4)))
        return ControlLimits(
            step_s=1.0 / float(self.config["policy_frequency"]),
            accel_range=(float(acc[0]), float(acc[1])),
            steering_range=(float(steer[0]), float(steer[1])),
        )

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
                tuple(ego.lane_index),
                np.asarray(ego.position, dtype=float),
                float(ego.heading),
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
        self,
        distance_m: float,
        lane_index: LaneIndex | None = None,
        position: Any = None,
        keep_lane: bool = False,
    ) -> np.ndarray:
        """``(K, 2)`` centre line ahead along the route, from abreast of ``position`` (the
        ego's by default) on ``lane_index`` (the ego's lane by default); with ``keep_lane``,
        straight on where the route's next road starts lanes away (an exit ramp)."""
        return lane_centerline(
            self.road.network,
            lane_index or self.ego_lane_index(),
            np.asarray(self.vehicle.position if position is None else position, dtype=float),
            distance_m,
            route=self.config["route"],
            keep_lane=keep_lane,
        )

    # -- episode end and info ----------------------------------------------------------------
    def _is_terminated(self) -> bool:
        # In place of the scenarios' own ends: highway-env's centre-on-a-lane test (implied by
        # the footprint's) and merge-v0's fixed x > 370 m (now the merge's configured goal).
        return (
            bool(self.vehicle.crashed)
            or (bool(self.config["offroad_terminal"]) and self.ego_offroad())
            or self.goal_reached()
        )

    def _is_truncated(self) -> bool:
        # Count steps: summing 1/15 s thirty times gives 1.9999999999999996 s, so highway-env's
        # ``time >= duration`` ends a step late.
        steps = round(float(self.config["duration"]) * float(self.config["policy_frequency"]))
        return bool(self.steps >= steps)

    def _info(self, obs: Any, action: Any = None) -> dict[str, Any]:
        info: dict[str, Any] = super()._info(obs, action)  # type: ignore[misc]
        info["offroad"] = self.ego_offroad()
        info["success"] = (
            self.goal_reached() and not bool(self.vehicle.crashed) and not info["offroad"]
        )
        # For evaluation only (the agent never reads info): other vehicles that have crashed
        # (into each other; one the ego hit counts too) and stand where they did.
        info["traffic_crashed"] = sum(
            bool(v.crashed) for v in self.road.vehicles if v is not self.vehicle
        )
        passes = getattr(self, "_passes", None)
        if passes is not None:
            passes.update(self.vehicle, (v for v in self.road.vehicles if v is not self.vehicle))
            info["overtakes"] = passes.overtakes
            info["oncoming_passed"] = passes.oncoming_passed
            info["oncoming_gap_m"] = passes.oncoming_gap_m
        return info

    def _rewards(self, action: Any) -> dict[str, float]:
        # The scenarios' lane-change term compares the action with discrete indices.
        return super()._rewards(None)  # type: ignore[misc]


class EsovgHighwayEnv(_ReplanningMixin, HighwayEnv):
    """``esovg_drive/Highway-v0``: highway-env's multi-lane highway (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update({"vehicles_count": 50, "duration": 40, "goal_distance_m": 500.0})
        return config


class EsovgMergeEnv(_ReplanningMixin, MergeEnv):
    """``esovg_drive/Merge-v0``: highway-env's merge, with a time limit (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        # the goal: 60 m along c -> d, at x = 370 m (where highway-env's merge-v0 ends)
        config.update({"duration": 20, "route": ["a", "b", "c", "d"], "goal_on_last_edge_m": 60.0})
        return config


class EsovgRoundaboutEnv(_ReplanningMixin, RoundaboutEnv):
    """``esovg_drive/Roundabout-v0``: highway-env's roundabout, exit north (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                "duration": 20,  # s: the agent's exit takes 11.8 s alone, <= 16.3 s in traffic
                "route": ["ser", "ses", "se", "ex", "ee", "nx", "nxs", "nxr"],
                "goal_on_last_edge_m": 0.0,  # the start of the exit road, past its S-bend
            }
        )
        return config
