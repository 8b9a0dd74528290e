"""Giving freed heap memory back to the operating system between the items of a long loop.

Writing features to HDF5 between network passes grows a process by ~8 MB an image on
glibc (measured: 325 MB → 1.86 GB over 200 XFeat images; the same loop without the
writes stays at 340 MB): the freed blocks of the passes are kept in the heap, fragmented
by the writer's allocations, and never returned. `malloc_trim` returns them (the same
loop stays at 311 MB). A no-op where the C library has no malloc_trim (macOS, musl).
"""
from __future__ import annotations

import ctypes
import ctypes.util

_LIBC_PATH = ctypes.util.find_library("c")
_TRIM = getattr(ctypes.CDLL(_LIBC_PATH), "malloc_trim", None) if _LIBC_PATH else None


def trim_heap() -> None:
    """Return the heap's free memory to the operating system (glibc's malloc_trim(0))."""
    if _TRIM is not None:
        _TRIM(0)
