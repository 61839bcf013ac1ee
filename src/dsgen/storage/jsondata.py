"""JSON that every reader accepts: non-finite numbers written as null, never as NaN or Infinity
(which Python writes by default and strict parsers refuse)."""

from __future__ import annotations

import json
import math
from typing import Any


def finite(value: Any) -> Any:
    """`value` with every non-finite float inside it (dicts, lists, tuples) replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def dumps(value: Any, **kwargs) -> str:
    """json.dumps of `value` with non-finite numbers as null (strict JSON)."""
    return json.dumps(finite(value), allow_nan=False, **kwargs)
