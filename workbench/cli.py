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

COMMAND_MODULES = (
    "workbench.model.cli",      # params
    "workbench.design.cli",     # gains
    "workbench.verify.cli",     # verify, audit
    "workbench.certify.cli",    # certify, check-certificate
    "workbench.sim.cli",        # reproduce, sweep
    "workbench.robust.cli",     # robustness, montecarlo
    "workbench.ident.cli",      # diagnose
    "workbench.report.cli",     # report
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="workbench",
        description="Pendulum control-design workbench: derive, verify, certify, "
                    "simulate and validate (Aschemann & Tarin).")
    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in COMMAND_MODULES:
        importlib.import_module(mod).register(sub)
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
    parser = build_parser()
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
