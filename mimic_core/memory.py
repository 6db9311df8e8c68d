"""Handing freed memory back to the operating system between the phases of long work.

glibc's allocator keeps what a program frees for its next allocations: after building an hour-long
log's message index from thousands of small per-chunk arrays, or after a window of trajectory and
truth has been used and dropped, the pages stay resident though nothing lives in them, and the next
phase's arrays land elsewhere. The high-water mark then grows with the log although the live data
is bounded. :func:`release_freed_memory` asks the allocator to return whole free pages
(``malloc_trim``); it is a no-op where the C library has no such call (macOS, musl).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import cache


@cache
def _malloc_trim():
    name = ctypes.util.find_library("c")
    try:
        lib = ctypes.CDLL(name) if name else None
        trim = getattr(lib, "malloc_trim", None)
    except OSError:
        return None
    if trim is not None:
        trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return trim


def release_freed_memory() -> bool:
    """Return the allocator's free pages to the OS; True if the C library did (glibc), else False.

    Takes about a millisecond on a heap of a few hundred MB: call it between phases, not per item.
    """
    trim = _malloc_trim()
    return bool(trim(0)) if trim is not None else False


__all__ = ["release_freed_memory"]
