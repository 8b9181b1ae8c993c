"""What a plan returns: its status, path, length, the obstacles it considered and the time
each phase took; and the checks of the method arguments every entry point shares."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from esovg_drive.geometry import FloatArray, IntArray, InvalidInputError

#: Planner methods: the paper's ESOVG, ESOVG that adds colliding obstacles instead of
#: widening, and the conventional full visibility graph.
METHODS = ("esovg", "esovg-add", "vg")


class PlanStatus(StrEnum):
    """Why a plan ended: a path was found, or the reason it could not be."""

    FOUND = "found"
    START_IN_OBSTACLE = "start_in_obstacle"
    GOAL_IN_OBSTACLE = "goal_in_obstacle"
    START_OUTSIDE_REGION = "start_outside_region"
    GOAL_OUTSIDE_REGION = "goal_outside_region"
    NO_PATH = "no_path"


@dataclass(frozen=True)
class PlanTimings:
    """Wall-clock seconds spent in each phase of one ``plan`` call."""

    prepare_s: float = 0.0
    """Input checks, the rings and the spatial index (as built so far; the vertices are
    located as the graph needs them, in ``graph_s``)."""
    filter_s: float = 0.0
    """Equilateral-space queries (which obstacles are considered)."""
    graph_s: float = 0.0
    """Nodes and visibility edges of the graph (all iterations)."""
    search_s: float = 0.0
    """A* over the graph (all iterations)."""
    validate_s: float = 0.0
    """Checking planned paths against all obstacles."""

    @property
    def total_s(self) -> float:
        return self.prepare_s + self.filter_s + self.graph_s + self.search_s + self.validate_s


@dataclass(frozen=True)
class PlanResult:
    """The outcome of one ``plan`` call; lengths in the caller's unit, angles in degrees."""

    status: PlanStatus
    path: FloatArray
    """``(K, 2)`` vertices from start to goal; ``(0, 2)`` when no path was found."""
    length: float
    """Euclidean length of ``path``; ``inf`` when not found."""
    method: str
    rho: float
    """Final opening angle in degrees; 90.0 means the full graph (and for ``"vg"``)."""
    considered: int
    """Input obstacles considered by the final graph."""
    total: int
    """Input obstacles given."""
    widenings: int
    """Times the considered set grew (rho widened, or colliding obstacles added)."""
    n_nodes: int
    """Nodes of the final graph, start and goal included."""
    n_edges: int
    """Edges of the final graph."""
    considered_indices: IntArray = field(repr=False)
    """Indices of the considered input obstacles, ascending."""
    timings: PlanTimings = field(default_factory=PlanTimings, repr=False)

    @property
    def found(self) -> bool:
        return self.status is PlanStatus.FOUND


def readonly(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (results are frozen)."""
    array.setflags(write=False)
    return array


def check_args(method: str, rho: float, rho_step: float) -> None:
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    for name, value in (("rho", rho), ("rho_step", rho_step)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
            raise InvalidInputError(f"{name}: expected a number of degrees, got {value!r}")
    if not (math.isfinite(rho) and 0.0 < rho < 90.0):
        raise InvalidInputError(f"rho: the opening angle must lie in (0, 90) degrees, got {rho}")
    if not (math.isfinite(rho_step) and rho_step > 0.0):
        raise InvalidInputError(f"rho_step: must be a positive number of degrees, got {rho_step}")
