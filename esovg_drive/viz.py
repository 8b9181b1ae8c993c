"""Pictures and video of the planner at work (an edge module: matplotlib, Pillow, the viewer).

* :func:`draw_planning_step` draws one planning step in the spirit of the paper's Figure 3:
  the road and the region planned in, every C-space polygon (the ones ESOVG considered in
  green, the ignored ones white), the equilateral space Sp-C1-Tp-C2 at the final opening
  angle, the path, the pure-pursuit look-ahead point and the vehicles;
  :func:`save_snapshot` saves it as a PNG, headless (matplotlib's Agg backend).
* :func:`overlay_plan` draws the plan onto a frame of ``env.render()`` in the frame's
  pixels; :func:`render_frame` renders and overlays in one go.
* :class:`Recording` is an ``ObserverFactory`` for :func:`esovg_drive.runner.run`: snapshot
  PNGs at evenly spaced steps and one video per episode (GIF, or MP4 through ``ffmpeg``).

Everything is in the world frame of highway-env, in metres. Its y axis points down the
screen, and the pictures keep it so: they look like the simulator's frames.

matplotlib and Pillow are imported inside the functions, so ``import esovg_drive`` (and this
module) stays free of them.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np

from esovg_drive.cspace import box_corners
from esovg_drive.geometry import equilateral_space

VIDEO_FORMATS = ("gif", "mp4")
RHO = "\u03c1"  # the opening angle's letter
#: GIF frame delays are whole centiseconds, and browsers slow down delays under 20 ms.
GIF_MAX_FPS = 50.0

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


def _rgb(name: str, alpha: float | None = None) -> tuple[float, ...]:
    rgb = tuple(c / 255 for c in COLOURS[name])
    return rgb if alpha is None else (*rgb, alpha)


# -- geometry helpers ------------------------------------------------------------------------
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


# -- snapshots (matplotlib) ------------------------------------------------------------------
def draw_planning_step(
    ax: Any,
    report: Any,
    scene: Any = None,
    *,
    step: int | None = None,
    lanes: Sequence[np.ndarray] = (),
    window: tuple[float, float, float, float] | None = None,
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
    from matplotlib.patches import PathPatch
    from matplotlib.patches import Polygon as PolygonPatch
    from matplotlib.path import Path as MplPath

    def patch(geom: Any, **kw: Any) -> Any:
        rings = _polygon_rings(geom)
        if not rings:
            return None
        verts = np.vstack(rings)
        codes = np.concatenate(
            [
                [MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 2) + [MplPath.CLOSEPOLY]
                for r in rings
            ]
        )
        return ax.add_patch(PathPatch(MplPath(verts, codes), **kw))

    xmin, xmax, ymin, ymax = window or planning_window(report, scene)
    ax.set_facecolor((0.96, 0.96, 0.93))
    if scene is not None and scene.drivable is not None:
        from shapely.geometry import box

        road = scene.drivable.intersection(box(xmin - 5, ymin - 5, xmax + 5, ymax + 5))
        patch(
            road,
            facecolor=_rgb("road"),
            edgecolor=_rgb("road_edge"),
            lw=1.2,
            zorder=0,
            label="drivable area",
        )
    if lanes:
        from shapely.geometry import LineString, box

        view = box(xmin - 5, ymin - 5, xmax + 5, ymax + 5)
        for line in lanes:
            clipped = LineString(line).intersection(view)
            for part in getattr(clipped, "geoms", [clipped]):
                if part.geom_type == "LineString" and not part.is_empty:
                    xy = np.asarray(part.coords)
                    ax.plot(
                        xy[:, 0], xy[:, 1], color=_rgb("lane"), lw=0.9, ls=(0, (6, 6)), zorder=1
                    )
    if report.region is not None and not report.region.is_empty:
        patch(
            report.region,
            facecolor="none",
            edgecolor=_rgb("region"),
            lw=0.9,
            ls=(0, (2, 2)),
            zorder=2,
            label="region (road shrunk by the ego's half width)",
        )

    considered = set(np.asarray(report.considered_indices, int).tolist())
    labelled = {"considered": False, "ignored": False}
    for k, polygon in enumerate(report.polygons):
        px0, py0, px1, py1 = polygon.bounds
        if px1 < xmin or px0 > xmax or py1 < ymin or py0 > ymax:
            continue  # out of view (and out of the legend)
        kind, text = (
            ("considered", "C-space polygon considered by ESOVG")
            if k in considered
            else ("ignored", "C-space polygon ignored")
        )
        patch(
            polygon,
            facecolor=_rgb(kind, 0.75 if kind == "considered" else 0.9),
            edgecolor=_rgb(f"{kind}_edge"),
            lw=1.0,
            zorder=3,
            label=None if labelled[kind] else text,
        )
        labelled[kind] = True

    if scene is not None:
        for boxes, colour, label in (
            (scene.others, "other", "other vehicles"),
            (scene.ego, "ego", "ego vehicle"),
        ):
            if not len(boxes):
                continue
            corners = box_corners(boxes.center, boxes.heading, boxes.length, boxes.width)
            shown = False
            for c in corners:
                if c[:, 0].max() < xmin or c[:, 0].min() > xmax:
                    continue
                if c[:, 1].max() < ymin or c[:, 1].min() > ymax:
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

    space = _space_corners(report)
    if space is not None:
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

    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymax, ymin)  # y down, as highway-env draws it
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(describe_step(report, step) if title is None else title, fontsize=11)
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


# -- video overlay (Pillow) ------------------------------------------------------------------
def overlay_plan(
    frame: np.ndarray,
    report: Any,
    origin: Sequence[float],
    scaling: float,
    caption: str | None = None,
) -> np.ndarray:
    """Draw the plan of ``report`` onto an ``(H, W, 3)`` uint8 frame; returns a new frame.

    ``origin`` (m) and ``scaling`` (px/m) are the viewer's world-to-pixel map
    (highway-env's ``WorldSurface``: ``px = (x - origin) * scaling``), so the drawing sits on
    the road of the frame. Drawn: C-space polygons (considered ones green, ignored ones
    white, translucent), the equilateral space, the path and the look-ahead point, and
    ``caption`` in the top-left corner.
    """
    from PIL import Image, ImageDraw

    ox, oy = float(origin[0]), float(origin[1])
    s = float(scaling)

    def pix(points: Any) -> list[tuple[float, float]]:
        p = np.asarray(points, float).reshape(-1, 2)
        return [((x - ox) * s, (y - oy) * s) for x, y in p.tolist()]

    base = Image.fromarray(np.ascontiguousarray(frame[..., :3]), "RGB").convert("RGBA")
    layer = Image.new("RGBA", base.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    considered = set(np.asarray(report.considered_indices, int).tolist())
    for k, polygon in enumerate(report.polygons):
        fill, edge = (
            ("considered", "considered_edge") if k in considered else ("ignored", "ignored")
        )
        for ring in _polygon_rings(polygon):
            draw.polygon(pix(ring), fill=(*COLOURS[fill], 80), outline=(*COLOURS[edge], 230))
    space = _space_corners(report)
    if space is not None:
        draw.line(pix(np.vstack([space, space[:1]])), fill=(*COLOURS["space"], 200), width=1)
    out = Image.alpha_composite(base, layer)
    draw = ImageDraw.Draw(out)
    path = np.asarray(report.path, float).reshape(-1, 2)
    if len(path) >= 2:
        draw.line(pix(path), fill=(*COLOURS["path"], 255), width=2, joint="curve")
    if report.lookahead_point is not None:
        (x, y) = pix(report.lookahead_point)[0]
        draw.ellipse(
            (x - 3, y - 3, x + 3, y + 3), fill=(*COLOURS["lookahead"], 255), outline=(0, 0, 0, 255)
        )
    if caption:
        left, top, right, bottom = draw.textbbox((4, 3), caption)
        draw.rectangle((left - 3, top - 2, right + 3, bottom + 2), fill=(0, 0, 0, 255))
        draw.text((4, 3), caption, fill=(255, 255, 255, 255))
    return np.asarray(out.convert("RGB"))


def render_frame(env: Any, agent: Any = None, step: int | None = None) -> np.ndarray:
    """``env.render()`` (the env made with ``render_mode="rgb_array"``) with the plan of
    ``agent.last`` drawn on, ``(H, W, 3)`` uint8. Call it between ``agent.act`` and
    ``env.step`` so the plan matches the frame."""
    frame = env.render()
    if frame is None:
        raise VizError('render_mode: the env must be made with render_mode="rgb_array"')
    report = getattr(agent, "last", None)
    if report is None:
        return np.asarray(frame)
    surface = env.unwrapped.viewer.sim_surface
    return overlay_plan(
        np.asarray(frame),
        report,
        surface.origin,
        surface.scaling,
        caption=describe_step(report, step).replace("  ·  ", "  ").replace(RHO, "rho"),
    )


# -- video writers ---------------------------------------------------------------------------
def _gif_palette() -> Any:
    """A fixed 256-colour palette: the 6x6x6 colour cube and 40 greys."""
    from PIL import Image

    levels = (0, 51, 102, 153, 204, 255)
    colours = [(r, g, b) for r in levels for g in levels for b in levels]
    colours += [(v, v, v) for v in np.linspace(0, 255, 40).round().astype(int).tolist()]
    image = Image.new("P", (1, 1))
    image.putpalette([c for rgb in colours for c in rgb])
    return image


class GifWriter:
    """Writes a looping GIF frame by frame (one frame in memory at a time).

    Frames are mapped without dithering onto a fixed palette (:func:`_gif_palette`); the
    frame delay is ``1 / fps`` rounded to whole centiseconds.
    """

    def __init__(self, path: Path, fps: float) -> None:
        if not 0 < fps <= GIF_MAX_FPS:
            raise VizError(f"fps: must be in (0, {GIF_MAX_FPS:g}] for a GIF, got {fps!r}")
        self.path = Path(path)
        self.delay_ms = max(20, 10 * round(100.0 / fps))
        self.n_frames = 0
        self._palette = _gif_palette()
        self._fp: IO[bytes] | None = None
        self._size: tuple[int, int] | None = None

    def write(self, frame: np.ndarray) -> None:
        """Append one ``(H, W, 3)`` uint8 RGB frame (resized to the first frame's size)."""
        from PIL import GifImagePlugin, Image

        image = Image.fromarray(np.ascontiguousarray(frame[..., :3]), "RGB")
        if self._size is not None and image.size != self._size:
            image = image.resize(self._size)
        im = image.quantize(palette=self._palette, dither=Image.Dither.NONE)
        if self._fp is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fp = self._partial.open("wb")
            self._size = image.size
            header, _ = GifImagePlugin.getheader(im, info={"loop": 0, "duration": self.delay_ms})
            for chunk in header:
                self._fp.write(chunk)
        for chunk in GifImagePlugin.getdata(im, duration=self.delay_ms):
            self._fp.write(chunk)
        self.n_frames += 1

    @property
    def _partial(self) -> Path:
        return self.path.with_name(self.path.name + ".part")

    def close(self) -> None:
        """Write the trailer and move the file into place (a killed writer leaves only a
        ``.part`` file, never a truncated GIF under the final name)."""
        if self._fp is not None:
            self._fp.write(b";")
            self._fp.close()
            self._fp = None
            self._partial.replace(self.path)


def find_ffmpeg() -> str | None:
    """The ``ffmpeg`` executable: on PATH, else imageio-ffmpeg's if that is installed."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        try:
            import imageio_ffmpeg  # type: ignore[import-not-found]

            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except Exception:
            exe = None
    return exe


class Mp4Writer:
    """Streams frames into ``ffmpeg`` (H.264, yuv420p); needs ``ffmpeg`` (:func:`find_ffmpeg`)."""

    def __init__(self, path: Path, fps: float) -> None:
        exe = find_ffmpeg()
        if exe is None:
            raise VizError(
                "video_format: mp4 needs ffmpeg on PATH (not found); use the gif format "
                "(--video-format gif) or install ffmpeg"
            )
        if not fps > 0:
            raise VizError(f"fps: must be positive, got {fps!r}")
        self.path = Path(path)
        self.fps = float(fps)
        self.exe = exe
        self.n_frames = 0
        self._proc: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None
        self._size: tuple[int, int] | None = None

    def write(self, frame: np.ndarray) -> None:
        """Pipe one ``(H, W, 3)`` uint8 RGB frame to ffmpeg (all frames share one size)."""
        frame = np.ascontiguousarray(frame[..., :3], dtype=np.uint8)
        h, w = frame.shape[:2]
        if self._proc is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._size = (w, h)
            self._log = tempfile.TemporaryFile()  # noqa: SIM115  (closed in close())
            cmd = [
                self.exe,
                "-loglevel",
                "error",
                "-y",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
                "-s",
                f"{w}x{h}",
                "-r",
                f"{self.fps:g}",
                "-i",
                "-",
                "-vf",
                "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                "-c:v",
                "libx264",
                "-pix_fmt",
                "yuv420p",
                str(self.path),
            ]
            self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=self._log)
        if (w, h) != self._size:
            raise VizError(f"frame size changed from {self._size} to {(w, h)}")
        assert self._proc.stdin is not None
        self._proc.stdin.write(frame.tobytes())
        self.n_frames += 1

    def close(self) -> None:
        """Finish the file; raises ``VizError`` with ffmpeg's log when it failed."""
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        assert proc.stdin is not None
        log = b""
        try:
            with contextlib.suppress(BrokenPipeError):  # ffmpeg died: its code says why
                proc.stdin.close()
            code = proc.wait()
        finally:
            if self._log is not None:
                self._log.seek(0)
                log = self._log.read()
                self._log.close()
                self._log = None
        if code != 0:
            raise VizError(f"ffmpeg failed ({code}) writing {self.path}: {log.decode()[-500:]}")


# -- the observer ----------------------------------------------------------------------------
def snapshot_steps(n: int, limit: int | None, stride: int = 15) -> tuple[int, ...]:
    """The steps of ``n`` snapshots in an episode of at most ``limit`` steps.

    The middles of ``n`` equal parts of the episode, ``floor((i + 1/2) limit / n)``; all
    steps when ``n >= limit``; with no known limit, every ``stride``-th step from 0.

    >>> snapshot_steps(3, 600)
    (100, 300, 500)
    >>> snapshot_steps(2, None)
    (0, 15)
    """
    if n <= 0:
        return ()
    if limit is None:
        return tuple(i * stride for i in range(n))
    if n >= limit:
        return tuple(range(limit))
    return tuple(sorted({int((i + 0.5) * limit / n) for i in range(n)}))


def episode_step_limit(env: Any, max_steps: int | None) -> int | None:
    """Steps an episode of ``env`` can last: ``max_steps``, or the env's ``duration`` times
    its policy frequency, whichever is smaller (None when neither is known)."""
    config = getattr(env.unwrapped, "config", {}) or {}
    limits = [] if max_steps is None else [int(max_steps)]
    if "duration" in config:
        limits.append(round(float(config["duration"]) * float(config.get("policy_frequency", 1))))
    return min(limits) if limits else None


@dataclass(frozen=True)
class Recording:
    """Snapshots and video of a run: an ``ObserverFactory`` for :func:`~esovg_drive.runner.run`.

    Attributes
    ----------
    snapshots
        PNG snapshots per episode, at the steps :func:`snapshot_steps` gives for the episode's
        step limit (:func:`episode_step_limit`), into ``OUT/snapshots/ep{episode:03d}_step
        {step:04d}.png``. An episode that ends sooner also gets one of its last step.
    video_dir
        Folder of one video per episode, ``episode_{episode:03d}.gif`` (or ``.mp4``), the
        simulator's frames with the plan drawn on; None for no video.
    video_format
        ``"gif"`` (Pillow) or ``"mp4"`` (needs ``ffmpeg``).
    fps
        Frames per second of the video; None: the env's policy frequency (real time).
    max_steps
        The run's cap on steps per episode (to space the snapshots), or None.
    """

    snapshots: int = 0
    video_dir: Path | None = None
    video_format: Literal["gif", "mp4"] = "gif"
    fps: float | None = None
    max_steps: int | None = None
    render_mode: str | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        if not isinstance(self.snapshots, int) or self.snapshots < 0:
            raise VizError(f"snapshots: must be a non-negative integer, got {self.snapshots!r}")
        if self.video_format not in VIDEO_FORMATS:
            raise VizError(
                f"video_format: must be one of {', '.join(VIDEO_FORMATS)}, "
                f"got {self.video_format!r}"
            )
        if self.fps is not None:
            top = GIF_MAX_FPS if self.video_format == "gif" else math.inf
            if not 0 < self.fps <= top:
                raise VizError(
                    f"fps: must be in (0, {top:g}] for {self.video_format}, got {self.fps!r}"
                )
        if self.video_dir is not None:
            object.__setattr__(self, "video_dir", Path(self.video_dir))
            object.__setattr__(self, "render_mode", "rgb_array")

    def video_path(self, episode: int) -> Path | None:
        """Where the video of ``episode`` goes (None without video)."""
        if self.video_dir is None:
            return None
        return self.video_dir / f"episode_{episode:03d}.{self.video_format}"

    def __call__(self, out: Path, episode: int) -> RecordingObserver:
        """The observer of ``episode`` of a run writing into ``out``."""
        return RecordingObserver(self, Path(out), episode)


class RecordingObserver:
    """The :class:`Recording` of one episode (a ``StepObserver``)."""

    def __init__(self, settings: Recording, out: Path, episode: int) -> None:
        self.settings = settings
        self.out = Path(out)
        self.episode = episode
        self.snapshot_dir = self.out / "snapshots"
        self.saved: list[Path] = []
        self._steps: frozenset[int] = frozenset()
        self._lanes: list[np.ndarray] | None = None
        self._last: tuple[Any, Any, int] | None = None
        self._writer: GifWriter | Mp4Writer | None = None

    def on_reset(self, env: Any, agent: Any, episode: int) -> None:
        s = self.settings
        if s.snapshots:
            limit = episode_step_limit(env, s.max_steps)
            self._steps = frozenset(snapshot_steps(s.snapshots, limit))
            self._lanes = lane_lines(env)
        path = s.video_path(episode)
        if path is not None:
            config = getattr(env.unwrapped, "config", {}) or {}
            fps = s.fps if s.fps is not None else float(config.get("policy_frequency", 15))
            if s.video_format == "gif":
                self._writer = GifWriter(path, min(fps, GIF_MAX_FPS))
            else:
                self._writer = Mp4Writer(path, fps)

    def _snapshot_path(self, step: int) -> Path:
        return self.snapshot_dir / f"ep{self.episode:03d}_step{step:04d}.png"

    def on_step(self, env: Any, agent: Any, episode: int, step: int) -> None:
        if self._steps:
            scene = env.unwrapped.planning_scene()
            report = agent.last
            self._last = (report, scene, step)
            if step in self._steps:
                self.saved.append(
                    save_snapshot(
                        self._snapshot_path(step),
                        env,
                        agent,
                        step,
                        scene=scene,
                        report=report,
                        lanes=self._lanes,
                    )
                )
        if self._writer is not None:
            self._writer.write(render_frame(env, agent, step))

    def on_end(self, env: Any, agent: Any, episode: int) -> None:
        try:
            if self._last is not None:
                report, scene, step = self._last
                taken = {int(p.stem.rsplit("step", 1)[1]) for p in self.saved}
                if step not in taken and any(k > step for k in self._steps):
                    self.saved.append(
                        save_snapshot(
                            self._snapshot_path(step),
                            env,
                            agent,
                            step,
                            scene=scene,
                            report=report,
                            lanes=self._lanes,
                        )
                    )
        finally:
            if self._writer is not None:
                self._writer.close()
