"""The friction law fitted to the whole logged swing-up (grey-box), the GP's residual.

With a quantised encoder the smoother of :mod:`workbench.sim.smoother` reconstructs
tau_R worst where the dry-friction step is: at low speed the angle barely leaves its
encoder cell, and a random-walk disturbance cannot follow a step it is not told of. The
step's *form* is known, though: (2) is viscous plus smoothed Coulomb friction. Fitted to
the whole swing-up, its three numbers are pinned by every swing, not by the few samples
near each turning point.

Model: the smoother's (observer's) model with the disturbance split into the law and a
small residual random walk r::

    tau_R(t) = theta_v alpha_dot_s(t) + theta_c tanh(alpha_dot_s(t) / eps) + r(t),   r' = w_r

alpha_dot_s is the smoothed rate of a first pass of the plain smoother (its error,
~1e-3 rad/s with the realistic encoder, is far below the step's width eps). For fixed eps
and q_r the model is linear in theta = (theta_v, theta_c) with a Gaussian prior
N(0, THETA_PRIOR_STD^2 I), so the exact log-likelihood of the measurements and the
posterior of theta come from one Kalman filter (``two-stage'' form): the filter of the
model with theta = 0 gives the innovations e0_k and their covariances S_k (which do not
depend on theta), the same recursion applied to the regressors gives the innovations'
sensitivities Phi_k = de_k/dtheta, and with A = sum Phi^T S^-1 Phi, b = sum Phi^T S^-1 e0,
Lambda = I / THETA_PRIOR_STD^2::

    log p(y) = log p0(y) + b^T (Lambda + A)^-1 b / 2 - log det(I + A / Lambda) / 2
    theta | y ~ N((Lambda + A)^-1 b, (Lambda + A)^-1)

eps and q_r maximise it over :data:`EPS_GRID` x :data:`Q_R_GRID` (one filter pass with
the q_r values batched and one regressor column per eps). A final fixed-interval
smoother of the augmented model (theta as constant states) gives the residual r, its
posterior standard deviation and the states; its likelihood is the same number (tested).

Only what a rig logs is used (u, alpha_m, x_m, the parameter set); the simulated truth
only to report the error. The learning is offline; the GP built on it
(:class:`~workbench.gp.FrictionGP` with ``mean_law``) runs causally in the loop.
"""

from __future__ import annotations

import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from workbench.design.derive import functions
from workbench.errors import DataError
from workbench.sim.loop import SimResult
from workbench.sim.smoother import (
    DEFAULT_Q, _expm_batch, measurement_covariance, rts_smooth, schedule_midpoints,
    smooth_record,
)
from workbench.validate import check_type

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters

#: Widths eps [rad/s] of the Coulomb law tried (geometric, 5e-3 .. 0.5).
EPS_GRID: tuple[float, ...] = (0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.05, 0.07, 0.1,
                               0.15, 0.2, 0.3, 0.5)
#: Intensities q_r [rad^2/s^5] of the residual's random walk tried.
Q_R_GRID: tuple[float, ...] = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
#: Prior standard deviation of theta_v [1/s] and theta_c [rad/s^2] (vague: the
#: default rig has -0.032 and -0.16).
THETA_PRIOR_STD = 1.0
#: The smoothed tau_R error is reported for |alpha_dot| below this [rad/s] ("slow").
SLOW_RAD_S = 0.3


