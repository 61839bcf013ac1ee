"""WebDataset-style tar shards: members `<key>.<ext>`, written atomically, bytes reproducible.

A shard is written to a temporary file named after its writer (`<shard>.<id>.<pid>@<host>.tmp`)
and renamed when complete, so a reader never sees half a shard and a cleanup removes only the
temporaries of writers that are gone, never those of a render still running beside it.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import socket
import tarfile
import uuid
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path

from dsgen import stopping

TMP_SUFFIX = ".tmp"
_OWNED = re.compile(r"\.[0-9a-f]{12}\.(?P<pid>\d+)@(?P<host>[^/]+)\.tmp$")


class DamagedShard(ValueError):
    """A shard that cannot be read, or that differs from what its data set recorded."""


def owned_tmp(path: Path) -> Path:
    """A temporary name for `path` that no other writer uses and that names this process."""
    path = Path(path)
    return path.with_name(
        f"{path.name}.{uuid.uuid4().hex[:12]}.{os.getpid()}@{socket.gethostname()}{TMP_SUFFIX}"
    )


def _alive(pid: int) -> bool:
    """Whether process `pid` runs: it exists and is not a zombie (a killed writer whose parent
    has not reaped it yet, common in containers, is gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    status = Path(f"/proc/{pid}/status")
    try:
        return "\nState:\tZ" not in status.read_text()
    except OSError:  # no /proc (not Linux), or it ended just now
        return status.parent.exists() or not Path("/proc").is_dir()


def is_stale(tmp: Path) -> bool:
    """Whether a temporary file's writer is gone: a process of this host that no longer runs,
    or a name without an owner (written by dsgen before temporaries were owned). Temporaries
    of other hosts are never judged here (their writers may be running)."""
    m = _OWNED.search(Path(tmp).name)
    if m is None:
        return True
    return m["host"] == socket.gethostname() and not _alive(int(m["pid"]))


def temporaries(folder: Path) -> list[Path]:
    """Temporary files of dsgen's writers anywhere under a data set folder: shards, the
    manifest, and the per-shard timing files two levels down (timing/<split>/)."""
    return sorted(Path(folder).rglob(f"*{TMP_SUFFIX}"))


def remove_stale(folder: Path) -> list[Path]:
    """Delete the stale temporaries under `folder`; those still being written stay. Returns the
    ones left (their writers run, here or on another host)."""
    left = []
    for tmp in temporaries(folder):
        if is_stale(tmp):
            tmp.unlink(missing_ok=True)
        else:
            left.append(tmp)
    return left


def _member(name: str, data: bytes) -> tuple[tarfile.TarInfo, io.BytesIO]:
    """A tar member with fixed metadata, so equal contents give equal shard bytes."""
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = len(data), 0, 0o644
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    return info, io.BytesIO(data)


class ShardWriter:
    """Writes one shard to `<path>.<unique>.tmp` and renames it to `path` when closed cleanly.

    An exception inside the `with` block leaves `path` untouched and removes the temporary file;
    a `resumable` writer stopped by a signal (Ctrl-C, SIGTERM: a BaseException that is no
    Exception) keeps it instead, with its complete samples, for a rerun to resume from
    (`salvage`).
    """

    def __init__(
        self,
        path: Path,
        before_rename: Callable[[Path], None] | None = None,
        resumable: bool = False,
    ):
        self.path = Path(path)
        # Unique per writer: a retried or duplicated task never writes into another's file.
        self.tmp = owned_tmp(self.path)
        self.count = 0
        self.before_rename = before_rename
        self.resumable = resumable
        """Called with the complete temporary file just before it is renamed into place (to
        record its checksum first, say)."""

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
        stopped = self.resumable and exc_type is not None and not issubclass(exc_type, Exception)
        try:
            self._tar.close()
            if exc_type is None:
                if self.before_rename is not None:
                    self.before_rename(self.tmp)
                durable_replace(self.tmp, self.path)
        finally:
            if not stopped:  # gone after a rename; removed after a failure
                self.tmp.unlink(missing_ok=True)


def atomic_write(path: Path, data: bytes | str) -> None:
    """Write a whole file under a temporary name and rename it into place: a reader (or a
    crash) sees the old file or the new one, never a part."""
    path = Path(path)
    stopping.check()  # a stop whose exception a library swallowed still stops us here
    if not path.parent.is_dir():
        raise ValueError(f"'{path}': its folder '{path.parent}' does not exist")
    tmp = owned_tmp(path)
    try:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)
        durable_replace(tmp, path)
    except OSError as e:  # name the file the user asked for, not our temporary
        raise OSError(e.errno, e.strerror, str(path)) from e
    finally:
        tmp.unlink(missing_ok=True)


