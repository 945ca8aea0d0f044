"""Keep freed memory in the process, so per-frame arrays reuse pages instead of faulting in new ones.

Each frame allocates, fills and frees the same large arrays (prefix sums, window edges, masks:
0.5-5 MB each). glibc serves blocks above its mmap threshold (128 kB at start, adapting up to
32 MB) with a fresh mmap and unmaps them on free, and trims the heap's top above 128 kB: every
frame then touches new pages, and each first touch is a page fault. In a virtual machine a fault
costs microseconds, so a 4.4 MB array costs more to fault in than to compute (measured on the
shared SemanticKITTI frame: the feature stage's prefix-sum pass took 6-7 ms in the detector,
0.9 ms with the heap kept; geometric stages 110 -> 67 ms a frame, PandaSet 002 21 -> 17 ms).

`retain_freed_memory()` raises both thresholds (glibc's mallopt), so freed blocks stay in the
heap for the next frame. Peak RSS does not grow (the high-water mark is the same); memory is
given back when the process ends. numba's kernels allocate through malloc too.

It changes a process-wide setting, once: `CurbDetector` calls it on construction unless the
environment sets CURBNET_KEEP_HEAP=0. It does nothing off glibc (macOS, musl) and when glibc
refuses a value.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools
import logging
import os

log = logging.getLogger(__name__)

# mallopt parameters (glibc malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024   # glibc's largest allowed mmap threshold on 64-bit (DEFAULT_MMAP_THRESHOLD_MAX)
TRIM_THRESHOLD_BYTES = 1024 * 1024 * 1024  # free heap top kept up to this size


@functools.cache   # once per process: later calls return the first call's answer
def retain_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds for this process (once); True if glibc took them.

    Returns False (and changes nothing) off glibc or with CURBNET_KEEP_HEAP=0 in the environment.
    """
    if os.environ.get("CURBNET_KEEP_HEAP", "1").strip() == "0":
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):   # not glibc: its allocator has its own policy
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # The mmap threshold first: setting it also turns off glibc's adaptive threshold.
    ok = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1 and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1
    if not ok:
        log.debug("glibc refused the mmap / trim thresholds: freed memory is returned as before")
    return ok
