"""The testbed's own exceptions: each one is a clear one-line message for the user."""

from __future__ import annotations

import reprlib
from pathlib import Path
from typing import Any

QUOTE_LIMIT = 80  # characters of a value an error message quotes, at most


def quoted(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` for an error message, never longer than about ``limit`` characters and
    never built whole: a value nested a billion times over (a YAML alias bomb) or a string of
    a megabyte costs only what is shown. Control characters are escaped, as repr escapes them."""
    shorter = reprlib.Repr()  # Python 3.11's takes no arguments
    shorter.maxlevel = 3
    shorter.maxtuple = shorter.maxlist = shorter.maxarray = shorter.maxdict = 4
    shorter.maxset = shorter.maxfrozenset = shorter.maxdeque = 4
    shorter.maxstring = shorter.maxother = limit
    shorter.maxlong = 40
    try:
        text = shorter.repr(value)
    except ValueError:  # an integer of more digits than Python writes out
        text = "an integer of more than 4300 digits"
    return text if len(text) <= limit else f"{text[:limit - 3]}..."


def printable(text: str, limit: int = 400) -> str:
    """``text`` for a terminal or an XML file: newlines, escapes, NUL and other control
    characters written as ``\\n``, ``\\x1b``, ``\\x00``, and cut at ``limit`` characters."""
    shown = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text[:limit + 1])
    return shown if len(shown) <= limit else f"{shown[:limit - 3]}..."


class TestbedError(Exception):
    """An error the user can fix; the command line prints it as one line and exits with 2."""

    __test__ = False  # not a pytest test class, whatever its name


class Signalled(KeyboardInterrupt):
    """The user's interrupt: a Ctrl-C (SIGINT) or SIGTERM the command line received. Plug-in
    code that raises KeyboardInterrupt itself is not one (:mod:`testbed.core.guard`)."""


class Interrupted(Signalled):
    """An interrupt (Ctrl-C) that says what it left behind (``kept``, for example "3 of 20 runs
    are in runs/"); the command line prints ``testbed: interrupted; <kept>`` and exits with
    130."""

    def __init__(self, kept: str) -> None:
        super().__init__(kept)
        self.kept = kept


class ConfigError(TestbedError):
    """A world or scenario file that is missing, malformed or inconsistent.

    The message names the file, the field (a dotted path such as ``landmarks[3].radius``)
    and what is wrong with it.
    """

    def __init__(self, file: Path | str, field: str, problem: str) -> None:
        self.file = Path(file)
        self.field = field
        self.problem = problem
        where = f"{self.file}: {field}" if field else str(self.file)
        super().__init__(f"{where}: {problem}")

    def __reduce__(self) -> tuple[type[ConfigError], tuple[Path, str, str]]:
        """So that one raised in a worker process reaches the parent whole."""
        return (ConfigError, (self.file, self.field, self.problem))
