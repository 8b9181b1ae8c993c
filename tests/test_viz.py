"""Pictures and video (``esovg_drive.viz``) and ``esovg-drive run --snapshots/--video``."""

from __future__ import annotations

import doctest
import io
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import box

from esovg_drive import viz
from esovg_drive.agents import StepReport
from esovg_drive.cli import main
from esovg_drive.cspace import Boxes
from esovg_drive.presets import load_agent_preset, load_env_preset
from esovg_drive.runner import make_env, run_episode

PATH_RGB = viz.COLOURS["path"]
MAX_STEPS = 4


def load_rgb(source: Path | bytes) -> np.ndarray:
    from PIL import Image

    image = Image.open(io.BytesIO(source) if isinstance(source, bytes) else source)
    return np.asarray(image.convert("RGB"))


def assert_not_blank(rgb: np.ndarray, min_colours: int = 6) -> None:
    assert rgb.std() > 10.0
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) >= min_colours


def n_path_pixels(rgb: np.ndarray) -> int:
    return int(np.all(rgb == np.array(PATH_RGB, dtype=np.uint8), axis=-1).sum())


def hand_made_report() -> StepReport:
    polygons = (box(20, -2, 30, 2), box(40, 6, 50, 10), box(60, -2, 70, 2))
    return StepReport(
        path_found=True,
        path_length_m=81.0,
        obstacles_total=3,
        obstacles_considered=2,
        rho_deg=30.0,
        widenings=1,
        status="found",
        path=np.array([[0.0, 0.0], [20.0, 2.0], [30.0, 2.0], [80.0, 0.0]]),
        lookahead_point=np.array([10.0, 1.0]),
        polygons=polygons,
        considered_indices=np.array([0, 2]),
        region=box(-10, -4, 90, 12),
        target=np.array([80.0, 0.0]),
        start=np.array([0.0, 0.0]),
    )


def hand_made_scene():
    from types import SimpleNamespace

    def boxes(xy: list[list[float]]) -> Boxes:
        n = len(xy)
        return Boxes(
            np.array(xy, float), np.zeros(n), np.full(n, 5.0), np.full(n, 2.0), np.zeros(n)
        )

    return SimpleNamespace(
        ego=boxes([[0.0, 0.0]]),
        others=boxes([[25.0, 0.0], [45.0, 8.0], [65.0, 0.0]]),
        drivable=box(-100, -6, 200, 14),
    )


# --- drawing without a simulator --------------------------------------------------------------


def test_draw_planning_step_on_a_hand_made_report() -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4), dpi=80)
    ax = fig.add_subplot()
    viz.draw_planning_step(
        ax,
        hand_made_report(),
        hand_made_scene(),
        step=7,
        lanes=[np.array([[-100.0, 4.0], [200.0, 4.0]])],
    )
    title = ax.get_title()
    assert "step 7" in title
    assert "30°" in title
    assert "2 of 3" in title
    assert "found" in title
    labels = ax.get_legend().get_texts()
    text = " ".join(t.get_text() for t in labels)
    for word in (
        "considered",
        "ignored",
        "equilateral space",
        "planned path",
        "look-ahead",
        "ego vehicle",
        "region",
    ):
        assert word in text
    assert ax.get_ylim()[0] > ax.get_ylim()[1]  # y down, like the simulator
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    rgb = load_rgb(buffer.getvalue())
    assert rgb.shape == (320, 640, 3)
    assert_not_blank(rgb, min_colours=20)


def test_draw_planning_step_without_scene_or_plan() -> None:
    from matplotlib.figure import Figure

    report = StepReport(False, float("nan"), 0, 0, float("nan"), 0, "idm")
    ax = Figure().add_subplot()
    viz.draw_planning_step(ax, report)  # nothing to draw but the axes
    assert "no plan" in ax.get_title()


def test_equilateral_space_is_skipped_for_the_full_graph() -> None:
    from dataclasses import replace

    assert viz._space_corners(hand_made_report()) is not None
    assert viz._space_corners(replace(hand_made_report(), rho_deg=90.0)) is None
    assert viz._space_corners(replace(hand_made_report(), target=None)) is None


