"""Random obstacle fields in the spirit of the paper's simulations (Section 3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from esovg_drive.geometry import FloatArray


@dataclass(frozen=True)
class Scene:
    """One planning query: a start, a goal and polygonal obstacles, in field units."""

    start: tuple[float, float]
    goal: tuple[float, float]
    obstacles: tuple[Polygon, ...]
    seed: int
    size: float

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)

    def vertices(self) -> list[FloatArray]:
        """Each obstacle's outline as an ``(N, 2)`` array, counter-clockwise, not closed."""
        return [
            np.asarray(shapely.geometry.polygon.orient(p).exterior.coords)[:-1]
            for p in self.obstacles
        ]


def _convex_polygon(rng: np.random.Generator, centre: FloatArray, radius: float) -> Polygon:
    n = int(rng.integers(3, 9))
    angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
    # Keep the outline fat: spread the angles at least a little.
    angles = np.sort((angles + np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)) / 2.0)
    radii = radius * rng.uniform(0.6, 1.0, n)
    pts = centre + np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
    return shapely.convex_hull(shapely.multipoints(pts))


def random_field(
    n_obstacles: int,
    seed: int,
    size: float = 500.0,
    radius: tuple[float, float] = (8.0, 18.0),
    clearance: float = 2.0,
) -> Scene:
    """``n_obstacles`` disjoint random convex polygons in a ``size`` x ``size`` square.

    Start and goal sit on the middle of the left and right sides, ``size`` apart. Obstacles
    keep ``clearance`` from each other and from the start and goal. Deterministic in ``seed``.
    """
    rng = np.random.default_rng(seed)
    start = (0.0, size / 2.0)
    goal = (size, size / 2.0)
    keep_out = [Point(start).buffer(clearance), Point(goal).buffer(clearance)]
    placed: list[Polygon] = []
    tree_geoms: list[Polygon] = []
    attempts = 0
    while len(placed) < n_obstacles:
        attempts += 1
        if attempts > 200 * max(n_obstacles, 1):
            raise RuntimeError(f"could not place {n_obstacles} obstacles in a {size} field")
        r = float(rng.uniform(*radius))
        centre = rng.uniform(r, size - r, 2)
        poly = _convex_polygon(rng, centre, r)
        if poly.area < 1e-6 or not isinstance(poly, Polygon):
            continue
        grown = poly.buffer(clearance / 2.0, quad_segs=1)
        if any(grown.intersects(k) for k in keep_out):
            continue
        if any(grown.intersects(g) for g in tree_geoms):
            continue
        placed.append(poly)
        tree_geoms.append(grown)
    return Scene(start, goal, tuple(placed), seed, size)
