"""The memory a rollout records into: float64 arrays written once, in order, then read a few times.

Large records get their own anonymous mapping and their pages are faulted in from another thread while the
episodes run (``docs/performance.md`` has the measurements that made it so); small ones stay on the heap.
"""

from __future__ import annotations

import ctypes
import mmap
import sys
import threading
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["MAX_RECORD_BYTES", "record", "prefault", "check_record"]

#: The most memory one batch's record may take; a larger request fails before allocating, with its size.
MAX_RECORD_BYTES = 8 * 2**30


def record(*shape: int, zeros: bool = False) -> np.ndarray:
    """A float64 record of ``shape``, uninitialised (or ``zeros``); a large one in its own anonymous mapping,
    whose pages read as zero until written.

    Not ``np.empty`` for a large one: numpy advises the kernel to back every allocation of ``_HUGE_ADVICE``
    bytes or more with huge pages, and where transparent huge pages are set to ``defrag=madvise`` (a common
    default) a first touch may then stall on memory compaction. A record is written once, in order, and read
    a few times: huge pages buy it little, and ordinary pages never wait for compaction (docs/performance.md
    has the measurement). Smaller records stay on the heap, as numpy gives no advice there."""
    count = int(np.prod(shape))
    if 8 * count < _HUGE_ADVICE:
        return np.zeros(shape) if zeros else np.empty(shape)
    return np.frombuffer(mmap.mmap(-1, 8 * count), dtype=np.float64, count=count).reshape(shape)


#: The allocation size from which numpy advises huge pages (its ``NUMPY_MADVISE_HUGEPAGE`` behaviour).
_HUGE_ADVICE = 1 << 22

#: Linux's madvise advice that faults a range in, writable, in one call (kernel 5.14 and later).
_MADV_POPULATE_WRITE = 23


def _find_madvise() -> Callable[[int, int, int], int] | None:
    """libc's ``madvise`` through ctypes (which releases the GIL during the call), on Linux only."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        fn = ctypes.CDLL(None, use_errno=True).madvise
    except (OSError, AttributeError):  # pragma: no cover - a libc without madvise
        return None
    fn.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    fn.restype = ctypes.c_int
    return fn


_MADVISE = _find_madvise()


def prefault(records: Sequence[np.ndarray]) -> threading.Thread | None:
    """Fault the records' mapped pages in from another thread while the episodes run.

    A record's first write to each page costs a page fault (a zeroed page from the kernel, and on a virtual
    machine often from its host too), and a batch of B episodes writes its record B times faster than one
    episode does, so the faults weigh B times more on its control loop. One ``madvise(MADV_POPULATE_WRITE)``
    per record, on a thread: the call releases the GIL, so the kernel populates the pages on another core
    while the loop runs, and the loop mostly writes into pages already there. Populating does not change a
    page's contents, so it may overlap the loop's own writes. Where the call is unavailable (not Linux, a
    kernel before 5.14) it fails at once and the loop faults its pages in itself, as without it. Returns the
    thread (None if there was nothing to do), which the caller joins before it returns: no thread outlives a
    rollout (a process that forks afterwards forks with one thread)."""
    big = [r for r in records if r.nbytes >= _HUGE_ADVICE]  # the mapped ones (see record)
    if _MADVISE is None or not big:
        return None

    def populate() -> None:
        for r in big:  # the list keeps each mapping alive until its call returns
            if _MADVISE(r.ctypes.data, r.nbytes, _MADV_POPULATE_WRITE) != 0:
                return

    thread = threading.Thread(target=populate, name="ptc_env-prefault", daemon=True)
    thread.start()
    return thread


def check_record(B: int, T: int, N: int, n: int) -> None:
    """Refuse a batch whose record would pass :data:`MAX_RECORD_BYTES`, before anything is allocated."""
    need = 8 * B * ((T + 1) * (2 * N * n + n + 1) + 4 * T * N)
    if need > MAX_RECORD_BYTES:
        raise ValueError(
            f"recording {B} episode(s) of {T} steps x {N} agents needs {need / 2**30:.1f} GiB, more than the "
            f"{MAX_RECORD_BYTES / 2**30:.0f} GiB allowed; shorten the horizon (max_steps, horizon / dt), or pass "
            "reduce= with a smaller max_batch to rollouts()"
        )
