"""Strict JSON for what the commands print with `--json`, which any JSON parser must read.

`json.dumps` writes NaN and Infinity by default, which are not JSON: here every non-finite
float becomes null (docs/api.md says so), numpy values become Python numbers and lists, paths
become strings, and anything else unexpected fails loudly rather than printing non-JSON.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any


def strict(value: Any) -> Any:
    """`value` with non-finite floats as None, numpy values as Python ones, paths as str."""
    if hasattr(value, "tolist") and not isinstance(value, str):  # numpy scalar or array
        value = value.tolist()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(key): strict(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [strict(item) for item in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def dumps(value: Any, indent: int | None = 2, ensure_ascii: bool = True) -> str:
    """Strict JSON text of `value` (see `strict`)."""
    return json.dumps(strict(value), indent=indent, ensure_ascii=ensure_ascii, allow_nan=False)
