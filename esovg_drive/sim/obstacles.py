"""``esovg_drive/Obstacles-v0``: a straight road strewn with static obstacles that block its
lanes in turn, so that the ego must weave (docs/obstacles.md has the config keys).

Description
-----------
highway-env's straight road (``lanes_count`` lanes of 4 m along x, lane ``k``'s centre at
y = 4k m; world frame, m) with ``obstacles_count`` static highway-env ``Obstacle`` objects
(stalled cars 4.5 x 1.9 m, cones 0.4 x 0.4 m, debris of sides 0.3-2 m, at any heading; the
mix ``obstacles_mix``) on ``obstacles_length_m`` of road from ``obstacles_start_m`` ahead of
the ego, and ``vehicles_count`` cars (:class:`ChicaneVehicle`) in the free lanes. Drawn by
the env's ``np_random``: the same seed gives the same layout and rollout.

The placement rule (a chicane, :func:`place_clutter`): slices of ``obstacles_slice_m``
separated by bands of ``obstacles_gap_m`` clear across the road. Each slice keeps one lane
free, within ``obstacles_max_shift`` lanes of the previous slice's and never the same (the
first: of the ego's start lane); its obstacles lie without overlap on the road and in the
slice, ``obstacles_clearance_m`` clear of the free lane's edges, with their centres more
than 1 m clear of them and within 1 m of every lane they reach into (highway-env's traffic
takes an object whose centre lies within 1 m of its lane as its leader). So the free
lanes' centre lines joined across the bands stay ``2 + obstacles_clearance_m`` m from every
obstacle: a path to the goal always exists for a car narrower than twice that (moving
traffic can hold it up).

Action Space, Observation Space, Rewards, Episode End
-----------------------------------------------------
As ``esovg_drive/Highway-v0``'s (:mod:`esovg_drive.sim.envs`): a collision (with an obstacle
too), leaving the road, or the goal (``goal_distance_m`` from the start, past the stretch:
a success) ends an episode; truncated after ``duration`` s. The ``Kinematics`` observation
includes the nearest obstacles, as highway-env's does.

Version History
---------------
v0: first version (highway-env 1.12).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from highway_env import utils
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, Obstacle

from esovg_drive.geometry import FloatArray
from esovg_drive.sim.envs import EsovgHighwayEnv

LANE_WIDTH_M = float(StraightLane.DEFAULT_WIDTH)
#: highway-env's traffic takes an object whose centre lies within this of its lane (beyond
#: half its width) as a leader (``Road.neighbour_vehicles``: ``on_lane(..., margin=1)``).
TRAFFIC_LANE_MARGIN_M = 1.0
#: Obstacle kinds: (length, width) ranges, m (the two sides drawn independently).
#: Largest first: a slice places its obstacles in this order.
KINDS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "car": ((4.5, 4.5), (1.9, 1.9)),
    "debris": ((0.3, 2.0), (0.3, 2.0)),
    "cone": ((0.4, 0.4), (0.4, 0.4)),
}
#: Candidates drawn for one obstacle (it is left out when none fits).
TRIES = 48
#: Traffic spawns from this far behind the ego, at least ``TRAFFIC_GAP_M`` from another
#: vehicle in its lane (m).
TRAFFIC_BEHIND_M, TRAFFIC_GAP_M = 100.0, 15.0
TRAFFIC_TRIES = 100


@dataclass(frozen=True)
class Slice:
    """One slice of the stretch: x from ``x_lo`` to ``x_hi`` (world frame, m), ``free_lane``
    kept free of obstacles."""

    x_lo: float
    x_hi: float
    free_lane: int


#: The layout's config keys and their lowest values (the stretch may be empty, a slice not).
_RANGES = (
    ("lanes_count", 2), ("obstacles_start_m", 0), ("obstacles_length_m", 0),
    ("obstacles_count", 0), ("obstacles_slice_m", 1e-3), ("obstacles_gap_m", 0),
    ("obstacles_max_shift", 1), ("obstacles_clearance_m", 0),
)  # fmt: skip
_COUNTS = frozenset({"lanes_count", "obstacles_count", "obstacles_max_shift"})


@dataclass(frozen=True)
class ClutterSpec:
    """What :func:`place_clutter` lays out (lengths in m, world frame, x along the road)."""

    lanes: int
    start_x: float
    length_m: float
    count: int
    slice_m: float
    gap_m: float
    max_shift: int
    clearance_m: float
    mix: tuple[tuple[str, float], ...]

    @classmethod
    def from_config(cls, config: Mapping[str, Any], ego_x: float) -> ClutterSpec:
        """The spec of an env's ``config`` for an ego starting at x = ``ego_x`` (m); a value
        out of its range raises ``ValueError`` naming the key."""
        mix = {str(k): float(w) for k, w in dict(config["obstacles_mix"]).items()}
        if set(mix) - set(KINDS) or min(mix.values(), default=-1) < 0 or sum(mix.values()) <= 0:
            raise ValueError(f"obstacles_mix: weights >= 0 of {sorted(KINDS)}, got {mix}")
        value = {key: float(config[key]) for key, _ in _RANGES}
        for key, low in _RANGES:
            if not value[key] >= low or (key in _COUNTS and not value[key].is_integer()):
                raise ValueError(f"{key}: expected at least {low:g}, got {config[key]!r}")
        return cls(
            int(value["lanes_count"]), ego_x + value["obstacles_start_m"],
            value["obstacles_length_m"], int(value["obstacles_count"]),
            value["obstacles_slice_m"], value["obstacles_gap_m"],
            int(value["obstacles_max_shift"]), value["obstacles_clearance_m"],
            tuple(mix.items()),
        )  # fmt: skip

    @property
    def end_x(self) -> float:
        """Where the stretch ends (m)."""
        return self.start_x + self.length_m

    def lane_y(self, lane: Any) -> Any:
        """The centre line's y of ``lane`` (an int or an array of them), m."""
        return lane * LANE_WIDTH_M


