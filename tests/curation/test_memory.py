"""release_freed_memory hands freed heap pages back; live memory stays."""

import numpy as np
import psutil
import pytest

from lerobot_fork.curation.memory import _glibc, release_freed_memory


def _rss_mb() -> float:
    return psutil.Process().memory_info().rss / 2**20


@pytest.mark.skipif(_glibc() is None, reason="malloc_trim is glibc's; this C library has none")
def test_freed_heap_pages_below_a_live_allocation_go_back():
    release_freed_memory()
    parts = [np.ones(512) for _ in range(40_000)]  # 4 KB each, from the C heap (below mmap's threshold): 160 MB
    pin = np.ones(512)  # live above them: glibc's own trim at free() only cuts the heap's top
    keep = parts[::1000]  # a few live ones among them, as in a real heap
    before = _rss_mb()
    del parts
    held = _rss_mb()
    assert release_freed_memory() is True
    after = _rss_mb()
    assert held - after > 100, (before, held, after)  # glibc kept most of the 160 MB freed until asked
    assert float(pin.sum() + sum(k.sum() for k in keep)) == 512 * 41  # the live arrays are untouched