def test_overlay_draws_the_path_where_the_world_to_pixel_map_puts_it() -> None:
    frame = np.full((150, 600, 3), 100, np.uint8)
    origin, scaling = (-10.0, -5.0), 5.0
    out = viz.overlay_plan(frame, hand_made_report(), origin, scaling, caption="step 1")
    assert out.shape == frame.shape
    assert out.dtype == np.uint8
    # (50, 1.2) is on the path's third segment: pixel ((50 + 10) * 5, (1.2 + 5) * 5).
    x, y = (50 + 10) * 5, round((1.2 + 5) * 5)
    assert tuple(out[y, x]) == PATH_RGB or tuple(out[y + 1, x]) == PATH_RGB
    assert n_path_pixels(out) > 300
    assert not np.array_equal(out[0:10, 0:30], frame[0:10, 0:30])  # the caption
    assert np.array_equal(frame, np.full((150, 600, 3), 100, np.uint8))  # input untouched


def test_snapshot_steps_rule() -> None:
    assert viz.snapshot_steps(3, 600) == (100, 300, 500)
    assert viz.snapshot_steps(1, 4) == (2,)
    assert viz.snapshot_steps(10, 4) == (0, 1, 2, 3)
    assert viz.snapshot_steps(0, 600) == ()
    failures, _ = doctest.testmod(viz, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert failures == 0


def test_recording_settings() -> None:
    assert viz.Recording(snapshots=2).render_mode is None
    rec = viz.Recording(video_dir="v")
    assert rec.render_mode == "rgb_array"
    assert rec.video_path(3) == Path("v/episode_003.gif")
    import pickle

    assert pickle.loads(pickle.dumps(rec)) == rec
    with pytest.raises(ValueError, match="snapshots"):
        viz.Recording(snapshots=-1)
    with pytest.raises(ValueError, match="video_format"):
        viz.Recording(video_format="avi")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fps"):
        viz.Recording(video_dir=Path("v"), fps=60.0)


def test_importing_viz_imports_no_plotting_library() -> None:
    code = (
        "import sys, esovg_drive, esovg_drive.viz; "
        "bad = [m for m in ('matplotlib', 'PIL', 'pygame') if m in sys.modules]; "
        "print(','.join(bad)); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, f"imported {proc.stdout.strip()}"


# --- in the simulator ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path, Path]:
    root = tmp_path_factory.mktemp("viz")
    out, video = root / "out", root / "video"
    code = main(
        [
            "run",
            "--env",
            "highway",
            "--episodes",
            "1",
            "--max-steps",
            str(MAX_STEPS),
            "--out",
            str(out),
            "--no-progress",
            "--snapshots",
            "2",
            "--video",
            str(video),
        ]
    )
    return code, out, video


def test_cli_writes_snapshots_at_the_documented_steps(cli_run) -> None:
    code, out, _ = cli_run
    assert code == 0
    names = sorted(p.name for p in (out / "snapshots").iterdir())
    steps = viz.snapshot_steps(2, MAX_STEPS)
    assert names == [f"ep000_step{k:04d}.png" for k in steps]
    from PIL import Image

    for name in names:
        path = out / "snapshots" / name
        assert path.stat().st_size > 10_000
        with Image.open(path) as image:
            assert image.format == "PNG"
            assert image.width == 1210  # 11 in at 110 dpi
            assert 300 < image.height < 1200
        rgb = load_rgb(path)
        assert_not_blank(rgb, min_colours=30)
        assert n_path_pixels(rgb) > 50


def test_cli_writes_one_gif_per_episode_with_one_frame_per_step(cli_run) -> None:
    _, _, video = cli_run
    assert [p.name for p in video.iterdir()] == ["episode_000.gif"]
    from PIL import Image, ImageSequence

    with Image.open(video / "episode_000.gif") as gif:
        assert gif.format == "GIF"
        assert gif.size == (600, 150)  # highway-env's frame
        assert gif.n_frames == MAX_STEPS
        assert gif.info["duration"] == 70  # 15 fps, in whole centiseconds
        frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(gif)]
    for rgb in frames:
        assert_not_blank(rgb)
        assert n_path_pixels(rgb) > 50


def test_a_failed_episode_keeps_its_video(tmp_path: Path) -> None:
    env = make_env(load_env_preset("highway"), "rgb_array")
    from esovg_drive.agents import make_agent

    agent = make_agent(load_agent_preset("esovg"))
    act = agent.act
    calls = []

    def failing_act(e):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("boom")
        return act(e)

    agent.act = failing_act  # type: ignore[method-assign]
    recording = viz.Recording(video_dir=tmp_path / "v", snapshots=1, max_steps=6)
    with pytest.raises(RuntimeError, match="boom"):
        run_episode(env, agent, 0, 0, 6, recording(tmp_path / "out", 0))
    env.close()
    from PIL import Image

    with Image.open(tmp_path / "v" / "episode_000.gif") as gif:
        assert gif.n_frames == 2
    # it ended before its snapshot at step 3: its last step (1) is saved instead
    assert sorted(p.name for p in (tmp_path / "out" / "snapshots").iterdir()) == [
        "ep000_step0001.png"
    ]


def test_mp4_streams_raw_frames_into_ffmpeg(tmp_path: Path, monkeypatch) -> None:
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text('#!/bin/sh\nfor last; do :; done\ncat > "$last"\n')  # output: the last arg
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    writer = viz.Mp4Writer(tmp_path / "a.mp4", 15.0)
    frame = np.zeros((10, 8, 3), np.uint8)
    for _ in range(3):
        writer.write(frame)
    writer.close()
    assert (tmp_path / "a.mp4").stat().st_size == 3 * 10 * 8 * 3


def test_mp4_without_ffmpeg_on_path_is_a_real_video_through_imageio_ffmpeg(
    tmp_path: Path, monkeypatch
) -> None:
    import imageio_ffmpeg

    monkeypatch.setenv("PATH", str(tmp_path))  # no system ffmpeg
    exe = viz.find_ffmpeg()
    assert exe == imageio_ffmpeg.get_ffmpeg_exe()
    writer = viz.Mp4Writer(tmp_path / "a.mp4", 15.0)
    for k in range(15):
        writer.write(np.full((16, 32, 3), 16 * k, np.uint8))
    writer.close()
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "a.mp4"))
    assert (frames, seconds) == (15, pytest.approx(1.0))


