"""Plane geometry of the planner: input checking, the equilateral space, entry angles.

Every coordinate is in one planar world frame, in the caller's length unit (metres in
the simulator). Obstacles are closed sets whose interiors are forbidden; obstacles that
overlap or touch act as their union: the forbidden set is the interior of their union.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]



class InvalidInputError(ValueError):
    """Bad input to the planner; the message starts with the offending argument's name."""


def as_point(value: Any, name: str) -> FloatArray:
    """Return ``value`` as a finite ``(2,)`` float array or raise naming ``name``."""
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: expected an (x, y) pair of numbers, got {value!r}"
        ) from exc
    if point.shape != (2,):
        raise InvalidInputError(f"{name}: expected an (x, y) pair, got shape {point.shape}")
    if not np.all(np.isfinite(point)):
        raise InvalidInputError(f"{name}: coordinates must be finite, got {point.tolist()}")
    return point


def _polygon_from_vertices(value: Any, name: str) -> Polygon:
    try:
        vertices = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: expected a shapely Polygon or an (N, 2) array of vertices"
        ) from exc
    if vertices.ndim != 2 or vertices.shape[1] != 2:
        raise InvalidInputError(
            f"{name}: expected an (N, 2) array of vertices, got shape {vertices.shape}"
        )
    if not np.all(np.isfinite(vertices)):
        raise InvalidInputError(f"{name}: vertex coordinates must be finite")
    if len(np.unique(vertices, axis=0)) < 3:
        raise InvalidInputError(f"{name}: a polygon needs at least 3 distinct vertices")
    return Polygon(vertices)


def _check_polygonal(geom: BaseGeometry, name: str) -> Polygon | MultiPolygon:
    if not isinstance(geom, Polygon | MultiPolygon):
        raise InvalidInputError(f"{name}: expected a Polygon or MultiPolygon, got {geom.geom_type}")
    if geom.is_empty:
        raise InvalidInputError(f"{name}: the polygon is empty")
    coords = shapely.get_coordinates(geom)
    if not np.all(np.isfinite(coords)):
        raise InvalidInputError(f"{name}: vertex coordinates must be finite")
    for part in getattr(geom, "geoms", [geom]):
        if len(np.unique(np.asarray(part.exterior.coords), axis=0)) < 3:
            raise InvalidInputError(f"{name}: a polygon needs at least 3 distinct vertices")
    if not geom.is_valid:
        raise InvalidInputError(
            f"{name}: not a valid polygon ({shapely.is_valid_reason(geom)}); "
            "self-intersecting outlines are ambiguous, split them or use shapely.make_valid"
        )
    if geom.area <= 0.0:
        raise InvalidInputError(f"{name}: the polygon has zero area")
    return geom


def as_polygon(value: Any, name: str) -> Polygon | MultiPolygon:
    """Return ``value`` (a shapely polygon or an ``(N, 2)`` vertex array) as a checked polygon."""
    if isinstance(value, BaseGeometry):
        return _check_polygonal(value, name)
    return _check_polygonal(_polygon_from_vertices(value, name), name)


def as_obstacles(obstacles: Any) -> list[Polygon | MultiPolygon]:
    """Check a sequence of obstacles; each entry is a polygon or an ``(N, 2)`` vertex array."""
    if obstacles is None:
        return []
    if isinstance(obstacles, BaseGeometry) or (
        isinstance(obstacles, np.ndarray) and obstacles.ndim == 2
    ):
        raise InvalidInputError(
            "obstacles: expected a sequence of polygons, got a single geometry; wrap it in a list"
        )
    if not isinstance(obstacles, Sequence | np.ndarray):
        try:
            obstacles = list(obstacles)
        except TypeError as exc:
            raise InvalidInputError(
                f"obstacles: expected a sequence of polygons, got {type(obstacles).__name__}"
            ) from exc
    geoms: list[Polygon | MultiPolygon] = []
    for i, item in enumerate(obstacles):
        if isinstance(item, BaseGeometry):
            if not isinstance(item, Polygon | MultiPolygon):
                raise InvalidInputError(
                    f"obstacles[{i}]: expected a Polygon or MultiPolygon, got {item.geom_type}"
                )
            geoms.append(item)
        else:
            geoms.append(_polygon_from_vertices(item, f"obstacles[{i}]"))
    if not geoms:
        return geoms
    # Vectorised screening; the slow per-polygon check only runs to word an error.
    array = np.asarray(geoms, dtype=object)
    coords, owner = shapely.get_coordinates(array, return_index=True)
    finite = np.ones(len(geoms), dtype=bool)
    finite[owner[~np.all(np.isfinite(coords), axis=1)]] = False
    good = finite & shapely.is_valid(array) & (shapely.area(array) > 0.0)
    for i in np.flatnonzero(~good).tolist():
        _check_polygonal(geoms[i], f"obstacles[{i}]")
        raise InvalidInputError(f"obstacles[{i}]: not a valid polygon")  # pragma: no cover
    return geoms


