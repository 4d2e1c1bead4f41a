"""CasADi export of a trained Gaussian process.

Two forms:

* :func:`kernel_expr` / ``FrictionGP.casadi_functions()``: the exact mean and variance
  (41) of a fitted scikit-learn ``GaussianProcessRegressor`` as ``ca.Function`` objects,
  built from its kernel tree (``ConstantKernel``, ``RBF``, ``WhiteKernel``,
  ``DotProduct``, sums and products) and its training data, with the target
  normalisation undone. They match ``predict(..., return_std=True)``.
* :func:`loop_mean`: the same mean in a *parametric* form whose training data are an
  input, ``mu(z) = c0 + c1 z + sum_i w_i exp(-(z - Z_i)^2 / (2 l^2))``. Every kernel of
  the form ``C * RBF(l) [+ DotProduct(sigma_0)] [+ White]`` reduces to it (the
  DotProduct part contributes sigma_0^2 sum alpha_i + z sum alpha_i Z_i). The
  kernel-sum form is exact; it costs one exp per training point and sample.
* :func:`loop_mean_cheb`: the default form of the simulation loop,
  ``mu(z) = c0 + c1 z + c_c tanh(z / eps) + SE part`` (the tanh term carries the
  explicit Coulomb basis of :mod:`workbench.gp.basis`; c_c = 0 for the other kernels).
  The input is 1-D, so the mean's SE part is replaced by its Chebyshev interpolant on
  [min Z - 8 l, max Z + 8 l] (outside, the SE part is below exp(-32) of its weights and
  is taken as 0), evaluated by Clenshaw's recurrence: no exp at all, and the same
  compiled step function serves every GP, whatever its size. :func:`chebyshev_vector`
  picks the degree (up to :data:`CHEB_COEFFS` - 1) so that the interpolant deviates
  from scikit-learn's ``predict`` by less than ``tol`` (default 1e-9 rad/s^2) on a
  20,001-point grid, and returns None when it cannot (the loop then falls back to the
  exact kernel-sum form).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING
from collections.abc import Callable

import casadi as ca
import numpy as np
from numpy.polynomial import chebyshev as C
from scipy.linalg import solve_triangular
from threadpoolctl import threadpool_limits

from workbench.errors import OptionError

if TYPE_CHECKING:      # annotations only
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import Kernel


def loop_layout(n: int) -> dict[str, slice]:
    """Positions in the parametric GP vector of length 3 + 2 n."""
    return {"c0": slice(0, 1), "c1": slice(1, 2), "inv2l2": slice(2, 3),
            "w": slice(3, 3 + n), "Z": slice(3 + n, 3 + 2 * n)}


@lru_cache(maxsize=None)
def loop_mean(n: int) -> ca.Function:
    """``gp_mean(z, gp) -> mu``: the parametric GP mean with ``n`` centres.

    Parameters
    ----------
    n : int
        Number of kernel centres (training points; unused centres get w_i = 0).

    Notes
    -----
    ``gp`` = [c0, c1, 1/(2 l^2), w_1..w_n, Z_1..Z_n].
    """
    z = ca.SX.sym("z")
    gp = ca.SX.sym("gp", 3 + 2 * n)
    lay = loop_layout(n)
    w, Z = gp[lay["w"]], gp[lay["Z"]]
    mu = gp[0] + gp[1] * z
    if n:
        mu = mu + ca.dot(w, ca.exp(-((z - Z) ** 2) * gp[2]))
    return ca.Function("gp_mean", [z, gp], [mu], ["z", "gp"], ["mu"])


#: Number of Chebyshev coefficients of the loop form (degree <= CHEB_COEFFS - 1).
CHEB_COEFFS = 384
#: Chebyshev coefficients of the blending weight (see :func:`loop_tau_cheb`).
WEIGHT_COEFFS = 128
#: Layout of the Chebyshev loop vector: [a, b, c0, c1, c_c, 1/eps, w_out, a_w, b_w, c_w,
#: K mean coefficients, WEIGHT_COEFFS weight coefficients on [a_w, b_w]]; the weight's
#: series is in the warped variable asinh(z / c_w) (:func:`weight_warp`).
CHEB_HEADER = 10
#: The warp scale c_w [rad/s] of a weight without sharp features: asinh(z / c_w) is z / c_w
#: to 1e-12 relative over any rate a pendulum reaches (a plain Chebyshev series in z).
NO_WARP = 1e6


def weight_warp(z: np.ndarray | ca.SX | float, c_w: float | ca.SX) -> np.ndarray | ca.SX:
    """asinh(z / c_w): the variable of the blending weight's series (numpy or CasADi).

    Chebyshev nodes crowd at an interval's ends, not at alpha_dot = 0 where the law's
    weight has its features (the width eps of the Coulomb step); in asinh(z / c_w) the
    nodes are about c_w apart near 0 and spread logarithmically beyond.
    """
    if isinstance(z, (ca.SX, ca.MX, ca.DM)):
        return ca.asinh(z / c_w)
    return np.arcsinh(np.asarray(z, dtype=float) / c_w)


def _clenshaw(c, t, K):
    b1, b2 = ca.SX(0), ca.SX(0)
    for k in range(K - 1, 0, -1):
        b1, b2 = c[k] + 2 * t * b1 - b2, b1
    return c[0] + t * b1 - b2


def _cheb_parts(K: int):
    z = ca.SX.sym("z")
    gp = ca.SX.sym("gp", CHEB_HEADER + K + WEIGHT_COEFFS)
    a, b, c0, c1, cc, inv_eps = gp[0], gp[1], gp[2], gp[3], gp[4], gp[5]
    t_raw = (2 * z - a - b) / (b - a)
    t = ca.fmin(ca.fmax(t_raw, -1), 1)
    inside = ca.fabs(t_raw) <= 1
    series = _clenshaw(gp[CHEB_HEADER:CHEB_HEADER + K], t, K)
    mu = c0 + c1 * z + cc * ca.tanh(z * inv_eps) + ca.if_else(inside, series, 0)
    return z, gp, t, inside, mu


@lru_cache(maxsize=None)
def loop_mean_cheb(K: int = CHEB_COEFFS) -> ca.Function:
    """``gp_mean_cheb(z, gp) -> mu``: basis part plus Chebyshev series of the SE part.

    ``gp`` = [a, b, c0, c1, c_c, 1/eps, w_out, a_w, b_w, ch_0 .. ch_(K-1), weights]:
    mu = c0 + c1 z + c_c tanh(z / eps) + sum_k ch_k T_k(t) for
    t = (2 z - a - b)/(b - a) in [-1, 1], and without the series outside [a, b].
    """
    z, gp, _t, _inside, mu = _cheb_parts(K)
    return ca.Function("gp_mean_cheb", [z, gp], [mu], ["z", "gp"], ["mu"])


@lru_cache(maxsize=None)
def loop_tau_cheb(K: int = CHEB_COEFFS) -> ca.Function:
    """``gp_tau_cheb(z, tau_obs, gp) -> tau``: the GP mean blended toward the observer.

    tau = mu + w (tau_obs - mu) with the weight w(z) in [0, 1] a Chebyshev series of
    :data:`WEIGHT_COEFFS` coefficients in asinh(z / c_w) over [a_w, b_w] (clipped to
    [0, 1]) and ``w_out`` outside. All weight entries zero (the default of every GP):
    tau = mu exactly.
    """
    z, gp, _t, _inside, mu = _cheb_parts(K)
    tau_obs = ca.SX.sym("tau_obs")
    aw, bw, cw_scale = gp[7], gp[8], gp[9]
    sz, sa, sb = (weight_warp(v, cw_scale) for v in (z, aw, bw))
    tw_raw = (2 * sz - sa - sb) / (sb - sa)
    tw = ca.fmin(ca.fmax(tw_raw, -1), 1)
    cw = gp[CHEB_HEADER + K:]
    w_in = ca.fmin(ca.fmax(_clenshaw(cw, tw, WEIGHT_COEFFS), 0), 1)
    w = ca.if_else(ca.fabs(tw_raw) <= 1, w_in, gp[6])
    return ca.Function("gp_tau_cheb", [z, tau_obs, gp], [mu + w * (tau_obs - mu)],
                       ["z", "tau_obs", "gp"], ["tau"])


@lru_cache(maxsize=None)
def loop_tau_kernel(n: int) -> ca.Function:
    """``gp_tau(z, tau_obs, gp) -> tau``: the kernel-sum mean (no blending)."""
    m = loop_mean(n)
    z, tau_obs = ca.SX.sym("z"), ca.SX.sym("tau_obs")
    gp = ca.SX.sym("gp", m.size1_in(1))
    return ca.Function("gp_tau", [z, tau_obs, gp], [m(z, gp)], ["z", "tau_obs", "gp"], ["tau"])


def loop_compensation(form: tuple[str, int]) -> ca.Function:
    """``(z, tau_obs, gp) -> tau``: what GP-based compensation feeds to (37).

    ``z`` is alpha_dot_hat [rad/s], ``tau_obs`` the observer's estimate [rad/s^2]; the
    Chebyshev form may blend toward it (:func:`loop_tau_cheb`).
    """
    kind, n = form
    if kind == "cheb":
        return loop_tau_cheb(int(n))
    if kind == "kernel":
        return loop_tau_kernel(int(n))
    raise OptionError(f"unknown GP loop form {form!r}; expected ('cheb', K) or ('kernel', n)")


def blend_coefficients(weight: Callable[[np.ndarray], np.ndarray], a: float, b: float,
                       tol: float = 5e-3, c_w: float = NO_WARP) -> np.ndarray | None:
    """Chebyshev coefficients (:data:`WEIGHT_COEFFS`) of a weight w(z) on [a, b], or None.

    ``weight`` maps z (N,) to w (N,) in [0, 1]; the series is in asinh(z / c_w)
    (:func:`weight_warp`; the default :data:`NO_WARP` is a plain series in z). None when
    it misses the weight by more than ``tol`` on 4,001 points evenly spaced in z and
    4,001 in the warped variable (5e-3: a weight error that moves tau by at most 0.5 %
    of |tau_hat - mu|; the explicit-basis GP's weight has a tanh-sharp feature at
    alpha_dot = 0 that 128 plain terms resolve only to ~2e-3).
    """
    sa, sb = weight_warp(a, c_w), weight_warp(b, c_w)

    def z_of(t):
        return c_w * np.sinh(sa + (t + 1) * (sb - sa) / 2)

    grid = np.concatenate([np.linspace(a, b, 4001), z_of(np.linspace(-1, 1, 4001))])
    ref = weight(grid)
    coef = C.chebinterpolate(lambda t: weight(z_of(t)), WEIGHT_COEFFS - 1)
    tw = (2 * weight_warp(grid, c_w) - sa - sb) / (sb - sa)
    err = np.abs(np.clip(C.chebval(tw, coef), 0, 1) - ref).max()
    return coef if err < tol else None


def chebyshev_vector(model: GaussianProcessRegressor, tol: float = 1e-9, K: int = CHEB_COEFFS,
                     margin: float = 8.0) -> np.ndarray | None:
    """Chebyshev loop vector of a fitted 1-D model, or None if ``tol`` is not reached.

    Parameters
    ----------
    model : GaussianProcessRegressor
        Kernel in the loop family (see :func:`loop_vector`).
    tol : float
        Largest allowed |interpolant - predict| on a 20,001-point grid over the
        interpolation interval and 2,000 points beyond it.
    K : int
        Number of coefficients of the loop function.
    margin : float
        Interval half-margin in length scales beyond the training inputs.
    """
    with threadpool_limits(1):
        kv = loop_vector(model)                      # validates the kernel family
        n = (kv.size - 3) // 2
        c0, c1 = float(kv[0]), float(kv[1])
        Z = np.asarray(model.X_train_, dtype=float)[:, 0]
        ell = 1.0 / np.sqrt(2.0 * kv[2]) if kv[2] > 0 else 1.0

        lay = loop_layout(n)
        w, Zc, inv2l2 = kv[lay["w"]], kv[lay["Z"]], float(kv[2])

        def se_part(z):
            # the kernel-sum form (equal to predict - c0 - c1 z to rounding), in blocks:
            # 5x faster than predict on the 20,001-point check grid
            z = np.asarray(z, dtype=float).reshape(-1)
            out = np.empty_like(z)
            for i in range(0, len(z), 2048):
                zz = z[i:i + 2048]
                out[i:i + 2048] = np.exp(-((zz[:, None] - Zc[None, :]) ** 2) * inv2l2) @ w
            return out

        empty = n == 0 or not np.any(kv[3:3 + n])
        return chebyshev_from(se_part, Z, ell, (c0, c1, 0.0, 1.0), tol, K, margin, empty)


def chebyshev_from(se_part: Callable[[np.ndarray], np.ndarray], Z: np.ndarray, ell: float,
                   head: tuple[float, float, float, float], tol: float = 1e-9, K: int = CHEB_COEFFS,
                   margin: float = 8.0, empty: bool = False) -> np.ndarray | None:
    """Chebyshev loop vector from a callable SE part (any model of the loop family).

    Parameters
    ----------
    se_part : callable
        z (N,) -> the mean minus its basis part c0 + c1 z + c_c tanh(z / eps) (N,); it
        must vanish (below ``tol``) beyond ``margin`` length scales from ``Z``.
    Z : array (n,)
        Training inputs [rad/s].
    ell : float
        Length scale [rad/s].
    head : (c0, c1, c_c, 1/eps)
        The basis part's coefficients: offset [rad/s^2], viscous slope [1/s], Coulomb
        level [rad/s^2] and the inverse smoothing width [s/rad].
    tol : float
        Largest accepted interpolation error of the series [rad/s^2].
    K : int
        Number of Chebyshev coefficients available in the loop vector.
    margin : float
        Interval half-margin beyond the training inputs [length scales].
    empty : bool
        The SE part is identically zero (no series needed).

    Returns
    -------
    numpy.ndarray or None
        The loop vector with zero blending weight (see :func:`loop_tau_cheb`).
    """
    a, b = float(Z.min() - margin * ell), float(Z.max() + margin * ell)
    out = np.zeros(CHEB_HEADER + K + WEIGHT_COEFFS)
    out[0:6] = (a, b) + tuple(float(h) for h in head)
    out[7], out[8], out[9] = -1.0, 1.0, NO_WARP    # weight interval (weights zero: no blending)
    if empty:
        return out
    grid = np.linspace(a, b, 20001)
    ref = se_part(grid)
    outside = np.concatenate([np.linspace(a - 10 * ell, a, 1000), np.linspace(b, b + 10 * ell, 1000)])
    if np.abs(se_part(outside)).max() > tol:
        return None
    deg = 32
    while deg <= K - 1:
        coef = C.chebinterpolate(lambda t: se_part(a + (t + 1) * (b - a) / 2), deg)
        err = np.abs(C.chebval((2 * grid - a - b) / (b - a), coef) - ref).max()
        if err < tol:
            out[CHEB_HEADER:CHEB_HEADER + deg + 1] = coef
            return out
        deg = min(2 * deg, K - 1) if deg < K - 1 else K
    return None


#: The loop form used when nothing else is asked for.
DEFAULT_LOOP_FORM: tuple[str, int] = ("cheb", CHEB_COEFFS)


def loop_function(form: tuple[str, int]) -> ca.Function:
    """The parametric mean ``(z, gp) -> mu`` of a loop form ``("cheb", K)`` or
    ``("kernel", n)``."""
    kind, n = form
    if kind == "cheb":
        return loop_mean_cheb(int(n))
    if kind == "kernel":
        return loop_mean(int(n))
    raise OptionError(f"unknown GP loop form {form!r}; expected ('cheb', K) or ('kernel', n)")


def zero_loop_vector(form: tuple[str, int]) -> np.ndarray:
    """A loop vector whose mean is 0 everywhere (no GP)."""
    kind, n = form
    f = loop_compensation(form)
    v = np.zeros(f.size1_in(2))
    if kind == "cheb":
        v[0], v[1], v[5], v[7], v[8], v[9] = -1.0, 1.0, 1.0, -1.0, 1.0, NO_WARP
    else:
        v[2] = 1.0
    return v


def _k(kernel, A: ca.SX, B: np.ndarray, same: bool):
    """Kernel matrix k(A, B) as SX, A symbolic (1 x d rows), B numeric (n x d).

    ``same`` is True only for the diagonal k(z, z) (where WhiteKernel contributes).
    """
    from sklearn.gaussian_process import kernels as K

    if isinstance(kernel, K.Sum):
        return _k(kernel.k1, A, B, same) + _k(kernel.k2, A, B, same)
    if isinstance(kernel, K.Product):
        return _k(kernel.k1, A, B, same) * _k(kernel.k2, A, B, same)
    if isinstance(kernel, K.ConstantKernel):
        return kernel.constant_value * ca.DM.ones(1, B.shape[0])
    if isinstance(kernel, K.WhiteKernel):
        return kernel.noise_level * ca.DM.ones(1, B.shape[0]) if same else ca.DM.zeros(1, B.shape[0])
    if type(kernel) is K.RBF:
        ls = np.broadcast_to(np.asarray(kernel.length_scale, dtype=float), (B.shape[1],))
        d2 = 0
        for j in range(B.shape[1]):
            d2 = d2 + ((A[j] - ca.DM(B[:, j]).T) / ls[j]) ** 2
        return ca.exp(-0.5 * d2)
    if isinstance(kernel, K.DotProduct):
        out = kernel.sigma_0 ** 2
        for j in range(B.shape[1]):
            out = out + A[j] * ca.DM(B[:, j]).T
        return out * ca.DM.ones(1, B.shape[0])
    raise OptionError(f"cannot export kernel {kernel!r} to CasADi; supported: sums and "
                      "products of ConstantKernel, RBF, WhiteKernel, DotProduct")


def kernel_expr(kernel: Kernel, z: ca.SX, Z: np.ndarray) -> ca.SX:
    """k(z, Z) for a symbolic input row ``z`` (d,) against training inputs ``Z`` (n, d)."""
    return _k(kernel, z, np.asarray(Z, dtype=float), same=False)


def exact_functions(model: GaussianProcessRegressor) -> tuple[ca.Function, ca.Function]:
    """Mean and variance of a fitted ``GaussianProcessRegressor`` as ``ca.Function``.

    Parameters
    ----------
    model : sklearn.gaussian_process.GaussianProcessRegressor
        Fitted, with a scalar target.

    Returns
    -------
    mean : ca.Function ``gp_mean_exact(z) -> mu`` (z of shape (d,))
    var : ca.Function ``gp_var_exact(z) -> var``, the predictive variance as
        ``predict(return_std=True)`` gives it (including the WhiteKernel noise level
        if the kernel has one).
    """
    Z = np.asarray(model.X_train_, dtype=float)
    d = Z.shape[1]
    z = ca.SX.sym("z", d)
    kstar = kernel_expr(model.kernel_, z, Z)                       # (1, n)
    alpha = np.asarray(model.alpha_, dtype=float).reshape(-1)
    ymean = float(np.ravel(model._y_train_mean)[0])
    ystd = float(np.ravel(model._y_train_std)[0])
    mu = ymean + ystd * ca.mtimes(kstar, ca.DM(alpha))
    # as scikit-learn: V = L^-1 k(Z, z), var = k(z, z) - |V|^2 (better conditioned than
    # forming K^-1)
    Linv = solve_triangular(model.L_, np.eye(model.L_.shape[0]), lower=True)
    V = ca.mtimes(ca.DM(Linv), kstar.T)
    kzz = _diag(model.kernel_, z)       # k(z, z), WhiteKernel included as sklearn does
    var = (kzz - ca.sumsqr(V)) * ystd ** 2
    return (ca.Function("gp_mean_exact", [z], [mu], ["z"], ["mu"]),
            ca.Function("gp_var_exact", [z], [ca.fmax(var, 0)], ["z"], ["var"]))


def _diag(kernel, z):
    from sklearn.gaussian_process import kernels as K

    if isinstance(kernel, K.Sum):
        return _diag(kernel.k1, z) + _diag(kernel.k2, z)
    if isinstance(kernel, K.Product):
        return _diag(kernel.k1, z) * _diag(kernel.k2, z)
    if isinstance(kernel, K.ConstantKernel):
        return ca.SX(kernel.constant_value)
    if isinstance(kernel, K.WhiteKernel):
        return ca.SX(kernel.noise_level)
    if type(kernel) is K.RBF:
        return ca.SX(1.0)
    if isinstance(kernel, K.DotProduct):
        return kernel.sigma_0 ** 2 + ca.dot(z, z)
    raise OptionError(f"cannot export kernel {kernel!r} to CasADi")


def loop_vector(model: GaussianProcessRegressor, n: int | None = None) -> np.ndarray:
    """The parametric vector of :func:`loop_mean` for a fitted 1-D model.

    Parameters
    ----------
    model : GaussianProcessRegressor
        Fitted on 1-D inputs with a kernel ``C * RBF [+ DotProduct] [+ White]`` (in any
        order of the sum).
    n : int, optional
        Number of centres of the loop function (>= number of training points; the
        extra centres get zero weight). Default: the number of training points.

    Raises
    ------
    OptionError
        A kernel outside that family, or multi-dimensional inputs.
    """
    from sklearn.gaussian_process import kernels as K

    Z = np.asarray(model.X_train_, dtype=float)
    if Z.shape[1] != 1:
        raise OptionError(f"the loop form needs 1-D inputs; the model has {Z.shape[1]}")
    n_train = Z.shape[0]
    n = n_train if n is None else int(n)
    if n < n_train:
        raise OptionError(f"n = {n} centres is fewer than the {n_train} training points")
    terms = []

    def flat(k):
        if isinstance(k, K.Sum):
            flat(k.k1)
            flat(k.k2)
        else:
            terms.append(k)

    flat(model.kernel_)
    alpha = np.asarray(model.alpha_, dtype=float).reshape(-1)
    ymean = float(np.ravel(model._y_train_mean)[0])
    ystd = float(np.ravel(model._y_train_std)[0])
    c0, c1, scale, inv2l2 = ymean, 0.0, None, 1.0
    for t in terms:
        if isinstance(t, K.WhiteKernel):
            continue
        if isinstance(t, K.DotProduct):
            c0 += ystd * t.sigma_0 ** 2 * alpha.sum()
            c1 += ystd * float(alpha @ Z[:, 0])
            continue
        if isinstance(t, K.Product):
            parts = [t.k1, t.k2]
            const = [q for q in parts if isinstance(q, K.ConstantKernel)]
            rbf = [q for q in parts if type(q) is K.RBF]
            if len(const) == 1 and len(rbf) == 1 and scale is None:
                scale = const[0].constant_value
                inv2l2 = 1.0 / (2.0 * float(np.ravel(rbf[0].length_scale)[0]) ** 2)
                continue
        if type(t) is K.RBF and scale is None:
            scale = 1.0
            inv2l2 = 1.0 / (2.0 * float(np.ravel(t.length_scale)[0]) ** 2)
            continue
        raise OptionError(f"kernel term {t!r} is outside the loop family "
                          "C * RBF [+ DotProduct] [+ White]")
    vec = np.zeros(3 + 2 * n)
    lay = loop_layout(n)
    vec[0], vec[1], vec[2] = c0, c1, inv2l2
    if scale is not None:
        vec[lay["w"]][:n_train] = ystd * scale * alpha
        vec[lay["Z"]][:n_train] = Z[:, 0]
    # padding centres sit at the first training input with zero weight
    if n > n_train and n_train:
        vec[lay["Z"]][n_train:] = Z[0, 0]
    return vec


__all__ = ["CHEB_COEFFS", "DEFAULT_LOOP_FORM", "NO_WARP", "WEIGHT_COEFFS", "blend_coefficients",
           "chebyshev_from", "chebyshev_vector", "loop_compensation", "loop_tau_cheb",
           "loop_tau_kernel", "loop_function",
           "zero_loop_vector", "exact_functions", "kernel_expr", "loop_layout",
           "loop_mean", "loop_mean_cheb", "loop_vector", "weight_warp"]
