"""The testbed's own exceptions: each one is a clear one-line message for the user."""

from __future__ import annotations

from pathlib import Path


class TestbedError(Exception):
    """An error the user can fix; the command line prints it as one line and exits with 2."""

    __test__ = False  # not a pytest test class, whatever its name


class Interrupted(KeyboardInterrupt):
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
