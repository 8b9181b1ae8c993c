"""The ``esovg-drive`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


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
    p.add_argument("--seeds", type=int, default=None, help="scenes per size (default 5)")
    p.add_argument(
        "--rhos",
        type=_float_list,
        default=(20.0, 30.0, 40.0),
        help="opening angles in degrees (default 20,30,40)",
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
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/bench-static"),
        help="output folder (default results/bench-static)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _run_static(args: argparse.Namespace) -> int:
    from esovg_drive.bench.peers import available_peers
    from esovg_drive.bench.static import FULL_SIZES, QUICK_SIZES, StaticSettings, run_static

    sizes = args.sizes or (QUICK_SIZES if args.quick else FULL_SIZES)
    n_seeds = args.seeds if args.seeds is not None else (2 if args.quick else 5)
    if n_seeds < 1:
        print("esovg-drive: --seeds must be at least 1", file=sys.stderr)
        return 2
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
        print(f"esovg-drive: {exc}", file=sys.stderr)
        return 2
    if not settings.peers and not args.no_peers:
        print(
            'note: no peers installed; `pip install "esovg-drive[bench]"` adds pyvisgraph '
            "and extremitypathfinder",
            file=sys.stderr,
        )
    report = run_static(settings, args.out, progress=not args.no_progress)
    print(report.summary)
    print(
        f"wrote {report.csv_path}, {report.table_path}, {report.header_path}, "
        + ", ".join(str(p) for p in report.plots)
    )
    return 0 if report.mismatches == 0 else 1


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
        "(default 10,25,50,100,150)",
    )
    p.add_argument(
        "--envs",
        type=_str_list,
        default=None,
        help="further env presets at their defaults, comma-separated, '' for none "
        "(default merge,roundabout,highway-dense)",
    )
    p.add_argument(
        "--rhos",
        type=_float_list,
        default=None,
        help="ESOVG opening angles in degrees (default 20,30,40; quick: 20)",
    )
    p.add_argument("--no-vg", action="store_true", help="skip the full visibility graph baseline")
    p.add_argument(
        "--horizons",
        type=_float_list,
        default=None,
        help="target horizons in metres (default 60,120: the preset's and a longer one)",
    )
    p.add_argument("--seeds", type=int, default=None, help="episodes per configuration (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    p.add_argument(
        "--max-steps", type=int, default=None, help="steps per episode at most (default 150)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/bench-sim"),
        help="output folder (default results/bench-sim)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _run_sim(args: argparse.Namespace) -> int:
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
    overrides.update(first_seed=args.seed, vg=not args.no_vg)
    try:
        settings = SimSettings.quick(**overrides) if args.quick else SimSettings(**overrides)
    except ValueError as exc:
        print(f"esovg-drive: {exc}", file=sys.stderr)
        return 2
    report = run_sim(settings, args.out, progress=not args.no_progress)
    print(report.summary)
    print(
        f"wrote {report.csv_path}, {report.summary_path}, {report.table_path}, "
        f"{report.header_path}, " + ", ".join(str(p) for p in report.plots)
    )
    return 0 if report.mismatches == 0 and report.failed == 0 else 1


def _run_bench_all(args: argparse.Namespace) -> int:
    """``esovg-drive bench``: static then sim, quick unless ``--full``, into ``--out``."""
    size = [] if args.full else ["--quick"]
    progress = ["--no-progress"] if args.no_progress else []
    codes = []
    for name in ("static", "sim"):
        sub = build_parser().parse_args(
            ["bench", name, *size, "--out", str(args.out / name), *progress]
        )
        print(f"== esovg-drive bench {name} {' '.join(size)} -> {args.out / name}", flush=True)
        codes.append(_run_static(sub) if name == "static" else _run_sim(sub))
    return max(codes)


def _run_episodes(args: argparse.Namespace) -> int:
    from esovg_drive.presets import PresetError, load_agent_preset, load_env_preset
    from esovg_drive.runner import run

    try:
        env_preset = load_env_preset(args.env)
        agent_preset = load_agent_preset(args.agent)
    except PresetError as exc:
        print(f"esovg-drive: {exc}", file=sys.stderr)
        return 2
    if args.episodes < 1:
        print("esovg-drive: --episodes must be at least 1", file=sys.stderr)
        return 2
    if args.max_steps is not None and args.max_steps < 1:
        print("esovg-drive: --max-steps must be at least 1", file=sys.stderr)
        return 2
    out = args.out or Path("results") / f"{env_preset.name}-{agent_preset.name}"
    summary = run(
        env_preset,
        agent_preset,
        args.episodes,
        args.seed,
        out,
        progress=not args.no_progress,
        max_steps=args.max_steps,
    )
    last_seed = args.seed + args.episodes - 1
    print(f"{env_preset.name} / {agent_preset.name}, seeds {args.seed}..{last_seed}")
    print(summary.table())
    print(f"wrote {out / 'episodes.csv'}, {out / 'steps.csv'}, {out / 'run.json'}")
    return 0 if summary.failed == 0 else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="esovg-drive",
        description="Exact ESOVG path planning: benchmarks and driving runs.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run_p = sub.add_parser("run", help="headless episodes of an agent in an environment")
    run_p.add_argument(
        "--env",
        default="highway",
        help="env preset: a name (highway, highway-dense, merge, roundabout) "
        "or a path to a .toml file",
    )
    run_p.add_argument(
        "--agent",
        default="esovg",
        help="agent preset: a name (esovg, vg, idm) or a path to a .toml file",
    )
    run_p.add_argument("--episodes", type=int, default=10, help="number of episodes (default 10)")
    run_p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    run_p.add_argument("--max-steps", type=int, default=None, help="cap on steps per episode")
    run_p.add_argument(
        "--out", type=Path, default=None, help="output folder (default results/<env>-<agent>)"
    )
    run_p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    bench = sub.add_parser(
        "bench", help="benchmarks (no subcommand: a quick run of static and sim)"
    )
    bench_sub = bench.add_subparsers(dest="bench_command")
    static = bench_sub.add_parser(
        "static", help="the paper's Tables 2-3 and Figures 4-5, with peers, on random fields"
    )
    _add_static_args(static)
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
        help="output folder; static/ and sim/ are written inside it (default results/bench)",
    )
    bench.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``esovg-drive`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "run":
        return _run_episodes(args)
    if args.command == "bench":
        if args.bench_command == "static":
            return _run_static(args)
        if args.bench_command == "sim":
            return _run_sim(args)
        return _run_bench_all(args)
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
