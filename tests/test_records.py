"""Run records: what ran (version, commit, tree state, command line) is written with it."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from esovg_drive.bench.records import (
    OutputError,
    check_output_dir,
    earlier_results,
    earlier_results_error,
    machine_header,
    provenance,
    record_duration,
    write_json_atomic,
)

REPO = Path(__file__).resolve().parents[1]


def test_a_checkout_records_its_commit_and_whether_it_differs() -> None:
    record = provenance()
    assert record["version"]
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=False
    )
    if head.returncode != 0:  # a copy without git history: nothing to record
        assert record["git_commit"] is None
        return
    assert record["git_commit"] == head.stdout.strip()
    assert re.fullmatch(r"[0-9a-f]{40}", record["git_commit"])
    status = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no"],
        cwd=REPO, capture_output=True, text=True, check=True,
    )  # fmt: skip
    new = subprocess.run(
        ["git", "ls-files", "--others", "--exclude-standard", "--", "esovg_drive", "envs",
         "agents", "pyproject.toml"],
        cwd=REPO, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert record["git_dirty"] is bool(status.stdout.strip() or new.stdout.strip())
    assert record["cwd"]
    assert machine_header({"a": 1})["provenance"]["git_commit"] == record["git_commit"]


def test_a_new_module_makes_the_checkout_dirty_a_results_folder_does_not(tmp_path: Path) -> None:
    # A checkout of this package as it is: its code committed in a fresh repository.
    clone = tmp_path / "clone"
    shutil.copytree(REPO / "esovg_drive", clone / "esovg_drive",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    (clone / ".gitignore").write_text("__pycache__/\n")
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(clone)]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "-A"], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "code"], check=True)

    def dirty() -> bool:
        code = "from esovg_drive.bench.records import provenance; print(provenance()['git_dirty'])"
        done = subprocess.run(
            [sys.executable, "-c", code], cwd=clone, capture_output=True, text=True, check=True,
            env={**os.environ, "PYTHONPATH": str(clone)},
        )  # fmt: skip
        return done.stdout.strip() == "True"

    assert not dirty()
    (clone / "results").mkdir()
    (clone / "results" / "episodes.csv").write_text("a\n")
    assert not dirty()  # run outputs beside the code are not code
    (clone / "esovg_drive" / "new_module.py").write_text("x = 1\n")
    assert dirty()


def test_the_command_line_is_recorded(tmp_path: Path) -> None:
    code = (
        "import json, sys; from esovg_drive.bench.records import provenance; "
        "print(json.dumps(provenance()))"
    )
    script = tmp_path / "show.py"
    script.write_text(code)
    done = subprocess.run(
        [sys.executable, str(script), "--seed", "7"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    )  # fmt: skip
    record = json.loads(done.stdout)
    assert record["command"] == ["show.py", "--seed", "7"]
    assert record["cwd"] == str(tmp_path)


def test_the_start_is_recorded_and_the_duration_left_for_the_end() -> None:
    before = datetime.now(UTC).replace(microsecond=0)
    record = provenance()
    started = datetime.fromisoformat(record["started_utc"])
    assert started.tzinfo is not None and started.utcoffset() == timedelta(0)
    assert before <= started <= datetime.now(UTC)
    assert record["duration_s"] is None
    given = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)
    header = machine_header({"a": 1}, started=given)
    assert header["provenance"]["started_utc"] == "2026-01-02T03:04:05+00:00"


def test_record_duration_fills_in_the_provenance(tmp_path: Path) -> None:
    path = tmp_path / "header.json"
    write_json_atomic(path, machine_header({"a": 1}))
    assert record_duration(path, 12.345)
    record = json.loads(path.read_text())
    assert record["provenance"]["duration_s"] == 12.3
    assert record["settings"] == {"a": 1}
    assert not record_duration(tmp_path / "missing.json", 1.0)
    (tmp_path / "bad.json").write_text("[1, 2]")
    assert not record_duration(tmp_path / "bad.json", 1.0)


def test_output_checks(tmp_path: Path) -> None:
    check_output_dir(tmp_path / "new" / "deeper")  # missing folders are made later
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match=r"^--out: .*/f is a file, not a folder$"):
        check_output_dir(tmp_path / "f")
    with pytest.raises(OutputError, match=r"/f/sub cannot be made: .*/f is a file"):
        check_output_dir(tmp_path / "f" / "sub")
    out = tmp_path / "out"
    (out / "runs" / "a").mkdir(parents=True)
    (out / "runs" / "a" / "run.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    found = earlier_results(out, ("sim.csv", "runs/*/run.json"))
    assert found == [out / "runs" / "a" / "run.json"]
    message = str(earlier_results_error(out, found))
    assert "runs/a/run.json" in message and "--overwrite" in message
    assert "--resume" not in message
    assert "--resume" in str(earlier_results_error(out, found, resume=True))
