"""Speed of the model-versus-measurement loop on a 30 s run at 1 kHz.

Targets (issue 5): compare < 2 s, ranking all candidates < 60 s, ``--auto`` < 3 min on
2 cores. Baseline in the same process: one scipy ``solve_ivp`` (RK45, rtol 1e-6)
simulation of the same model and input, calling the CasADi right-hand side point by
point (what a straightforward implementation would do); ratios are times over it.

Run: ``python benchmarks/bench_ident.py [--duration 30] [--dt 0.001]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from workbench.ident.compare import compare
from workbench.ident.diagnose import diagnose
from workbench.ident.model import pendulum_model
from workbench.ident.ranking import rank_effects
from workbench.ident.simulate import hidden_case
from workbench.model.symbolic import effect_vector


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-auto", action="store_true")
    args = ap.parse_args(argv)
    meas, model, truth = hidden_case(["joint_coulomb", "input_delay"], 0,
                                     duration=args.duration, dt=args.dt, seed=args.seed)
    print(f"run: {meas.n} samples ({args.duration:g} s at {1 / args.dt:g} Hz), hidden "
          f"joint_coulomb + input_delay, seed {args.seed}")
    # baseline: solve_ivp of the model as given
    mdl = pendulum_model(list(model.effects))
    f = mdl.f
    p = model.vector()
    th = np.array(effect_vector(model))
    u = meas.u
    t = meas.time - meas.time[0]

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
    t0 = time.perf_counter()
    r = rank_effects(meas, model)
    tr = time.perf_counter() - t0
    rows.append((f"ranking {len(r.candidates)} candidates", tr, 60.0))
    if not args.skip_auto:
        t0 = time.perf_counter()
        d = diagnose(meas, model, auto=True)
        ta = time.perf_counter() - t0
        rows.append((f"diagnose --auto ({len(d.iterations) - 1} steps: "
                     f"{', '.join(it['added'] for it in d.iterations[1:])})", ta, 180.0))
    print(f"\n{'task':60s} {'time [s]':>9s} {'target':>7s} {'/baseline':>10s}")
    for name, tt, target in rows:
        print(f"{name:60s} {tt:9.2f} {target:7.0f} {tt / base:10.2f}  "
              f"{'ok' if tt < target else 'SLOW'}")
    print(f"\ncompare fit: {c.fit_percent}; ranked first: {r.best.effect}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
