"""Keep freed memory in the process, so an update's large activations do not page-fault.

An update allocates and frees a few 0.5-1 MB activation tensors (B*K x 128 floats). With
glibc's default, dynamic thresholds, freed blocks at the top of the heap are handed back to
the kernel and the next update touches fresh pages again: hundreds of page faults, close to a
tenth of an update (measured in docs/performance.md). Two `mallopt` settings stop that:

* M_MMAP_THRESHOLD 32 MiB (glibc's maximum): blocks below it come from the heap, not from a
  fresh `mmap` each time (setting any threshold switches glibc's adaptive one off, so both
  must be set together);
* M_TRIM_THRESHOLD 256 MiB: the heap is only shrunk when that much is free at its top.

The process keeps up to its peak heap use instead of returning it; for a training process
that is the point. Larger blocks (the replay table) are still mapped on their own. Only glibc
has `mallopt`; elsewhere this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_MMAP_THRESHOLD = 32 * 1024 * 1024
_TRIM_THRESHOLD = 256 * 1024 * 1024
_done: bool | None = None


def keep_freed_memory() -> bool:
    """Apply the two settings once per process; True if they are in effect."""
    global _done
    if _done is None:
        _done = False
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            mallopt = libc.mallopt
        except (OSError, AttributeError):  # not glibc (musl, macOS, Windows)
            return False
        mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
        _done = bool(
            mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD)
            and mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD)
        )
    return _done
