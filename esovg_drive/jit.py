"""The switch of the compiled filters (:mod:`esovg_drive.kernels`), kept apart from them.

The filters need Numba (``pip install "esovg-drive[fast]"``; the ``bench`` and ``test``
extras have it too). Numba is imported on first use, not with the package, so that
``import esovg_drive`` stays light. The environment variable ``ESOVG_DRIVE_JIT=0`` turns
the filters off; without Numba they are off. Either way the answers are the same: the
filters only decide what the exact numpy tests would, faster.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

#: ``None`` until first asked: then whether the filters run.
_state: dict[str, bool | None] = {"on": None}


def _load() -> bool:
    """Import Numba and the filters, and load (or compile) them all now; ``False`` with a
    warning when that fails (the numpy tests then run alone)."""
    if os.environ.get("ESOVG_DRIVE_JIT", "1") == "0":
        return False
    try:
        from esovg_drive import expansion, kernels  # imports Numba

        _drop_stale_cache(Path(expansion.__file__), Path(kernels.__file__))
        kernels.warm_up()
    except ModuleNotFoundError:  # no Numba: the numpy tests alone, silently
        return False
    except Exception as exc:  # a Numba that does not import or compile here
        warnings.warn(f"esovg_drive: compiled filters off ({exc})", stacklevel=3)
        return False
    return True


def _drop_stale_cache(expansion: Path, kernels: Path) -> None:
    """Numba's disk cache of the filters does not notice a change of the exact signs they
    inline from another file: when ``expansion.py`` changed, drop the filters' cache."""
    cache = kernels.parent / "__pycache__"
    stamp = cache / "esovg_drive_expansion.sha256"
    digest = hashlib.sha256(expansion.read_bytes()).hexdigest()
    try:
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for old in cache.glob(f"{kernels.stem}.*.nb[ci]"):
            old.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: Numba caches elsewhere, from a fresh install
        pass


def jit_enabled() -> bool:
    """Whether the compiled filters are used (the first call imports Numba and loads them;
    not thread-safe, like :func:`jit_disabled`)."""
    on = _state["on"]
    if on is None:
        on = _state["on"] = _load()
    return on


def jit_version() -> str | None:
    """The Numba version the filters run with; ``None`` when they are off."""
    return metadata.version("numba") if jit_enabled() else None


@contextmanager
def jit_disabled() -> Iterator[None]:
    """Within the block, the numpy tests run alone (for comparisons and tests)."""
    before = jit_enabled()
    _state["on"] = False
    try:
        yield
    finally:
        _state["on"] = before


def warm_up() -> None:
    """Load the compiled filters now (from Numba's disk cache, or compile them the first
    time, some seconds), so that no timed plan pays for it."""
    jit_enabled()
