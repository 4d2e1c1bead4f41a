"""Is a causal one-step-ahead predictor (a steady-state Kalman filter on the model) an
unbiased criterion on balancing logs from coarse encoders?

The k-step-prediction criterion of ``diagnose`` estimates each window's initial state
from the window's own data, and its refit of the rod length ``a`` on coarse-encoder
balancing logs comes out low (``analyses/restart_bias.py``). The textbook remedy is the
prediction-error method with a causal predictor: a Kalman filter on the candidate model,
each output predicted from the samples before it. This script measures that criterion on
null runs of the calibration (``upright_none``, the model is the truth; 30 s at 1 kHz,
the default sample budget), with the encoders' quantisation and with white noise of the
same RMS instead (``quantise=False`` of :func:`~workbench.studies.truth.truth_run`).

The filter: the model's own sample map (:func:`workbench.ident.fitting.simulate.sample_map`,
the ``ca.Function`` of the declared plant), the output predicted, then corrected by the
constant steady-state Kalman gain of the model linearised upright
(``scipy.linalg.solve_discrete_are``); measurement noise the channels' noise levels
(:func:`~workbench.ident.data.noise.noise_level`), process noise on the two velocities of
``PROCESS_NOISE`` times each channel's noise per sample interval. The criterion
``J(f) = mean(innovation_alpha^2) / scale_alpha^2`` is evaluated with ``a`` scaled by
``f`` (the gain kept at the true model's). An unbiased criterion is lowest at ``f = 1``.

For comparison the same scan of the k-step predictions of ``diagnose``
(:func:`~workbench.ident.evidence.compare.compare`, each window's state fitted under the scanned
model) scores them by least squares, by the part beyond half an encoder step (the
resolution gate's measure, :func:`~workbench.ident.evidence.confirm.beyond_resolution`), and by the
likelihood of the measured encoder cell (interval-censored Gaussian: the prediction plus
noise of standard deviation ``s`` falls in the cell the encoder reports) for ``s`` the
white noise, q / 10 and q / 4, and by least squares on the white-noise twin. The
measurement error's table gives the gain of the measured angle on the true one: the
least-squares slope, 1 where the error is uncorrelated with the angle.

Run: ``python analyses/kalman_predictor_bias.py [--seeds 200025 200031 ...]
[--out reports/kalman-predictor-bias]``; writes ``OUT.md``.
"""

from __future__ import annotations

import argparse
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np
from scipy import linalg
from scipy.stats import norm

from workbench.files import atomic_write_text
from workbench.ident.evidence.compare import compare
from workbench.ident.evidence.confirm import beyond_resolution
from workbench.ident.fitting.model import GreyBoxModel, pendulum_model
from workbench.ident.data.noise import noise_level
from workbench.ident.fitting.problem import theta_vector
from workbench.ident.fitting.simulate import CHUNK, sample_map, state_estimate
from workbench.studies.truth import truth_pair, truth_run
from workbench.model.params import PARAM_NAMES

FACTORS = (0.9, 0.95, 1.0, 1.05, 1.1)
PROCESS_NOISE = (1e-4, 1e-3, 1e-2)
#: the four null runs of the default-budget study with the coarsest encoders (1129-1245
#: counts; 18 of its 60 have fewer than 2048)
SEEDS = (200025, 200031, 200051, 200030)


@lru_cache(maxsize=8)
def _functions(model: GreyBoxModel, dt: float):
    """The filter's step and the model's linearisation, built once per model and dt."""
    nx, ny = model.nx, model.ny
    n_p, nth = model.f.size1_in(2), model.f.size1_in(3)
    x, p, th = ca.SX.sym("x", nx), ca.SX.sym("p", n_p), ca.SX.sym("th", nth)
    w, L = ca.SX.sym("w", 1 + ny), ca.SX.sym("L", nx * ny)
    yhat = model.h(x, p, th)
    xc = x + ca.mtimes(ca.reshape(L, nx, ny), w[1:] - yhat)
    # no dead time in these models: the held input w[0] over the whole interval
    n_sub = model.substeps(dt)
    xn = sample_map(model, xc, w[0], w[0], 0, p, th, dt, n_sub)
    step = ca.Function("filter_step", [x, w, p, th, L], [xn, yhat])
    u = ca.SX.sym("u")
    lin = ca.Function("lin", [x, u, p, th],
                      [ca.jacobian(sample_map(model, x, u, u, 0, p, th, dt, n_sub), x),
                       ca.jacobian(model.h(x, p, th), x)])
    return step, lin


