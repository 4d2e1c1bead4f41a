"""Design: gains, feedforward, observer, compensation and swing-up, as derived.

Numeric entry points evaluate the CasADi functions of :mod:`workbench.design.derive`
on a grid of angles at once, after checking the angles lie in the design domain.

>>> from workbench.design import gains
>>> g = gains([0.0, 0.2])          # default parameter set
>>> g.k_R.shape, g.H_O.shape
((2, 4), (2, 5, 2))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from workbench.design.derive import (
    ANGLE_FUNCTIONS, H_O_COLUMNS, H_O_ENTRIES, OBSERVER_STATES, formula, functions,
)
from workbench.errors import DomainError, InputTypeError, OptionError
from workbench.model.grid import GridEvaluator
from workbench.model.params import Parameters
from workbench.validate import check_params
from workbench.protocol import ResultProtocol

#: Half-width of the design domain |alpha| < ALPHA_LIMIT [rad]: cos(alpha) = 0 at the ends.
ALPHA_LIMIT = math.pi / 2

SINGULARITY_NOTE = (
    "at |alpha| = pi/2 cos(alpha) = 0: the carriage acceleration no longer acts on the "
    "pendulum, det Q_S = g^2 si^2 cos^2 / (T1^4 a^4) vanishes and k_R1, k_R2, k_S0, k_S1 "
    "(which divide by cos(alpha)) are singular")


def check_alpha(alpha: Any, limit: float = ALPHA_LIMIT, name: str = "alpha") -> np.ndarray:
    """Validate angles for the gain-scheduled design.

    Parameters
    ----------
    alpha : float or array_like, shape (N,)
        Angles [rad].
    limit : float
        Open bound on |alpha| [rad].
    name : str
        Name of the argument in error messages.

    Returns
    -------
    numpy.ndarray, shape (N,)

    Raises
    ------
    InputTypeError
        Not numeric.
    DomainError
        A value is not finite or lies at or beyond the limit.
    """
    try:
        raw = np.asarray(alpha)
    except (TypeError, ValueError):
        raw = np.asarray(None, dtype=object)
    items = raw.ravel().tolist() if raw.dtype == object else []
    if isinstance(alpha, (list, tuple)) and raw.dtype != object:
        try:
            mixed = np.asarray(alpha, dtype=object).ravel().tolist()
        except (TypeError, ValueError):
            mixed = []
        if any(isinstance(v, (bool, np.bool_, complex, str)) for v in mixed):
            raw, items = np.asarray(mixed, dtype=object), mixed
    # bools, complex numbers and strings are not angles (numpy would convert them silently)
    if raw.dtype.kind not in "iuf" and not (raw.dtype == object and items and all(
            isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, (bool, np.bool_)) for v in items)):
        raise InputTypeError(f"{name} must be a number or an array of real numbers [rad], "
                             f"got {alpha!r} ({raw.dtype.name})")
    try:
        arr = np.atleast_1d(np.asarray(raw, dtype=float))
    except (TypeError, ValueError, OverflowError):
        raise InputTypeError(f"{name} must be a number or an array of numbers, got {alpha!r}") from None
    if arr.ndim != 1:
        raise DomainError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise DomainError(f"{name} = {float(arr[bad][0])!r} is not finite")
    out = np.abs(arr) >= limit
    if out.any():
        v = float(arr[out][0])
        raise DomainError(
            f"{name} = {v!r} rad is outside the design domain |alpha| < {limit:.6g} rad; "
            + (SINGULARITY_NOTE if limit == ALPHA_LIMIT else "") )
    return arr


def _params(params: Parameters | None) -> Parameters:
    return check_params(params, Parameters)


def evaluate(name: str, alpha: Any, params: Parameters | None = None,
             limit: float = ALPHA_LIMIT) -> np.ndarray:
    """Evaluate one derived function of alpha on a grid.

    Parameters
    ----------
    name : str
        One of :data:`~workbench.design.derive.ANGLE_FUNCTIONS` (``"k_R"``,
        ``"A_R"``, ``"det_Q_S"``, ...).
    alpha : float or array_like, shape (N,)
        Angles [rad], |alpha| < ``limit``.
    params : Parameters, optional
        Default set when omitted.
    limit : float
        Open bound on |alpha| [rad] (default the design domain, :data:`ALPHA_LIMIT`).

    Returns
    -------
    numpy.ndarray, shape (N, rows, cols)
    """
    if name not in ANGLE_FUNCTIONS:
        raise OptionError(f"unknown derived function {name!r}; expected one of {list(ANGLE_FUNCTIONS)}")
    arr = check_alpha(alpha, limit)
    return _evaluator(name)(arr, _params(params).vector())[0]


@lru_cache(maxsize=None)
def _evaluator(name: str) -> GridEvaluator:
    """One (compiled) grid evaluator per derived function, built on first use."""
    return GridEvaluator(functions()[name])


@dataclass(frozen=True)
class GainSet(ResultProtocol):
    """Gains of the design on a grid of angles.

    Attributes
    ----------
    alpha : numpy.ndarray, shape (N,)
        Angles [rad].
    k_R : numpy.ndarray, shape (N, 4)
        State feedback k_R1..k_R4 of u = -k^T X (units m/s per state unit).
    k_V : numpy.ndarray, shape (N, 4)
        Feedforward gains k_V0..k_V3 of (21) (multiply y_d and its derivatives).
    k_S : numpy.ndarray, shape (N, 2)
        Compensation gains k_S0, k_S1 of (37) (multiply tau_R_hat and its derivative).
    H_O : numpy.ndarray, shape (N, 5, 2)
        Observer gains; rows follow :data:`OBSERVER_STATES`, columns
        :data:`H_O_COLUMNS`.
    params : Parameters
    """

    alpha: np.ndarray
    k_R: np.ndarray
    k_V: np.ndarray
    k_S: np.ndarray
    H_O: np.ndarray
    params: Parameters

    H_O_columns: tuple[str, str] = H_O_COLUMNS

    def to_dict(self, i: int = 0) -> dict[str, Any]:
        """The gains at grid point ``i`` in the JSON layout of ``workbench gains``."""
        return {
            "alpha": float(self.alpha[i]),
            "k_R": self.k_R[i].tolist(),
            "k_V": self.k_V[i].tolist(),
            "k_S": self.k_S[i].tolist(),
            "H_O": self.H_O[i].tolist(),
            "H_O_columns": list(self.H_O_columns),
            "H_O_rows": list(OBSERVER_STATES),
            "params": self.params.to_mapping(),
        }


def gains(alpha: Any, params: Parameters | None = None) -> GainSet:
    """k_R, k_V, k_S and H_O at the given angles.

    Parameters
    ----------
    alpha : float or array_like, shape (N,)
        Angles [rad] with |alpha| < pi/2.
    params : Parameters, optional
        Default set when omitted.

    Raises
    ------
    DomainError
        An angle at or beyond pi/2, where the gains are singular, or not finite.
    """
    prm = _params(params)
    arr = check_alpha(alpha)
    k_R, k_V, k_S, H_O = _evaluator("gains")(arr, prm.vector())
    for nm, v in (("k_R", k_R), ("k_V", k_V), ("k_S", k_S), ("H_O", H_O)):
        if not np.all(np.isfinite(v)):
            i = int(np.argwhere(~np.isfinite(np.asarray(v).reshape(arr.size, -1)))[0][0])
            raise DomainError(f"{nm} is not finite at alpha = {float(arr[i])!r} rad for this "
                              f"parameter set (overflow; check the plant values)")
    return GainSet(alpha=arr, k_R=k_R[:, :, 0], k_V=k_V[:, :, 0], k_S=k_S[:, :, 0],
                   H_O=H_O, params=prm)


__all__ = ["ALPHA_LIMIT", "GainSet", "H_O_COLUMNS", "H_O_ENTRIES", "OBSERVER_STATES",
           "check_alpha", "evaluate", "formula", "functions", "gains"]