@dataclass
class FrictionLawFit:
    """The friction law fitted to a logged swing-up and the residual it leaves.

    Attributes
    ----------
    viscous, coulomb : float
        theta_v [1/s] and theta_c [rad/s^2] (posterior means): tau_R = theta_v z +
        theta_c tanh(z / eps) + r.
    epsilon : float
        Width of the Coulomb step [rad/s] (the likelihood's maximum on :data:`EPS_GRID`).
    cov : numpy.ndarray, shape (2, 2)
        Posterior covariance of (theta_v, theta_c) at that eps.
    q_r : float
        Intensity of the residual's random walk [rad^2/s^5] (likelihood maximum).
    log_likelihood : float
        Of the measurements at (eps, q_r).
    grid : list of dict
        Per (eps, q_r) of the grid: ``epsilon``, ``q_r``, ``log_likelihood``,
        ``viscous``, ``coulomb``, ``cov``; best first.
    time : numpy.ndarray, shape (N,)
        [s].
    alpha_dot, alpha_dot_std : numpy.ndarray, shape (N,)
        Smoothed rate and its posterior std [rad/s] (the GP's training inputs).
    residual, residual_std : numpy.ndarray, shape (N,)
        Smoothed r and its posterior std [rad/s^2] (the GP's targets and their noise).
    tau, tau_std : numpy.ndarray, shape (N,)
        Smoothed tau_R = law + r and its posterior std [rad/s^2].
    info : dict
        ``n_samples``, ``runtime_s``; with the simulated truth ``tau_rmse``,
        ``tau_rmse_slow``, ``tau_rmse_fast`` (|alpha_dot| below / above
        :data:`SLOW_RAD_S`), ``law_rmse`` (the law alone against the true curve over the
        swing-up's rates), ``residual_coverage_2sigma`` (share of samples whose tau
        error is within 2 ``tau_std``).
    """

    viscous: float
    coulomb: float
    epsilon: float
    cov: np.ndarray
    q_r: float
    log_likelihood: float
    grid: list[dict[str, float]]
    time: np.ndarray
    alpha_dot: np.ndarray
    alpha_dot_std: np.ndarray
    residual: np.ndarray
    residual_std: np.ndarray
    tau: np.ndarray
    tau_std: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def law(self) -> tuple[float, float, float]:
        """(theta_v, theta_c, eps): the ``mean_law`` of :class:`~workbench.gp.FrictionGP`."""
        return (self.viscous, self.coulomb, self.epsilon)

    def law_value(self, z) -> np.ndarray:
        """The fitted law at rates ``z`` [rad/s] -> tau_R [rad/s^2]."""
        z = np.asarray(z, float)
        return self.viscous * z + self.coulomb * np.tanh(z / self.epsilon)

    def posterior(self, min_weight: float = 1e-6) -> list[tuple]:
        """The law's posterior over eps at the chosen q_r, as ``law_posterior`` of
        :class:`~workbench.gp.FrictionGP`: (w, theta_v, theta_c, eps, cov) with w
        proportional to the likelihood (a flat prior on the grid), alternatives below
        ``min_weight`` left out and the rest renormalised."""
        rows = [g for g in self.grid if g["q_r"] == self.q_r]
        ll = np.array([g["log_likelihood"] for g in rows])
        w = np.exp(ll - ll.max())
        w /= w.sum()
        keep = [(wi, g) for wi, g in zip(w, rows) if wi >= min_weight]
        tot = sum(wi for wi, _g in keep)
        return [(float(wi / tot), g["viscous"], g["coulomb"], g["epsilon"],
                 np.asarray(g["cov"], float)) for wi, g in keep]

    def summary(self) -> dict[str, Any]:
        """The numbers without the arrays (for JSON)."""
        return {"viscous": self.viscous, "coulomb": self.coulomb, "epsilon": self.epsilon,
                "viscous_std": float(np.sqrt(self.cov[0, 0])),
                "coulomb_std": float(np.sqrt(self.cov[1, 1])), "q_r": self.q_r,
                "log_likelihood": self.log_likelihood, **self.info}


def _model(params: Parameters, alpha_m: np.ndarray, Ts: float):
    """Continuous A (N,5,5), b (N,5) of the observer's model at the midpoint schedule."""
    f = functions()
    N = len(alpha_m)
    sched = schedule_midpoints(alpha_m)
    p = np.tile(np.asarray(params.vector(), float)[:, None], (1, N))
    A = np.asarray(f.A_O.map(N)(sched[None, :], p)).reshape(5, N, 5).transpose(1, 0, 2)
    b = np.asarray(f.b_O.map(N)(sched[None, :], p)).reshape(5, N).T
    return A, b