def durable_replace(tmp: Path, path: Path) -> None:
    """Rename a complete file into place after its bytes reached the disk (fsync), so a crash
    of the machine never leaves a shard that holds fewer bytes than its name promises."""
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _by_key(members: Iterator[tuple[str, bytes]]) -> Iterator[tuple[str, dict[str, bytes]]]:
    """(key, {ext: bytes}) per sample from tar members (name, bytes) in the order written."""
    key: str | None = None
    sample: dict[str, bytes] = {}
    for name, data in members:
        k, _, ext = name.partition(".")
        if k != key and sample:
            assert key is not None  # set with the sample's first member
            yield key, sample
            sample = {}
        key = k
        sample[ext] = data
    if sample:
        assert key is not None
        yield key, sample


def _read(tar: tarfile.TarFile, info: tarfile.TarInfo) -> bytes:
    """A member's bytes; one that is no file (a directory: no shard holds one) is damage."""
    f = tar.extractfile(info)
    if f is None:
        raise tarfile.ReadError(f"member '{info.name}' is not a file")
    return f.read()


def _members(path: Path) -> Iterator[tuple[str, bytes]]:
    with tarfile.open(path, "r") as tar:
        for info in tar:
            yield info.name, _read(tar, info)


def read_samples(path: Path) -> Iterator[tuple[str, dict[str, bytes]]]:
    """Yield (key, {ext: bytes}) per sample of a shard, in the order they were written; a tar
    that cannot be read raises DamagedShard naming the shard."""
    try:
        yield from _by_key(_members(path))
    except (tarfile.TarError, EOFError, zlib.error) as e:
        raise DamagedShard(f"shard '{path}' is damaged ({e}); run `dsgen verify`") from e


def _whole_members(path: Path) -> Iterator[tuple[str, bytes]]:
    """The members of a possibly cut tar read whole from its start; the first member that is
    cut or damaged ends them."""
    try:
        with tarfile.open(path, "r|") as tar:
            for info in tar:
                data = _read(tar, info)
                if len(data) != info.size:
                    return
                yield info.name, data
    except (tarfile.TarError, EOFError, zlib.error, OSError):
        return


def salvage(path: Path) -> list[tuple[str, dict[str, bytes]]]:
    """The samples a cut shard (a temporary its writer left) holds from its start, (key,
    {ext: bytes}) in order. The last sample may lack members: callers check."""
    return list(_by_key(_whole_members(path)))


def stale_temporaries(path: Path) -> list[Path]:
    """The temporaries of shard `path` whose writers are gone (a rerun may resume from them)."""
    path = Path(path)
    return sorted(t for t in path.parent.glob(f"{path.name}.*{TMP_SUFFIX}") if is_stale(t))


def count_samples(path: Path) -> int:
    """Number of samples in a shard (its json members); DamagedShard if the tar is cut."""
    try:
        with tarfile.open(path) as tar:
            return sum(1 for name in tar.getnames() if name.endswith(".json"))
    except (tarfile.TarError, EOFError) as e:
        raise DamagedShard(f"shard '{path}' is damaged ({e}); run `dsgen verify`") from e


def sha256(path: Path) -> str:
    """Hex sha256 of a file, for the manifest."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
