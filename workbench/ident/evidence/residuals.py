"""Where the model fails: residual tests in time and in state space.

Definitions (as MATLAB ``resid`` and the team's validation notes):

- Autocorrelation of each output residual for lags 0..L (default 25), normalised so
  lag 0 is 1, with the 99 % band ``+-2.58/sqrt(N)`` of a white residual (unbiased
  normalisation, not SysIdentPy's ``1.96/sqrt(2N-1)``).
- Cross-correlation of residual and input, ``r_eu(k) = sum_t e(t) u(t-k) /
  sqrt(sum e^2 sum u^2)`` for k = -L..L, same band. A peak at positive k: the path from
  u(t-k) to y(t) is not described (dead time shows here); at negative k: feedback in
  the data.
- Noise level of each measured channel from its third differences
  (``std = 1.4826 MAD(diff3)/sqrt(20)``, :func:`scipy.stats.median_abs_deviation`; on
  quantised data ``sqrt(pi/2)`` times the mean absolute deviation, the MAD of whole steps
  being itself quantised), at least the quantisation floor ``q/sqrt(12)``
  of the smallest step in the data. The residual "leaves its noise band" where its
  moving RMS over ``window_s`` exceeds ``2.58`` noise standard deviations; those time
  windows are listed.
- The residual against alpha, alpha_dot, carriage velocity and input, in quantile bins,
  with 99 % confidence bands of the bin means (inflated by the residual's
  autocorrelation time).
- The equation error (residual acceleration) ``alpha_dd - f(X, u)[1]`` with the states
  and accelerations estimated from the measurements (Savitzky-Golay), binned against
  alpha_dot, and its jump across alpha_dot = 0 and slope (the signatures of dry and
  viscous friction).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.ident.evidence.compare import CompareResult, compare
from workbench.ident.data.filters import correlate_full
from workbench.ident.data.measurements import Measurement
# re-exported: residuals.noise_level
from workbench.ident.data.noise import noise_level  # noqa: F401
from workbench.ident.fitting.problem import FitProblem, FitResult, autocorr_time
from workbench.ident.fitting.simulate import derivatives, map_columns, shifted_input
from workbench.model.params import Parameters
from workbench.protocol import ResultProtocol

Z99 = 2.58


@dataclass
class ResidualAnalysis(ResultProtocol):
    """Numbers behind the residual figures (all JSON-ready via :meth:`to_dict`).

    Attributes
    ----------
    time : numpy.ndarray, shape (N,)
    residuals : numpy.ndarray, shape (N, n_channels)
        Measured minus model for :attr:`channels`.
    channels : list of str
    lags : numpy.ndarray, shape (L+1,)
    autocorr : dict of str to numpy.ndarray, shape (L+1,)
    xlags : numpy.ndarray, shape (2L+1,)
    xcorr : dict of str to numpy.ndarray, shape (2L+1,)
        Residual-input cross-correlation (empty when the input is not excited).
    bound99 : float
        ``2.58/sqrt(N)``.
    noise_std : dict of str to float
    windows : dict of str to list of [t_start, t_end, max moving RMS]
    binned : dict of variable to dict of channel to dict
        ``centers``, ``mean``, ``lo``, ``hi``, ``count``.
    equation_error : dict
        Binned residual acceleration against alpha_dot, ``jump`` [rad/s^2] and
        ``slope`` [1/s].
    evidence : dict of str to float
        Numbers the effect explanations quote.
    summary : dict
        Per channel: fraction of autocorrelation lags outside the band, largest
        cross-correlation and its lag, fraction of time outside the noise band.
    """

    time: np.ndarray
    residuals: np.ndarray
    channels: list[str]
    lags: np.ndarray
    autocorr: dict[str, np.ndarray]
    xlags: np.ndarray
    xcorr: dict[str, np.ndarray]
    bound99: float
    noise_std: dict[str, float]
    windows: dict[str, list]
    binned: dict[str, dict]
    equation_error: dict
    evidence: dict[str, float]
    summary: dict
    horizon: str = ""
    notes: list[str] = field(default_factory=list)

    def to_dict(self, max_windows: int = 20) -> dict:
        return {
            "horizon": self.horizon,
            "bound99": self.bound99,
            "lags": self.lags,
            "autocorr": self.autocorr,
            "xcorr_lags": self.xlags,
            "xcorr": self.xcorr,
            "noise_std": self.noise_std,
            "noise_band_definition": f"moving RMS of the residual above {Z99} noise std",
            "windows": {k: v[:max_windows] for k, v in self.windows.items()},
            "binned": self.binned,
            "equation_error": self.equation_error,
            "evidence": self.evidence,
            "summary": self.summary,
            "notes": self.notes,
        }

    def plot(self, ax: Any = None) -> Any:
        """Whiteness, input cross-correlation, the binned residual and the equation error
        (:func:`workbench.ident.plots.plot_residuals`).

        Parameters
        ----------
        ax : 2 x 2 array of matplotlib Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.ident.plots import plot_residuals

        return plot_residuals(self, ax=ax)


