"""Does a fit on the encoder's cells remove the closed-loop bias of the rod length ``a``
on balancing logs from coarse encoders?

On null runs (the model is the truth) of the calibration's ``upright_none`` kind, the
package's refit of ``a`` alone comes out low on encoders below 4096 counts
(``analyses/restart_bias.py``); the measured angle swings wider than the true one and
each prediction window's state is fitted to the window by least squares
(``analyses/kalman_predictor_bias.py``). Scoring the predictions by the cells while the
states stay least-squares ones does not remove it. This script fits ``a`` together with
every window's initial state as explicit unknowns, under one criterion for both:

``ls``
    weighted least squares, the package's criterion (its check: the value of
    :meth:`~workbench.ident.fitting.problem.FitProblem.fit`, which profiles the states out by
    projection instead, should agree closely).
``cells, s = ...``
    the angle scored by the likelihood of the cell the encoder reports (the predicted
    angle plus Gaussian noise of standard deviation ``s`` falls in it: the exact
    likelihood of a rounded noisy reading when ``s`` is the white noise; that is far
    below the step, where the likelihood is flat inside the cells and the fit does not
    move, so ``s`` is q / 40, q / 10 and q / 4, each fit started from 0.9 and 1.1 times
    the true ``a``: a criterion that pins ``a`` reaches one value from both), the carriage
    by least squares. Each angle sample's residual is the deviance residual
    ``sign(r) sqrt(2 (l(r) - l(0)))``, ``l = -log P(cell)``, so the fit stays a least
    -squares problem.

The table gives ``(value - truth) / stderr`` with the package's standard error of the
least-squares refit (one yardstick for every criterion) and the value's error in %.
A criterion without bias has its mean near 0.

Run: ``python analyses/censored_fit.py [--runs 15] [--seed 0] [--out
reports/censored-fit]``; writes ``OUT.md`` and ``OUT.json``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import norm

from workbench.files import write_study
from workbench.ident.fitting.problem import FitProblem
from workbench.studies.truth import KINDS, sensor_noise, truth_run
from workbench.model.params import PARAM_NAMES

#: encoders coarser than this are where the package's refit of ``a`` is biased
COARSE = 4096
KIND = "upright_none"
IA = PARAM_NAMES.index("a")


def deviance(r: np.ndarray, h: float, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Deviance residual of a rounded reading and its derivative in ``r``.

    Parameters
    ----------
    r : numpy.ndarray
        Reading minus prediction [rad].
    h : float
        Half the encoder's step [rad].
    s : float
        Standard deviation of the Gaussian noise before rounding [rad].

    Returns
    -------
    g, dg : numpy.ndarray
        ``sign(r) sqrt(2 (l(|r|) - l(0)))`` with ``l = -log(Phi((|r| + h) / s) -
        Phi((|r| - h) / s))``, and ``dg/dr``.
    """
    def logp(x):
        a, b = (x - h) / s, (x + h) / s
        la, lb = norm.logsf(a), norm.logsf(b)
        # log(sf(a) - sf(b)) without cancellation: b > a
        return la + np.log1p(-np.exp(lb - la)), a, b

    # a diverged prediction: far outside every cell
    ar = np.where(np.isfinite(r), np.abs(r), 1e3 * (h + s))
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        lp, a, b = logp(ar)
        # far out the two tails agree to rounding (log1p(-1)): l ~ a^2 / 2 there
        lp = np.where(np.isfinite(lp), lp, -0.5 * a ** 2 - np.log(np.maximum(a, 1.0)))
    lp0, _, _ = logp(np.zeros(1))
    dl = np.maximum(lp0[0] - lp, 0.0)
    G = np.sqrt(2.0 * dl)
    # dl/d|r| = (phi(a) - phi(b)) / (s P); far out it tends to a / s
    with np.errstate(over="ignore", invalid="ignore"):
        dldr = (np.exp(norm.logpdf(a) - lp) - np.exp(norm.logpdf(b) - lp)) / s
    dldr = np.where(np.isfinite(dldr), dldr, np.maximum(a, 0.0) / s)
    # near the cell's centre G -> sqrt(l''(0)) |r|: its derivative is that limit
    l2 = 2.0 * (np.exp(norm.logpdf(h / s) - lp0[0]) * (h / s) / s ** 2)
    small = G < 1e-8
    dG = np.where(small, np.sqrt(max(l2, 0.0)), dldr / np.where(small, 1.0, G))
    return np.where(r < 0, -1.0, 1.0) * G, dG


