"""Keep the live estimator's working memory resident between crossings (glibc malloc).

Why: the analysis of one crossing allocates and frees several MB of short-lived arrays
(a 16.5 s crossing at 2 kHz: 33 k samples per stream, 32 k-point FFT buffers). With glibc's
defaults those pages do not stay with the process: blocks over the mmap threshold (128 KiB,
raised only as mmapped blocks are freed) are fresh mappings each time, and a free top of the
heap over the trim threshold goes back to the kernel. Each page the next crossing touches
again is a page fault, about 7 µs here (a KVM guest). Measured in the live node (bench_graph,
one 16.5 s crossing per run, quiet machine): 2 100-3 100 faults inside the analysis, which
took 44-48 ms against 13 ms for the same analysis in a warm process.

So, once at start: the two thresholds are fixed (mallopt, which also ends their dynamic
adjustment) so that freed memory stays in the heap, and ``reserve_mb`` of heap is touched and
freed, so that the first crossing finds its pages already mapped. After that the process keeps
its own peak (the largest crossing so far) instead of returning and re-faulting it. The cost is
resident memory: the reserve, and later the peak working set of one crossing.

Only glibc has these knobs; elsewhere nothing is changed. A user who set glibc's malloc
tunables (``GLIBC_TUNABLES=glibc.malloc.*`` or the ``MALLOC_*_`` variables) keeps them.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

#: mallopt parameter numbers (glibc <malloc.h>)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
#: glibc's upper bound for M_MMAP_THRESHOLD on 64-bit (HEAP_MAX_SIZE / 2); larger blocks
#: are mapped anyway, and none of the analysis's arrays is that large
MMAP_THRESHOLD_BYTES = 32 << 20
#: the reserve is touched in blocks below the mmap threshold, so they come from the heap
_BLOCK_BYTES = 8 << 20
MAX_RESERVE_MB = 1024   # mallopt takes an int: the trim threshold (2x) stays below 2^31
USER_VARIABLES = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_",
                  "MALLOC_MMAP_MAX_")


def _user_tuned(environ) -> bool:
    return (any(environ.get(v) for v in USER_VARIABLES)
            or "glibc.malloc." in environ.get("GLIBC_TUNABLES", ""))


def _mallopt():
    """glibc's mallopt, or None (not glibc, or not found)."""
    try:
        if not os.confstr("CS_GNU_LIBC_VERSION"):
            return None
        fn = ctypes.CDLL(None).mallopt
    except (AttributeError, OSError, ValueError):
        return None
    fn.argtypes = (ctypes.c_int, ctypes.c_int)
    fn.restype = ctypes.c_int
    return fn


def keep_heap_resident(reserve_mb: int, environ=os.environ) -> str:
    """Fix glibc's trim and mmap thresholds and pre-touch ``reserve_mb`` MB of heap.

    Returns what was done, one line for the node's log. ``reserve_mb`` 0: nothing changed."""
    reserve_mb = int(reserve_mb)
    if not 0 <= reserve_mb <= MAX_RESERVE_MB:
        raise ValueError(f"heap_reserve_mb={reserve_mb}: must be in [0, {MAX_RESERVE_MB}] "
                         f"(0 = glibc's defaults)")
    if reserve_mb == 0:
        return "heap: glibc's defaults (heap_reserve_mb=0)"
    if _user_tuned(environ):
        return "heap: left to the malloc tunables set in the environment"
    mallopt = _mallopt()
    if mallopt is None:
        return "heap: not glibc, malloc left as it is"
    reserve = reserve_mb << 20
    # the trim threshold above the reserve, or the first free would hand it back
    trim = 2 * max(reserve, MMAP_THRESHOLD_BYTES)
    if not (mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) and mallopt(M_TRIM_THRESHOLD, trim)):
        return "heap: mallopt refused the thresholds, malloc left as it is"
    blocks = [np.ones(_BLOCK_BYTES // 8) for _ in range(-(-reserve // _BLOCK_BYTES))]
    del blocks
    return (f"heap: {reserve_mb} MB pre-touched and kept (glibc trim threshold "
            f"{trim >> 20} MB, mmap threshold {MMAP_THRESHOLD_BYTES >> 20} MB)")
