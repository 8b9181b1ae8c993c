"""The switch of the compiled filters (:mod:`esovg_drive.kernels`), kept apart from them.

The filters need Numba (``pip install "esovg-drive[fast]"``; the ``bench`` and ``test``
extras have it too). Numba is imported on first use, not with the package, so that
``import esovg_drive`` stays light. The environment variable ``ESOVG_DRIVE_JIT=0`` turns
the filters off; without Numba they are off. Either way the answers are the same: the
filters only decide what the exact numpy tests would, faster.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import metadata

#: ``None`` until first asked: then whether the filters run.
_state: dict[str, bool | None] = {"on": None, "loaded": False}


def _load() -> bool:
    if os.environ.get("ESOVG_DRIVE_JIT", "1") == "0":
        return False
    try:
        import esovg_drive.kernels  # noqa: F401  (imports Numba)
    except ImportError as exc:  # no Numba, or one that does not import
        if not isinstance(exc, ModuleNotFoundError):
            warnings.warn(f"esovg_drive: compiled filters off ({exc})", stacklevel=3)
        return False
    _state["loaded"] = True
    return True


def jit_enabled() -> bool:
    """Whether the compiled filters are used (the first call imports Numba)."""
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
    time, about 10 s), so that no timed plan pays for it."""
    if jit_enabled():
        from esovg_drive.kernels import warm_up as load

        load()
