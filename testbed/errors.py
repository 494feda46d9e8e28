"""The testbed's own exceptions: each one is a clear one-line message for the user."""

from __future__ import annotations

from pathlib import Path


class TestbedError(Exception):
    """An error the user can fix; the command line prints it as one line and exits with 2."""

    __test__ = False  # not a pytest test class, whatever its name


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
