"""Random obstacle fields in the spirit of the paper's simulations (Section 3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from esovg_drive.geometry import FloatArray

LAYOUTS = ("uniform", "corridor", "walls")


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
    layout: str = "uniform",
) -> Scene:
    """``n_obstacles`` disjoint random convex polygons in a ``size`` x ``size`` square.

    Start and goal sit on the middle of the left and right sides, ``size`` apart. Obstacles
    keep ``clearance`` from each other and from the start and goal. ``layout="uniform"``
    spreads the centres over the square; ``"corridor"`` draws their distance from the base
    line from a normal law (sigma = size / 8), which crowds the straight route;
    ``"walls"`` first places three long walls across the base line (at 30, 50 and 70 % of
    the way, 4 units thick, 200 to 400 long), which force detours around their ends and make
    ESOVG widen, then spreads the other obstacles uniformly. Deterministic in ``seed``.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout: expected one of {', '.join(LAYOUTS)}, got {layout!r}")
    rng = np.random.default_rng(seed)
    start = (0.0, size / 2.0)
    goal = (size, size / 2.0)
    keep_out = [Point(start).buffer(clearance), Point(goal).buffer(clearance)]
    placed: list[Polygon] = []
    tree_geoms: list[Polygon] = []
    if layout == "walls":
        for frac in (0.3, 0.5, 0.7)[: max(0, n_obstacles)]:
            half = float(rng.uniform(100.0, 200.0)) * size / 500.0
            cy = size / 2 + float(rng.uniform(-50.0, 50.0)) * size / 500.0
            x = frac * size
            wall = shapely.box(x - 2.0, cy - half, x + 2.0, cy + half)
            placed.append(wall)
            tree_geoms.append(wall.buffer(clearance / 2.0, quad_segs=1))
    attempts = 0
    while len(placed) < n_obstacles:
        attempts += 1
        if attempts > 200 * max(n_obstacles, 1):
            raise RuntimeError(f"could not place {n_obstacles} obstacles in a {size} field")
        r = float(rng.uniform(*radius))
        centre = rng.uniform(r, size - r, 2)
        if layout == "corridor":
            centre[1] = float(np.clip(size / 2 + rng.normal(0.0, size / 8), r, size - r))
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
