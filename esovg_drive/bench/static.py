"""The paper's static benchmark (Tables 2 and 3, Figures 4 and 5), with peers, in one run.

Every method runs on the same scenes in the same process: ESOVG at each opening angle,
the full visibility graph, ESOVG with obstacle adding, and, when installed, pyvisgraph
and extremitypathfinder. Every method is timed the same way: ``time_s`` is the median over
``repeats`` runs of one query from scratch on the scene, ``build_s`` and ``query_s`` the
medians of its two parts (:data:`TIMERS` says what each contains). Before any timer starts,
every method runs once on a throw-away scene (imports, Numba's JIT compilation of
extremitypathfinder, first-call costs). See ``docs/benchmarks.md``.
"""

from __future__ import annotations

import math
import statistics
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from esovg_drive.bench.fields import LAYOUTS, Scene, random_field
from esovg_drive.bench.peers import (
    PEER_TIMERS,
    PEERS,
    available_peers,
    extremitypathfinder_numba,
    warm_up,
    warm_up_scene,
)
from esovg_drive.bench.records import (
    RowWriter,
    machine_header,
    write_json_atomic,
    write_text_atomic,
)
from esovg_drive.planner import plan

#: The paper's MATLAB results: obstacles -> seconds at rho = 20, 30, 40 (Table 2).
PAPER_TABLE2: dict[int, tuple[float, float, float]] = {
    15: (0.0679, 0.0955, 0.1251),
    30: (0.1311, 0.1808, 0.2753),
    45: (0.1599, 0.1992, 0.3683),
    60: (0.2439, 0.2903, 0.5371),
    75: (0.3541, 0.4602, 0.8798),
    90: (0.3880, 0.5607, 1.2418),
    105: (0.4545, 0.7324, 1.5761),
    120: (0.6156, 1.0248, 2.1233),
    150: (1.0334, 1.6662, 3.0275),
}
#: The paper's MATLAB results: obstacles -> (VG seconds, ESOVG rho=20 seconds) (Table 3).
PAPER_TABLE3: dict[int, tuple[float, float]] = {
    15: (0.1862, 0.0679),
    30: (0.6523, 0.1311),
    45: (1.4568, 0.1599),
    60: (2.2357, 0.2439),
    75: (3.2087, 0.3541),
    90: (4.4143, 0.3880),
    105: (6.0465, 0.4545),
    120: (7.3873, 0.6156),
    150: (11.8671, 1.0334),
}

#: What the timers of our methods contain (one ``plan`` call, split by its own timings).
OUR_TIMER = (
    "plan(): build = input checks + rings + indexing (timings.prepare_s); "
    "query = the rest (filter + graph + search + validation)"
)
#: What each method's timers contain: ``time_s`` = ``build_s`` + ``query_s``.
TIMERS: dict[str, str] = {
    "vg": OUR_TIMER,
    "esovg": OUR_TIMER,
    "esovg-add": OUR_TIMER,
    **PEER_TIMERS,
}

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
#: Our planner's phase columns (medians over the repeats, like the times).
PHASE_COLUMNS = ("prepare_s", "filter_s", "graph_s", "search_s", "validate_s")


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


def _median(values: Sequence[float]) -> float:
    return statistics.median(values) if values else math.nan


def _time_plan(scene: Scene, method: str, rho: float, settings: StaticSettings) -> dict[str, Any]:
    """``repeats`` timed ``plan`` calls; medians of the whole call, its parts and phases."""
    times: list[float] = []
    phases: dict[str, list[float]] = defaultdict(list)
    result = None
    for _ in range(settings.repeats):
        t0 = time.perf_counter()
        result = plan(
            scene.start,
            scene.goal,
            scene.obstacles,
            method=method,
            rho=rho,
            rho_step=settings.rho_step_deg,
        )
        times.append(time.perf_counter() - t0)
        t = result.timings
        for name in PHASE_COLUMNS:
            phases[name].append(getattr(t, name))
        phases["query_s"].append(times[-1] - t.prepare_s)
    assert result is not None
    return {
        "method": method,
        "rho_deg": result.rho if method != "vg" else "",
        "time_s": _median(times),
        "build_s": _median(phases["prepare_s"]),
        "query_s": _median(phases["query_s"]),
        "timer": TIMERS[method],
        "length": result.length,
        "found": result.found,
        "considered": result.considered,
        "total": result.total,
        "widenings": result.widenings,
        "n_nodes": result.n_nodes,
        "n_edges": result.n_edges,
        **{name: _median(phases[name]) for name in PHASE_COLUMNS},
    }


