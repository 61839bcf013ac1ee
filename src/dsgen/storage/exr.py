"""Half-float EXR encoding of named buffers, to and from bytes (for tar members). A buffer with a
value beyond half's range (65504: a light source seen directly) is stored in 32-bit floats
rather than as infinity."""

from __future__ import annotations

import io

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


def decode(buffers: list[Buffer], data: bytes) -> dict[str, np.ndarray]:
    """(H, W, C) float32 arrays per buffer from EXR bytes written by `encode`."""
    f = OpenEXR.File(io.BytesIO(data), separate_channels=True)
    channels = f.channels()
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
    header = OpenEXR.File(io.BytesIO(data), separate_channels=True, header_only=True).header()
    return [c.name for c in header["channels"]]