def as_region(region: Any) -> Polygon | MultiPolygon | None:
    """Check the optional region the path must stay inside (``None``: the unbounded plane)."""
    if region is None:
        return None
    return as_polygon(region, "region")


def equilateral_space(start: FloatArray, goal: FloatArray, rho_deg: float) -> FloatArray:
    """Corners ``Sp, C1, Tp, C2`` of the paper's equilateral space, shape ``(4, 2)``.

    The lines leaving the start Sp and the target Tp at the opening angle ``rho_deg``
    (degrees) to the base line Sp-Tp meet on the mid-line at C1 and C2, at a distance
    ``|Sp Tp| / 2 * tan(rho)`` from the mid-point.

    >>> equilateral_space(np.array([0.0, 0.0]), np.array([2.0, 0.0]), 45.0).round(12)
    array([[ 0.,  0.],
           [ 1.,  1.],
           [ 2.,  0.],
           [ 1., -1.]])
    """
    # Plain floats (the same operations as on arrays, a tenth of the time at this size).
    (sx, sy), (gx, gy) = (
        np.asarray(start, dtype=float).tolist(),
        np.asarray(goal, dtype=float).tolist(),
    )
    nx, ny = -(gy - sy), gx - sx  # the base line Sp-Tp turned left
    mx, my = 0.5 * (sx + gx), 0.5 * (sy + gy)
    half = 0.5 * math.tan(math.radians(rho_deg))
    return np.array(
        [[sx, sy], [mx + half * nx, my + half * ny], [gx, gy], [mx - half * nx, my - half * ny]]
    )


def entry_angles(
    start: FloatArray,
    goal: FloatArray,
    a: FloatArray,
    b: FloatArray,
    owner: IntArray,
    n_owners: int,
) -> FloatArray:
    """Per obstacle, the opening angle (degrees) at which it enters the equilateral space.

    ``a``, ``b`` are the ``(E, 2)`` ends of the obstacles' edges and ``owner`` their
    obstacle. The space at ``rho`` is the points seen from Sp and from Tp within ``rho``
    of the base line; an obstacle first meets it at one of its vertices or where one of
    its edges crosses the mid-line (the corners C1, C2 move along it), and at once (0)
    when it meets the base line between Sp and Tp. Obstacles that never enter before
    90 degrees get 90 or more. Float estimates: callers confirm them with the space itself.
    """
    out = np.full(n_owners, 180.0)
    if len(a) == 0:
        return out
    base = goal - start
    length = float(np.hypot(*base))
    t = base / length

    def frame(p: FloatArray) -> tuple[FloatArray, FloatArray]:
        rel = p - start
        return rel @ t, rel[:, 1] * t[0] - rel[:, 0] * t[1]
    ua, va = frame(a)
    ub, vb = frame(b)
    av = np.abs(va)
    seen = np.maximum(np.arctan2(av, ua), np.arctan2(av, length - ua))
    with np.errstate(all="ignore"):
        half = 0.5 * length
        crosses_mid = np.sign(ua - half) * np.sign(ub - half) <= 0
        s = (half - ua) / (ub - ua)
        v_mid = np.where(ua != ub, va + (vb - va) * s, np.minimum(np.abs(va), np.abs(vb)))
        mid = np.where(crosses_mid, np.arctan2(2.0 * np.abs(v_mid), length), np.inf)
        u_base = ua + (ub - ua) * (-va / (vb - va))
        proper = (np.sign(va) * np.sign(vb) <= 0) & (va != vb) & (u_base >= 0) & (u_base <= length)
    along = (va == 0) & (vb == 0) & (np.maximum(ua, ub) >= 0) & (np.minimum(ua, ub) <= length)
    on_base = proper | along
    angle = np.degrees(np.minimum(seen, mid))
    angle[on_base] = 0.0
    np.minimum.at(out, owner, angle)
    return out
