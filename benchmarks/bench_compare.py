"""Speed of ``workbench compare`` on a 30 s log at 1 kHz.

Target (issue 27): under 2 s for the command, as a user runs it (a fresh process: the
imports, reading the CSV, the fit of the initial state, the residual tests, the two
figures and the series CSV). The log is ``workbench simulate``'s hanging run of the
built-in rig (viscous and dry friction), compared with a model without the dry friction.

Baseline in the same process, as ``benchmarks/bench_ident.py``: one scipy ``solve_ivp``
(RK45, rtol 1e-6) simulation of the same model and input, calling the CasADi right-hand
side point by point; ratios are times over it. The command runs ``--repeat`` times
(median; its CPU time too, which a loaded machine inflates less than the wall time),
as users run it (its figures drawn in a forked child, :mod:`workbench.commands.forked`),
then as often with ``WORKBENCH_FORK=0`` (everything in one process);
the stages are then timed once in this process (after the imports).

Run: ``python benchmarks/bench_compare.py [--duration 30] [--rate 1000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

TARGET_S = 2.0


def _workbench() -> list[str]:
    script = Path(sys.executable).with_name("workbench")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "workbench"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0, help="length of the log [s]")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate [Hz]")
    ap.add_argument("--repeat", type=int, default=3, help="runs of the command (median)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)

    from workbench.files import save_figure
    from workbench.ident.evidence.check import check_model
    from workbench.ident.data.export import measurement_columns, write_series
    from workbench.ident.data.measurements import load_measurement
    from workbench.ident.fitting.model import pendulum_model
    from workbench.ident.plots import plot_check
    from workbench.studies.truth import rig_run
    from workbench.model.params import Parameters
    from workbench.model.symbolic import effect_vector

    tmp = Path(tempfile.mkdtemp(prefix="bench-compare-"))
    rig = Parameters.default().replace(quant_alpha=2 * np.pi / 10000, quant_x=1e-5,
                                       noise_std_alpha=5e-5, noise_std_x=1e-5)
    meas, info = rig_run(rig, "hanging", seed=args.seed, rate_hz=args.rate,
                         duration_s=args.duration)
    csv = write_series(tmp / "run.csv", measurement_columns(meas))
    model = Parameters.default().without_effect("joint_coulomb")
    mfile = model.save(tmp / "model.toml")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall times "
          f"grow with it; the CPU time less)")
    print(f"log: {meas.n} samples ({args.duration:g} s at {args.rate:g} Hz), hanging, the "
          f"built-in rig, seed {args.seed}; model without joint_coulomb")

    # baseline: solve_ivp of the model as given (bench_ident.py's unit of work)
    mdl = pendulum_model(list(model.effects))
    p, th, u, dt = model.vector(), np.array(effect_vector(model)), meas.u, meas.dt

    def rhs(tt, X):
        k = min(int(tt / dt), u.size - 1)
        return np.asarray(mdl.f(X, u[k], p, th)).ravel()

    t = meas.time - meas.time[0]
    t0 = time.perf_counter()
    solve_ivp(rhs, (0, t[-1]), [np.pi - 0.2, 0, 0, 0], t_eval=t, rtol=1e-6, atol=1e-9,
              max_step=dt)
    base = time.perf_counter() - t0
    print(f"baseline scipy solve_ivp simulation: {base:.2f} s")

    def command(fork: str) -> tuple[float, float]:
        runs, cpus = [], []
        for k in range(args.repeat):
            out = tmp / f"out{fork}-{k}"
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run(_workbench() + ["compare", str(csv), "--params", str(mfile),
                                           "--out", str(out)], check=True,
                           stdout=subprocess.DEVNULL, env={**os.environ, "WORKBENCH_FORK": fork})
            runs.append(time.perf_counter() - t0)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        return statistics.median(runs), statistics.median(cpus)

    # the runs alternate nothing: first all with the figure child, then all without
    cmd, cpu = command("1")
    cmd0, cpu0 = command("0")

    stages = []
    t0 = time.perf_counter()
    m2 = load_measurement(csv)
    stages.append(("read the CSV", time.perf_counter() - t0))
    t0 = time.perf_counter()
    chk = check_model(m2, Parameters.load(mfile))
    stages.append(("fit (initial state) and residual tests", time.perf_counter() - t0))
    t0 = time.perf_counter()
    (tmp / "stage").mkdir()
    for name, fig in plot_check(chk).items():      # as the command saves them
        save_figure(fig, tmp / "stage" / f"{name}.png", dpi=110, bbox_inches=None)
    stages.append(("two figures, drawn and saved", time.perf_counter() - t0))
    t0 = time.perf_counter()
    write_series(tmp / "stage" / "series.csv", chk.series())
    stages.append(("series CSV", time.perf_counter() - t0))

    print(f"\n{'task':48s} {'time [s]':>9s} {'target':>7s} {'/baseline':>10s}")
    print(f"{'workbench compare --out (fresh process, median)':48s} {cmd:9.2f} "
          f"{TARGET_S:7g} {cmd / base:10.2f}  {'ok' if cmd < TARGET_S else 'SLOW'}")
    print(f"{'  its CPU time (user + system, median)':48s} {cpu:9.2f}")
    print(f"{'  figures in the same process (WORKBENCH_FORK=0)':48s} {cmd0:9.2f} "
          f"{TARGET_S:7g} {cmd0 / base:10.2f}  {'ok' if cmd0 < TARGET_S else 'SLOW'}")
    print(f"{'  its CPU time':48s} {cpu0:9.2f}")
    for name, tt in stages:
        print(f"{'  ' + name:48s} {tt:9.2f} {'':7s} {tt / base:10.2f}")
    print(f"\nfit: {', '.join(f'{k} {v:.2f} %' for k, v in chk.comparison.fit_percent.items())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
