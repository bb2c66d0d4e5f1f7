"""Numeric evaluation of CasADi functions: batches over samples and compiled code on disk.

- :class:`BatchFunction` evaluates a CasADi ``Function`` of one sample on many samples at once
  (``Function.map``), taking and returning numpy arrays with one row per sample and named,
  shaped outputs. There is no Python loop per sample.
- :func:`compile_function` turns a ``Function`` into C, compiles it with the system C compiler
  once, and caches the shared library on disk (``$CENTAUROB_CACHE`` or
  ``~/.cache/centaurob``), keyed by a hash of the function's serialization. Later processes
  load it without generating C. Without a compiler the uncompiled function is used; inside
  :func:`cached_only` nothing is compiled (a missing library raises :class:`NotCompiled`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from planner.compile_mode import compiler_path
from planner.errors import PlannerError

__all__ = ["BatchFunction", "compile_function", "cached_only", "NotCompiled", "cache_dir",
           "COMPILE_RECORDS"]

#: per compiled function name loaded in this process: what its one-time compilation took
#: (``compile_s`` [s], ``flags``, ``c_bytes``), when the cache kept a record of it
COMPILE_RECORDS: dict[str, dict] = {}

_LOCK = threading.Lock()


def cache_dir() -> Path:
    """Directory of compiled functions: ``$CENTAUROB_CACHE`` or ``~/.cache/centaurob``."""
    env = os.environ.get("CENTAUROB_CACHE")
    path = Path(env) if env else Path.home() / ".cache" / "centaurob"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _cpu_id() -> str:
    """The CPU model, part of the cache key (the code is built with ``-march=native``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("model name", "Model")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.machine()


@contextlib.contextmanager
def _file_lock(path: Path):
    """An exclusive lock between processes (POSIX ``flock``; a no-op where it is missing), so
    that service workers and test runners compile a library once, not side by side."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class NotCompiled(PlannerError, RuntimeError):
    """Raised inside :func:`cached_only` for a function whose library is not in the cache.

    Its code is ``internal``: the callers that use :func:`cached_only` catch it and compile
    (or report the service as compiling); one that escapes is a bug.
    """

    def __init__(self, name: str) -> None:
        super().__init__(f"{name} is not compiled yet (run `centaurob compile`)", name=name)
        self.name = name


_POLICY = threading.local()


@contextlib.contextmanager
def cached_only():
    """Within this block :func:`compile_function` loads cached libraries but compiles none: a
    missing one raises :class:`NotCompiled` (for callers that must not spend minutes in a
    compiler, e.g. a planner answering requests)."""
    previous = getattr(_POLICY, "cached_only", False)
    _POLICY.cached_only = True
    try:
        yield
    finally:
        _POLICY.cached_only = previous


def compile_function(
    fn: ca.Function, flags: Sequence[str] = ("-O3", "-march=native"), with_jacobian: bool = False,
    cse: bool = False,
) -> ca.Function:
    """A compiled, disk-cached equivalent of ``fn`` (or ``fn`` itself without a C compiler).

    The library is keyed by a hash of ``fn``'s serialization (deterministic for the same
    expression graph), the flags, the CasADi version and the CPU, so a process finds its
    library without generating any C; C is generated and compiled only when it is missing
    (and never inside :func:`cached_only`).

    Parameters
    ----------
    fn
        A CasADi function (SX or MX, no free variables).
    flags
        Optimisation flags for the compiler.
    with_jacobian
        Also generate its Jacobian (``jac_<name>``), which the loaded external uses for
        derivatives (e.g. inside an NLP); large, so compiled with ``-O1``.
    cse
        Run CasADi's common-subexpression elimination before generating C (seconds on a large
        Jacobian, some 13 % fewer instructions): done only when the library is built.

    Returns
    -------
    casadi.Function
        Same inputs and outputs as ``fn``.

    Raises
    ------
    NotCompiled
        Inside :func:`cached_only`, when the library is not in the cache.
    """
    compiler = compiler_path()
    if compiler is None:
        return fn
    if with_jacobian:
        flags = ("-O1",)
    name = fn.name()
    salt = f"{' '.join(flags)} jacobian={with_jacobian} cse={cse} {ca.__version__} {_cpu_id()}"
    key = hashlib.sha256(fn.serialize().encode() + salt.encode()).hexdigest()[:16]
    lib = cache_dir() / f"{name}_{key}.so"
    if not lib.exists():
        if getattr(_POLICY, "cached_only", False):
            raise NotCompiled(name)
        with _LOCK, _file_lock(cache_dir() / f"{lib.name}.lock"):  # threads, then processes
            if not lib.exists():
                _build_library(fn, lib, compiler, flags, with_jacobian, cse)
    record = Path(f"{lib}.json")
    COMPILE_RECORDS[name] = json.loads(record.read_text()) if record.exists() else {}
    return ca.external(name, str(lib))


def _build_library(fn: ca.Function, lib: Path, compiler: str, flags: Sequence[str], with_jacobian: bool,
                   cse: bool) -> None:
    """Generate C for ``fn`` and compile it into ``lib`` (atomically)."""
    name = fn.name()
    t0 = time.perf_counter()
    if cse and fn.is_a("SXFunction"):
        fn = ca.Function(name, fn.sx_in(), fn.call(fn.sx_in()), fn.name_in(), fn.name_out(), {"cse": True})
    with tempfile.TemporaryDirectory(dir=cache_dir()) as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(fn)
        if with_jacobian:
            cg.add(fn.jacobian())
        cg.generate(tmp + os.sep)
        src = Path(tmp, f"{name}.c")
        c_bytes = src.stat().st_size
        out = Path(tmp, lib.name)
        subprocess.run(
            [compiler, *flags, "-fPIC", "-shared", str(src), "-o", str(out), "-lm"],
            check=True,
            capture_output=True,
        )
        os.replace(out, lib)  # atomic: concurrent processes never see half a file
    # the one-time cost, for the benchmarks
    Path(f"{lib}.json").write_text(json.dumps(
        {"compile_s": time.perf_counter() - t0, "flags": list(flags), "c_bytes": c_bytes}))


class BatchFunction:
    """Evaluate a one-sample CasADi function on many samples.

    Parameters
    ----------
    fn
        Function whose inputs and outputs are column vectors (or matrices, flattened column
        by column by CasADi).
    output_shapes
        For each output name, the per-sample shape to reshape the flattened vector to
        (row-major). Outputs not named keep their flat shape.
    chunk
        Largest number of samples per mapped call.

    Notes
    -----
    Inputs are numpy arrays with samples along the first axis, ``(N, n_in)``; a 1-D input of
    length ``n_in`` is broadcast to all samples. Outputs come back as ``(N, *shape)``.
    """

    def __init__(
        self,
        fn: ca.Function,
        output_shapes: dict[str, tuple[int, ...]] | None = None,
        chunk: int = 4096,
    ) -> None:
        self.fn = fn
        self.chunk = chunk
        self.names_in = list(fn.name_in())
        self.names_out = list(fn.name_out())
        self.sizes_in = [fn.numel_in(i) for i in range(fn.n_in())]
        self.sizes_out = [fn.numel_out(i) for i in range(fn.n_out())]
        for i in range(fn.n_out()):
            if fn.nnz_out(i) != fn.numel_out(i):
                raise ValueError(f"output '{fn.name_out(i)}' of {fn.name()} must be dense (casadi.densify)")
        self.output_shapes = dict(output_shapes or {})
        self._maps: dict[int, tuple] = {}

    def _buffer(self, width: int):
        """Mapped function of ``width`` samples bound to numpy memory (no DM conversion).

        CasADi stores an (n, width) matrix column by column, which is the memory layout of a
        row-major (width, n) numpy array: one row per sample.
        """
        entry = self._maps.get(width)
        if entry is None:
            f = self.fn.map(width) if width > 1 else self.fn
            buf, trigger = f.buffer()
            ins = [np.zeros((width, k)) for k in self.sizes_in]
            outs = [np.zeros((width, k)) for k in self.sizes_out]
            entry = (buf, trigger, ins, outs)
            self._maps[width] = entry
        return entry

    def __call__(self, *args: np.ndarray, outputs: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Evaluate on a batch.

        Parameters
        ----------
        *args
            One array per function input, ``(N, n_in)`` or ``(n_in,)``.
        outputs
            Names of the outputs wanted (all when None).

        Returns
        -------
        dict
            Output name -> array ``(N, *shape)``.
        """
        if len(args) != len(self.sizes_in):
            raise TypeError(f"{self.fn.name()} takes {len(self.sizes_in)} inputs, got {len(args)}")
        arrays = []
        n = 1
        for name, size, a in zip(self.names_in, self.sizes_in, args):
            a = np.asarray(a, dtype=float)
            if a.ndim == 1:
                a = a[None, :]
            if a.ndim != 2 or a.shape[1] != size:
                raise ValueError(f"input '{name}' must have shape (N, {size}), got {a.shape}")
            arrays.append(a)
            if a.shape[0] != 1:
                if n not in (1, a.shape[0]):
                    raise ValueError(f"input '{name}' has {a.shape[0]} samples, others {n}")
                n = a.shape[0]
        arrays = [a if a.shape[0] == n else np.broadcast_to(a, (n, a.shape[1])) for a in arrays]
        wanted = self.names_out if outputs is None else list(outputs)
        idx = [self.names_out.index(w) for w in wanted]
        result = {w: np.empty((n, self.sizes_out[i])) for w, i in zip(wanted, idx)}
        start = 0
        while start < n:
            m = min(self.chunk, n - start)
            # pad the last chunk to a power of two so only a few mapped functions exist
            width = m if m == self.chunk else 1 << (m - 1).bit_length()
            buf, trigger, ins, outs = self._buffer(width)
            direct = width == m and len(wanted) == len(self.names_out)
            for i, (a, block) in enumerate(zip(arrays, ins)):
                part = a[start : start + m]
                if direct and part.flags.c_contiguous:
                    buf.set_arg(i, memoryview(part))  # read the caller's rows in place
                    continue
                buf.set_arg(i, memoryview(block))
                block[:m] = part
                if width > m:
                    block[m:] = a[start + m - 1]
            if direct:
                for i, w in zip(idx, wanted):
                    buf.set_res(i, memoryview(result[w][start : start + m]))  # write in place
            else:
                for i, o in enumerate(outs):
                    buf.set_res(i, memoryview(o))
            trigger()
            if not direct:
                for w, i in zip(wanted, idx):
                    result[w][start : start + m] = outs[i][:m]
            start += m
        for w in wanted:
            shape = self.output_shapes.get(w)
            if shape is not None:
                result[w] = result[w].reshape((n, *shape))
        return result
