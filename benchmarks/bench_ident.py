"""Speed of the model-versus-measurement loop on a 30 s run at 1 kHz.

Targets (issue 5, issue 27): compare < 2 s, ranking all candidates < 60 s, ``--auto`` < 60 s on
2 cores. Baseline in the same process: one scipy ``solve_ivp`` (RK45, rtol 1e-6)
simulation of the same model and input, calling the CasADi right-hand side point by
point (what a straightforward implementation would do); ratios are times over it.

Memory (issue 9: a 10-minute log at 1 kHz in at most 2 GB): ``--memory`` runs each stage
(reading the run from a CSV file, building the run, compare, ranking, ``diagnose
--auto``) in a fresh process, on the 30 s
baseline run and on the long run (``--long 600``), and prints each stage's peak resident
memory (``ru_maxrss`` of that process), the ratio long / baseline and the 2 GB target.
The long run passes the size guard (:mod:`workbench.ident.data.size`) like any other. On 2
shared cores the long run's ranking and ``--auto`` take tens of minutes each
(``--skip-auto`` leaves the latter out).

``--kind upright_observer`` (or ``upright_none``) times the same stages on a balancing
log of the same length and rate instead (:func:`workbench.studies.truth.truth_run`, a clear
rod inertia hidden, sensors drawn by the seed): its fits use the k-step predictor with
restart states and one alternation per candidate, the heavier case. The baseline stays
the open-loop simulation (a reference unit of work, the same in every run).

``diagnose --auto`` on the hanging run is timed in a new process each time, as a user
runs it: with an empty compile cache (the first run on a machine: each step function is
compiled to machine code once the VM has simulated
:data:`~workbench.ident.fitting.simulate.JIT_AFTER_SAMPLES` with it), again with the cache
that run left, and with ``WORKBENCH_JIT=0`` (CasADi's VM only; the same numbers, bit for
bit, so the ratio of the two is the compiler's gain).

The ranking fits its candidates in threads (:mod:`workbench.ident.fitting.fitpool`: two on 2
cores at this length); ``--jobs 1`` times them one after the other.

Run: ``python benchmarks/bench_ident.py [--duration 30] [--dt 0.001] [--kind hanging]
[--jobs N]``;
``python benchmarks/bench_ident.py --memory [--long 600] [--skip-auto]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from workbench.ident.evidence.compare import compare
from workbench.ident.search.diagnose import diagnose
from workbench.ident.fitting.fitpool import cores, fit_threads
from workbench.ident.data.measurements import load_measurement
from workbench.ident.fitting.model import pendulum_model
from workbench.ident.search.ranking import rank_effects
from workbench.ident.fitting.simulate import hidden_case
from workbench.model.symbolic import effect_vector


#: Peak-memory target of the long run (issue 9) [bytes].
MEMORY_TARGET = 2 * 2 ** 30
STAGES = ("run", "compare", "ranking", "auto")
#: run kinds of the speed table: the open-loop hidden case, or a balancing truth run
KINDS = ("hanging", "upright_none", "upright_observer")
#: peak RSS per row of reading a CSV file of the run (grounds LOAD_BYTES_PER_SAMPLE)
LOAD_STAGE = "load"


def _stage(stage: str, duration: float, dt: float, seed: int) -> dict:
    """Run one stage in this (fresh) process; its peak RSS and wall time."""
    t0 = time.perf_counter()
    if stage == LOAD_STAGE:
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        meas = load_measurement(_csv_path(duration, dt, seed))
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        return {"samples_run": meas.n, "time_s": time.perf_counter() - t0, "peak_rss": rss1,
                "bytes_per_row": (rss1 - rss0) / meas.n}
    meas, model, _ = hidden_case(["joint_coulomb", "input_delay"], 0, duration=duration,
                                 dt=dt, seed=seed)
    info = {"samples_run": meas.n}
    if stage == "compare":
        compare(meas, model)
    elif stage == "ranking":
        rank_effects(meas, model)
    elif stage == "auto":
        d = diagnose(meas, model, auto=True)
        info["added"] = [it["added"] for it in d.iterations[1:] if it.get("added")]
        info["size"] = d.settings["size"]["action"]
        info["samples_fitted"] = d.measurement.n
    info["time_s"] = time.perf_counter() - t0
    # ru_maxrss is in kB on Linux
    info["peak_rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return info


def _run_stage(stage: str, duration: float, dt: float, seed: int,
               env: dict | None = None) -> dict:
    out = subprocess.run([sys.executable, __file__, "--stage", stage, "--duration",
                          repr(duration), "--dt", repr(dt), "--seed", str(seed)],
                         capture_output=True, text=True, env={**os.environ, **(env or {})})
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["exit %d" % out.returncode])[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _csv_path(duration, dt, seed) -> str:
    return os.path.join(os.environ["BENCH_IDENT_TMP"], f"run-{duration:g}-{dt:g}-{seed}.csv")


def _write_csv(duration, dt, seed) -> None:
    meas, _, _ = hidden_case(["joint_coulomb", "input_delay"], 0, duration=duration, dt=dt,
                             seed=seed)
    np.savetxt(_csv_path(duration, dt, seed),
               np.column_stack([meas.time, meas.u, meas.x, meas.alpha]), delimiter=",",
               header="t,u,x,alpha", comments="", fmt="%.10g")


def memory(args) -> int:
    """Peak RSS per stage: baseline run against the long run."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        os.environ["BENCH_IDENT_TMP"] = tmp
        for d in (args.duration, args.long):
            _write_csv(d, args.dt, args.seed)
        return _memory(args)


