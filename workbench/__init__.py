"""Pendulum control-design workbench.

Derive, verify, certify, simulate and validate the extended-linearisation controller
and the combined state and disturbance observer of an inverted pendulum on a
velocity-controlled carriage (H. Aschemann, C. Tarin, "Gaussian Process Based
Disturbance Compensation for an Inverted Pendulum").
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("pendulum-workbench")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from workbench.errors import (  # noqa: E402
    WorkbenchError,
    ParameterError,
    DomainError,
    OptionError,
    DataError,
    InputTypeError,
    SolverError,
)

__all__ = [
    "__version__",
    "WorkbenchError",
    "ParameterError",
    "DomainError",
    "OptionError",
    "DataError",
    "InputTypeError",
    "SolverError",
]
