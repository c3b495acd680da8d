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
"""
from __future__ import annotations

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

log = logging.getLogger(__name__)

#: Flags of the compiler. -O1 runs these functions as fast as -O3 (measured
#: on the transient rollouts) and compiles in less time; no fast-math, so the
#: arithmetic stays IEEE and equal to the virtual machine's.
COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")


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
    """

    function: ca.Function
    compiled: bool
    library: Path | None
    compile_time_s: float
    reason: str = ""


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
    t0 = time.perf_counter()
    cc = compiler or find_compiler()
    if cc is None:
        log.warning("no C compiler found (set CC): %s runs in CasADi's virtual machine", fn.name())
        return CompiledFunction(fn, False, None, 0.0, "no C compiler")
    name = fn.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(fn)
    source = gen.dump()
    digest = hashlib.sha256("\n".join([source, cc, *COMPILE_FLAGS, ca.__version__]).encode()).hexdigest()[:20]
    folder = Path(cache_dir) if cache_dir is not None else default_compiled_dir()
    lib = folder / f"{name}_{digest}.so"
    fresh = False
    if not lib.exists():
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
            fresh = True
        except OSError as exc:
            log.warning("compiling %s failed (%s): it runs in CasADi's virtual machine", name, exc)
            return CompiledFunction(fn, False, None, 0.0, f"compile failed: {exc}")
    loaded = ca.external(name, str(lib))
    dt = time.perf_counter() - t0 if fresh else 0.0
    if fresh:
        log.info("compiled %s in %.1f s -> %s", name, dt, lib)
    return CompiledFunction(loaded, True, lib, dt)