def _memory(args) -> int:
    stages = [LOAD_STAGE] + [s for s in STAGES if not (args.skip_auto and s == "auto")]
    print(f"peak resident memory per stage, each in a fresh process (hidden joint_coulomb + "
          f"input_delay, seed {args.seed}, dt {args.dt:g} s); target for the long run "
          f"{MEMORY_TARGET / 2 ** 30:g} GB")
    print(f"\n{'stage':10s} {f'baseline {args.duration:g} s':>22s} "
          f"{f'long {args.long:g} s (samples fitted)':>36s} {'long/base':>9s} "
          f"{'<= 2 GB':>7s}")
    for st in stages:
        b = _run_stage(st, args.duration, args.dt, args.seed)
        lg = _run_stage(st, args.long, args.dt, args.seed)
        if "error" in b or "error" in lg:
            print(f"{st:10s} error: {b.get('error') or lg.get('error')}", flush=True)
            continue
        n_fit = lg.get("samples_fitted", lg["samples_run"])
        print(f"{st:10s} {b['peak_rss'] / 2 ** 20:8.0f} MB ({b['time_s']:6.1f} s) "
              f"{lg['peak_rss'] / 2 ** 20:10.0f} MB ({lg['time_s']:6.1f} s, {n_fit:7d}) "
              f"{lg['peak_rss'] / b['peak_rss']:9.2f} "
              f"{'ok' if lg['peak_rss'] <= MEMORY_TARGET else 'OVER':>7s}"
              + (f"  added {lg['added']}, size guard: {lg['size']}" if "added" in lg else "")
              + (f"  reading the CSV: {b['bytes_per_row']:.0f} / {lg['bytes_per_row']:.0f} "
                 f"bytes per row" if st == LOAD_STAGE else ""), flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-auto", action="store_true")
    ap.add_argument("--memory", action="store_true",
                    help="peak RSS per stage, baseline (--duration) against --long")
    ap.add_argument("--long", type=float, default=600.0,
                    help="length of the long run for --memory [s] (default 600)")
    ap.add_argument("--kind", choices=KINDS, default="hanging",
                    help="the run the speed table times (default: the open-loop hidden "
                         "case; --memory uses that one only)")
    ap.add_argument("--jobs", type=int, default=None,
                    help="threads of the ranking (default: as the cores and the memory "
                         "budget allow, workbench.ident.fitting.fitpool.fit_threads)")
    ap.add_argument("--stage", choices=STAGES + (LOAD_STAGE,), default=None,
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.stage:
        print(json.dumps(_stage(args.stage, args.duration, args.dt, args.seed)))
        return 0
    if args.memory:
        if args.kind != "hanging":
            ap.error(f"--kind {args.kind} with --memory; the memory table uses the "
                     f"open-loop run only (--kind hanging)")
        return memory(args)
    meas, model, truth = hidden_case(["joint_coulomb", "input_delay"], 0,
                                     duration=args.duration, dt=args.dt, seed=args.seed)
    # the baseline always simulates the open-loop run (the same unit of work per kind)
    base_meas, base_model = meas, model
    if args.kind != "hanging":
        from workbench.studies.truth import truth_run

        meas, model, _, sens = truth_run(args.kind, args.seed, "rod_inertia", 0,
                                         rates=[1 / args.dt], min_s=args.duration,
                                         max_s=args.duration,
                                         max_samples=int(round(args.duration / args.dt)) + 1)
        print(f"run: {meas.n} samples ({meas.n * args.dt:g} s at {1 / args.dt:g} Hz), "
              f"{args.kind}, hidden rod_inertia (clear), {sens['counts']} counts, seed "
              f"{args.seed}")
    else:
        print(f"run: {meas.n} samples ({args.duration:g} s at {1 / args.dt:g} Hz), hidden "
              f"joint_coulomb + input_delay, seed {args.seed}")
    # baseline: solve_ivp of the model as given
    mdl = pendulum_model(list(base_model.effects))
    f = mdl.f
    p = base_model.vector()
    th = np.array(effect_vector(base_model))
    u = base_meas.u
    t = base_meas.time - base_meas.time[0]

    def rhs(tt, X):
        k = min(int(tt / args.dt), u.size - 1)
        return np.asarray(f(X, u[k], p, th)).ravel()

    t0 = time.perf_counter()
    solve_ivp(rhs, (0, t[-1]), [np.pi - 0.2, 0, 0, 0], t_eval=t, rtol=1e-6, atol=1e-9,
              max_step=args.dt)
    base = time.perf_counter() - t0
    print(f"baseline scipy solve_ivp simulation: {base:.2f} s")
    rows = []
    t0 = time.perf_counter()
    c = compare(meas, model)
    tc = time.perf_counter() - t0
    rows.append(("compare (x0 estimated)", tc, 2.0))
    n_threads = fit_threads(args.jobs, meas.n)
    print(f"ranking threads: {n_threads} ({cores()} cores)")
    t0 = time.perf_counter()
    r = rank_effects(meas, model, n_jobs=n_threads)
    tr = time.perf_counter() - t0
    rows.append((f"ranking {len(r.candidates)} candidates", tr, 60.0))
    if not args.skip_auto and args.kind == "hanging":
        # each in a fresh process, as a user runs the command: with an empty compile
        # cache (the first run on a machine), with the cache that run left, and on
        # CasADi's VM alone (WORKBENCH_JIT=0; the same numbers, bit for bit)
        import tempfile

        with tempfile.TemporaryDirectory(prefix="bench-ident-cache-") as cache:
            for label, env in (("empty compile cache", {"WORKBENCH_CACHE": cache}),
                               ("compile cache of that run", {"WORKBENCH_CACHE": cache}),
                               ("no compiling, WORKBENCH_JIT=0",
                                {"WORKBENCH_CACHE": cache, "WORKBENCH_JIT": "0"})):
                info = _run_stage("auto", args.duration, args.dt, args.seed, env)
                if "error" in info:
                    print(f"diagnose --auto ({label}) failed: {info['error']}")
                    continue
                rows.append((f"diagnose --auto, new process, {label}", info["time_s"], 60.0))
                added = ", ".join(info["added"]) or "none"
        print(f"diagnose --auto added: {added}")
    elif not args.skip_auto:
        t0 = time.perf_counter()
        d = diagnose(meas, model, auto=True, n_jobs=n_threads)
        ta = time.perf_counter() - t0
        # a step that was tried and refused has no added effect: name its candidate
        steps = [it["added"] or (f"refit of {', '.join(it['refit'])}" if "refit" in it
                                 else f"{it['candidate']} refused")
                 for it in d.iterations[1:]]
        # issue 27: under 60 s (issue 5 asked for 3 min)
        rows.append((f"diagnose --auto ({len(steps)} steps: {', '.join(steps)})", ta, 60.0))
    print(f"\n{'task':64s} {'time [s]':>9s} {'target':>7s} {'/baseline':>10s}")
    for name, tt, target in rows:
        print(f"{name:64s} {tt:9.2f} {target:7.0f} {tt / base:10.2f}  "
              f"{'ok' if tt < target else 'SLOW'}")
    print(f"\ncompare fit: {c.fit_percent}; ranked first: {r.best.effect}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
