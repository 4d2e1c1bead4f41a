"""Independent fits at once, in threads: the ranking's candidates.

CasADi (3.8, built thread-safe: ``CASADI_WITH_THREADSAFE_SYMBOLICS``) evaluates a
``ca.Function`` without holding Python's GIL, and the fits spend most of their time
there, so threads use the cores without copying the run into other processes. The
number of threads is bounded by the memory budget too (:func:`fit_threads`): two fits of a
long log at once would hold twice its sensitivities.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Any

from tqdm import tqdm

from workbench.errors import OptionError
from workbench.ident.data.size import BASE_BYTES, BYTES_PER_SAMPLE, memory_budget
from workbench.validate import is_integer

__all__ = ["cores", "fit_threads", "in_threads"]


def cores() -> int:
    """CPU cores this process may run on (its affinity; ``os.cpu_count`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def fit_threads(n_jobs: int | None, samples: int, budget: int | None = None) -> int:
    """How many fits of a run of ``samples`` samples to run at once.

    Parameters
    ----------
    n_jobs : int or None
        A positive integer: that many. None: as many as there are cores
        (:func:`cores`) and as the memory budget holds fits of this run
        (``BASE_BYTES + k * samples * BYTES_PER_SAMPLE <= budget``), at least one.
        ``BYTES_PER_SAMPLE`` is the whole ``diagnose --auto`` loop's measured cost per
        sample (it keeps every ranking); one ranking fit costs about half of it
        (:mod:`workbench.ident.data.size`), so the bound errs on the safe side.
    samples : int
        Samples of the run the fits use.
    budget : int, optional
        Memory budget [bytes] (default :func:`~workbench.ident.data.size.memory_budget`).

    Returns
    -------
    int

    Raises
    ------
    OptionError
        ``n_jobs`` neither None nor a positive integer.
    """
    if n_jobs is not None:
        if not is_integer(n_jobs) or isinstance(n_jobs, bool) or int(n_jobs) < 1:
            raise OptionError(f"n_jobs = {n_jobs!r}; expected None (as the cores and the "
                              f"memory allow) or a positive integer")
        return int(n_jobs)
    budget = memory_budget() if budget is None else int(budget)
    fit = max(1, int(samples)) * BYTES_PER_SAMPLE
    return max(1, min(cores(), (budget - BASE_BYTES) // fit))


def in_threads(jobs: Sequence[tuple[Callable[[Any], Any], Any]], n: int,
               progress: bool = False, desc: str = "candidates") -> list:
    """``[f(arg) for f, arg in jobs]``, ``n`` at a time.

    Parameters
    ----------
    jobs : sequence of (callable, argument)
    n : int
        Threads (1: in this thread, one after the other).
    progress : bool
        A tqdm bar on stderr, advanced as each job ends.
    desc : str
        The bar's label.

    Returns
    -------
    list
        The results in the order of ``jobs``, whichever ends first. An exception of a
        job is raised here once the running jobs have ended; the jobs not yet started
        are cancelled.
    """
    bar = tqdm(total=len(jobs), desc=desc, unit="fit", leave=False) if progress else None
    try:
        if n <= 1 or len(jobs) <= 1:
            out = []
            for f, a in jobs:
                if bar is not None:
                    bar.set_postfix_str(str(a))
                out.append(f(a))
                if bar is not None:
                    bar.update()
            return out
        results: list = [None] * len(jobs)
        with ThreadPoolExecutor(max_workers=min(n, len(jobs)),
                                thread_name_prefix="workbench-fit") as pool:
            futures = {pool.submit(f, a): i for i, (f, a) in enumerate(jobs)}
            try:
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    if bar is not None:
                        bar.set_postfix_str(str(jobs[futures[fut]][1]))
                        bar.update()
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
        return results
    finally:
        if bar is not None:
            bar.close()