def correlation(e: np.ndarray, u: np.ndarray, lags: int) -> np.ndarray:
    """``sum_t e(t) u(t-k) / sqrt(sum e^2 sum u^2)`` for k = -lags..lags (means removed)."""
    e = e - e.mean()
    u = u - u.mean()
    den = np.sqrt(float(e @ e) * float(u @ u))
    if den == 0:
        return np.zeros(2 * lags + 1)
    full, lag = correlate_full(e, u)
    out = np.zeros(2 * lags + 1)       # lags beyond the run's length stay 0
    keep = np.abs(lag) <= lags
    out[lag[keep] + lags] = full[keep] / den
    return out


def _windows(t, r, sigma, window_s, dt):
    w = max(3, int(round(window_s / dt)))
    mrms = np.sqrt(np.convolve(r ** 2, np.ones(w) / w, mode="same"))
    out = mrms > Z99 * sigma
    spans = []
    if out.any():
        idx = np.flatnonzero(np.diff(np.concatenate([[0], out.astype(int), [0]])))
        for a, b in zip(idx[::2], idx[1::2]):
            spans.append([float(t[a]), float(t[b - 1]), float(mrms[a:b].max())])
    # merge gaps shorter than one window
    merged = []
    for s in spans:
        if merged and s[0] - merged[-1][1] < window_s:
            merged[-1][1] = s[1]
            merged[-1][2] = max(merged[-1][2], s[2])
        else:
            merged.append(s)
    return merged, float(out.mean())


def _binned(v, r, bins, tau):
    qs = np.quantile(v, np.linspace(0, 1, bins + 1))
    qs = np.unique(qs)
    if qs.size < 3:
        return None
    idx = np.clip(np.searchsorted(qs, v, side="right") - 1, 0, qs.size - 2)
    cen, mean, lo, hi, cnt = [], [], [], [], []
    for b in range(qs.size - 1):
        sel = idx == b
        n = int(sel.sum())
        if n < 5:
            continue
        m = float(r[sel].mean())
        se = float(r[sel].std(ddof=1)) / np.sqrt(max(1.0, n / tau))
        cen.append(float(np.median(v[sel])))
        mean.append(m)
        lo.append(m - Z99 * se)
        hi.append(m + Z99 * se)
        cnt.append(n)
    return {"centers": cen, "mean": mean, "lo": lo, "hi": hi, "count": cnt}


