"""Checks of user input shared by every package: counts, seeds, real numbers, parameter sets.

A leaf module like ``errors.py`` (it imports only the errors, NumPy and the standard
library), so any layer may use it. Each check raises from the project's hierarchy with a
message naming the value received and what was expected; a bool is never taken for a
number (``True`` is an ``int`` in Python, but ``runs=True`` is a mistake).
"""

from __future__ import annotations

import math
import os
import re
from typing import Any, TypeVar

import numpy as np

from workbench.errors import DomainError, InputTypeError, OptionError

__all__ = ["DEFAULT_BUDGET", "MAX_MEMORY_GB", "MAX_TOML_BYTES", "MAX_TOML_DEPTH",
           "MAX_TOML_KEY_PARTS", "MIN_MEMORY_GB", "check_cost", "check_count", "check_finite",
           "check_params", "check_seed", "check_toml_text", "check_type", "is_integer",
           "is_real", "is_sequence", "memory_budget"]

#: Default memory budget [bytes]: 2 GiB (half the available RAM when that is less, the
#: machine being shared).
DEFAULT_BUDGET = 2 * 2 ** 30
#: The range of a memory budget given with ``--memory-gb`` or ``WORKBENCH_MEMORY_GB`` [GiB].
MIN_MEMORY_GB, MAX_MEMORY_GB = 0.001, 4096.0


def memory_budget(memory_gb: Any = None) -> int:
    """Bytes a command may use: every cost estimate is checked against it.

    Parameters
    ----------
    memory_gb : float, optional
        Budget [GiB] in [:data:`MIN_MEMORY_GB`, :data:`MAX_MEMORY_GB`]; default
        ``WORKBENCH_MEMORY_GB``, else min(:data:`DEFAULT_BUDGET`, half the available RAM).

    Returns
    -------
    int

    Raises
    ------
    OptionError
        ``memory_gb`` (or ``WORKBENCH_MEMORY_GB``, also when set to an empty string) is not
        a number in that range.
    """
    rng = f"[{MIN_MEMORY_GB:g}, {MAX_MEMORY_GB:g}]"
    if memory_gb is None:
        env = os.environ.get("WORKBENCH_MEMORY_GB")
        if env is not None:
            try:
                memory_gb = float(env)
            except ValueError:
                raise OptionError(f"WORKBENCH_MEMORY_GB = {env!r}; expected a number of GiB in "
                                  f"{rng} (or leave it unset)") from None
            if not (math.isfinite(memory_gb) and MIN_MEMORY_GB <= memory_gb <= MAX_MEMORY_GB):
                raise OptionError(f"WORKBENCH_MEMORY_GB = {env!r}; expected a number of GiB in "
                                  f"{rng}")
    if memory_gb is not None:
        if not (is_real(memory_gb) and math.isfinite(memory_gb)
                and MIN_MEMORY_GB <= memory_gb <= MAX_MEMORY_GB):
            raise OptionError(f"memory_gb = {memory_gb!r}; expected a number of GiB in {rng}")
        return int(float(memory_gb) * 2 ** 30)
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return min(int(line.split()[1]) * 1024 // 2, DEFAULT_BUDGET)
    except OSError:
        pass
    return DEFAULT_BUDGET


def check_cost(need: float, what: str, lower: str, memory_gb: Any = None,
               error: type[Exception] = OptionError) -> None:
    """Refuse work whose estimated peak memory exceeds the budget, before doing it.

    Parameters
    ----------
    need : float
        The estimate [bytes].
    what : str
        What costs it, e.g. ``"--points 1000000 (8.2 kB per point)"``.
    lower : str
        How to lower it, e.g. ``"use fewer --points"``.
    memory_gb : float, optional
        The budget (default :func:`memory_budget`).
    error : type
        The exception to raise (:class:`~workbench.errors.OptionError` for an option,
        :class:`~workbench.errors.DataError` for a file).

    Raises
    ------
    OptionError or ``error``
        ``need`` exceeds the budget; the message gives both and ``lower``.
    """
    budget = memory_budget(memory_gb)
    if need > budget:
        raise error(f"{what} needs about {need / 2 ** 30:.3g} GiB of memory, more than the "
                    f"{budget / 2 ** 30:.3g} GiB budget; {lower} (or raise the budget with "
                    f"WORKBENCH_MEMORY_GB)")


#: Largest TOML file read [bytes]: a parameter file holds a few kB.
MAX_TOML_BYTES = 1 * 2 ** 20
#: Deepest nesting of arrays and inline tables in a TOML file (the parser recurses once per
#: level; a parameter file nests two).
MAX_TOML_DEPTH = 32
#: Most parts of one dotted key (``a.b.c`` has 3): the parser keeps every prefix of a key,
#: so its memory grows with the square of the parts (a 50,000-part key took 9.7 GB).
MAX_TOML_KEY_PARTS = 32

# the tokens of a TOML text that matter for its shape: strings and comments (skipped),
# brackets, braces, "=", "," and "." (anything else is a word or a number)
_TOML_TOKEN = re.compile(r'"""(?:[^\\]|\\.)*?"""' r"|'''.*?'''" r'|"(?:[^"\\\n]|\\.)*"'
                         r"|'[^'\n]*'|#[^\n]*|[\[\]{}=,.\n]", re.DOTALL)


def check_toml_text(text: str, source: str, error: type[Exception] = OptionError) -> None:
    """Refuse a TOML text whose parsing would cost more than its size suggests, before
    :mod:`tomllib` sees it: longer than :data:`MAX_TOML_BYTES`, nested deeper than
    :data:`MAX_TOML_DEPTH`, or with a dotted key of more than :data:`MAX_TOML_KEY_PARTS`
    parts. One pass over the text, linear in its length.

    Parameters
    ----------
    text : str
        The file's text.
    source : str
        The file, for the message.
    error : type
        The exception to raise (the model's :class:`~workbench.errors.ParameterError`).

    Raises
    ------
    ``error``
        Naming the size, depth or key and the limit.
    """
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_TOML_BYTES:
        raise error(f"{source} has {size} bytes, more than the {MAX_TOML_BYTES} bytes a TOML "
                    f"parameter file may have (a parameter set holds a few kB)")
    stack: list[str] = []          # "h" table header, "[" array, "{" inline table
    key, parts, line = True, 1, 1  # in a key (not a value); parts of the current key
    for m in _TOML_TOKEN.finditer(text):
        tok = m.group()
        if tok == "\n":
            line += 1
            if not stack or stack[-1] == "h":
                stack.clear()
                key, parts = True, 1
        elif tok in "[{":
            if tok == "{":
                stack.append("{")
                key, parts = True, 1
            elif key and (not stack or stack[-1] == "h"):
                stack.append("h")      # [table] or [[array of tables]]
                parts = 1
            else:
                stack.append("[")
            if len(stack) > MAX_TOML_DEPTH:
                raise error(f"{source}, line {line}: arrays or tables nested more than "
                            f"{MAX_TOML_DEPTH} deep; a parameter file nests at most two")
        elif tok in "]}":
            top = stack.pop() if stack else ""
            key = top == "h"
        elif tok == "=":
            key, parts = False, 1
        elif tok == ",":
            if stack and stack[-1] == "{":
                key, parts = True, 1
        elif tok == "." and key:
            parts += 1
            if parts > MAX_TOML_KEY_PARTS:
                raise error(f"{source}, line {line}: a dotted key of more than "
                            f"{MAX_TOML_KEY_PARTS} parts; a parameter file's keys have at "
                            f"most three (effects.NAME.key)")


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
