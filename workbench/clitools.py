"""Small helpers shared by the command modules (argument types).

The file helpers live in :mod:`workbench.files`; they are re-exported here so existing
imports keep working.
"""

from __future__ import annotations

from workbench.files import format_table, to_jsonable, write_json
from workbench.model.params import Parameters


def add_params_arg(p) -> None:
    p.add_argument("--params", metavar="FILE", default=None,
                   help="TOML parameter file (default: the built-in set)")


def load(args) -> Parameters:
    return Parameters.load(args.params) if getattr(args, "params", None) else Parameters.default()


__all__ = ["add_params_arg", "format_table", "load", "to_jsonable", "write_json"]
