"""Five more highway-env scenarios as replanning environments, like those of
:mod:`esovg_drive.sim.envs` (whose module docstring describes what all share).

Description
-----------
* ``esovg_drive/Intersection-v0`` (highway-env's ``intersection-v0``): a four-way crossing of
  two two-lane roads with spawning traffic; the ego, coming from the south, turns left
  across the oncoming traffic from the north and the crossing traffic, with no right of way
  (its left turn has the lowest priority of highway-env's regulation, which only
  highway-env's drivers obey). ``route`` chooses the turn: ``o0 ir0 il1 o1`` left (the
  default), ``o0 ir0 il2 o2`` straight on, ``o0 ir0 il3 o3`` right.
* ``esovg_drive/Exit-v0`` (``exit-v0``): a six-lane highway whose seventh, rightmost lane
  (``1 -> 2``, x 400-500 m) leads to an exit ramp (``2 -> exit``, a 150 m radius curve); the
  ego starts in the leftmost lane and must cross the traffic to leave by the exit.
* ``esovg_drive/Racetrack-v0`` (``racetrack-v0``): a closed two-lane circuit of 5 m lanes
  (348 m a lap along lane 0, 382 m along lane 1) with tight curves (15-25 m
  radius) and slower cars.
* ``esovg_drive/TwoWay-v0`` (``two-way-v0``): a two-lane, two-way road; slower cars ahead in
  the ego's lane and oncoming cars in the other lane, which the ego must borrow to overtake.
* ``esovg_drive/UTurn-v0`` (``u-turn-v0``): a divided road of two lanes each way joined by a
  half circle (20 and 24 m radius); the ego turns back on it past slow cars.

Action Space
------------
As the other envs': ``Box(-1, 1, (2,), float32)``, ``[acceleration, steering]`` at the
simulation frequency (15 Hz), the ego a plain kinematic vehicle.

Observation Space
-----------------
highway-env's observation of each scenario, ``Kinematics`` (intersection: 15 vehicles,
absolute coordinates) or ``ExitObservation`` (exit: ``Kinematics`` with the ego's x along
the exit lane), except where it does not suit: two-way and u-turn observe the default
``Kinematics`` (``Box(-inf, inf, (5, 5))``) since their ``TimeToCollision`` needs a
discrete-action vehicle, and so does the racetrack, whose ``OccupancyGrid`` of presence and
road (``(2, 12, 12)``) would cost 30 ms a step, more than the rest of the step (configure
``observation`` to have it back).

Rewards
-------
Each scenario's own, without the discrete-action terms: two-way's speed term is the speed
mapped from ``reward_speed_range`` (20-30 m/s) to [0, 1] and its lane term uses the ego's
lane, instead of highway-env's speed index and target lane; the racetrack's action term
gets the continuous action.

Episode End (goals)
-------------------
As the other envs' (collision, off the road surface, goal reached: a success), with these
goals, by the ego's centre (config):

* ``Intersection``: out of the crossing, 25 m along its exit road ``il1 -> o1``, the last
  edge of ``route`` (``goal_on_last_edge_m = 25``: highway-env's ``has_arrived``);
* ``Exit``: 40 m along the exit ramp ``2 -> exit`` (``goal_on_last_edge_m = 40``), where
  the ramp's lane is 5 m clear of the highway's edge (highway-env's own ``info["is_success"]``,
  true from the seventh lane on, stays in the info);
* ``Racetrack``: one lap (``goal_laps = 1``): back abreast of its start point on the
  start straight ``a -> b`` after driving every section of the circuit in order (``route``
  is the closed lap ``a b ... i a``);
* ``TwoWay``: 500 m along the road from where the ego starts, x = 530 m of the 800 m road
  (``goal_distance_m = 500``);
* ``UTurn``: back on the straight after the half circle, 30 m along ``c -> d``
  (``goal_on_last_edge_m = 30``).

Truncated after ``duration`` seconds (config): intersection 25 s (highway-env's 13 s),
exit 30 s (18 s), racetrack 80 s (300 s), two-way 40 s (none), u-turn 40 s (10 s): time
for a driver who keeps 4 m/s² of lateral acceleration and yields (see docs/driving.md for
what the planning agent needs). ``other_vehicles = False`` leaves the ego alone (the
intersection then spawns no traffic either).

Version History
---------------
v0: first version (highway-env 1.12).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from highway_env import utils
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.exit_env import ExitEnv
from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.envs.racetrack_env import RacetrackEnv
from highway_env.envs.two_way_env import TwoWayEnv
from highway_env.envs.u_turn_env import UTurnEnv
from highway_env.vehicle.behavior import IDMVehicle

from esovg_drive.sim.envs import _ReplanningMixin

#: The racetrack's lap, as a closed route of network nodes.
LAP = ["a", "b", "c", "d", "e", "f", "g", "h", "i", "a"]


class IntersectionVehicle(IDMVehicle):
    """highway-env's IDM car for the intersection. highway-env's intersection sets its jam
    distance and comfort accelerations on the class of ``other_vehicles_type`` at every
    reset; on this subclass that leaves every other scenario's IDM cars in the same process
    as they were."""


class EsovgIntersectionEnv(_ReplanningMixin, IntersectionEnv):
    """``esovg_drive/Intersection-v0``: highway-env's intersection, an unprotected left
    turn (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                "duration": 25,
                "destination": "o1",  # highway-env's (only its discrete-action ego uses it)
                "other_vehicles_type": f"{__name__}.IntersectionVehicle",
                "route": ["o0", "ir0", "il1", "o1"],
                "goal_on_last_edge_m": 25.0,
            }
        )
        return config

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One step of 1/15 s. Other vehicles leave and spawn as in highway-env, where one
        spawn is tried per second (its policy step) with ``spawn_probability``: here each
        step tries with that probability over the steps per second, the same rate; with
        ``other_vehicles = False`` none spawns."""
        obs, reward, terminated, truncated, info = AbstractEnv.step(self, action)
        self._clear_vehicles()
        if self.config["other_vehicles"]:
            rate = float(self.config["spawn_probability"]) / float(self.config["policy_frequency"])
            self._spawn_vehicle(spawn_probability=rate)
        return obs, reward, terminated, truncated, info


class EsovgExitEnv(_ReplanningMixin, ExitEnv):
    """``esovg_drive/Exit-v0``: highway-env's highway exit, with a route to the exit ramp
    (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                "duration": 30,
                "route": ["0", "1", "2", "exit"],
                "goal_on_last_edge_m": 40.0,  # on the ramp, its lane 5 m clear of the highway
            }
        )
        return config


