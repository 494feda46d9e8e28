"""Where the shipped robot, worlds and scenarios live, installed or in a source checkout.

An installed wheel carries them in ``testbed/_data/``; a source checkout (or an editable
install) has them at the top of the repository. Names resolve to files here, paths are
taken as they are.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from testbed.core.errors import ConfigError, TestbedError, printable, quoted
from testbed.core.files import file_kind

_KINDS = {"urdf": ("assets/urdf", ".urdf"), "world": ("worlds", ".toml"),
          "scenario": ("scenarios", ".toml"), "calibration": ("scenarios/calibration", ".toml")}


def data_dir(kind: str) -> Path:
    """The folder that holds the shipped files of one kind: ``urdf``, ``world``, ``scenario``
    or ``calibration``."""
    relative, _ = _KINDS[kind]
    packaged = Path(str(resources.files("testbed"))) / "_data" / relative
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / relative


def shipped_names(kind: str) -> list[str]:
    """The names of the shipped files of one kind, sorted."""
    _, suffix = _KINDS[kind]
    folder = data_dir(kind)
    return sorted(p.stem for p in folder.glob(f"*{suffix}")) if folder.is_dir() else []


def resolve(kind: str, name_or_path: str, relative_to: Path | None = None,
            referenced_from: tuple[Path, str] | None = None) -> Path:
    """Find a file of one kind by shipped name or by path.

    A value that looks like a path (it has a suffix or a separator) is a path, taken
    relative to ``relative_to`` when not absolute; anything else is a shipped name.
    ``referenced_from`` (file, field) names the place that asked, for the error message.
    """
    _, suffix = _KINDS[kind]
    looks_like_path = "/" in name_or_path or "\\" in name_or_path or name_or_path.endswith(suffix)
    if looks_like_path:
        path = Path(name_or_path).expanduser()
        if not path.is_absolute() and relative_to is not None:
            path = relative_to / path
    else:
        path = data_dir(kind) / f"{name_or_path}{suffix}"
    try:
        if path.is_file():
            return path
        kind_of = file_kind(path.stat().st_mode) if path.exists() else None
    except OSError as err:  # a name too long to look up, or one the system refuses
        problem = f"cannot look up the {kind} {quoted(name_or_path)}: {err.strerror or err}"
        if referenced_from is not None:
            raise ConfigError(referenced_from[0], referenced_from[1], problem) from None
        raise TestbedError(problem) from None
    if kind_of is not None:  # a named pipe, a device: never opened, which could block
        if referenced_from is not None:
            raise ConfigError(referenced_from[0], referenced_from[1],
                              f"{printable(str(path), 200)} is {kind_of}, not a file")
        raise ConfigError(printable(str(path), 200), "", f"is {kind_of}, not a file")
    known = ", ".join(shipped_names(kind)) or "none"
    problem = (f"no such {kind} file: {printable(str(path), 200)}" if looks_like_path
               else f"no shipped {kind} named {quoted(name_or_path)} (shipped: {known})")
    if referenced_from is not None:
        raise ConfigError(referenced_from[0], referenced_from[1], problem)
    if looks_like_path:
        raise ConfigError(printable(str(path), 200), "", f"no such {kind} file")
    raise TestbedError(problem)
