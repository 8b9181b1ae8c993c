"""The figures of ``bench static``, after the paper's Figures 4 and 5.

:func:`write_plots` writes ``fig4_esovg_rho.png`` (ESOVG at each opening angle) and
``fig5_vg_vs_esovg.png`` (VG against ESOVG, with the peers). Figures are made without
pyplot: headless, and the caller's backend (a notebook's) is left alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from esovg_drive.bench.static_tables import _median_by, _Medians

if TYPE_CHECKING:
    from esovg_drive.bench.static import StaticSettings


def _fig4(t: _Medians, sizes: Sequence[int], settings: StaticSettings, path: Path) -> Path:
    """ESOVG's time against the number of obstacles at each opening angle (paper Fig. 4)."""
    from matplotlib.figure import Figure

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
    fig4.savefig(path, dpi=120)
    return path


def _fig5(t: _Medians, sizes: Sequence[int], settings: StaticSettings, path: Path) -> Path:
    """VG, ESOVG at the first opening angle, ESOVG adding obstacles and the peers, on a log
    scale (paper Fig. 5)."""
    from matplotlib.figure import Figure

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
    fig5.savefig(path, dpi=120)
    return path


def write_plots(
    rows: Sequence[dict[str, Any]], settings: StaticSettings, out: Path
) -> tuple[Path, ...]:
    """Figures 4 and 5 of the rows (medians over seeds), into ``out``; returns their paths."""
    t = _median_by(rows, "time_s")
    sizes = sorted({int(r["n_obstacles"]) for r in rows})
    return (
        _fig4(t, sizes, settings, out / "fig4_esovg_rho.png"),
        _fig5(t, sizes, settings, out / "fig5_vg_vs_esovg.png"),
    )
