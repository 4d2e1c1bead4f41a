"""``workbench gains``: the derived gains at one angle."""

from __future__ import annotations

import argparse
import numpy as np

from workbench.commands.tools import add_force_arg, add_params_arg, check_output_file, load, write_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gains", help="print k_R, k_V, k_S and H_O at one angle")
    p.add_argument("--alpha", type=float, required=True, help="pendulum angle [rad], |alpha| < pi/2")
    add_params_arg(p)
    p.add_argument("--json", metavar="FILE", default=None, help="write the gains as JSON")
    p.add_argument("--formulas", action="store_true", help="also print the derived formulas")
    add_force_arg(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from workbench.design import formula, gains

    if args.json:
        check_output_file(args.json, args, "--json")
    prm = load(args)
    g = gains(args.alpha, prm)
    d = g.to_dict(0)
    np.set_printoptions(precision=6, suppress=False)
    print(f"Gains at alpha = {args.alpha} rad (s_R = {prm.design['s_R']}, s_O = {prm.design['s_O']})")
    print("k_R (u = -k_R^T [alpha, alpha_dot, x, x_dot]):", np.array(d["k_R"]))
    print("k_V (u_FF = sum k_Vj y_d^(j), j = 0..3):     ", np.array(d["k_V"]))
    print("k_S (u_DC = k_S0 tau_R + k_S1 tau_R'):        ", np.array(d["k_S"]))
    print(f"H_O (rows {', '.join(d['H_O_rows'])}; columns {', '.join(d['H_O_columns'])}):")
    print(np.array(d["H_O"]))
    if args.formulas:
        names = {"k_R": ["k_R1", "k_R2", "k_R3", "k_R4"], "k_V": ["k_V0", "k_V1", "k_V2", "k_V3"],
                 "k_S": ["k_S0", "k_S1"]}
        for key, labels in names.items():
            for i, lab in enumerate(labels):
                print(f"  {lab} = {formula(key, (i, 0))}")
        from workbench.design.derive import H_O_ENTRIES

        for lab, idx in H_O_ENTRIES.items():
            print(f"  {lab} = {formula('H_O', idx)}")
    if args.json:
        print(f"wrote {write_json(args.json, d)}")
    return 0