@dataclass(frozen=True)
class Clutter:
    """A layout: the slices and the obstacles, ``boxes`` rows ``x, y, heading, length,
    width`` (world frame, m, rad), of ``kinds``."""

    slices: tuple[Slice, ...]
    boxes: FloatArray
    kinds: tuple[str, ...]


def chicane(rng: np.random.Generator, spec: ClutterSpec, start_lane: int) -> tuple[Slice, ...]:
    """The slices and their free lanes: each free lane another lane within ``max_shift``
    lanes of the previous one, the first's of ``start_lane`` (the ego's)."""
    slices: list[Slice] = []
    lane = start_lane
    x = spec.start_x
    while x < spec.end_x:
        near = [k for k in range(spec.lanes) if 0 < abs(k - lane) <= spec.max_shift]
        lane = int(near[int(rng.integers(len(near)))])
        slices.append(Slice(x, min(x + spec.slice_m, spec.end_x), lane))
        x += spec.slice_m + spec.gap_m
    return tuple(slices)


def free_lane_at(slices: tuple[Slice, ...], x: float, half_length_m: float) -> int | None:
    """The free lane of the slice that a car centred at ``x`` (m) is in or reaches next
    (its rear, ``half_length_m`` behind, not yet past the slice's end); ``None`` past them."""
    return next((sl.free_lane for sl in slices if x - half_length_m <= sl.x_hi), None)


