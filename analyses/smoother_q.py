"""The smoother's process-noise intensities, and where its reconstruction is poor.

Prints, for the default sensors and for the realistic ones (quantised encoder, 1e-5
white noise; :func:`workbench.studies.experiment.realistic_sensors`), the innovation
log-likelihood of the swing-up of one seed over :data:`workbench.sim.smoother.Q_GRID`
(the choice of :data:`~workbench.sim.smoother.DEFAULT_Q` uses the likelihood only; the
error against the simulated true tau_R is shown for information), and the smoothed
tau_R error split by speed: |alpha_dot| below and above ``--slow`` rad/s. That split is
the measured reason why the learned friction is worse with realistic sensors: at low
speed the encoder barely resolves the motion.

Run: ``python analyses/smoother_q.py [--seed N] [--slow W]``; writes
``reports/smoother_q.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from workbench.files import write_json
from workbench.model.params import Parameters
from workbench.sim.runs import simulate_swingup
from workbench.studies.experiment import realistic_sensors
from workbench.sim.smoother import likelihood_grid, smooth_swingup

OUT = Path(__file__).resolve().parents[1] / "reports"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--slow", type=float, default=0.3,
                    help="|alpha_dot| [rad/s] below which a sample counts as slow")
    args = ap.parse_args(argv)
    out = {"seed": args.seed, "slow_rad_s": args.slow, "sensors": {}}
    for name, prm in (("default", Parameters.default()), ("realistic", realistic_sensors())):
        sw = simulate_swingup(prm, seed=args.seed)
        rows = likelihood_grid(sw, prm)
        print(f"{name} sensors, seed {args.seed}: q_tau q_rate_alpha q_rate_x  "
              f"log-likelihood  tau_R rmse")
        for r in rows:
            print(f"  {r['q_tau']:8.3g} {r['q_rate_alpha']:8.3g} {r['q_rate_x']:8.3g} "
                  f"{r['log_likelihood']:14.1f} {r['tau_rmse']:10.4f}")
        sm = smooth_swingup(sw, prm)
        n = len(sm.time)
        err = sm.states[:, 4] - sw.record["tau_true"][:n]
        slow = np.abs(sw.states[:n, 1]) < args.slow
        split = {"slow_rmse": float(np.sqrt(np.mean(err[slow] ** 2))) if slow.any() else None,
                 "fast_rmse": float(np.sqrt(np.mean(err[~slow] ** 2))) if (~slow).any() else None,
                 "slow_fraction": float(slow.mean())}
        print(f"  smoothed tau_R rmse [rad/s^2]: |alpha_dot| < {args.slow:g} rad/s "
              f"{split['slow_rmse']:.4g} ({100 * split['slow_fraction']:.1f} % of the samples), "
              f"faster {split['fast_rmse']:.4g}")
        out["sensors"][name] = {"grid": rows, "by_speed": split}
    print(f"wrote {write_json(OUT / 'smoother_q.json', out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
