"""Run records: what ran (version, commit, tree state, command line) is written with it."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from esovg_drive.bench.records import machine_header, provenance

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
    assert record["git_dirty"] is bool(status.stdout.strip())
    assert record["cwd"]
    assert machine_header({"a": 1})["provenance"]["git_commit"] == record["git_commit"]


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
