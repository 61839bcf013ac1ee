"""The job machinery of the data-set writers: an output folder claimed by one command (its
marker file), and paths stored relative to it."""

from __future__ import annotations

import json
from pathlib import Path

from dsgen.storage.shards import (
    atomic_write,
)


def claim(out: Path, marker: str, command: dict, name: str) -> None:
    """Refuse an output folder that holds anything but an interrupted run of this same command
    (its marker file equal to `command`): another data set is never overwritten."""
    if not out.exists() or not any(out.iterdir()):
        return
    path = out / marker
    if path.is_file() and _resolved(json.loads(path.read_text()), out) == _resolved(command, out):
        return
    if path.is_file():
        raise ValueError(
            f"--out '{out}' holds a different {name} run ({path}); choose another --out"
        )
    raise ValueError(f"--out '{out}' exists and is not empty; expected a new or empty folder")


PATH_KEYS = ("source", "inputs", "src")
"""The keys of a command marker that hold paths, written relative to its folder."""


def _resolved(command: dict, out: Path) -> dict:
    """A marker with its paths absolute (markers before relative paths held absolute ones)."""

    def absolute(p: str) -> str:
        return str((Path(out) / p).resolve())

    return {
        k: ([absolute(p) for p in v] if isinstance(v, list) else absolute(v))
        if k in PATH_KEYS
        else v
        for k, v in command.items()
    }


def write_marker(out: Path, marker: str, command: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if not (out / marker).exists():
        atomic_write(out / marker, json.dumps(command, indent=2))
