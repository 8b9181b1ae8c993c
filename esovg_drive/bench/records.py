"""Self-describing benchmark records: the machine, the versions and the settings of a run."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import platform
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import IO, Any

from esovg_drive.jit import jit_version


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


_command_start: datetime | None = None
"""When the running command started (:func:`command_clock`), or None."""


@contextlib.contextmanager
def command_clock() -> Iterator[Callable[[], float]]:
    """Within the block, a command is running that started now: the records written in it
    without a start of their own (a benchmark's header written at its end) give this
    start. Yields the function that returns the seconds since."""
    global _command_start
    previous, _command_start = _command_start, datetime.now(UTC)
    clock = time.perf_counter()
    try:
        yield lambda: time.perf_counter() - clock
    finally:
        _command_start = previous


def utc_iso(when: datetime) -> str:
    """``when`` as ISO 8601 in UTC, to the second: ``"2026-01-01T12:00:00+00:00"``."""
    return when.astimezone(UTC).isoformat(timespec="seconds")


#: Where a file not in git changes what runs (results folders elsewhere do not).
CODE_PATHS = ("esovg_drive", "envs", "agents", "pyproject.toml")


def provenance(started: datetime | None = None) -> dict[str, Any]:
    """What ran: the package version, the git commit of the checkout it was imported from
    (``None`` for an installed copy) and whether its code differed from it (tracked files
    changed, or files not in git under the package, presets or pyproject: a new module), the
    command line, the working directory, when it started (``started``, else the start of
    the :func:`command_clock` block it is in, else now; ISO 8601 UTC) and ``duration_s``, None until
    :func:`record_duration` fills it in at the end (an interrupted run keeps None)."""
    source = Path(__file__).resolve().parents[2]
    commit = dirty = None
    if (source / ".git").exists():
        head = _git(["rev-parse", "HEAD"], source)
        status = _git(["status", "--porcelain", "--untracked-files=no"], source)
        new = _git(["ls-files", "--others", "--exclude-standard", "--", *CODE_PATHS], source)
        status = None if status is None or new is None else status + new
        commit = head.strip() if head else None
        dirty = bool(status.strip()) if status is not None else None
    start = started or _command_start or datetime.now(UTC)
    return {
        "version": _version("esovg-drive"),
        "git_commit": commit,
        "git_dirty": dirty,
        "command": [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv else [],
        "cwd": os.getcwd(),
        "started_utc": utc_iso(start),
        "duration_s": None,
    }


def set_duration(header: dict[str, Any], duration_s: float) -> dict[str, Any]:
    """Put ``duration_s`` (rounded to 0.1 s) into the provenance of ``header``; return it."""
    prov = header.setdefault("provenance", {})
    prov["duration_s"] = round(float(duration_s), 1)
    return header


def record_duration(path: Path, duration_s: float) -> bool:
    """Write ``duration_s`` into the provenance of the JSON record at ``path`` (atomically);
    False, and nothing written, when the file is missing or not a JSON object."""
    try:
        header = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(header, dict):
        return False
    write_json_atomic(path, set_duration(header, duration_s))
    return True


def machine_header(
    settings: Mapping[str, Any],
    extra_packages: Sequence[str] = (),
    started: datetime | None = None,
) -> dict[str, Any]:
    """Host, CPU, Python and library versions (GEOS included; ``jit``: the Numba version
    of the compiled filters, ``None`` when they are off), the time, what ran
    (:func:`provenance`, with its start ``started``) and ``settings``."""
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
        "jit": jit_version(),
        "packages": {name: _version(name) for name in packages},
        "provenance": provenance(started),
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


class OutputError(ValueError):
    """An output path that cannot take a run's files: a file, a folder that cannot be
    made, or a folder holding earlier results that may not be replaced."""


def check_output_dir(out: Path, flag: str = "--out") -> None:
    """Raise :class:`OutputError` naming ``flag`` when ``out``, or the nearest of its parents
    that exists, is not a folder (so ``out`` could not be made or written into)."""
    for path in (out, *out.parents):
        if path.exists() or path.is_symlink():
            if not path.is_dir():
                what = "is" if path == out else f"cannot be made: {path} is"
                raise OutputError(f"{flag}: {out} {what} a file, not a folder")
            return


def earlier_results(out: Path, patterns: Sequence[str]) -> list[Path]:
    """The files in ``out`` that match ``patterns`` (globs relative to it), sorted: what
    an earlier run of the same command left there."""
    if not out.is_dir():
        return []
    found = {path for pattern in patterns for path in out.glob(pattern) if path.is_file()}
    return sorted(found)


def earlier_results_error(
    out: Path, found: Sequence[Path], flag: str = "--out", resume: bool = False
) -> OutputError:
    """The one-line refusal to write into ``out``, which holds ``found`` (earlier results);
    it names ``--overwrite`` (and ``--resume`` where the command has it)."""
    names = [str(p.relative_to(out)) for p in found[:3]] + (["..."] if len(found) > 3 else [])
    fix = "--overwrite to replace them"
    if resume:
        fix = "--resume to continue it, --overwrite to replace it"
    return OutputError(
        f"{flag}: {out} holds earlier results ({', '.join(names)}); use {fix}, or another {flag}"
    )


def remove_files(paths: Iterable[Path]) -> None:
    """Delete ``paths`` (files; a missing one is skipped)."""
    for path in paths:
        path.unlink(missing_ok=True)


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
