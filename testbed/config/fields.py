"""Strict reading of TOML files: every field is typed and checked, unknown keys are errors.

A :class:`Fields` wraps one TOML table. Each accessor takes a key, checks its type and range,
and remembers it; :meth:`Fields.finish` then rejects any key nobody asked for, with a
"did you mean" hint. Errors are :class:`~testbed.core.errors.ConfigError` naming the file and the
dotted field path (``landmarks[2].radius``).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from testbed.core.errors import ConfigError, printable, quoted
from testbed.core.files import UnreadableFile, read_text_bounded

_REQUIRED: Any = object()
INTEGER_LIMIT = 2**63  # every integer of a file lies within +/- this
MAX_TOML_BYTES = 64_000_000  # a world imported from a 5000 x 5000 map is a few MB


def load_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file, turning a missing file or a syntax error into a ConfigError."""
    try:
        text = read_text_bounded(path, MAX_TOML_BYTES)
    except FileNotFoundError:
        raise ConfigError(path, "", "no such file") from None
    except UnreadableFile as err:
        raise ConfigError(path, "", err.problem) from None
    except OSError as err:
        raise ConfigError(path, "", f"cannot read: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ConfigError(path, "", "cannot read: not UTF-8 text") from None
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


def _digits(value: int) -> str:
    """How many digits an integer has, without writing it out (more than 4300 cannot be)."""
    return f"about {int(abs(value).bit_length() * math.log10(2)) + 1}"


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
        try:
            number = float(value)
        except OverflowError:  # an integer beyond a float's range
            raise self.error(key, f"must be a finite number, not an integer of "
                             f"{_digits(int(value))} digits") from None
        if not math.isfinite(number):
            raise self.error(key, f"must be finite, not {number}")
        if positive and number <= 0:
            raise self.error(key, f"must be positive, not {quoted(value)}")
        if minimum is not None and number < minimum:
            raise self.error(key, f"must be at least {minimum:g}, not {quoted(value)}")
        if maximum is not None and number > maximum:
            raise self.error(key, f"must be at most {maximum:g}, not {quoted(value)}")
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
                             f"{_digits(value)} digits")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum}, not {quoted(value)}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be at most {maximum}, not {quoted(value)}")
        return value

    def string(self, key: str, default: Any = _REQUIRED, *,
               choices: tuple[str, ...] | None = None) -> str:
        value = self._raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, not {_type_name(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"must be one of {', '.join(choices)}, not {quoted(value)}")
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
            raise self.error(key, f"must be an array of {length} numbers, not {quoted(value)}")
        return tuple(self._check_number(f"{key}[{i}]", item) for i, item in enumerate(value))

    def points(self, key: str, default: Any = _REQUIRED) -> tuple[tuple[float, float], ...]:
        """An array of [x, y] pairs."""
        value = self._raw(key, default)
        if not isinstance(value, list):
            raise self.error(key, f"must be an array of [x, y] pairs, not {_type_name(value)}")
        pairs = (self._check_vector(f"{key}[{i}]", item, 2) for i, item in enumerate(value))
        return tuple((x, y) for x, y in pairs)

    def value_list(self, key: str, default: Any = _REQUIRED, *,
                   choices: tuple[str, ...] | None = None) -> list[str]:
        """A non-empty array of distinct strings, each one of ``choices`` if given."""
        value = self._raw(key, default)
        if not isinstance(value, list) or not value:
            raise self.error(key, f"must be a non-empty array of names, not {quoted(value)}")
        for i, item in enumerate(value):
            if not isinstance(item, str):
                raise self.error(f"{key}[{i}]", f"must be a string, not {_type_name(item)}")
            if choices is not None and item not in choices:
                raise self.error(f"{key}[{i}]", f"must be one of {', '.join(choices)}, "
                                 f"not {quoted(item)}")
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
                raise ConfigError(self.file, self.name(printable(key, 80)),
                                  f"unknown key{hint}; known keys here: {known}")


def read_params(f: Fields, kind: type | None, skip: tuple[str, ...] = (),
                finish: bool = True) -> Any:
    """Fill the dataclass ``kind`` (fields declared with :func:`testbed.config.types.param`)
    from the table ``f``; the keys in ``skip`` belong to the caller. Unknown keys, wrong types
    and values out of range are one-line ConfigErrors, and so is a ``ValueError("key:
    problem")`` raised by the dataclass's own checks. With ``kind`` None (a component without
    parameters) the table may hold only the ``skip`` keys. With ``finish`` false the table's
    other keys are left for the caller to read (and finish)."""
    if kind is None:
        f._taken.update(skip)
        f.finish()
        return None
    values: dict[str, Any] = {}
    for spec, hint in table_fields(kind, f):
        default = _REQUIRED if spec.default is dataclasses.MISSING else spec.default
        values[spec.name] = _read_typed(f, file_key(spec), hint, default, dict(spec.metadata),
                                        kind)
    for key in skip:
        f._taken.add(key)
    if finish:
        f.finish()
    try:
        return kind(**values)
    except ValueError as err:
        key, sep, problem = str(err).partition(": ")
        keys = {file_key(spec): spec.name for spec, _ in table_fields(kind, f)}
        if sep and key in keys:
            raise f.error(key, problem) from None
        raise f.error("", str(err)) from None


def file_key(spec: dataclasses.Field[Any]) -> str:
    """The key a field of a table's dataclass has in the file: its own name, unless its
    :func:`~testbed.config.types.param` says another (``from``, a Python keyword)."""
    return spec.metadata.get("key") or spec.name


def table_fields(kind: type, f: Fields | None = None) -> list[tuple[dataclasses.Field[Any], Any]]:
    """The fields a file's table may set, with their resolved type annotations, in order; a
    dataclass whose hints cannot be read is a ConfigError on ``f`` (a plug-in's mistake)."""
    try:
        hints = _hints(kind)
    except Exception as err:
        problem = f"the type hints of {kind.__qualname__} cannot be read: {err}"
        if f is None:
            raise TypeError(problem) from None
        raise f.error("", problem) from None
    return [(spec, hints[spec.name]) for spec in dataclasses.fields(kind) if spec.init]


@functools.lru_cache(maxsize=256)
def _hints(kind: type) -> dict[str, Any]:
    """A dataclass's resolved type hints, read once per class (a world's thousands of
    landmarks each fill one)."""
    return typing.get_type_hints(kind)


def optional_of(hint: Any) -> Any | None:
    """``X`` for the hint ``X | None``, else None."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0]
    return None


def table_or_string(hint: Any) -> type | None:
    """The dataclass ``T`` of the hint ``T | str`` (a key that holds a table or a word, as
    ``variation = "none"``), else None."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        tables = [a for a in args if dataclasses.is_dataclass(a)]
        if len(args) == 2 and str in args and len(tables) == 1:
            return typing.cast(type, tables[0])
    return None


def is_table(hint: Any) -> bool:
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def array_of_tables(hint: Any) -> type | None:
    """The dataclass ``T`` of the hint ``tuple[T, ...]`` (an array of tables), else None."""
    items = typing.get_args(hint) if typing.get_origin(hint) is tuple else ()
    if len(items) == 2 and items[1] is Ellipsis and is_table(items[0]):
        return typing.cast(type, items[0])
    return None


def _read_typed(f: Fields, key: str, hint: Any, default: Any, meta: dict[str, Any],
                kind: type) -> Any:
    inner = optional_of(hint)
    if inner is not None:
        if default is not None:
            raise f.error(key, f"{kind.__qualname__}.{key}: an optional field's default must "
                          f"be None")
        return _read_typed(f, key, inner, _REQUIRED, meta, kind) if f.has(key) else None
    sub = table_or_string(hint)
    if sub is not None:
        if isinstance(f.data.get(key), str):
            return f.string(key, choices=meta.get("choices"))
        return _read_typed(f, key, sub, default, meta, kind)
    if is_table(hint):
        return read_params(f.table(key, required=default is _REQUIRED), hint)
    element = array_of_tables(hint)
    if element is not None:
        return tuple(read_params(table, element) for table in f.tables(key))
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
        positive, low, high = bool(checks["positive"]), checks["minimum"], checks["maximum"]

        def number(where: str, v: Any) -> float:
            return f._check_number(where, v, positive=positive, minimum=low, maximum=high)

        listed = default if default is _REQUIRED else [
            list(v) if isinstance(v, tuple) else v for v in default]
        if items and all(item is float for item in items):
            value = f.vector(key, len(items), listed)
            return tuple(number(f"{key}[{i}]", v) for i, v in enumerate(value))
        if items == (float, Ellipsis):
            value = f._raw(key, listed)
            if not isinstance(value, list):
                raise f.error(key, f"must be an array of numbers, not {_type_name(value)}")
            return tuple(number(f"{key}[{i}]", v) for i, v in enumerate(value))
        if items == (str, Ellipsis):
            value = f._raw(key, listed)
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise f.error(key, f"must be an array of strings, not {quoted(value)}")
            choices = meta.get("choices")
            for i, v in enumerate(value):
                if choices is not None and v not in choices:
                    raise f.error(f"{key}[{i}]", f"must be one of {', '.join(choices)}, "
                                  f"not {quoted(v)}")
            return tuple(value)
        if items == (tuple[float, float], Ellipsis):
            points = f.points(key, listed)
            return tuple((number(f"{key}[{i}][0]", x), number(f"{key}[{i}][1]", y))
                         for i, (x, y) in enumerate(points))
    raise f.error(key, f"{kind.__qualname__}.{key} has the type {hint!r}, which a file "
                  f"cannot give: use float, int, bool, str, a tuple of them, or a table's "
                  f"dataclass")
