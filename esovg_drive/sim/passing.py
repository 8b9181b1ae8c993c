"""Counting passes: overtakes of vehicles going the ego's way, and how far to the side the
ego is when a vehicle coming the other way goes by (for evaluation; the agent reads none).

Ego frame, m: ``along`` the ego's heading, ``across`` it. A vehicle within ``NEAR_M`` to
the side is *ahead* once its ``along`` exceeds half the two lengths (bumper clear of
bumper) and *behind* once it is below minus that; it passes the ego when it goes from
ahead to behind (in between, abreast, it keeps its last state, so a car riding abreast
is not counted again and again).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

#: Passes are counted only for vehicles this close to the side (m): about three lanes.
NEAR_M = 12.0
#: Going the ego's way: heading within this of the ego's (rad); the other way: beyond
#: ``pi`` minus it.
SAME_WAY_RAD = math.pi / 4


class PassCounter:
    """Overtakes and the side gaps at which oncoming vehicles went by, over one episode."""

    def __init__(self) -> None:
        self.overtakes = 0
        """Passes of vehicles going the ego's way (one vehicle passed twice counts twice)."""
        self.oncoming_passed = 0
        """Vehicles coming the other way that went by."""
        self.oncoming_gap_m = math.inf
        """The least side gap (m, between the two boxes' long sides; negative: overlapping
        sideways) while an oncoming vehicle was abreast; ``inf`` when none went by."""
        # per vehicle (by identity): the vehicle, ahead or not, the least |across| abreast
        self._state: dict[int, tuple[Any, bool, float]] = {}

    def update(self, ego: Any, others: Iterable[Any]) -> None:
        """Count the passes since the last call; ``ego`` and ``others`` are highway-env
        vehicles (``position``, ``heading``, ``LENGTH``, ``WIDTH``)."""
        u = np.array([math.cos(ego.heading), math.sin(ego.heading)])
        n = np.array([-u[1], u[0]])
        state: dict[int, tuple[Any, bool, float]] = {}
        for v in others:
            d = np.asarray(v.position, dtype=float) - np.asarray(ego.position, dtype=float)
            along, across = float(d @ u), abs(float(d @ n))
            clear = 0.5 * (float(ego.LENGTH) + float(v.LENGTH))
            old = self._state.get(id(v))
            ahead, side = (old[1], old[2]) if old is not None and old[0] is v else (None, math.inf)
            if across > NEAR_M:
                continue  # forgotten: it comes back as new
            if along > clear:
                ahead, side = True, math.inf
            elif along < -clear:
                if ahead:
                    self._passed(ego, v, min(side, across))
                ahead, side = False, math.inf
            else:
                side = min(side, across)
            state[id(v)] = (v, bool(ahead), side)
        self._state = state

    def _passed(self, ego: Any, v: Any, side_m: float) -> None:
        turn = abs((float(v.heading) - float(ego.heading) + math.pi) % (2 * math.pi) - math.pi)
        if turn < SAME_WAY_RAD:
            self.overtakes += 1
        elif turn > math.pi - SAME_WAY_RAD:
            self.oncoming_passed += 1
            gap = side_m - 0.5 * (float(ego.WIDTH) + float(v.WIDTH))
            self.oncoming_gap_m = min(self.oncoming_gap_m, gap)
