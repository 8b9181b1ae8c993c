"""Agents by preset: :func:`make_agent`, and the two shipped agent classes.

:class:`PlanningAgent` (ESOVG or the full VG, every step; :mod:`esovg_drive.driving`) and
:class:`IdmAgent` (highway-env's IDM/MOBIL, a baseline; :mod:`esovg_drive.sim.baseline`,
imported only when asked for, since it needs highway-env).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from esovg_drive.driving.agent import PlanningAgent, StepReport
from esovg_drive.presets import AgentPreset, resolve_class

if TYPE_CHECKING:
    from esovg_drive.sim.baseline import IdmAgent

__all__ = ["IdmAgent", "PlanningAgent", "StepReport", "make_agent"]


def __getattr__(name: str) -> Any:
    if name == "IdmAgent":
        from esovg_drive.sim.baseline import IdmAgent

        return IdmAgent
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_agent(preset: AgentPreset) -> Any:
    """Build the agent a preset names (its ``class`` must offer ``from_preset``)."""
    cls = resolve_class(preset.agent_class)
    factory = getattr(cls, "from_preset", None)
    if factory is None:
        raise TypeError(f"{preset.agent_class}: an agent class needs a from_preset(preset) method")
    return factory(preset)
