"""The ``esovg-drive`` command line.

Errors are one line on stderr and exit status 2, naming the argument or the preset key;
nothing is written then. An ``--out`` that holds the results of an earlier run is not
written over unless ``--overwrite`` is given (``run`` also takes ``--resume``).

This module holds ``run``, ``report`` and :func:`main`; the ``bench`` subcommands are in
:mod:`esovg_drive.cli_bench`, and what the subcommands share in :mod:`esovg_drive.cli_common`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from esovg_drive.cli_bench import SIM_RESULTS as SIM_RESULTS
from esovg_drive.cli_bench import SOAK_RESULTS as SOAK_RESULTS
from esovg_drive.cli_bench import STATIC_RESULTS as STATIC_RESULTS
from esovg_drive.cli_bench import _add_bench_parser, _run_bench
from esovg_drive.cli_common import _fail, _int_at_least, _Parser, _positive_int


def _add_recording_args(p: argparse.ArgumentParser) -> None:
    """``run``'s picture and video flags (see ``esovg_drive.viz``)."""
    p.add_argument(
        "--snapshots",
        type=int,
        default=0,
        metavar="N",
        help="save N planning-step PNGs per episode into OUT/snapshots, at the middles of N "
        "equal parts of the episode's step limit (--max-steps, or the env's duration); an "
        "episode that ends sooner also gets its last step",
    )
    p.add_argument(
        "--video",
        type=Path,
        default=None,
        metavar="DIR",
        help="write one video per episode, DIR/episode_NNN.gif (or .mp4): the simulator's "
        "frames with the plan drawn on (default: no video)",
    )
    p.add_argument(
        "--video-format",
        choices=("gif", "mp4"),
        default="gif",
        help="gif (Pillow) or mp4 (ffmpeg on PATH, or the [video] extra's imageio-ffmpeg)",
    )
    p.add_argument(
        "--video-fps",
        type=float,
        default=None,
        metavar="F",
        help="video frames per second (default: the env's policy frequency, i.e. real time; "
        "at most 50 for gif)",
    )


def _recording_from_args(args: argparse.Namespace, max_steps: int | None) -> Any:
    """The ``Recording`` the flags ask for (None for none); ``ValueError`` names the flag."""
    from esovg_drive.viz import GIF_MAX_FPS, Recording, find_ffmpeg

    if args.snapshots < 0:
        raise ValueError(f"--snapshots must be at least 0, got {args.snapshots}")
    if args.video is None:
        if args.video_fps is not None:
            raise ValueError("--video-fps needs --video DIR")
        return Recording(snapshots=args.snapshots, max_steps=max_steps) if args.snapshots else None
    fps = args.video_fps
    if fps is not None and not (fps > 0 and (args.video_format != "gif" or fps <= GIF_MAX_FPS)):
        top = f" and at most {GIF_MAX_FPS:g} for gif" if args.video_format == "gif" else ""
        raise ValueError(f"--video-fps must be positive{top}, got {fps:g}")
    if args.video_format == "mp4" and find_ffmpeg() is None:
        raise ValueError(
            "--video-format mp4 needs ffmpeg, which was not found on PATH nor from "
            "imageio-ffmpeg; pip install 'esovg-drive[video]', or use --video-format gif "
            "(the default)"
        )
    _check_video_dir(args)
    return Recording(
        snapshots=args.snapshots,
        video_dir=args.video,
        video_format=args.video_format,
        fps=fps,
        max_steps=max_steps,
    )


VIDEO_RESULTS = ("episode_*.gif", "episode_*.mp4")


def _check_video_dir(args: argparse.Namespace) -> None:
    """``--video DIR`` holding earlier episodes' videos is refused without ``--resume`` (new
    episodes add theirs) or ``--overwrite`` (the earlier ones are deleted first)."""
    from esovg_drive.bench.records import (
        check_output_dir,
        earlier_results,
        earlier_results_error,
        remove_files,
    )

    video = Path(args.video)
    check_output_dir(video, "--video")
    found = earlier_results(video, VIDEO_RESULTS)
    if found and not (args.resume or args.overwrite):
        raise earlier_results_error(video, found, "--video", resume=True)
    if found and args.overwrite:
        remove_files(found)


