"""What the ``esovg-drive`` subcommands share: the parser whose errors are one line, the
one-line error of a command (:func:`_fail`) and the integer argument types.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any, NoReturn


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` after each option's help, unless the help already says its
    default or there is none to show (None, a flag's False, an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        empty = isinstance(default, list | tuple) and not default
        if "default" in text or default is None or default is False or empty:
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (and the help shows the defaults)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        one_line = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")


def _fail(message: object) -> int:
    """Print ``message`` as the one-line error of the command; return its exit status, 2."""
    print(f"esovg-drive: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 2


def _int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: an integer of at least ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {value}")
        return value

    return parse


def _positive_int(flag: str) -> Callable[[str], int]:
    """An argparse type: an integer of at least 1 (argparse names ``flag`` in its errors)."""
    return _int_at_least(1)
