"""WebDataset-style tar shards: members `<key>.<ext>`, written atomically, bytes reproducible."""

from __future__ import annotations

import hashlib
import io
import os
import tarfile
import uuid
from collections.abc import Iterator
from pathlib import Path

TMP_SUFFIX = ".tmp"


def _member(name: str, data: bytes) -> tuple[tarfile.TarInfo, io.BytesIO]:
    """A tar member with fixed metadata, so equal contents give equal shard bytes."""
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = len(data), 0, 0o644
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    return info, io.BytesIO(data)


class ShardWriter:
    """Writes one shard to `<path>.<unique>.tmp` and renames it to `path` when closed cleanly.

    An exception inside the `with` block removes the temporary file and leaves `path` untouched.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        # Unique per writer: a retried or duplicated task never writes into another's file.
        self.tmp = self.path.with_name(f"{self.path.name}.{uuid.uuid4().hex[:12]}{TMP_SUFFIX}")
        self.count = 0

    def __enter__(self) -> ShardWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tar = tarfile.open(self.tmp, "w", format=tarfile.USTAR_FORMAT)
        return self

    def write(self, key: str, members: dict[str, bytes]) -> None:
        """Add one sample: `members` maps extensions ('attrs.exr', 'json') to bytes."""
        if "." in key or "/" in key:
            raise ValueError(f"sample key {key!r} must not contain '.' or '/'")
        for ext, data in members.items():
            self._tar.addfile(*_member(f"{key}.{ext}", data))
        self.count += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        self._tar.close()
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def read_samples(path: Path) -> Iterator[tuple[str, dict[str, bytes]]]:
    """Yield (key, {ext: bytes}) per sample of a shard, in the order they were written."""
    with tarfile.open(path, "r") as tar:
        key, members = None, {}
        for info in tar:
            k, _, ext = info.name.partition(".")
            if k != key and members:
                yield key, members
                members = {}
            key = k
            members[ext] = tar.extractfile(info).read()
        if members:
            yield key, members


def sha256(path: Path) -> str:
    """Hex sha256 of a file, for the manifest."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