def _recording_note(recording: Any, agent_preset: Any) -> str | None:
    """A warning when the agent makes no plan to draw (the IDM baseline)."""
    from esovg_drive.agents import PlanningAgent
    from esovg_drive.presets import resolve_class

    if recording is None:
        return None
    try:
        planning = issubclass(resolve_class(agent_preset.agent_class), PlanningAgent)
    except Exception:
        return None
    if planning:
        return None
    return (
        f"note: agent {agent_preset.name!r} makes no plan: snapshots and video show the road "
        "and the vehicles only"
    )


def _recording_summary(recording: Any, out: Path) -> str | None:
    """Where the snapshots and videos went."""
    if recording is None:
        return None
    parts = []
    if recording.snapshots:
        n = len(list((out / "snapshots").glob("ep*_step*.png")))
        parts.append(f"{n} snapshot{'s' * (n != 1)} in {out / 'snapshots'}")
    if recording.video_dir is not None:
        n = len(list(recording.video_dir.glob(f"episode_*.{recording.video_format}")))
        parts.append(f"{n} video{'s' * (n != 1)} in {recording.video_dir}")
    return "wrote " + ", ".join(parts)


def _positive_seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be > 0 s, got {text!r}")
    return value


def _add_scale_args(p: argparse.ArgumentParser) -> None:
    """``esovg-drive run``: workers, backend, resume and the episode time limit."""
    from esovg_drive.backends import BACKENDS

    p.add_argument(
        "--workers",
        type=_positive_int("--workers"),
        default=None,
        help="worker processes (default: all cores); 1 runs the episodes in this process "
        "(in one worker process with --episode-timeout)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: a pool of local processes (default); ray: Ray tasks on a local Ray "
        'instance or the cluster at --address (pip install "esovg-drive[ray]")',
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --backend ray: the Ray cluster to join (e.g. auto or ray://host:10001; "
        "default: none, a local Ray instance)",
    )
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out: keep its finished episodes and play the others",
    )
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the earlier run in --out (its episodes.csv, steps.csv, run.json and "
        "snapshots); without --resume or --overwrite such a folder is refused",
    )
    p.add_argument(
        "--episode-timeout",
        type=_positive_seconds,
        default=None,
        metavar="SECONDS",
        help="wall-clock limit of one episode; an episode past it is recorded as failed "
        "(default: no limit)",
    )


def _scale_kwargs(args: argparse.Namespace) -> dict[str, object] | str:
    """``run()`` keywords from the scale flags, or the message of a bad combination."""
    import os

    if args.address is not None and args.backend != "ray":
        return "--address: only with --backend ray"
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    return {
        "workers": workers,
        "backend": args.backend,
        "address": args.address,
        "resume": args.resume,
        "episode_timeout_s": args.episode_timeout,
    }


def _load_note(workers: int) -> str | None:
    """The note that latencies measured with ``workers`` processes at once are under load."""
    if workers <= 1:
        return None
    return (
        f"note: {workers} workers shared the cores: the latency columns (plan_*_ms, "
        "env_step_*_ms) are measured under load, compare them only with --workers 1 on an "
        "unloaded core"
    )


def _run_episodes(args: argparse.Namespace) -> int:
    """``esovg-drive run``: check everything, play the episodes, print the summary."""
    from esovg_drive.backends import BackendError
    from esovg_drive.bench.records import OutputError
    from esovg_drive.presets import PresetError, load_agent_preset, load_env_preset
    from esovg_drive.runner import BuildError, ResumeError, run

    try:
        env_preset = load_env_preset(args.env)
        agent_preset = load_agent_preset(args.agent)
    except PresetError as exc:
        return _fail(exc)
    scale = _scale_kwargs(args)
    if isinstance(scale, str):
        return _fail(scale)
    out = args.out or Path("results") / f"{env_preset.name}-{agent_preset.name}"
    try:
        recording = _recording_from_args(args, args.max_steps or env_preset.max_steps)
    except ValueError as exc:
        return _fail(exc)
    try:
        summary = run(
            env_preset,
            agent_preset,
            args.episodes,
            args.seed,
            out,
            progress=not args.no_progress,
            max_steps=args.max_steps,
            observer=recording,
            exist_ok=args.overwrite,
            **scale,  # type: ignore[arg-type]
        )
    except (BackendError, ResumeError, OutputError, PresetError, BuildError) as exc:
        return _fail(exc)
    _print_run(args, (env_preset, agent_preset), summary, out, recording)
    return 0 if summary.failed == 0 else 1


