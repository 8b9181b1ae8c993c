"""Self-describing benchmark records: the machine, the versions and the settings of a run."""

from __future__ import annotations

import csv
import json
import os
import platform
import socket
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import IO, Any


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git(args: Sequence[str], cwd: Path) -> str | None:
    try:
        done = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout


def provenance() -> dict[str, Any]:
    """What ran: the package version, the git commit of the checkout it was imported from
    (``None`` for an installed copy) and whether tracked files differed from it, the
    command line and the working directory."""
    source = Path(__file__).resolve().parents[2]
    commit = dirty = None
    if (source / ".git").exists():
        head = _git(["rev-parse", "HEAD"], source)
        status = _git(["status", "--porcelain", "--untracked-files=no"], source)
        commit = head.strip() if head else None
        dirty = bool(status.strip()) if status is not None else None
    return {
        "version": _version("esovg-drive"),
        "git_commit": commit,
        "git_dirty": dirty,
        "command": [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv else [],
        "cwd": os.getcwd(),
    }


def machine_header(
    settings: Mapping[str, Any], extra_packages: Sequence[str] = ()
) -> dict[str, Any]:
    """Host, CPU, Python and library versions (GEOS included), the time, what ran
    (:func:`provenance`) and ``settings``."""
    import numpy
    import shapely

    packages = ["esovg-drive", "numpy", "shapely", *extra_packages]
    return {
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
        "shapely": shapely.__version__,
        "geos": shapely.geos_version_string,
        "packages": {name: _version(name) for name in packages},
        "provenance": provenance(),
        "settings": dict(settings),
    }


def write_json_atomic(path: Path, data: Mapping[str, Any]) -> None:
    """Write ``data`` as JSON to ``path`` via a temporary file and a rename."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file and a rename."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class RowWriter:
    """A CSV file written one whole, flushed row at a time (an interrupted run keeps its rows)."""

    def __init__(self, path: Path, fields: Sequence[str], append: bool = False) -> None:
        """Start ``path`` with a header row, or with ``append`` add rows to its end (a
        header is written only when the file is missing or empty)."""
        self.path = path
        self.fields = list(fields)
        fresh = not append or not path.exists() or path.stat().st_size == 0
        self._file: IO[str] = path.open("w" if not append else "a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=self.fields, extrasaction="raise")
        if fresh:
            self._writer.writeheader()
        self._file.flush()

    def write(self, row: Mapping[str, Any]) -> None:
        self._writer.writerow(row)
        self._file.flush()

    def write_many(self, rows: Iterable[Mapping[str, Any]]) -> None:
        for row in rows:
            self._writer.writerow(row)
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> RowWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
