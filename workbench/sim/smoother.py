"""Fixed-interval Rauch-Tung-Striebel smoother on the observer's model.

The paper learns the GP from the *causal* observer estimates (alpha_dot_hat, tau_R_hat).
The observer's disturbance estimate lags the friction by about 3/|s_O| and is low-pass
filtered, so the training pairs form loops and the dry-friction step is smeared. Nothing
forces a causal estimate for learning: the swing-up is logged, and a fixed-interval
smoother uses the whole record, past and future, for every sample.

Model (the observer's, :func:`workbench.design.derive.functions` ``A_O``, ``b_O``)::

    x = [alpha, alpha_dot, x, x_dot, tau_R]
    x' = A_O(alpha_m) x + b_O(alpha_m) u + G w,   w white, E[w w^T] = diag(q_rate_alpha, q_rate_x, q_tau)
    y_k = [alpha_m, x_m]_k = C x_k + v_k,         E[v v^T] = R

with the schedule frozen over each sample at the midpoint of the measured angles at its
two ends, (alpha_m[k] + alpha_m[k+1]) / 2 (:func:`schedule_midpoints`), u held (ZOH) and
the disturbance a random walk (tau_R' = w_tau, intensity ``q_tau``); ``q_rate_*`` are
small white accelerations for the model error of alpha_dot and x_dot. Discretisation
is exact: A_d = expm(A Ts), B_d and the process covariance Q_d by Van Loan's method
(truncated Taylor series of the block matrix, batched over the samples; |A| Ts << 1).
The Kalman filter runs forward (Joseph form), the RTS recursion backward; cost linear
in the run length. :func:`batch_solution` solves the same MAP problem as one sparse
least-squares system (for tests on short runs).
"""

from __future__ import annotations

import itertools
import time as _time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.signal import correlate, correlation_lags

from workbench.design.derive import functions
from workbench.errors import DataError, DomainError
from workbench.model.symbolic import observer_measurement_matrix
from workbench.sim.loop import SimResult
from workbench.validate import check_type, is_real
from workbench.protocol import ResultProtocol

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters

#: Default process-noise intensities: q_tau [rad^2/s^5] of the disturbance random walk,
#: q_rate_alpha [rad^2/s^3] and q_rate_x [m^2/s^3] of the rate equations' model error.
#: Chosen without the truth, by the innovation likelihood: the maximum of
#: :func:`likelihood_grid` over :data:`Q_GRID` on the swing-up of seed 0, for the default
#: sensors and for the realistic ones alike (``python analyses/smoother_q.py`` prints
#: the grid). The maximum sits at the grid's small corner: the measured angle pins
#: alpha_ddot, and hence tau_R, so tightly that the random-walk prior barely matters.
DEFAULT_Q = {"q_tau": 0.1, "q_rate_alpha": 1e-6, "q_rate_x": 1e-6}
#: Grid of :func:`likelihood_grid` (the choice of :data:`DEFAULT_Q`).
Q_GRID = {"q_tau": (0.1, 1.0, 10.0, 100.0), "q_rate_alpha": (1e-6, 1e-4, 1e-2),
          "q_rate_x": (1e-6, 1e-4)}
#: Smallest measurement variance used (a noise-free simulated sensor would make R singular).
R_FLOOR = 1e-14
_TAYLOR = 14
_C = observer_measurement_matrix()


def _expm_batch(M: np.ndarray) -> np.ndarray:
    """expm of a stack of small matrices (N, n, n) with small norm (Taylor, Horner)."""
    n = M.shape[-1]
    eye = np.broadcast_to(np.eye(n), M.shape)
    out = eye.copy()
    for j in range(_TAYLOR, 0, -1):
        out = eye + (M @ out) / j
    return out


