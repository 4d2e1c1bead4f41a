"""Gaussian-process learning of the friction term from the swing-up (Sect. 5-6).

>>> from workbench.sim import simulate_swingup
>>> from workbench.gp import train_gp
>>> gp = train_gp(simulate_swingup(seed=0))
>>> mu, sd = gp.predict([0.5, 1.0], return_std=True)
>>> mu.shape, bool((sd > 0).all())
((2,), True)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.errors import DataError, InputTypeError
from workbench.gp.estimator import (
    KERNELS, ExtrapolationWarning, FrictionGP, make_kernel, true_friction,
)
from workbench.gp.export import (
    DEFAULT_LOOP_FORM, chebyshev_vector, exact_functions, loop_function, loop_mean, loop_mean_cheb,
    loop_vector, zero_loop_vector,
)
from workbench.model.symbolic import OBSERVER_STATES
from workbench.validate import is_real

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters


def observer_delay(params: Parameters) -> float:
    """Low-frequency delay of the observer's disturbance estimate, 3/|s_O| [s].

    The pendulum block of the observer error dynamics has the characteristic polynomial
    (s - s_O)^3 and the gain h51 = -s_O^3, so tau_R_hat / tau_R = (-s_O)^3 / (s - s_O)^3,
    whose group delay at low frequency is 3/|s_O| (0.1 s for s_O = -30 rad/s).
    """
    return 3.0 / abs(params.design["s_O"])


def training_data(swingup_result: Any, delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and targets of Sect. 6 from a swing-up run: (alpha_dot_hat, tau_R_hat).

    Only the swing-up phase (before the hand-over) is used.

    Parameters
    ----------
    swingup_result : SimResult
        A swing-up run (any object with ``time``, ``phase`` and ``estimates``, like
        :class:`~workbench.sim.loop.SimResult`).
    delay : float
        Pair tau_R_hat(t) with alpha_dot_hat(t - delay) [s] (0: simultaneous estimates,
        as in the paper). ``observer_delay(params)`` compensates the estimate's lag.

    Raises
    ------
    InputTypeError
        Not a run (no ``time``, ``phase``, ``estimates``), or a non-numeric ``delay``.
    DataError
        The run has no swing-up phase.
    """
    # duck-typed: the GP sits below the simulation and does not import it
    if not all(hasattr(swingup_result, k) for k in ("time", "phase", "estimates")):
        raise InputTypeError(f"expected a SimResult of simulate_swingup, got "
                             f"{type(swingup_result).__name__}")
    sel = swingup_result.phase < 0.5
    if not is_real(delay):
        raise InputTypeError(f"delay = {delay!r} must be a real number [s], got "
                             f"{type(delay).__name__}")
    if not (np.isfinite(delay) and delay >= 0):
        raise DataError(f"delay = {delay!r} s must be a non-negative number")
    Ts = float(swingup_result.time[1] - swingup_result.time[0]) if len(swingup_result.time) > 1 else 1.0
    d = int(round(delay / Ts))
    n = int(sel.sum())
    if n - d < 3:
        raise DataError(f"the run has {n} swing-up samples, too few to learn from "
                        f"(with a delay of {d} samples)")
    est = swingup_result.estimates[:n]
    i_ad, i_tau = OBSERVER_STATES.index("alpha_dot"), OBSERVER_STATES.index("tau_R")
    return est[:n - d, i_ad].copy(), est[d:n, i_tau].copy()


def train_gp(swingup_result: Any, n_train: int = 300, kernel: str = "se", seed: int = 0,
             subsample: str = "time", n_restarts: int = 2, delay: float = 0.0) -> FrictionGP:
    """Fit a :class:`FrictionGP` to the observer's estimates of one swing-up run.

    Parameters
    ----------
    swingup_result : SimResult
        From :func:`workbench.sim.simulate_swingup`.
    n_train : int
        Training points (evenly subsampled in time by default).
    kernel : {"se", "se+linear"}
    seed : int
        Seed of the optimiser restarts.
    subsample : {"time", "stratified"}
    n_restarts : int
    delay : float
        Time alignment of the pairs [s], see :func:`training_data` (0 = the paper).

    Returns
    -------
    FrictionGP
        Fitted.
    """
    X, y = training_data(swingup_result, delay)
    return FrictionGP(kernel=kernel, n_train=n_train, subsample=subsample,
                      n_restarts=n_restarts, random_state=seed).fit(X, y)


__all__ = ["DEFAULT_LOOP_FORM", "ExtrapolationWarning", "FrictionGP", "KERNELS",
           "chebyshev_vector", "exact_functions", "loop_function", "loop_mean", "loop_mean_cheb",
           "loop_vector", "zero_loop_vector", "make_kernel", "observer_delay", "train_gp", "training_data", "true_friction"]
