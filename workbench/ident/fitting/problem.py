"""The fitting problem shared by compare, ranking and refit.

A :class:`FitProblem` ties a :class:`~workbench.ident.data.measurements.Measurement`, a
parameter set and a set of effects to a simulator, a horizon (simulation or k-step
prediction) and per-channel weights. :meth:`FitProblem.fit` estimates any named
quantities (initial state ``x0.<state>``, nominal parameters ``a``, ``T1``, ...,
effect parameters ``<effect>.<param>``) by bounded nonlinear least squares
(:func:`scipy.optimize.least_squares`, trust-region reflective) with the exact
Jacobian from the simulator's forward sensitivities.

Information criteria use the per-channel residual variances sigma_c^2:
``V = sum_c N ln sigma_c^2``, ``BIC = V + n ln N``. Because residuals of a wrong model
are strongly correlated, comparisons use an effective sample size
``N_eff = N / tau`` with the integrated autocorrelation time
``tau = 1 + 2 sum_{k=1}^{25} rho_k`` of the residual (>= 1):
``BIC_eff = V / tau + n ln N_eff``. Standard errors come from a block-sandwich
covariance (blocks of 0.2 s), so correlated residuals widen the intervals.

With a k-step-prediction horizon each window of k samples restarts from a state
estimate whose error is profiled out: per window the residual is projected onto the
complement of its sensitivity to the window's initial state (variable projection), so
the criterion is a prediction error of the model, not of the state estimator.

:class:`FitProblem` is split by concern: the names, bounds and values of the free
quantities are its base :class:`~workbench.ident.fitting.quantities.FreeQuantities`, the
weighted residuals, scores and covariance its base
:class:`~workbench.ident.fitting.criterion.Criterion`; this module sets the problem up
(simulator, horizon, weights, restart states), simulates it and solves the least-squares
fit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections.abc import Callable, Sequence

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from workbench.errors import OptionError, SolverError
from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.criterion import (TAU_LAGS, Criterion, autocorr_time,
                                               fit_percent, nrmse)
from workbench.ident.fitting.model import GreyBoxModel, pendulum_model
from workbench.ident.fitting.quantities import NOMINAL_BOUNDS, NOMINAL_FREE, FreeQuantities
from workbench.ident.fitting.simulate import Simulator, state_estimate
from workbench.model.params import Parameters
from workbench.protocol import ResultProtocol
from workbench.parallel import one_blas_thread

#: Gauss-Newton passes that fit the prediction windows' restart states under the given
#: model (:func:`restart_states`)
RESTART_ITERATIONS = 3
#: Alternations of a fit that frees more than the initial state: the restart states
#: fitted again under the fit's own model, then the fit repeated from its result
#: (:meth:`FitProblem.alternate`)
ALTERNATIONS = 1


@dataclass
class Horizon(ResultProtocol):
    """How model outputs are computed: ``"simulation"`` (infinite horizon, initial state
    estimated) or ``"prediction"`` (k-step ahead: restarted every ``k`` samples from
    the state estimated from the measurements, so prediction horizons 1..k)."""

    kind: str
    k: int | None = None
    chosen: str = "auto"
    reason: str = ""

    def describe(self, dt: float | None = None) -> str:
        if self.kind == "simulation":
            return "simulation (infinite horizon, initial state estimated)"
        t = f" = {self.k * dt:g} s" if dt else ""
        return (f"{self.k}-step-ahead prediction (restarted every {self.k} samples{t}, each "
                f"window's initial state estimated from the window; horizons 1..{self.k})")

    def to_dict(self, dt=None) -> dict:
        return {"kind": self.kind, "k": self.k, "chosen": self.chosen, "reason": self.reason,
                "description": self.describe(dt)}


#: the prediction window in time constants sqrt(a / g) of the upright pendulum's unstable
#: mode (it grows e^1.5 = 4.5 times over a window): long enough that a missing torque
#: shows as a drift of the prediction, short enough that the window's estimated initial
#: state keeps the fit well conditioned
HORIZON_TIME_CONSTANTS = 1.5
#: bounds of the automatic prediction window [s]
HORIZON_BOUNDS_S = (0.1, 1.0)


def prediction_window_s(params: Parameters | None = None) -> float:
    """Length of the automatic k-step-prediction window [s]:
    :data:`HORIZON_TIME_CONSTANTS` ``* sqrt(a / g)`` within :data:`HORIZON_BOUNDS_S`
    (0.1 s without ``params``)."""
    if params is None:
        return HORIZON_BOUNDS_S[0]
    tc = float(np.sqrt(params.plant["a"] / params.plant["g"]))
    return float(np.clip(HORIZON_TIME_CONSTANTS * tc, *HORIZON_BOUNDS_S))


def choose_horizon(meas: Measurement, horizon: str | int | None = None,
                   k_default_s: float | None = None,
                   diverges: Callable[[], tuple[bool, str]] | None = None,
                   params: Parameters | None = None) -> Horizon:
    """Pick the horizon: simulation when a simulation of the run stays with the
    measurements (hanging, free swings, also those passing the horizontal), k-step
    prediction when it diverges (upright, balancing: the open-loop simulation falls).

    Parameters
    ----------
    meas : Measurement
        The run (its sample interval and angle decide the default).
    horizon : None, "auto", "simulation", "prediction" or int
        int k: k-step prediction; "prediction": k for ``k_default_s``.
    k_default_s : float, optional
        Length of the prediction window [s] when ``horizon`` does not give k (default
        :func:`prediction_window_s` of ``params``).
    diverges : callable, optional
        ``diverges() -> (bool, str)``: whether the model's simulation of the run from
        its estimated initial state diverges, and why (:class:`FitProblem` passes its
        nominal simulation). Consulted only when the pendulum spends time above the
        horizontal; without it such a run gets the prediction horizon.
    params : Parameters, optional
        The model, for the automatic window length.
    """
    if k_default_s is None:
        k_default_s = prediction_window_s(params)
    k_def = max(2, int(round(k_default_s / meas.dt)))
    if horizon is None or horizon == "auto":
        up = float(np.mean(np.cos(meas.alpha) > 0))
        if up <= 0.02:
            return Horizon("simulation", None, "auto",
                           "the pendulum stays below the horizontal (stable experiment)")
        if diverges is not None:
            bad, why = diverges()
            if not bad:
                return Horizon("simulation", None, "auto",
                               f"the pendulum is above the horizontal {100 * up:.3g} % of "
                               f"the run, but the model's simulation of the run stays with "
                               f"the measurements ({why})")
            return Horizon("prediction", k_def, "auto",
                           f"the model's simulation of the run diverges ({why}): "
                           f"k-step prediction")
        return Horizon("prediction", k_def, "auto",
                       f"the pendulum is above the horizontal {100 * up:.3g} % of the run "
                       f"(unstable or closed loop): open-loop simulation would diverge")
    if horizon == "simulation":
        return Horizon("simulation", None, "user")
    if horizon == "prediction":
        return Horizon("prediction", k_def, "user")
    if isinstance(horizon, (int, np.integer)) and not isinstance(horizon, bool):
        if horizon < 1:
            raise OptionError(f"prediction horizon k = {horizon!r}; expected k >= 1")
        return Horizon("prediction", int(horizon), "user")
    raise OptionError(f"horizon = {horizon!r}; expected None, 'auto', 'simulation', "
                      f"'prediction' or an integer k")


def theta_vector(model: GreyBoxModel, params: Parameters,
                 theta_values: dict[str, dict[str, float]] | None = None) -> np.ndarray:
    """The effect-parameter vector of ``model`` (its ``theta_layout``): ``theta_values``
    where given, else the values in ``params``, else the effect's start value.

    Returns
    -------
    numpy.ndarray, shape (len(model.theta_layout),)
    """
    theta_values = theta_values or {}
    out = np.zeros(len(model.theta_layout))
    for j, (en, pn) in enumerate(model.theta_layout):
        eff = model.library.get(en)
        spec = {ps.name: ps for ps in eff.params}[pn]
        if en in theta_values and pn in theta_values[en]:
            out[j] = theta_values[en][pn]
        elif en in params.effects:
            out[j] = params.effects[en][pn]
        else:
            out[j] = eff.start.get(pn, eff.null.get(pn, spec.default))
    return out


_RESTART_CACHE: dict[tuple, np.ndarray] = {}
#: the ranking fits candidates in threads (workbench.ident.fitting.fitpool)
_RESTART_LOCK = threading.Lock()


def restart_states(meas: Measurement, params: Parameters, k: int, weights: dict[str, float],
                   profiled: Sequence[int], n_sub: int | None = None,
                   iterations: int = RESTART_ITERATIONS) -> np.ndarray:
    """Each k-sample prediction window's initial state, fitted to the window under the
    given model (Gauss-Newton per window from the differentiated measurements).

    A fit profiles the windows' initial states out by a projection, which is exact only
    to first order in the restart state's error. Differentiated noisy angles put that
    error at several times the dry friction's smoothing width (alpha_dot at 200 Hz), and
    the nonlinear remainder biases the fitted parameters: the refit of a true dry
    friction went far below its value with an interval excluding it
    (``python analyses/restart_bias.py`` measures it). Fitted once per run and model
    (cached). A fit that moves far from ``params`` needs them fitted under its own
    result, or a near alternative can fit better than the right candidate (``python
    analyses/restart_sharing.py``): :meth:`FitProblem.alternate` does that, and
    ``FitProblem(restart_params=...)`` fits them under another model.

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        The model as given (its effects and values).
    k : int
        Window length [samples].
    weights : dict of str to float
        Scale of each compared output [rad, m].
    profiled : sequence of int
        The states estimated per window (0..3: alpha, alpha_dot, x, x_dot).
    n_sub : int or None
        Runge-Kutta sub-steps per sample (None: the model's, ``substeps(dt)``).
    iterations : int
        Gauss-Newton passes (0: the differentiated measurements).

    Returns
    -------
    numpy.ndarray, shape (ceil(N / k), len(profiled))
    """
    prof = tuple(int(i) for i in profiled)
    model = pendulum_model(tuple(params.effects), params.library)
    n_sub = model.substeps(meas.dt) if n_sub is None else n_sub
    names = sorted(weights)
    # a digest of the data, not Python's 64-bit hash: a collision would hand one run's
    # restart states to another
    digest = hashlib.blake2b(np.ascontiguousarray(meas.outputs).tobytes()
                             + np.ascontiguousarray(meas.u, dtype=float).tobytes(),
                             digest_size=20).hexdigest()
    key = (meas.n, meas.dt, digest, int(k), params.vector().tobytes(),
           repr(sorted((e, sorted(v.items())) for e, v in params.effects.items())),
           tuple((nm, float(weights[nm])) for nm in names), prof, int(n_sub), int(iterations))
    with _RESTART_LOCK:
        hit = _RESTART_CACHE.get(key)
    if hit is not None:
        return hit.copy()
    sim = Simulator(model, meas.dt, n_sub=n_sub)
    exc = meas.excited()
    ch = [i for i, nm in enumerate(model.output_names) if exc.get(nm) and nm in weights]
    w = np.array([weights[model.output_names[i]] for i in ch])
    p = params.vector()
    theta = theta_vector(model, params)
    xhat = state_estimate(meas, model)
    n = meas.n
    resets = (np.arange(n) % k) == 0
    starts = np.flatnonzero(resets)
    nw = starts.size
    pad = nw * k - n
    free = tuple(("xr", i) for i in prof)
    for _ in range(iterations):
        try:
            res = sim.run(xhat[0], meas.u, p, theta, free=free, resets=resets, xhat=xhat,
                          time=meas.time)
        except SolverError:
            break  # a restart state made the model diverge: keep the last estimates
        R = (meas.outputs[:, ch] - res.outputs[:, ch]) / w[None, :]
        S = res.sensitivities[:, ch, :] / w[None, :, None]
        if pad:
            R = np.concatenate([R, np.zeros((pad, len(ch)))])
            S = np.concatenate([S, np.zeros((pad, len(ch), len(prof)))])
        U, sv, Vt = np.linalg.svd(S.reshape(nw, k * len(ch), len(prof)), full_matrices=False)
        keep = sv > 1e-9 * np.maximum(sv[:, :1], 1e-300)
        inv = np.where(keep, 1.0 / np.where(keep, sv, 1.0), 0.0)
        # the per-window Gauss-Newton step pinv(S_w) r_w
        step = np.einsum("wji,wj,wkj,wk->wi", Vt, inv, U, R.reshape(nw, k * len(ch)))
        xhat[np.ix_(starts, prof)] += step
        if not np.all(np.isfinite(step)) or np.max(np.abs(step)) < 1e-12:
            break
    out = xhat[np.ix_(starts, prof)]
    with _RESTART_LOCK:
        if len(_RESTART_CACHE) >= 16:
            _RESTART_CACHE.pop(next(iter(_RESTART_CACHE)))
        _RESTART_CACHE[key] = out.copy()
    return out


@dataclass
class FitResult(ResultProtocol):
    """Outcome of a least-squares fit.

    Attributes
    ----------
    names : list of str
        Free quantities (``x0.alpha``, ``T1``, ``joint_coulomb.m_R0``, ...).
    values, stderr : numpy.ndarray, shape (n,)
        Estimates and standard errors (block-sandwich covariance over blocks of
        0.2 s, so correlated residuals widen the intervals; at least the white-noise
        value).
    ci95 : numpy.ndarray, shape (n, 2)
    corr : numpy.ndarray, shape (n, n)
        Correlation of the estimates.
    p, theta, x0 : numpy.ndarray
        Full nominal vector, effect vector and initial state after the fit.
    outputs, residuals : numpy.ndarray, shape (N, ny)
        Model outputs and measured minus model (``outputs`` is None in the fits a
        ranking keeps for its candidates, see :class:`~workbench.ident.search.ranking.Candidate`).
    states : numpy.ndarray, shape (N, nx), or None
        Model states (None in a ranking candidate's fit).
    sigma2 : dict of str to float
        Residual variance per fitted channel.
    fit_percent, nrmse : dict of str to float
    V, bic, bic_eff : float
        ``V = sum_c N ln sigma_c^2``, ``bic = V + n ln N`` and the BIC with the
        effective sample size, ``bic_eff = V / tau + n ln N_eff`` (the ranking's
        score is the difference of these between a candidate and the base fit).
    tau, n_eff : float
        Integrated autocorrelation time of the residual (largest over the channels)
        and ``N_eff = N / tau``.
    n_params, n_samples : int
    """

    names: list[str]
    values: np.ndarray
    stderr: np.ndarray
    ci95: np.ndarray
    corr: np.ndarray
    p: np.ndarray
    theta: np.ndarray
    x0: np.ndarray
    outputs: np.ndarray
    residuals: np.ndarray
    states: np.ndarray
    sigma2: dict[str, float]
    fit_percent: dict[str, float]
    nrmse: dict[str, float]
    V: float
    bic: float
    bic_eff: float
    tau: float
    n_eff: float
    n_params: int
    n_samples: int
    effects: tuple[str, ...] = ()
    success: bool = True
    message: str = ""
    nfev: int = 0
    #: alternations of the restart states this fit went through (0: the problem's)
    alternations: int = 0

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def to_dict(self) -> dict[str, Any]:
        """The estimates with their intervals, the fit per output and the criteria
        (the series of outputs and residuals left out)."""
        return {"effects": list(self.effects), "parameters": self.parameters(),
                "fit_percent": dict(self.fit_percent), "nrmse": dict(self.nrmse),
                "sigma2": dict(self.sigma2), "V": self.V, "bic": self.bic,
                "bic_eff": self.bic_eff, "tau": self.tau, "n_eff": self.n_eff,
                "n_params": self.n_params, "n_samples": self.n_samples,
                "success": bool(self.success), "message": self.message, "nfev": self.nfev,
                "alternations": self.alternations}

    def parameters(self) -> dict[str, dict[str, float]]:
        """Estimated quantities with standard errors and 95 % intervals."""
        return {n: {"value": float(v), "stderr": float(s), "ci95": [float(a), float(b)]}
                for n, v, s, (a, b) in zip(self.names, self.values, self.stderr, self.ci95)}


def _count(name: str, v) -> int:
    """An option that counts passes: an integer >= 0 (not a bool)."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise OptionError(f"{name} = {v!r}; expected an integer >= 0")
    return int(v)


def _check_weights(weights, channels, outputs) -> None:
    """Weights must name exactly the fitted channels, each a positive finite scale."""
    if not isinstance(weights, dict):
        raise OptionError(f"weights = {weights!r}; expected a dict of channel name to scale")
    missing = [c for c in channels if c not in weights]
    extra = [k for k in weights if k not in channels]
    if missing or extra:
        why = []
        if missing:
            why.append(f"missing {missing}")
        if extra:
            unexcited = [k for k in extra if k in outputs]
            why.append(f"unexpected {extra}"
                       + (f" ({unexcited} not excited in this run, so not fitted)"
                          if unexcited else ""))
        raise OptionError(f"weights keys {list(weights)}: {', '.join(why)}; expected exactly "
                          f"the fitted channels {list(channels)}")
    for c in channels:
        v = weights[c]
        if not (isinstance(v, (int, float, np.floating, np.integer)) and np.isfinite(v)
                and v > 0):
            raise OptionError(f"weights[{c!r}] = {v!r}; expected a positive finite scale "
                              f"[output unit]")


class FitProblem(FreeQuantities, Criterion):
    """Measured run + model + horizon: residuals, Jacobians, fits.

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        Nominal values and the effects (and values) of the model.
    effects : sequence of str, optional
        Effects of the model (default: those in ``params``); effects not in ``params``
        start at their ``start`` values.
    horizon : Horizon or spec for :func:`choose_horizon`
    weights : dict of str to float, optional
        Scale [output unit] dividing each channel's residual (default: its std).
    n_sub : int or None
        Runge-Kutta sub-steps per sample (None: the model's, ``substeps(dt)``: one, or
        finer where an effect clips a state).
    mask : array_like of bool, shape (N,), optional
        Samples whose residuals the fit and the information criteria use (default
        all); the outputs and fit percents are always computed for the whole run.
    restart_iterations : int
        Gauss-Newton passes fitting the prediction windows' restart states under
        ``params`` (:func:`restart_states`; 0: the differentiated measurements).
    restart_params : Parameters, optional
        The model the restart states are fitted under (default ``params``).
    alternations : int
        Default of :meth:`fit`'s ``alternations``: how often a fit that frees more than
        the initial state refits the restart states under its own result and repeats
        (:meth:`alternate`; 0: every fit keeps the states fitted under
        ``restart_params``, where a candidate far from that model can lose to a near
        alternative, ``python analyses/restart_sharing.py``).

    Notes
    -----
    With a prediction horizon the states ``alpha, alpha_dot, x, x_dot`` at every
    restart are profiled out (:meth:`_weighted`); a carriage that neither moves nor is
    commanded (free swing) keeps ``x, x_dot`` fixed.
    """

    def __init__(self, meas: Measurement, params: Parameters, effects=None, horizon=None,
                 weights: dict[str, float] | None = None, n_sub: int | None = None,
                 theta_values: dict[str, dict[str, float]] | None = None, mask=None,
                 restart_iterations: int = RESTART_ITERATIONS,
                 restart_params: Parameters | None = None, alternations: int = ALTERNATIONS):
        self.alternations = _count("alternations", alternations)
        self.restart_iterations = _count("restart_iterations", restart_iterations)
        if restart_params is not None and not isinstance(restart_params, Parameters):
            raise OptionError(f"restart_params = {type(restart_params).__name__}; expected "
                              f"a Parameters or None")
        self._restart_params = params if restart_params is None else restart_params
        self.meas = meas
        self.params = params
        self.effects = tuple(params.effects) if effects is None else tuple(effects)
        self.model = pendulum_model(self.effects, params.library)
        self.sim = Simulator(self.model, meas.dt, n_sub=n_sub)
        exc = meas.excited()
        self.channels = [i for i, nm in enumerate(self.model.output_names) if exc.get(nm)]
        if not self.channels:
            raise SolverError(f"{meas.source}: neither alpha nor x moves; nothing to compare")
        self.channel_names = [self.model.output_names[i] for i in self.channels]
        # a carriage that neither moves nor is commanded stays where it is: its states
        # are not estimated (a free swing must not buy fit with an invented kick)
        self.carriage_fixed = not (exc["x"] or exc["u"])
        self.p0 = params.vector()
        self.theta0 = theta_vector(self.model, params, theta_values)
        self.xhat = state_estimate(meas, self.model)
        self.x0_guess = self.xhat[0].copy()
        if self.carriage_fixed:
            self.x0_guess[3] = 0.0
        self.horizon = horizon if isinstance(horizon, Horizon) else \
            choose_horizon(meas, horizon, diverges=self._nominal_diverges, params=params)
        if weights is None:
            weights = {nm: max(float(np.std(meas.outputs[:, i])), 1e-9)
                       for i, nm in zip(self.channels, self.channel_names)}
        else:
            _check_weights(weights, self.channel_names, self.model.output_names)
        self.weights = {nm: float(weights[nm]) for nm in self.channel_names}
        self._w = np.array([self.weights[nm] for nm in self.channel_names])
        if self.horizon.kind == "prediction":
            k = self.horizon.k
            self.resets = (np.arange(meas.n) % k) == 0
            self._refine_restarts(restart_iterations)
        else:
            self.resets = None
        if mask is None:
            self.mask = np.ones(meas.n, dtype=bool)
        else:
            self.mask = np.asarray(mask, dtype=bool).reshape(-1)
            if self.mask.shape != (meas.n,) or self.mask.sum() < 10:
                raise OptionError(f"mask of shape {np.shape(mask)} with "
                                  f"{int(self.mask.sum())} samples; expected {meas.n} "
                                  f"booleans, at least 10 of them true")

    def _nominal_diverges(self) -> tuple[bool, str]:
        """Whether the nominal simulation of the run diverges: it leaves the measured
        range, becomes non-finite, or its sensitivity to the initial angle grows
        exponentially (by more than 20 times from the first to the second half of the
        run, to above 100; a stable or swinging pendulum's grows at most linearly)."""
        try:
            res = self.sim.run(self.x0_guess, self.meas.u, self.p0, self.theta0,
                               free=(("x0", 0),))
        except SolverError:
            return True, "non-finite state or sensitivity"
        a_sim, a = res.outputs[:, 0], self.meas.alpha
        lo, hi = float(a.min()), float(a.max())
        out = (a_sim < lo - 0.5) | (a_sim > hi + 0.5)
        if out.any():
            k = int(np.flatnonzero(out)[0])
            return True, (f"the simulated angle leaves the measured range "
                          f"[{lo:.3g}, {hi:.3g}] rad by more than 0.5 rad at "
                          f"t = {self.meas.time[k] - self.meas.time[0]:.3g} s")
        S = np.abs(res.sensitivities[:, 0, 0])
        h = S.size // 2
        s1, s2 = float(S[:h].max()), float(S[h:].max())
        if s2 > 100 and s2 > 20 * s1:
            return True, (f"its sensitivity to the initial angle grows exponentially "
                          f"({s1:.3g} in the first half of the run, {s2:.3g} in the second)")
        return False, (f"simulated angle within 0.5 rad of the measured range, its "
                       f"sensitivity to the initial angle at most {max(s1, s2):.3g}")

    def better_state(self, states: Sequence[np.ndarray], p: np.ndarray | None = None,
                     theta: np.ndarray | None = None) -> np.ndarray:
        """Of several initial states, the one whose simulation fits the data best.

        A candidate's fit starts from the initial state of the current model's fit; when
        that model is far off, its fitted initial state is too (a carriage velocity of
        -3.7 m/s and a swing rate of 7 rad/s at rest, compensating a hidden acceleration
        limit: ``truth_run("hanging", 9100, "acceleration_limit", 1, rates=(200, 500),
        max_samples=5000)``), and the fit of the right effect stalls there. Fits start
        from whichever of ``states`` (e.g. that state and :attr:`x0_guess`, the state
        read off the measurements) has the lower cost ``V`` at the starting values.

        Parameters
        ----------
        states : sequence of numpy.ndarray, each shape (nx,)
        p : numpy.ndarray, shape (n_p,), optional
        theta : numpy.ndarray, shape (n_theta,), optional
            Nominal and effect values of the comparison (default: the problem's).

        Returns
        -------
        numpy.ndarray, shape (nx,)
            A copy of the best state (the first when every simulation diverges).
        """
        if not len(states):
            raise OptionError("states is empty; expected at least one initial state")
        best, cost = np.asarray(states[0], float), np.inf
        for x in states:
            x = np.asarray(x, float)
            try:
                v = self.evaluate(p=p, theta=theta, x0=x).V
            except SolverError:
                continue
            if v < cost:
                best, cost = x, v
        return best.copy()

    # -- evaluation --------------------------------------------------------------------

    def simulate(self, p=None, theta=None, x0=None, free=()):
        p = self.p0 if p is None else p
        theta = self.theta0 if theta is None else theta
        x0 = self.x0_guess if x0 is None else x0
        return self.sim.run(x0, self.meas.u, p, theta, free=free, resets=self.resets,
                            xhat=self.xhat if self.resets is not None else None,
                            time=self.meas.time)

    def evaluate(self, names=(), values=(), p=None, theta=None, x0=None) -> FitResult:
        """A :class:`FitResult` for given values (no optimisation)."""
        return self.fit(names, start=dict(zip(names, values)), p=p, theta=theta, x0=x0,
                        max_nfev=0)

    @one_blas_thread
    def fit(self, names, start: dict[str, float] | None = None, p=None, theta=None, x0=None,
            max_nfev: int = 50, ftol: float = 1e-8,
            alternations: int | None = None) -> FitResult:
        """Estimate the named quantities by bounded least squares.

        Parameters
        ----------
        names : sequence of str
            Free quantities; the rest keep the values of ``p``, ``theta``, ``x0``
            (default: the problem's).
        start : dict, optional
            Starting values (default: current values).
        max_nfev : int
            Maximum number of function evaluations per pass (0: evaluate only).
        alternations : int, optional
            Passes of :meth:`alternate` after the fit (default: the problem's).

        Returns
        -------
        FitResult
        """
        alt = self.alternations if alternations is None else _count("alternations",
                                                                    alternations)
        fr = self._solve(names, start, p, theta, x0, max_nfev, ftol)
        return self.alternate(fr, max_nfev=max_nfev, ftol=ftol, alternations=alt)

    def alternate(self, fit: FitResult, max_nfev: int = 50, ftol: float = 1e-8,
                  alternations: int = 1, weights: dict[str, float] | None = None
                  ) -> FitResult:
        """Refit the prediction windows' restart states under ``fit``'s own model and
        repeat the fit from ``fit`` (``alternations`` times).

        The restart states are fitted under the model the problem was built on. A fit
        that moves far from it (a candidate effect, a refitted value) is then judged
        with states that suit another model, and a near alternative can fit better than
        the right candidate: a balancing run with a clear rod inertia named ``plant.a``
        on 5 of 5 runs with shared states and the rod inertia on 5 of 5 after one
        alternation (``python analyses/restart_sharing.py``). One alternation puts every
        fit on states fitted under (nearly) its own model, as the given model's states
        are under the given model.

        Returns ``fit`` unchanged in simulation, when it frees only the initial state,
        with ``max_nfev = 0``, or when the repeated fit diverges. The problem's own
        restart states and weights are left as they are.

        Parameters
        ----------
        fit : FitResult
            A fit of this problem.
        max_nfev : int
            Evaluations allowed to each repeated fit.
        alternations : int
            Passes.
        weights : dict of str to float, optional
            Channel weights [rad, m] of the repeated fits (default: the problem's). The
            criterion V is free of the weights, but the least-squares path is not: a
            ranking passes each candidate's maximum-likelihood weights, so that a
            candidate which mends a channel the given model spoilt is fitted with that
            channel's weight at its own (smaller) misfit, as the given model's fit is
            at its own.

        Returns
        -------
        FitResult
            With ``alternations`` set and ``nfev`` summed over the passes.
        """
        prof = self.profiled()
        if (not prof or max_nfev <= 0 or alternations <= 0
                or all(nm.startswith("x0.") for nm in fit.names)):
            return fit
        rows = np.flatnonzero(self.resets)
        kept = self.xhat[np.ix_(rows, prof)].copy()
        kept_w = (dict(self.weights), self._w)
        if weights is not None:
            _check_weights(weights, self.channel_names, self.model.output_names)
            self.weights = {nm: float(weights[nm]) for nm in self.channel_names}
            self._w = np.array([self.weights[nm] for nm in self.channel_names])
        out, nfev = fit, fit.nfev
        try:
            for _ in range(alternations):
                st = restart_states(self.meas, self.params_with(out), self.horizon.k,
                                    self.weights, prof, self.sim.n_sub,
                                    self.restart_iterations)
                self.xhat[np.ix_(rows, prof)] = st
                try:
                    nxt = self._solve(out.names, dict(zip(out.names, out.values)), out.p,
                                      out.theta, out.x0, max_nfev, ftol)
                except SolverError:
                    break  # the fit under the earlier states stands
                nfev += nxt.nfev
                out = dataclasses.replace(nxt, alternations=out.alternations + 1, nfev=nfev)
        finally:
            self.xhat[np.ix_(rows, prof)] = kept
            self.weights, self._w = kept_w
        return out

    def _solve(self, names, start, p, theta, x0, max_nfev, ftol) -> FitResult:
        """One bounded least-squares fit under the problem's current restart states."""
        names = list(names)
        start = start or {}
        free = tuple(self._decode(nm) for nm in names)
        extra = [k for k in start if k not in names]
        if extra:
            raise OptionError(f"start values for {extra}, which are not estimated; the "
                              f"estimated quantities are {names}")
        lo = np.array([self.bounds(nm)[0] for nm in names], float)
        hi = np.array([self.bounds(nm)[1] for nm in names], float)
        z0 = np.array([start.get(nm, self.current(nm, p, theta, x0)) for nm in names], float)
        z0 = np.clip(z0, lo, hi)
        # a start exactly on a bound stalls the trust-region-reflective scaling (its
        # distance to the bound is zero): move it inwards by a small step
        for j, nm in enumerate(names):
            step = self._nudge(nm)
            if z0[j] <= lo[j]:
                z0[j] = min(lo[j] + step, 0.5 * (lo[j] + hi[j]))
            elif z0[j] >= hi[j]:
                z0[j] = max(hi[j] - step, 0.5 * (lo[j] + hi[j]))
        ch = self.channels
        nch = len(ch)
        n = self.meas.n
        nz = len(names)
        prof = self.profiled()
        fr_all = tuple(("xr", i) for i in prof) + free
        m = self.mask.astype(float)[:, None]
        cache = {}

        def run(z):
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                pp, tt, xx = self._assemble(names, z, p, theta, x0)
                try:
                    res = self.simulate(pp, tt, xx, free=fr_all if (nz or prof) else ())
                except SolverError:
                    res = None
                cache[key] = None if res is None else (res, *self._weighted(res, len(prof)))
            return cache[key]

        big = 1e3

        def fun(z):
            r = run(z)
            if r is None:
                return np.full(n * nch, big)
            return (r[1] * m).ravel()

        def jac(z):
            r = run(z)
            if r is None:
                return np.zeros((n * nch, nz))
            return (r[2] * m[:, :, None]).reshape(-1, nz)

        success, message, nfev = True, "evaluated", 0
        z0 = np.asarray(z0, float)
        if names and max_nfev > 0:
            try:
                sol = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf",
                                    x_scale="jac", max_nfev=max_nfev, ftol=ftol, xtol=1e-10,
                                    gtol=1e-10)
            except ValueError as exc:
                raise SolverError(f"least squares failed for {names}: {exc}") from None
            z = sol.x
            success, message, nfev = bool(sol.status > 0), str(sol.message), int(sol.nfev)
        else:
            z = z0
        pp, tt, xx = self._assemble(names, z, p, theta, x0)
        r = run(z)
        if r is None:
            raise SolverError(f"the simulation diverged for {dict(zip(names, z))}")
        res, Rw, Jw = r
        resid = self.raw_residuals(res.outputs)
        resid[:, ch] = Rw * self._w[None, :]
        outputs = self.meas.outputs - resid
        sc = self.score(resid, nz)
        if nz:
            J = jac(z)
            rw = fun(z)
            dof = max(1, int(self.mask.sum()) * nch - nz - len(prof) * self.n_windows())
            s2w = float(rw @ rw) / dof
            JtJ = J.T @ J
            try:
                bread = np.linalg.pinv(JtJ, rcond=1e-12)
                cov = bread @ self._block_meat(J, rw, nz, s2w) @ bread
            except np.linalg.LinAlgError:
                cov = np.full((nz, nz), np.nan)
            se = np.sqrt(np.maximum(np.diag(cov), 0))
            with np.errstate(invalid="ignore", divide="ignore"):
                corr = cov / np.outer(se, se)
        else:
            se = np.zeros(0)
            corr = np.zeros((0, 0))
        fits = {nm: fit_percent(self.meas.outputs[:, i], outputs[:, i])
                for i, nm in zip(ch, self.channel_names)}
        nr = {nm: nrmse(self.meas.outputs[:, i], outputs[:, i])
              for i, nm in zip(ch, self.channel_names)}
        return FitResult(names=names, values=np.asarray(z, float), stderr=se,
                         ci95=np.column_stack([z - 1.96 * se, z + 1.96 * se]) if nz
                         else np.zeros((0, 2)),
                         corr=corr, p=pp, theta=tt, x0=xx, outputs=outputs,
                         residuals=resid, states=res.states, sigma2=sc["sigma2"],
                         fit_percent=fits, nrmse=nr, V=sc["V"], bic=sc["bic"],
                         bic_eff=sc["bic_eff"], tau=sc["tau"],
                         n_eff=sc["n_eff"], n_params=nz, n_samples=int(self.mask.sum()),
                         effects=self.effects, success=success, message=message, nfev=nfev)

    def gradient_check(self, name: str, rel_step: float = 1e-6) -> dict[str, float]:
        """The criterion's gradient in one quantity, from the sensitivities the fit uses
        and by central differences, at the problem's current values.

        Parameters
        ----------
        name : str
            A free quantity (``a``, ``joint_coulomb.m_R0``, ``x0.alpha``, ...).
        rel_step : float
            Difference step relative to the value (at least ``rel_step * 1e-3``).

        Returns
        -------
        dict
            ``analytic`` and ``finite_difference``: d(0.5 sum r_w^2)/d(name) of the
            weighted (and, in prediction, projected) residuals r_w; ``cosine``: the cosine
            between the two Jacobian columns (1: they agree).
        """
        if not (isinstance(rel_step, (int, float)) and 0 < rel_step < 1e-2):
            raise OptionError(f"rel_step = {rel_step!r}; expected a float in (0, 0.01)")
        kind, i = self._decode(name)
        prof = self.profiled()
        free = tuple(("xr", j) for j in prof) + ((kind, i),)

        def weighted(v):
            pp, tt, xx = self._assemble([name], [v])
            return self._weighted(self.simulate(pp, tt, xx, free=free), len(prof))

        v0 = self.current(name)
        R, J = weighted(v0)
        h = rel_step * max(abs(v0), 1e-3)
        fd = (weighted(v0 + h)[0] - weighted(v0 - h)[0]) / (2 * h)
        m = self.mask.astype(float)[:, None]
        Ja, R = J[:, :, 0] * m, R * m
        fd = fd * m
        return {"analytic": float(np.sum(R * Ja)), "finite_difference": float(np.sum(R * fd)),
                "cosine": float(np.sum(Ja * fd) / max(np.linalg.norm(Ja) * np.linalg.norm(fd),
                                                      1e-300))}

    def _refine_restarts(self, iterations: int) -> None:
        """Restart each prediction window from the least-squares initial state of the
        window under the given model (or ``restart_params``; :func:`restart_states`), not
        from the differentiated measurements."""
        prof = self.profiled()
        if not prof:
            return
        st = restart_states(self.meas, self._restart_params, self.horizon.k, self.weights,
                            prof, self.sim.n_sub, iterations)
        self.xhat[np.ix_(np.flatnonzero(self.resets), prof)] = st


__all__ = ["ALTERNATIONS", "FitProblem", "FitResult", "HORIZON_BOUNDS_S", "HORIZON_TIME_CONSTANTS",
           "RESTART_ITERATIONS",
           "Horizon", "NOMINAL_BOUNDS", "NOMINAL_FREE", "TAU_LAGS", "autocorr_time",
           "choose_horizon", "fit_percent", "nrmse", "prediction_window_s", "restart_states",
           "theta_vector"]
