"""CasADi functions compiled to C once, cached on disk, loaded back.

CasADi evaluates an ``SX`` function in its virtual machine, one instruction
at a time. The same function can write itself out as C
(:class:`casadi.CodeGenerator`); compiled and loaded back with
:func:`casadi.external`, it runs the same arithmetic in the same order, so its
results are the virtual machine's, bit for bit (the transcendental functions
come from the same C library), only faster.

Compiling takes a few seconds, so it never happens inside a planning cycle:
:func:`compiled_function` is called when a planner is built, and a compiled
library is kept in ``$XDG_CACHE_HOME/sbmp/compiled`` (``~/.cache/sbmp/...``),
named by a hash of the generated C source, the compiler command and the
CasADi version. Anything in the function (the vehicle's and the surface's
numbers are constants in the source) changes the hash, so a cached library is
never stale. Without a C compiler, or if compiling fails, the virtual-machine
function is returned and a warning is logged: slower, same results.

A function of one dense vector in and one dense vector out also gets row
loops in C: the function on every row of a batch, serially, or shared with
helper threads that the C starts (POSIX threads), called through
:mod:`ctypes` as :class:`ColumnCaller`. The calls skip CasADi's argument
conversion and release Python's global interpreter lock. So
:meth:`ColumnCaller.start` returns while its helpers work, and the caller
goes on with numpy work of its own; the helpers never need the lock (a
Python worker thread would wait for it, and a CasADi ``Function`` call holds
it throughout).
"""
from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)

#: Flags of the compiler. -O1 runs these functions as fast as -O3 (measured
#: on the transient rollouts) and compiles in less time; no fast-math, so the
#: arithmetic stays IEEE and equal to the virtual machine's; no fused
#: multiply-adds either, so each product is rounded as in numpy. -pthread for
#: the helper threads of the row loop.
COMPILE_FLAGS = ("-O1", "-ffp-contract=off", "-fPIC", "-shared", "-pthread")


def default_compiled_dir() -> Path:
    """``$XDG_CACHE_HOME/sbmp/compiled`` (``~/.cache/sbmp/compiled`` by default)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "sbmp" / "compiled"


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set, else ``cc``, ``gcc`` or
    ``clang`` on the PATH; None if there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


#: Most helper threads one batch may start.
MAX_HELPERS = 8

#: C appended to a generated one-in, one-out function (formatted with the
#: function's name and sizes): the function on the rows [a, b) of a batch
#: (one input vector per row), serially (``<name>_columns``), or shared with
#: helper threads (``<name>_start`` ... ``<name>_finish``): the helpers take
#: chunks of rows from a shared counter, and so does the caller when it
#: finishes, then it joins them. Each thread has its own work vectors, on its
#: stack. No state outlives a batch, so nothing is left over after a fork.
_COLUMN_LOOP = """
#include <pthread.h>

typedef struct {{
  const casadi_real* in;
  casadi_real* out;
  casadi_int n, chunk;
  casadi_int next;
  int failed;
  int helpers;
  pthread_t thread[{max_helpers}];
}} {name}_job;

CASADI_SYMBOL_EXPORT int {name}_job_size(void) {{ return (int) sizeof({name}_job); }}

