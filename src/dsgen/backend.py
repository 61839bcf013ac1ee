"""Picks the Mitsuba variant once per process: cuda_ad_rgb where a CUDA GPU works, else llvm_ad_rgb.

This is the only module that calls `mi.set_variant`; everything else asks `variant()`.
"""

from __future__ import annotations

import ctypes.util
import glob
import os
import re

VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb")
MIN_LLVM = 16


class BackendError(RuntimeError):
    """The renderer cannot start here; the message says what to install or choose."""


def _llvm_versions() -> list[int]:
    """Major versions of the shared libLLVM libraries this machine has."""
    found = []
    names = glob.glob("/usr/lib/*/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*")
    explicit = os.environ.get("DRJIT_LIBLLVM_PATH")
    for path in names + ([explicit] if explicit else []):
        m = re.search(r"libLLVM[-.]?(\d+)", os.path.basename(path))
        if m:
            found.append(int(m.group(1)))
    if not found and ctypes.util.find_library("LLVM"):
        found.append(MIN_LLVM)
    return sorted(set(found))


def check_llvm() -> None:
    """Raise BackendError unless a libLLVM >= 16 is present (libLLVM 15 crashes in JIT code)."""
    versions = _llvm_versions()
    if not versions or max(versions) < MIN_LLVM:
        have = ", ".join(map(str, versions)) or "none"
        raise BackendError(
            f"llvm_ad_rgb needs a shared libLLVM >= {MIN_LLVM} (found: {have}); "
            "on Debian/Ubuntu run 'apt-get install -y libllvm19', "
            "or set DRJIT_LIBLLVM_PATH to a libLLVM.so"
        )
    newest = max(versions)
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        # drjit may pick the first libLLVM it finds, which can be an older one beside the new.
        paths = glob.glob(f"/usr/lib/*/libLLVM*{newest}*.so*") + glob.glob(
            f"/usr/lib/llvm-{newest}/lib/libLLVM*.so*"
        )
        if paths:
            os.environ["DRJIT_LIBLLVM_PATH"] = sorted(paths, key=len)[0]


_chosen: str | None = None


def variant(requested: str | None = None) -> str:
    """Set (once) and return the Mitsuba variant; `requested` overrides automatic choice."""
    global _chosen
    if requested and requested not in VARIANTS:
        raise BackendError(f"unknown variant {requested!r}; known: {', '.join(VARIANTS)}")
    if _chosen is not None:
        if requested and requested != _chosen:
            raise BackendError(
                f"variant already set to {_chosen!r}, cannot switch to {requested!r}"
            )
        return _chosen
    import mitsuba as mi

    candidates = [requested] if requested else list(VARIANTS)
    for name in candidates:
        if name == "llvm_ad_rgb":
            check_llvm()
        try:
            mi.set_variant(name)
            if name == "cuda_ad_rgb":
                import drjit as dr

                if not dr.has_backend(dr.JitBackend.CUDA):
                    raise ImportError("no CUDA backend")
        except (ImportError, AttributeError) as e:
            if requested:
                raise BackendError(f"variant {name!r} is not usable here: {e}") from None
            continue
        _chosen = name
        return name
    raise BackendError(f"no Mitsuba variant works here (tried {', '.join(candidates)})")


def set_threads(n: int | None) -> None:
    """Limit drjit's worker threads (None leaves drjit's default: all cores)."""
    if n:
        import drjit as dr

        dr.set_thread_count(n)
