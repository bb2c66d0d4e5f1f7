"""Process settings of the solver (planner/optimization/runtime.py): applied once, reported
truthfully, left alone when asked. Each case runs in a fresh interpreter, since the settings
are per process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

_PROBE = textwrap.dedent("""
    import ctypes, json, pathlib, casadi
    from planner.optimization.runtime import tune_process
    first, again = tune_process(), tune_process()
    lib = pathlib.Path(casadi.__file__).parent / "libcasadi-tp-openblas.so.0"
    threads = ctypes.CDLL(str(lib)).openblas_get_num_threads() if lib.exists() else None
    print(json.dumps({"first": first, "again": again, "blas_threads": threads}))
""")


def _probe(**env) -> dict:
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, check=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "2", **env}, timeout=120)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_settings_apply_once_and_say_what_took_effect():
    r = _probe()
    assert r["first"] == r["again"]
    if r["blas_threads"] is None:
        pytest.skip("no CasADi OpenBLAS in this build")
    assert r["first"]["single_thread_blas"] and r["blas_threads"] == 1  # (2 before: the environment)
    if sys.platform.startswith("linux") and os.confstr("CS_GNU_LIBC_VERSION"):
        assert r["first"]["heap_blocks"] and r["first"]["keep_freed_memory"]


def test_settings_are_left_alone_when_asked():
    r = _probe(CENTAUROB_PROCESS_TUNING="0")
    assert not any(r["first"].values())
    if r["blas_threads"] is not None:
        assert r["blas_threads"] == 2  # as the environment set it
