"""Config fields that carry their help text and valid range, and the check of those ranges.

Every key of every command is a dataclass field made by `option`: its default, a one-line
description (shown by `--help`) and its bounds. `check_ranges` walks a filled-in config and
names the first value out of range, so a bad value stops a command in one line before any
work starts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from typing import Any


def option(
    default: Any = dataclasses.MISSING,
    help: str = "",
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: Sequence[str] | None = None,
    factory: Any = None,
) -> Any:
    """A dataclass field with its description and bounds (`ge` >=, `gt` >, `le` <=, `lt` <;
    for lists the bounds apply to every element, and a list must not be empty)."""
    meta = {"help": help, "ge": ge, "gt": gt, "le": le, "lt": lt, "choices": choices}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def describe_range(meta: dict) -> str:
    """'>= 1', '> 0 and < 1', 'one of a, b', or '' for a field without bounds."""
    if meta.get("choices"):
        return "one of " + ", ".join(meta["choices"])
    parts = [f"{op} {meta[key]:g}" for key, op in _BOUNDS if meta.get(key) is not None]
    return " and ".join(parts)


_BOUNDS = (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<"))


def out_of_range(value: Any, meta: dict) -> bool:
    if value is None:
        return False
    if meta.get("choices"):
        return value not in meta["choices"]
    values = value if isinstance(value, list | tuple) else [value]
    if isinstance(value, list | tuple) and not values and describe_range(meta):
        return True
    for item in values:
        if not isinstance(item, int | float) or isinstance(item, bool):
            continue
        if meta.get("ge") is not None and not item >= meta["ge"]:
            return True
        if meta.get("gt") is not None and not item > meta["gt"]:
            return True
        if meta.get("le") is not None and not item <= meta["le"]:
            return True
        if meta.get("lt") is not None and not item < meta["lt"]:
            return True
    return False


def fields_of(config: Any, prefix: str = "") -> Iterator[tuple[str, Any, dict, Any]]:
    """(dotted key, value, metadata, default) for every leaf field of a dataclass instance or
    class, nested dataclasses flattened."""
    for f in dataclasses.fields(config):
        key = prefix + f.name
        value = getattr(config, f.name, None) if not isinstance(config, type) else None
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        nested = default if dataclasses.is_dataclass(default) else None
        if nested is not None:
            yield from fields_of(value if value is not None else nested, key + ".")
        else:
            yield key, value, dict(f.metadata), default


# The largest integer SQLite, torch and JSON readers elsewhere all take (int64).
INT64_MAX = 2**63 - 1


def _unrepresentable(value: Any) -> str | None:
    """Why a number cannot be used at all, whatever its key's bounds: NaN and infinities
    compare false with every bound, and integers beyond int64 overflow their consumers."""
    for item in value if isinstance(value, list | tuple) else [value]:
        if isinstance(item, float) and not math.isfinite(item):
            return "is not a finite number"
        if isinstance(item, int) and not isinstance(item, bool) and abs(item) > INT64_MAX:
            return f"does not fit in 64 bits (|value| <= {INT64_MAX})"
    return None


def check_ranges(config: Any) -> None:
    """ValueError naming the first key whose value is out of its range or not a usable number."""
    for key, value, meta, _ in fields_of(config):
        why = _unrepresentable(value)
        if why is not None:
            raise ValueError(f"{key}={value} {why}")
        if out_of_range(value, meta):
            shown = "[]" if value == [] else value
            raise ValueError(f"{key}={shown} is out of range; valid: {describe_range(meta)}")


def help_lines(schema: type, width: int = 30, overrides: dict[str, Any] | None = None) -> list[str]:
    """`key  default  description [range]` for every field of `schema`; a key in `overrides`
    (a task's family defaults) shows that value instead, marked `*`."""
    lines = []
    overrides = overrides or {}
    for key, _, meta, default in fields_of(schema):
        shown = "(required)" if default is dataclasses.MISSING else repr(default)
        if key in overrides:
            shown = f"{overrides[key]!r}*"
        bounds = describe_range(meta)
        text = meta.get("help", "") + (f" [{bounds}]" if bounds else "")
        lines.append(f"  {key:<{width}} {shown:<14} {text}".rstrip())
    return lines