def test_idm_snapshots_say_there_is_no_plan(tmp_path: Path, capsys) -> None:
    code = main(
        [
            "run",
            "--env",
            "highway",
            "--agent",
            "idm",
            "--episodes",
            "1",
            "--max-steps",
            "3",
            "--out",
            str(tmp_path),
            "--no-progress",
            "--snapshots",
            "1",
        ]
    )
    assert code == 0
    assert "makes no plan" in capsys.readouterr().err
    assert [p.name for p in (tmp_path / "snapshots").iterdir()] == ["ep000_step0001.png"]


# --- bad flags ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "flag"),
    [
        (["--snapshots", "-1"], "--snapshots"),
        (["--video", "v", "--video-fps", "0"], "--video-fps"),
        (["--video", "v", "--video-fps", "60"], "--video-fps"),
        (["--video-fps", "10"], "--video-fps"),
    ],
)
def test_bad_recording_flags_name_the_flag(tmp_path: Path, capsys, extra, flag) -> None:
    code = main(["run", "--out", str(tmp_path / "o"), "--no-progress", *extra])
    assert code == 2
    assert flag in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_unknown_video_format_names_the_flag(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "--video", "v", "--video-format", "avi"])
    assert exc.value.code == 2
    assert "--video-format" in capsys.readouterr().err


def test_mp4_without_ffmpeg_names_the_flag(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(viz, "find_ffmpeg", lambda: None)
    code = main(
        [
            "run",
            "--out",
            str(tmp_path / "o"),
            "--no-progress",
            "--video",
            "v",
            "--video-format",
            "mp4",
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "--video-format" in err
    assert "ffmpeg" in err