def box_corners(boxes: FloatArray) -> FloatArray:
    """``(N, 4, 2)`` corners of ``(N, >= 5)`` rows ``x, y, heading, length, width``."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    half_l, half_w = boxes[:, 3] / 2, boxes[:, 4] / 2
    local = np.array([[-1.0, -1.0], [-1.0, 1.0], [1.0, 1.0], [1.0, -1.0]])
    lx, ly = local[None, :, 0] * half_l[:, None], local[None, :, 1] * half_w[:, None]
    return np.stack(
        [boxes[:, None, 0] + c[:, None] * lx - s[:, None] * ly,
         boxes[:, None, 1] + s[:, None] * lx + c[:, None] * ly],
        axis=-1,
    )  # fmt: skip


Corners = list[list[float]]  # a rectangle's four corners [x, y] in order around it (m)


def overlap(a: Corners, b: Corners) -> bool:
    """Whether two rectangles overlap with a positive area (touching is no overlap): no
    edge direction of either separates their projections."""
    for poly in (a, b):
        for j in (0, 1):
            ex, ey = poly[j + 1][0] - poly[j][0], poly[j + 1][1] - poly[j][1]
            pa = [ex * x + ey * y for x, y in a]
            pb = [ex * x + ey * y for x, y in b]
            if max(pa) <= min(pb) or max(pb) <= min(pa):
                return False
    return True


class _Placed(list[tuple[float, float, float, float, Corners]]):
    """Rectangles placed so far, with their bounds ``x0, x1, y0, y1``, to test others."""

    def clashes(self, c: Corners) -> bool:
        """Whether ``c`` overlaps a placed rectangle (their bounds first)."""
        x0, x1 = min(p[0] for p in c), max(p[0] for p in c)
        y0, y1 = min(p[1] for p in c), max(p[1] for p in c)
        return any(
            x0 < px1 and px0 < x1 and y0 < py1 and py0 < y1 and overlap(c, other)
            for px0, px1, py0, py1, other in self
        )

    def add(self, c: Corners) -> None:
        xs, ys = [p[0] for p in c], [p[1] for p in c]
        self.append((min(xs), max(xs), min(ys), max(ys), c))


def admissible(boxes: FloatArray, corners: FloatArray, sl: Slice, spec: ClutterSpec) -> np.ndarray:
    """``(N,)``: which obstacles (rows ``x, y, ...`` and their ``(N, 4, 2)`` corners) lie in
    the slice and on the road, ``clearance_m`` clear of the free lane's edges with their
    centres more than :data:`TRAFFIC_LANE_MARGIN_M` clear of them, and have their centres
    within that margin of every other lane they reach into (so traffic sees them there)."""
    xs, ys, centre = corners[..., 0], corners[..., 1], boxes[:, 1]
    half, margin = LANE_WIDTH_M / 2, TRAFFIC_LANE_MARGIN_M
    lanes = spec.lane_y(np.arange(spec.lanes))
    y_lo, y_hi = ys.min(axis=1), ys.max(axis=1)
    ok = (xs.min(axis=1) >= sl.x_lo) & (xs.max(axis=1) <= sl.x_hi)
    ok &= (y_lo >= -half) & (y_hi <= lanes[-1] + half)
    free = spec.lane_y(sl.free_lane)
    keep_out = half + spec.clearance_m
    ok &= ~((y_hi > free - keep_out) & (y_lo < free + keep_out))
    ok &= np.abs(centre - free) > half + margin
    reaches = (y_hi[:, None] > lanes - half) & (y_lo[:, None] < lanes + half)
    seen = np.abs(centre[:, None] - lanes) < half + margin
    return ok & ~(reaches & ~seen).any(axis=1)  # type: ignore[no-any-return]


def _draw_boxes(
    rng: np.random.Generator, kind: str, sl: Slice, spec: ClutterSpec, n: int
) -> FloatArray:
    """``n`` candidate rows ``x, y, heading, length, width`` of ``kind`` in the slice
    (m, rad): uniform over the slice and the road's width, at any heading."""
    (l_lo, l_hi), (w_lo, w_hi) = KINDS[kind]
    half = LANE_WIDTH_M / 2
    return np.column_stack(
        [
            rng.uniform(sl.x_lo, sl.x_hi, n),
            rng.uniform(-half, spec.lane_y(spec.lanes - 1) + half, n),
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(l_lo, l_hi, n),
            rng.uniform(w_lo, w_hi, n),
        ]
    )


def _fill_slice(
    rng: np.random.Generator, sl: Slice, kinds: list[str], spec: ClutterSpec
) -> tuple[FloatArray, list[str]]:
    """Rows and kinds of the obstacles of ``kinds`` placed in one slice without overlap:
    :data:`TRIES` candidates are drawn for each, and each obstacle in turn takes its first
    admissible candidate that overlaps none taken before (none left: it is left out)."""
    n = len(kinds)
    boxes = np.zeros((n, TRIES, 5))
    for kind in dict.fromkeys(kinds):
        mine = [i for i, k in enumerate(kinds) if k == kind]
        boxes[mine] = _draw_boxes(rng, kind, sl, spec, len(mine) * TRIES).reshape(-1, TRIES, 5)
    corners = box_corners(boxes.reshape(-1, 5))
    fits = admissible(boxes.reshape(-1, 5), corners, sl, spec).reshape(n, TRIES)
    corners = corners.reshape(n, TRIES, 4, 2)
    placed = _Placed()
    taken: list[tuple[int, int]] = []
    for i in range(n):
        for t in np.flatnonzero(fits[i]).tolist():
            mine = corners[i, t].tolist()
            if not placed.clashes(mine):
                placed.add(mine)
                taken.append((i, t))
                break
    rows = np.array([boxes[i, t] for i, t in taken]).reshape(-1, 5)
    return rows, [kinds[i] for i, _ in taken]


