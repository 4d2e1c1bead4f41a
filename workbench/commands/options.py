"""The documented range of every option and environment value, checked before any work.

:func:`check_options` runs for every command right after the command line is parsed:
an empty string where a value is needed (``--params ''``), a number outside its range
(:data:`OPTION_RANGES`) or an environment value outside :data:`ENVIRONMENT` is refused
with one line naming the value and the range (exit 2). ``docs/limits.md`` lists them.
A light module of the command layer (no CasADi): ``workbench --help`` stays fast.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.errors import OptionError
from workbench.validate import MAX_MEMORY_GB, MIN_MEMORY_GB, is_integer, is_real, memory_budget

__all__ = ["ENVIRONMENT", "MAX_CELLS", "MAX_N_TRAIN", "MAX_POINTS", "OPTION_RANGES", "Range",
           "check_environment", "check_options"]


@dataclass(frozen=True)
class Range:
    """The documented range of a numeric option (docs/limits.md lists every one).

    Attributes
    ----------
    lo, hi : float
        Bounds (``None``: unbounded on that side).
    integer : bool
        Only integers.
    lo_open, hi_open : bool
        The bound itself is excluded.
    unit : str
        Unit, for the message.
    why : str
        Why the bound (one phrase), for the documentation.
    """

    lo: float | None
    hi: float | None
    integer: bool = False
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    why: str = ""

    def text(self) -> str:
        """``an integer in [3, 20001]``, ``a number in (0, 1)`` ..."""
        kind = "an integer" if self.integer else "a number"
        lo = "-inf" if self.lo is None else _fmt(self.lo)
        hi = "inf" if self.hi is None else _fmt(self.hi)
        br = ("(" if self.lo_open or self.lo is None else "[") + f"{lo}, {hi}" + \
            (")" if self.hi_open or self.hi is None else "]")
        return f"{kind} in {br}" + (f" {self.unit}" if self.unit else "")

    def ok(self, v: Any) -> bool:
        """Whether ``v`` lies in the range."""
        if not (is_integer(v) if self.integer else is_real(v)) or not math.isfinite(v):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        if self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)):
            return False
        return True


def _fmt(v: float) -> str:
    if v == 2 ** 63 - 1:
        return "2**63 - 1"
    if v == math.pi / 2:
        return "pi/2"
    if v == -math.pi / 2:
        return "-pi/2"
    if v == math.pi:
        return "pi"
    if v == -math.pi:
        return "-pi"
    return f"{v:d}" if isinstance(v, int) else f"{v:g}"


SEED = Range(0, 2 ** 63 - 1, integer=True, why="numpy's seeds are non-negative")
WORKERS = Range(1, 256, integer=True, why="worker processes of a local Dask cluster")
#: Largest ``verify --points``: about 5 ms and 10 kB per point (``python
#: analyses/hostile_inputs.py`` runs the maximum).
MAX_POINTS = 20_001
#: Largest ``certify --cells``: the SDP has one LMI per grid point (or cell corner); 4096
#: cells solve in minutes.
MAX_CELLS = 4096
#: Most GP training points (``--n-train``): the GP's cost grows with n^3 (its kernel matrix
#: with n^2, 8 bytes each), and a swing-up holds a few thousand samples.
MAX_N_TRAIN = 5000
#: Documented range of every numeric option, by (command, option).
OPTION_RANGES: dict[tuple[str, str], Range] = {
    ("verify", "--points"): Range(3, MAX_POINTS, integer=True,
                                  why="about 5 ms and 10 kB per point"),
    ("verify", "--tol"): Range(0, 1, lo_open=True, hi_open=True, why="a relative tolerance"),
    ("audit", "--samples"): Range(1, 100_000, integer=True, why="random samples per formula"),
    ("audit", "--seed"): SEED,
    ("certify", "--alpha-max"): Range(0, math.pi / 2, lo_open=True, hi_open=True, unit="rad",
                                      why="the design domain |alpha| < pi/2"),
    ("certify", "--gamma"): Range(0, 1e4, unit="1/s",
                                  why="a decay rate; the frozen-alpha bound is far below"),
    ("certify", "--cells"): Range(1, MAX_CELLS, integer=True,
                                  why="one LMI per grid point: the SDP's size"),
    ("certify", "--kappa"): Range(1, 1e12, lo_open=True,
                                  why="cond(D P D); above 1e12 the check's tolerance fails"),
    ("reproduce", "--seed"): SEED,
    ("reproduce", "--n-train"): Range(3, MAX_N_TRAIN, integer=True,
                                      why="the GP's cost grows with n^3"),
    ("reproduce", "--ablation-seeds"): Range(0, 100, integer=True,
                                             why="each seed is a full training-pipeline run"),
    ("sweep", "--seed"): SEED,
    ("sweep", "--seeds"): Range(1, 100, integer=True, why="seeds per point"),
    ("sweep", "--n-train"): Range(3, MAX_N_TRAIN, integer=True,
                                  why="the GP's cost grows with n^3"),
    ("sweep", "--workers"): WORKERS,
    ("robustness", "--seed"): SEED,
    ("montecarlo", "--runs"): Range(1, 100_000, integer=True,
                                    why="about a second per run and one row each"),
    ("montecarlo", "--seed"): SEED,
    ("montecarlo", "--chunk"): Range(1, 10_000, integer=True, why="runs per task"),
    ("montecarlo", "--workers"): WORKERS,
    ("montecarlo", "--worst"): Range(0, 1000, integer=True, why="rows of the worst-run table"),
    ("montecarlo", "--run"): Range(0, 100_000, integer=True, hi_open=True,
                                   why="a run index below --runs"),
    ("montecarlo", "--tolerance"): Range(0, 1e4, lo_open=True, unit="mm",
                                         why="a bound on a run's max tracking error"),
    ("montecarlo", "--tolerance-factor"): Range(0, 1e4, lo_open=True,
                                                why="times the nominal run's max tracking "
                                                    "error"),
    ("diagnose", "--resample"): Range(1e-5, 10.0, unit="s",
                                      why="a sample interval of the pendulum's time scale"),
    ("diagnose", "--max-steps"): Range(1, 20, integer=True, why="effects --auto adds"),
    ("diagnose", "--max-samples"): Range(1000, 10 ** 9, integer=True,
                                         why="samples the size guard keeps"),
    ("diagnose", "--memory-gb"): Range(MIN_MEMORY_GB, MAX_MEMORY_GB, unit="GiB",
                                       why="the memory budget"),
    ("diagnose", "--jobs"): Range(1, 256, integer=True, why="candidates fitted at once"),
    ("simulate", "--seed"): SEED,
    ("simulate", "--rate"): Range(0, 1e5, lo_open=True, unit="Hz",
                                  why="a sample interval down to 10 us (above 1 / T1 too)"),
    ("simulate", "--duration"): Range(0, 3600, lo_open=True, unit="s",
                                      why="up to an hour (at least 10 samples)"),
    ("simulate", "--counts"): Range(4, 10 ** 9, integer=True,
                                    why="angle encoder counts per revolution"),
    ("simulate", "--quant-x"): Range(0, 0.1, unit="m", why="position step; 0 is off"),
    ("simulate", "--noise-alpha"): Range(0, 1, unit="rad", why="white noise std; 0 is off"),
    ("simulate", "--noise-x"): Range(0, 1, unit="m", why="white noise std; 0 is off"),
    ("simulate", "--amplitude"): Range(0, 10, lo_open=True, unit="m/s or m",
                                       why="hanging: peak command; balancing: move size"),
    ("simulate", "--alpha0"): Range(-math.pi, math.pi, unit="rad",
                                    why="start angle from hanging"),
    ("compare", "--resample"): Range(1e-5, 10.0, unit="s",
                                     why="a sample interval of the pendulum's time scale"),
    ("report", "--seed"): SEED,
}
#: Documented values of the environment variables the workbench reads.
ENVIRONMENT: dict[str, str] = {
    "WORKBENCH_MEMORY_GB": f"the memory budget: a number of GiB in [{MIN_MEMORY_GB:g}, "
                           f"{MAX_MEMORY_GB:g}] (default min(2, half the available RAM))",
    "WORKBENCH_TRACEBACK": "0 or 1: print the traceback of an internal error (default 0)",
    "WORKBENCH_JIT": "0 or 1: compile the CasADi functions with gcc (default 1)",
    "WORKBENCH_CACHE": "a folder for compiled functions (default ~/.cache/pendulum-workbench)",
}


def check_environment() -> None:
    """Check every ``WORKBENCH_*`` variable that is set (an empty value included) against
    :data:`ENVIRONMENT`, before any work.

    Raises
    ------
    OptionError
        Naming the variable, its value and what is expected.
    """
    env = os.environ
    if "WORKBENCH_MEMORY_GB" in env:
        memory_budget()                     # raises with the range
    for name in ("WORKBENCH_TRACEBACK", "WORKBENCH_JIT"):
        if name in env and env[name].strip() not in ("0", "1"):
            raise OptionError(f"{name} = {env[name]!r}; expected 0 or 1 (or leave it unset)")
    if "WORKBENCH_CACHE" in env:
        v = env["WORKBENCH_CACHE"]
        if not v.strip():
            raise OptionError(f"WORKBENCH_CACHE = {v!r}; expected a folder name (or leave it "
                              f"unset for ~/.cache/pendulum-workbench)")
        if Path(v).exists() and not Path(v).is_dir():
            raise OptionError(f"WORKBENCH_CACHE = {v!r} is a file; expected a folder")


def _flag(action: argparse.Action) -> str:
    longs = [o for o in action.option_strings if o.startswith("--")]
    return (longs or action.option_strings or [action.metavar or action.dest])[0]


def check_options(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Check the parsed options of a command before any work: no empty string where a
    value is needed (``--params ''``, ``--dims ''``), every numeric option in its
    documented range (:data:`OPTION_RANGES`), and the environment
    (:func:`check_environment`).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser of ``workbench`` (its sub-parser of ``args.command`` is used).
    args : argparse.Namespace
        The parsed command line.

    Raises
    ------
    OptionError
        Naming the option, the value received and the range.
    """
    check_environment()
    command = getattr(args, "command", None)
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
    cmd_parser = sub.choices.get(command) if sub is not None and command else None
    if cmd_parser is None:
        return
    for action in cmd_parser._actions:
        if not hasattr(args, action.dest) or action.dest in ("help", "command", "func"):
            continue
        value = getattr(args, action.dest)
        name = _flag(action)
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, str) and not v.strip() and v != action.default:
                raise OptionError(f"{name} = {v!r}: expected a value (an empty string is not "
                                  f"one; leave the option out for its default)")
        rng = OPTION_RANGES.get((command, name))
        if rng is not None and value is not None and not rng.ok(value):
            raise OptionError(f"{name} = {value!r}: expected {rng.text()}")
