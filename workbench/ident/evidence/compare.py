"""Compare a model with a measured run: fit percent per output as MATLAB ``compare``.

``fit = 100 (1 - ||y - yhat|| / ||y - mean(y)||)`` [%] per output channel, from -inf to
100; ``nrmse = ||y - yhat|| / ||y - mean(y)||`` (current MATLAB ``goodnessOfFit``
convention: 0 is perfect). Every fit belongs to a horizon, which is always reported:
pure simulation (infinite horizon) with the initial state estimated when a simulation
of the run stays with the measurements, k-step-ahead prediction when it diverges
(upright, closed-loop runs).
"""

from __future__ import annotations

from collections.abc import Sequence

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import OptionError
from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.problem import (FitProblem, FitResult, Horizon, choose_horizon,
                                     fit_percent, nrmse)
from workbench.model.params import Parameters
from workbench.protocol import ResultProtocol
from workbench.parallel import one_blas_thread

__all__ = ["CompareResult", "compare", "fit_percent", "nrmse"]


@dataclass
class CompareResult(ResultProtocol):
    """Measured against model outputs.

    Attributes
    ----------
    time : numpy.ndarray, shape (N,)
    outputs : numpy.ndarray, shape (N, ny)
        Measured outputs (``alpha`` [rad], ``x`` [m]).
    predicted : numpy.ndarray, shape (N, ny)
        Model outputs on the horizon of :attr:`horizon`.
    states : numpy.ndarray, shape (N, nx)
        Model states.
    output_names : tuple of str
    fit_percent, nrmse : dict of str to float
        Per excited output (an output that does not move is left out).
    horizon : Horizon
    x0 : numpy.ndarray
        Initial state used (estimated in simulation mode).
    excited : dict of str to bool
    notes : list of str
    fit : FitResult
    """

    time: np.ndarray
    outputs: np.ndarray
    predicted: np.ndarray
    states: np.ndarray
    output_names: tuple[str, ...]
    fit_percent: dict[str, float]
    nrmse: dict[str, float]
    horizon: Horizon
    x0: np.ndarray
    excited: dict[str, bool]
    notes: list[str] = field(default_factory=list)
    fit: FitResult | None = None

    @property
    def residuals(self) -> np.ndarray:
        """Measured minus model, shape (N, ny)."""
        return self.outputs - self.predicted

    def summary(self, dt: float | None = None) -> dict:
        return {"fit_percent": dict(self.fit_percent), "nrmse": dict(self.nrmse),
                "nrmse_convention": "||y - yhat|| / ||y - mean(y)|| (0 is perfect)",
                "horizon": self.horizon.to_dict(dt), "x0": self.x0[:4].tolist(),
                "excited": self.excited, "notes": list(self.notes)}

    def to_dict(self, dt: float | None = None) -> dict:
        """The fit per output, the horizon, the initial state and the notes
        (:meth:`summary`).

        Parameters
        ----------
        dt : float, optional
            Sample interval [s], to give a prediction horizon in seconds too.

        Returns
        -------
        dict
        """
        return self.summary(dt)

    def plot(self, ax: Any = None) -> Any:
        """Measured against model outputs and the residuals
        (:func:`workbench.ident.plots.plot_compare`).

        Parameters
        ----------
        ax : array of 2 x (compared outputs) matplotlib Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.ident.plots import plot_compare

        return plot_compare(self.time, self.outputs, {"model": (self.predicted, self.fit_percent)},
                            output_names=self.output_names, ax=ax)


@one_blas_thread
def compare(meas: Measurement, params: Parameters | None = None,
            horizon: Horizon | str | int | None = None,
            estimate_x0: bool = True, effects: Sequence[str] | None = None,
            problem: FitProblem | None = None) -> CompareResult:
    """Simulate (or predict) the model with the measured input and score it.

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        The model: nominal values and ``[effects.*]``.
    horizon : None, "auto", "simulation", "prediction" or int k
        None/"auto": simulation unless the model's simulation of the run diverges,
        then k-step prediction (window of
        :func:`~workbench.ident.fitting.problem.prediction_window_s`) with each window's initial
        state estimated.
    estimate_x0 : bool
        Fit the initial state (simulation mode) by least squares; otherwise take it
        from the smoothed measurements.
    effects : sequence of str, optional
        Effects of the model (default: those of ``params``).
    problem : FitProblem, optional
        A problem already built for this run; ``params``, ``effects`` and ``horizon``
        may then be left out and must match it when given.

    Returns
    -------
    CompareResult

    Raises
    ------
    OptionError
        ``params`` missing without a ``problem``, or ``meas``, ``params``, ``effects``
        or ``horizon`` in conflict with ``problem``.
    """
    if problem is None:
        if params is None:
            raise OptionError("compare needs params (or a problem); got neither")
        prob = FitProblem(meas, params, effects=effects, horizon=horizon)
    else:
        _check_matches(problem, meas, params, effects, horizon)
        prob = problem
    names = prob.x0_names() if estimate_x0 else []
    fr = prob.fit(names, max_nfev=30)
    exc = meas.excited()
    notes = []
    if not exc["x"]:
        notes.append("x is not excited (the carriage does not move): only alpha is compared")
    return CompareResult(time=meas.time, outputs=meas.outputs, predicted=fr.outputs,
                         states=fr.states, output_names=prob.model.output_names,
                         fit_percent=fr.fit_percent, nrmse=fr.nrmse, horizon=prob.horizon,
                         x0=fr.x0, excited=exc, notes=notes, fit=fr)


def _check_matches(prob: FitProblem, meas, params, effects, horizon) -> None:
    """Raise OptionError when arguments given next to ``problem`` disagree with it."""
    bad = []
    if meas is not prob.meas:
        bad.append(f"meas {getattr(meas, 'source', meas)!r} is not the problem's measurement "
                   f"{prob.meas.source!r}")
    if params is not None and params is not prob.params and \
            params.digest() != prob.params.digest():
        bad.append("params differ from the problem's parameter set")
    if effects is not None and tuple(effects) != prob.effects:
        bad.append(f"effects {list(effects)} differ from the problem's {list(prob.effects)}")
    if horizon is not None:
        h = horizon if isinstance(horizon, Horizon) else choose_horizon(meas, horizon, params=prob.params)
        if (h.kind, h.k) != (prob.horizon.kind, prob.horizon.k):
            bad.append(f"horizon {horizon!r} ({h.kind}, k = {h.k}) differs from the "
                       f"problem's ({prob.horizon.kind}, k = {prob.horizon.k})")
    if bad:
        raise OptionError("compare(problem=...): " + "; ".join(bad)
                          + "; pass only the problem, or arguments that match it")


def fit_table(fits: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.2f} %" for k, v in fits.items())

