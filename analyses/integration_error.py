"""How far the fits' Runge-Kutta integration is from the exact solution, in units of the
sensors' noise, for a model with a clipping effect.

On a seeded calibration run (by default seed 9000: a hanging multisine at 200 Hz with a
clear acceleration limit, x measured to 1e-5 m) the truth model is simulated with
1, 2, 4, ... sub-steps per sample and with ``--reference`` sub-steps (taken as exact);
the table gives the RMS of the difference in x over x's noise (white noise and
quantisation, sqrt(s^2 + q^2/12)) and N times its square (about what an information
criterion gains by explaining it), and marks the sub-steps the model takes
(``GreyBoxModel.substeps``) and the truth simulator's (four times those).

Run: ``python analyses/integration_error.py [--kind hanging] [--seed 9000]
[--effect acceleration_limit] [--magnitude 0] [--reference 128]``; prints a table.
"""

from __future__ import annotations

import argparse

import numpy as np

from workbench.files import format_table
from workbench.ident.fitting.simulate import integration_error
from workbench.ident.fitting.model import pendulum_model
from workbench.studies.truth import truth_pair
from workbench.model.symbolic import effect_vector


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="hanging", choices=("hanging",))
    ap.add_argument("--seed", type=int, default=9000)
    ap.add_argument("--effect", default="acceleration_limit")
    ap.add_argument("--magnitude", type=int, default=0, choices=(0, 1))
    ap.add_argument("--reference", type=int, default=128)
    ap.add_argument("--substeps", type=int, nargs="+", default=[1, 2, 4, 5, 8, 10, 16, 40])
    args = ap.parse_args(argv)
    meas, _, _, truth, s = truth_pair(args.kind, args.seed, args.effect, args.magnitude,
                                      rates=(200.0, 500.0), min_s=10.0, max_s=30.0,
                                      max_samples=5000)
    m = pendulum_model(tuple(truth.effects))
    x0 = np.zeros(m.nx)
    x0[0] = np.pi - 0.1
    p, th = truth.vector(), np.array(effect_vector(truth))

    err = integration_error(m, meas.dt, x0, meas.u, p, th, args.substeps,
                            reference=args.reference)[:, 1]
    noise = float(np.hypot(s["noise_x"], s["quant_x"] / np.sqrt(12)))
    own = m.substeps(meas.dt)
    rows = []
    for n, e in zip(args.substeps, err):
        r = float(e) / noise
        rows.append({"sub-steps": str(n), "step [ms]": f"{1e3 * meas.dt / n:.3g}",
                     "x RMS / noise": f"{r:.3g}", "N r^2": f"{meas.n * r * r:.3g}",
                     "": "the fits'" if n == own else "the truth's" if n == 4 * own else ""})
    print(f"{args.kind} seed {args.seed}, {args.effect} ({'clear' if args.magnitude == 0 else 'subtle'}) "
          f"in the truth, {s['rate_hz']:g} Hz, {meas.n} samples, x noise {noise:.3g} m; "
          f"reference {args.reference} sub-steps")
    print(format_table(rows, ["sub-steps", "step [ms]", "x RMS / noise", "N r^2", ""]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
