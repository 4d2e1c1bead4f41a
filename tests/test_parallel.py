"""workbench.parallel: clear errors for bad schedulers, failed tasks keep the others."""

from __future__ import annotations

import pytest

from workbench.errors import DomainError, OptionError
from workbench.parallel import SchedulerError, map_tasks


def _fails_on_one(t):
    if t == 1:
        raise DomainError(f"task {t} is out of range")
    return 10 * t


def _always_fails(t):
    raise DomainError(f"bad input {t}")


def test_unknown_address_scheme_is_an_option_error_naming_it():
    with pytest.raises(OptionError, match=r"scheduler = 'foo://x': unknown address scheme"):
        map_tasks(abs, [1], scheduler="foo://x", timeout=1)


def test_workers_together_with_a_scheduler_is_refused():
    with pytest.raises(OptionError, match=r"workers = 2 and scheduler = 'tcp://h:1': give one"):
        map_tasks(abs, [1], workers=2, scheduler="tcp://h:1")


def test_a_scheduler_without_workers_is_a_clear_error_not_a_hang():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        with pytest.raises(SchedulerError, match=r"has no workers \(waited 1 s\)"):
            map_tasks(abs, [1], scheduler=addr, timeout=1)


def test_a_task_failing_with_a_workbench_error_keeps_the_finished_ones():
    rep = map_tasks(_fails_on_one, [0, 1, 2])
    assert rep.results == [0, None, 20]
    assert rep.errors == {1: "DomainError: task 1 is out of range"}
    assert not rep.ok
    # every task failing: still reported, never raised (the caller says what failed)
    rep = map_tasks(_always_fails, [0, 1])
    assert rep.results == [None, None]
    assert rep.errors == {0: "DomainError: bad input 0", 1: "DomainError: bad input 1"}


DYING = """
import json, sys
import dask
from workbench.parallel import map_tasks

def die_on_one(t, log=sys.argv[1]):
    import os
    if t == 1:
        with open(log, "a") as f:
            f.write("start\\n")
        os._exit(3)
    return t + 100

if __name__ == "__main__":
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        rep = map_tasks(die_on_one, [0, 1, 2], workers=2, timeout=30, retries=0)
    print(json.dumps({"results": rep.results, "errors": rep.errors, "retries": rep.retries}))
"""


def test_a_dying_worker_is_reported_quietly_with_the_retries_that_happened(tmp_path):
    import json
    import subprocess
    import sys

    # a fresh process: Dask's log handlers write to the stderr it had at import
    script, log = tmp_path / "dying.py", tmp_path / "starts.txt"
    script.write_text(DYING)
    out = subprocess.run([sys.executable, str(script), str(log)], capture_output=True,
                         text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    rep = json.loads(out.stdout)
    assert rep["results"] == [100, None, 102]
    assert list(rep["errors"]) == ["1"] and "KilledWorker" in rep["errors"]["1"]
    starts = log.read_text().split()
    assert len(starts) == 2               # allowed-failures = 1: run once more, then given up
    # the re-run of task 1 (retries = 0 concerns exceptions only), plus any task whose
    # result was lost with the dead worker
    assert rep["retries"] >= len(starts) - 1
    assert "ERROR" not in out.stderr and "WARNING" not in out.stderr, out.stderr


def _dispositions(seed):
    import signal

    return seed, signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)


def test_forked_ablation_workers_leave_signals_to_the_parent(monkeypatch):
    # the command's handler raises in whatever runs; a worker that inherited it printed a
    # traceback when its pool was ended by SIGTERM after the parent was signalled
    import signal

    from workbench.studies import experiment

    def handler(signum, frame):      # stands in for the command's handler
        raise RuntimeError("the parent's handler")

    monkeypatch.setattr(experiment, "_ablation_seed", _dispositions)
    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        out = experiment._run_ablation_seeds(None, None, 0, 0, [1, 2, 3], jobs=2)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    assert [o[0] for o in out] == [1, 2, 3]
    assert {o[1] for o in out} == {signal.SIG_DFL}
    assert {o[2] for o in out} == {signal.SIG_IGN}


def test_one_blas_thread_limits_blas_inside_the_call_only():
    import numpy as np  # noqa: F401  (loads the BLAS whose threads are limited)
    from threadpoolctl import threadpool_info

    from workbench.parallel import one_blas_thread

    def blas_threads():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    before = blas_threads()

    @one_blas_thread
    def inside(x):
        """A docstring kept."""
        return blas_threads(), x

    seen, x = inside(3)
    assert seen == {1} and x == 3
    assert inside.__doc__ == "A docstring kept."
    assert blas_threads() == before
