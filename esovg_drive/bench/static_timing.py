"""How ``bench static`` times a method on a scene: our ``plan`` and the peers, alike.

Every method is timed the same way: ``time_s`` is the median over ``repeats`` runs of one
query from scratch on the scene, ``build_s`` and ``query_s`` the medians of its two parts
(:data:`TIMERS` says what each contains). :func:`scene_rows` runs every method on one scene
and checks the path lengths against VG's; :func:`warm_up_ours` is the untimed first call.
Re-exported by :mod:`esovg_drive.bench.static`.
"""

from __future__ import annotations

import math
import statistics
import time
from collections import defaultdict
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from esovg_drive.bench.fields import Scene
from esovg_drive.bench.peers import PEER_TIMERS, PEERS, warm_up_scene
from esovg_drive.jit import warm_up as warm_up_kernels
from esovg_drive.planner import plan

if TYPE_CHECKING:
    from esovg_drive.bench.static import StaticSettings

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

#: Our planner's phase columns (medians over the repeats, like the times).
PHASE_COLUMNS = ("prepare_s", "filter_s", "graph_s", "search_s", "validate_s")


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
    (first-call costs, as the peers get); returns the seconds each took, the first one's
    with the compiled filters' loading."""
    scene = warm_up_scene()
    seconds = {}
    for method in ("vg", "esovg", "esovg-add"):
        t0 = time.perf_counter()
        if method == "vg":
            warm_up_kernels()  # the compiled filters load (or compile) here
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
