"""GP with an explicit basis for the friction curve (Rasmussen and Williams, Sect. 2.7).

The paper's squared-exponential kernel (40) with one length scale must hold both the
smooth viscous slope and the dry-friction step at alpha_dot = 0 of (2); it cannot do
both with one length scale. Sect. 2.7 of Rasmussen and Williams adds an explicit mean
function h(x)^T beta with a vague Gaussian prior on beta and a GP on the residual::

    tau_R(z) = beta_v z + beta_c tanh(z / eps) + f(z),   f ~ GP(0, sigma_f^2 k_SE(z, z'; lambda))

h(z) = [z, tanh(z/eps)]: viscous plus smoothed Coulomb friction, the form of (2). With
the vague prior (B^-1 -> 0), beta is the generalised least-squares estimate
beta_hat = (H K^-1 H^T)^-1 H K^-1 y, fitted jointly with the GP, and the predictive
variance gains the term R^T (H K^-1 H^T)^-1 R, R = H_* - H K^-1 K_* (R&W (2.42)).
The hyperparameters theta = (sigma_f, lambda, sigma_eps, eps) maximise the restricted
log marginal likelihood (R&W (2.45) with B^-1 -> 0)::

    log p(y | X, theta) = -1/2 r^T K^-1 r - 1/2 log|K| - 1/2 log|H K^-1 H^T| - (n - m)/2 log 2 pi,
    r = y - H^T beta_hat

by L-BFGS-B in log coordinates from a deterministic start and seeded random restarts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import minimize

#: Search box of the hyperparameters (natural units): sigma_f [rad/s^2], lambda [rad/s],
#: sigma_eps [rad/s^2], eps [rad/s].
BOUNDS: dict[str, tuple[float, float]] = {
    "signal_std": (1e-4, 1e1), "length_scale": (1e-2, 1e2), "noise_std": (1e-6, 1e0),
    "coulomb_eps": (1e-3, 1e0)}
_NAMES = tuple(BOUNDS)


def basis(z: np.ndarray, eps: float) -> np.ndarray:
    """h(z) = [z, tanh(z / eps)], shape (2, N)."""
    z = np.asarray(z, float).reshape(-1)
    return np.vstack([z, np.tanh(z / eps)])


def _se(a: np.ndarray, b: np.ndarray, ell: float) -> np.ndarray:
    return np.exp(-0.5 * ((a[:, None] - b[None, :]) / ell) ** 2)


class BasisGPModel:
    """The fitted explicit-basis GP (used inside :class:`~workbench.gp.FrictionGP`).

    Parameters
    ----------
    n_restarts : int
        Random restarts of the optimiser beyond the deterministic start.
    random_state : int
        Seed of the restarts.

    Attributes
    ----------
    X_train_ : numpy.ndarray, shape (n, 1)
    theta_ : dict
        ``signal_std``, ``length_scale``, ``noise_std``, ``coulomb_eps``.
    beta_ : numpy.ndarray, shape (2,)
        Viscous [1/s] and Coulomb [rad/s^2] coefficients of the basis.
    log_marginal_likelihood_value_ : float
    alpha_ : numpy.ndarray, shape (n,)
        K^-1 (y - H^T beta): weights of the residual GP (mean = H_*^T beta + K_*^T alpha).
    """

    def __init__(self, n_restarts: int = 2, random_state: int = 0):
        self.n_restarts = n_restarts
        self.random_state = random_state

    # ------------------------------------------------------------ likelihood
    def _parts(self, logth: np.ndarray, x: np.ndarray, y: np.ndarray):
        sf, ell, sn, eps = np.exp(logth)
        n = len(x)
        K = sf ** 2 * _se(x, x, ell) + (sn ** 2 + 1e-10) * np.eye(n)
        cf = cho_factor(K, lower=True, check_finite=False)
        H = basis(x, eps)
        # one solve for [H^T, y]; K^-1 r = K^-1 y - K^-1 H^T beta
        sol = cho_solve(cf, np.column_stack([H.T, y]), check_finite=False)
        KiHt, Kiy = sol[:, :-1], sol[:, -1]
        A = H @ KiHt
        ca_ = cho_factor(A, lower=True, check_finite=False)
        beta = cho_solve(ca_, H @ Kiy, check_finite=False)
        r = y - H.T @ beta
        Kir = Kiy - KiHt @ beta
        ll = (-0.5 * r @ Kir - np.log(np.diag(cf[0])).sum() - np.log(np.diag(ca_[0])).sum()
              - 0.5 * (n - H.shape[0]) * np.log(2 * np.pi))
        return ll, cf, ca_, beta, Kir

    def _nll(self, logth, x, y) -> float:
        try:
            return -float(self._parts(logth, x, y)[0])
        except (np.linalg.LinAlgError, ValueError):
            return 1e25

    def fit(self, X, y) -> "BasisGPModel":
        """Fit on X (n, 1) [rad/s] and y (n,) [rad/s^2]; returns self."""
        x = np.asarray(X, float).reshape(-1)
        y = np.asarray(y, float).reshape(-1)
        lo = np.log([BOUNDS[k][0] for k in _NAMES])
        hi = np.log([BOUNDS[k][1] for k in _NAMES])
        sy = max(float(np.std(y)), 1e-3)
        span = max(float(np.ptp(x)), 1e-2)
        start = np.clip(np.log([0.1 * sy, 0.2 * span, 0.01 * sy, 0.02 * span]), lo, hi)
        rng = np.random.default_rng(int(self.random_state))
        starts = [start] + [rng.uniform(lo, hi) for _ in range(int(self.n_restarts))]
        best = None
        for s0 in starts:
            res = minimize(self._nll, s0, args=(x, y), method="L-BFGS-B",
                           bounds=list(zip(lo, hi)))
            if best is None or res.fun < best.fun:
                best = res
        logth = np.clip(best.x, lo, hi)
        ll, cf, ca_, beta, Kir = self._parts(logth, x, y)
        self.X_train_ = x[:, None]
        self.y_train_ = y
        self._logth = logth
        self._bounds_log = np.column_stack([lo, hi])
        self.theta_ = dict(zip(_NAMES, np.exp(logth).tolist()))
        self.beta_ = beta
        self.alpha_ = Kir
        self._cf, self._ca = cf, ca_
        self.log_marginal_likelihood_value_ = float(ll)
        self.optimizer_message_ = str(best.message)
        return self

    # ------------------------------------------------------------- predict
    def residual_part(self, z) -> np.ndarray:
        """The GP part of the mean, K_*^T alpha (decays to 0 away from the data)."""
        z = np.asarray(z, float).reshape(-1)
        th = self.theta_
        return th["signal_std"] ** 2 * _se(z, self.X_train_[:, 0], th["length_scale"]) @ self.alpha_

    def predict(self, X, return_std: bool = False):
        """Posterior mean (and std, observation noise included as scikit-learn does)."""
        z = np.asarray(X, float).reshape(-1)
        th = self.theta_
        Hs = basis(z, th["coulomb_eps"])
        mu = Hs.T @ self.beta_ + self.residual_part(z)
        if not return_std:
            return mu
        x = self.X_train_[:, 0]
        Ks = th["signal_std"] ** 2 * _se(x, z, th["length_scale"])          # (n, N)
        L = self._cf[0]
        V = solve_triangular(L, Ks, lower=True, check_finite=False)
        var = th["signal_std"] ** 2 + th["noise_std"] ** 2 - np.sum(V ** 2, axis=0)
        Hx = basis(x, th["coulomb_eps"])
        Rm = Hs - Hx @ cho_solve(self._cf, Ks, check_finite=False)         # (2, N)
        var = var + np.sum(Rm * cho_solve(self._ca, Rm, check_finite=False), axis=0)
        return mu, np.sqrt(np.maximum(var, 0.0))

    def bound_hits(self, tol: float) -> dict[str, dict[str, Any]]:
        """Hyperparameters within ``tol`` (relative) of a bound of the search box."""
        out = {}
        t = np.log1p(tol)
        for name, v, (lo, hi) in zip(_NAMES, self._logth, self._bounds_log):
            for side, b in (("lower", lo), ("upper", hi)):
                if abs(v - b) < t:
                    out[name] = {"side": side, "bound": float(np.exp(b)),
                                 "value": float(np.exp(v)), "sklearn_name": name}
        return out


__all__ = ["BOUNDS", "BasisGPModel", "basis"]
