"""glibc malloc settings for CPU training: keep freed tensor memory mapped, so that a step does
not fault its activations' pages back in (30 k page faults and 0.4 of 2 cores per dof step)."""

from __future__ import annotations

import ctypes

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
HEAP_BLOCK_MAX = 32 << 20
"""glibc's largest block its heap may serve on 64-bit; larger ones are always mapped anew."""
TRIM = 1 << 30
"""Free memory at the heap's top kept before any is returned to the system."""


def keep_freed_memory() -> bool:
    """Serve blocks up to 32 MiB from the heap and keep up to 1 GiB of freed memory: torch frees
    and reallocates the same activations every step, so the process stays near its peak size
    instead of unmapping and refaulting it. Whether the C library took both (False off glibc)."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (AttributeError, OSError):
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, HEAP_BLOCK_MAX)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM))
