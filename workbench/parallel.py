"""Run independent tasks in this process or on Dask (``dask.distributed``).

:func:`map_tasks` applies a function to a list of tasks (each usually a chunk of runs,
so that scheduling overhead stays small) and returns the results in task order:

* ``workers=None`` and no ``scheduler``: in this process, one task after the other;
* ``workers=N``: on a local Dask cluster of N single-threaded worker processes, started
  for the call and closed after it;
* ``scheduler="tcp://host:8786"``: on an existing Dask cluster.

A task must be a pure function of its arguments (seeded inside), so the results do not
depend on where or in which order tasks run. A task that raises (or whose worker dies
after Dask's retries) does not lose the others: :class:`TaskReport` lists the finished
results and the failures with their messages, whatever the exception (a
:class:`~workbench.errors.WorkbenchError` included); the caller writes what finished and
says what failed. Dask's own log lines (a dying worker, a lost task) are kept off
stderr during the call; the report says what happened instead.
"""

from __future__ import annotations

import importlib.util
import signal
import sys
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from workbench.errors import OptionError, WorkbenchError
from threadpoolctl import threadpool_limits
from tqdm import tqdm
import contextlib
import functools
import logging


class SchedulerError(WorkbenchError, RuntimeError):
    """The Dask scheduler cannot be reached or the cluster cannot be started."""


@dataclass
class TaskReport:
    """Outcome of :func:`map_tasks`.

    Attributes
    ----------
    results : list
        Per task its result, or None when it failed.
    errors : dict of int to str
        Failed task index -> message.
    where : str
        ``"in-process"``, ``"local cluster, N workers"`` or the scheduler address.
    n_workers : int
    runtime_s : float
    retries : int
        Re-runs the scheduler made, summed over tasks: a task whose worker died and that
        was run again elsewhere (also a finished task whose result was lost with a dead
        worker), or one that raised and was retried (0 in-process; -1 when the scheduler
        could not say).
    retries_allowed : int
        Retries Dask was allowed per task after an exception; a task whose worker died
        is re-run up to ``distributed.scheduler.allowed-failures`` times.
    dashboard : str or None
        Address of the Dask dashboard of the cluster the tasks ran on (None: in-process,
        or no dashboard).
    """

    results: list[Any]
    errors: dict[int, str] = field(default_factory=dict)
    where: str = "in-process"
    n_workers: int = 1
    runtime_s: float = 0.0
    retries: int = 0
    retries_allowed: int = 0
    dashboard: str | None = None

    @property
    def ok(self) -> bool:
        return not self.errors


def forked_worker_signals() -> None:
    """Initializer of a forked worker process: the default dispositions of SIGTERM and
    SIGINT instead of the command's handlers it inherited.

    The parent handles a signal (one line, exit 130/143, its outputs removed) and ends
    its pool, which stops the workers with SIGTERM. A worker that kept the command's
    handler would raise inside its task and print a traceback while it dies; with the
    default it ends silently. SIGINT (Ctrl-C reaches the whole process group) is ignored
    in the workers: the parent's handler decides for all of them.
    """
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def check_workers(workers: int | None) -> int | None:
    """None (in-process) or an integer >= 1.

    Parameters
    ----------
    workers : int or None
        Number of local worker processes.

    Raises
    ------
    OptionError
        Not None and not an integer >= 1.
    """
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise OptionError(f"workers = {workers!r} must be an integer >= 1 (or None: in-process)")
    return workers


def check_dashboard() -> None:
    """Raise :class:`~workbench.errors.OptionError` unless bokeh (the Dask dashboard's
    web server) is installed."""
    if importlib.util.find_spec("bokeh") is None:     # its presence only: not imported
        raise OptionError("the Dask dashboard needs bokeh, which is not installed; install "
                          "the workbench with its [dask] extra: pip install -e '.[dask]'")