def _discretise_inputs(A: np.ndarray, B: np.ndarray, Ts: float):
    """A_d (N,n,n) and the held-input matrix (N,n,m) of x' = A x + B v, v held over Ts."""
    N, n, m = B.shape
    aug = np.zeros((N, n + m, n + m))
    aug[:, :n, :n] = A * Ts
    aug[:, :n, n:] = B * Ts
    E = _expm_batch(aug)
    return E[:, :n, :n], E[:, :n, n:]


def _process_noise(A: np.ndarray, Ts: float, qc: np.ndarray) -> np.ndarray:
    """Q_d (N,n,n) of white noise with diagonal intensity ``qc`` (n,) by Van Loan."""
    N, n, _ = A.shape
    vl = np.zeros((N, 2 * n, 2 * n))
    vl[:, :n, :n] = -A * Ts
    vl[:, :n, n:] = np.diag(qc) * Ts
    vl[:, n:, n:] = A.transpose(0, 2, 1) * Ts
    F = _expm_batch(vl)
    Qd = F[:, n:, n:].transpose(0, 2, 1) @ F[:, :n, n:]      # A_d = (lower-right block)^T
    return 0.5 * (Qd + Qd.transpose(0, 2, 1))


def _regressors(alpha_dot: np.ndarray, eps_grid) -> np.ndarray:
    """(N, 1 + len(eps_grid)): alpha_dot, then tanh(alpha_dot / eps) per eps."""
    return np.column_stack([alpha_dot] + [np.tanh(alpha_dot / e) for e in eps_grid])


def grid_likelihood(params: Parameters, alpha_m: np.ndarray, x_m: np.ndarray, u: np.ndarray,
                    alpha_dot: np.ndarray, eps_grid: Sequence[float] = EPS_GRID,
                    q_grid: Sequence[float] = Q_R_GRID,
                    q: dict[str, float] | None = None) -> list[dict[str, Any]]:
    """Exact log-likelihood and theta's posterior for every (eps, q_r) of the grids.

    One Kalman filter of the model with theta = 0, the q_r values batched, carrying the
    innovations' sensitivities to each regressor column (module docstring).

    Returns
    -------
    list of dict
        ``epsilon``, ``q_r``, ``log_likelihood``, ``viscous``, ``coulomb`` and ``cov``
        (2 x 2 nested list); best likelihood first.
    """
    qq = dict(DEFAULT_Q if q is None else q)
    Ts = float(params.design["sample_time"])
    A, b = _model(params, alpha_m, Ts)
    N = len(alpha_m)
    G = _regressors(alpha_dot, eps_grid)                      # (N, p)
    p = G.shape[1]
    # inputs held over the sample: u and the regressors (both enter alpha_ddot / x_dot)
    Bfull = np.zeros((N, 5, 1 + p))
    Bfull[:, :, 0] = b
    Bfull[:, 1, 1:] = G
    Ad, Bd = _discretise_inputs(A, Bfull, Ts)
    Qs = [_process_noise(A, Ts, np.array([0.0, qq["q_rate_alpha"], 0.0, qq["q_rate_x"], qr]))
          for qr in q_grid]
    Qd = np.stack(Qs, axis=1)                                  # (N, nq, 5, 5)
    nq = len(q_grid)
    R = measurement_covariance(params)
    Y = np.column_stack([alpha_m, x_m])
    idx = [0, 2]
    # mean of the theta = 0 filter (column 0) and the state sensitivities (columns 1..p)
    M = np.zeros((nq, 5, 1 + p))
    M[:, :, 0] = [alpha_m[0], 0.0, x_m[0], 0.0, 0.0]
    P = np.tile(np.diag([R[0, 0] + 1e-6, 1.0, R[1, 1] + 1e-6, 1.0, 1.0]), (nq, 1, 1))
    ll0 = np.zeros(nq)
    Amat = np.zeros((nq, p, p))
    bvec = np.zeros((nq, p))
    eye = np.eye(5)
    for k in range(N):
        S = P[:, idx][:, :, idx] + R                           # (nq, 2, 2)
        Sinv = np.linalg.inv(S)
        PC = P[:, :, idx]                                      # P C^T (nq, 5, 2)
        K = PC @ Sinv
        e0 = Y[k] - M[:, idx, 0]                               # (nq, 2)
        Phi = M[:, idx, 1:]                                    # (nq, 2, p): e = e0 - Phi th
        SPhi = Sinv @ Phi
        Amat += Phi.transpose(0, 2, 1) @ SPhi
        bvec += np.einsum("qip,qi->qp", SPhi, e0)
        ll0 -= 0.5 * (np.einsum("qi,qij,qj->q", e0, Sinv, e0)
                      + np.log(np.linalg.det(2 * np.pi * S)))
        innov = np.concatenate([e0[:, :, None], -Phi], axis=2)  # (nq, 2, 1 + p)
        M = M + K @ innov
        IKC = eye - K @ np.eye(5)[idx]
        P = IKC @ P @ IKC.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
        if k < N - 1:
            M = Ad[k] @ M
            M[:, :, 0] += Bd[k, :, 0] * u[k]
            M[:, :, 1:] += Bd[k, :, 1:]
            P = Ad[k] @ P @ Ad[k].T + Qd[k]
    lam = np.eye(2) / THETA_PRIOR_STD ** 2
    out = []
    for iq, qr in enumerate(q_grid):
        for ie, e in enumerate(eps_grid):
            cols = [0, 1 + ie]
            Ak = Amat[iq][np.ix_(cols, cols)]
            bk = bvec[iq][cols]
            H = lam + Ak
            th = np.linalg.solve(H, bk)
            ll = (ll0[iq] + 0.5 * bk @ th
                  - 0.5 * np.linalg.slogdet(np.eye(2) + Ak * THETA_PRIOR_STD ** 2)[1])
            out.append({"epsilon": float(e), "q_r": float(qr), "log_likelihood": float(ll),
                        "viscous": float(th[0]), "coulomb": float(th[1]),
                        "cov": np.linalg.inv(H).tolist()})
    return sorted(out, key=lambda d: -d["log_likelihood"])