def residual_analysis(meas: Measurement, params: Parameters | None = None,
                      compare_result: CompareResult | None = None, problem: FitProblem | None = None,
                      fit: FitResult | None = None, lags: int = 25, bins: int = 12,
                      window_s: float = 0.1) -> ResidualAnalysis:
    """Residual tests of a model on a measured run.

    Parameters
    ----------
    meas : Measurement
    params : Parameters, optional
        The model (used when ``compare_result`` is not given).
    compare_result : CompareResult, optional
        A comparison already made (its residuals and states are used).
    problem, fit : FitProblem and FitResult, optional
        Alternatively, a fitted problem (used by :func:`~workbench.ident.diagnose`).
    lags : int
        Largest lag L of the correlation tests [samples].
    bins : int
        Number of quantile bins of the state-space plots.
    window_s : float
        Window of the moving RMS of the noise-band test [s].

    Returns
    -------
    ResidualAnalysis
    """
    if fit is None:
        if compare_result is None:
            compare_result = compare(meas, params)
        fit = compare_result.fit
        prob = problem or FitProblem(meas, params)
    else:
        prob = problem
    params = prob.params
    n = meas.n
    ch = prob.channel_names
    R = fit.residuals[:, prob.channels]
    exc = meas.excited()
    bound = Z99 / np.sqrt(n)
    L = int(min(lags, n // 4))
    ac, xc, noise, wins, summ = {}, {}, {}, {}, {}
    notes = []
    for j, nm in enumerate(ch):
        r = R[:, j]
        c = correlation(r, r, L)[L:]
        ac[nm] = c
        noise[nm] = meas.noise_std(nm)
        wins[nm], frac = _windows(meas.time, r, max(noise[nm], 1e-15), window_s, meas.dt)
        s = {"autocorr_outside_fraction": float(np.mean(np.abs(c[1:]) > bound)),
             "white": bool(np.mean(np.abs(c[1:]) > bound) <= 0.05),
             "time_outside_noise_band_fraction": frac,
             "rms": float(np.sqrt(np.mean(r ** 2))), "noise_std": noise[nm]}
        if exc["u"]:
            x = correlation(r, meas.u, L)
            xc[nm] = x
            k = int(np.argmax(np.abs(x)))
            s.update({"xcorr_peak": float(x[k]), "xcorr_peak_lag": int(k - L),
                      "xcorr_peak_lag_s": float((k - L) * meas.dt),
                      "xcorr_significant": bool(abs(x[k]) > bound),
                      "xcorr_outside_fraction_positive_lags":
                          float(np.mean(np.abs(x[L + 1:]) > bound)),
                      "xcorr_outside_fraction_negative_lags":
                          float(np.mean(np.abs(x[:L]) > bound))})
        summ[nm] = s
    if not exc["u"]:
        notes.append("input not excited (u constant): no residual-input cross-correlation")
    if not exc["x"]:
        notes.append("x is not excited (carriage at rest): only the alpha residual is tested")
    # state-space views
    Xe = prob.xhat
    tau = max(fit.tau, 1.0)
    variables = {"alpha": meas.alpha, "alpha_dot": Xe[:, 1]}
    if exc["x"] or exc["u"]:
        variables["x_dot"] = Xe[:, 3]
        variables["u"] = meas.u
    binned = {}
    for vn, v in variables.items():
        binned[vn] = {}
        for j, nm in enumerate(ch):
            b = _binned(v, R[:, j], bins, tau)
            if b is not None:
                binned[vn][nm] = b
    # equation error: measured angular acceleration minus the model's
    _, _, add = derivatives(meas.alpha, meas.dt)
    d = 0.0
    if prob.model.shift_index is not None:
        d = float(fit.theta[prob.model.shift_index])
    u_eff = shifted_input(meas.u, meas.dt, d)
    Xs = Xe.copy()
    Xs[:, :4] = Xe[:, :4]
    acc_model = map_columns(prob.model.f, n, Xs.T, u_eff[None, :], fit.p, fit.theta)[0][1]
    e_acc = add - acc_model
    ad = Xe[:, 1]
    # robust to the Savitzky-Golay edge effects: drop 1 % at both ends
    cut = max(1, n // 100)
    sl = slice(cut, n - cut)
    A = np.column_stack([np.ones(n), ad, np.sign(ad)])[sl]
    coef, *_ = np.linalg.lstsq(A, e_acc[sl], rcond=None)
    eq = {"binned_alpha_dot": _binned(ad[sl], e_acc[sl], bins, autocorr_time(e_acc[sl])),
          "jump": float(2 * coef[2]), "slope": float(coef[1]), "offset": float(coef[0]),
          "definition": "alpha_dd (Savitzky-Golay) - f(X_estimated, u)[1]; "
                        "e = c0 + slope alpha_dot + (jump/2) sign(alpha_dot)"}
    J = params.plant["m"] * params.plant["a"] ** 2
    xdd = derivatives(meas.x, meas.dt)[2]
    evidence = {"J": J, "acc_jump": eq["jump"], "acc_slope": eq["slope"],
                "mean_resid_alpha": float(np.mean(R[:, ch.index("alpha")])) if "alpha" in ch
                else float("nan"),
                "u_abs_q50": float(np.quantile(np.abs(meas.u), 0.5)),
                "u_abs_q80": float(np.quantile(np.abs(meas.u), 0.8)),
                "u_abs_q95": float(np.quantile(np.abs(meas.u), 0.95)),
                "xdd_abs_q50": float(np.quantile(np.abs(xdd), 0.5)),
                "xdd_abs_q80": float(np.quantile(np.abs(xdd), 0.8)),
                "xdd_abs_q95": float(np.quantile(np.abs(xdd), 0.95)),
                "alpha_dot_abs_max": float(np.max(np.abs(ad)))}
    if exc["u"] and "alpha" in summ:
        evidence["xcorr_peak_lag_s"] = summ["alpha"]["xcorr_peak_lag_s"]
    return ResidualAnalysis(time=meas.time, residuals=R, channels=ch,
                            lags=np.arange(L + 1), autocorr=ac, xlags=np.arange(-L, L + 1),
                            xcorr=xc, bound99=float(bound), noise_std=noise, windows=wins,
                            binned=binned, equation_error=eq, evidence=evidence, summary=summ,
                            horizon=prob.horizon.describe(meas.dt), notes=notes)


__all__ = ["ResidualAnalysis", "Z99", "correlation", "noise_level", "residual_analysis"]
