"""The ``esovg-drive`` command line.

Errors are one line on stderr and exit status 2, naming the argument or the preset key;
nothing is written then. An ``--out`` that holds the results of an earlier run is not
written over unless ``--overwrite`` is given (``run`` also takes ``--resume``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

#: What each benchmark leaves in its ``--out`` (globs relative to it): earlier results.
STATIC_RESULTS = ("static.csv", "static.md", "static_header.json", "fig4_*.png", "fig5_*.png")
SIM_RESULTS = (
    "sim.csv", "sim_summary.csv", "sim_pairs.csv", "sim.md", "sim_header.json",
    "latency_vs_vehicles.png", "latency_cdf.png", "considered_vs_total.png",
    "runs/*/episodes.csv", "runs/*/steps.csv", "runs/*/run.json",
)  # fmt: skip
SOAK_RESULTS = (
    "soak.csv", "soak.json", "soak.png", "run/episodes.csv", "run/steps.csv", "run/run.json",
)  # fmt: skip


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` after each option's help, unless the help already says its
    default or there is none to show (None, a flag's False, an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        empty = isinstance(default, list | tuple) and not default
        if "default" in text or default is None or default is False or empty:
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (and the help shows the defaults)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        one_line = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")


def _fail(message: object) -> int:
    """Print ``message`` as the one-line error of the command; return its exit status, 2."""
    print(f"esovg-drive: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 2


def _int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: an integer of at least ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
        return value

    return parse


def _output_error(out: Path, patterns: Sequence[str], overwrite: bool) -> str:
    """Why a command may not write into ``out`` ('' when it may): ``out`` is a file, or it
    holds earlier results (files matching ``patterns``) and ``overwrite`` is off."""
    from esovg_drive.bench.records import (
        OutputError,
        check_output_dir,
        earlier_results,
        earlier_results_error,
    )

    try:
        check_output_dir(out)
    except OutputError as exc:
        return str(exc)
    found = earlier_results(out, patterns)
    if found and not overwrite:
        return str(earlier_results_error(out, found))
    return ""


def _clear_outputs(out: Path, patterns: Sequence[str]) -> None:
    """``--overwrite``: delete the earlier results (files matching ``patterns``) in ``out``."""
    from esovg_drive.bench.records import earlier_results, remove_files

    remove_files(earlier_results(out, patterns))


def _finish_record(header_path: Path, duration_s: float) -> None:
    """Write the command's duration into the provenance of its header at ``header_path``."""
    from esovg_drive.bench.records import record_duration

    record_duration(header_path, duration_s)


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from exc


def _float_list(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc


def _add_output_args(p: argparse.ArgumentParser, default: Path) -> None:
    """A benchmark's ``--out`` folder, ``--overwrite`` and ``--no-progress``."""
    p.add_argument("--out", type=Path, default=default, help="output folder")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the results of an earlier run in --out (without it, such a folder is "
        "refused)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _add_static_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--quick",
        action="store_true",
        help="small version: 15, 60 and 150 obstacles, 2 seeds (a few minutes)",
    )
    p.add_argument(
        "--sizes",
        type=_int_list,
        default=None,
        help="obstacle counts, comma-separated (default: the paper's 15..150)",
    )
    p.add_argument(
        "--seeds", type=int, default=None, help="scenes per size (default: 5; --quick: 2)"
    )
    p.add_argument(
        "--rhos",
        type=_float_list,
        default=(20.0, 30.0, 40.0),
        help="opening angles in degrees (default: 20,30,40)",
    )
    p.add_argument("--rho-step", type=float, default=5.0, help="widening step in degrees")
    p.add_argument(
        "--layout",
        default="uniform",
        choices=("uniform", "corridor", "walls"),
        help="obstacle layout: uniform (default), corridor (crowded base line) or "
        "walls (three long walls that force detours and widening)",
    )
    p.add_argument("--repeats", type=int, default=3, help="timed runs per method and scene")
    p.add_argument(
        "--no-peers",
        action="store_true",
        help="skip pyvisgraph and extremitypathfinder even if installed",
    )
    _add_output_args(p, Path("results/bench-static"))


def _run_static(args: argparse.Namespace) -> int:
    from esovg_drive.bench.peers import available_peers
    from esovg_drive.bench.records import command_clock
    from esovg_drive.bench.static import FULL_SIZES, QUICK_SIZES, StaticSettings, run_static

    sizes = args.sizes or (QUICK_SIZES if args.quick else FULL_SIZES)
    n_seeds = args.seeds if args.seeds is not None else (2 if args.quick else 5)
    if n_seeds < 1:
        return _fail("--seeds must be at least 1")
    try:
        settings = StaticSettings(
            sizes=tuple(sizes),
            seeds=tuple(range(n_seeds)),
            rhos_deg=tuple(args.rhos),
            rho_step_deg=args.rho_step,
            repeats=args.repeats,
            peers=() if args.no_peers else tuple(available_peers()),
            layout=args.layout,
        )
    except ValueError as exc:
        return _fail(exc)
    problem = _output_error(args.out, STATIC_RESULTS, args.overwrite)
    if problem:
        return _fail(problem)
    _clear_outputs(args.out, STATIC_RESULTS)
    if not settings.peers and not args.no_peers:
        print(
            'note: no peers installed; `pip install "esovg-drive[bench]"` adds pyvisgraph '
            "and extremitypathfinder",
            file=sys.stderr,
        )
    with command_clock() as elapsed:
        report = run_static(settings, args.out, progress=not args.no_progress)
        _finish_record(report.header_path, elapsed())
    print(report.summary)
    print(
        f"wrote {report.csv_path}, {report.table_path}, {report.header_path}, "
        + ", ".join(str(p) for p in report.plots)
    )
    return 0 if report.mismatches == 0 else 1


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
        help="gif (default, Pillow) or mp4 (needs ffmpeg on PATH)",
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
            "--video-format mp4 needs ffmpeg on PATH, which was not found; "
            "use --video-format gif (the default) or install ffmpeg"
        )
    return Recording(
        snapshots=args.snapshots,
        video_dir=args.video,
        video_format=args.video_format,
        fps=fps,
        max_steps=max_steps,
    )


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


