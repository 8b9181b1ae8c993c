"""The driving agent as a pipeline of small stages, with no import of highway-env.

perception -> prediction -> targets -> planning -> tracking -> speed, one module each, their
settings in :mod:`esovg_drive.driving.settings`, the world seen through
:class:`~esovg_drive.driving.world.World`. :class:`PlanningAgent` composes them.
"""

from esovg_drive.driving.agent import PlanningAgent, StepReport
from esovg_drive.driving.settings import AgentSettings
from esovg_drive.driving.world import ControlLimits, PlanningScene, Target, World

__all__ = [
    "AgentSettings", "ControlLimits", "PlanningAgent", "PlanningScene", "StepReport", "Target",
    "World",
]  # fmt: skip