def cell_fit(prob: FitProblem, q: float, s: float | None, a0: float,
             max_nfev: int = 40) -> dict:
    """Fit ``a`` and every window's initial state; ``s`` None: weighted least squares."""
    prof = prob.profiled()
    starts = np.flatnonzero(prob.resets)
    nw, npf = starts.size, len(prof)
    ch = prob.channels
    w = prob._w
    free = tuple(("xr", i) for i in prof) + (("p", IA),)
    win = np.cumsum(prob.resets) - 1          # each sample's window
    n = prob.meas.n
    ya = prob.model.output_names.index("alpha")
    z0 = np.concatenate([[a0], prob.xhat[np.ix_(starts, prof)].ravel()])
    cache: dict = {}

    def run(z):
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            p = prob.p0.copy()
            p[IA] = z[0]
            xhat = prob.xhat.copy()
            xhat[np.ix_(starts, prof)] = z[1:].reshape(nw, npf)
            res = prob.sim.run(prob.x0_guess, prob.meas.u, p, prob.theta0, free=free,
                               resets=prob.resets, xhat=xhat, time=prob.meas.time)
            R = prob.meas.outputs[:, ch] - res.outputs[:, ch]
            S = res.sensitivities[:, ch, :]          # (N, nch, npf + 1)
            G = R / w[None, :]
            dG = np.ones_like(R) / w[None, :]
            if s is not None:
                j = ch.index(ya)
                G[:, j], dG[:, j] = deviance(R[:, j], q / 2, s)
            # residual = G(y - yhat): its Jacobian is -dG * dyhat/dz
            J = np.zeros((n, len(ch), 1 + nw * npf))
            J[:, :, 0] = -dG * S[:, :, npf]
            for i in range(npf):
                J[np.arange(n), :, 1 + win * npf + i] = -dG * S[:, :, i]
            cache[key] = (G.ravel(), J.reshape(n * len(ch), -1))
        return cache[key]

    sol = least_squares(lambda z: run(z)[0], z0, jac=lambda z: run(z)[1], method="trf",
                        x_scale="jac", max_nfev=max_nfev, xtol=1e-12, ftol=1e-12)
    return {"value": float(sol.x[0]), "nfev": int(sol.nfev), "converged": sol.status > 0,
            "cost": float(sol.cost)}


def run_of(seed: int):
    """The null run of the calibration's settings (200 or 500 Hz, 10-30 s, <= 5000
    samples) with this seed."""
    return truth_run(KIND, seed, None, 0, rates=[200.0, 500.0], min_s=10.0, max_s=30.0,
                     max_samples=5000)


def one(seed: int, run, criteria) -> list[dict]:
    meas, model, _, sen = run
    noise = sensor_noise(sen)
    prob = FitProblem(meas, model, weights={nm: noise[nm] for nm in ("alpha", "x")})
    true = prob.current("a")
    ref = prob.fit(["a"])
    se = float(ref.stderr[0])
    q = sen["quant_alpha"]
    rows = [{"seed": seed, "counts": sen["counts"], "rate_hz": sen["rate_hz"],
             "criterion": "package refit (states projected out)", "value": ref.values[0],
             "truth": true, "stderr": se, "converged": bool(ref.success)}]
    for lab, s, f0 in criteria(sen):
        r = cell_fit(prob, q, s, f0 * true)
        rows.append({"seed": seed, "counts": sen["counts"], "rate_hz": sen["rate_hz"],
                     "criterion": lab, "start": f0, "value": r["value"], "truth": true,
                     "stderr": se, "converged": r["converged"], "nfev": r["nfev"]})
    for r in rows:
        r["z"] = float((r["value"] - true) / se) if se > 0 else float("nan")
        r["error_percent"] = float(100 * (r["value"] / true - 1))
    return rows


#: (label, noise s in units of the step or None for least squares, start of ``a`` over
#: its truth): a criterion that pins ``a`` reaches one value from either side
CRITERIA = (("ls (states explicit)", None, 1.0),
            ("cells, s = q / 40", 1 / 40, 0.9), ("cells, s = q / 40", 1 / 40, 1.1),
            ("cells, s = q / 10", 1 / 10, 0.9), ("cells, s = q / 10", 1 / 10, 1.1),
            ("cells, s = q / 4", 1 / 4, 0.9), ("cells, s = q / 4", 1 / 4, 1.1))


def criteria(sen):
    q = sen["quant_alpha"]
    return tuple((f"{lab}, from {f0:g} x truth" if s is not None else lab,
                  None if s is None else s * q, f0) for lab, s, f0 in CRITERIA)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15,
                    help="coarse-encoder null runs (the first of the calibration's seeds)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="reports/censored-fit")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs {args.runs}; expected a positive integer")
    t0 = time.perf_counter()
    rows, i, found = [], 0, 0
    base = args.seed * 1_000_000 + KINDS.index(KIND) * 100_000
    while found < args.runs and i < 20 * args.runs:
        seed = base + i
        i += 1
        run = run_of(seed)
        if run[3]["counts"] >= COARSE:
            continue
        rs = one(seed, run, criteria)
        found += 1
        rows += rs
        print(" | ".join(f"{r['criterion']}: z {r['z']:+.2f} ({r['error_percent']:+.2f} %)"
                         for r in rs), f"[seed {seed}, {rs[0]['counts']} counts]", flush=True)
    crit = list(dict.fromkeys(r["criterion"] for r in rows))
    lines = [f"Refits of `a` on {found} coarse-encoder (< {COARSE} counts) null runs of "
             f"`{KIND}` (seed {args.seed}; {(time.perf_counter() - t0) / 60:.1f} min), z in "
             f"units of the package's least-squares standard error", "",
             "| criterion | mean z | median z | mean error % | converged |",
             "| --- | --- | --- | --- | --- |"]
    for c in crit:
        sel = [r for r in rows if r["criterion"] == c]
        z = np.array([r["z"] for r in sel])
        e = np.array([r["error_percent"] for r in sel])
        lines.append(f"| {c} | {np.mean(z):+.2f} | {np.median(z):+.2f} | {np.mean(e):+.3f} | "
                     f"{sum(r['converged'] for r in sel)} of {len(sel)} |")
    text = ("# A fit on the encoder's cells\n\n`python analyses/censored_fit.py --runs "
            f"{args.runs} --seed {args.seed}`\n\n" + "\n".join(lines) + "\n")
    write_study(args.out, text, {"settings": vars(args), "rows": rows})
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