def _positive_int(flag: str) -> Callable[[str], int]:
    """An argparse type: an integer of at least 1 (argparse names ``flag`` in its errors)."""
    return _int_at_least(1)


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


def _str_list(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def _add_sim_parser(bench_sub: argparse._SubParsersAction) -> None:
    p = bench_sub.add_parser(
        "sim",
        help="closed-loop replanning latency in highway-env: traffic density, env presets, "
        "planners, horizons",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="small version: 10, 50 and 150 vehicles, rho 20 and VG, 1 seed, 30 steps "
        "(about a minute)",
    )
    p.add_argument(
        "--vehicles",
        type=_int_list,
        default=None,
        help="vehicles_count values of the highway preset, comma-separated "
        "(default: 10,25,50,100,150)",
    )
    p.add_argument(
        "--envs",
        type=_str_list,
        default=None,
        help="further env presets at their defaults, comma-separated, '' for none "
        "(default: merge,roundabout,highway-dense)",
    )
    p.add_argument(
        "--rhos",
        type=_float_list,
        default=None,
        help="ESOVG opening angles in degrees (default: 20,30,40; quick: 20)",
    )
    p.add_argument("--no-vg", action="store_true", help="skip the full visibility graph baseline")
    p.add_argument(
        "--horizons",
        type=_float_list,
        default=None,
        help="target horizons in metres (default: 60,120: the preset's and a longer one)",
    )
    p.add_argument(
        "--seeds", type=int, default=None, help="episodes per configuration (default: 3)"
    )
    p.add_argument("--seed", type=_int_at_least(0), default=0, help="seed of the first episode")
    p.add_argument(
        "--max-steps",
        type=_int_at_least(1),
        default=None,
        help="steps per episode at most (default: 150; quick: 30)",
    )
    p.add_argument(
        "--workers",
        type=_positive_int("--workers"),
        default=1,
        help="worker processes (default: 1: latencies are only comparable on an unloaded "
        "core; more workers finish sooner but measure under load)",
    )
    _add_output_args(p, Path("results/bench-sim"))


def _load_note(workers: int) -> str | None:
    """The note that latencies measured with ``workers`` processes at once are under load."""
    if workers <= 1:
        return None
    return (
        f"note: {workers} workers shared the cores: the latency columns (plan_*_ms, "
        "env_step_*_ms) are measured under load, compare them only with --workers 1 on an "
        "unloaded core"
    )


def _run_sim(args: argparse.Namespace) -> int:
    from esovg_drive.bench.records import command_clock
    from esovg_drive.bench.sim import SimSettings, run_sim

    chosen = {
        "vehicles": args.vehicles,
        "envs": args.envs,
        "rhos_deg": args.rhos,
        "horizons_m": args.horizons,
        "n_seeds": args.seeds,
        "max_steps": args.max_steps,
    }
    overrides = {k: v for k, v in chosen.items() if v is not None}
    overrides.update(first_seed=args.seed, vg=not args.no_vg, workers=args.workers)
    try:
        settings = SimSettings.quick(**overrides) if args.quick else SimSettings(**overrides)
    except ValueError as exc:
        return _fail(exc)
    problem = _output_error(args.out, SIM_RESULTS, args.overwrite)
    if problem:
        return _fail(problem)
    _clear_outputs(args.out, SIM_RESULTS)
    if min(settings.workers, settings.n_seeds) > 1:
        print(
            f"note: {settings.workers} workers share the cores: the latencies are measured "
            "under load (the header records the worker count)",
            file=sys.stderr,
        )
    with command_clock() as elapsed:
        report = run_sim(settings, args.out, progress=not args.no_progress)
        _finish_record(report.header_path, elapsed())
    print(report.summary)
    print(
        f"wrote {report.csv_path}, {report.summary_path}, {report.pairs_path}, "
        f"{report.table_path}, {report.header_path}, " + ", ".join(str(p) for p in report.plots)
    )
    return 0 if report.mismatches == 0 and report.failed == 0 else 1


def _run_bench_all(args: argparse.Namespace) -> int:
    """``esovg-drive bench``: static then sim, quick unless ``--full``, into ``--out``."""
    size = [] if args.full else ["--quick"]
    flags = (["--no-progress"] if args.no_progress else []) + (
        ["--overwrite"] if args.overwrite else []
    )
    for name, patterns in (("static", STATIC_RESULTS), ("sim", SIM_RESULTS)):
        problem = _output_error(args.out / name, patterns, args.overwrite)
        if problem:  # refused before either benchmark starts
            return _fail(problem)
    codes = []
    for name in ("static", "sim"):
        sub = build_parser().parse_args(
            ["bench", name, *size, "--out", str(args.out / name), *flags]
        )
        print(f"== esovg-drive bench {name} {' '.join(size)} -> {args.out / name}", flush=True)
        codes.append(_run_static(sub) if name == "static" else _run_sim(sub))
    return max(codes)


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


def _add_soak_args(bench_sub: argparse._SubParsersAction) -> None:
    """``esovg-drive bench soak``: memory over many short episodes."""
    soak = bench_sub.add_parser(
        "soak", help="many short episodes: RSS of the parent and the workers over the run"
    )
    soak.add_argument("--episodes", type=_int_at_least(1), default=1000, help="episodes")
    soak.add_argument("--max-steps", type=_int_at_least(1), default=20, help="steps per episode")
    soak.add_argument(
        "--workers",
        type=_int_at_least(1),
        default=None,
        help="worker processes (default: all cores)",
    )
    soak.add_argument("--env", default="highway", help="env preset")
    soak.add_argument("--agent", default="esovg", help="agent preset")
    soak.add_argument(
        "--sample-every", type=_int_at_least(1), default=10, help="episodes between RSS samples"
    )
    _add_output_args(soak, Path("results/bench-soak"))


def _run_soak(args: argparse.Namespace) -> int:
    import os

    from esovg_drive.bench.records import command_clock
    from esovg_drive.bench.soak import run_soak
    from esovg_drive.presets import PresetError, load_agent_preset, load_env_preset
    from esovg_drive.runner import BuildError, preflight

    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    problem = _output_error(args.out, SOAK_RESULTS, args.overwrite)
    if problem:
        return _fail(problem)
    try:  # the presets and their env, checked before the earlier results go
        preflight(load_env_preset(args.env), load_agent_preset(args.agent), 0, args.max_steps)
    except (PresetError, BuildError) as exc:
        return _fail(exc)
    _clear_outputs(args.out, SOAK_RESULTS)
    with command_clock() as elapsed:
        report = run_soak(
            args.out,
            episodes=args.episodes,
            max_steps=args.max_steps,
            workers=workers,
            env=args.env,
            agent=args.agent,
            sample_every=args.sample_every,
            progress=not args.no_progress,
        )
        _finish_record(report.header_path, elapsed())
    print(report.summary)
    print(f"wrote {report.csv_path}, {report.header_path}, {report.plot_path}")
    return 0 if report.figures["failed"] == 0 else 1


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


def _add_bench_parser(sub: argparse._SubParsersAction) -> None:
    """``esovg-drive bench`` and its subcommands."""
    bench = sub.add_parser(
        "bench", help="benchmarks (no subcommand: a quick run of static and sim)"
    )
    bench_sub = bench.add_subparsers(dest="bench_command")
    static = bench_sub.add_parser(
        "static", help="the paper's Tables 2-3 and Figures 4-5, with peers, on random fields"
    )
    _add_static_args(static)
    _add_soak_args(bench_sub)
    _add_sim_parser(bench_sub)
    bench.add_argument(
        "--full",
        action="store_true",
        help="full sizes instead of the quick ones (static: minutes; sim: 15-35 min on 2 cores)",
    )
    bench.add_argument(
        "--out",
        type=Path,
        default=Path("results/bench"),
        help="output folder; static/ and sim/ are written inside it",
    )
    bench.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the results of an earlier run in static/ and sim/",
    )
    bench.add_argument("--no-progress", action="store_true", help="hide the progress bar")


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
        "report", help="a markdown results page (to stdout) from run folders of `run`"
    )
    report_p.add_argument("runs", nargs="+", type=Path, help="run folders (--out of `run`)")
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
        if args.bench_command == "static":
            return _run_static(args)
        if args.bench_command == "soak":
            return _run_soak(args)
        if args.bench_command == "sim":
            return _run_sim(args)
        return _run_bench_all(args)
    parser.error(f"unknown command {args.command!r}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
