"""Snapshots of one planning step with matplotlib, in the spirit of the paper's Figure 3.

:func:`draw_planning_step` draws, in this order, the road and the region planned in, every
C-space polygon (the ones ESOVG considered in green, the ignored ones white), the vehicles,
the equilateral space Sp-C1-Tp-C2 at the final opening angle, the path with the pure-pursuit
look-ahead point and the target, then the axes, title and legend; each layer is one function
below. :func:`save_snapshot` saves it as a PNG, headless (matplotlib's Agg backend).
Re-exported by :mod:`esovg_drive.viz`.

World frame of highway-env, in metres, y down the screen. matplotlib is imported inside the
functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from esovg_drive.cspace import box_corners
from esovg_drive.viz_plan import (
    COLOURS,
    RHO,
    VizError,
    _polygon_rings,
    _space_corners,
    describe_step,
    lane_lines,
    planning_window,
)

#: ``(xmin, xmax, ymin, ymax)`` in m.
Window = tuple[float, float, float, float]


def _rgb(name: str, alpha: float | None = None) -> tuple[float, ...]:
    rgb = tuple(c / 255 for c in COLOURS[name])
    return rgb if alpha is None else (*rgb, alpha)


def _outside(window: Window, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Whether the box ``x0..x1`` by ``y0..y1`` lies wholly outside ``window``."""
    xmin, xmax, ymin, ymax = window
    return x1 < xmin or x0 > xmax or y1 < ymin or y0 > ymax


