"""Writing TOML: the files the testbed makes (calibrations, imported and generated worlds)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any


def toml_value(value: Any) -> str:
    """One TOML value: a boolean, an integer, a finite float, a string or an array of them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"a value to write is not finite: {value}")
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return '"' + "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in escaped) + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def _table(lines: list[str], header: str | None, name: str, table: Mapping[str, Any]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, Mapping)}
    nested = {k: v for k, v in table.items() if isinstance(v, Mapping)}
    if header is not None:
        lines.append(header)
    lines.extend(f"{key} = {toml_value(value)}" for key, value in plain.items())
    lines.append("")
    for key, value in nested.items():
        _table(lines, f"[{name}.{key}]", f"{name}.{key}", value)


def toml_text(comment: str, root: Mapping[str, Any] | None = None,
              tables: Mapping[str, Mapping[str, Any]] | None = None,
              arrays: Mapping[str, Sequence[Mapping[str, Any]]] | None = None) -> str:
    """A TOML document: ``comment`` as comment lines, the ``root`` keys, each of ``tables``
    (nested mappings become sub-tables), then each array of tables, item after item."""
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    if lines:
        lines.append("")
    if root:
        _table(lines, None, "", root)
    for name, table in (tables or {}).items():
        _table(lines, f"[{name}]", name, table)
    for name, items in (arrays or {}).items():
        for item in items:
            _table(lines, f"[[{name}]]", name, item)
    return "\n".join(lines).rstrip("\n") + "\n"
