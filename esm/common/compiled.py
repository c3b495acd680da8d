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
never stale. Beside each library a ``.sha256`` file holds the hash of its
bytes; a library that does not match it (damaged, truncated, or without the
file) is compiled again, with a warning, before anything loads it. Without a
C compiler, or if compiling fails, the virtual-machine function is returned
and a warning is logged: slower, same results.

A function of one dense vector in and one dense vector out also gets row
loops in C: the function on every row of a batch, serially, or shared with
helper threads kept by the C (POSIX threads, :class:`RowPool`), called
through :mod:`ctypes` as :class:`ColumnCaller`. The calls skip CasADi's
argument conversion and release Python's global interpreter lock. So
:meth:`RowPool.start` returns while the helpers work, and the caller goes
on with numpy work of its own; the helpers never need the lock (a Python
worker thread would wait for it, and a CasADi ``Function`` call holds it
throughout).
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
import threading
import time
import weakref
from pathlib import Path

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)

#: Flags of the compiler. -O1 runs these functions as fast as -O3 (measured
#: on the transient rollouts) and compiles in less time; no fast-math, so the
#: arithmetic stays IEEE and equal to the virtual machine's; no fused
#: multiply-adds either, so each product is rounded as in numpy (-O2, -O3,
#: -fno-plt and -march=native were measured within 6 % of -O1). -pthread for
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


#: Most helper threads of one pool.
MAX_HELPERS = 8

