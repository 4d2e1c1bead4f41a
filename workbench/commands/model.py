"""``workbench params``: print the parameter set in force and write it as TOML."""

from __future__ import annotations

import argparse
from workbench.commands.tools import add_force_arg, add_params_arg, check_output_file, format_table, load


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("params", help="print the parameter set in force (units, sources)")
    add_params_arg(p)
    p.add_argument("--write", metavar="FILE", default=None,
                   help="write the set as a TOML file to start a new rig from "
                        "(refuses to overwrite an existing file unless --force)")
    add_force_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.write:
        check_output_file(args.write, args, "--write")
    prm = load(args)
    origin = prm.path or "built-in defaults"
    print(f"Parameter set in force ({origin}); sha256 {prm.digest()[:16]}")
    print(format_table(prm.table(), ["name", "value", "unit", "source", "meaning", "rationale"],
                       {"meaning": 44, "rationale": 44}))
    n_def = sum(1 for r in prm.table() if r["source"] == "default")
    print(f"\n{n_def} of {len(prm.table())} values are built-in defaults.")
    if args.write:
        out = prm.save(args.write, overwrite=args.force)
        print(f"wrote {out}")
    return 0
