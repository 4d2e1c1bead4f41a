"""Command-line interface: ``workbench <command> ...``.

Each sub-package that offers commands has a ``cli`` module with a
``register(subparsers)`` function that adds its sub-commands; each sub-command sets
``func`` (called with the parsed arguments, returns an exit code).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from workbench import __version__
from workbench.errors import WorkbenchError

COMMAND_MODULES = (
    "workbench.model.cli",      # params
    "workbench.design.cli",     # gains
    "workbench.verify.cli",     # verify, audit
    "workbench.certify.cli",    # certify, check-certificate
    "workbench.sim.cli",        # reproduce, sweep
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


def main(argv: list[str] | None = None) -> int:
    # a batch tool: figures are saved, never shown (the plot functions choose no backend)
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except WorkbenchError as exc:
        print(f"workbench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