def _dashboard_link(client, scheduler) -> str | None:
    """The dashboard address of a client's scheduler, or None when it serves none."""
    try:
        if scheduler is not None and "dashboard" not in client.scheduler_info().get(
                "services", {}):
            return None
        return client.dashboard_link
    except Exception:   # noqa: BLE001 - no dashboard is no error
        return None


def _client(workers, scheduler, timeout, dashboard: bool = False):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:   # pragma: no cover - dask is a dependency
        raise SchedulerError(f"dask.distributed is not installed ({exc}); "
                             "pip install 'dask[distributed]'") from None
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise OptionError(f"scheduler = {scheduler!r}: expected an address such as "
                              "'tcp://host:8786'")
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                                 f"{timeout:g} s: {exc}") from None
        except ValueError as exc:     # e.g. an unknown address scheme, from Dask
            raise OptionError(f"scheduler = {scheduler!r}: {exc}; expected an address such "
                              "as 'tcp://host:8786'") from None
        try:
            # a bare scheduler accepts tasks and never runs them: wait, then say so
            client.wait_for_workers(1, timeout=timeout)
        except (OSError, TimeoutError):
            client.close()
            raise SchedulerError(f"the Dask scheduler at {scheduler!r} has no workers (waited "
                                 f"{timeout:g} s); start one with `dask worker {scheduler}`"
                                 ) from None
        return client, None
    try:
        # ":0": a free port for the dashboard (8787 may be taken by another cluster)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0" if dashboard else None,
                               silence_logs=logging.CRITICAL)
        return Client(cluster), cluster
    except Exception as exc:      # noqa: BLE001 - any start-up failure, said plainly
        raise SchedulerError(f"cannot start a local Dask cluster with {workers} worker(s): "
                             f"{exc}") from None


def map_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], workers: int | None = None,
              scheduler: str | None = None, progress: bool = False, desc: str = "tasks",
              weights: Sequence[int] | None = None, retries: int = 2,
              timeout: float = 10.0, dashboard: bool = False) -> TaskReport:
    """``[fn(t) for t in tasks]``, in this process or on Dask.

    Parameters
    ----------
    fn : callable
        A module-level function (Dask pickles it by reference).
    tasks : sequence
        Its arguments, one per task.
    workers : int, optional
        Local cluster of this many worker processes (None without ``scheduler``:
        in-process).
    scheduler : str, optional
        Address of an existing scheduler (``tcp://host:8786``); not together with
        ``workers``.
    progress : bool
        Show a tqdm progress bar (advancing by ``weights``, e.g. runs per task).
    desc : str
        Label of the progress bar.
    weights : sequence of int, optional
        Progress per task (default 1 each).
    retries : int
        Dask retries per task (a task whose worker died runs again elsewhere).
    timeout : float
        Time to wait for the scheduler [s].
    dashboard : bool
        With ``workers``: serve the local cluster's Dask dashboard (needs bokeh, the
        ``[dask]`` extra). Its address, and that of an existing scheduler's dashboard,
        is printed to stderr as the tasks start and kept in the report.

    Raises
    ------
    OptionError
        Bad ``workers`` or ``scheduler``, or both given.
    SchedulerError
        The scheduler cannot be reached, has no workers, or the local cluster cannot be
        started.
    """
    workers = check_workers(workers)
    if workers is not None and scheduler is not None:
        raise OptionError(f"workers = {workers!r} and scheduler = {scheduler!r}: give one "
                          "(workers start a local cluster; the scheduler has its own)")
    if dashboard and workers is None and scheduler is None:
        raise OptionError("dashboard = True needs workers (a local Dask cluster) or a "
                          "scheduler: in-process runs have no dashboard")
    if dashboard and workers is not None:
        check_dashboard()
    tasks = list(tasks)
    w = list(weights) if weights is not None else [1] * len(tasks)
    bar = None
    if progress:
        bar = tqdm(total=sum(w), desc=desc)
    t0 = _time.perf_counter()
    results: list[Any] = [None] * len(tasks)
    errors: dict[int, str] = {}
    try:
        if workers is None and scheduler is None:
            for i, t in enumerate(tasks):
                try:
                    results[i] = fn(t)
                except Exception as exc:   # noqa: BLE001 - kept per task, reported
                    errors[i] = f"{type(exc).__name__}: {exc}"
                if bar is not None:
                    bar.update(w[i])
            return TaskReport(results, errors, "in-process", 1, _time.perf_counter() - t0, 0, 0)
        from dask.distributed import as_completed

        with _quiet_dask():
            client, cluster = _client(workers, scheduler, timeout, dashboard)
            try:
                link = _dashboard_link(client, scheduler) if (dashboard or scheduler) else None
                if link:
                    print(f"Dask dashboard: {link}", file=sys.stderr, flush=True)
                n_w = len(client.scheduler_info().get("workers", {})) or (workers or 0)
                futs = client.map(fn, tasks, pure=False, retries=retries)
                index = {f.key: i for i, f in enumerate(futs)}
                for fut in as_completed(futs):
                    i = index[fut.key]
                    try:
                        results[i] = fut.result()
                    except Exception as exc:   # noqa: BLE001 - kept per task, reported
                        errors[i] = f"{type(exc).__name__}: {exc}"
                    if bar is not None:
                        bar.update(w[i])
                n_re = _retries_done(client, list(index), retries)
                where = scheduler if scheduler is not None else f"local cluster, {workers} workers"
                return TaskReport(results, errors, where, n_w, _time.perf_counter() - t0,
                                  n_re, retries, link)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
    finally:
        if bar is not None:
            bar.close()


