"""Gaussian-process model of the friction term tau_R(alpha_dot) (Sect. 5.1 and 6).

:class:`FrictionGP` wraps scikit-learn's ``GaussianProcessRegressor`` with the
squared-exponential kernel (40), ``ConstantKernel * RBF + WhiteKernel`` (sigma_f^2,
length scale lambda, observation noise sigma_eps^2 of (39)), and a zero prior mean as
in (39) (``normalize_y=False``). Hyperparameters maximise the log marginal likelihood
(scikit-learn's L-BFGS-B with restarts from a seeded random generator). The inputs are
the observer's estimates alpha_dot_hat and the targets its estimates tau_R_hat, as in
Sect. 6. Optionally ``kernel="se+linear"`` adds a ``DotProduct`` term (a linear trend
for the viscous part of (2)), and ``kernel="se+basis"`` the explicit basis
[alpha_dot, tanh(alpha_dot/eps)] (viscous plus smoothed Coulomb friction) fitted jointly
with the SE GP on the residual (:mod:`workbench.gp.basis`, Rasmussen and Williams
Sect. 2.7), both reported beside the paper's kernel.

``mean_law=(theta_v, theta_c, eps)`` makes a fixed friction law the GP's prior mean
(fitted beforehand, e.g. to the whole logged swing-up by
:func:`workbench.sim.greybox.fit_friction_law`): the kernel then learns only the
residual y - law(X), and ``law_posterior`` (the law's posterior: weighted alternatives
with their coefficient covariances) adds the law's own uncertainty to the predictive
variance. ``fit(X, y, y_var=...)`` takes the known variance of each target
(heteroscedastic noise, e.g. a smoother's posterior variance) on top of the fitted
white noise.

The predictor is exported to CasADi (:meth:`FrictionGP.casadi_functions`) for the
simulation loop. Far from the training inputs the SE kernel's variance returns to the
prior sigma_f^2 and the mean to 0; :meth:`FrictionGP.predict` warns with
:class:`ExtrapolationWarning` when a query lies more than ``extrapolation_margin``
length scales outside the training inputs.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from threadpoolctl import threadpool_limits

from workbench.errors import DataError, DomainError, InputTypeError, OptionError, WorkbenchError
from workbench.gp.export import DEFAULT_LOOP_FORM, chebyshev_vector, exact_functions, loop_vector
from workbench.model import symbolic
import casadi as ca
from scipy.linalg import cho_solve, solve_triangular
from workbench.gp.export import (
    CHEB_COEFFS, CHEB_HEADER, NO_WARP, blend_coefficients, chebyshev_from,
)
from workbench.gp.basis import BasisGPModel
from workbench.validate import check_count, is_integer, is_real

if TYPE_CHECKING:      # annotations only
    from sklearn.gaussian_process.kernels import Kernel
    from workbench.model.params import Parameters

KERNELS: tuple[str, ...] = ("se", "se+linear", "se+basis")
SUBSAMPLING: tuple[str, ...] = ("time", "stratified")
#: Tolerances [rad/s^2] tried in turn for the Chebyshev loop form of the se+basis GP.
BASIS_LOOP_TOLERANCES: tuple[float, ...] = (1e-9, 1e-6, 1e-4)


#: Relative distance to a search bound under which a fitted hyperparameter counts as at the
#: bound (1 %, i.e. |log(value / bound)| < log(1.01)).
BOUND_TOL = 0.01
#: scikit-learn's kernel parameter -> the name in ``FrictionGP.hyperparameters_``.
_HYPER_NAMES = {"constant_value": "signal_std", "length_scale": "length_scale",
                "noise_level": "noise_std", "sigma_0": "linear_sigma_0"}


class ExtrapolationWarning(UserWarning):
    """A GP prediction far outside the training inputs (large variance, mean -> 0)."""


def make_kernel(name: str) -> Kernel:
    """The scikit-learn kernel for ``name`` in :data:`KERNELS` (initial values, bounds)."""
    from sklearn.gaussian_process import kernels as K

    se = K.ConstantKernel(0.1, (1e-6, 1e2)) * K.RBF(1.0, (1e-3, 1e2))
    white = K.WhiteKernel(1e-4, (1e-12, 1e0))
    if name == "se":
        return se + white
    if name == "se+linear":
        return se + K.DotProduct(0.1, (1e-6, 1e1)) + white
    if name == "se+basis":
        raise OptionError("kernel 'se+basis' is an explicit-basis model "
                          "(workbench.gp.basis.BasisGPModel), not a scikit-learn kernel")
    raise OptionError(f"unknown kernel {name!r}; expected one of {list(KERNELS)}")


class FrictionGP:
    """GP regression of tau_R [rad/s^2] on alpha_dot [rad/s] (scikit-learn conventions).

    Parameters
    ----------
    kernel : {"se", "se+linear"}
        ``"se"`` is the paper's kernel (40) plus the observation noise of (39).
    n_train : int
        Training points kept from the data (subsampled when there are more).
    subsample : {"time", "stratified"}
        ``"time"``: evenly spaced in the data's order (time); ``"stratified"``: evenly
        spaced in sorted input order (covers the input range uniformly).
    n_restarts : int
        Extra random restarts of the marginal-likelihood optimiser (integer >= 0).
    random_state : int
        Seed of the restarts (integer >= 0; None is refused so that every fit is
        reproducible from its reported seed).
    extrapolation_margin : float
        Warn when a query is more than this many length scales outside the training
        inputs (finite, >= 0).
    blend_std : float or None
        Standard deviation [rad/s^2] of the observer estimate's error. When given, the
        loop's GP-based compensation blends toward the observer's estimate by the GP's
        latent variance: tau = mu + w (tau_hat - mu), w = var / (var + blend_std^2)
        (:func:`workbench.gp.export.loop_tau_cheb`). None: the GP mean alone (the paper).
    mean_law : (float, float, float) or None
        A fixed prior mean theta_v z + theta_c tanh(z / eps) (theta_v [1/s], theta_c
        [rad/s^2], eps > 0 [rad/s]); the kernel models the residual. Not with
        ``"se+basis"`` (which fits its own basis).
    law_posterior : sequence of (w, theta_v, theta_c, eps, cov) or None
        The law's posterior as weighted alternatives (weights w >= 0 summing to 1, cov
        the 2 x 2 covariance of (theta_v, theta_c)); the predictive variance gains
        sum_i w_i [(law_i(z) - mean_law(z))^2 + h_i(z)^T cov_i h_i(z)], h = [z, tanh(z/eps)].
        Needs ``mean_law``.

    Attributes
    ----------
    model_ : sklearn.gaussian_process.GaussianProcessRegressor
    X_train_, y_train_ : numpy.ndarray, shapes (n, 1) and (n,)
    n_train_ : int
    hyperparameters_ : dict
        ``signal_std`` sigma_f [rad/s^2], ``length_scale`` lambda [rad/s],
        ``noise_std`` sigma_eps [rad/s^2] (and ``linear_sigma_0`` for "se+linear").
    log_marginal_likelihood_ : float
    input_range_ : (float, float)
        Smallest and largest training input [rad/s].
    at_bounds_ : list of str
        Names (as in ``hyperparameters_``) of the fitted hyperparameters that lie at or
        within :data:`BOUND_TOL` (relative) of a bound of the optimiser's search box: the
        optimum there is a bound, not a maximum of the likelihood.
    at_bounds_detail_ : dict
        For each of ``at_bounds_``: ``side`` ("lower"/"upper"), ``bound`` and ``value``
        (scikit-learn's parameter: variance for signal and noise) and its ``sklearn_name``.
    fit_warnings_ : list of str
        Warnings scikit-learn raised during the fit (kept, not shown).
    """

    def __init__(self, kernel: str = "se", n_train: int = 300, subsample: str = "time",
                 n_restarts: int = 2, random_state: int = 0, extrapolation_margin: float = 1.0,
                 blend_std: float | None = None, mean_law: tuple | None = None,
                 law_posterior: Any = None):
        self.kernel = kernel
        self.n_train = n_train
        self.subsample = subsample
        self.n_restarts = n_restarts
        self.random_state = random_state
        self.extrapolation_margin = extrapolation_margin
        self.blend_std = blend_std
        self.mean_law = mean_law
        self.law_posterior = law_posterior

    # ------------------------------------------------------------------ fit
    def fit(self, X, y, y_var=None) -> "FrictionGP":
        """Fit on inputs ``X`` (alpha_dot_hat, shape (N,) or (N, 1)) and targets ``y``.

        Parameters
        ----------
        X : array_like, shape (N,) or (N, 1)
            [rad/s].
        y : array_like, shape (N,)
            [rad/s^2].
        y_var : array_like, shape (N,), optional
            Known variance of each target [rad^2/s^4] (e.g. a smoother's posterior
            variance), added to the kernel matrix's diagonal beside the fitted white
            noise. Not with ``"se+basis"``.

        Raises
        ------
        OptionError
            Unknown kernel or subsampling; ``y_var`` or ``mean_law`` with ``"se+basis"``.
        DataError
            Fewer than 3 points, shape mismatch or non-finite values (also of ``y_var``,
            or a negative variance).
        """
        from sklearn.gaussian_process import GaussianProcessRegressor

        if self.subsample not in SUBSAMPLING:
            raise OptionError(f"unknown subsample {self.subsample!r}; expected one of "
                              f"{list(SUBSAMPLING)}")
        if self.kernel not in KERNELS:
            raise OptionError(f"unknown kernel {self.kernel!r}; expected one of {list(KERNELS)}")
        check_count(self.n_train, "n_train", lo=3)
        self._check_settings()
        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float).reshape(-1)
        if X.ndim == 1:
            X = X[:, None]
        if X.ndim != 2 or X.shape[1] != 1 or X.shape[0] != y.shape[0]:
            raise DataError(f"X must have shape (N,) or (N, 1) matching y of shape ({y.shape[0]},); "
                            f"got X {X.shape}")
        if X.shape[0] < 3:
            raise DataError(f"need at least 3 training points, got {X.shape[0]}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
            raise DataError("training data contain NaN or inf")
        var = self._check_y_var(y_var, y.shape[0])
        idx = self._subsample(X[:, 0])
        Xt, yt = X[idx], y[idx]
        if self.kernel == "se+basis":
            gpr = BasisGPModel(n_restarts=int(self.n_restarts),
                               random_state=int(self.random_state))
        else:
            gpr = GaussianProcessRegressor(kernel=make_kernel(self.kernel), normalize_y=False,
                                           alpha=1e-10 if var is None else 1e-10 + var[idx],
                                           n_restarts_optimizer=int(self.n_restarts),
                                           random_state=int(self.random_state))
        with warnings.catch_warnings(record=True) as caught, threadpool_limits(1):
            # sklearn's warnings are kept in fit_warnings_ and the bound hits of the
            # result in at_bounds_ (reported by the callers) instead of being printed;
            # one BLAS thread: for n ~ 300 threading only adds contention (100x slower
            # Cholesky factorisations on a loaded 2-core machine)
            warnings.simplefilter("always")
            gpr.fit(Xt, yt - self._law(Xt[:, 0]))
        self.fit_warnings_ = sorted({str(w.message) for w in caught})
        self.model_ = gpr
        self.X_train_ = Xt
        self.y_train_ = yt
        self.n_train_ = int(len(idx))
        self.log_marginal_likelihood_ = float(gpr.log_marginal_likelihood_value_)
        self.input_range_ = (float(Xt.min()), float(Xt.max()))
        self.hyperparameters_ = self._hyper()
        self.at_bounds_detail_ = self._bound_hits()
        self.at_bounds_ = list(self.at_bounds_detail_)
        self._sorted = np.sort(Xt[:, 0])
        self.y_var_ = None if var is None else var[idx]
        return self

    def _check_y_var(self, y_var, n: int) -> np.ndarray | None:
        if y_var is None:
            return None
        if self.kernel == "se+basis":
            raise OptionError("y_var (known target variances) is not available for the "
                              "se+basis kernel; use 'se' or 'se+linear'")
        v = np.asarray(y_var, dtype=float).reshape(-1)
        if v.shape[0] != n:
            raise DataError(f"y_var must have shape ({n},) like y, got {np.shape(y_var)}")
        bad = ~np.isfinite(v) | (v < 0)
        if bad.any():
            raise DataError(f"y_var must hold finite variances >= 0 [rad^2/s^4]; got "
                            f"{float(v[bad][0])!r} at index {int(np.flatnonzero(bad)[0])}")
        return v

    def _law(self, z: np.ndarray) -> np.ndarray:
        """The fixed prior mean at ``z`` (0 without ``mean_law``)."""
        z = np.asarray(z, dtype=float)
        if self.mean_law is None:
            return np.zeros_like(z)
        tv, tc, eps = self.mean_law
        return tv * z + tc * np.tanh(z / eps)

    def law_variance(self, X) -> np.ndarray:
        """The law's share of the predictive variance at ``X`` [rad^2/s^4] (0 without
        ``law_posterior``)."""
        z = np.asarray(X, dtype=float).reshape(-1)
        if self.law_posterior is None:
            return np.zeros_like(z)
        mean = self._law(z)
        out = np.zeros_like(z)
        for w, tv, tc, eps, cov in self.law_posterior:
            h = np.vstack([z, np.tanh(z / eps)])
            c = np.asarray(cov, dtype=float)
            spread = tv * z + tc * np.tanh(z / eps) - mean
            out += w * (spread ** 2 + np.einsum("in,ij,jn->n", h, c, h))
        return out

    def _check_settings(self) -> None:
        for name in ("n_restarts", "random_state"):
            v = getattr(self, name)
            if not is_integer(v):
                raise InputTypeError(f"{name} = {v!r} must be a non-negative integer, got "
                                     f"{type(v).__name__}")
            if not 0 <= int(v) < 2 ** 32:
                raise OptionError(f"{name} = {v!r} must lie in [0, 2**32)")
        m = self.extrapolation_margin
        if not is_real(m):
            raise InputTypeError(f"extrapolation_margin = {m!r} must be a real number of "
                                 f"length scales, got {type(m).__name__}")
        if not (np.isfinite(m) and m >= 0):
            raise DomainError(f"extrapolation_margin = {m!r} must be a finite number >= 0")
        b = self.blend_std
        if b is not None and (not is_real(b) or not (np.isfinite(b) and b > 0)):
            raise DomainError(f"blend_std = {b!r} must be None or a positive finite number "
                              "[rad/s^2]")
        self._check_law()

    def _check_law(self) -> None:
        law, post = self.mean_law, self.law_posterior
        if law is not None:
            if self.kernel == "se+basis":
                raise OptionError("mean_law is for the 'se' and 'se+linear' kernels; "
                                  "'se+basis' fits its own viscous + Coulomb basis")
            if not (isinstance(law, (tuple, list)) and len(law) == 3
                    and all(is_real(v) and np.isfinite(v) for v in law) and law[2] > 0):
                raise DomainError(f"mean_law = {law!r} must be (theta_v [1/s], theta_c "
                                  "[rad/s^2], eps [rad/s]) with finite numbers and eps > 0")
        if post is None:
            return
        if law is None:
            raise OptionError("law_posterior needs mean_law (the law it is the posterior of)")
        try:
            parts = [(float(w), float(tv), float(tc), float(e), np.asarray(c, dtype=float))
                     for w, tv, tc, e, c in post]
        except (TypeError, ValueError) as exc:
            raise DomainError(f"law_posterior must be a sequence of (w, theta_v, theta_c, "
                              f"eps, 2x2 cov); got {post!r:.200}") from exc
        ws = np.array([p[0] for p in parts])
        if not parts or (ws < 0).any() or not np.isclose(ws.sum(), 1.0, atol=1e-6) \
                or any(p[3] <= 0 or p[4].shape != (2, 2) or not np.all(np.isfinite(p[4]))
                       for p in parts):
            raise DomainError("law_posterior needs weights >= 0 summing to 1, eps > 0 and a "
                              f"finite 2 x 2 covariance per alternative; got {post!r:.200}")

    def _bound_hits(self) -> dict[str, dict[str, Any]]:
        """Fitted hyperparameters at (within BOUND_TOL of) a bound of the search box."""
        if self.kernel == "se+basis":
            return self.model_.bound_hits(BOUND_TOL)
        kern = self.model_.kernel_
        out: dict[str, dict[str, Any]] = {}
        theta = np.asarray(kern.theta)      # log values, in kern.hyperparameters order
        bounds = np.asarray(kern.bounds)    # log bounds, shape (n_theta, 2)
        free = [h for h in kern.hyperparameters if not h.fixed]
        tol = np.log1p(BOUND_TOL)
        for h, t, (lo, hi) in zip(free, theta, bounds):
            short = h.name.split("__")[-1]
            name = _HYPER_NAMES.get(short, h.name)
            for side, b in (("lower", lo), ("upper", hi)):
                if abs(t - b) < tol:
                    out[name] = {"side": side, "bound": float(np.exp(b)),
                                 "value": float(np.exp(t)), "sklearn_name": h.name}
        return out

    def bound_warning(self) -> str | None:
        """A message naming the hyperparameters at a search bound, or None."""
        self._check_fitted()
        if not self.at_bounds_:
            return None
        parts = [f"{n} ({d['sklearn_name']} = {d['value']:.3g} at the {d['side']} bound "
                 f"{d['bound']:.3g})" for n, d in self.at_bounds_detail_.items()]
        return (f"GP ({self.kernel}) hyperparameter(s) at a bound of the optimiser's search: "
                + "; ".join(parts) + " - the likelihood optimum lies outside the box")

    def _subsample(self, x: np.ndarray) -> np.ndarray:
        n = len(x)
        k = min(int(self.n_train), n)
        if self.subsample == "time":
            return np.unique(np.linspace(0, n - 1, k).round().astype(int))
        order = np.argsort(x, kind="stable")
        return np.sort(order[np.unique(np.linspace(0, n - 1, k).round().astype(int))])

    def _hyper(self) -> dict[str, float]:
        from sklearn.gaussian_process import kernels as K

        out: dict[str, float] = {}
        if self.kernel == "se+basis":
            out.update(self.model_.theta_)
            out["viscous_coef"] = float(self.model_.beta_[0])
            out["coulomb_coef"] = float(self.model_.beta_[1])
            return out

        def walk(k):
            if isinstance(k, (K.Sum, K.Product)):
                walk(k.k1)
                walk(k.k2)
            elif isinstance(k, K.ConstantKernel):
                out["signal_std"] = float(np.sqrt(k.constant_value))
            elif type(k) is K.RBF:
                out["length_scale"] = float(np.ravel(k.length_scale)[0])
            elif isinstance(k, K.WhiteKernel):
                out["noise_std"] = float(np.sqrt(k.noise_level))
            elif isinstance(k, K.DotProduct):
                out["linear_sigma_0"] = float(k.sigma_0)

        walk(self.model_.kernel_)
        return out

    def _check_fitted(self):
        if not hasattr(self, "model_"):
            raise WorkbenchError("this FrictionGP is not fitted yet; call fit(X, y) first")

    # -------------------------------------------------------------- predict
    def distance_outside(self, X) -> np.ndarray:
        """Distance of each query to the nearest training input, in length scales."""
        self._check_fitted()
        x = np.asarray(X, dtype=float).reshape(-1)
        s = self._sorted
        i = np.clip(np.searchsorted(s, x), 1, len(s) - 1)
        d = np.minimum(np.abs(x - s[i - 1]), np.abs(x - s[i]))
        return d / self.hyperparameters_["length_scale"]

    def predict(self, X, return_std: bool = False, warn: bool = True):
        """Posterior mean (and standard deviation) of tau_R at ``X`` [rad/s].

        The standard deviation is scikit-learn's: it includes the fitted observation
        noise sigma_eps (WhiteKernel).

        Warns
        -----
        ExtrapolationWarning
            A query lies more than ``extrapolation_margin`` length scales from every
            training input (the variance there rises towards sigma_f^2 + sigma_eps^2).
        """
        self._check_fitted()
        x = np.asarray(X, dtype=float)
        if x.ndim == 0:
            x = x[None]
        if x.ndim == 1:
            x = x[:, None]
        if not np.all(np.isfinite(x)):
            raise DataError("prediction inputs contain NaN or inf")
        if warn:
            far = self.distance_outside(x[:, 0]) > self.extrapolation_margin
            if far.any():
                v = float(x[far, 0][np.argmax(np.abs(x[far, 0]))])
                warnings.warn(
                    f"GP asked to predict at alpha_dot = {v:.4g} rad/s, "
                    f"{self.distance_outside([v])[0]:.3g} length scales from the training "
                    f"inputs (range [{self.input_range_[0]:.4g}, {self.input_range_[1]:.4g}] "
                    f"rad/s): the prediction is unreliable there ({int(far.sum())} of "
                    f"{len(far)} queries; see the predictive std)",
                    ExtrapolationWarning, stacklevel=2)
        with threadpool_limits(1):
            out = self.model_.predict(x, return_std=return_std)
        if self.mean_law is None:
            return out
        law = self._law(x[:, 0])
        if not return_std:
            return out + law
        mu, sd = out
        return mu + law, np.sqrt(sd ** 2 + self.law_variance(x[:, 0]))

    # --------------------------------------------------------------- export
    def casadi_functions(self):
        """Exact mean and variance as ``ca.Function`` (``z`` (1,) -> mu, var)."""
        self._check_fitted()
        if self.kernel == "se+basis":
            return _basis_exact_functions(self.model_)
        fm, fv = exact_functions(self.model_)
        if self.mean_law is None:
            return fm, fv
        z = ca.SX.sym("z", 1)
        tv, tc, eps = self.mean_law
        law = tv * z + tc * ca.tanh(z / eps)
        lv = 0
        for w, a, c, e, cov in self.law_posterior or ():
            h = ca.vertcat(z, ca.tanh(z / e))
            lv = lv + w * ((a * z + c * ca.tanh(z / e) - law) ** 2
                           + ca.mtimes([h.T, ca.DM(np.asarray(cov, dtype=float)), h]))
        return (ca.Function("gp_mean_exact", [z], [fm(z) + law], ["z"], ["mu"]),
                ca.Function("gp_var_exact", [z], [fv(z) + lv], ["z"], ["var"]))

    def loop_vector(self, n: int | None = None) -> np.ndarray:
        """Parametric data of :func:`workbench.gp.export.loop_mean` (3 + 2 n,)."""
        self._check_fitted()
        return loop_vector(self.model_, n)

    def loop_data(self, form: tuple[str, int] | None = None) -> tuple[tuple[str, int], np.ndarray]:
        """Loop form and vector for the simulation loop.

        By default the Chebyshev form (:func:`workbench.gp.export.chebyshev_vector`,
        within 1e-9 of ``predict``); when it cannot reach that tolerance, the exact
        kernel-sum form ``("kernel", n_train_)``. A given ``form`` is honoured exactly.
        """
        self._check_fitted()
        if self.kernel == "se+basis":
            if form not in (None, DEFAULT_LOOP_FORM):
                raise OptionError(f"the se+basis GP has only the Chebyshev loop form "
                                  f"{DEFAULT_LOOP_FORM}, not {form!r}")
            if not hasattr(self, "_cheb"):
                self._cheb, self.loop_tolerance_ = _basis_cheb(self.model_)
            if self._cheb is None:
                raise OptionError("the Chebyshev loop form cannot represent this se+basis "
                                  f"GP to {BASIS_LOOP_TOLERANCES[-1]:g} rad/s^2")
            return DEFAULT_LOOP_FORM, self._blended(self._cheb)
        if self.mean_law is not None and form not in (None, DEFAULT_LOOP_FORM):
            raise OptionError(f"a GP with a mean_law has only the Chebyshev loop form "
                              f"{DEFAULT_LOOP_FORM} (its tanh term), not {form!r}")
        if form is None or form == DEFAULT_LOOP_FORM:
            if not hasattr(self, "_cheb"):
                self._cheb = chebyshev_vector(self.model_)
                if self._cheb is not None and self.mean_law is not None:
                    # the law is the series' head: c1 += theta_v, c_c = theta_c, 1/eps
                    tv, tc, eps = self.mean_law
                    self._cheb[3] += tv
                    self._cheb[4], self._cheb[5] = tc, 1.0 / eps
            if self._cheb is not None:
                return DEFAULT_LOOP_FORM, self._blended(self._cheb)
            if self.mean_law is not None:
                raise OptionError("the Chebyshev loop form cannot represent this GP's "
                                  "residual to 1e-9, and only it carries the mean_law")
            if self.blend_std is not None:
                raise OptionError("blending needs the Chebyshev loop form, which cannot "
                                  "represent this GP to 1e-9")
            if form is not None:
                raise OptionError("the Chebyshev loop form cannot represent this GP to 1e-9; "
                                  "use form=('kernel', n)")
            return ("kernel", self.n_train_), loop_vector(self.model_)
        kind, n = form
        if kind == "kernel":
            return ("kernel", int(n)), loop_vector(self.model_, int(n))
        if kind == "cheb":
            v = chebyshev_vector(self.model_, K=int(n))
            if v is None:
                raise OptionError(f"the Chebyshev loop form with {n} coefficients cannot "
                                  "represent this GP to 1e-9")
            return ("cheb", int(n)), v
        raise OptionError(f"unknown GP loop form {form!r}")

    def blend_weight(self, X) -> np.ndarray:
        """The blending weight var / (var + blend_std^2) at ``X`` (latent GP variance)."""
        self._check_fitted()
        if self.blend_std is None:
            return np.zeros(np.size(X))
        _mu, sd = self.predict(X, return_std=True, warn=False)
        var = np.maximum(sd ** 2 - self.hyperparameters_["noise_std"] ** 2, 0.0)
        return var / (var + float(self.blend_std) ** 2)

    def weight_warp_scale(self) -> float:
        """c_w [rad/s] of the blending weight's series (:func:`~workbench.gp.export.weight_warp`):
        the narrowest eps of the law's posterior (the weight's features at alpha_dot = 0
        are that wide), else :data:`~workbench.gp.export.NO_WARP` (a plain series)."""
        if self.law_posterior:
            return float(min(e for _w, _a, _c, e, _cov in self.law_posterior))
        return NO_WARP

    def _blended(self, vec: np.ndarray) -> np.ndarray:
        if self.blend_std is None:
            return vec
        if getattr(self, "_blend_key", None) != self.blend_std:
            v = vec.copy()
            # the weight varies near the training inputs: its own interval, the inputs
            # widened by min(3 length scales, half their span); outside, its edge maximum
            lo, hi = self.input_range_
            d = min(3 * self.hyperparameters_["length_scale"], 0.5 * (hi - lo))
            a, b = lo - d, hi + d
            c_w = self.weight_warp_scale()
            coef = blend_coefficients(self.blend_weight, a, b, c_w=c_w)
            if coef is None:
                raise OptionError(f"the blending weight of this GP (blend_std = "
                                  f"{self.blend_std!r}) has no 128-term Chebyshev series to 5e-3")
            v[CHEB_HEADER + CHEB_COEFFS:] = coef
            v[6] = float(self.blend_weight(np.array([a, b])).max())
            v[7], v[8], v[9] = a, b, c_w
            self._blend_vec, self._blend_key = v, self.blend_std
        return self._blend_vec

    # ------------------------------------------------------------ accuracy
    def error_vs_true(self, params, n_grid: int = 401, lo: float | None = None,
                      hi: float | None = None) -> dict[str, Any]:
        """Error of the mean against the true friction tau_R = -tau(alpha_dot)/(m a^2).

        Evaluated on a grid over the training input range (or [lo, hi]).

        Returns
        -------
        dict
            ``rmse``, ``max_abs_error`` [rad/s^2], ``mean_pred_std`` (mean predicted std
            over the grid), ``coverage_2sigma`` (fraction of grid points with
            |error| < 2 std), ``range`` [rad/s], ``true_rms`` (RMS of the true curve).
        """
        self._check_fitted()
        lo = self.input_range_[0] if lo is None else lo
        hi = self.input_range_[1] if hi is None else hi
        grid = np.linspace(lo, hi, n_grid)
        true = true_friction(params, grid)
        mu, sd = self.predict(grid, return_std=True, warn=False)
        err = mu - true
        return {"rmse": float(np.sqrt(np.mean(err ** 2))), "max_abs_error": float(np.abs(err).max()),
                "mean_pred_std": float(sd.mean()),
                "coverage_2sigma": float(np.mean(np.abs(err) < 2 * sd)),
                "range": [float(lo), float(hi)], "true_rms": float(np.sqrt(np.mean(true ** 2)))}

    def __repr__(self) -> str:
        if hasattr(self, "model_"):
            h = ", ".join(f"{k}={v:.4g}" for k, v in self.hyperparameters_.items())
            return f"FrictionGP(kernel={self.kernel!r}, n_train={self.n_train_}, {h})"
        return f"FrictionGP(kernel={self.kernel!r}, n_train={self.n_train!r}, unfitted)"


def _basis_cheb(model):
    """Chebyshev loop vector of a :class:`~workbench.gp.basis.BasisGPModel`."""
    th = model.theta_
    head = (0.0, float(model.beta_[0]), float(model.beta_[1]), 1.0 / th["coulomb_eps"])
    with threadpool_limits(1):
        # 1e-9 rad/s^2 as for the other kernels; a residual GP with a length scale the
        # series cannot resolve gets the first looser tolerance it meets (recorded in
        # loop_tolerance_; all far below the GP's error against the truth, ~1e-2)
        for tol in BASIS_LOOP_TOLERANCES:
            v = chebyshev_from(model.residual_part, model.X_train_[:, 0], th["length_scale"],
                               head, tol=tol)
            if v is not None:
                return v, tol
    return None, None


def _basis_exact_functions(model):
    """Exact mean and variance of a BasisGPModel as ``ca.Function`` (z (1,) -> mu, var)."""
    th = model.theta_
    x = model.X_train_[:, 0]
    n = len(x)
    z = ca.SX.sym("z", 1)
    sf2, ell, eps = th["signal_std"] ** 2, th["length_scale"], th["coulomb_eps"]
    ks = sf2 * ca.exp(-0.5 * ((z - ca.DM(x).T) / ell) ** 2)              # (1, n)
    hs = ca.vertcat(z, ca.tanh(z / eps))                                   # (2, 1)
    mu = ca.dot(hs, ca.DM(model.beta_)) + ca.mtimes(ks, ca.DM(model.alpha_))
    L = model._cf[0]
    Linv = solve_triangular(L, np.eye(n), lower=True)
    V = ca.mtimes(ca.DM(Linv), ks.T)
    Hx = np.vstack([x, np.tanh(x / eps)])                                  # (2, n)
    KiHt = cho_solve(model._cf, Hx.T)                                      # K^-1 H^T (n, 2)
    Rm = hs - ca.mtimes(ca.DM(KiHt).T, ks.T)                               # (2, 1)
    Ainv = cho_solve(model._ca, np.eye(2))
    var = sf2 + th["noise_std"] ** 2 - ca.sumsqr(V) + ca.mtimes([Rm.T, ca.DM(Ainv), Rm])
    return (ca.Function("gp_mean_exact", [z], [mu], ["z"], ["mu"]),
            ca.Function("gp_var_exact", [z], [ca.fmax(var, 0)], ["z"], ["var"]))


def true_friction(params: Parameters, alpha_dot: ArrayLike) -> np.ndarray:
    """The true tau_R(alpha_dot) = -tau/(m a^2) [rad/s^2] of a parameter set's effects.

    Evaluates :func:`workbench.model.symbolic.joint_torque` (at alpha = 0; the built-in
    effects do not depend on alpha).
    """
    if not hasattr(params, "effects"):
        raise InputTypeError(f"params must be a Parameters set, got {type(params).__name__}")
    jt = symbolic.joint_torque(tuple(params.effects), params.library)
    theta = np.asarray(symbolic.effect_vector(params), dtype=float)
    ad = np.asarray(alpha_dot, dtype=float).reshape(-1)
    f = jt.map(len(ad))
    tau = np.asarray(f(np.zeros((1, len(ad))), ad[None, :],
                       np.tile(theta[:, None], (1, len(ad))))).reshape(-1)
    tau_R = symbolic.disturbance_acceleration().map(len(ad))(tau[None, :], params.vector())
    return np.asarray(tau_R).reshape(-1)


__all__ = ["BOUND_TOL", "ExtrapolationWarning", "FrictionGP", "KERNELS", "make_kernel", "true_friction"]