def _plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 episode"``, ``"2 episodes"`` (``many``: the plural when not ``word + "s"``)."""
    return f"{n} {word if n == 1 else many or word + 's'}"


def _print_run(
    args: argparse.Namespace, presets: tuple[Any, Any], summary: Any, out: Path, recording: Any
) -> None:
    """What ``run`` prints at the end: the notes (stderr), the summary table, the files."""
    env_preset, agent_preset = presets
    in_process = args.workers == 1 and args.backend == "local" and not args.episode_timeout
    for note in (
        None if in_process else _load_note(summary.workers),
        _recording_note(recording, agent_preset),
    ):
        if note:
            print(note, file=sys.stderr)
    last_seed = args.seed + args.episodes - 1
    where = (
        "this process"
        if in_process
        else _plural(summary.workers, "worker process", "worker processes")
    )
    resumed = f", {_plural(summary.n_resumed, 'episode')} resumed" if summary.n_resumed else ""
    print(
        f"{env_preset.name} / {agent_preset.name}, seeds {args.seed}..{last_seed} "
        f"({summary.backend} backend, {where}{resumed})"
    )
    print(summary.table())
    print(f"wrote {out / 'episodes.csv'}, {out / 'steps.csv'}, {out / 'run.json'}")
    recorded = _recording_summary(recording, out)
    if recorded:
        print(recorded)


def _add_run_parser(sub: argparse._SubParsersAction) -> None:
    """``esovg-drive run`` and its flags."""
    from esovg_drive.presets import list_presets  # standard library only: cheap

    run_p = sub.add_parser("run", help="headless episodes of an agent in an environment")
    run_p.add_argument(
        "--env",
        default="highway",
        help=f"env preset: a name ({', '.join(list_presets('envs'))}) or a path to a .toml "
        "file",
    )
    run_p.add_argument(
        "--agent",
        default="esovg",
        help=f"agent preset: a name ({', '.join(list_presets('agents'))}) or a path to a .toml "
        "file",
    )
    run_p.add_argument("--episodes", type=_int_at_least(1), default=10, help="number of episodes")
    run_p.add_argument(
        "--seed", type=_int_at_least(0), default=0, help="seed of the first episode (>= 0)"
    )
    run_p.add_argument(
        "--max-steps",
        type=_int_at_least(1),
        default=None,
        help="cap on steps per episode (default: the env preset's max_steps, else the "
        "episode's own end)",
    )
    run_p.add_argument(
        "--out", type=Path, default=None, help="output folder (default: results/<env>-<agent>)"
    )
    run_p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    _add_recording_args(run_p)
    _add_scale_args(run_p)


def build_parser() -> argparse.ArgumentParser:
    """The ``esovg-drive`` parser: ``run``, ``bench`` (``static``, ``sim``, ``soak``) and
    ``report``, each option's help showing its default."""
    from esovg_drive import __version__

    parser = _Parser(
        prog="esovg-drive",
        description="Exact ESOVG path planning: benchmarks and driving runs.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_run_parser(sub)
    _add_bench_parser(sub)
    report_p = sub.add_parser(
        "report",
        help="a markdown results page (to stdout) from run folders of `run` and result "
        "folders of `bench static` / `bench sim`",
    )
    report_p.add_argument(
        "runs", nargs="+", type=Path, help="run folders (--out of `run`) and benchmark folders"
    )
    report_p.add_argument(
        "--compare",
        action="append",
        default=[],
        metavar="A,B",
        help="two run folders whose trajectories must be identical (repeatable)",
    )
    return parser


def _run_report(args: argparse.Namespace) -> int:
    from esovg_drive.report import ReportError, report

    pairs = []
    for text in args.compare:
        parts = text.split(",")
        if len(parts) != 2:
            return _fail(f"--compare: expected A,B (two run folders), got {text!r}")
        pairs.append((Path(parts[0]), Path(parts[1])))
    try:
        sys.stdout.write(report(args.runs, pairs))
    except ReportError as exc:
        return _fail(exc)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``esovg-drive`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "run":
        return _run_episodes(args)
    if args.command == "report":
        return _run_report(args)
    if args.command == "bench":
        return _run_bench(args)
    parser.error(f"unknown command {args.command!r}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