class EsovgRacetrackEnv(_ReplanningMixin, RacetrackEnv):
    """``esovg_drive/Racetrack-v0``: highway-env's racetrack; the goal is ``goal_laps``
    laps (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                # highway-env's OccupancyGrid (presence, on road) takes 30 ms a step, more
                # than the rest of the step; it can be configured back
                "observation": {"type": "Kinematics"},
                "duration": 80,
                "route": list(LAP),
                "goal_laps": 1,  # laps to drive (None: no goal)
                # other vehicles tried on the track: the car ahead (as highway-env's), then
                # random places, each kept if 20 m from every vehicle (highway-env's own
                # `other_vehicles` count is this package's on/off switch here)
                "vehicles_count": 4,
            }
        )
        return config

    # -- traffic -----------------------------------------------------------------------------
    def _make_vehicles(self) -> None:
        """The ego on the start straight at 10 m/s (the lane's limit), as highway-env's, and
        ``vehicles_count`` tries of other vehicles at 6-9 m/s: the first in the curve ahead
        on the ego's lane, the others anywhere at least 20 m from every vehicle."""
        rng, road = self.np_random, self.road
        lane_index = ("a", "b", int(rng.integers(2)))
        ego = self.action_type.vehicle_class.make_on_lane(
            road, lane_index, speed=None, longitudinal=rng.uniform(20, 50)
        )
        self.controlled_vehicles = [ego]
        road.vehicles.append(ego)
        vehicle_type = utils.class_from_path(self.config["other_vehicles_type"])
        for k in range(int(self.config["vehicles_count"])):
            index = ("b", "c", lane_index[2]) if k == 0 else road.network.random_lane_index(rng)
            length = float(road.network.get_lane(index).length)
            vehicle = vehicle_type.make_on_lane(
                road, index, longitudinal=rng.uniform(0.0, length), speed=6.0 + rng.uniform(0, 3)
            )
            if all(np.linalg.norm(vehicle.position - v.position) >= 20 for v in road.vehicles):
                road.vehicles.append(vehicle)

    def _rewards(self, action: Any) -> dict[str, float]:
        # highway-env's racetrack charges the action's norm: pass the action itself.
        return RacetrackEnv._rewards(self, np.zeros(2) if action is None else action)

    # -- the lap -----------------------------------------------------------------------------
    def _reset(self) -> None:
        super()._reset()
        lane = self.road.network.get_lane(self.vehicle.lane_index)
        self._lap_start_s = float(lane.local_coordinates(self.vehicle.position)[0])
        self._sections = 0  # sections of the lap entered, in order, since the start

    def _check_goal_config(self) -> None:
        laps = self.config.get("goal_laps")
        if laps is None:
            super()._check_goal_config()
            return
        if (self.config["goal_distance_m"], self.config["goal_on_last_edge_m"]) != (None, None):
            raise ValueError("goal_laps: set no other goal (goal_distance_m, goal_on_last_edge_m)")
        route, graph = list(self.config["route"]), self.road.network.graph
        closed = len(route) > 2 and route[0] == route[-1]
        if not closed or any(b not in graph.get(a, {}) for a, b in itertools.pairwise(route)):
            raise ValueError(f"goal_laps: the route must be a closed loop of roads, got {route}")
        if tuple(self.vehicle.lane_index[:2]) != (route[0], route[1]):
            raise ValueError(f"goal_laps: the route must start on the ego's road, got {route}")

    def _simulate(self, action: Any = None) -> None:
        super()._simulate(action)
        if self.config.get("goal_laps") is None:
            return
        roads = list(itertools.pairwise(self.config["route"]))
        _from, _to, _ = self.ego_lane_index()
        if (_from, _to) == roads[(self._sections + 1) % len(roads)]:
            self._sections += 1

    def goal_reached(self) -> bool:
        """With ``goal_laps``: whether the ego has entered every section of the lap in order
        ``goal_laps`` times and its centre is back on the start road, abreast of its start
        point or past it (m along its lane; the start straight's lanes are parallel)."""
        laps = self.config.get("goal_laps")
        if laps is None:
            return super().goal_reached()
        n_roads = len(self.config["route"]) - 1
        index = self.ego_lane_index()
        if self._sections < int(laps) * n_roads or self._sections % n_roads != 0:
            return False
        s = float(self.road.network.get_lane(index).local_coordinates(self.vehicle.position)[0])
        return s >= self._lap_start_s


class EsovgTwoWayEnv(_ReplanningMixin, TwoWayEnv):
    """``esovg_drive/TwoWay-v0``: highway-env's two-way road (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                "observation": {"type": "Kinematics"},
                "duration": 40,
                "route": ["a", "b"],
                "goal_distance_m": 500.0,
                "reward_speed_range": [20.0, 30.0],  # m/s mapped to high_speed_reward 0..1
            }
        )
        return config

    def _rewards(self, action: Any) -> dict[str, float]:
        # highway-env's use the discrete-action vehicle's speed index and target lane.
        neighbours = self.road.network.all_side_lanes(self.vehicle.lane_index)
        speed = utils.lmap(self.vehicle.speed, self.config["reward_speed_range"], [0, 1])
        return {
            "high_speed_reward": float(np.clip(speed, 0.0, 1.0)),
            "left_lane_reward": (len(neighbours) - 1 - self.vehicle.lane_index[2])
            / max(len(neighbours) - 1, 1),
        }


class EsovgUTurnEnv(_ReplanningMixin, UTurnEnv):
    """``esovg_drive/UTurn-v0``: highway-env's u-turn (see module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                "observation": {"type": "Kinematics"},
                "duration": 40,
                "route": ["a", "b", "c", "d"],
                "goal_on_last_edge_m": 30.0,
            }
        )
        return config

    def _make_vehicles(self) -> None:
        """highway-env's vehicles, with the ego moved half its length along its lane: there
        it starts at the very start of the road, its rear half off the road surface."""
        super()._make_vehicles()
        lane = self.road.network.get_lane(("a", "b", 0))
        self.vehicle.position = np.asarray(lane.position(self.vehicle.LENGTH / 2, 0.0), float)
        self.vehicle.on_state_update()
