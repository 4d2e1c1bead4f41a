"""Exception hierarchy of the workbench.

Every check of user input raises one of these, with a message that names the value
received and what was expected. They subclass the built-in ``ValueError`` or
``TypeError`` so callers that catch those keep working.
"""


class WorkbenchError(Exception):
    """Base class of every error the workbench raises on purpose."""


class ParameterError(WorkbenchError, ValueError):
    """A parameter set or parameter file is invalid (unknown key, bad value, bad type)."""


class DomainError(WorkbenchError, ValueError):
    """A request lies outside the domain where the result exists (e.g. cos(alpha) = 0)."""


class OptionError(WorkbenchError, ValueError):
    """An unknown option or an option value that is not allowed."""


class OutputExistsError(OptionError):
    """Refusing to write: the output exists (and overwriting was not asked for), or it is
    an input of the command or a measurement file (never overwritten)."""


class DataError(WorkbenchError, ValueError):
    """A measurement file or data array is unusable (missing column, NaN, bad time axis)."""


class SimulationError(DomainError):
    """A closed-loop run failed on the plant it was given (diverged, left the rail, a
    swing-up that never reached the top): a negative result, not bad input."""


class InputTypeError(WorkbenchError, TypeError):
    """An argument has the wrong type."""


class SolverError(WorkbenchError, RuntimeError):
    """A numerical solver failed or returned an inaccurate result."""


__all__ = ["DataError", "DomainError", "InputTypeError", "OptionError", "OutputExistsError",
           "ParameterError", "SimulationError", "SolverError", "WorkbenchError"]
