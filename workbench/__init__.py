"""Pendulum control-design workbench.

Derive, verify, certify, simulate and validate the extended-linearisation controller
and the combined state and disturbance observer of an inverted pendulum on a
velocity-controlled carriage (H. Aschemann, C. Tarin, "Gaussian Process Based
Disturbance Compensation for an Inverted Pendulum").
"""

import os as _os
import signal as _signal
import sys as _sys


def _started_as_program() -> bool:
    """Whether this process is the command line (the ``workbench`` console script or
    ``python -m workbench``), not Python importing the package."""
    if _os.path.basename(_sys.argv[0] if _sys.argv else "") in ("workbench", "workbench.exe"):
        return True
    orig = list(getattr(_sys, "orig_argv", []))
    return any(a == "-m" and b == "workbench" for a, b in zip(orig, orig[1:]))


def _early_signal(signum, frame):    # pragma: no cover - exercised in a subprocess
    """SIGINT/SIGTERM while the command line starts (before ``workbench.commands.main`` runs):
    nothing has been written yet, so leave at once with one line (exit 130 or 143)."""
    name = "interrupted" if signum == _signal.SIGINT else "terminated"
    _os.write(2, f"workbench: {name} while starting; nothing was written\n".encode())
    _os._exit(128 + signum)


# first of all: a signal while the command line imports must not print a traceback. Only
# in the command line; Python importing the package (tests, notebooks) keeps its handlers
if _started_as_program():
    for _s in (_signal.SIGINT, _signal.SIGTERM):
        _signal.signal(_s, _early_signal)


from importlib.metadata import PackageNotFoundError, version as _version  # noqa: E402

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