def _time_peer(scene: Scene, name: str, settings: StaticSettings) -> dict[str, Any]:
    """``repeats`` timed runs of one peer (each builds its graph and answers the query)."""
    runs = [PEERS[name][1](scene) for _ in range(settings.repeats)]
    length = runs[0].length
    return {
        "method": name,
        "rho_deg": "",
        "time_s": _median([r.time_s for r in runs]),
        "build_s": _median([r.build_s for r in runs]),
        "query_s": _median([r.query_s for r in runs]),
        "timer": TIMERS[name],
        "length": length,
        "found": math.isfinite(length),
        "total": scene.n_obstacles,
    }


def warm_up_ours(settings: StaticSettings) -> dict[str, float]:
    """One untimed ``plan`` per method of ours on the throw-away scene of the peers' warm-up
    (first-call costs, as the peers get); returns the seconds each took."""
    scene = warm_up_scene()
    seconds = {}
    for method in ("vg", "esovg", "esovg-add"):
        t0 = time.perf_counter()
        plan(scene.start, scene.goal, scene.obstacles, method=method, rho=settings.rhos_deg[0])
        seconds[method] = round(time.perf_counter() - t0, 4)
    return seconds


def _same_length(a: float, b: float, rel: float) -> bool:
    if math.isinf(a) or math.isinf(b):
        return math.isinf(a) and math.isinf(b)
    return abs(a - b) <= rel * max(1.0, abs(b))


def scene_rows(scene: Scene, settings: StaticSettings) -> list[dict[str, Any]]:
    """All methods on one scene: one row per method and opening angle."""
    rows = [_time_plan(scene, "vg", settings.rhos_deg[0], settings)]
    for rho in settings.rhos_deg:
        row = _time_plan(scene, "esovg", rho, settings)
        row["rho_deg"] = rho  # the initial angle names the row; widenings say if it grew
        rows.append(row)
    add = _time_plan(scene, "esovg-add", settings.rhos_deg[0], settings)
    add["rho_deg"] = settings.rhos_deg[0]
    rows.append(add)
    if scene.n_obstacles <= settings.peer_max_obstacles:
        rows.extend(_time_peer(scene, name, settings) for name in settings.peers)
    vg_length = rows[0]["length"]
    for row in rows:
        row.update(n_obstacles=scene.n_obstacles, seed=scene.seed)
        ours = row["method"] in ("vg", "esovg", "esovg-add")
        # Ours are exact to rounding; the peers compute lengths their own way.
        row["length_matches_vg"] = _same_length(row["length"], vg_length, 1e-9 if ours else 1e-6)
    return rows


@dataclass(frozen=True)
class StaticReport:
    """Where ``bench static`` wrote its files, and the summary it printed."""

    csv_path: Path
    table_path: Path
    header_path: Path
    plots: tuple[Path, ...]
    summary: str
    mismatches: int


def _median_by(rows: Sequence[dict[str, Any]], key: str) -> dict[tuple[int, str, str], float]:
    groups: dict[tuple[int, str, str], list[float]] = defaultdict(list)
    for r in rows:
        groups[(int(r["n_obstacles"]), str(r["method"]), str(r["rho_deg"]))].append(float(r[key]))
    return {k: statistics.median(v) for k, v in groups.items()}


def _fmt_s(x: float | None) -> str:
    """Seconds shown as milliseconds."""
    if x is None or math.isnan(x):
        return "-"
    return f"{x * 1e3:.2f}" if x >= 0.01 else f"{x * 1e3:.3f}"


