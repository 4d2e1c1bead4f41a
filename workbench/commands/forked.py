"""One call in a forked child process that imports its module while the command works.

``workbench compare --out`` spends a third of a second importing matplotlib and half a
second drawing two figures, after the fit it needs for them. :class:`ForkedCall` forks
at the command's start: the child imports the figure module while the parent reads the
log and fits; the parent then hands the result over a pipe (pickled) and writes the
series CSV while the child draws and saves the figures. ``python
benchmarks/bench_compare.py`` times the command.

The child never outlives the call: the parent reaps it in :meth:`ForkedCall.close`
(always reached, also when the command fails or a signal interrupts it) and ends it
with SIGTERM when it has not finished. Without ``os.fork`` (Windows), or with
``WORKBENCH_FORK=0``, the call runs in the command's own process, the same code.
"""

from __future__ import annotations

import importlib
import os
import pickle
import signal
import threading
from typing import Any, Callable

from workbench.errors import OptionError, WorkbenchError
from workbench.parallel import forked_worker_signals

#: ``WORKBENCH_FORK``: 1 (default) forks where the platform can, 0 never
FORK_VALUES = ("0", "1")


class ForkedCallError(WorkbenchError, RuntimeError):
    """The child process failed (its exception's type and message) or died."""


def fork_wanted() -> bool:
    """Whether :class:`ForkedCall` forks: ``os.fork`` exists and ``WORKBENCH_FORK`` is not 0.

    Raises
    ------
    OptionError
        ``WORKBENCH_FORK`` is set to something other than 0 or 1.
    """
    v = os.environ.get("WORKBENCH_FORK")
    if v is not None and v.strip() not in FORK_VALUES:
        raise OptionError(f"WORKBENCH_FORK = {v!r}; expected 0 or 1 (or unset)")
    return hasattr(os, "fork") and (v is None or v.strip() == "1")


def _read_all(fd: int) -> bytes:
    chunks = []
    while True:
        b = os.read(fd, 1 << 20)
        if not b:
            return b"".join(chunks)
        chunks.append(b)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


class ForkedCall:
    """Fork a child that imports ``module``, later run one call there.

    Parameters
    ----------
    module : str
        Imported in the child at once (e.g. ``"workbench.ident.plots"``).
    prepare : callable, optional
        Called in the child after the import, while it waits for the call (e.g. to draw
        a throw-away figure: matplotlib's first drawing loads the fonts).

    Notes
    -----
    Use as a context manager: ``with ForkedCall(m) as fc: ...; fc.submit(fn, *args);
    ...; fc.result()``. ``fn`` must be a module-level function, and it and ``args``
    picklable. Leaving the block without :meth:`submit` ends the child unused.
    """

    def __init__(self, module: str, prepare: Callable[[], Any] | None = None):
        self.module, self.prepare = module, prepare
        self.pid: int | None = None
        self._job: tuple | None = None
        self._to_child = self._from_child = None
        self._sender: threading.Thread | None = None
        if not fork_wanted():
            return
        r_job, w_job = os.pipe()
        r_res, w_res = os.pipe()
        pid = os.fork()
        if pid == 0:                        # the child: never returns
            os.close(w_job)
            os.close(r_res)
            self._child(r_job, w_res)
        os.close(r_job)
        os.close(w_res)
        self.pid, self._to_child, self._from_child = pid, w_job, r_res

    def _child(self, r_job: int, w_res: int) -> None:
        code = 0
        try:
            forked_worker_signals()         # the parent handles signals for both
            try:
                importlib.import_module(self.module)
                if self.prepare is not None:
                    self.prepare()
                data = _read_all(r_job)
                if not data:                # the parent went on without us
                    os._exit(0)
                fn, args = pickle.loads(data)
                out = ("returned", fn(*args))
            except BaseException as exc:   # noqa: BLE001 - reported to the parent
                out = ("raised", f"{type(exc).__name__}: {exc}")
            _write_all(w_res, pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL))
        except BaseException:              # noqa: BLE001 - nothing to tell; the exit code says it
            code = 1
        finally:
            os._exit(code)

    def submit(self, fn: Callable, *args: Any) -> None:
        """Hand ``fn(*args)`` to the child (or keep it for :meth:`result` without one)."""
        if self.pid is None:
            self._job = (fn, args)
            return
        data = pickle.dumps((fn, args), protocol=pickle.HIGHEST_PROTOCOL)
        fd, self._to_child = self._to_child, None

        def send():
            try:
                _write_all(fd, data)
            except OSError:     # the child is gone: result() says so
                pass
            finally:
                os.close(fd)

        # a thread: the pipe holds 64 kB, and the child reads only after its imports
        self._sender = threading.Thread(target=send, name="ForkedCall.submit", daemon=True)
        self._sender.start()

    def result(self) -> Any:
        """Wait for the call and return its value.

        Raises
        ------
        ForkedCallError
            The call raised in the child (its type and message), or the child died.
        """
        if self.pid is None:
            fn, args = self._job
            return fn(*args)
        data = _read_all(self._from_child)
        self._sender.join()
        os.close(self._from_child)
        self._from_child = None
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        if not data:
            raise ForkedCallError(f"the child process drawing the figures ended without a "
                                  f"result (wait status {status})")
        kind, value = pickle.loads(data)
        if kind != "returned":
            raise ForkedCallError(f"in the child process: {value}")
        return value

    def close(self) -> None:
        """End and reap the child if it is still there (idempotent)."""
        for attr in ("_to_child", "_from_child"):
            fd = getattr(self, attr)
            if fd is not None:
                os.close(fd)
                setattr(self, attr, None)
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            os.waitpid(self.pid, 0)
            self.pid = None
        if self._sender is not None:
            self._sender.join()     # the pipe's reader is gone: the write has ended
            self._sender = None

    def __enter__(self) -> "ForkedCall":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["FORK_VALUES", "ForkedCall", "ForkedCallError", "fork_wanted"]
