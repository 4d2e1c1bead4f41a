"""Command-line interface: ``workbench <command> ...``.

Each sub-package that offers commands has a ``cli`` module with a
``register(subparsers)`` function that adds its sub-commands; each sub-command sets
``func`` (called with the parsed arguments, returns an exit code).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from pathlib import Path

from workbench import __version__
from workbench.errors import WorkbenchError
import traceback

#: Every sub-command: the module whose ``register`` adds it, and its one-line help.
#: ``workbench --help`` lists the commands from this table and imports none of the modules
#: (CasADi, SciPy and matplotlib take seconds to import); a command's own module is
#: imported only when that command runs. tests/test_cli.py checks the table against what
#: the modules register.
COMMANDS: dict[str, tuple[str, str]] = {
    "params": ("workbench.model.cli", "print the parameter set in force (units, sources)"),
    "gains": ("workbench.design.cli", "print k_R, k_V, k_S and H_O at one angle"),
    "verify": ("workbench.verify.cli", "pointwise python-control checks over |alpha| < pi/2"),
    "audit": ("workbench.verify.cli",
              "check the paper's printed equations against the derivation"),
    "certify": ("workbench.certify.cli", "common quadratic Lyapunov certificates for the "
                                         "controller (18) and observer (30)"),
    "check-certificate": ("workbench.certify.cli",
                          "re-check a certificate file without an SDP solver"),
    "reproduce": ("workbench.sim.cli", "swing-up, GP learning, GP- vs observer-based "
                                       "compensation (Sect. 5-6)"),
    "sweep": ("workbench.sim.cli", "where does the GP help? friction, noise, s_O, speed, "
                                   "GP size, epsilon"),
    "robustness": ("workbench.robust.cli",
                   "the design against a truth plant: swing-up, tracking, margins"),
    "montecarlo": ("workbench.robust.cli", "closed-loop runs with truth plants drawn from "
                                           "the [uncertainty] table"),
    "diagnose": ("workbench.ident.cli", "compare the model with a measured run, rank the "
                                        "missing physical effects, add them and refit"),
    "report": ("workbench.report.cli",
               "write the design-review PDF (default reports/design-review.pdf)"),
    "notebooks": ("workbench.report.cli",
                  "execute the notebooks and render them to HTML under reports/"),
}

#: The modules with commands, in the order of :data:`COMMANDS`.
COMMAND_MODULES = tuple(dict.fromkeys(mod for mod, _ in COMMANDS.values()))


def _command_in(argv: list[str]) -> str | None:
    """The sub-command named in ``argv`` (its first word that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of ``workbench``.

    Parameters
    ----------
    argv : list of str, optional
        The command line to parse: only the module of the command it names is imported
        and registers its full parser; every other command is listed with its help line
        alone. None: every module registers its commands (the full parser).

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = argparse.ArgumentParser(
        prog="workbench",
        description="Pendulum control-design workbench: derive, verify, certify, "
                    "simulate and validate (Aschemann & Tarin).")
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = COMMAND_MODULES if argv is None else \
        [COMMANDS[c][0] for c in [_command_in(argv)] if c in COMMANDS]
    done: set[str] = set()
    for name, (mod, help_) in COMMANDS.items():
        if mod in wanted:
            if mod not in done:
                importlib.import_module(mod).register(sub)
                done.add(mod)
        else:
            sub.add_parser(name, help=help_, add_help=False)
    return parser


#: Exit codes (README, "Exit codes").
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
_NEGATIVE = re.compile(r"^-(\d|\.\d|inf|nan|infinity)", re.IGNORECASE)


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--alpha -inf`` -> ``--alpha=-inf``: argparse takes ``-inf`` or ``-5:-1`` for options."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if (a.startswith("--") and "=" not in a and i + 1 < len(argv)
                and _NEGATIVE.match(argv[i + 1])):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _os_message(exc: OSError) -> str:
    what = exc.strerror or str(exc) or type(exc).__name__
    names = [n for n in (exc.filename, exc.filename2) if n is not None]
    return f"{what}: " + " -> ".join(repr(str(n)) for n in names) if names else what


def main(argv: list[str] | None = None) -> int:
    """Run one command; the one error path of the CLI.

    Exit codes: 0 success; 1 the command ran and its result is negative (a check
    failed, nothing certified, a certificate rejected) or an internal error (a bug,
    printed with a "please report" line); 2 bad input or an OS error about a path
    (one line naming the value); 130 interrupted (Ctrl-C).
    """
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    # a batch tool: figures are saved, never shown (the plot functions choose no backend)
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    name = f"workbench {args.command}"
    try:
        return int(args.func(args) or 0)
    except WorkbenchError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:   # a path that cannot be read or written
        print(f"{name}: error: {_os_message(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"\n{name}: interrupted; no partial output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError:
        print(f"{name}: error: out of memory; reduce the input (e.g. --time-range, "
              f"--resample with a larger step)", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # noqa: BLE001 - anything else is a bug of ours
        where = traceback.extract_tb(exc.__traceback__)[-1]
        print(f"{name}: internal error: {type(exc).__name__}: {str(exc)[:300]} "
              f"(at {Path(where.filename).name}:{where.lineno}). This is a bug; please report "
              f"it with the command line (set WORKBENCH_TRACEBACK=1 for the traceback).",
              file=sys.stderr)
        if os.environ.get("WORKBENCH_TRACEBACK"):
            traceback.print_exc()
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
