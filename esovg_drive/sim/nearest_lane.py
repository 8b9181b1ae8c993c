"""The lane of a pose, as highway-env's ``RoadNetwork.get_closest_lane_index`` finds it, faster.

highway-env scores every lane of the network with ``distance_with_heading`` (the pose's
lateral offset, plus how far it lies before the lane's start or past its end, plus the
heading difference) and takes the first lowest score. Here each lane first gets a lower
bound of that score from its geometry alone (the distance of the position to a shape that
holds the lane's centre line), and only the lanes whose bound does not exceed the best
score found so far are scored, by highway-env's own method: the answer is the same lane,
ties broken the same way (network order). World frame, m, rad.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from esovg_drive.driving.world import LaneIndex
from esovg_drive.geometry import FloatArray

#: A bound this close (m) to the best score is scored anyway: the bounds are float
#: estimates of distances some metres long (rounding ~1e-14 m).
BOUND_SLACK_M = 1e-6


class LaneBounds:
    """Per lane of a network, what its score can be no lower than.

    - A straight lane: the distance to its centre segment (its lateral offset plus the
      overshoot past an end is at least that).
    - A sine lane: the distance to its base segment less its amplitude (its offsets and
      overshoot are measured along the base, and its centre line lies within the
      amplitude of the base).
    - A circular lane: the distance to a disc holding its arc (along the arc, the overshoot
      is an arc length, at least the chord).
    - Any other lane: 0 (always scored).
    """

    def __init__(self, network: Any) -> None:
        from highway_env.road.lane import CircularLane, SineLane, StraightLane

        self.indexes: list[LaneIndex] = []
        self.lanes: list[Any] = []
        for _from, ends in network.graph.items():
            for _to, lanes in ends.items():
                for k, lane in enumerate(lanes):
                    self.indexes.append((_from, _to, k))
                    self.lanes.append(lane)
        n = len(self.lanes)
        self.a = np.full((n, 2), np.nan)
        self.b = np.full((n, 2), np.nan)
        self.shrink = np.zeros(n)
        self.disc_centre = np.full((n, 2), np.nan)
        self.disc_radius = np.zeros(n)
        for k, lane in enumerate(self.lanes):
            kind = type(lane)
            if kind is StraightLane or kind is SineLane:
                self.a[k], self.b[k] = lane.start, lane.end
                if kind is SineLane:
                    self.shrink[k] = abs(float(lane.amplitude))
            elif kind is CircularLane:
                self.disc_centre[k], self.disc_radius[k] = _arc_disc(lane)
        self.segment = np.flatnonzero(~np.isnan(self.a[:, 0]))
        self.disc = np.flatnonzero(~np.isnan(self.disc_centre[:, 0]))

    def lower_bounds(self, point: FloatArray) -> FloatArray:
        """``(n,)`` a lower bound of each lane's score at ``point`` (any heading)."""
        bound = np.zeros(len(self.lanes))
        s = self.segment
        if len(s):
            distance = _segment_distance(point, self.a[s], self.b[s])
            bound[s] = np.maximum(distance - self.shrink[s], 0.0)
        d = self.disc
        if len(d):
            gap = np.hypot(*(self.disc_centre[d] - point).T) - self.disc_radius[d]
            bound[d] = np.maximum(gap, 0.0)
        return bound

    def closest(self, point: FloatArray, heading_rad: float) -> LaneIndex:
        """The index of the lane highway-env's ``get_closest_lane_index`` gives."""
        bound = self.lower_bounds(point)
        best, best_k = math.inf, -1
        for k in np.argsort(bound, kind="stable").tolist():
            if bound[k] > best + BOUND_SLACK_M:
                break
            score = self.lanes[k].distance_with_heading(point, heading_rad)
            if score < best or (score == best and k < best_k) or best_k < 0:
                best, best_k = float(score), k
        return self.indexes[best_k]


def _arc_disc(lane: Any) -> tuple[FloatArray, float]:
    """A disc holding a circular lane's centre arc: on the chord's midpoint, half the chord
    wide, for an arc up to a half turn; the whole circle's otherwise."""
    sweep = abs(float(lane.end_phase) - float(lane.start_phase))
    centre = np.asarray(lane.center, dtype=float)
    radius = float(lane.radius)
    if sweep > math.pi:
        return centre, radius * (1.0 + 1e-9)
    start = np.asarray(lane.position(0.0, 0.0), dtype=float)
    end = np.asarray(lane.position(float(lane.length), 0.0), dtype=float)
    half_chord = radius * math.sin(0.5 * sweep)
    return 0.5 * (start + end), half_chord * (1.0 + 1e-9) + 1e-9


def _segment_distance(point: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """``(n,)`` distances from ``point`` to the segments ``a[k] b[k]``."""
    ab = b - a
    ap = point - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(length2 > 0, np.einsum("ij,ij->i", ap, ab) / length2, 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(*(ap - t[:, None] * ab).T)  # type: ignore[no-any-return]


def closest_lane_index(
    network: Any, position: FloatArray, heading_rad: float | None
) -> LaneIndex:
    """The lane of a pose: highway-env's ``network.get_closest_lane_index(position,
    heading_rad)``, with each network's :class:`LaneBounds` made once. A heading of
    ``None`` or a pose that is not finite is left to highway-env's own search."""
    from esovg_drive.sim.road import memo

    point = np.asarray(position, dtype=float)
    if heading_rad is None or not (np.isfinite(point).all() and math.isfinite(heading_rad)):
        return network.get_closest_lane_index(position, heading_rad)  # type: ignore[no-any-return]
    bounds: LaneBounds = memo(network, ("lane_bounds",), lambda: LaneBounds(network))
    return bounds.closest(point, float(heading_rad))
