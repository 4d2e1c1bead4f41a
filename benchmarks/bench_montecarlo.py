"""Speed of the Monte Carlo study on Dask against the thread-based tracking_batch.

Measures, in this process, 12-s closed-loop tracking runs (observer-based compensation):

1. baseline: :func:`workbench.studies.sweep.tracking_batch` (the runs mapped over 2 threads in
   this process, friction varied), once with the default 384-coefficient GP loop form and
   once with the Monte Carlo's form (``NO_GP_FORM``, ("cheb", 2)): the ratio of the two
   is what the smaller form alone gains per step;
2. :func:`workbench.robust.montecarlo.montecarlo` with parameter uncertainty (a, T1 and
   the dry friction drawn per run, tracking only) in this process, and on a local Dask
   cluster of 1 and of 2 worker processes (wall time including the cluster's start).

Prints runs/s and, labelled, the ratios against each baseline (the one at equal GP form is
the gain of Dask and the chunked batches alone), and whether the issue's target holds
(10,000 runs in under 3 minutes on 2 cores, extrapolated from the measured rate unless
``--runs 10000``).

Run: ``python benchmarks/bench_montecarlo.py [--runs N]`` (default 1000).

``--payoff`` instead measures from which run count a local Dask cluster pays off: the
study as ``workbench montecarlo`` runs it (swing-up and tracking per run), in-process and
on a local cluster of ``--workers`` processes (2 by default; the cluster's start and
close included, as a user pays them), for each of ``--counts`` (default 16,64,256), and
prints the ratio in-process / cluster and the smallest count at which the cluster is
faster, with the load average (on a machine shared with other work the cluster gets less
than its cores and pays off later). ``docs/montecarlo.md`` quotes its output.
"""

from __future__ import annotations

import argparse
import os
import time
import tomllib

from workbench.model.params import Parameters
from workbench.robust.montecarlo import NO_GP_FORM, montecarlo
from workbench.studies.sweep import tracking_batch

UNC = """
[uncertainty]
a = {normal = 0.01}
T1 = {uniform = [0.045, 0.055]}
[uncertainty.joint_coulomb]
m_R0 = {normal = 0.002}
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--payoff", action="store_true",
                    help="measure from which run count a local cluster pays off")
    ap.add_argument("--counts", default="16,64,256", help="run counts of --payoff")
    ap.add_argument("--workers", type=int, default=2, help="cluster size of --payoff")
    args = ap.parse_args()
    if args.payoff:
        payoff([int(c) for c in args.counts.split(",")], args.workers)
        return
    n = args.runs
    nominal = Parameters.default()
    prm = Parameters.from_mapping(tomllib.loads(UNC))
    tracking_batch(nominal, 16, modes=("observer",))          # compile / load once
    tracking_batch(nominal, 16, modes=("observer",), gp_form=NO_GP_FORM)
    montecarlo(prm, runs=16, swingup=False)
    c0 = time.process_time()
    base = tracking_batch(nominal, n, modes=("observer",), n_threads=2)
    c_base = (time.process_time() - c0) / n
    r_base = n / base["runtime_s"]
    print(f"baseline tracking_batch, default GP form {base['gp_form']} (2 threads, this "
          f"process): {n} runs in {base['runtime_s']:.1f} s = {r_base:.1f} runs/s; CPU "
          f"{1e3 * c_base:.1f} ms/run")
    c0 = time.process_time()
    same = tracking_batch(nominal, n, modes=("observer",), n_threads=2, gp_form=NO_GP_FORM)
    c_same = (time.process_time() - c0) / n
    r_same = n / same["runtime_s"]
    print(f"baseline tracking_batch, Monte Carlo GP form {same['gp_form']}: {n} runs in "
          f"{same['runtime_s']:.1f} s = {r_same:.1f} runs/s; CPU {1e3 * c_same:.1f} ms/run")
    print(f"GP form alone: CPU per run {c_base / c_same:.2f} x less, wall-clock rate "
          f"{r_same / r_base:.2f} x (form {same['gp_form']} against {base['gp_form']})")
    print(f"load average before the runs: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(a loaded machine lowers every wall-clock rate)")
    rates = {}
    for label, kw in (("in-process", {}), ("1 Dask worker", {"workers": 1}),
                      ("2 Dask workers", {"workers": 2})):
        c0 = time.process_time()
        mc = montecarlo(prm, runs=n, seed=0, swingup=False, chunk=args.chunk, **kw)
        if not kw:
            c_mc = (time.process_time() - c0) / n
            print(f"montecarlo in-process CPU {1e3 * c_mc:.1f} ms/run, "
                  f"{c_base / c_mc:.2f} x less than the default-form baseline, "
                  f"{c_same / c_mc:.2f} x less at equal GP form; 2 free cores would give "
                  f"{2 / c_mc:.0f} runs/s, 10,000 runs in {10000 * c_mc / 2:.0f} s")
        sm = mc.summary
        rates[label] = sm.runs_per_s
        print(f"montecarlo {label:15s}: {sm.runs_completed} runs in {sm.runtime_s:.1f} s "
              f"= {sm.runs_per_s:.1f} runs/s, ratio to the default-form baseline "
              f"{sm.runs_per_s / r_base:.2f}, at equal GP form {sm.runs_per_s / r_same:.2f}"
              f" ({sm.tracking_success.successes} completed)")
    r2 = rates["2 Dask workers"]
    print(f"2 workers / 1 worker: {r2 / rates['1 Dask worker']:.2f}")
    t10k = 10000 / r2
    print(f"10,000 runs at {r2:.1f} runs/s on 2 workers: {t10k:.0f} s "
          f"({'meets' if t10k < 180 else 'misses'} the 180-s target"
          f"{'' if n >= 10000 else ', extrapolated'})")


def payoff(counts: list[int], workers: int) -> None:
    """In-process against a local cluster of ``workers``, per run count (swing-up and
    tracking per run, the default of ``workbench montecarlo``)."""
    prm = Parameters.from_mapping(tomllib.loads(UNC))
    montecarlo(prm, runs=2, chunk=2)                      # compile / load once
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
          f"cluster: {workers} worker processes, started and closed per study")
    print(f"{'runs':>6s} {'in-process [s]':>15s} {'cluster [s]':>12s} {'in-process / cluster':>22s}")
    first = None
    for n in counts:
        # chunks of n / (2 workers) at most 64: every worker gets work from the start
        chunk = max(1, min(64, -(-n // (2 * workers))))
        t0 = time.perf_counter()
        a = montecarlo(prm, runs=n, seed=0, chunk=chunk)
        t_in = time.perf_counter() - t0
        t0 = time.perf_counter()
        b = montecarlo(prm, runs=n, seed=0, chunk=chunk, workers=workers)
        t_cl = time.perf_counter() - t0
        assert a.runs == b.runs, "the cluster must give the in-process results"
        ratio = t_in / t_cl
        if ratio > 1 and first is None:
            first = n
        print(f"{n:6d} {t_in:15.1f} {t_cl:12.1f} {ratio:22.2f}")
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    print("the cluster pays off from " + (f"{first} runs on (the smallest count measured "
                                          "at which it is faster)" if first else
                                          f"none of the counts measured (up to {counts[-1]})"))


if __name__ == "__main__":
    main()
