"""Half-float EXR encoding of named buffers, to and from bytes (for tar members). A buffer with a
value beyond half's range (65504: a light source seen directly) is stored in 32-bit floats
rather than as infinity."""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
import threading

import numpy as np
import OpenEXR

from dsgen.schema import Buffer

_COMPRESSION = OpenEXR.ZIP_COMPRESSION
HALF_MAX = float(np.finfo(np.float16).max)


def fits_half(a: np.ndarray) -> bool:
    """Whether every finite value of `a` survives rounding to a half float (|x| <= 65504)."""
    return not np.any(np.abs(a[np.isfinite(a)]) > HALF_MAX)


def as_stored(a: np.ndarray) -> np.ndarray:
    """`a` in float32 as `encode` stores it: rounded to half floats where it fits them."""
    return a.astype(np.float16).astype(np.float32) if fits_half(a) else a.astype(np.float32)


def encode(buffers: list[Buffer], arrays: dict[str, np.ndarray], half: bool = True) -> bytes:
    """EXR bytes holding each buffer's (H, W, C) array under its schema channel names."""
    channels = {}
    for b in buffers:
        a = np.asarray(arrays[b.name])
        if a.ndim == 2:
            a = a[..., None]
        if a.shape[-1] != b.channels:
            raise ValueError(f"{b.name}: expected {b.channels} channels, got {a.shape[-1]}")
        dtype = np.float16 if half and fits_half(a) else np.float32
        for i, name in enumerate(b.exr_channels):
            channels[name] = np.ascontiguousarray(a[..., i], dtype=dtype)
    header = {"compression": _COMPRESSION, "type": OpenEXR.scanlineimage}
    out = io.BytesIO()
    OpenEXR.File(header, channels).write(out)
    return out.getvalue()


_local = threading.local()


def _held():
    """This thread's file for what C code writes to stderr while an EXR is read."""
    if not hasattr(_local, "err"):
        _local.err = tempfile.TemporaryFile()
    return _local.err


def _read(data: bytes, header_only: bool = False) -> OpenEXR.File:
    """The OpenEXR file of `data`. What the library prints of a damaged file (a warning on
    Python's stdout, errors on C's stderr) becomes one ValueError's text instead of lines on the
    terminal; anything else written meanwhile (another thread's) is passed on."""
    said, failure = io.StringIO(), ""
    err = _held()
    err.seek(0)
    err.truncate()
    saved = os.dup(2)
    os.dup2(err.fileno(), 2)
    try:
        with contextlib.redirect_stdout(said):
            f = OpenEXR.File(io.BytesIO(data), separate_channels=True, header_only=header_only)
            ok = bool(f.parts)
    except RuntimeError as e:
        ok, failure = False, str(e)
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    err.seek(0)
    caught = err.read().decode(errors="replace")
    if ok:  # not the library's: another thread's output, passed on
        sys.stdout.write(said.getvalue())
        sys.stderr.write(caught)
        return f
    text = said.getvalue() + caught + failure
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    raise ValueError(f"damaged EXR ({lines[-1] if lines else 'unreadable'})")


def decode(buffers: list[Buffer], data: bytes) -> dict[str, np.ndarray]:
    """(H, W, C) float32 arrays per buffer from EXR bytes written by `encode`."""
    channels = _read(data).channels()
    out = {}
    for b in buffers:
        missing = [c for c in b.exr_channels if c not in channels]
        if missing:
            raise ValueError(f"EXR lacks channels {missing}; has {sorted(channels)}")
        out[b.name] = np.stack(
            [channels[c].pixels.astype(np.float32) for c in b.exr_channels], axis=-1
        )
    return out


def channel_list(data: bytes) -> list[str]:
    """The channel names stored in EXR bytes (header only)."""
    header = _read(data, header_only=True).header()
    return [c.name for c in header["channels"]]
