"""The one job runner under every data-set writer (render, augment, merge, ingest, upgrade).

A job owns its output folder through a marker file holding its command: it is claimed before
anything is written (a folder holding anything but an interrupted run of the same command is
refused), shards are written under temporary names and renamed whole (`ShardWriter`), a stop
(Ctrl-C, SIGTERM) ends it with one line saying how far it got, progress goes to one bar, and
the manifest is written last, after stale temporaries are gone. It sits below pipeline/ so that
render, the lowest writer, runs on it too.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dsgen.progress import Bar
from dsgen.stopping import Interrupted, Stopped, signal_name
from dsgen.storage.manifest import Manifest
from dsgen.storage.shards import atomic_write, remove_stale

PATH_KEYS = ("source", "inputs", "src")
"""The keys of a command marker that hold paths, written relative to its folder."""


@dataclass(frozen=True)
class Runner:
    """One writer's job: its run into `out`, claimed by the file `marker` holding `command`."""

    name: str
    """The command, as users type it: render, augment, merge, ingest, upgrade."""
    out: Path
    marker: str
    command: dict[str, Any]
    differs: Callable[[dict[str, Any]], None] | None = None
    """Raises where a stored marker is another run (render names the keys that differ);
    None: the markers must be equal, paths compared resolved."""

    def claim(self) -> None:
        """Refuse, before anything is written, an `out` that is a file or that holds anything
        but an interrupted run of this same command: another data set is never written into."""
        out = self.out
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out '{out}' is a file; expected a folder")
        if not out.is_dir() or not any(out.iterdir()):
            return
        path = out / self.marker
        if not path.is_file():
            found = sorted(p.name for p in out.iterdir())
            shown = ", ".join(found[:4]) + (", ..." if len(found) > 4 else "")
            raise ValueError(
                f"--out '{out}' holds {shown} but no {self.marker}: not an output of dsgen "
                f"{self.name}; expected a new or empty folder, or an interrupted {self.name} to "
                "resume"
            )
        try:
            stored = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"'{path}' is not valid JSON ({e})") from e
        if self.differs is not None:
            self.differs(stored)
        elif _resolved(stored, out) != _resolved(self.command, out):
            raise ValueError(
                f"--out '{out}' holds a different {self.name} run ({path}); choose another --out"
            )

    def start(self) -> None:
        """Write the marker (once: a resumed run keeps the first), claiming `out`."""
        self.out.mkdir(parents=True, exist_ok=True)
        if not (self.out / self.marker).exists():
            atomic_write(self.out / self.marker, json.dumps(self.command, indent=2))

    @contextmanager
    def running(
        self,
        total: int,
        unit: str,
        done: int,
        show: bool,
        how_far: Callable[[], str],
        label: str | None = None,
    ) -> Iterator[Bar]:
        """A progress bar over `total` units (`done` of them already); a stop inside ends the
        job with Interrupted, its line saying `how_far()` it got."""
        try:
            with Bar(label or self.name, total, unit, done, show) as bar:
                yield bar
        except (KeyboardInterrupt, Stopped) as e:
            raise Interrupted(signal_name(e), how_far()) from None

    def finish(self, write: Callable[[], Manifest]) -> Manifest:
        """Drop the temporaries of writers that are gone, then write the manifest (last, so a
        data set lists only whole shards)."""
        remove_stale(self.out)
        return write()


def _resolved(command: dict[str, Any], out: Path) -> dict[str, Any]:
    """A marker with its paths absolute (markers before relative paths held absolute ones)."""

    def absolute(p: str) -> str:
        return str((Path(out) / p).resolve())

    return {
        k: ([absolute(p) for p in v] if isinstance(v, list) else absolute(v))
        if k in PATH_KEYS
        else v
        for k, v in command.items()
    }
