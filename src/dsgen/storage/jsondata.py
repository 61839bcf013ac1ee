"""JSON that every reader accepts: non-finite numbers written as null, never as NaN or Infinity
(which Python writes by default and strict parsers refuse); paths written relative to the folder
of the json that holds them."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any


def relative(path: Path | str, folder: Path | str) -> str:
    """`path` relative to `folder`, as json files store paths, so that moving both together
    keeps them right."""
    return Path(os.path.relpath(Path(path).resolve(), Path(folder).resolve())).as_posix()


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
