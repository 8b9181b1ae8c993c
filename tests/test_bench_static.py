"""The static benchmark harness on a tiny input: every promised file, column and check."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from esovg_drive.bench.fields import random_field
from esovg_drive.bench.peers import (
    PEERS,
    PeerResult,
    available_peers,
    extremitypathfinder_numba,
    warm_up,
    warm_up_scene,
)
from esovg_drive.bench.static import FIELDS, TIMERS, StaticSettings, run_static
from esovg_drive.cli import main
from esovg_drive.planner import plan


def test_random_field_is_deterministic_and_disjoint() -> None:
    a, b = random_field(20, seed=3), random_field(20, seed=3)
    assert [p.wkb for p in a.obstacles] == [p.wkb for p in b.obstacles]
    assert a.n_obstacles == 20
    for i, p in enumerate(a.obstacles):
        assert p.is_valid and p.area > 0
        for q in a.obstacles[i + 1 :]:
            assert not p.intersects(q)
    assert random_field(20, seed=4).obstacles[0].wkb != a.obstacles[0].wkb


def test_run_static_writes_every_file(tmp_path: Path) -> None:
    settings = StaticSettings(sizes=(0, 6), seeds=(0, 1), rhos_deg=(20.0, 35.0), repeats=1)
    report = run_static(settings, tmp_path, progress=False)
    with report.csv_path.open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0].keys()) == FIELDS
    methods = {r["method"] for r in rows}
    assert {"vg", "esovg", "esovg-add"} | set(settings.peers) == methods
    # One row per method and rho for each scene.
    per_scene = 1 + len(settings.rhos_deg) + 1 + len(settings.peers)
    assert len(rows) == per_scene * len(settings.sizes) * len(settings.seeds)
    assert all(r["length_matches_vg"] == "True" for r in rows)
    assert report.mismatches == 0
    for r in rows:  # every row says what its timer holds; the whole is build + query
        assert r["timer"] == TIMERS[r["method"]]
        build, query, whole = (float(r[k]) for k in ("build_s", "query_s", "time_s"))
        assert build >= 0 and query >= 0
        assert build + query == pytest.approx(whole, rel=1e-9, abs=1e-12)  # one repeat
    header = json.loads(report.header_path.read_text())
    for key in ("host", "cpu", "python", "numpy", "shapely", "geos", "settings", "timing"):
        assert key in header
    timing = header["timing"]
    assert "median of 1 repeat of one query" in timing["statistic"]
    methods_run = {"vg", "esovg", "esovg-add", *settings.peers}
    assert set(timing["timers"]) == methods_run == set(timing["warm_up_s"])
    if "extremitypathfinder" in settings.peers:
        assert {"extremitypathfinder", "numba", "networkx"} <= set(header["packages"])
        assert header["extremitypathfinder_numba"] is extremitypathfinder_numba()
    if "pyvisgraph" in settings.peers:
        assert header["packages"]["pyvisgraph"]
    table = report.table_path.read_text()
    assert "Table 2" in table and "Table 3" in table and "Improvement rate" in table
    assert "median of 1 repeat of one query" in table and "build / query" in table
    assert "What each timer contains" in table
    for plot in report.plots:
        assert plot.stat().st_size > 1000
        assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.skipif(not available_peers(), reason="the [bench] extra is not installed")
def test_peers_agree_with_us_on_small_fields(tmp_path: Path) -> None:
    settings = StaticSettings(sizes=(12,), seeds=(0, 1, 2), rhos_deg=(20.0,), repeats=2)
    report = run_static(settings, tmp_path, progress=False)
    assert report.mismatches == 0
    with report.csv_path.open() as f:
        rows = list(csv.DictReader(f))
    # Peers and ours: the same number of repeats, the same statistic, stated once.
    assert len(rows) == (3 + len(settings.peers)) * 3
    assert (
        "median of 2 repeats" in json.loads(report.header_path.read_text())["timing"]["statistic"]
    )
    if "extremitypathfinder" in settings.peers:
        numba = "with Numba" if extremitypathfinder_numba() else "WITHOUT Numba"
        assert numba in report.summary


@pytest.mark.skipif(not available_peers(), reason="the [bench] extra is not installed")
def test_peers_split_build_and_query_on_the_warm_up_scene() -> None:
    scene = warm_up_scene()
    expected = plan(scene.start, scene.goal, scene.obstacles, method="vg").length
    assert expected > 100.0  # the straight route is blocked: a real graph search
    seconds = warm_up(available_peers())
    assert set(seconds) == set(available_peers())
    for name in available_peers():
        result = PEERS[name][1](scene)
        assert isinstance(result, PeerResult)
        assert result.build_s >= 0 and result.query_s >= 0
        assert result.time_s == result.build_s + result.query_s
        assert result.length == pytest.approx(expected, rel=1e-6)


def test_cli_bench_static(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "bench",
            "static",
            "--sizes",
            "5",
            "--seeds",
            "1",
            "--repeats",
            "1",
            "--no-peers",
            "--no-progress",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "Table 3" in out and "all methods agree" in out
    assert (tmp_path / "static.csv").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rhos", "95"], "rhos_deg"),
        (["--repeats", "0"], "repeats"),
        (["--seeds", "0"], "--seeds"),
    ],
)
def test_cli_bench_static_rejects_bad_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    code = main(["bench", "static", "--no-progress", "--out", str(tmp_path), *args])
    assert code == 2
    assert message in capsys.readouterr().err


def test_settings_reject_unknown_peer() -> None:
    with pytest.raises(ValueError, match="peers"):
        StaticSettings(peers=("nosuchpeer",))
