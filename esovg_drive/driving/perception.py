"""Perception: the vehicles within reach of a plan and the part of the road to plan in.

World frame, m, rad. The road is the drivable surface shrunk by half the ego's width plus a
margin, so that the ego's centre may go anywhere in it; it is cut to a square window around
the ego that snaps to a grid, so that one clipped region serves many steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, box

from esovg_drive.cspace import Boxes
from esovg_drive.driving.settings import PerceptionSettings
from esovg_drive.driving.world import PlanningScene
from esovg_drive.geometry import FloatArray, IntArray

Region: TypeAlias = Polygon | MultiPolygon


@dataclass(frozen=True)
class Percept:
    """The scene as the planner uses it."""

    ego: Boxes
    """The ego (one box)."""
    nearby: Boxes
    """Other vehicles and objects within ``reach_m`` of the ego."""
    nearby_index: IntArray
    """Their rows in the scene's ``others``."""
    turn_rad: FloatArray
    """Their heading differences from the ego's, in [0, pi]."""
    region: Region | None
    """Where the ego's centre may go: the shrunk road in the window; ``None`` if empty."""
    reach_m: float
    seen: Boxes | None = None
    """Every other vehicle and object within ``sensor_range_m`` (``None``: as ``nearby``)."""
    junction: Region | None = None
    """The surface of the lanes that cross or join the ego's route (the map's), if any."""

    @property
    def in_range(self) -> Boxes:
        return self.nearby if self.seen is None else self.seen

    @property
    def centre(self) -> FloatArray:
        return self.ego.center[0]


def heading_difference(headings: FloatArray, heading_rad: float) -> FloatArray:
    """``|headings - heading|`` wrapped into ``[0, pi]``, rad."""
    return np.abs((headings - heading_rad + np.pi) % (2 * np.pi) - np.pi)


class RoadWindow:
    """The shrunk road around the ego, cached per road surface (and lanes kept off, by
    identity) and per window cell."""

    def __init__(self, settings: PerceptionSettings) -> None:
        self.settings = settings
        self._sources: tuple[Region | None, Region | None] = (None, None)
        self._half_width_m = math.nan
        self._shrunk: Region | None = None
        self._cells: dict[tuple[int, int], Region | None] = {}

    def region(
        self,
        drivable: Region,
        ego_half_width_m: float,
        centre: FloatArray,
        reach_m: float,
        keep_out: Region | None = None,
    ) -> Region | None:
        """The road shrunk by ``ego_half_width_m + road_margin_m``, less ``keep_out`` grown by
        ``ego_half_width_m + keep_out_margin_m``, within a window reaching at least
        ``reach_m`` from ``centre`` in every direction (prepared for fast queries)."""
        s = self.settings
        same = self._sources[0] is drivable and self._sources[1] is keep_out
        if not same or self._half_width_m != ego_half_width_m:
            shrunk = drivable.buffer(-(ego_half_width_m + s.road_margin_m), join_style="mitre")
            if keep_out is not None:
                grown = keep_out.buffer(ego_half_width_m + s.keep_out_margin_m, join_style="mitre")
                shrunk = shrunk.difference(grown)
            self._shrunk = shrunk
            self._sources, self._half_width_m = (drivable, keep_out), ego_half_width_m
            self._cells = {}
        step = self.settings.region_cell_m
        cell = (int(centre[0] // step), int(centre[1] // step))
        if cell not in self._cells:
            lo = np.array(cell, dtype=float) * step - reach_m
            hi = lo + step + 2 * reach_m
            region = self._shrunk.intersection(box(lo[0], lo[1], hi[0], hi[1]))  # type: ignore[union-attr]
            if region.is_empty or region.geom_type not in ("Polygon", "MultiPolygon"):
                region = None
            else:
                shapely.prepare(region)
            if len(self._cells) > 64:
                self._cells.clear()
            self._cells[cell] = region
        return self._cells[cell]


def perceive(
    scene: PlanningScene, settings: PerceptionSettings, horizon_m: float, window: RoadWindow
) -> Percept:
    """The vehicles within the target horizon plus ``window_margin_m`` of the ego (and
    within ``sensor_range_m``), those within sensor range, and the road to plan in (see
    :class:`RoadWindow`)."""
    ego = scene.ego
    centre = ego.center[0]
    reach = min(horizon_m + settings.window_margin_m, settings.sensor_range_m)
    distance = np.hypot(*(scene.others.center - centre).T)
    index = np.flatnonzero(distance <= reach)
    nearby = scene.others.subset(index)
    seen = scene.others.subset(np.flatnonzero(distance <= settings.sensor_range_m))
    half_width = 0.5 * float(ego.width[0])
    return Percept(
        ego=ego,
        nearby=nearby,
        nearby_index=index,
        turn_rad=heading_difference(nearby.heading, float(ego.heading[0])),
        region=window.region(scene.drivable, half_width, centre, reach, scene.keep_out),
        reach_m=reach,
        seen=seen,
        junction=scene.junction,
    )
