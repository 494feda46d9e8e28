"""Strict reading of TOML files: every field is typed and checked, unknown keys are errors.

A :class:`Fields` wraps one TOML table. Each accessor takes a key, checks its type and range,
and remembers it; :meth:`Fields.finish` then rejects any key nobody asked for, with a
"did you mean" hint. Errors are :class:`~testbed.core.errors.ConfigError` naming the file and the
dotted field path (``landmarks[2].radius``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import typing
from pathlib import Path
from typing import Any

from testbed.core.errors import ConfigError

_REQUIRED: Any = object()
INTEGER_LIMIT = 2**63  # every integer of a file lies within +/- this


def load_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file, turning a missing file or a syntax error into a ConfigError."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, "", "no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(path, "", f"cannot read: {err}") from None
    if not text.strip():
        raise ConfigError(path, "", "the file is empty")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        message = str(err).replace("(at end of document)",
                                   f"(at the end of the document, line {len(text.splitlines())})")
        raise ConfigError(path, "", f"not valid TOML: {message}") from None
    except ValueError:  # an integer literal of more digits than Python converts
        raise ConfigError(path, "", "not usable TOML: an integer of more than 4300 digits") \
            from None
    except RecursionError:
        raise ConfigError(path, "", "not usable TOML: arrays or tables nested too deeply") from None


def _type_name(value: object) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


class Fields:
    """One TOML table being read; see the module docstring."""

    def __init__(self, data: dict[str, Any], file: Path, path: str = "") -> None:
        self.data = data
        self.file = file
        self.path = path
        self._taken: set[str] = set()

    def name(self, key: str) -> str:
        """The dotted field path of ``key`` in this table (the table's own for an empty key)."""
        if not key:
            return self.path
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, problem: str) -> ConfigError:
        return ConfigError(self.file, self.name(key), problem)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = _REQUIRED) -> Any:
        """The value as the file gives it, unchecked (required unless ``default``)."""
        return self._raw(key, default)

    def _raw(self, key: str, default: Any) -> Any:
        self._taken.add(key)
        if key in self.data:
            return self.data[key]
        if default is _REQUIRED:
            raise self.error(key, "is required but missing")
        return default

    def number(self, key: str, default: Any = _REQUIRED, *, positive: bool = False,
               minimum: float | None = None, maximum: float | None = None) -> float:
        """A finite real number (an integer is accepted), optionally range-checked."""
        value = self._raw(key, default)
        return self._check_number(key, value, positive=positive, minimum=minimum,
                                  maximum=maximum)

    def _check_number(self, key: str, value: Any, *, positive: bool = False,
                      minimum: float | None = None, maximum: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, not {_type_name(value)}")
        number = float(value)
        if not math.isfinite(number):
            raise self.error(key, f"must be finite, not {number}")
        if positive and number <= 0:
            raise self.error(key, f"must be positive, not {value}")
        if minimum is not None and number < minimum:
            raise self.error(key, f"must be at least {minimum:g}, not {value}")
        if maximum is not None and number > maximum:
            raise self.error(key, f"must be at most {maximum:g}, not {value}")
        return number

    def integer(self, key: str, default: Any = _REQUIRED, *, minimum: int | None = None,
                maximum: int | None = None) -> int:
        """An integer, optionally range-checked; always within +/-2^63 (what numpy, PyBullet
        and the results files hold)."""
        value = self._raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be an integer, not {_type_name(value)}")
        if not -INTEGER_LIMIT <= value < INTEGER_LIMIT:
            raise self.error(key, f"must lie within +/-2^63, not an integer of "
                             f"{len(str(abs(value)))} digits")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum}, not {value}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be at most {maximum}, not {value}")
        return value

    def string(self, key: str, default: Any = _REQUIRED, *,
               choices: tuple[str, ...] | None = None) -> str:
        value = self._raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, not {_type_name(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}, not {value!r}")
        return value

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        value = self._raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, not {_type_name(value)}")
        return value

    def vector(self, key: str, length: int, default: Any = _REQUIRED) -> tuple[float, ...]:
        """An array of exactly ``length`` finite numbers."""
        value = self._raw(key, default)
        return self._check_vector(key, value, length)

    def _check_vector(self, key: str, value: Any, length: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != length:
            raise self.error(key, f"must be an array of {length} numbers, not {value!r}")
        return tuple(self._check_number(f"{key}[{i}]", item) for i, item in enumerate(value))

    def points(self, key: str, default: Any = _REQUIRED) -> tuple[tuple[float, float], ...]:
        """An array of [x, y] pairs."""
        value = self._raw(key, default)
        if not isinstance(value, list):
            raise self.error(key, f"must be an array of [x, y] pairs, not {_type_name(value)}")
        return tuple(self._check_vector(f"{key}[{i}]", item, 2)  # type: ignore[misc]
                     for i, item in enumerate(value))

    def value_list(self, key: str, default: Any = _REQUIRED, *,
                   choices: tuple[str, ...] | None = None) -> list[str]:
        """A non-empty array of distinct strings, each one of ``choices`` if given."""
        value = self._raw(key, default)
        if not isinstance(value, list) or not value:
            raise self.error(key, f"must be a non-empty array of names, not {value!r}")
        for i, item in enumerate(value):
            if not isinstance(item, str):
                raise self.error(f"{key}[{i}]", f"must be a string, not {_type_name(item)}")
            if choices is not None and item not in choices:
                raise self.error(f"{key}[{i}]", f"must be one of {', '.join(choices)}, "
                                 f"not {item!r}")
        if len(set(value)) != len(value):
            raise self.error(key, "names the same entry twice")
        return list(value)

    def table(self, key: str, *, required: bool = False) -> Fields:
        """A sub-table; an absent optional one reads as empty, so every field takes its default."""
        value = self._raw(key, _REQUIRED if required else {})
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, not {_type_name(value)}")
        return Fields(value, self.file, self.name(key))

    def tables(self, key: str) -> list[Fields]:
        """An array of tables (``[[key]]``); absent reads as empty."""
        value = self._raw(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, "must be an array of tables ([[" + key + "]])")
        return [Fields(v, self.file, f"{self.name(key)}[{i}]") for i, v in enumerate(value)]

    def finish(self) -> None:
        """Reject every key that no accessor asked for."""
        for key in self.data:
            if key not in self._taken:
                close = difflib.get_close_matches(key, sorted(self._taken), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                known = ", ".join(sorted(self._taken)) or "none"
                raise self.error(key, f"unknown key{hint}; known keys here: {known}")


def read_params(f: Fields, kind: type | None, skip: tuple[str, ...] = ()) -> Any:
    """Fill the parameter dataclass ``kind`` (fields declared with
    :func:`testbed.config.types.param`) from the table ``f``; the keys in ``skip`` belong to the
    caller. Unknown keys, wrong types and values out of range are one-line ConfigErrors, and
    so is a ``ValueError("key: problem")`` raised by the dataclass's own checks. With ``kind``
    None (a component without parameters) the table may hold only the ``skip`` keys."""
    if kind is None:
        f._taken.update(skip)
        f.finish()
        return None
    try:
        hints = typing.get_type_hints(kind)
    except Exception as err:
        raise f.error("", f"the type hints of {kind.__qualname__} cannot be read: "
                      f"{err}") from None
    values: dict[str, Any] = {}
    for spec in dataclasses.fields(kind):
        if not spec.init:
            continue
        default = _REQUIRED if spec.default is dataclasses.MISSING else spec.default
        values[spec.name] = _read_typed(f, spec.name, hints[spec.name], default,
                                        dict(spec.metadata), kind)
    for key in skip:
        f._taken.add(key)
    f.finish()
    try:
        return kind(**values)
    except ValueError as err:
        key, sep, problem = str(err).partition(": ")
        if sep and key in values:
            raise f.error(key, problem) from None
        raise f.error("", str(err)) from None


def _read_typed(f: Fields, key: str, hint: Any, default: Any, meta: dict[str, Any],
                kind: type) -> Any:
    checks = {k: meta.get(k) for k in ("positive", "minimum", "maximum")}
    if hint is float:
        return f.number(key, default, positive=bool(checks["positive"]),
                        minimum=checks["minimum"], maximum=checks["maximum"])
    if hint is int:
        low = 1 if checks["positive"] else checks["minimum"]
        return f.integer(key, default, minimum=None if low is None else math.ceil(low),
                         maximum=None if checks["maximum"] is None else
                         math.floor(checks["maximum"]))
    if hint is bool:
        return f.boolean(key, default)
    if hint is str:
        return f.string(key, default, choices=meta.get("choices"))
    if typing.get_origin(hint) is tuple:
        items = typing.get_args(hint)
        bounds = {"positive": bool(checks["positive"]), "minimum": checks["minimum"],
                  "maximum": checks["maximum"]}
        if items and all(item is float for item in items):
            value = f.vector(key, len(items), default if default is _REQUIRED else list(default))
            return tuple(f._check_number(f"{key}[{i}]", v, **bounds) for i, v in enumerate(value))
        if len(items) == 2 and items[0] is float and items[1] is Ellipsis:
            value = f._raw(key, default if default is _REQUIRED else list(default))
            if not isinstance(value, list):
                raise f.error(key, f"must be an array of numbers, not {_type_name(value)}")
            return tuple(f._check_number(f"{key}[{i}]", v, **bounds) for i, v in enumerate(value))
        if len(items) == 2 and items[0] is str and items[1] is Ellipsis:
            value = f._raw(key, default if default is _REQUIRED else list(default))
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise f.error(key, f"must be an array of strings, not {value!r}")
            return tuple(value)
    raise f.error(key, f"{kind.__qualname__}.{key} has the type {hint!r}, which a scenario "
                  f"cannot give: use float, int, bool, str or a tuple of them")
