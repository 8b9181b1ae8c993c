"""The output folder of a run: the earlier results in it (refused, or deleted on a fresh
start), and resuming it: its settings checked, its finished episodes kept, torn rows dropped.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

from esovg_drive.bench.records import (
    OutputError,
    check_output_dir,
    earlier_results,
    earlier_results_error,
    remove_files,
)

#: What a run leaves in its folder (globs relative to it): an ``--out`` holding any of them
#: holds an earlier run.
RESULT_PATTERNS = ("episodes.csv", "steps.csv", "run.json", "snapshots/ep*_step*.png")
#: Settings in run.json that a resumed run must share with the run it continues.
RESUME_KEYS = ("env", "agent", "seed", "max_steps")


class ResumeError(ValueError):
    """A run that cannot be resumed into its folder; the message says what differs."""


def _check_folder(out: Path, resume: bool, exist_ok: bool) -> list[Path]:
    """Check ``out`` before anything runs; return the earlier results in it (which a fresh
    start deletes)."""
    check_output_dir(out)
    found = earlier_results(out, RESULT_PATTERNS)
    if found and not resume and not exist_ok:
        raise earlier_results_error(out, found, resume=True)
    return found


def _open_folder(
    out: Path, settings: dict[str, Any], episodes: int, resume: bool, found: list[Path]
) -> tuple[list[dict[str, str]], list[dict[str, str]], set[int]]:
    """Make ``out``; with ``resume``, check its run and keep its finished episodes (their
    rows, step rows and indices), else delete the earlier results ``found`` in it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--out: cannot make {out}: {exc.strerror or exc}") from exc
    record_path = out / "run.json"
    kept_rows: list[dict[str, str]] = []
    kept_steps: list[dict[str, str]] = []
    if resume and record_path.exists():
        _check_resumable(record_path, settings)
        kept_rows, kept_steps = _recover(out)
    else:
        remove_files(found)
    done = {int(row["episode"]) for row in kept_rows}
    if done and max(done) >= episodes:
        raise ResumeError(
            f"--episodes: {out} already holds episode {max(done)}, so --resume needs "
            f"--episodes {max(done) + 1} or more (got {episodes})"
        )
    settings["n_resumed"] = len(done)
    return kept_rows, kept_steps, done


def _differences(old: Any, new: Any, prefix: str) -> list[str]:
    """Dotted keys under ``prefix`` whose values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        keys = list(old) + [k for k in new if k not in old]
        found: list[str] = []
        for key in keys:
            found += _differences(old.get(key), new.get(key), f"{prefix}.{key}")
        return found
    return [] if old == new else [prefix]


def _check_resumable(record_path: Path, settings: dict[str, Any]) -> None:
    try:
        old = json.loads(record_path.read_text())["settings"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ResumeError(f"resume: cannot read the settings of {record_path}: {exc}") from exc
    new = json.loads(json.dumps(settings, default=str))
    found: list[str] = []
    for key in RESUME_KEYS:
        keys = _differences(old.get(key), new.get(key), key)
        if keys == [key]:
            found.append(f"{key} ({old.get(key)!r} in run.json, {new.get(key)!r} now)")
        elif keys:
            found.append(f"{key} ({', '.join(keys)})")
    if found:
        raise ResumeError(
            f"resume: {record_path} was written with other settings: "
            + "; ".join(found)
            + " differ (use another --out, or run without --resume to start over)"
        )


def complete_rows(path: Path, fields: tuple[str, ...]) -> list[dict[str, str]]:
    """The whole rows of a CSV written by :class:`~esovg_drive.bench.records.RowWriter`: a
    torn last line is dropped.

    Raises :class:`ResumeError` when the file's header is not ``fields``.
    """
    if not path.exists():
        return []
    with path.open(newline="") as f:
        text = f.read()
    text = text[: text.rfind("\n") + 1]  # a row is whole only with its line end
    rows: list[dict[str, str]] = []
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None:
            return rows
        if header != list(fields):
            missing = [f for f in fields if f not in header]
            extra = [f for f in header if f not in fields]
            what = "; ".join(
                f"{label} {', '.join(names)}"
                for label, names in (("lacks", missing), ("has unknown", extra))
                if names
            )
            raise ResumeError(
                f"resume: {path}: its columns are not those of this version "
                f"({what or 'in another order'}); an older run cannot be continued "
                "(use another --out, or run without --resume to start over)"
            )
        for values in reader:
            if len(values) != len(fields):
                break
            rows.append(dict(zip(fields, values, strict=True)))
    except csv.Error:
        pass  # a torn quoted field: keep the rows before it
    return rows


def _write_rows_atomic(path: Path, fields: tuple[str, ...], rows: list[dict[str, str]]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(fields))
        writer.writeheader()
        writer.writerows(rows)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _recover(out: Path) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    """Keep the finished episodes in ``out`` (rewritten whole); return their rows."""
    from esovg_drive.episode import EPISODE_FIELDS, STEP_FIELDS

    episodes: list[dict[str, str]] = []
    seen: set[int] = set()
    for row in complete_rows(out / "episodes.csv", EPISODE_FIELDS):
        try:
            episode = int(row["episode"])
        except ValueError:
            break
        if episode not in seen:
            seen.add(episode)
            episodes.append(row)
    # steps are written before their episode's row: those of unfinished episodes go
    steps = [s for s in complete_rows(out / "steps.csv", STEP_FIELDS) if _int(s["episode"]) in seen]
    _write_rows_atomic(out / "episodes.csv", EPISODE_FIELDS, episodes)
    _write_rows_atomic(out / "steps.csv", STEP_FIELDS, steps)
    return episodes, steps


def _int(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        return None
