"""Bias of refitted parameters on balancing runs whose model is the truth, with the
prediction windows restarted from the differentiated measurements or from the given
model's least-squares window states (:func:`workbench.ident.fitting.problem.restart_states`), and
with or without one alternation (the states fitted again under the refit's own result,
:meth:`workbench.ident.fitting.problem.FitProblem.alternate`).

On seeded null runs of the calibration (``upright_none`` and ``upright_observer`` of
:mod:`workbench.studies.truth`, sensors drawn as in ``analyses/ident_calibration.py``), each
of ``a`` and ``joint_coulomb.m_R0`` is refitted alone on the automatic k-step-prediction
horizon, the outputs weighted by the sensors' RMS error. A refit without bias has
``z = (value - truth) / stderr`` near N(0, 1): mean near 0, |z| > 1.96 in about 5 % of
runs. ``drop`` is the fall of the criterion V (the score the ranking starts from).
"grad/fd off" counts the runs where the criterion's gradient from the sensitivities (what
the fit steps along) is off its central difference by more than 1 % at the nominal
values (:meth:`~workbench.ident.fitting.problem.FitProblem.gradient_check`); "min cos" is the
smallest cosine between the two Jacobian columns.

``--white`` replaces the encoders' quantisation by white noise of the same RMS (what
the grid does, apart from the noise level); ``--window-factor F`` makes the prediction
windows F times the automatic length.

Run: ``python analyses/restart_bias.py [--runs 10] [--seed 0] [--white]
[--window-factor 1] [--out reports/restart-bias]``; writes ``OUT.md`` and ``OUT.json``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from workbench.files import write_study
from workbench.ident.fitting.problem import ALTERNATIONS, RESTART_ITERATIONS, FitProblem
from workbench.studies.truth import KINDS, sensor_noise, truth_run

KINDS_UP = ("upright_none", "upright_observer")
NAMES = ("a", "joint_coulomb.m_R0")
#: encoders coarser than this many counts per revolution are tabulated apart
COARSE = 4096


#: (restart passes, alternations): the code before restart_states, before the
#: alternation, and the default
CONFIGS = ((0, 0), (RESTART_ITERATIONS, 0), (RESTART_ITERATIONS, ALTERNATIONS))


def one(kind: str, seed: int, configs: tuple[tuple[int, int], ...], quantise: bool = True,
        window_factor: float = 1.0) -> list[dict]:
    """Refits of :data:`NAMES` on one null run, per (restart passes, alternations)."""
    meas, model, truth, s = truth_run(kind, seed, None, 0, rates=[200.0, 500.0],
                                      min_s=10.0, max_s=30.0, max_samples=5000,
                                      quantise=quantise)
    noise = sensor_noise(s)
    w = {nm: noise[nm] for nm in ("alpha", "x")}
    k = FitProblem(meas, model, weights=w, restart_iterations=0).horizon.k
    k = max(2, int(round(window_factor * k)))
    out = []
    for it, alt in configs:
        prob = FitProblem(meas, model, weights=w, horizon=k, restart_iterations=it,
                          alternations=alt)
        f0 = prob.evaluate()
        for nm in NAMES:
            g = prob.gradient_check(nm)
            f = prob.fit([nm])
            true = prob.current(nm)
            z = float((f.values[0] - true) / f.stderr[0]) if f.stderr[0] > 0 else float("nan")
            out.append({"kind": kind, "seed": seed, "counts": s["counts"],
                        "rate_hz": s["rate_hz"], "iterations": it, "alternations": alt,
                        "name": nm,
                        "truth": float(true), "value": float(f.values[0]),
                        "stderr": float(f.stderr[0]), "z": z, "drop": float(f0.V - f.V),
                        "converged": bool(f.success),
                        "grad_ratio": g["analytic"] / g["finite_difference"]
                        if g["finite_difference"] else float("nan"),
                        "grad_cosine": g["cosine"]})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="null runs per kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--white", action="store_true",
                    help="the encoders' quantisation replaced by white noise of the same RMS")
    ap.add_argument("--window-factor", type=float, default=1.0,
                    help="prediction windows this many times the automatic length")
    ap.add_argument("--out", default="reports/restart-bias")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs {args.runs}; expected a positive integer")
    if not 0.25 <= args.window_factor <= 4:
        ap.error(f"--window-factor {args.window_factor}; expected 0.25..4")
    t0 = time.perf_counter()
    rows = []
    for kind in KINDS_UP:
        ki = KINDS.index(kind)
        for i in range(args.runs):
            # the calibration's null-run seeds of this kind
            rows += one(kind, args.seed * 1_000_000 + ki * 100_000 + i, CONFIGS,
                        quantise=not args.white, window_factor=args.window_factor)
            print(f"{kind} run {i + 1}/{args.runs}", flush=True)
    lines = [f"Refits on null balancing runs (seed {args.seed}, {args.runs} runs per kind, "
             f"{(time.perf_counter() - t0) / 60:.1f} min): restart states from the "
             f"differentiated measurements (0 passes) or fitted under the model "
             f"({RESTART_ITERATIONS} passes), without or with {ALTERNATIONS} alternation "
             f"(alt); encoders below / from {COARSE} counts per revolution apart"
             + ("; quantisation replaced by white noise of the same RMS" if args.white else "")
             + (f"; windows {args.window_factor:g} times the automatic length"
                if args.window_factor != 1 else ""), "",
             "kind              encoder  quantity            passes  alt  runs  mean z   "
             "|z|>1.96  median drop  max drop  grad/fd off  min cos",
             "----------------  -------  ------------------  ------  ---  ----  -------  "
             "--------  -----------  --------  -----------  -------"]
    for kind in KINDS_UP:
        for enc, sel in ((f"< {COARSE}", lambda c: c < COARSE),
                         (f">= {COARSE}", lambda c: c >= COARSE)):
            for nm in NAMES:
                for it, alt in CONFIGS:
                    r = [x for x in rows if x["kind"] == kind and x["name"] == nm
                         and x["iterations"] == it and x["alternations"] == alt
                         and sel(x["counts"])]
                    if not r:
                        continue
                    z = np.array([x["z"] for x in r])
                    d = np.array([x["drop"] for x in r])
                    # runs whose gradient from the sensitivities is off the finite
                    # difference by more than 1 % (or of the other sign)
                    off = sum(not abs(x["grad_ratio"] - 1) <= 0.01 for x in r)
                    cos = min(x["grad_cosine"] for x in r)
                    lines.append(f"{kind:16s}  {enc:7s}  {nm:18s}  {it:6d}  {alt:3d}  "
                                 f"{len(r):4d}  "
                                 f"{np.nanmean(z):7.2f}  {int(np.sum(np.abs(z) > 1.96)):8d}  "
                                 f"{np.median(d):11.1f}  {np.max(d):8.1f}  {off:11d}  "
                                 f"{cos:7.4f}")
    txt = "\n".join(lines)
    print(txt)
    write_study(args.out, txt, {"settings": vars(args), "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
