"""What a picture of a planning step shows, shared by the snapshots and the video overlay.

The colours (:data:`COLOURS`), the error of bad picture settings (:class:`VizError`), the
lane edges of the road (:func:`lane_lines`), the window a snapshot shows
(:func:`planning_window`), the equilateral space of a plan (:func:`_space_corners`) and the
one-line description of a step (:func:`describe_step`). Re-exported by
:mod:`esovg_drive.viz`.

Everything is in the world frame of highway-env, in metres. No plotting library is imported.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from esovg_drive.geometry import equilateral_space

RHO = "\u03c1"  # the opening angle's letter

#: Colours of the pictures, shared by the snapshots and the video overlay (RGB, 0-255).
COLOURS: dict[str, tuple[int, int, int]] = {
    "road": (205, 205, 205),
    "road_edge": (90, 90, 90),
    "lane": (255, 255, 255),
    "region": (60, 60, 60),
    "ignored": (255, 255, 255),
    "ignored_edge": (110, 110, 110),
    "considered": (70, 190, 70),
    "considered_edge": (20, 110, 20),
    "space": (0, 0, 0),
    "path": (255, 0, 255),
    "lookahead": (255, 51, 0),
    "ego": (200, 200, 0),
    "other": (100, 200, 255),
}


class VizError(ValueError):
    """Bad settings of a picture or video; the message names the setting."""


def _polygon_rings(geom: Any) -> list[np.ndarray]:
    """Exterior and interior rings of a Polygon or MultiPolygon, exteriors counter-clockwise
    and holes clockwise (so a filled path shows the holes)."""
    from shapely.geometry.polygon import orient

    parts = getattr(geom, "geoms", [geom])
    rings = []
    for part in parts:
        if part.is_empty or part.geom_type != "Polygon":
            continue
        part = orient(part, 1.0)
        rings.append(np.asarray(part.exterior.coords))
        rings.extend(np.asarray(r.coords) for r in part.interiors)
    return rings


def lane_lines(env: Any, step_m: float = 2.0) -> list[np.ndarray]:
    """The lane edges of ``env``'s road network, each a ``(K, 2)`` polyline (world, m).

    Straight lanes give their two ends, others are sampled every ``step_m`` metres; for the
    dashed lane markings of a snapshot.
    """
    network = env.unwrapped.road.network
    lines = []
    for lane in network.lanes_list():
        length = float(lane.length)
        if type(lane).__name__ == "StraightLane":
            s = np.array([0.0, length])
        else:
            s = np.linspace(0.0, length, max(2, math.ceil(length / step_m) + 1))
        for side in (-0.5, 0.5):
            pts = np.array([lane.position(si, side * lane.width_at(si)) for si in s], float)
            lines.append(pts)
    return lines


def _report_points(report: Any, scene: Any) -> np.ndarray:
    points = [np.asarray(report.path, float).reshape(-1, 2)]
    for p in (report.start, report.target, report.lookahead_point):
        if p is not None:
            points.append(np.asarray(p, float).reshape(1, 2))
    if scene is not None:
        centre = np.asarray(scene.ego.center, float).reshape(-1, 2)
        points.append(centre)
        if len(points[0]) == 0 and len(centre):  # no plan: look 60 m ahead of the ego
            heading = float(np.asarray(scene.ego.heading, float).reshape(-1)[0])
            points.append(centre[:1] + 60.0 * np.array([[math.cos(heading), math.sin(heading)]]))
    return np.vstack(points)


def planning_window(
    report: Any, scene: Any = None, margin_m: float = 12.0, min_size_m: float = 40.0
) -> tuple[float, float, float, float]:
    """``(xmin, xmax, ymin, ymax)`` in m: the ego, the path and its target with ``margin_m``
    around them, at least ``min_size_m`` wide and high, cropped to the road (plus 3 m), then
    grown to show the equilateral space, but by no more than 10 m beyond the road."""
    points = _report_points(report, scene)
    if len(points) == 0:
        return (-min_size_m / 2, min_size_m / 2, -min_size_m / 2, min_size_m / 2)
    lo = points.min(axis=0) - margin_m
    hi = points.max(axis=0) + margin_m
    grow = np.maximum(0.0, min_size_m - (hi - lo)) / 2
    lo, hi = lo - grow, hi + grow
    if scene is not None and scene.drivable is not None and not scene.drivable.is_empty:
        from shapely.geometry import box

        road = scene.drivable.intersection(box(lo[0], lo[1], hi[0], hi[1]))
        if not road.is_empty:
            road_lo, road_hi = np.array(road.bounds[:2]), np.array(road.bounds[2:])
            lo = np.maximum(lo, road_lo - 3.0)
            hi = np.minimum(hi, road_hi + 3.0)
            space = _space_corners(report)
            if space is not None:
                lo = np.minimum(lo, np.maximum(space.min(axis=0) - 2.0, road_lo - 10.0))
                hi = np.maximum(hi, np.minimum(space.max(axis=0) + 2.0, road_hi + 10.0))
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _space_corners(report: Any) -> np.ndarray | None:
    """The equilateral space Sp-C1-Tp-C2 of the plan at its final rho, or None (no target,
    no rho, or the full graph at 90 degrees)."""
    rho = float(report.rho_deg)
    if report.start is None or report.target is None or not 0.0 < rho < 90.0:
        return None
    start = np.asarray(report.start, float)
    target = np.asarray(report.target, float)
    if not np.all(np.isfinite([*start, *target])) or np.array_equal(start, target):
        return None
    return equilateral_space(start, target, rho)


def describe_step(report: Any, step: int | None = None) -> str:
    """One line: step, final rho, polygons considered of total, status."""
    parts = [] if step is None else [f"step {step}"]
    rho = float(report.rho_deg)
    if not math.isfinite(rho) and not len(report.polygons) and report.status == "idm":
        parts.append("IDM agent: no plan (road and vehicles only)")
        return "  ·  ".join(parts)
    if math.isfinite(rho):
        parts.append(f"full graph ({RHO} = 90°)" if rho >= 90.0 else f"{RHO} = {rho:g}°")
    parts.append(
        f"{report.obstacles_considered} of {report.obstacles_total} C-space polygons considered"
    )
    parts.append(report.status)
    return "  ·  ".join(parts)