def _add_rings(ax: Any, geom: Any, **kw: Any) -> Any:
    """A filled patch of the rings of a (Multi)Polygon on ``ax`` (holes show); None if empty."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    rings = _polygon_rings(geom)
    if not rings:
        return None
    verts = np.vstack(rings)
    codes = np.concatenate(
        [[MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 2) + [MplPath.CLOSEPOLY] for r in rings]
    )
    return ax.add_patch(PathPatch(MplPath(verts, codes), **kw))


def _view(window: Window) -> Any:
    """The box of ``window`` plus 5 m, to clip the road and the lanes to."""
    from shapely.geometry import box

    xmin, xmax, ymin, ymax = window
    return box(xmin - 5, ymin - 5, xmax + 5, ymax + 5)


def _draw_road(ax: Any, scene: Any, window: Window) -> None:
    """The drivable area in view."""
    if scene is not None and scene.drivable is not None:
        _add_rings(
            ax,
            scene.drivable.intersection(_view(window)),
            facecolor=_rgb("road"),
            edgecolor=_rgb("road_edge"),
            lw=1.2,
            zorder=0,
            label="drivable area",
        )


def _draw_lanes(ax: Any, lanes: Sequence[np.ndarray], window: Window) -> None:
    """The lane edges in view, dashed."""
    from shapely.geometry import LineString

    if not lanes:
        return
    view = _view(window)
    for line in lanes:
        clipped = LineString(line).intersection(view)
        for part in getattr(clipped, "geoms", [clipped]):
            if part.geom_type == "LineString" and not part.is_empty:
                xy = np.asarray(part.coords)
                ax.plot(xy[:, 0], xy[:, 1], color=_rgb("lane"), lw=0.9, ls=(0, (6, 6)), zorder=1)


def _draw_region(ax: Any, report: Any) -> None:
    """The region planned in, dashed."""
    if report.region is not None and not report.region.is_empty:
        _add_rings(
            ax,
            report.region,
            facecolor="none",
            edgecolor=_rgb("region"),
            lw=0.9,
            ls=(0, (2, 2)),
            zorder=2,
            label="region (road shrunk by the ego's half width)",
        )


def _draw_polygons(ax: Any, report: Any, window: Window) -> None:
    """The C-space polygons in view: the ones ESOVG considered green, the others white."""
    considered = set(np.asarray(report.considered_indices, int).tolist())
    labelled = {"considered": False, "ignored": False}
    for k, polygon in enumerate(report.polygons):
        if _outside(window, *polygon.bounds):
            continue  # out of view (and out of the legend)
        kind, text = (
            ("considered", "C-space polygon considered by ESOVG")
            if k in considered
            else ("ignored", "C-space polygon ignored")
        )
        _add_rings(
            ax,
            polygon,
            facecolor=_rgb(kind, 0.75 if kind == "considered" else 0.9),
            edgecolor=_rgb(f"{kind}_edge"),
            lw=1.0,
            zorder=3,
            label=None if labelled[kind] else text,
        )
        labelled[kind] = True


def _draw_vehicles(ax: Any, scene: Any, window: Window) -> None:
    """The boxes of the other vehicles and of the ego that are in view."""
    from matplotlib.patches import Polygon as PolygonPatch

    if scene is None:
        return
    for boxes, colour, label in (
        (scene.others, "other", "other vehicles"),
        (scene.ego, "ego", "ego vehicle"),
    ):
        if not len(boxes):
            continue
        corners = box_corners(boxes.center, boxes.heading, boxes.length, boxes.width)
        shown = False
        for c in corners:
            if _outside(window, c[:, 0].min(), c[:, 1].min(), c[:, 0].max(), c[:, 1].max()):
                continue
            ax.add_patch(
                PolygonPatch(
                    c,
                    closed=True,
                    facecolor=_rgb(colour),
                    edgecolor=(0.1, 0.1, 0.1),
                    lw=0.8,
                    zorder=5,
                    label=None if shown else label,
                )
            )
            shown = True


def _draw_space(ax: Any, report: Any) -> None:
    """The outline of the equilateral space Sp-C1-Tp-C2, its corners named outside it."""
    space = _space_corners(report)
    if space is None:
        return
    ring = np.vstack([space, space[:1]])
    ax.plot(
        ring[:, 0],
        ring[:, 1],
        color=_rgb("space"),
        lw=1.3,
        zorder=6,
        label=f"equilateral space Sp-C1-Tp-C2 ({RHO} = {float(report.rho_deg):g}°)",
    )
    middle = space.mean(axis=0)
    for name, point in zip(("Sp", "C1", "Tp", "C2"), space, strict=True):
        away = point - middle
        away = away / max(float(np.hypot(*away)), 1e-9)
        dx, dy = 9.0 * away[0], -9.0 * away[1]  # display points; the y axis points down
        ax.annotate(
            name,
            point,
            xytext=(dx, dy),
            textcoords="offset points",
            ha="left" if dx > 3 else "right" if dx < -3 else "center",
            va="bottom" if dy > 3 else "top" if dy < -3 else "center",
            fontsize=9,
            fontweight="bold",
            zorder=9,
        )


def _draw_path(ax: Any, report: Any) -> None:
    """The planned path, the pure-pursuit look-ahead point and the target."""
    path = np.asarray(report.path, float).reshape(-1, 2)
    if len(path) >= 2:
        ax.plot(
            path[:, 0],
            path[:, 1],
            color=_rgb("path"),
            lw=2.2,
            marker="o",
            ms=3.5,
            zorder=7,
            label="planned path",
        )
    if report.lookahead_point is not None:
        la = np.asarray(report.lookahead_point, float)
        ax.plot(
            [la[0]],
            [la[1]],
            marker="o",
            ms=8,
            color=_rgb("lookahead"),
            mec="black",
            mew=0.8,
            ls="none",
            zorder=8,
            label="pure-pursuit look-ahead point",
        )
    if report.target is not None:
        tp = np.asarray(report.target, float)
        ax.plot([tp[0]], [tp[1]], marker="X", ms=8, color="black", ls="none", zorder=8)


def _finish_axes(ax: Any, window: Window, title: str, legend: bool) -> None:
    """Limits (y down), equal aspect, axis labels, the title and the legend below."""
    xmin, xmax, ymin, ymax = window
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymax, ymin)  # y down, as highway-env draws it
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=11)
    if legend:
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(
                handles,
                labels,
                loc="upper center",
                bbox_to_anchor=(0.5, -0.15),
                ncol=3,
                fontsize=8,
                frameon=False,
            )


def draw_planning_step(
    ax: Any,
    report: Any,
    scene: Any = None,
    *,
    step: int | None = None,
    lanes: Sequence[np.ndarray] = (),
    window: Window | None = None,
    legend: bool = True,
    title: str | None = None,
) -> Any:
    """Draw one planning step on the matplotlib axes ``ax`` (world frame, m; y down).

    Parameters
    ----------
    report
        A :class:`esovg_drive.agents.StepReport` (``agent.last``): its ``polygons``,
        ``considered_indices``, ``region``, ``path``, ``start``, ``target``,
        ``lookahead_point``, ``rho_deg`` and counts are drawn; missing ones are skipped.
    scene
        The env's ``planning_scene()`` at that step, for the road and the vehicle boxes.
    step
        The step number for the title.
    lanes
        Lane edge polylines (:func:`lane_lines`), drawn dashed.
    window
        ``(xmin, xmax, ymin, ymax)`` in m; default :func:`planning_window`.

    Returns the axes.
    """
    window = window or planning_window(report, scene)
    ax.set_facecolor((0.96, 0.96, 0.93))
    _draw_road(ax, scene, window)
    _draw_lanes(ax, lanes, window)
    _draw_region(ax, report)
    _draw_polygons(ax, report, window)
    _draw_vehicles(ax, scene, window)
    _draw_space(ax, report)
    _draw_path(ax, report)
    _finish_axes(ax, window, describe_step(report, step) if title is None else title, legend)
    return ax


def save_snapshot(
    path: Path | str,
    env: Any,
    agent: Any,
    step: int | None = None,
    *,
    scene: Any = None,
    report: Any = None,
    lanes: Sequence[np.ndarray] | None = None,
    width_in: float = 11.0,
    dpi: int = 110,
) -> Path:
    """Save the planning step of ``agent.last`` in ``env`` (call it between ``agent.act``
    and ``env.step``) as a PNG at ``path``; returns the path.

    Headless: it draws on a bare matplotlib ``Figure`` (rendered by Agg), so it needs no
    display and leaves pyplot and its backend alone.

    ``scene`` and ``report`` override ``env.unwrapped.planning_scene()`` and ``agent.last``
    (to draw a step after the env has moved on); ``lanes`` defaults to :func:`lane_lines`.
    """
    from matplotlib.figure import Figure  # a bare Figure: Agg renders it, pyplot is untouched

    report = report if report is not None else agent.last
    if report is None:
        raise VizError("save_snapshot: the agent has not acted yet (agent.last is None)")
    scene = scene if scene is not None else env.unwrapped.planning_scene()
    lanes = lane_lines(env) if lanes is None else lanes
    window = planning_window(report, scene)
    aspect = (window[3] - window[2]) / (window[1] - window[0])
    axes_h = min(max(width_in * 0.9 * aspect, 1.6), 9.0)
    if width_in * 0.9 * aspect > axes_h:  # a tall window: narrow the figure to fit it
        width_in = max(8.0, axes_h / aspect / 0.9)
    fig = Figure(figsize=(width_in, axes_h + 1.6), dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    draw_planning_step(ax, report, scene, step=step, lanes=lanes, window=window, legend=False)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ncol = 3 if width_in >= 10 else 2
        fig.legend(
            handles, labels, loc="outside lower center", ncol=ncol, fontsize=9, frameon=False
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