def gain(model, dt, p, th, noise, pn):
    """Steady-state Kalman gain (correction form) and innovation std, upright."""
    _, lin = _functions(model, dt)
    A, C = (np.asarray(m) for m in lin(np.zeros(model.nx), 0.0, p, th))
    Q = np.zeros((model.nx, model.nx))
    Q[1, 1], Q[3, 3] = (pn * noise[0] / dt) ** 2, (pn * noise[1] / dt) ** 2
    Q += 1e-12 * Q.max() * np.eye(model.nx)
    P = linalg.solve_discrete_are(A.T, C.T, Q, np.diag(noise ** 2))
    S = C @ P @ C.T + np.diag(noise ** 2)
    return P @ C.T @ np.linalg.inv(S), np.sqrt(np.diag(S))


@lru_cache(maxsize=8)
def _mapped(model: GreyBoxModel, dt: float, n: int) -> ca.Function:
    """The filter step over n samples (built once per length, not per evaluation)."""
    return _functions(model, dt)[0].mapaccum("filterN", n)


def innovations(meas, model, p, th, L):
    W = np.vstack([meas.u, meas.outputs.T])
    x = state_estimate(meas, model)[0]
    Lv = L.reshape(-1, order="F")
    out = np.empty((meas.n, model.ny))
    for i0 in range(0, meas.n, CHUNK):
        i1 = min(meas.n, i0 + CHUNK)
        acc, y = _mapped(model, meas.dt, i1 - i0)(x, W[:, i0:i1], p, th, Lv)
        x = acc[:, -1]
        out[i0:i1] = y.full().T
    return meas.outputs - out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--out", default="reports/kalman-predictor-bias")
    args = ap.parse_args(argv)
    ia = PARAM_NAMES.index("a")
    lines = ["| seed | counts | noise | process noise | J(f) - J(1), f = "
             + ", ".join(f"{f:g}" for f in FACTORS) + " | lowest at f |",
             "| --- | --- | --- | --- | --- | --- |"]
    for seed in args.seeds:
        for quant in (True, False):
            meas, model, _, s = truth_run("upright_none", seed, rates=[1000.0], min_s=30,
                                          max_s=30, max_samples=30000, quantise=quant)
            m = pendulum_model(tuple(model.effects))
            p, th = model.vector(), theta_vector(m, model)
            noise = np.array([noise_level(meas.outputs[:, i]) for i in range(m.ny)])
            for pn in PROCESS_NOISE:
                L, sc = gain(m, meas.dt, p, th, noise, pn)
                J = []
                for f in FACTORS:
                    p2 = p.copy()
                    p2[ia] *= f
                    r = innovations(meas, m, p2, th, L)
                    # the first 2 s: the filter's start
                    J.append(float(np.mean((r[2000:, 0] / sc[0]) ** 2)))
                J = np.array(J) - J[FACTORS.index(1.0)]
                lines.append(f"| {seed} | {s['counts']} | "
                             f"{'encoder grid' if quant else 'white, same RMS'} | {pn:g} | "
                             + ", ".join(f"{v:+.4f}" for v in J)
                             + f" | {FACTORS[int(np.argmin(J))]:g} |")
                print(lines[-1], flush=True)
    # the measurement error of the angle itself: the noisy log minus the clean one; its
    # gain is the least-squares slope of the measured angle on the true one (1: the
    # error is uncorrelated with the angle, as white noise is)
    grid = ["| seed | counts | noise | step q [rad] | error RMS / (q / sqrt 12) "
            "| white noise / q | angle std / q | autocorrelation at lag 1, 10, 100 "
            "| corr(error, angle) | gain of the measured angle |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for seed in args.seeds:
        for quant in (True, False):
            noisy, clean, _, _, s = truth_pair("upright_none", seed, rates=[1000.0],
                                               min_s=30, max_s=30, max_samples=30000,
                                               quantise=quant)
            e = noisy.alpha - clean.alpha
            z = e - e.mean()
            y = clean.alpha - clean.alpha.mean()
            rho = [float(z[:-lag] @ z[lag:] / (z @ z)) for lag in (1, 10, 100)]
            # the white-noise twin has no grid: both rows in units of the encoder's step
            q = s["quant_alpha"] if quant else q
            grid.append(f"| {seed} | {s['counts']} | "
                        f"{'encoder grid' if quant else 'white, same RMS'} | {q:.3g} | "
                        f"{np.sqrt(np.mean(e ** 2)) / (q / np.sqrt(12)):.3f} | "
                        f"{s['noise_alpha'] / q:.3f} | {np.std(clean.alpha) / q:.2f} | "
                        + ", ".join(f"{r:.2f}" for r in rho)
                        + f" | {float(z @ y / np.sqrt((z @ z) * (y @ y))):+.3f} | "
                        f"{1 + float(z @ y / (y @ y)):.3f} |")
            print(grid[-1], flush=True)
    # the k-step criterion's predictions scored three ways (q: the encoder's step)
    kstep = ["| seed | counts | score | " + ", ".join(f"{f:g}" for f in FACTORS)
             + " (difference to f = 1) | lowest at f |", "| --- | --- | --- | --- | --- |"]
    for seed in args.seeds:
        meas, model, _, s = truth_run("upright_none", seed, rates=[1000.0], min_s=30,
                                      max_s=30, max_samples=30000)
        q, ym = s["quant_alpha"], meas.outputs[:, 0]
        scores: dict[str, list[float]] = {}
        for f in FACTORS:
            yh = compare(meas, model.replace(a=model.plant["a"] * f)).predicted[:, 0]
            keep = np.isfinite(yh)
            r = ym[keep] - yh[keep]
            scores.setdefault("squared error / (q^2 / 12)", []).append(
                float(np.mean(r ** 2) / (q ** 2 / 12)))
            scores.setdefault("beyond half a step, squared / (q^2 / 12)", []).append(
                float(np.mean(beyond_resolution(r[:, None], [q]) ** 2) / (q ** 2 / 12)))
            for lab, sd in (("white noise", s["noise_alpha"]), ("q / 10", q / 10),
                            ("q / 4", q / 4)):
                cell = (norm.cdf((ym[keep] + q / 2 - yh[keep]) / sd)
                        - norm.cdf((ym[keep] - q / 2 - yh[keep]) / sd))
                scores.setdefault(f"cell likelihood, s = {lab}: -mean log P", []).append(
                    float(-np.mean(np.log(np.maximum(cell, 1e-300)))))
        # the white-noise twin (no cells to score): the criterion's bias without the grid
        white, _, _, _ = truth_run("upright_none", seed, rates=[1000.0], min_s=30,
                                   max_s=30, max_samples=30000, quantise=False)
        for f in FACTORS:
            yh = compare(white, model.replace(a=model.plant["a"] * f)).predicted[:, 0]
            keep = np.isfinite(yh)
            scores.setdefault("white noise of the same RMS instead: squared error / "
                              "(q^2 / 12)", []).append(
                float(np.mean((white.outputs[keep, 0] - yh[keep]) ** 2) / (q ** 2 / 12)))
        for lab, v in scores.items():
            v = np.asarray(v) - v[FACTORS.index(1.0)]
            kstep.append(f"| {seed} | {s['counts']} | {lab} | "
                         + ", ".join(f"{x:+.4g}" for x in v)
                         + f" | {FACTORS[int(np.argmin(v))]:g} |")
            print(kstep[-1], flush=True)
    text = ("# The one-step Kalman criterion on balancing null runs\n\n"
            "`python analyses/kalman_predictor_bias.py --seeds "
            + " ".join(map(str, args.seeds)) + "`\n\n" + "\n".join(lines) + "\n\n"
            "The angle's measurement error (encoder grid and white noise) on these runs:\n\n"
            + "\n".join(grid) + "\n\n"
            "The k-step predictions of `diagnose` (window states fitted under each scanned "
            "model), scored three ways:\n\n" + "\n".join(kstep) + "\n")
    out = Path(args.out + ".md")
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
