"""esovg-drive: exact Equilateral Space Oriented Visibility Graph planning for driving.

The planner core (this package's top level) imports numpy and shapely only; the simulator
glue lives in ``esovg_drive.sim`` and is imported on demand.
"""

from esovg_drive.geometry import InvalidInputError, equilateral_space
from esovg_drive.planner import METHODS, PlanResult, PlanStatus, PlanTimings, plan

__all__ = [
    "METHODS",
    "InvalidInputError",
    "PlanResult",
    "PlanStatus",
    "PlanTimings",
    "equilateral_space",
    "plan",
]

__version__ = "0.1.0"
