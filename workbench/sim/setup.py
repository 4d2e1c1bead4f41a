"""The set-up of a closed-loop run: initial loop state, exogenous inputs W, p, theta, q.

The one home of how a tracking run (upright, in phase 1, the hand-over long past) and a
swing-up run (hanging at rest, in phase 0) start, used by
:func:`~workbench.sim.runs.track`, :func:`~workbench.sim.runs.simulate_swingup`,
the sweep (:mod:`workbench.studies.sweep`) and the Monte Carlo study
(:mod:`workbench.robust.montecarlo`). Every vector is filled by the named layouts of
:mod:`workbench.sim.loop`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.errors import DomainError
from workbench.model.params import Parameters
from workbench.sim.loop import (
    INPUT_LAYOUT, S_TRUTH, STATE_LAYOUT, W_NOISE, W_REFERENCE, settings_vector,
)
from workbench.sim.planner import Trajectory
from workbench.sim.rig import plant_vector

#: t_switch of a tracking run's initial state [s]: the hand-over (and its blend and the
#: reference's return) lies far in the past, so the tracking law acts alone from t = 0.
LONG_AGO = -1e3


@dataclass
class RunSetup:
    """The inputs of one closed-loop run (:meth:`~workbench.sim.loop.ClosedLoop.run`).

    Attributes
    ----------
    s0 : numpy.ndarray, shape (14,)
        Initial loop state (:data:`~workbench.sim.loop.STATE_LAYOUT`; the truth's extra
        states start at rest).
    W : numpy.ndarray, shape (6, N)
        Per-sample inputs (:data:`~workbench.sim.loop.INPUT_LAYOUT`).
    p : numpy.ndarray, shape (7,)
        Design parameters of the controller and the observer
        (:data:`~workbench.sim.loop.PARAM_LAYOUT`).
    theta : numpy.ndarray
        The truth plant's vector (:func:`~workbench.sim.rig.plant_vector`).
    q : numpy.ndarray
        Loop settings (:data:`~workbench.sim.loop.SETTINGS_LAYOUT`).
    gp : numpy.ndarray
        The GP's loop vector (zeros when no GP is used).
    """

    s0: np.ndarray
    W: np.ndarray
    p: np.ndarray
    theta: np.ndarray
    q: np.ndarray
    gp: np.ndarray

    def spec(self) -> dict[str, Any]:
        """The run as a :meth:`~workbench.sim.loop.BatchRunner.run` spec (a dict by name)."""
        return {"s0": self.s0, "W": self.W, "p": self.p, "theta": self.theta, "q": self.q,
                "gp": self.gp}


def noise_inputs(params: Parameters, seed: int, n: int) -> np.ndarray:
    """The exogenous inputs W of ``n`` samples with seeded measurement noise, no reference.

    Parameters
    ----------
    params : Parameters
        Its ``sim.noise_std_alpha`` [rad] and ``sim.noise_std_x`` [m].
    seed : int
        Seed of the noise generator (numpy ``default_rng``).
    n : int
        Samples.

    Returns
    -------
    numpy.ndarray, shape (6, n)
        Rows :data:`~workbench.sim.loop.INPUT_LAYOUT`; the reference rows are zero.
    """
    rng = np.random.default_rng(seed)
    W = np.zeros((len(INPUT_LAYOUT), n))
    noise = W[W_NOISE]
    noise[0] = params.sim["noise_std_alpha"] * rng.standard_normal(n)
    noise[1] = params.sim["noise_std_x"] * rng.standard_normal(n)
    return W


def tracking_inputs(params: Parameters, trajectory: Trajectory, seed: int) -> np.ndarray:
    """W of a tracking run: seeded measurement noise and the planned y_d with its derivatives.

    Parameters
    ----------
    params : Parameters
    trajectory : Trajectory
        The planned output (its ``y_d``, shape (N, 4)).
    seed : int
        Seed of the measurement noise.

    Returns
    -------
    numpy.ndarray, shape (6, N)
    """
    W = noise_inputs(params, seed, len(trajectory.time))
    W[W_REFERENCE] = trajectory.y_d.T
    return W


def tracking_state(initial_state: Any) -> np.ndarray:
    """Initial loop state of a tracking run from the true state [alpha, alpha_dot, x, x_dot].

    The observer starts from the true alpha(0) and x(0) with zero rates and zero
    disturbance estimate; the loop is in phase 1 (tracking) with the hand-over
    :data:`LONG_AGO`.

    Parameters
    ----------
    initial_state : array_like, shape (4,)
        True initial state [rad, rad/s, m, m/s].

    Returns
    -------
    numpy.ndarray, shape (14,)

    Raises
    ------
    DomainError
        Not 4 finite numbers.
    """
    X0 = np.asarray(initial_state, dtype=float).reshape(-1)
    if X0.shape != (4,) or not np.all(np.isfinite(X0)):
        raise DomainError(f"initial_state must be 4 finite numbers, got {initial_state!r}")
    s0 = np.zeros(len(STATE_LAYOUT))
    s0[S_TRUTH] = X0
    true = dict(zip(STATE_LAYOUT[S_TRUTH], X0))
    s0[STATE_LAYOUT.index("alpha_hat")] = true["alpha"]
    s0[STATE_LAYOUT.index("x_hat")] = true["x"]
    s0[STATE_LAYOUT.index("phase")] = 1.0
    s0[STATE_LAYOUT.index("t_switch")] = LONG_AGO
    return s0


def swingup_state() -> np.ndarray:
    """Initial loop state of a swing-up: hanging at rest (alpha = -pi), observer agreeing,
    phase 0.

    Returns
    -------
    numpy.ndarray, shape (14,)
    """
    s0 = np.zeros(len(STATE_LAYOUT))
    s0[STATE_LAYOUT.index("alpha")] = -math.pi
    s0[STATE_LAYOUT.index("alpha_hat")] = -math.pi
    return s0


def tracking_setup(params: Parameters, trajectory: Trajectory, seed: int, mode: str,
                   gp_vector: np.ndarray, truth: Parameters | None = None,
                   initial_state: Any = None,
                   settings: Mapping[str, float] | None = None) -> RunSetup:
    """Everything a tracking run needs.

    Parameters
    ----------
    params : Parameters
        The design model of the controller and the observer (``p``, ``q``, the noise).
    trajectory : Trajectory
        The planned output.
    seed : int
        Seed of the measurement noise.
    mode : str
        Compensation mode (:data:`~workbench.sim.controller.MODES`).
    gp_vector : numpy.ndarray
        The GP's loop vector.
    truth : Parameters, optional
        The simulated rig's plant (default ``params``).
    initial_state : array_like, shape (4,), optional
        True initial state (default upright at rest at y_d(0)).
    settings : mapping of str to float, optional
        Loop settings by name (:func:`~workbench.sim.loop.settings_vector`).

    Returns
    -------
    RunSetup
    """
    W = tracking_inputs(params, trajectory, seed)
    X0 = [0.0, 0.0, trajectory.y_d[0, 0], 0.0] if initial_state is None else initial_state
    s0 = tracking_state(X0)
    return _setup(params, s0, W, mode, gp_vector, truth, settings)


def swingup_setup(params: Parameters, n: int, seed: int, mode: str, gp_vector: np.ndarray,
                  truth: Parameters | None = None,
                  settings: Mapping[str, float] | None = None) -> RunSetup:
    """Everything a swing-up run of ``n`` samples needs (no reference: y_d = 0).

    Parameters
    ----------
    params : Parameters
        The design model of the controller and the observer.
    n : int
        Samples.
    seed : int
        Seed of the measurement noise.
    mode : str
        Compensation mode after the hand-over.
    gp_vector : numpy.ndarray
        The GP's loop vector.
    truth : Parameters, optional
        The simulated rig's plant (default ``params``).
    settings : mapping of str to float, optional
        Loop settings by name.

    Returns
    -------
    RunSetup
    """
    W = noise_inputs(params, seed, n)
    return _setup(params, swingup_state(), W, mode, gp_vector, truth, settings)


def _setup(params, s0, W, mode, gp_vector, truth, settings) -> RunSetup:
    p = params.vector()
    theta = plant_vector(params if truth is None else truth)   # the rig's plant: the truth
    q = settings_vector(params, mode, **(settings or {}))
    return RunSetup(s0=s0, W=W, p=p, theta=theta, q=q, gp=np.asarray(gp_vector))


__all__ = ["LONG_AGO", "RunSetup", "noise_inputs", "swingup_setup", "swingup_state",
           "tracking_inputs", "tracking_setup", "tracking_state"]
