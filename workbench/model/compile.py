"""Compile CasADi functions to machine code once and cache the shared library.

The closed-loop simulation evaluates one composed step function (plant, observer,
controller, GP) many thousand times; CasADi's virtual machine is about 20-50 times
slower than the generated C code. :func:`compiled` generates C code for a function,
compiles it with ``gcc -O2`` into a cache directory keyed by a hash of the code, and
loads it with :func:`casadi.external`. A second call (or a second process) with the
same function reuses the library, so the compile cost (about a second) is paid once.

Environment
-----------
``WORKBENCH_CACHE``
    Cache directory (default ``~/.cache/pendulum-workbench``; the libraries go to its
    ``casadi/`` sub-folder).
``WORKBENCH_JIT=0``
    Do not compile; return the function itself (CasADi's virtual machine).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca

_FLAGS = ("-O2", "-fPIC", "-shared", "-fno-math-errno")
_MEMO: dict[str, ca.Function] = {}
#: Libraries the cache keeps: when a new one makes more, the least recently used are
#: removed down to :data:`CACHE_KEEP` (each is 10-30 kB; the identification compiles one
#: step function per model, free set and sample interval, so a study over many logs
#: would otherwise fill the folder without bound).
CACHE_MAX_FILES = 4000
CACHE_KEEP = 3000


def cache_root() -> Path:
    """The workbench's cache folder: ``WORKBENCH_CACHE`` or ``~/.cache/pendulum-workbench``."""
    root = os.environ.get("WORKBENCH_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "pendulum-workbench")
    return Path(root)


def cache_dir() -> Path:
    """The directory holding compiled libraries (created on demand)."""
    p = cache_root() / "casadi"
    p.mkdir(parents=True, exist_ok=True)
    return p


def compiler_available() -> bool:
    """Whether compilation is requested (``WORKBENCH_JIT`` != 0) and gcc is on the PATH."""
    return os.environ.get("WORKBENCH_JIT", "1") != "0" and shutil.which("gcc") is not None


def compiled(f: ca.Function) -> ca.Function:
    """The function ``f`` as compiled machine code (same inputs, outputs and names).

    Parameters
    ----------
    f : casadi.Function
        Any CasADi function that supports code generation.

    Returns
    -------
    casadi.Function
        An external function loaded from the cached shared library, or ``f`` itself:
        silently when compilation is off (``WORKBENCH_JIT=0``) or gcc is not on the
        PATH, with a :class:`RuntimeWarning` when the cache folder cannot be created
        or compiling fails.
    """
    if not compiler_available():
        return f
    with tempfile.TemporaryDirectory(prefix="wb_cg_") as tmp:
        cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
        cg.add(f)
        src = Path(cg.generate(tmp + os.sep))
        code = src.read_bytes()
        key = hashlib.sha256(code + repr(_FLAGS).encode() + ca.__version__.encode()).hexdigest()[:20]
        if key in _MEMO:
            return _MEMO[key]
        try:
            so = cache_dir() / f"{f.name()}_{key}.so"
        except OSError as exc:  # no writable cache folder: same maths on the VM
            warnings.warn(f"cannot create the compile cache ({exc}); using CasADi's virtual "
                          "machine (slower); set WORKBENCH_CACHE to a writable folder",
                          RuntimeWarning, stacklevel=2)
            return f
        if not so.exists():
            # per process and thread: the ranking's threads may compile at once
            out_tmp = so.with_name(f".{so.name}.{os.getpid()}.{threading.get_ident()}.tmp")
            try:
                subprocess.run(["gcc", *_FLAGS, "-o", str(out_tmp), str(src), "-lm"],
                               check=True, capture_output=True, text=True)
                os.replace(out_tmp, so)   # atomic: concurrent processes never see half a file
                prune_cache(so.parent)
            except (subprocess.CalledProcessError, OSError) as exc:
                msg = getattr(exc, "stderr", "") or str(exc)
                warnings.warn(f"compiling {f.name()} failed, using CasADi's virtual machine "
                              f"(slower): {msg[:500]}", RuntimeWarning, stacklevel=2)
                if out_tmp.exists():
                    out_tmp.unlink()
                return f
        else:
            try:
                os.utime(so)   # recently used: the pruning keeps it
            except OSError:
                pass           # removed meanwhile by another process's pruning
    try:
        ext = ca.external(f.name(), str(so))
    except RuntimeError as exc:   # pruned by another process between the check and the load
        warnings.warn(f"loading {so.name} failed, using CasADi's virtual machine (slower): "
                      f"{str(exc)[:300]}", RuntimeWarning, stacklevel=2)
        return f
    _MEMO[key] = ext
    return ext


def prune_cache(folder: Path, max_files: int | None = None, keep: int | None = None) -> int:
    """Remove the least recently used libraries of ``folder`` when it holds more than
    ``max_files`` (default :data:`CACHE_MAX_FILES`), down to ``keep``
    (:data:`CACHE_KEEP`); returns how many were removed. A library that a process has
    loaded stays mapped in it after the file is gone."""
    max_files = CACHE_MAX_FILES if max_files is None else max_files
    keep = CACHE_KEEP if keep is None else keep
    libs = []
    for p in Path(folder).glob("*.so"):
        try:
            libs.append((p.stat().st_mtime, p))
        except OSError:
            continue
    if len(libs) <= max_files:
        return 0
    libs.sort()
    removed = 0
    for _, p in libs[:len(libs) - keep]:
        try:
            p.unlink()
            removed += 1
        except OSError:
            pass
    return removed


__all__ = ["CACHE_KEEP", "CACHE_MAX_FILES", "cache_dir", "cache_root", "compiled",
           "compiler_available", "prune_cache"]
