"""Video writers: a looping GIF (Pillow) or an MP4 through ``ffmpeg``, frame by frame.

:class:`GifWriter` and :class:`Mp4Writer` take ``(H, W, 3)`` uint8 frames one at a time (one
frame in memory); :func:`find_ffmpeg` finds the ``ffmpeg`` an MP4 needs. Re-exported by
:mod:`esovg_drive.viz`.

Pillow is imported inside the functions.
"""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import IO, Any

import numpy as np

from esovg_drive.viz_plan import VizError

#: GIF frame delays are whole centiseconds, and browsers slow down delays under 20 ms.
GIF_MAX_FPS = 50.0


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