def markdown_tables(rows: Sequence[dict[str, Any]], settings: StaticSettings) -> str:
    """Tables 2 and 3 of the paper, ours next to theirs, and the peers, as markdown."""
    t = _median_by(rows, "time_s")
    length = _median_by(rows, "length")
    considered = _median_by(
        [r for r in rows if r.get("considered") not in (None, "")], "considered"
    )
    sizes = sorted({int(r["n_obstacles"]) for r in rows})
    rhos = [str(r) for r in settings.rhos_deg]
    out = [
        f"Layout {settings.layout!r}; every time is the median of {settings.repeats} repeats "
        f"of one query from scratch on a scene, then the median over {len(settings.seeds)} "
        "seeds; all times in milliseconds.",
        "",
    ]
    out.append(
        "**Table 2: ESOVG computation time at each opening angle "
        "(paper's MATLAB time in brackets)**"
    )
    out.append("")
    widen: dict[tuple[int, str], list[int]] = defaultdict(list)
    for r in rows:
        if r["method"] == "esovg":
            widen[(int(r["n_obstacles"]), str(r["rho_deg"]))].append(int(r["widenings"]))
    out.append(
        "| Number of obstacles | "
        + " | ".join(f"rho={float(r):g}°" for r in rhos)
        + " | considered at "
        + " / ".join(f"{float(r):g}°" for r in rhos)
        + " | mean widenings |"
    )
    out.append("|---" * (len(rhos) + 3) + "|")
    for n in sizes:
        cells = []
        for k, rho in enumerate(rhos):
            paper = PAPER_TABLE2.get(n)
            ref = f" ({paper[k] * 1e3:.1f})" if paper and k < 3 else ""
            cells.append(_fmt_s(t.get((n, "esovg", rho))) + ref)
        cons = " / ".join(f"{considered.get((n, 'esovg', r), float('nan')):g}" for r in rhos)
        wid = " / ".join(f"{statistics.mean(widen[(n, r)]):.1f}" for r in rhos if widen[(n, r)])
        out.append(f"| {n} | " + " | ".join(cells) + f" | {cons} of {n} | {wid} |")
    out.append("")
    r0 = rhos[0]
    out.append(f"**Table 3: conventional VG versus ESOVG at rho={float(r0):g}°**")
    out.append("")
    out.append(
        "| No of obstacles | VG time | VG path length | ESOVG time | ESOVG path length "
        "| Improvement rate (%) | paper's rate (%) |"
    )
    out.append("|---|---|---|---|---|---|---|")
    for n in sizes:
        vg_t, es_t = t.get((n, "vg", "")), t.get((n, "esovg", r0))
        rate = 100.0 * (1.0 - es_t / vg_t) if vg_t and es_t is not None else float("nan")
        paper3 = PAPER_TABLE3.get(n)
        paper_rate = f"{100.0 * (1.0 - paper3[1] / paper3[0]):.1f}" if paper3 else "-"
        out.append(
            f"| {n} | {_fmt_s(vg_t)} | {length.get((n, 'vg', ''), float('nan')):.4f} | "
            f"{_fmt_s(es_t)} | {length.get((n, 'esovg', r0), float('nan')):.4f} | {rate:.1f} | "
            f"{paper_rate} |"
        )
    methods = [("vg", ""), ("esovg", r0), ("esovg-add", r0)] + [(p, "") for p in settings.peers]
    names = [m if not r else f"{m} {float(r):g}°" for m, r in methods]
    out.append("")
    out.append("**All methods on the same scenes (one query from scratch: build + query)**")
    out.append("")
    out.append("| No of obstacles | " + " | ".join(names) + " |")
    out.append("|---" * (len(methods) + 1) + "|")
    for n in sizes:
        out.append(f"| {n} | " + " | ".join(_fmt_s(t.get((n, m, r))) for m, r in methods) + " |")
    build = _median_by(rows, "build_s")
    query = _median_by(rows, "query_s")
    out.append("")
    out.append(
        "**The same times split: build / query** (build: what a further query on the same "
        "obstacles could reuse; ours: input checks, rings, indexing; the peers: their "
        "whole visibility graph)"
    )
    out.append("")
    out.append("| No of obstacles | " + " | ".join(names) + " |")
    out.append("|---" * (len(methods) + 1) + "|")
    for n in sizes:
        cells = [
            f"{_fmt_s(build.get((n, m, r)))} / {_fmt_s(query.get((n, m, r)))}" for m, r in methods
        ]
        out.append(f"| {n} | " + " | ".join(cells) + " |")
    out.append("")
    out.append("What each timer contains:")
    out.append("")
    for m in dict.fromkeys(m for m, _ in methods):
        out.append(f"- `{m}`: {TIMERS[m]}")
    return "\n".join(out) + "\n"


