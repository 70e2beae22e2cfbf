"""Keep freed memory in the process, so that batch after batch reuses pages already mapped.

A batch of 64 flights allocates about 40 MB of inputs and outputs and frees them when the
caller is done with them. With glibc's default thresholds (``M_TRIM_THRESHOLD`` twice the
largest mapped chunk freed so far, 32 MB at most) the heap returns that memory to the system
after every batch, and the next batch faults every page in again: about 5,300 page faults per
batch, 40 % of a batch's CPU time on the 2-core development VM (`experiments/benchmark.py`,
docs/performance.md). :func:`retain_freed_memory` raises the mapping threshold to 256 MB and
the trim threshold to 1 GB once per process: the heap then stays at its peak (a few batches'
worth) and later batches run with no page faults. Not glibc (macOS, musl): nothing is done.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

#: ``mallopt`` parameters (glibc's malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: Allocations up to this size come from the heap, not from their own mapping [bytes].
MMAP_THRESHOLD = 256 << 20
#: Free memory at the top of the heap kept rather than returned to the system [bytes].
TRIM_THRESHOLD = 1 << 30


@functools.cache
def retain_freed_memory() -> bool:
    """Tune glibc's malloc once per process (module docstring); returns whether it was done."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
