"""The simulated rig (the truth): nonlinear plant, zero-order hold, measurements.

The plant is :func:`workbench.model.plant.plant` of the parameter set's effects (by
default the paper's friction (2)), every entry point of the effect library included
(joint torque, parameters, command path with its own states, dead time, sensors): the
model (1)-(5) as the truth has it. Between two samples the
commanded velocity u is held (zero-order hold) and the plant is integrated by ``n_sub``
classical Runge-Kutta (RK4) sub-steps; :func:`step_error` and
:func:`workbench.sim.runs.integration_check` show how accurate that is against an
adaptive CVODES integrator and against a finer step.

Measurements are the carriage position x and the angle alpha as the sensors report them
(the plant's measurement function), each with additive white
Gaussian noise (``params.sim`` noise_std_x, noise_std_alpha; the paper uses 1e-6) and an
optional quantisation to steps of quant_x, quant_alpha (0: off).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING
from collections.abc import Iterable

import casadi as ca
import numpy as np

from workbench.model import symbolic
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.plant import plant, rk4
from workbench.errors import DomainError
from workbench.validate import check_count  # noqa: F401  (re-exported: sim.rig.check_count)

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters


#: Samples of past commands the rig keeps for a dead time (entry ``"input_signal"``):
#: the dead time d must satisfy d < DELAY_CAPACITY * Ts (0.128 s at the default 1 ms).
DELAY_CAPACITY = 128


def rig_state_names(effect_names: Iterable[str], delay_capacity: int = DELAY_CAPACITY,
                    library: EffectLibrary = DEFAULT_LIBRARY) -> tuple[str, ...]:
    """Names of the rig's truth state: the plant's states, then the delay buffer.

    ``u_past.<j>`` is the command held ``j + 1`` samples ago (only when the plant has a
    dead time); the effects are looked up in ``library``.
    """
    pl = plant(effect_names, library)
    buf = tuple(f"u_past.{j}" for j in range(delay_capacity)) if pl.shift_index is not None \
        else ()
    return pl.state_names + buf


def plant_step(effect_names: tuple[str, ...], n_sub: int,
               delay_capacity: int = DELAY_CAPACITY,
               library: EffectLibrary = DEFAULT_LIBRARY) -> ca.Function:
    """``plant_step(X, u, h, p, theta) -> X_next``: ZOH step of the truth plant over ``h``.

    The plant is :func:`workbench.model.plant.plant` of the effects, every entry point
    included. ``X`` is the rig state (:func:`rig_state_names`): the plant states, and
    with a dead time d the last ``delay_capacity`` held commands. With d = (m + r/h) h,
    0 <= r < h, the delayed ZOH input is the command of m + 1 samples ago for the first
    r of the interval and that of m samples ago for the rest; each part is integrated by
    ``n_sub`` RK4 sub-steps (exact switching instant, no interpolation). Commands before
    t = 0 are 0 (the rig starts at rest).

    Parameters
    ----------
    effect_names : tuple of str
        Effects of the truth model (``tuple(params.effects)``).
    n_sub : int
        RK4 sub-steps per sample (per part with a dead time), an integer >= 1.
    delay_capacity : int
        Held commands kept for a dead time (ignored without one).
    library : EffectLibrary
        Where the effects are looked up.

    Raises
    ------
    OptionError
        ``n_sub`` or ``delay_capacity`` is not an integer >= 1.
    """
    return _plant_step(tuple(effect_names), check_count(n_sub, "n_sub"),
                       check_count(delay_capacity, "delay_capacity"), library)


@lru_cache(maxsize=None)
def _plant_step(effect_names: tuple[str, ...], n_sub: int, delay_capacity: int,
                library: EffectLibrary) -> ca.Function:
    pl = plant(effect_names, library)
    nx = len(rig_state_names(effect_names, delay_capacity, library))
    X = ca.SX.sym("X", nx)
    u = ca.SX.sym("u")
    h = ca.SX.sym("h")
    p = ca.SX.sym("p", pl.f.size1_in(2))
    theta = ca.SX.sym("theta", pl.n_theta)
    Xp = X[:pl.nx]
    if pl.shift_index is None:
        X_next = rk4(pl.f, Xp, u, p, theta, h, n_sub)
    else:
        buf = X[pl.nx:]
        d = theta[pl.shift_index]
        m = ca.floor(d / h)
        r = d - m * h
        U = ca.vertcat(u, buf)               # U[j]: the command of j samples ago

        def held(j):                          # U[j] for a symbolic integer j
            return sum(ca.if_else(j == i, U[i], 0) for i in range(delay_capacity + 1))

        X1 = rk4(pl.f, Xp, held(m + 1), p, theta, r, n_sub)
        X2 = rk4(pl.f, X1, held(m), p, theta, h - r, n_sub)
        X_next = ca.vertcat(X2, u, buf[:-1])
    return ca.Function("plant_step", [X, u, h, p, theta], [X_next],
                       ["X", "u", "h", "p", "theta"], ["X_next"])


def check_delay(params: Parameters, delay_capacity: int = DELAY_CAPACITY) -> float:
    """The dead time of a parameter set [s] (0 without one), checked against the buffer.

    Raises
    ------
    DomainError
        d >= delay_capacity * sample_time: the rig keeps too few past commands.
    """
    pl = plant(tuple(params.effects), params.library)
    if pl.shift_index is None:
        return 0.0
    en, pn = pl.theta_layout[pl.shift_index]
    d = float(params.effects[en][pn])
    Ts = params.design["sample_time"]
    if not d < delay_capacity * Ts:
        raise DomainError(f"effects.{en}.{pn} = {d!r} s: the simulated rig keeps "
                          f"{delay_capacity} past commands, so the dead time must be below "
                          f"{delay_capacity * Ts:g} s at the sample time {Ts:g} s")
    return d


def plant_vector(truth: Parameters) -> np.ndarray:
    """The rig's parameter vector of a truth parameter set: ``[p (7), theta]``.

    ``p`` are the truth's nominal parameters (:data:`~workbench.model.params.PARAM_NAMES`),
    ``theta`` its effect parameters (:func:`workbench.model.symbolic.effect_vector`).
    The closed loop passes this to the plant; the controller and the observer get the
    design parameters separately.
    """
    check_delay(truth)
    return np.concatenate([truth.vector(), np.asarray(symbolic.effect_vector(truth), float)])


def quantise(value: ca.SX, step: ca.SX | float) -> ca.SX:
    """Round ``value`` to a multiple of ``step``; ``step`` = 0 leaves it unchanged (SX)."""
    return ca.if_else(step > 0, step * ca.floor(value / ca.fmax(step, 1e-300) + 0.5), value)


def step_error(params: Parameters, states: np.ndarray, inputs: np.ndarray, n_sub: int,
               n_check: int = 200, seed: int = 0) -> dict[str, float]:
    """Local error of the RK4 ZOH step against CVODES (tolerance 1e-12) on sampled steps.

    The plant ODE (:func:`workbench.model.plant.plant`, every effect) is integrated over
    one sample with the held input; the check is of the integration, so a dead time is
    not applied, and effect states missing from ``states`` start at 0 (rest) at each
    checked sample.

    Parameters
    ----------
    params : Parameters
    states : numpy.ndarray, shape (N, 4) or (N, nx)
        States at the sample instants of a simulated run (the first 4, or all plant
        states).
    inputs : numpy.ndarray, shape (N,)
        The held velocity commands [m/s].
    n_sub : int
        RK4 sub-steps per sample to check.
    n_check : int
        Number of randomly chosen samples (seeded by ``seed``).
    seed : int
        Seed of the choice of samples.

    Returns
    -------
    dict
        ``max_abs_error`` per state name (over the checked samples) and
        ``max_rel_error`` (error / (|step change| + 1e-12)).
    """
    names = tuple(params.effects)
    Ts = params.design["sample_time"]
    n_sub = check_count(n_sub, "n_sub")
    pl = plant(names, params.library)
    X = ca.SX.sym("X", pl.nx)
    npar = pl.f.size1_in(2)
    par = ca.SX.sym("par", 1 + npar + pl.n_theta)
    args = (par[0], par[1:1 + npar], par[1 + npar:])
    ode = pl.f(X, *args)
    integ = ca.integrator("cvodes_sample", "cvodes", {"x": X, "p": par, "ode": ode},
                          0.0, Ts, {"abstol": 1e-13, "reltol": 1e-12})
    step = ca.Function("rk4_step", [X, par], [rk4(pl.f, X, *args, Ts, n_sub)])
    p = params.vector()
    theta = np.asarray(symbolic.effect_vector(params), dtype=float)
    states = np.asarray(states, dtype=float)
    full = np.zeros((states.shape[0], pl.nx))
    full[:, :min(pl.nx, states.shape[1])] = states[:, :pl.nx]
    rng = np.random.default_rng(seed)
    n = len(inputs)
    idx = rng.choice(n - 1, size=min(n_check, n - 1), replace=False)
    err = np.zeros((len(idx), pl.nx))
    rel = np.zeros(len(idx))
    for j, k in enumerate(idx):
        x0 = full[k]
        pk = np.concatenate([[inputs[k]], p, theta])
        ref = integ(x0=x0, p=pk)["xf"].full().ravel()
        got = step(x0, pk).full().ravel()
        err[j] = np.abs(got - ref)
        rel[j] = np.max(err[j] / (np.abs(ref - x0) + 1e-12))
    return {"max_abs_error": dict(zip(pl.state_names, err.max(axis=0).tolist())),
            "max_rel_error": float(rel.max()), "n_checked": int(len(idx)), "n_sub": int(n_sub)}


__all__ = ["DELAY_CAPACITY", "check_count", "check_delay", "plant_step", "plant_vector",
           "quantise", "rig_state_names", "step_error"]