static int {name}_rows(const casadi_real* in, casadi_real* out, casadi_int a, casadi_int b) {{
  const casadi_real* arg[{sz_arg}] = {{0}};
  casadi_real* res[{sz_res}] = {{0}};
  casadi_int iw[{sz_iw}];
  casadi_real w[{sz_w}];
  casadi_int j;
  for (j = a; j < b; ++j) {{
    arg[0] = in + j * {n_in};
    res[0] = out + j * {n_out};
    if ({name}(arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}

CASADI_SYMBOL_EXPORT int {name}_columns(const casadi_real* in, casadi_real* out, casadi_int n) {{
  return {name}_rows(in, out, 0, n);
}}

static void {name}_drain({name}_job* job) {{
  for (;;) {{
    casadi_int a = __atomic_fetch_add(&job->next, job->chunk, __ATOMIC_RELAXED);
    casadi_int b;
    if (a >= job->n) return;
    b = a + job->chunk < job->n ? a + job->chunk : job->n;
    if ({name}_rows(job->in, job->out, a, b)) __atomic_store_n(&job->failed, 1, __ATOMIC_RELAXED);
  }}
}}

static void* {name}_helper(void* job) {{
  {name}_drain(({name}_job*) job);
  return 0;
}}

CASADI_SYMBOL_EXPORT int {name}_start({name}_job* job, const casadi_real* in, casadi_real* out,
                                     casadi_int n, casadi_int chunk, int helpers) {{
  job->in = in;
  job->out = out;
  job->n = n;
  job->chunk = chunk > 0 ? chunk : 1;
  job->next = 0;
  job->failed = 0;
  job->helpers = 0;
  if (helpers > {max_helpers}) helpers = {max_helpers};
  while (job->helpers < helpers
         && pthread_create(&job->thread[job->helpers], 0, {name}_helper, job) == 0) job->helpers++;
  return job->helpers;
}}

CASADI_SYMBOL_EXPORT int {name}_finish({name}_job* job) {{
  int k;
  {name}_drain(job);
  for (k = 0; k < job->helpers; ++k) pthread_join(job->thread[k], 0);
  job->helpers = 0;
  return job->failed;
}}
"""


def _column_loop_source(fn: ca.Function) -> str | None:
    """The C row loops of ``fn``, or None unless ``fn`` maps one dense
    vector to one dense vector."""
    if fn.n_in() != 1 or fn.n_out() != 1:
        return None
    si, so = fn.sparsity_in(0), fn.sparsity_out(0)
    if not (si.is_dense() and so.is_dense() and si.size2() == 1 and so.size2() == 1):
        return None
    return _COLUMN_LOOP.format(name=fn.name(), n_in=si.nnz(), n_out=so.nnz(), max_helpers=MAX_HELPERS,
                               sz_arg=max(1, fn.sz_arg()), sz_res=max(1, fn.sz_res()),
                               sz_iw=max(1, fn.sz_iw()), sz_w=max(1, fn.sz_w()))


_DBL = ctypes.POINTER(ctypes.c_double)


class ColumnJob:
    """One batch being evaluated by a :class:`ColumnCaller` and its helper
    threads; :meth:`finish` does the rows left and waits for the helpers."""

    def __init__(self, caller: "ColumnCaller", rows: np.ndarray, out: np.ndarray, chunk: int, helpers: int):
        self._caller, self._rows, self._out = caller, rows, out          # kept alive until finish
        self._buf = ctypes.create_string_buffer(caller._job_size)
        self.helpers = caller._start(self._buf, rows.ctypes.data_as(_DBL), out.ctypes.data_as(_DBL),
                                     rows.shape[0], chunk, helpers)
        self._done = False

    def finish(self) -> np.ndarray:
        """The output rows, once every row is done."""
        if not self._done:
            self._done = True
            if self._caller._finish(self._buf):
                raise ArithmeticError(f"{self._caller.name}: the compiled function reported an error")
        return self._out


class ColumnCaller:
    """The compiled function on every row of a batch, in C calls that release
    the global interpreter lock (see the module docstring).

    Args:
        library: the shared library.
        name: the function's name (the C symbols are ``<name>_columns``, ...).
        n_in, n_out: lengths of the input and output vectors.
    """

    def __init__(self, library: Path, name: str, n_in: int, n_out: int):
        self.n_in, self.n_out, self.name = int(n_in), int(n_out), name
        lib = ctypes.CDLL(str(library))              # CDLL: the lock is released during calls
        self._columns = getattr(lib, f"{name}_columns")
        self._columns.argtypes = [_DBL, _DBL, ctypes.c_longlong]
        self._start = getattr(lib, f"{name}_start")
        self._start.argtypes = [ctypes.c_void_p, _DBL, _DBL, ctypes.c_longlong, ctypes.c_longlong, ctypes.c_int]
        self._finish = getattr(lib, f"{name}_finish")
        self._finish.argtypes = [ctypes.c_void_p]
        self._job_size = int(getattr(lib, f"{name}_job_size")())
        self._lib = lib

    def _checked(self, rows: np.ndarray, out: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        z = np.ascontiguousarray(rows, dtype=np.float64)
        if z.ndim != 2 or z.shape[1] != self.n_in:
            raise ValueError(f"{self.name}: expected an (n, {self.n_in}) array, got shape {z.shape}")
        n = z.shape[0]
        if out is None:
            out = np.empty((n, self.n_out))
        elif out.shape != (n, self.n_out) or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(f"{self.name}: out must be a C-ordered float64 ({n}, {self.n_out}) array")
        return z, out

    def __call__(self, rows: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``rows`` (n, n_in), one input vector per row; returns (n, n_out),
        one output vector per row (into ``out`` if given), on this thread."""
        z, out = self._checked(rows, out)
        if self._columns(z.ctypes.data_as(_DBL), out.ctypes.data_as(_DBL), z.shape[0]):
            raise ArithmeticError(f"{self.name}: the compiled function reported an error")
        return out

    def start(self, rows: np.ndarray, helpers: int, chunk: int = 4, out: np.ndarray | None = None) -> ColumnJob:
        """Start ``helpers`` threads (at most :data:`MAX_HELPERS`) on the
        rows, ``chunk`` rows at a time, and return at once; the caller
        joins in at :meth:`ColumnJob.finish`. If a thread cannot be
        started, the caller does its share."""
        z, out = self._checked(rows, out)
        return ColumnJob(self, z, out, chunk, helpers)


@dataclasses.dataclass(frozen=True)
class CompiledFunction:
    """A CasADi function and how it runs.

    Attributes:
        function: the callable :class:`casadi.Function`.
        compiled: True if it is the compiled C library, False if CasADi's
            virtual machine (no compiler, or compiling failed).
        library: path of the shared library (None if not compiled).
        compile_time_s: seconds spent generating and compiling now (0 when
            the library came from the cache or was not compiled).
        reason: why it is not compiled (empty if it is).
        columns: the native column loop (:class:`ColumnCaller`; None if
            not compiled, or the function is not one dense vector in and out).
    """

    function: ca.Function
    compiled: bool
    library: Path | None
    compile_time_s: float
    reason: str = ""
    columns: ColumnCaller | None = None


@dataclasses.dataclass(frozen=True)
class CompiledLibrary:
    """A shared library compiled from C source (or why there is none).

    Attributes:
        library: path of the shared library (None if it could not be built).
        compile_time_s: seconds spent compiling now (0 when cached).
        reason: why there is no library (empty if there is).
    """

    library: Path | None
    compile_time_s: float
    reason: str = ""


def compiled_library(name: str, source: str, cache_dir: str | Path | None = None,
                     compiler: str | None = None, salt: str = "") -> CompiledLibrary:
    """C ``source`` compiled to a shared library, from the disk cache if it
    is there (named ``<name>_<hash>.so``, the hash of the source, the
    compiler, the flags and ``salt``). Compiling goes to a temporary file
    first and is moved into place atomically. Never raises for a missing or
    failing compiler: the result then has no library and says why."""
    t0 = time.perf_counter()
    cc = compiler or find_compiler()
    if cc is None:
        return CompiledLibrary(None, 0.0, "no C compiler (set CC)")
    digest = hashlib.sha256("\n".join([source, cc, *COMPILE_FLAGS, salt]).encode()).hexdigest()[:20]
    folder = Path(cache_dir) if cache_dir is not None else default_compiled_dir()
    lib = folder / f"{name}_{digest}.so"
    if lib.exists():
        return CompiledLibrary(lib, 0.0)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            src = Path(tmp) / f"{name}.c"
            src.write_text(source)
            out = Path(tmp) / lib.name
            run = subprocess.run([cc, *COMPILE_FLAGS, str(src), "-o", str(out), "-lm"],
                                 capture_output=True, text=True)
            if run.returncode != 0:
                raise OSError(run.stderr.strip()[-400:] or f"exit code {run.returncode}")
            os.replace(out, lib)                   # atomic: other processes see all or nothing
    except OSError as exc:
        return CompiledLibrary(None, 0.0, f"compile failed: {exc}")
    dt = time.perf_counter() - t0
    log.info("compiled %s in %.1f s -> %s", name, dt, lib)
    return CompiledLibrary(lib, dt)


def compiled_function(fn: ca.Function, cache_dir: str | Path | None = None,
                      compiler: str | None = None) -> CompiledFunction:
    """``fn`` compiled to C and loaded back, from the disk cache if it is there.

    Args:
        fn: an ``SX`` (or expandable) CasADi function.
        cache_dir: folder of the compiled libraries (default
            :func:`default_compiled_dir`).
        compiler: C compiler (default :func:`find_compiler`).

    Returns:
        :class:`CompiledFunction`; its ``function`` is ``fn`` itself when no
        compiler is found or compiling fails (logged as a warning).
    """
    name = fn.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(fn)
    source = gen.dump()
    loop = _column_loop_source(fn)
    if loop is not None:
        source += loop
    built = compiled_library(name, source, cache_dir=cache_dir, compiler=compiler, salt=ca.__version__)
    if built.library is None:
        log.warning("%s runs in CasADi's virtual machine (%s)", name, built.reason)
        return CompiledFunction(fn, False, None, 0.0, built.reason)
    lib, dt = built.library, built.compile_time_s
    loaded = ca.external(name, str(lib))
    columns = None
    if loop is not None:
        columns = ColumnCaller(lib, name, fn.nnz_in(0), fn.nnz_out(0))
    return CompiledFunction(loaded, True, lib, dt, columns=columns)