def schedule_midpoints(alpha_m: np.ndarray) -> np.ndarray:
    """The angle the smoother freezes the schedule at over each sample [rad], shape (N,).

    (alpha_m[k] + alpha_m[k+1]) / 2 over sample k, the last sample's own angle for the
    last (its transition is unused). Frozen at alpha_m[k], as the causal observer must,
    the model's sin(alpha) lags by half a sample's travel: an error of about
    (g/a) cos(alpha) alpha_dot Ts / 2 in alpha_ddot, proportional to the speed, which the
    smoother reads as friction (a viscous bias of g Ts / (2 a), 0.0098 1/s for the
    default rig, against the true 0.032). The midpoint makes that error second order.
    """
    a = np.asarray(alpha_m, float).reshape(-1)
    out = a.copy()
    out[:-1] = 0.5 * (a[:-1] + a[1:])
    return out


def discretise(params: Parameters, alpha_m: np.ndarray, Ts: float,
               q: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-sample A_d (N,5,5), B_d (N,5) and Q_d (N,5,5) of the observer's model.

    The schedule is frozen at ``alpha_m[k]`` over sample k (the smoother passes
    :func:`schedule_midpoints`).
    """
    f = functions()
    N = len(alpha_m)
    p = np.tile(np.asarray(params.vector(), float)[:, None], (1, N))
    A = np.asarray(f.A_O.map(N)(alpha_m[None, :], p)).reshape(5, N, 5).transpose(1, 0, 2)
    b = np.asarray(f.b_O.map(N)(alpha_m[None, :], p)).reshape(5, N).T
    Qc = np.diag([0.0, q["q_rate_alpha"], 0.0, q["q_rate_x"], q["q_tau"]])
    # augmented [[A, b], [0, 0]] Ts gives A_d and B_d; Van Loan [[-A, Qc], [0, A^T]] Ts
    # gives Q_d = A_d (upper-right block)
    aug = np.zeros((N, 6, 6))
    aug[:, :5, :5] = A * Ts
    aug[:, :5, 5] = b * Ts
    E = _expm_batch(aug)
    Ad, Bd = E[:, :5, :5], E[:, :5, 5]
    vl = np.zeros((N, 10, 10))
    vl[:, :5, :5] = -A * Ts
    vl[:, :5, 5:] = Qc * Ts
    vl[:, 5:, 5:] = A.transpose(0, 2, 1) * Ts
    F = _expm_batch(vl)
    Qd = Ad @ F[:, :5, 5:]
    Qd = 0.5 * (Qd + Qd.transpose(0, 2, 1))
    return Ad, Bd, Qd


def measurement_covariance(params: Parameters) -> np.ndarray:
    """R = diag(sigma_alpha^2 + q_alpha^2/12, sigma_x^2 + q_x^2/12), floored at R_FLOOR."""
    s = params.sim
    return np.diag([max(s["noise_std_alpha"] ** 2 + s["quant_alpha"] ** 2 / 12, R_FLOOR),
                    max(s["noise_std_x"] ** 2 + s["quant_x"] ** 2 / 12, R_FLOOR)])


def rts_smooth(Ad: np.ndarray, Bd: np.ndarray, Qd: np.ndarray, u: np.ndarray, Y: np.ndarray,
               R: np.ndarray, m0: np.ndarray, P0: np.ndarray,
               C: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Kalman filter forward, RTS backward, for x_{k+1} = Ad_k x_k + Bd_k u_k + w_k.

    Parameters
    ----------
    Ad, Bd, Qd : arrays (N, n, n), (N, n), (N, n, n)
        Transition of sample k to k+1 (the last one is unused).
    u : array (N,)
    Y : array (N, 2)
        Measurements y_k = C x_k + v_k.
    R : array (2, 2)
    m0, P0 : arrays (n,), (n, n)
        Prior of x_0.
    C : array (2, n), optional
        Measurement matrix (default the observer's C_O, n = 5).

    Returns
    -------
    ms, Ps : smoothed means (N, n) and covariances (N, n, n)
    mf : filtered means (N, n)
    loglik : log-likelihood of the measurements (innovation form)
    """
    N, n = Y.shape[0], Ad.shape[1]
    C = _C if C is None else np.asarray(C, float)
    mf = np.empty((N, n))
    Pf = np.empty((N, n, n))
    mp = np.empty((N, n))
    Pp = np.empty((N, n, n))
    m, P = np.asarray(m0, float).copy(), np.asarray(P0, float).copy()
    eye = np.eye(n)
    ll = 0.0
    for k in range(N):
        mp[k], Pp[k] = m, P
        S = C @ P @ C.T + R
        Sinv = np.linalg.inv(S)
        K = P @ C.T @ Sinv
        r = Y[k] - C @ m
        m = m + K @ r
        IKC = eye - K @ C
        P = IKC @ P @ IKC.T + K @ R @ K.T           # Joseph form
        mf[k], Pf[k] = m, P
        ll -= 0.5 * (r @ Sinv @ r + np.log(np.linalg.det(2 * np.pi * S)))
        if k < N - 1:
            m = Ad[k] @ m + Bd[k] * u[k]
            P = Ad[k] @ P @ Ad[k].T + Qd[k]
    ms = np.empty_like(mf)
    Ps = np.empty_like(Pf)
    ms[-1], Ps[-1] = mf[-1], Pf[-1]
    for k in range(N - 2, -1, -1):
        G = np.linalg.solve(Pp[k + 1], Ad[k] @ Pf[k]).T       # Pf A^T Pp^-1
        ms[k] = mf[k] + G @ (ms[k + 1] - mp[k + 1])
        Ps[k] = Pf[k] + G @ (Ps[k + 1] - Pp[k + 1]) @ G.T
    return ms, Ps, mf, float(ll)


def batch_solution(Ad: np.ndarray, Bd: np.ndarray, Qd: np.ndarray, u: np.ndarray, Y: np.ndarray,
                   R: np.ndarray, m0: np.ndarray, P0: np.ndarray) -> np.ndarray:
    """The smoothed means as one least-squares problem (dense; for short runs, tests).

    Minimises |x_0 - m0|^2_{P0^-1} + sum_k |x_{k+1} - Ad_k x_k - Bd_k u_k|^2_{Qd_k^-1}
    + sum_k |y_k - C x_k|^2_{R^-1}, whose minimiser is the RTS smoother's mean.
    """
    N, n = Y.shape[0], Ad.shape[1]
    rows, rhs = [], []

    def white(Sigma):
        return np.linalg.cholesky(np.linalg.inv(Sigma)).T       # W^T W = Sigma^-1

    W0 = white(P0)
    blk = np.zeros((n, N * n))
    blk[:, :n] = W0
    rows.append(blk)
    rhs.append(W0 @ m0)
    Wr = white(R)
    for k in range(N):
        blk = np.zeros((2, N * n))
        blk[:, k * n:(k + 1) * n] = Wr @ _C
        rows.append(blk)
        rhs.append(Wr @ Y[k])
        if k < N - 1:
            Wq = white(Qd[k])
            blk = np.zeros((n, N * n))
            blk[:, (k + 1) * n:(k + 2) * n] = Wq
            blk[:, k * n:(k + 1) * n] = -Wq @ Ad[k]
            rows.append(blk)
            rhs.append(Wq @ (Bd[k] * u[k]))
    sol = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    return sol.reshape(N, n)


@dataclass
class SmootherResult(ResultProtocol):
    """Smoothed reconstruction of a logged swing-up.

    Attributes
    ----------
    time : numpy.ndarray, shape (N,)
        Sample instants of the swing-up phase [s].
    states : numpy.ndarray, shape (N, 5)
        Smoothed (alpha, alpha_dot, x, x_dot, tau_R), in (rad, rad/s, m, m/s, rad/s^2).
    std : numpy.ndarray, shape (N, 5)
        Posterior standard deviations of ``states``.
    filtered : numpy.ndarray, shape (N, 5)
        The Kalman filter's (causal) means.
    log_likelihood : float
        Of the measurements under the model (innovation form).
    q : dict
        Process-noise intensities used.
    info : dict
        ``tau_rmse`` [rad/s^2] and ``tau_lag_s`` [s] of the smoothed tau_R against the
        true one (when the run records it), the same (``observer_tau_rmse``,
        ``observer_tau_lag_s``) for the causal observer estimate, ``alpha_dot_rmse``
        [rad/s], ``runtime_s``.
    """

    time: np.ndarray
    states: np.ndarray
    std: np.ndarray
    filtered: np.ndarray
    log_likelihood: float
    q: dict[str, float]
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The series and the numbers by name (arrays as they are)."""
        return {"time": self.time, "states": self.states, "std": self.std,
                "filtered": self.filtered, "log_likelihood": self.log_likelihood,
                "q": dict(self.q), "info": dict(self.info)}

    def plot(self, ax: Any = None) -> Any:
        """The smoothed tau_R with its 95 % band and the filter's
        (:func:`workbench.sim.plots.plot_smoother`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.sim.plots import plot_smoother

        return plot_smoother(self, ax=ax)


def lag(estimate: np.ndarray, truth: np.ndarray, Ts: float, max_lag_s: float = 0.5) -> float:
    """Delay of ``estimate`` behind ``truth`` [s] at the peak of their cross-correlation.

    Positive: the estimate lags. Both signals are de-meaned; lags within +-max_lag_s.
    """
    a = np.asarray(estimate, float) - np.mean(estimate)
    b = np.asarray(truth, float) - np.mean(truth)
    c = correlate(a, b, mode="full", method="fft")
    lags = correlation_lags(len(a), len(b), mode="full")
    keep = np.abs(lags) <= int(round(max_lag_s / Ts))
    return float(lags[keep][np.argmax(c[keep])] * Ts)


def _check_q(q) -> dict[str, float]:
    qq = dict(DEFAULT_Q)
    for k, v in (q or {}).items():
        if k not in DEFAULT_Q:
            raise DomainError(f"unknown process-noise intensity {k!r}; expected one of "
                              f"{list(DEFAULT_Q)}")
        if not is_real(v) \
                or not (np.isfinite(v) and v > 0):
            raise DomainError(f"process-noise intensity {k} = {v!r} must be a positive "
                              "finite number")
        qq[k] = float(v)
    return qq


def smooth_record(alpha_m: np.ndarray, x_m: np.ndarray, u: np.ndarray, params: Parameters,
                  q: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, dict[str, float]]:
    """The smoother on logged arrays: measurements alpha_m [rad], x_m [m], input u [m/s].

    Returns
    -------
    states, std, filtered : arrays (N, 5); log_likelihood : float; q : dict
    """
    qq = _check_q(q)
    al, xm, u = (np.asarray(v, float).reshape(-1) for v in (alpha_m, x_m, u))
    if not (len(al) == len(xm) == len(u)):
        raise DataError(f"alpha_m, x_m and u must have the same length, got {len(al)}, "
                        f"{len(xm)}, {len(u)}")
    if len(al) < 10:
        raise DataError(f"the run has {len(al)} swing-up samples; the smoother needs at least 10")
    if not (np.all(np.isfinite(al)) and np.all(np.isfinite(xm)) and np.all(np.isfinite(u))):
        raise DataError("the logged measurements or inputs contain NaN or inf")
    Ts = float(params.design["sample_time"])
    Ad, Bd, Qd = discretise(params, schedule_midpoints(al), Ts, qq)
    R = measurement_covariance(params)
    m0 = np.array([al[0], 0.0, xm[0], 0.0, 0.0])
    # broad prior: the run may start anywhere, with an unknown rate and friction
    P0 = np.diag([R[0, 0] + 1e-6, 1.0, R[1, 1] + 1e-6, 1.0, 1.0])
    ms, Ps, mf, ll = rts_smooth(Ad, Bd, Qd, u, np.column_stack([al, xm]), R, m0, P0)
    std = np.sqrt(np.maximum(np.einsum("kii->ki", Ps), 0.0))
    return ms, std, mf, ll, qq


def smooth_swingup(swingup_result: SimResult, params: Parameters,
                   q: dict[str, float] | None = None) -> SmootherResult:
    """Fixed-interval smoother over the swing-up phase of a logged run.

    Uses only what a rig logs: the applied input u, the measurements alpha_m, x_m (the
    loop's record) and the parameter set (model, noise levels). The truth (``tau_true``
    of the simulated record) is used only to report the error.

    Parameters
    ----------
    swingup_result : SimResult
        From :func:`workbench.sim.simulate_swingup`.
    params : Parameters
        The parameter set the run used (model and measurement noise).
    q : dict, optional
        Overrides of :data:`DEFAULT_Q` (positive finite numbers).

    Raises
    ------
    InputTypeError
        Not a SimResult.
    DataError
        Fewer than 10 swing-up samples.
    DomainError
        A bad process-noise intensity, or an unknown name in ``q``.
    """
    check_type(swingup_result, SimResult, "expected a SimResult of simulate_swingup")
    _check_q(q)
    t0 = _time.perf_counter()
    rec = swingup_result.record
    n = int(np.argmax(swingup_result.phase > 0.5)) if (swingup_result.phase > 0.5).any() \
        else len(swingup_result.time)
    Ts = float(params.design["sample_time"])
    ms, std, mf, ll, qq = smooth_record(rec["alpha_m"][:n], rec["x_m"][:n], rec["u"][:n],
                                        params, q)
    info: dict[str, Any] = {"n_samples": n}
    if "tau_true" in rec:
        tt = rec["tau_true"][:n]
        info["tau_rmse"] = float(np.sqrt(np.mean((ms[:, 4] - tt) ** 2)))
        info["tau_lag_s"] = lag(ms[:, 4], tt, Ts)
        th = swingup_result.estimates[:n, 4]
        info["observer_tau_rmse"] = float(np.sqrt(np.mean((th - tt) ** 2)))
        info["observer_tau_lag_s"] = lag(th, tt, Ts)
        info["true_tau_rms"] = float(np.sqrt(np.mean(tt ** 2)))
        ad = swingup_result.states[:n, 1]
        info["alpha_dot_rmse"] = float(np.sqrt(np.mean((ms[:, 1] - ad) ** 2)))
        info["observer_alpha_dot_rmse"] = float(np.sqrt(np.mean(
            (swingup_result.estimates[:n, 1] - ad) ** 2)))
    info["runtime_s"] = _time.perf_counter() - t0
    return SmootherResult(time=swingup_result.time[:n].copy(), states=ms, std=std, filtered=mf,
                          log_likelihood=ll, q=qq, info=info)


def likelihood_grid(swingup_result: SimResult, params: Parameters,
                    grid: dict[str, tuple] | None = None) -> list[dict[str, Any]]:
    """Log-likelihood of the measurements and error against the truth over a q grid.

    Returns
    -------
    list of dict
        Per grid point: the intensities, ``log_likelihood`` and ``tau_rmse`` (against the
        simulated truth, for information; the choice uses the likelihood only), best
        likelihood first.
    """
    grid = dict(Q_GRID if grid is None else grid)
    names = list(DEFAULT_Q)
    out = []
    for vals in itertools.product(*(grid.get(n, (DEFAULT_Q[n],)) for n in names)):
        q = dict(zip(names, vals))
        sm = smooth_swingup(swingup_result, params, q=q)
        out.append({**q, "log_likelihood": sm.log_likelihood,
                    "tau_rmse": sm.info.get("tau_rmse")})
    return sorted(out, key=lambda d: -d["log_likelihood"])


__all__ = ["DEFAULT_Q", "Q_GRID", "likelihood_grid", "R_FLOOR", "SmootherResult", "batch_solution", "discretise", "lag",
           "measurement_covariance", "rts_smooth", "schedule_midpoints", "smooth_record", "smooth_swingup"]
