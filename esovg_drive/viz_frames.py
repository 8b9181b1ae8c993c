"""The plan drawn onto the simulator's frames with Pillow, for the video.

:func:`overlay_plan` draws the plan onto a frame of ``env.render()`` in the frame's pixels;
:func:`render_frame` renders and overlays in one go. Re-exported by :mod:`esovg_drive.viz`.

Pillow is imported inside the functions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from esovg_drive.viz_plan import (
    COLOURS,
    RHO,
    VizError,
    _polygon_rings,
    _space_corners,
    describe_step,
)

#: World points (m) to a list of ``(x, y)`` pixels.
_ToPixels = Callable[[Any], list[tuple[float, float]]]


def _translucent_layer(base: Any, report: Any, pix: _ToPixels) -> Any:
    """``base`` with the C-space polygons (considered ones green, ignored ones white) and the
    equilateral space composited on, translucent."""
    from PIL import Image, ImageDraw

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
    return Image.alpha_composite(base, layer)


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
    out = _translucent_layer(base, report, pix)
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
