"""Handing freed memory back to the system between curate's passes.

Each pass frees what it built (the parsed footers of the metadata open, the scan's parts, each mining batch's
signals), but glibc's malloc keeps freed pages for later allocations, and the next pass reuses only part of
them: what the process holds then grows with what the earlier passes freed, that is with the dataset. Arrow's
pool (mimalloc or jemalloc) keeps freed pages the same way. Dask's workers trim the same way between tasks
(distributed's `malloc_trim` on glibc); pyarrow has `MemoryPool.release_unused` for its own pool."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import platform


@functools.cache
def _glibc():
    """glibc's handle, or None on another C library (musl, macOS, Windows): only glibc has malloc_trim."""
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None


def release_freed_memory() -> bool:
    """Return the freed memory Arrow's pool and (on glibc) the C heap keep to the system; live memory is not
    touched. True when the C heap was trimmed (glibc), False where only Arrow's pool could be."""
    import pyarrow as pa

    pa.default_memory_pool().release_unused()
    libc = _glibc()
    if libc is None:
        return False
    libc.malloc_trim(0)
    return True