_DASK_LOGGERS = ("distributed", "distributed.scheduler", "distributed.nanny",
                 "distributed.worker", "distributed.core", "distributed.client")


@contextlib.contextmanager
def _quiet_dask():
    """Dask's loggers at CRITICAL for the call: its warnings about a dying worker are
    reported in the TaskReport instead of as stderr lines."""
    loggers = [logging.getLogger(n) for n in _DASK_LOGGERS]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, lv in zip(loggers, levels):
            lg.setLevel(lv)


def _retries_done(client, keys, allowed: int) -> int:
    """Re-runs the scheduler made for ``keys`` (-1: unknown): runs again after a worker
    was lost while running the task, plus retries used after an exception."""

    def count(dask_scheduler, keys=keys, allowed=allowed):
        n, lost_max = 0, int(dask_scheduler.allowed_failures)
        for k in keys:
            ts = dask_scheduler.tasks.get(k)
            if ts is not None:
                # a task is given up after more than allowed_failures lost workers
                n += min(int(ts.suspicious), lost_max) + max(0, allowed - int(ts.retries or 0))
        return n

    try:
        return int(client.run_on_scheduler(count))
    except Exception:   # noqa: BLE001 - a scheduler that cannot run it: count unknown
        return -1


def one_blas_thread(fn: Callable) -> Callable:
    """Run ``fn`` with BLAS and LAPACK on one thread (the limit is restored after).

    The fits call LAPACK on small matrices (an SVD of a Jacobian with a few columns per
    iteration), from several threads at once in the ranking, or from forked workers in
    the studies. OpenBLAS's own threads then add nothing but contention: they spin
    while the fit threads want the cores (``python benchmarks/bench_ident.py`` times
    ``diagnose --auto``, which carries this limit). The limit is per call, so code around
    it keeps its BLAS threads.

    Parameters
    ----------
    fn : callable
        The function to wrap (its name, docstring and signature are kept).

    Returns
    -------
    callable
        ``fn`` under the limit.
    """
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper


__all__ = ["SchedulerError", "TaskReport", "check_dashboard", "check_workers",
           "forked_worker_signals", "map_tasks", "one_blas_thread"]