_Key = tuple[str, str, str]  # (method, rho_deg, column)


def _checks(settings: StaticSettings) -> list[tuple[_Key, _Key, str, float | None]]:
    """The ratios reported at the largest size: (numerator, denominator, label, target), where
    a positive target is an upper bound of the ratio and a negative one minus a lower bound."""
    r0 = str(settings.rhos_deg[0])
    esovg = ("esovg", r0, "time_s")
    vg = ("vg", "", "time_s")
    # Issue 12's targets at 150 obstacles, by layout (no targets for other layouts).
    if settings.layout == "walls":
        esovg_vg, vg_target = 0.30, {}
        peer_target = {"pyvisgraph": 50.0, "extremitypathfinder": 50.0}
    elif settings.layout == "uniform":
        esovg_vg = 0.05
        peer_target = {"pyvisgraph": 300.0, "extremitypathfinder": 100.0}
        vg_target = {"pyvisgraph": 20.0}
    else:
        esovg_vg, peer_target, vg_target = None, {}, {}  # type: ignore[assignment]
    label = "ESOVG / VG (paper: 0.087" + (f", target <= {esovg_vg:g})" if esovg_vg else ")")
    checks: list[tuple[_Key, _Key, str, float | None]] = [
        (vg, esovg, "VG / ESOVG", None),
        (esovg, vg, label, esovg_vg),
    ]
    for peer in settings.peers:
        whole = (peer, "", "time_s")
        target = peer_target.get(peer)
        label = f"{peer} / ESOVG" + (f" (target >= {target:g})" if target else "")
        checks.append((whole, esovg, label, -target if target else None))
        v_target = vg_target.get(peer)
        label = f"{peer} / our VG" + (f" (target >= {v_target:g})" if v_target else "")
        checks.append((whole, vg, label, -v_target if v_target else None))
        checks.append(
            ((peer, "", "query_s"), esovg, f"{peer} query alone, graph prebuilt / ESOVG", None)
        )
    return checks


def target_ratios(rows: Sequence[dict[str, Any]], settings: StaticSettings) -> list[str]:
    """The issue's targets at the largest size, as ratios of per-seed times (median over seeds).

    Whole times (build + query) against ESOVG's whole ``plan``; the last line per peer
    divides its query alone (its graph built beforehand, as for many queries on one
    unchanging map) by ESOVG's whole ``plan``, for the reader, with no target.
    """
    n = max(int(r["n_obstacles"]) for r in rows)
    per_seed: dict[int, dict[_Key, float]] = defaultdict(dict)
    for r in rows:
        if int(r["n_obstacles"]) == n:
            for key in ("time_s", "query_s"):
                value = r.get(key)
                if value not in (None, ""):
                    per_seed[int(r["seed"])][(str(r["method"]), str(r["rho_deg"]), key)] = float(
                        value
                    )

    def ratio(num: _Key, den: _Key) -> float | None:
        vals = [s[num] / s[den] for s in per_seed.values() if num in s and den in s and s[den]]
        return statistics.median(vals) if vals else None

    lines = [f"Ratios at {n} obstacles, median over seeds of per-scene ratios:"]
    for num, den, label, target in _checks(settings):
        value = ratio(num, den)
        if value is None:
            continue
        verdict = ""
        if target is not None:
            ok = value <= target if target > 0 else value >= -target
            verdict = "  ok" if ok else "  MISSED"
        lines.append(f"  {label}: {value:.3f}{verdict}")
    return lines


def peer_notes(settings: StaticSettings) -> list[str]:
    """How the peers ran: extremitypathfinder with or without Numba."""
    if "extremitypathfinder" not in settings.peers:
        return []
    if extremitypathfinder_numba():
        return [f"extremitypathfinder ran with Numba {_dist_version('numba')} (JIT warmed up)."]
    return [
        "extremitypathfinder ran WITHOUT Numba (pure Python, slower than it can be): "
        'pip install "esovg-drive[bench]" installs extremitypathfinder[numba].'
    ]


