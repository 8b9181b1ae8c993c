"""The ``esovg-drive bench`` subcommands ``static``, ``sim`` and ``soak`` (and ``bench`` alone:
static then sim): their parsers, the checks of their ``--out`` and their handlers.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from esovg_drive.cli_common import _fail, _int_at_least, _positive_int

#: What each benchmark leaves in its ``--out`` (globs relative to it): earlier results.
STATIC_RESULTS = ("static.csv", "static.md", "static_header.json", "fig4_*.png", "fig5_*.png")
SIM_RESULTS = (
    "sim.csv", "sim_summary.csv", "sim_pairs.csv", "sim.md", "sim_header.json",
    "latency_vs_vehicles.png", "latency_cdf.png", "considered_vs_total.png",
    "latency_vs_obstacles.png", "runs/*/episodes.csv", "runs/*/steps.csv", "runs/*/run.json",
)  # fmt: skip
SOAK_RESULTS = (
    "soak.csv", "soak.json", "soak.png", "run/episodes.csv", "run/steps.csv", "run/run.json",
)  # fmt: skip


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


def _str_list(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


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


def _add_sim_parser(bench_sub: argparse._SubParsersAction) -> None:
    p = bench_sub.add_parser(
        "sim",
        help="closed-loop replanning latency in highway-env: traffic density, obstacle count, "
        "env presets, planners, horizons",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="small version: every scenario preset once, 10, 50 and 150 vehicles, 100 and 400 "
        "obstacles, rho 20 and VG, horizon 60, 1 seed, 30 steps (a few minutes)",
    )
    p.add_argument(
        "--vehicles",
        type=_int_list,
        default=None,
        help="vehicles_count values of the highway preset, comma-separated "
        "(default: 10,25,50,100,150)",
    )
    p.add_argument(
        "--obstacles",
        type=_int_list,
        default=None,
        help="obstacles_count values of the obstacles preset, its clutter starting 30 m ahead, "
        "comma-separated, '' for none (default: 50,100,200,400; quick: 100,400)",
    )
    p.add_argument(
        "--envs",
        type=_str_list,
        default=None,
        help="further env presets at their defaults, comma-separated, '' for none "
        "(default: merge,roundabout,highway-dense,intersection,exit,racetrack,two-way,u-turn)",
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
        help="target horizons in metres (default: 60,120: the preset's and a longer one; "
        "quick: 60)",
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


#: The ``bench sim`` option of each ``SimSettings`` field it sets.
_SIM_FLAGS = {
    "vehicles": "--vehicles", "obstacles": "--obstacles", "envs": "--envs", "rhos_deg": "--rhos",
    "horizons_m": "--horizons", "n_seeds": "--seeds", "first_seed": "--seed",
    "max_steps": "--max-steps", "workers": "--workers",
}  # fmt: skip


def _with_flag(exc: Exception, flags: dict[str, str]) -> str:
    """A settings error ``"field: why"`` as ``"--flag (field): why"`` when an option sets
    that field, so that the one-line error names what to change on the command line."""
    text = str(exc)
    field, sep, why = text.partition(": ")
    return f"{flags[field]} ({field}): {why}" if sep and field in flags else text


def _run_sim(args: argparse.Namespace) -> int:
    from esovg_drive.bench.records import command_clock
    from esovg_drive.bench.sim import SimSettings, run_sim

    chosen = {
        "vehicles": args.vehicles,
        "obstacles": args.obstacles,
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
        return _fail(_with_flag(exc, _SIM_FLAGS))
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
    from esovg_drive.run_checks import BuildError, preflight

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


def _run_bench_all(args: argparse.Namespace) -> int:
    """``esovg-drive bench``: static then sim, quick unless ``--full``, into ``--out``."""
    from esovg_drive.cli import build_parser  # the cli imports this module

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
        help="full sizes instead of the quick ones (static: minutes; sim: an hour or more on 2 "
        "cores)",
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


def _run_bench(args: argparse.Namespace) -> int:
    """``esovg-drive bench [static | sim | soak]``: the subcommand's handler."""
    if args.bench_command == "static":
        return _run_static(args)
    if args.bench_command == "soak":
        return _run_soak(args)
    if args.bench_command == "sim":
        return _run_sim(args)
    return _run_bench_all(args)
