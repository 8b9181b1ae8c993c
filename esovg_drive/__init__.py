"""esovg-drive: exact Equilateral Space Oriented Visibility Graph planning for driving.

The planner core imports numpy and shapely only. Importing the package also registers the
``esovg_drive/*`` gymnasium environments (names only: highway-env is imported when an
environment is made); the simulator glue lives in ``esovg_drive.sim``.
"""

import importlib.util as _importlib_util

from esovg_drive.geometry import InvalidInputError, equilateral_space
from esovg_drive.planner import (
    METHODS,
    PlanResult,
    PlanStatus,
    PlanTimings,
    PreparedObstacles,
    plan,
    plan_many,
    prepare,
)

__all__ = [
    "METHODS",
    "InvalidInputError",
    "PlanResult",
    "PlanStatus",
    "PlanTimings",
    "PreparedObstacles",
    "equilateral_space",
    "plan",
    "plan_many",
    "prepare",
]

__version__ = "0.1.0"

if _importlib_util.find_spec("gymnasium") is not None:
    from esovg_drive.sim import register_envs as _register_envs

    _register_envs()
