"""The one guard under every writer's `--out`: an output never replaces what the command reads.

Paths are compared resolved (links followed, `..` folded), before anything is written: an
output file may not be an input file or an existing file inside an input folder (a data set's
manifest or shards, a run's checkpoint), and an output folder may not be an input folder or
hold one.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


def check_file_out(out: Path, reads: Iterable[Path], flag: str = "--out") -> None:
    """Refuse an output file that is one of `reads` (files or folders), or an existing file
    inside one of the folders among them."""
    target = Path(out).resolve()
    for read in reads:
        source = Path(read).resolve()
        if target == source:
            raise ValueError(
                f"{flag} '{out}' is the input '{read}' this command reads; expected another path"
            )
        if source.is_dir() and target.is_relative_to(source) and target.exists():
            raise ValueError(
                f"{flag} '{out}' would replace '{target.relative_to(source)}' of '{read}', "
                "which this command reads; expected a new file or a path outside it"
            )


def check_folder_out(out: Path, reads: Iterable[Path], flag: str = "--out") -> None:
    """Refuse an output folder that is one of the input folders `reads` or holds one."""
    target = Path(out).resolve()
    for read in reads:
        source = Path(read).resolve()
        if source == target or source.is_relative_to(target):
            raise ValueError(
                f"{flag} '{out}' {'is' if source == target else 'holds'} the input '{read}' "
                "this command reads; expected a folder outside it"
            )


def check_folder_owned(out: Path, owns, command: str, flag: str = "--out") -> None:
    """Refuse an existing output folder holding a file that `command` does not write
    (`owns(name)` False): it works in a new or empty folder, or over its own earlier output."""
    folder = Path(out)
    if not folder.is_dir():
        return
    foreign = sorted(p.name for p in folder.iterdir() if not owns(p.name))
    if foreign:
        raise ValueError(
            f"{flag} '{out}' holds {foreign[0]}, which {command} does not write; expected a new "
            f"or empty folder, or one of {command}'s earlier outputs"
        )
