"""The simulated rig (the truth): nonlinear plant, zero-order hold, measurements.

The plant is :func:`workbench.model.symbolic.plant_rhs` of the parameter set's effects
(by default the paper's friction (2)): the model (1)-(5). Between two samples the
commanded velocity u is held (zero-order hold) and the plant is integrated by ``n_sub``
classical Runge-Kutta (RK4) sub-steps; :func:`step_error` and
:func:`workbench.sim.experiment.convergence` show how accurate that is against an
adaptive CVODES integrator and against a finer step.

Measurements are the carriage position x and the angle alpha, each with additive white
Gaussian noise (``params.sim`` noise_std_x, noise_std_alpha; the paper uses 1e-6) and an
optional quantisation to steps of quant_x, quant_alpha (0: off).
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from workbench.errors import OptionError
from workbench.model import symbolic


def check_count(value, name: str) -> int:
    """Validate a count such as ``n_sub`` or ``chunk``: an integer >= 1.

    Raises
    ------
    OptionError
        Not an integer (a bool or a float is refused) or smaller than 1; zero sub-steps
        or an empty chunk would freeze the plant without any error.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise OptionError(f"{name} = {value!r} must be an integer >= 1")
    return int(value)


def plant_step(effect_names: tuple[str, ...], n_sub: int) -> ca.Function:
    """``plant_step(X, u, h, p, theta) -> X_next``: ZOH step of the plant over ``h``.

    Parameters
    ----------
    effect_names : tuple of str
        Effects of the truth model (``tuple(params.effects)``).
    n_sub : int
        RK4 sub-steps per sample (each of length h / n_sub), an integer >= 1.

    Raises
    ------
    OptionError
        ``n_sub`` is not an integer >= 1.
    """
    return _plant_step(tuple(effect_names), check_count(n_sub, "n_sub"))


@lru_cache(maxsize=None)
def _plant_step(effect_names: tuple[str, ...], n_sub: int) -> ca.Function:
    f = symbolic.plant_rhs(effect_names)
    X = ca.SX.sym("X", 4)
    u = ca.SX.sym("u")
    h = ca.SX.sym("h")
    p = ca.SX.sym("p", f.size1_in(2))
    theta = ca.SX.sym("theta", f.size1_in(3))
    dt = h / n_sub
    Xk = X
    for _ in range(n_sub):
        k1 = f(Xk, u, p, theta)
        k2 = f(Xk + dt / 2 * k1, u, p, theta)
        k3 = f(Xk + dt / 2 * k2, u, p, theta)
        k4 = f(Xk + dt * k3, u, p, theta)
        Xk = Xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("plant_step", [X, u, h, p, theta], [Xk],
                       ["X", "u", "h", "p", "theta"], ["X_next"])


def quantise(value, step):
    """Round ``value`` to a multiple of ``step``; ``step`` = 0 leaves it unchanged (SX)."""
    return ca.if_else(step > 0, step * ca.floor(value / ca.fmax(step, 1e-300) + 0.5), value)


def step_error(params, states: np.ndarray, inputs: np.ndarray, n_sub: int,
               n_check: int = 200, seed: int = 0) -> dict[str, float]:
    """Local error of the RK4 ZOH step against CVODES (tolerance 1e-12) on sampled steps.

    Parameters
    ----------
    params : Parameters
    states : numpy.ndarray, shape (N, 4)
        States at the sample instants of a simulated run.
    inputs : numpy.ndarray, shape (N,)
        The held velocity commands [m/s].
    n_sub : int
        RK4 sub-steps per sample to check.
    n_check : int
        Number of randomly chosen samples (seeded by ``seed``).

    Returns
    -------
    dict
        ``max_abs_error`` per state name (over the checked samples) and
        ``max_rel_error`` (error / (|step change| + 1e-12)).
    """
    names = tuple(params.effects)
    Ts = params.design["sample_time"]
    n_sub = check_count(n_sub, "n_sub")
    step = plant_step(names, n_sub)
    f = symbolic.plant_rhs(names)
    X = ca.SX.sym("X", 4)
    npar = f.size1_in(2)
    par = ca.SX.sym("par", 1 + npar + f.size1_in(3))
    ode = f(X, par[0], par[1:1 + npar], par[1 + npar:])
    integ = ca.integrator("cvodes_sample", "cvodes", {"x": X, "p": par, "ode": ode},
                          0.0, Ts, {"abstol": 1e-13, "reltol": 1e-12})
    p = params.vector()
    theta = np.asarray(symbolic.effect_vector(params), dtype=float)
    rng = np.random.default_rng(seed)
    n = len(inputs)
    idx = rng.choice(n - 1, size=min(n_check, n - 1), replace=False)
    err = np.zeros((len(idx), 4))
    rel = np.zeros(len(idx))
    for j, k in enumerate(idx):
        x0 = states[k]
        ref = integ(x0=x0, p=np.concatenate([[inputs[k]], p, theta]))["xf"].full().ravel()
        got = step(x0, inputs[k], Ts, p, theta).full().ravel()
        err[j] = np.abs(got - ref)
        rel[j] = np.max(err[j] / (np.abs(ref - x0) + 1e-12))
    return {"max_abs_error": dict(zip(symbolic.STATE_NAMES, err.max(axis=0).tolist())),
            "max_rel_error": float(rel.max()), "n_checked": int(len(idx)), "n_sub": int(n_sub)}


__all__ = ["check_count", "plant_step", "quantise", "step_error"]
