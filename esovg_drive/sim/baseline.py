"""The baseline agent: highway-env's own IDM/MOBIL driver at the ego's wheel."""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np

from esovg_drive.driving.agent import StepReport
from esovg_drive.driving.settings import AgentSettings


class IdmAgent:
    """highway-env's IDM (longitudinal) and MOBIL (lane changes) drive the ego.

    At reset the ego is replaced by an ``IDMVehicle`` with the same state, at the speed
    stage's ``target_speed_mps``, routed to the end of the env's route; the env then ignores
    the actions, which are zeros. It reads the simulator's internals: a baseline, not an agent
    held to the sensors' view.
    """

    def __init__(self, settings: AgentSettings | None = None, name: str = "idm") -> None:
        self.settings = settings or AgentSettings()
        self.name = name
        self.last: StepReport | None = None

    @classmethod
    def from_preset(cls, preset: Any) -> IdmAgent:
        """The baseline with an agent preset's settings (its target speed)."""
        return cls(preset.settings, name=preset.name)

    def reset(self, env: Any) -> None:
        from highway_env.vehicle.behavior import IDMVehicle

        u = env.unwrapped
        old = u.vehicle
        ego = IDMVehicle(
            u.road,
            np.array(old.position, dtype=float),
            heading=float(old.heading),
            speed=float(old.speed),
            target_speed=self.settings.speed.target_speed_mps,
        )
        route = list(u.config.get("route", []))
        if route and hasattr(ego, "plan_route_to"):
            with contextlib.suppress(KeyError, ValueError, IndexError):
                ego.plan_route_to(route[-1])
        u.road.vehicles[u.road.vehicles.index(old)] = ego
        u.vehicle = ego
        if getattr(u, "controlled_vehicles", None):
            u.controlled_vehicles = [ego]
        self.last = None

    def act(self, env: Any) -> np.ndarray:
        self.last = StepReport(
            path_found=True,
            path_length_m=math.nan,
            obstacles_total=0,
            obstacles_considered=0,
            rho_deg=math.nan,
            widenings=0,
            status="idm",
        )
        return np.zeros(2, dtype=np.float32)
