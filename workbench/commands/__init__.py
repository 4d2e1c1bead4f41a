"""The command layer: ``workbench <command> ...`` (and ``python -m workbench ...``).

Above every package, imported by none: each package that offers commands has a module
here named after it (``workbench.commands.model`` for ``workbench.model``, ...) with a
``register(subparsers)`` function that adds its sub-commands; each sub-command sets
``func`` (called with the parsed arguments, returns an exit code). A command module
imports its own package's code inside the command's function, so ``workbench --help``
imports none of it. :mod:`workbench.commands.tools` holds the argument and output-file
helpers, :mod:`workbench.commands.options` the documented range of every option.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import signal
import sys
import threading
import traceback
from pathlib import Path

# workbench/__init__.py has put in the start-up signal handler (_early_signal) first
from workbench import __version__, _early_signal
from workbench.errors import OptionError, WorkbenchError
from workbench.files import Interrupted, outputs, raise_for_signal, signal_deferred
from workbench.commands.options import check_options


#: Every sub-command: the module whose ``register`` adds it, and its one-line help.
#: ``workbench --help`` lists the commands from this table and imports none of the modules
#: (CasADi, SciPy and matplotlib take seconds to import); a command's own module is
#: imported only when that command runs. tests/test_cli.py checks the table against what
#: the modules register.
COMMANDS: dict[str, tuple[str, str]] = {
    "params": ("workbench.commands.model", "print the parameter set in force (units, sources)"),
    "gains": ("workbench.commands.design", "print k_R, k_V, k_S and H_O at one angle"),
    "verify": ("workbench.commands.verify", "pointwise python-control checks over |alpha| < pi/2"),
    "audit": ("workbench.commands.verify",
              "check the paper's printed equations against the derivation"),
    "certify": ("workbench.commands.certify", "common quadratic Lyapunov certificates for the "
                                         "controller (18) and observer (30)"),
    "check-certificate": ("workbench.commands.certify",
                          "re-check a certificate file without an SDP solver"),
    "reproduce": ("workbench.commands.sim", "swing-up, GP learning, GP- vs observer-based "
                                       "compensation (Sect. 5-6)"),
    "sweep": ("workbench.commands.sim", "where does the GP help? friction, noise, s_O, speed, "
                                   "GP size, epsilon, encoder"),
    "robustness": ("workbench.commands.robust",
                   "the design against a truth plant: swing-up, tracking, margins"),
    "montecarlo": ("workbench.commands.robust", "closed-loop runs with truth plants drawn from "
                                           "the [uncertainty] table"),
    "simulate": ("workbench.commands.ident", "simulate a run of the rig in a parameter file "
                                        "(every effect in it) and write it as a measurement "
                                        "file"),
    "compare": ("workbench.commands.ident", "compare the model with a measured run: fit per "
                                       "output, residual tests, where it fails (no ranking)"),
    "diagnose": ("workbench.commands.ident", "compare the model with a measured run, rank the "
                                        "missing physical effects, add them and refit"),
    "report": ("workbench.commands.report",
               "write the design-review PDF (default reports/design-review.pdf)"),
    "notebooks": ("workbench.commands.report",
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


#: Exit codes (README, "Exit codes"): 130 after SIGINT (Ctrl-C), 143 after SIGTERM.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
#: ``WORKBENCH_TRACEBACK``: ``1`` prints the traceback of an internal error, ``0`` (or unset)
#: does not.
TRACEBACK_VALUES = ("0", "1")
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


_FIRED = {"count": 0}


def _on_signal(signum, frame):
    """SIGINT/SIGTERM inside :func:`main`: raised once as KeyboardInterrupt / Interrupted
    where the program is, unless the outputs' bookkeeping holds it back for a moment.
    Further signals while the command unwinds (removing what it wrote) are ignored, so
    the clean-up is not cut short; the third one leaves at once."""
    if signal_deferred(signum):
        return
    _FIRED["count"] += 1
    if _FIRED["count"] == 1:
        raise_for_signal(signum)
    if _FIRED["count"] >= 3:      # pragma: no cover - a user insisting
        os.write(2, b"workbench: interrupted again; leaving without cleaning up\n")
        os._exit(128 + signum)


@contextlib.contextmanager
def _signal_handlers():
    """Our handlers for SIGINT and SIGTERM while :func:`main` runs (the previous ones
    restored afterwards; only in the main thread, where Python delivers signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _FIRED["count"] = 0
    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        _FIRED["count"] = 0
        for s, h in old.items():
            # the console script: the command has finished and the process only exits
            signal.signal(s, signal.SIG_IGN if h is _early_signal else
                          h if h is not None else signal.SIG_DFL)


def _traceback_wanted() -> bool:
    v = os.environ.get("WORKBENCH_TRACEBACK")
    if v is None:
        return False
    if v.strip() not in TRACEBACK_VALUES:
        raise OptionError(f"WORKBENCH_TRACEBACK = {v!r}; expected 0 or 1 (or unset)")
    return v.strip() == "1"


def main(argv: list[str] | None = None) -> int:
    """Run one command; the one error path of the CLI.

    Exit codes: 0 success; 1 the command ran and its result is negative (a check
    failed, nothing certified, a certificate rejected) or an internal error (a bug,
    printed with a "please report" line); 2 bad input or an OS error about a path
    (one line naming the value); 130 interrupted (SIGINT, Ctrl-C), 143 terminated
    (SIGTERM). A command that does not finish leaves no output behind: the files it
    wrote are removed and those it replaced restored (:func:`workbench.files.outputs`).
    """
    with _signal_handlers():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    name = "workbench"
    undone = None
    try:
        argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
        # a batch tool: figures are saved, never shown (the plot functions choose no backend)
        os.environ.setdefault("MPLBACKEND", "Agg")
        parser = build_parser(argv)
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return EXIT_USAGE
        name = f"workbench {args.command}"
        check_options(parser, args)          # every value in its documented range, first
        with outputs(force=bool(getattr(args, "force", False))) as undone:
            return int(args.func(args) or 0)
    except SystemExit:          # argparse: --help, --version, usage errors
        raise
    except WorkbenchError as exc:
        print(f"{name}: error: {exc}{_undone_text(undone)}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:   # a path that cannot be read or written
        print(f"{name}: error: {_os_message(exc)}{_undone_text(undone)}", file=sys.stderr)
        return EXIT_USAGE
    except (KeyboardInterrupt, Interrupted) as exc:
        term = isinstance(exc, Interrupted) and exc.signum == signal.SIGTERM
        what = "terminated (SIGTERM)" if term else "interrupted"
        done = undone.text() if undone is not None else ""
        if undone is not None and undone.left:
            tail = f"; {done}"
        elif done:
            tail = f"; {done}: no partial output is left"
        else:
            tail = "; no partial output was written"
        print(f"\n{name}: {what}{tail}", file=sys.stderr)
        return EXIT_TERMINATED if term else EXIT_INTERRUPTED
    except MemoryError:
        print(f"{name}: error: out of memory; reduce the input (e.g. --time-range, "
              f"--resample with a larger step){_undone_text(undone)}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # noqa: BLE001 - anything else is a bug of ours
        where = traceback.extract_tb(exc.__traceback__)[-1]
        print(f"{name}: internal error: {type(exc).__name__}: {str(exc)[:300]} "
              f"(at {Path(where.filename).name}:{where.lineno}). This is a bug; please report "
              f"it with the command line (set WORKBENCH_TRACEBACK=1 for the traceback)."
              f"{_undone_text(undone)}", file=sys.stderr)
        with contextlib.suppress(OptionError):
            if _traceback_wanted():
                traceback.print_exc()
        return EXIT_FAILED


def _undone_text(undone) -> str:
    """What the output journal undid, for the error line ("" when nothing was written)."""
    done = undone.text() if undone is not None else ""
    return f" ({done})" if done else ""