#: C appended to a generated one-in, one-out function (formatted with the
#: function's name and sizes): the function on the rows [a, b) of a batch
#: (one input vector per row), serially (``<name>_columns``), or shared with
#: the helper threads of a pool (``<name>_pool_open``, ``_post``, ``_finish``,
#: ``_close``). The helpers wait on a condition variable; a posted batch
#: wakes them, and they take chunks of rows from a shared counter, as does
#: the caller when it finishes the batch. ``finish`` returns once no helper
#: is inside the batch any more, so its memory may then go. Each thread has
#: its own work vectors, on its stack.
_COLUMN_LOOP = """
#include <pthread.h>

typedef struct {{
  const casadi_real* in;
  casadi_real* out;
  casadi_int n, chunk;
  casadi_int next;
  int failed;
}} {name}_job;

typedef struct {{
  pthread_mutex_t mx;
  pthread_cond_t wake, idle;
  {name}_job* job;
  int stop, busy, threads;
  pthread_t thread[{max_helpers}];
}} {name}_pool;

CASADI_SYMBOL_EXPORT int {name}_job_size(void) {{ return (int) sizeof({name}_job); }}
CASADI_SYMBOL_EXPORT int {name}_pool_size(void) {{ return (int) sizeof({name}_pool); }}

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

static void* {name}_helper(void* arg) {{
  {name}_pool* pool = ({name}_pool*) arg;
  pthread_mutex_lock(&pool->mx);
  while (!pool->stop) {{
    {name}_job* job = pool->job;
    if (job != 0 && __atomic_load_n(&job->next, __ATOMIC_RELAXED) < job->n) {{
      pool->busy++;
      pthread_mutex_unlock(&pool->mx);
      {name}_drain(job);
      pthread_mutex_lock(&pool->mx);
      if (--pool->busy == 0) pthread_cond_broadcast(&pool->idle);
    }} else {{
      pthread_cond_wait(&pool->wake, &pool->mx);
    }}
  }}
  pthread_mutex_unlock(&pool->mx);
  return 0;
}}

CASADI_SYMBOL_EXPORT int {name}_pool_open({name}_pool* pool, int threads) {{
  pthread_mutex_init(&pool->mx, 0);
  pthread_cond_init(&pool->wake, 0);
  pthread_cond_init(&pool->idle, 0);
  pool->job = 0;
  pool->stop = 0;
  pool->busy = 0;
  pool->threads = 0;
  if (threads > {max_helpers}) threads = {max_helpers};
  while (pool->threads < threads
         && pthread_create(&pool->thread[pool->threads], 0, {name}_helper, pool) == 0) pool->threads++;
  return pool->threads;
}}

CASADI_SYMBOL_EXPORT void {name}_pool_close({name}_pool* pool) {{
  int k;
  pthread_mutex_lock(&pool->mx);
  pool->stop = 1;
  pthread_cond_broadcast(&pool->wake);
  pthread_mutex_unlock(&pool->mx);
  for (k = 0; k < pool->threads; ++k) pthread_join(pool->thread[k], 0);
  pthread_cond_destroy(&pool->idle);
  pthread_cond_destroy(&pool->wake);
  pthread_mutex_destroy(&pool->mx);
}}

CASADI_SYMBOL_EXPORT void {name}_post({name}_pool* pool, {name}_job* job, const casadi_real* in,
                                     casadi_real* out, casadi_int n, casadi_int chunk) {{
  job->in = in;
  job->out = out;
  job->n = n;
  job->chunk = chunk > 0 ? chunk : 1;
  job->next = 0;
  job->failed = 0;
  pthread_mutex_lock(&pool->mx);
  pool->job = job;
  pthread_cond_broadcast(&pool->wake);
  pthread_mutex_unlock(&pool->mx);
}}

CASADI_SYMBOL_EXPORT int {name}_finish({name}_pool* pool, {name}_job* job) {{
  {name}_drain(job);
  pthread_mutex_lock(&pool->mx);
  if (pool->job == job) pool->job = 0;
  while (pool->busy > 0) pthread_cond_wait(&pool->idle, &pool->mx);
  pthread_mutex_unlock(&pool->mx);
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


def _close_pool(close, buf, pid: int) -> None:
    """Stop and join a pool's helpers (not in a forked child: its helpers
    were not forked with it)."""
    if os.getpid() == pid:
        close(buf)


class RowPool:
    """Helper threads for the batches of one :class:`ColumnCaller` (started
    now, stopped when the pool is collected or at exit). One batch at a
    time: :meth:`start` waits for the previous batch to finish.

    Args:
        caller: the compiled function.
        threads: helper threads (at most :data:`MAX_HELPERS`; fewer if the
            system refuses one).
    """

    def __init__(self, caller: "ColumnCaller", threads: int):
        self._caller = caller
        self._buf = ctypes.create_string_buffer(caller._pool_size)
        self._pid = os.getpid()
        self.threads = int(caller._pool_open(self._buf, int(threads)))
        self._lock = threading.Lock()
        weakref.finalize(self, _close_pool, caller._pool_close, self._buf, self._pid)

    def start(self, rows: np.ndarray, chunk: int = 4, out: np.ndarray | None = None) -> "ColumnJob":
        """Post a batch to the helpers and return at once; the caller joins
        in at :meth:`ColumnJob.finish`. In a forked child (whose helpers
        were not forked with it) the batch is done at finish, by the caller
        alone."""
        z, out = self._caller._checked(rows, out)
        return ColumnJob(self, z, out, chunk)


class ColumnJob:
    """One batch on a :class:`RowPool`; :meth:`finish` does the rows left
    and waits for the helpers."""

    def __init__(self, pool: RowPool, rows: np.ndarray, out: np.ndarray, chunk: int):
        self._pool, self._rows, self._out = pool, rows, out          # kept alive until finish
        caller = pool._caller
        self._local = os.getpid() != pool._pid
        self._done = False
        if not self._local:
            pool._lock.acquire()
            self._job = ctypes.create_string_buffer(caller._job_size)
            caller._post(pool._buf, self._job, rows.ctypes.data, out.ctypes.data,
                         rows.shape[0], chunk)

    def finish(self) -> np.ndarray:
        """The output rows, once every row is done."""
        if self._done:
            return self._out
        self._done = True
        caller = self._pool._caller
        if self._local:
            return caller(self._rows, self._out)
        try:
            failed = caller._finish(self._pool._buf, self._job)
        finally:
            self._pool._lock.release()
        if failed:
            raise ArithmeticError(f"{caller.name}: the compiled function reported an error")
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
        vp = ctypes.c_void_p
        self._columns = getattr(lib, f"{name}_columns")
        self._columns.argtypes = [vp, vp, ctypes.c_longlong]          # addresses of float64 arrays
        self._pool_open = getattr(lib, f"{name}_pool_open")
        self._pool_open.argtypes = [vp, ctypes.c_int]
        self._pool_close = getattr(lib, f"{name}_pool_close")
        self._pool_close.argtypes = [vp]
        self._pool_close.restype = None
        self._post = getattr(lib, f"{name}_post")
        self._post.argtypes = [vp, vp, vp, vp, ctypes.c_longlong, ctypes.c_longlong]
        self._post.restype = None
        self._finish = getattr(lib, f"{name}_finish")
        self._finish.argtypes = [vp, vp]
        self._job_size = int(getattr(lib, f"{name}_job_size")())
        self._pool_size = int(getattr(lib, f"{name}_pool_size")())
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
        if self._columns(z.ctypes.data, out.ctypes.data, z.shape[0]):
            raise ArithmeticError(f"{self.name}: the compiled function reported an error")
        return out

    def pool(self, threads: int) -> RowPool:
        """A :class:`RowPool` of ``threads`` helper threads for this function."""
        return RowPool(self, threads)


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
        problem = _library_problem(lib)
        if problem is None:
            return CompiledLibrary(lib, 0.0)
        log.warning("cached library %s %s; compiling it again", lib, problem)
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
            stamp = Path(tmp) / (lib.name + ".sha256")
            stamp.write_text(_file_sha256(out) + "\n")
            os.replace(out, lib)                   # atomic: other processes see all or nothing
            os.replace(stamp, _stamp_path(lib))
    except OSError as exc:
        return CompiledLibrary(None, 0.0, f"compile failed: {exc}")
    dt = time.perf_counter() - t0
    log.info("compiled %s in %.1f s -> %s", name, dt, lib)
    return CompiledLibrary(lib, dt)


def _stamp_path(lib: Path) -> Path:
    """The file beside a cached library that holds the SHA-256 of its bytes."""
    return lib.with_name(lib.name + ".sha256")


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _library_problem(lib: Path) -> str | None:
    """Why a cached library cannot be trusted (None if it matches its
    ``.sha256`` file)."""
    try:
        stored = _stamp_path(lib).read_text().strip()
    except OSError:
        return "has no .sha256 file"
    try:
        actual = _file_sha256(lib)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    return None if actual == stored else "does not match its .sha256 file (damaged or truncated)"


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
