"""Process settings the step solver runs faster with, applied once per process.

Both are measured on the machines here (2 cores, glibc, CasADi 3.7's bundled OpenBLAS):

- glibc keeps freed memory for reuse instead of handing it back to the kernel. MUMPS
  allocates and frees its factor storage in every iteration; with glibc's default thresholds
  each cold straight step touched about 160 MB of fresh pages (41k page faults, 0.14 s of
  kernel time in a 1.2 s solve); with these, 4.7k faults and 0.04 s. The process keeps its
  high-water mark (about 60 MB more resident memory).
- CasADi's OpenBLAS (the BLAS under MUMPS) runs on one thread: MUMPS's dense fronts are
  small, and OpenBLAS's waiting threads took a core from the threads that evaluate the
  constraint Jacobian (a cold straight step: 1.9 s of CPU for 1.0 s of wall time, 1.25 s with
  one thread, at the same wall time).

Set ``CENTAUROB_PROCESS_TUNING=0`` in the environment to leave the process as it is.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading
from pathlib import Path

__all__ = ["tune_process"]

#: glibc's mallopt parameters
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: freed memory kept in the heap up to this, and blocks up to this size from the heap [bytes]
#: (glibc 2.34 and older accept no mmap threshold above 32 MiB: then 32 MiB, which still
#: leaves MUMPS's largest blocks to mmap: 33k page faults instead of 4.7k)
_KEEP_BYTES = 1 << 30
_MMAP_MAX_OLD_GLIBC = 32 << 20

_lock = threading.Lock()
_applied: dict[str, bool] | None = None


def _mallopt():
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):  # not glibc
        return None
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return mallopt


def _keep_freed_memory() -> tuple[bool, bool]:
    """(mmap threshold raised, trim threshold raised)."""
    mallopt = _mallopt()
    if mallopt is None:
        return False, False
    mmap = bool(mallopt(_M_MMAP_THRESHOLD, _KEEP_BYTES)) or bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_MAX_OLD_GLIBC))
    trim = bool(mallopt(_M_TRIM_THRESHOLD, _KEEP_BYTES))
    return mmap, trim


def _single_thread_blas() -> bool:
    import casadi

    lib = Path(casadi.__file__).parent / "libcasadi-tp-openblas.so.0"
    if not lib.exists():
        return False
    try:
        blas = ctypes.CDLL(str(lib))  # the instance MUMPS links against (same soname)
        blas.openblas_set_num_threads.argtypes = [ctypes.c_int]
        blas.openblas_set_num_threads(1)
    except (OSError, AttributeError):
        return False
    return True


def tune_process() -> dict[str, bool]:
    """Apply the settings of this module once (later calls return the first outcome).

    Returns
    -------
    dict
        ``{"heap_blocks": bool, "keep_freed_memory": bool, "single_thread_blas": bool}``:
        which of them took effect (glibc's mmap threshold, its trim threshold, OpenBLAS on one
        thread; all False when ``CENTAUROB_PROCESS_TUNING=0``).
    """
    global _applied
    with _lock:
        if _applied is None:
            if os.environ.get("CENTAUROB_PROCESS_TUNING", "1") == "0":
                _applied = {"heap_blocks": False, "keep_freed_memory": False, "single_thread_blas": False}
            else:
                mmap, trim = _keep_freed_memory()
                _applied = {"heap_blocks": mmap, "keep_freed_memory": trim,
                            "single_thread_blas": _single_thread_blas()}
        return dict(_applied)
