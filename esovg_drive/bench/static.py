"""The paper's static benchmark (Tables 2 and 3, Figures 4 and 5), with peers, in one run.

Every method runs on the same scenes in the same process: ESOVG at each opening angle,
the full visibility graph, ESOVG with obstacle adding, and, when installed, pyvisgraph
and extremitypathfinder. Every method is timed the same way: ``time_s`` is the median over
``repeats`` runs of one query from scratch on the scene, ``build_s`` and ``query_s`` the
medians of its two parts (:data:`TIMERS` says what each contains). Before any timer starts,
every method runs once on a throw-away scene (imports, Numba's JIT compilation of
extremitypathfinder, first-call costs). See ``docs/benchmarks.md``.

This module runs the benchmark (:func:`run_static`) and re-exports the rest: the timing of a
method on a scene (``static_timing``), the tables and ratios (``static_tables``) and the
figures (``static_plots``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from esovg_drive.bench.fields import LAYOUTS, random_field
from esovg_drive.bench.peers import (
    PEERS,
    available_peers,
    extremitypathfinder_numba,
    warm_up,
)
from esovg_drive.bench.records import (
    RowWriter,
    machine_header,
    write_json_atomic,
    write_text_atomic,
)
from esovg_drive.bench.static_plots import write_plots
from esovg_drive.bench.static_tables import PAPER_TABLE2 as PAPER_TABLE2
from esovg_drive.bench.static_tables import PAPER_TABLE3 as PAPER_TABLE3
from esovg_drive.bench.static_tables import markdown_tables, peer_notes, target_ratios
from esovg_drive.bench.static_timing import OUR_TIMER as OUR_TIMER
from esovg_drive.bench.static_timing import PHASE_COLUMNS as PHASE_COLUMNS
from esovg_drive.bench.static_timing import TIMERS, scene_rows, warm_up_ours

FULL_SIZES = (15, 30, 45, 60, 75, 90, 105, 120, 150)
QUICK_SIZES = (15, 60, 150)
FIELDS = (
    "n_obstacles",
    "seed",
    "method",
    "rho_deg",
    "time_s",
    "build_s",
    "query_s",
    "timer",
    "length",
    "found",
    "considered",
    "total",
    "widenings",
    "n_nodes",
    "n_edges",
    "prepare_s",
    "filter_s",
    "graph_s",
    "search_s",
    "validate_s",
    "length_matches_vg",
)


@dataclass(frozen=True)
class StaticSettings:
    """What ``bench static`` runs: sizes, seeds, opening angles, repeats and peers."""

    sizes: tuple[int, ...] = FULL_SIZES
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    rhos_deg: tuple[float, ...] = (20.0, 30.0, 40.0)
    rho_step_deg: float = 5.0
    repeats: int = 3
    peers: tuple[str, ...] = field(default_factory=lambda: tuple(available_peers()))
    peer_max_obstacles: int = 150
    field_size: float = 500.0
    layout: str = "uniform"

    def __post_init__(self) -> None:
        if not self.sizes or any(n < 0 for n in self.sizes):
            raise ValueError(f"sizes: need non-negative obstacle counts, got {self.sizes}")
        if not self.seeds:
            raise ValueError("seeds: need at least one seed")
        if any(not 0.0 < r < 90.0 for r in self.rhos_deg) or not self.rhos_deg:
            raise ValueError(f"rhos_deg: opening angles must lie in (0, 90), got {self.rhos_deg}")
        if self.repeats < 1:
            raise ValueError(f"repeats: must be at least 1, got {self.repeats}")
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout: expected one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        unknown = sorted(set(self.peers) - set(PEERS))
        if unknown:
            raise ValueError(f"peers: unknown {unknown}; choose from {sorted(PEERS)}")


@dataclass(frozen=True)
class StaticReport:
    """Where ``bench static`` wrote its files, and the summary it printed."""

    csv_path: Path
    table_path: Path
    header_path: Path
    plots: tuple[Path, ...]
    summary: str
    mismatches: int


def _header(settings: StaticSettings) -> dict[str, Any]:
    """``static_header.json``: machine, versions, settings, what the timers hold, and the
    warm-up of every method (run here, before the first timer: imports, JIT, first calls)."""
    warm_s = {**warm_up_ours(settings), **warm_up(settings.peers)}
    extra = list(settings.peers)
    if "extremitypathfinder" in settings.peers:
        extra += ["numba", "networkx"]
    header = machine_header(asdict(settings), extra_packages=extra)
    header["timing"] = {
        "statistic": f"per scene and method, the median of {settings.repeats} "
        f"repeat{'' if settings.repeats == 1 else 's'} of one "
        "query from scratch: time_s of the whole timer, build_s and query_s of its two parts "
        "(medians of parts need not add up to time_s exactly); tables: median over seeds",
        "timers": {m: TIMERS[m] for m in ("vg", "esovg", "esovg-add", *settings.peers)},
        "warm_up_s": warm_s,
    }
    if "extremitypathfinder" in settings.peers:
        header["extremitypathfinder_numba"] = extremitypathfinder_numba()
    return header


def _summary(rows: list[dict[str, Any]], settings: StaticSettings, mismatches: int) -> str:
    """The tables, the target ratios, the length check and the peer notes."""
    table = markdown_tables(rows, settings)
    ratios = target_ratios(rows, settings)
    agree = (
        "all methods agree on every scene"
        if mismatches == 0
        else f"{mismatches} rows DIFFER from VG"
    )
    notes = "".join(f"{line}\n" for line in peer_notes(settings))
    return table + "\n" + "\n".join(ratios) + f"\nPath lengths: {agree}\n" + notes


def run_static(settings: StaticSettings, out: Path, progress: bool = True) -> StaticReport:
    """Run the benchmark, writing ``static.csv`` row by row, then the tables and plots."""
    out.mkdir(parents=True, exist_ok=True)
    header_path = out / "static_header.json"
    write_json_atomic(header_path, _header(settings))
    csv_path = out / "static.csv"
    rows: list[dict[str, Any]] = []
    tasks = [(n, s) for n in settings.sizes for s in settings.seeds]
    with RowWriter(csv_path, FIELDS) as writer:
        bar = tqdm(tasks, desc="bench static", unit="scene", disable=not progress)
        for n, seed in bar:
            bar.set_postfix(obstacles=n, seed=seed)
            scene = random_field(n, seed, size=settings.field_size, layout=settings.layout)
            new = scene_rows(scene, settings)
            writer.write_many({k: r.get(k, "") for k in FIELDS} for r in new)
            rows.extend(new)
    mismatches = sum(1 for r in rows if not r["length_matches_vg"])
    summary = _summary(rows, settings, mismatches)
    table_path = out / "static.md"
    write_text_atomic(table_path, summary)
    plots = write_plots(rows, settings, out)
    return StaticReport(csv_path, table_path, header_path, plots, summary, mismatches)