def _dist_version(name: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _plots(rows: Sequence[dict[str, Any]], settings: StaticSettings, out: Path) -> tuple[Path, ...]:
    # Figures without pyplot: headless, and the caller's backend (a notebook's) is left alone.
    from matplotlib.figure import Figure

    t = _median_by(rows, "time_s")
    sizes = sorted({int(r["n_obstacles"]) for r in rows})
    fig4 = Figure(figsize=(6, 4))
    ax = fig4.subplots()
    for r in settings.rhos_deg:
        ax.plot(
            sizes,
            [t.get((n, "esovg", str(r)), math.nan) * 1e3 for n in sizes],
            "o-",
            label=f"ESOVG rho={r:g}°",
        )
    ax.set_xlabel("number of obstacles")
    ax.set_ylabel("computation time (ms)")
    ax.set_title("ESOVG at different opening angles (cf. paper Fig. 4)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig4.tight_layout()
    p4 = out / "fig4_esovg_rho.png"
    fig4.savefig(p4, dpi=120)

    fig5 = Figure(figsize=(6, 4))
    ax = fig5.subplots()
    r0 = str(settings.rhos_deg[0])
    series = [
        ("vg", "", "our full VG"),
        ("esovg", r0, f"ESOVG rho={float(r0):g}°"),
        ("esovg-add", r0, "ESOVG (add colliding)"),
    ]
    series += [(p, "", p) for p in settings.peers]
    for m, rho, label in series:
        ys = [t.get((n, m, rho), math.nan) * 1e3 for n in sizes]
        if not all(math.isnan(y) for y in ys):
            ax.plot(sizes, ys, "o-", label=label)
    ax.set_yscale("log")
    ax.set_xlabel("number of obstacles")
    ax.set_ylabel("computation time (ms, log scale)")
    ax.set_title("VG versus ESOVG, with peers (cf. paper Fig. 5)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig5.tight_layout()
    p5 = out / "fig5_vg_vs_esovg.png"
    fig5.savefig(p5, dpi=120)
    return p4, p5


def run_static(settings: StaticSettings, out: Path, progress: bool = True) -> StaticReport:
    """Run the benchmark, writing ``static.csv`` row by row, then the tables and plots."""
    out.mkdir(parents=True, exist_ok=True)
    header_path = out / "static_header.json"
    # Warm every method up before the first timer (imports, JIT, first calls).
    warm_s = {**warm_up_ours(settings), **warm_up(settings.peers)}
    extra = list(settings.peers)
    if "extremitypathfinder" in settings.peers:
        extra += ["numba", "networkx"]
    header = machine_header(asdict(settings), extra_packages=extra)
    header["timing"] = {
        "statistic": f"per scene and method, the median of {settings.repeats} repeats of one "
        "query from scratch: time_s of the whole timer, build_s and query_s of its two parts "
        "(medians of parts need not add up to time_s exactly); tables: median over seeds",
        "timers": {m: TIMERS[m] for m in ("vg", "esovg", "esovg-add", *settings.peers)},
        "warm_up_s": warm_s,
    }
    if "extremitypathfinder" in settings.peers:
        header["extremitypathfinder_numba"] = extremitypathfinder_numba()
    write_json_atomic(header_path, header)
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
    table = markdown_tables(rows, settings)
    mismatches = sum(1 for r in rows if not r["length_matches_vg"])
    ratios = target_ratios(rows, settings)
    agree = (
        "all methods agree on every scene"
        if mismatches == 0
        else f"{mismatches} rows DIFFER from VG"
    )
    notes = "".join(f"{line}\n" for line in peer_notes(settings))
    summary = table + "\n" + "\n".join(ratios) + f"\nPath lengths: {agree}\n" + notes
    table_path = out / "static.md"
    write_text_atomic(table_path, summary)
    plots = _plots(rows, settings, out)
    return StaticReport(csv_path, table_path, header_path, plots, summary, mismatches)
