"""Counting passes: overtakes of vehicles going the ego's way, and how far to the side the
ego is when a vehicle coming the other way goes by (for evaluation; the agent reads none).

Ego frame, m: ``along`` the ego's heading, ``across`` it. A vehicle passes the ego when its
``along`` goes from ahead (> 0) to abreast or behind (<= 0) between two steps while it is
within ``NEAR_M`` to the side.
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
        """Vehicles going the ego's way that it passed."""
        self.oncoming_gap_m = math.inf
        """The least side gap (m, between the two boxes' long sides, negative: overlapping)
        at which a vehicle coming the other way went by; ``inf`` when none did."""
        self.oncoming_passed = 0
        """Vehicles coming the other way that went by."""
        self._along: dict[int, float] = {}

    def update(self, ego: Any, others: Iterable[Any]) -> None:
        """Count the passes since the last call; ``ego`` and ``others`` are highway-env
        vehicles (``position``, ``heading``, ``WIDTH``)."""
        u = np.array([math.cos(ego.heading), math.sin(ego.heading)])
        n = np.array([-u[1], u[0]])
        seen: dict[int, float] = {}
        for v in others:
            d = np.asarray(v.position, dtype=float) - np.asarray(ego.position, dtype=float)
            along, across = float(d @ u), float(d @ n)
            seen[id(v)] = along
            before = self._along.get(id(v))
            if before is None or not (before > 0 >= along) or abs(across) > NEAR_M:
                continue
            turn = abs((float(v.heading) - float(ego.heading) + math.pi) % (2 * math.pi) - math.pi)
            if turn < SAME_WAY_RAD:
                self.overtakes += 1
            elif turn > math.pi - SAME_WAY_RAD:
                self.oncoming_passed += 1
                gap = abs(across) - 0.5 * (float(ego.WIDTH) + float(v.WIDTH))
                self.oncoming_gap_m = min(self.oncoming_gap_m, gap)
        self._along = seen
