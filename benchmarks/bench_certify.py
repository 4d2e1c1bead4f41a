"""Benchmark: maximal certified ranges and decay rates, re-solved vs rebuilt problems.

For the controller (A_R) and the observer (A_Ocl) with the default parameters:
the largest certified range by bisection on alpha_max (to 1e-3 rad, with the dual
bisection that proves where no common P exists) and the largest decay rate on
|alpha| <= --decay-alpha (bisection to 1e-3 1/s). Run twice in the same process:

* ``reuse``: the workbench's way, each cvxpy problem built once per shape with
  ``cp.Parameter`` data and re-solved at every bisection step;
* ``naive``: the same steps, the cvxpy problem rebuilt from constants at every step.

Prints both wall times, the ratio naive / reuse and the results of both (they must
agree). The target is reuse < 10 s on 2 cores. The one-off set-up (symbolic
derivation, JIT compilation) is timed separately and excluded from both.

Run: python benchmarks/bench_certify.py [--decay-alpha 0.5]
"""

from __future__ import annotations

import argparse
import time


def _cells(eng) -> str:
    used = max(h["cells"] for h in eng.history)
    return f"{eng.cells}" + (f", refined to {used}" if used > eng.cells else "")


def run(families, naive: bool, decay_alpha: float, kappa: float) -> tuple[float, dict]:
    from workbench.certify.engine import Engine

    out = {}
    t0 = time.perf_counter()
    for name, fam in families.items():
        eng = Engine(fam, naive=naive, kappa=kappa)  # fresh engine: no state carried over
        best, _last, limit = eng.maximal_range(0.0)
        dbest, _dl, dlimit = eng.decay_rate(decay_alpha, prove_limit=False)
        out[name] = {"alpha_max": best.alpha_max if best else float("nan"),
                     "alpha_nonexistence": limit.get("alpha_nonexistence"),
                     "limited_by": limit["limited_by"],
                     "gamma": dbest.gamma if dbest else float("nan"),
                     "frozen_bound": dlimit.get("frozen_alpha_bound"),
                     "decay_limited_by": dlimit.get("limited_by"), "solves": eng.solves,
                     "method": eng.method, "cells": _cells(eng)}
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decay-alpha", type=float, default=0.5,
                    help="range |alpha| <= X [rad] of the decay-rate bisection")
    ap.add_argument("--kappa", type=float, default=None,
                    help="bound on cond(D P D) (default: the workbench's DEFAULT_KAPPA)")
    args = ap.parse_args()

    t0 = time.perf_counter()
    from workbench.certify.family import DEFAULT_KAPPA
    from workbench.certify.family import system_family
    from workbench.model.params import Parameters

    prm = Parameters.default()
    families = {s: system_family(s, prm) for s in ("controller", "observer")}
    for fam in families.values():
        fam.evaluate([0.0, 0.1])            # JIT compile once, outside the timing
    import workbench.certify.lmi  # noqa: F401  (imports cvxpy, outside the timing)
    t_setup = time.perf_counter() - t0
    print(f"set-up (imports, derivation, affine decomposition, JIT): {t_setup:.2f} s "
          "(not timed below)")

    kappa = DEFAULT_KAPPA if args.kappa is None else args.kappa
    print(f"kappa (bound on cond(D P D)) = {kappa:g}")
    t_reuse, res = run(families, naive=False, decay_alpha=args.decay_alpha, kappa=kappa)
    t_naive, res_n = run(families, naive=True, decay_alpha=args.decay_alpha, kappa=kappa)

    for name in families:
        r, n = res[name], res_n[name]
        lim = "the design domain" if r["limited_by"] == "domain" else "the LMI"
        an = r["alpha_nonexistence"]
        proof = (f"no common P exists for |alpha| <= {an:.4f} rad (dual proof)" if an is not None
                 else "no non-existence proof below pi/2")
        print(f"{name:10s} ({r['method']}, {r['cells']} cells): certified |alpha| <= "
              f"{r['alpha_max']:.4f} rad (limited by {lim}); {proof}; "
              f"decay rate on |alpha| <= {args.decay_alpha:g}: {r['gamma']:.4f} 1/s "
              f"(limited by {r['decay_limited_by']}; frozen-alpha bound {r['frozen_bound']:.4f}); "
              f"{r['solves']} SDP solves")
        same = (abs(r["alpha_max"] - n["alpha_max"]) <= 2e-3 and abs(r["gamma"] - n["gamma"]) <= 2e-3)
        print(f"{'':10s} naive: |alpha| <= {n['alpha_max']:.4f} rad, decay rate {n['gamma']:.4f} 1/s"
              f" -> {'agrees' if same else 'DIFFERS'}")
    print(f"\nreuse (problem built once, re-solved): {t_reuse:6.2f} s   target < 10 s: "
          f"{'met' if t_reuse < 10 else 'MISSED'}")
    print(f"naive (problem rebuilt every step):    {t_naive:6.2f} s")
    print(f"ratio naive / reuse: {t_naive / t_reuse:.2f}")


if __name__ == "__main__":
    main()
