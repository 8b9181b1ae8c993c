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

This module holds the observer and re-exports the rest, which lives in ``viz_plan``
(colours, window, equilateral space, description), ``viz_snapshot`` (matplotlib),
``viz_frames`` (the Pillow overlay) and ``viz_video`` (the GIF and MP4 writers).

matplotlib and Pillow are imported inside the functions, so ``import esovg_drive`` (and this
module) stays free of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from esovg_drive.viz_frames import overlay_plan as overlay_plan
from esovg_drive.viz_frames import render_frame
from esovg_drive.viz_plan import COLOURS as COLOURS
from esovg_drive.viz_plan import RHO as RHO
from esovg_drive.viz_plan import VizError, lane_lines
from esovg_drive.viz_plan import _space_corners as _space_corners
from esovg_drive.viz_plan import describe_step as describe_step
from esovg_drive.viz_plan import planning_window as planning_window
from esovg_drive.viz_snapshot import draw_planning_step as draw_planning_step
from esovg_drive.viz_snapshot import save_snapshot
from esovg_drive.viz_video import GIF_MAX_FPS, GifWriter, Mp4Writer
from esovg_drive.viz_video import find_ffmpeg as find_ffmpeg

VIDEO_FORMATS = ("gif", "mp4")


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