def augmented_smooth(params: Parameters, alpha_m: np.ndarray, x_m: np.ndarray, u: np.ndarray,
                     alpha_dot: np.ndarray, epsilon: float, q_r: float,
                     q: dict[str, float] | None = None
                     ) -> tuple[np.ndarray, np.ndarray, float]:
    """The fixed-interval smoother of the model with theta as two constant states.

    Returns
    -------
    ms, Ps : arrays (N, 7), (N, 7, 7)
        Smoothed [alpha, alpha_dot, x, x_dot, r, theta_v, theta_c] and covariances.
    loglik : float
    """
    qq = dict(DEFAULT_Q if q is None else q)
    Ts = float(params.design["sample_time"])
    A5, b5 = _model(params, alpha_m, Ts)
    N = len(alpha_m)
    A = np.zeros((N, 7, 7))
    A[:, :5, :5] = A5
    A[:, 1, 5:] = _regressors(alpha_dot, (epsilon,))
    B = np.zeros((N, 7, 1))
    B[:, :5, 0] = b5
    Ad, Bd = _discretise_inputs(A, B, Ts)
    Qd = _process_noise(A, Ts, np.array([0.0, qq["q_rate_alpha"], 0.0, qq["q_rate_x"], q_r,
                                         0.0, 0.0]))
    R = measurement_covariance(params)
    m0 = np.array([alpha_m[0], 0.0, x_m[0], 0.0, 0.0, 0.0, 0.0])
    P0 = np.diag([R[0, 0] + 1e-6, 1.0, R[1, 1] + 1e-6, 1.0, 1.0,
                  THETA_PRIOR_STD ** 2, THETA_PRIOR_STD ** 2])
    C = np.zeros((2, 7))
    C[0, 0] = C[1, 2] = 1.0
    ms, Ps, _mf, ll = rts_smooth(Ad, Bd[:, :, 0], Qd, u, np.column_stack([alpha_m, x_m]), R,
                                 m0, P0, C=C)
    return ms, Ps, ll