def place_clutter(rng: np.random.Generator, spec: ClutterSpec, start_lane: int) -> Clutter:
    """The chicane from the ego's ``start_lane`` (:func:`chicane`) and ``count`` obstacles,
    shared out among the slices in proportion to their lengths, their kinds drawn from
    ``mix`` (see the module docstring)."""
    slices = chicane(rng, spec, start_lane)
    names = [k for k, _ in spec.mix]
    weights = np.array([w for _, w in spec.mix], dtype=float)
    lengths = np.array([s.x_hi - s.x_lo for s in slices], dtype=float)
    total = float(lengths.sum())
    if spec.count == 0 or total <= 0:
        return Clutter(slices, np.zeros((0, 5)), ())
    bounds = np.floor(np.concatenate([[0.0], np.cumsum(lengths)]) / total * spec.count + 0.5)
    quota = np.diff(bounds).astype(int)
    rows: list[FloatArray] = []
    kinds: list[str] = []
    for sl, n in zip(slices, quota.tolist(), strict=True):
        drawn = sorted(
            (names[i] for i in rng.choice(len(names), size=n, p=weights / weights.sum())),
            key=list(KINDS).index,
        )
        placed, placed_kinds = _fill_slice(rng, sl, drawn, spec)
        rows.append(placed)
        kinds.extend(placed_kinds)
    return Clutter(slices, np.concatenate(rows).reshape(-1, 5), tuple(kinds))


class ClutteredRoad(Road):
    """highway-env's ``Road``, faster with many static objects and giving the same results:
    a vehicle meets only the objects within its collision reach along x (those that
    ``Road``'s own pre-check rejects are left out), and the objects along a straight lane
    are looked up at once for leaders and followers. ``slices``: the chicane."""

    slices: tuple[Slice, ...] = ()
    objects: list[Any]
    vehicles: list[Any]

    def _object_index(self) -> tuple[FloatArray, Any, float]:
        """Objects' ``(N, 2)`` positions, which are obstacles, and the largest half
        diagonal (m), cached while the object list is unchanged."""
        key = (id(self.objects), len(self.objects))
        cached = getattr(self, "_index", None)
        if cached is None or cached[0] != key:
            xy = np.array([o.position for o in self.objects], dtype=float).reshape(-1, 2)
            solid = np.array([not isinstance(o, Landmark) for o in self.objects], dtype=np.bool_)
            reach = max((float(o.diagonal) / 2 for o in self.objects), default=0.0)
            cached = self._index = (key, (xy, solid, reach))
        return cached[1]  # type: ignore[no-any-return]

    def step(self, dt: float) -> None:
        """``Road.step``: each vehicle moves, then meets every later vehicle and the
        objects within its collision reach along x."""
        for vehicle in self.vehicles:
            vehicle.step(dt)
        xy, _, reach = self._object_index()
        for i, vehicle in enumerate(self.vehicles):
            for other in self.vehicles[i + 1 :]:
                vehicle.handle_collisions(other, dt)
            near = float(vehicle.diagonal) / 2 + reach + abs(float(vehicle.speed)) * dt
            for k in np.flatnonzero(np.abs(xy[:, 0] - vehicle.position[0]) <= near).tolist():
                vehicle.handle_collisions(self.objects[k], dt)

    def neighbour_vehicles(
        self, vehicle: Any, lane_index: Any = None
    ) -> tuple[Any | None, Any | None]:
        """``Road.neighbour_vehicles``: the preceding and following vehicle or object on a
        lane (objects on a straight lane looked up at once)."""
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        if self.neighbour_vehicles_connected_lanes or not isinstance(lane, StraightLane):
            return super().neighbour_vehicles(vehicle, lane_index)  # type: ignore[no-any-return]
        objects, self.objects = self.objects, []
        try:
            front, rear = super().neighbour_vehicles(vehicle, lane_index)
        finally:
            self.objects = objects
        xy, solid, _ = self._object_index()
        if not len(xy):
            return front, rear
        delta = xy - lane.start
        s_o, lat_o = delta @ lane.direction, delta @ lane.direction_lateral
        on = solid & (np.abs(lat_o) <= lane.width / 2 + TRAFFIC_LANE_MARGIN_M)
        on &= (s_o >= -lane.VEHICLE_LENGTH) & (s_o < lane.length + lane.VEHICLE_LENGTH)
        s = float(lane.local_coordinates(vehicle.position)[0])
        ahead, behind = np.flatnonzero(on & (s_o >= s)), np.flatnonzero(on & (s_o < s))
        if len(ahead):
            k = int(ahead[np.flatnonzero(s_o[ahead] == s_o[ahead].min())[-1]])
            if front is None or s_o[k] <= lane.local_coordinates(front.position)[0]:
                front = objects[k]
        if len(behind):
            k = int(behind[np.argmax(s_o[behind])])
            if rear is None or s_o[k] > lane.local_coordinates(rear.position)[0]:
                rear = objects[k]
        return front, rear


