"""The text of ``bench static``: the paper's Tables 2 and 3 next to ours, the peers, and the
target ratios.

:func:`markdown_tables` gives the tables of ``static.md`` (Table 2, Table 3, all methods, the
build / query split, what each timer contains); :func:`target_ratios` the ratios at the
largest size against the targets; :func:`peer_notes` how the peers ran. The paper's MATLAB
times are :data:`PAPER_TABLE2` and :data:`PAPER_TABLE3`. Re-exported by
:mod:`esovg_drive.bench.static`.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from esovg_drive.bench.peers import extremitypathfinder_numba
from esovg_drive.bench.static_timing import TIMERS

if TYPE_CHECKING:
    from esovg_drive.bench.static import StaticSettings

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


#: A method of the tables and its opening angle (``""`` for none), e.g. ``("esovg", "20.0")``.
_Method = tuple[str, str]
#: Medians by (obstacles, method, rho_deg), as :func:`_median_by` gives them.
_Medians = dict[tuple[int, str, str], float]


def _intro(settings: StaticSettings) -> str:
    """The line above the tables: layout, repeats, seeds, units."""
    n_seeds = len(settings.seeds)
    seeds = "1 seed" if n_seeds == 1 else f"{n_seeds} seeds"
    repeats = "1 repeat" if settings.repeats == 1 else f"{settings.repeats} repeats"
    return (
        f"Layout {settings.layout!r}; every time is the median of {repeats} "
        f"of one query from scratch on a scene, then the median over {seeds}; "
        "all times in milliseconds."
    )


def _table2(
    rows: Sequence[dict[str, Any]], settings: StaticSettings, sizes: Sequence[int], t: _Medians
) -> list[str]:
    """ESOVG's time at each opening angle (the paper's in brackets), the obstacles it
    considered and its mean widenings, per size."""
    considered = _median_by(
        [r for r in rows if r.get("considered") not in (None, "")], "considered"
    )
    rhos = [str(r) for r in settings.rhos_deg]
    out = [
        "**Table 2: ESOVG computation time at each opening angle "
        "(paper's MATLAB time in brackets)**",
        "",
    ]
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
    return out


def _table3(
    rows: Sequence[dict[str, Any]], settings: StaticSettings, sizes: Sequence[int], t: _Medians
) -> list[str]:
    """VG against ESOVG at the first opening angle: times, lengths, improvement rates."""
    length = _median_by(rows, "length")
    r0 = str(settings.rhos_deg[0])
    out = [
        f"**Table 3: conventional VG versus ESOVG at rho={float(r0):g}°**",
        "",
        "| No of obstacles | VG time | VG path length | ESOVG time | ESOVG path length "
        "| Improvement rate (%) | paper's rate (%) |",
        "|---|---|---|---|---|---|---|",
    ]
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
    return out


def _methods_table(
    title: str,
    sizes: Sequence[int],
    methods: Sequence[_Method],
    cell: Callable[[int, str, str], str],
) -> list[str]:
    """A table of every method (columns) per size (rows); ``cell(n, method, rho)`` fills it."""
    names = [m if not r else f"{m} {float(r):g}°" for m, r in methods]
    out = [title, "", "| No of obstacles | " + " | ".join(names) + " |"]
    out.append("|---" * (len(methods) + 1) + "|")
    for n in sizes:
        out.append(f"| {n} | " + " | ".join(cell(n, m, r) for m, r in methods) + " |")
    return out


def markdown_tables(rows: Sequence[dict[str, Any]], settings: StaticSettings) -> str:
    """Tables 2 and 3 of the paper, ours next to theirs, and the peers, as markdown."""
    t = _median_by(rows, "time_s")
    build = _median_by(rows, "build_s")
    query = _median_by(rows, "query_s")
    sizes = sorted({int(r["n_obstacles"]) for r in rows})
    r0 = str(settings.rhos_deg[0])
    methods = [("vg", ""), ("esovg", r0), ("esovg-add", r0)] + [(p, "") for p in settings.peers]
    out = [_intro(settings), "", *_table2(rows, settings, sizes, t), ""]
    out += [*_table3(rows, settings, sizes, t), ""]
    out += _methods_table(
        "**All methods on the same scenes (one query from scratch: build + query)**",
        sizes,
        methods,
        lambda n, m, r: _fmt_s(t.get((n, m, r))),
    )
    out.append("")
    out += _methods_table(
        "**The same times split: build / query** (build: what a further query on the same "
        "obstacles could reuse; ours: input checks, rings, indexing; the peers: their "
        "whole visibility graph)",
        sizes,
        methods,
        lambda n, m, r: f"{_fmt_s(build.get((n, m, r)))} / {_fmt_s(query.get((n, m, r)))}",
    )
    out += ["", "What each timer contains:", ""]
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
