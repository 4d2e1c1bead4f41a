"""Checks of user input shared by every package: counts, seeds, real numbers, parameter sets.

A leaf module like ``errors.py`` (it imports only the errors, NumPy and the standard
library), so any layer may use it. Each check raises from the project's hierarchy with a
message naming the value received and what was expected; a bool is never taken for a
number (``True`` is an ``int`` in Python, but ``runs=True`` is a mistake).
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import numpy as np

from workbench.errors import DomainError, InputTypeError, OptionError

__all__ = ["check_count", "check_finite", "check_params", "check_seed", "check_type",
           "is_integer", "is_real", "is_sequence"]

T = TypeVar("T")


def is_integer(value: Any) -> bool:
    """True for a Python or NumPy integer, False for a bool and everything else."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def is_real(value: Any) -> bool:
    """True for a Python or NumPy integer or float (finite or not), False for a bool."""
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, bool))


def is_sequence(value: Any) -> bool:
    """True for an iterable other than a string or bytes (a list, tuple, range, array)."""
    return not isinstance(value, (str, bytes)) and hasattr(value, "__iter__")


def check_type(value: Any, cls: type[T], what: str) -> T:
    """Validate the type of an object argument.

    Parameters
    ----------
    value : Any
        The value received.
    cls : type
        The class expected (an instance of a subclass passes).
    what : str
        The start of the message, e.g. ``"trajectory must be a Trajectory"``; the type
        received follows (``", got dict"``).

    Returns
    -------
    object
        ``value`` itself.

    Raises
    ------
    InputTypeError
        ``value`` is not a ``cls``.
    """
    if not isinstance(value, cls):
        raise InputTypeError(f"{what}, got {type(value).__name__}")
    return value


def check_count(value: Any, name: str, lo: int = 1) -> int:
    """Validate a count such as ``n_sub``, ``chunk`` or ``runs``: an integer >= ``lo``.

    Parameters
    ----------
    value : Any
        The value received.
    name : str
        Its name in the message.
    lo : int, optional
        The smallest value allowed (default 1).

    Returns
    -------
    int
        ``value`` as a Python int.

    Raises
    ------
    OptionError
        Not an integer (a bool or a float is refused) or smaller than ``lo``; zero
        sub-steps or an empty chunk would freeze the plant without any error.
    """
    if not is_integer(value) or value < lo:
        raise OptionError(f"{name} = {value!r} must be an integer >= {lo}")
    return int(value)


def check_seed(seed: Any) -> int:
    """Validate a random seed: a non-negative integer.

    Raises
    ------
    InputTypeError
        Not an integer (a bool is refused).
    OptionError
        Negative or too large.
    """
    if not is_integer(seed):
        raise InputTypeError(f"seed must be a non-negative integer, got {seed!r} "
                             f"({type(seed).__name__})")
    if not 0 <= int(seed) < 2 ** 63:
        raise OptionError(f"seed = {seed!r} must lie in [0, 2**63)")
    return int(seed)


def check_finite(value: Any, name: str) -> float:
    """Validate a finite real number.

    Raises
    ------
    InputTypeError
        Not a real number (a bool, a string or an array is refused).
    DomainError
        Infinite or NaN.
    """
    if not is_real(value):
        raise InputTypeError(f"{name} = {value!r} must be a real number, got "
                             f"{type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise DomainError(f"{name} = {value!r} is not finite")
    return v


def check_params(params: Any, cls: type[T]) -> T:
    """The parameter set to use: ``cls.default()`` for None, else ``params`` itself.

    ``cls`` is :class:`workbench.model.params.Parameters`; it is passed in because this
    module sits below the model package.

    Raises
    ------
    InputTypeError
        ``params`` is neither None nor a ``cls``.
    """
    if params is None:
        return cls.default()
    return check_type(params, cls, "params must be a workbench Parameters set")