class ChicaneVehicle(IDMVehicle):
    """highway-env's IDM car that knows the chicane: before a slice it changes lanes towards
    the slice's free lane, one at a time, when MOBIL's safety test passes and the new lane
    has room beside it; within a slice it holds its lane; past the stretch it is MOBIL's.
    It never reverses (highway-env's IDM backs up when stopped close to its leader)."""

    speed: float
    target_lane_index: Any

    def change_lane_policy(self) -> None:
        """The chicane's lane choice (see the class docstring), else MOBIL's."""
        x, half = float(self.position[0]), self.LENGTH / 2
        slices: tuple[Slice, ...] = getattr(self.road, "slices", ())
        ahead = next((sl for sl in slices if x - half <= sl.x_hi), None)
        if ahead is None or self.lane_index != self.target_lane_index:
            super().change_lane_policy()  # MOBIL, or a lane change under way
            return
        lane = int(self.lane_index[2])
        if x + half >= ahead.x_lo or lane == ahead.free_lane:
            return  # within the slice, or in its free lane
        step = lane + (1 if ahead.free_lane > lane else -1)
        target = (self.lane_index[0], self.lane_index[1], step)
        preceding, following = self.road.neighbour_vehicles(self, target)
        braking = self.acceleration(ego_vehicle=following, front_vehicle=self)
        room = preceding is None or self.lane_distance_to(preceding) > self.LENGTH
        if room and braking >= -self.LANE_CHANGE_MAX_BRAKING_IMPOSED:
            self.target_lane_index = target

    def step(self, dt: float) -> None:
        """highway-env's step, the speed held at 0 or more (m/s)."""
        super().step(dt)
        self.speed = max(float(self.speed), 0.0)