def fit_friction_law(alpha_m: ArrayLike, x_m: ArrayLike, u: ArrayLike, params: Parameters,
                     eps_grid: Sequence[float] = EPS_GRID,
                     q_grid: Sequence[float] = Q_R_GRID) -> FrictionLawFit:
    """The friction law fitted to logged arrays (alpha_m [rad], x_m [m], u [m/s]).

    Raises
    ------
    DataError
        Fewer than 10 samples, mismatched lengths or non-finite values (as
        :func:`~workbench.sim.smoother.smooth_record`).
    """
    t0 = _time.perf_counter()
    first = smooth_record(alpha_m, x_m, u, params)          # checks the arrays
    al, xm, uu = (np.asarray(v, float).reshape(-1) for v in (alpha_m, x_m, u))
    ad = first[0][:, 1]
    grid = grid_likelihood(params, al, xm, uu, ad, eps_grid, q_grid)
    best = grid[0]
    ms, Ps, ll = augmented_smooth(params, al, xm, uu, ad, best["epsilon"], best["q_r"])
    th = ms[0, 5:]
    cov = Ps[0, 5:, 5:]
    G = _regressors(ad, (best["epsilon"],))
    # tau = G theta + r: its variance with the cross-covariances of r and theta
    hvec = np.concatenate([np.ones((len(ad), 1)), G], axis=1)      # (N, 3) on [r, th_v, th_c]
    tau_var = np.einsum("ki,kij,kj->k", hvec, Ps[:, 4:, 4:], hvec)
    sd = np.sqrt(np.maximum(np.einsum("kii->ki", Ps), 0.0))
    Ts = float(params.design["sample_time"])
    return FrictionLawFit(
        viscous=float(th[0]), coulomb=float(th[1]), epsilon=float(best["epsilon"]),
        cov=np.asarray(cov), q_r=float(best["q_r"]), log_likelihood=float(ll),
        grid=grid,
        time=np.arange(len(al)) * Ts, alpha_dot=ms[:, 1].copy(), alpha_dot_std=sd[:, 1].copy(),
        residual=ms[:, 4].copy(), residual_std=sd[:, 4].copy(),
        tau=G @ th + ms[:, 4], tau_std=np.sqrt(np.maximum(tau_var, 0.0)),
        info={"n_samples": int(len(al)), "runtime_s": _time.perf_counter() - t0})


def fit_friction_swingup(swingup_result: SimResult, params: Parameters,
                         **kwargs: Any) -> FrictionLawFit:
    """:func:`fit_friction_law` over the swing-up phase of a logged run.

    The simulated truth (``tau_true``, the true rates) is used only for ``info``'s
    errors.

    Raises
    ------
    InputTypeError
        Not a SimResult.
    DataError
        Fewer than 10 swing-up samples.
    """
    check_type(swingup_result, SimResult, "expected a SimResult of simulate_swingup")
    rec = swingup_result.record
    ph = swingup_result.phase
    n = int(np.argmax(ph > 0.5)) if (ph > 0.5).any() else len(swingup_result.time)
    if n < 10:
        raise DataError(f"the run has {n} swing-up samples; the fit needs at least 10")
    fit = fit_friction_law(rec["alpha_m"][:n], rec["x_m"][:n], rec["u"][:n], params, **kwargs)
    if "tau_true" in rec:
        tt = rec["tau_true"][:n]
        ad = swingup_result.states[:n, 1]
        err = fit.tau - tt
        slow = np.abs(ad) < SLOW_RAD_S
        fit.info["tau_rmse"] = float(np.sqrt(np.mean(err ** 2)))
        fit.info["tau_rmse_slow"] = float(np.sqrt(np.mean(err[slow] ** 2))) if slow.any() else None
        fit.info["tau_rmse_fast"] = float(np.sqrt(np.mean(err[~slow] ** 2))) \
            if (~slow).any() else None
        fit.info["law_rmse"] = float(np.sqrt(np.mean((fit.law_value(ad) - tt) ** 2)))
        fit.info["tau_coverage_2sigma"] = float(np.mean(np.abs(err) < 2 * fit.tau_std))
    return fit


__all__ = ["EPS_GRID", "FrictionLawFit", "Q_R_GRID", "SLOW_RAD_S", "THETA_PRIOR_STD",
           "augmented_smooth", "fit_friction_law", "fit_friction_swingup", "grid_likelihood"]
