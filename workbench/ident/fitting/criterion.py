"""The criterion of a fit: weighted residuals, their projection, scores and covariance.

Each fitted channel's residual is divided by its weight; with a k-step-prediction
horizon each window's residual and Jacobian are projected onto the complement of the
window's sensitivity to its initial state (variable projection, :meth:`Criterion._weighted`).
:meth:`Criterion.score` gives ``V = sum_c N ln sigma_c^2``, the BIC and the BIC on the
effective sample size ``N / tau`` (:func:`autocorr_time`); :meth:`Criterion._block_meat`
the middle of the block-sandwich covariance. :func:`fit_percent` and :func:`nrmse` are
MATLAB's fit measures. :class:`~workbench.ident.fitting.problem.FitProblem` has
:class:`Criterion` as a base.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from workbench.ident.data.filters import correlate_full

TAU_LAGS = 25


def fit_percent(y: ArrayLike, yhat: ArrayLike) -> float:
    """MATLAB ``compare`` fit: ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` [%]."""
    y = np.asarray(y, float)
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - np.asarray(yhat, float)) / den))


def nrmse(y: ArrayLike, yhat: ArrayLike) -> float:
    """NRMSE as current MATLAB ``goodnessOfFit``: ``||y - yhat|| / ||y - mean(y)||``
    (0 is perfect; the fit percent is 100 (1 - NRMSE))."""
    y = np.asarray(y, float)
    den = np.linalg.norm(y - y.mean())
    return float(np.linalg.norm(y - np.asarray(yhat, float)) / den) if den > 0 else float("nan")


def autocorr_time(r: np.ndarray, lags: int = TAU_LAGS) -> float:
    """Integrated autocorrelation time ``1 + 2 sum_{k=1}^{lags} rho_k`` (>= 1)."""
    r = np.asarray(r, float) - np.mean(r)
    n = r.size
    c0 = float(r @ r)
    if c0 == 0 or n <= lags + 1:
        return 1.0
    full, lag = correlate_full(r, r)
    rho = full[(lag >= 1) & (lag <= lags)] / c0
    return float(max(1.0, 1.0 + 2.0 * rho.sum()))



class Criterion:
    """The weighted residuals and scores of a fitting problem (a base of
    :class:`~workbench.ident.fitting.problem.FitProblem`, which sets ``meas``,
    ``channels``, ``channel_names``, ``_w``, ``mask``, ``horizon``, ``resets`` and
    ``carriage_fixed``)."""

    def profiled(self) -> tuple[int, ...]:
        """States estimated afresh in every prediction window (none in simulation)."""
        if self.horizon.kind != "prediction":
            return ()
        return (0, 1) if self.carriage_fixed else (0, 1, 2, 3)

    def n_windows(self) -> int:
        return 0 if self.resets is None else int(np.ceil(self.meas.n / self.horizon.k))

    def raw_residuals(self, outputs: np.ndarray) -> np.ndarray:
        """Measured minus model, shape (N, ny) (all outputs)."""
        return self.meas.outputs - outputs

    def score(self, residuals: np.ndarray, n_params: int) -> dict[str, float]:
        """V, BIC, tau, N_eff and BIC with N_eff for residuals of the fitted channels."""
        r = residuals[self.mask][:, self.channels]
        n = r.shape[0]
        s2 = np.maximum(np.mean(r ** 2, axis=0), 1e-300)
        V = float(n * np.sum(np.log(s2)))
        tau = max(autocorr_time(r[:, j]) for j in range(r.shape[1]))
        n_eff = n / tau
        return {"V": V, "bic": V + n_params * np.log(n),
                "bic_eff": V / tau + n_params * np.log(n_eff), "tau": tau, "n_eff": n_eff,
                "sigma2": {nm: float(v) for nm, v in zip(self.channel_names, s2)}}

    def _weighted(self, res, n_prof: int):
        """Weighted residuals (N, nch) and their Jacobian (N, nch, nz) of the free
        quantities; in prediction mode with each window's initial state profiled out
        (variable projection): per window the residual and the Jacobian are projected
        onto the complement of the window's sensitivity to its initial state, so the
        error of the state estimate at the restart does not enter the criterion."""
        ch = self.channels
        w = self._w
        R = (self.meas.outputs[:, ch] - res.outputs[:, ch]) / w[None, :]
        n, nch = R.shape
        S = res.sensitivities
        nz = 0 if S is None else S.shape[2] - n_prof
        J = np.zeros((n, nch, nz)) if S is None else -(S[:, ch, n_prof:] / w[None, :, None])
        if not n_prof:
            return R, J
        k = self.horizon.k
        nw = self.n_windows()
        pad = nw * k - n
        Sx = S[:, ch, :n_prof] / w[None, :, None]

        def win(a, tail):
            a = np.concatenate([a, np.zeros((pad,) + a.shape[1:])]) if pad else a
            return a.reshape((nw, k * nch) + tail)

        Rw, Xw, Jw = win(R, ()), win(Sx, (n_prof,)), win(J, (nz,))
        U, sv, _ = np.linalg.svd(Xw, full_matrices=False)
        keep = sv > 1e-9 * np.maximum(sv[:, :1], 1e-300)
        U = U * keep[:, None, :]
        Rp = Rw - np.einsum("wij,wj->wi", U, np.einsum("wij,wi->wj", U, Rw))
        Jp = Jw - np.einsum("wij,wjz->wiz", U, np.einsum("wij,wiz->wjz", U, Jw))
        Rp = Rp.reshape(nw * k, nch)[:n]
        Jp = Jp.reshape(nw * k, nch, nz)[:n]
        return Rp, Jp

    def _block_meat(self, J, rw, nz, s2w, block_s: float = 0.2):
        """Middle of the block-sandwich covariance ``B^-1 (sum_b g_b g_b^T) B^-1``:
        ``g_b`` sums the score ``J^T r`` over blocks of ``block_s`` (whole prediction
        windows), so residual correlation within a block is accounted for; never
        below the white-noise value ``s2 J^T J`` scaled to the blocks in use."""
        n = self.meas.n
        nch = len(self.channels)
        L = max(10, int(round(block_s / self.meas.dt)))
        if self.resets is not None:
            L = self.horizon.k * max(1, int(round(L / self.horizon.k)))
        G = (J * rw[:, None]).reshape(n, nch, nz).sum(axis=1)
        blk = np.arange(n) // L
        used = np.unique(blk[self.mask])
        gb = np.stack([np.bincount(blk, weights=G[:, j], minlength=blk.max() + 1)[used]
                       for j in range(nz)], axis=1)
        nb = gb.shape[0]
        meat = gb.T @ gb * (nb / max(nb - nz, 1))
        white = s2w * (J.T @ J)
        # the larger of the two along every direction (a diagonal floor keeps it simple)
        d = np.sqrt(np.maximum(np.diag(white), 0) / np.maximum(np.diag(meat), 1e-300))
        scale = np.maximum(d, 1.0)
        return meat * np.outer(scale, scale)


__all__ = ["Criterion", "TAU_LAGS", "autocorr_time", "fit_percent", "nrmse"]