class EsovgObstaclesEnv(EsovgHighwayEnv):
    """``esovg_drive/Obstacles-v0``: a road cluttered with static obstacles (module docs)."""

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        config = super().default_config()
        config.update(
            {
                "lanes_count": 4,
                "vehicles_count": 15,  # cars spawned on the run-up (of other_vehicles_type)
                "other_vehicles_type": f"{__name__}.ChicaneVehicle",
                "traffic_speed_mps": 20.0,  # the road's speed limit: traffic drives 70-80 % of it
                "ego_speed_mps": 15.0,  # the ego's speed at the start (m/s)
                "obstacles_count": 400,  # obstacles on the stretch (fewer if they do not fit)
                "obstacles_start_m": 100.0,  # clear run-up: the stretch starts this far ahead
                "obstacles_length_m": 600.0,  # length of the cluttered stretch (m, along x)
                "obstacles_slice_m": 30.0,  # length of one slice (one lane free in each)
                "obstacles_gap_m": 40.0,  # clear band across all lanes between slices (m)
                "obstacles_max_shift": 1,  # a slice's free lane: this many lanes at most
                # from the previous slice's (and never the same lane)
                "obstacles_clearance_m": 0.5,  # obstacles keep this clear of a free lane (m)
                "obstacles_mix": {"car": 0.15, "cone": 0.45, "debris": 0.4},  # kind weights
                "goal_distance_m": 750.0,  # past the stretch's end (100 + 600 m)
                "duration": 120,  # s: 750 m at 6.25 m/s
            }
        )
        return config

    @property
    def clutter(self) -> Clutter:
        """The layout of the current episode (world frame)."""
        return self._clutter

    def _create_road(self) -> None:
        self.road = ClutteredRoad(
            network=RoadNetwork.straight_road_network(
                self.config["lanes_count"], speed_limit=float(self.config["traffic_speed_mps"])
            ),
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
            neighbour_vehicles_connected_lanes=self.config["neighbour_vehicles_connected_lanes"],
        )

    def _create_vehicles(self) -> None:
        """The ego (as ``HighwayEnv`` places it), the obstacles, then the traffic."""
        ego = Vehicle.create_random(
            self.road,
            speed=float(self.config["ego_speed_mps"]),
            lane_id=self.config["initial_lane_id"],
            spacing=self.config["ego_spacing"],
        )
        ego = self.action_type.vehicle_class(self.road, ego.position, ego.heading, ego.speed)
        self.controlled_vehicles = [ego]
        self.road.vehicles.append(ego)
        spec = ClutterSpec.from_config(self.config, float(ego.position[0]))
        goal = self.config["goal_distance_m"]
        if goal is not None and float(goal) < spec.end_x - float(ego.position[0]):
            raise ValueError(
                f"goal_distance_m: must lie past the stretch ({spec.end_x - ego.position[0]:g}"
                f" m), got {goal}"
            )
        self._clutter = place_clutter(self.np_random, spec, int(ego.lane_index[2]))
        self.road.slices = self._clutter.slices
        for row in self._clutter.boxes:
            obstacle = Obstacle(self.road, row[:2], float(row[2]))
            obstacle.LENGTH, obstacle.WIDTH = float(row[3]), float(row[4])
            obstacle.diagonal = float(np.hypot(row[3], row[4]))
            self.road.objects.append(obstacle)
        self._spawn_traffic(spec, ego)

    def _spawn_traffic(self, spec: ClutterSpec, ego: Any) -> None:
        """``vehicles_count`` cars from :data:`TRAFFIC_BEHIND_M` behind the ego to the end of
        the stretch, in the free lane of the slice each is in or reaches next (else any),
        :data:`TRAFFIC_GAP_M` from the others in its lane and 1 m clear of every obstacle
        (one without room after :data:`TRAFFIC_TRIES` tries is left out)."""
        kind = utils.class_from_path(self.config["other_vehicles_type"])
        lanes = self.road.network.graph["0"]["1"]
        x_lo = max(float(ego.position[0]) - TRAFFIC_BEHIND_M, 0.0)
        obstacles = _Placed()
        for corners in box_corners(self._clutter.boxes).tolist():
            obstacles.add(corners)
        for _ in range(int(self.config["vehicles_count"])):
            for _ in range(TRAFFIC_TRIES):
                x = float(self.np_random.uniform(x_lo, spec.end_x))
                lane_id = free_lane_at(self._clutter.slices, x, Vehicle.LENGTH / 2)
                if lane_id is None:
                    lane_id = int(self.np_random.integers(len(lanes)))
                room = box_corners(np.array([[x, spec.lane_y(lane_id), 0.0, 7.0, 4.0]]))
                if obstacles.clashes(room.tolist()[0]) or any(
                    abs(v.position[0] - x) < TRAFFIC_GAP_M and v.lane_index[2] == lane_id
                    for v in self.road.vehicles
                ):
                    continue
                lane = lanes[lane_id]
                speed = float(self.np_random.uniform(0.7, 0.8)) * float(lane.speed_limit)
                car = kind(self.road, lane.position(x, 0.0), lane.heading_at(x), speed)
                car.randomize_behavior()
                self.road.vehicles.append(car)
                break
