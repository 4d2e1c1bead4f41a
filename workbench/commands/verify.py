"""``workbench verify`` and ``workbench audit``."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.commands.tools import (
    add_force_arg, add_params_arg, check_output_dir, check_output_file, load, staged, write_json,
)
from workbench.errors import OptionError
from workbench.files import save_figure
from workbench.status import Verdict

#: Largest --points / --samples accepted (memory and time grow linearly).
MAX_POINTS = 1_000_000
MAX_SAMPLES = 100_000


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="pointwise python-control checks over |alpha| < pi/2")
    add_params_arg(p)
    p.add_argument("--points", type=int, default=2001,
                   help="equally spaced grid points (plus alpha = 0 and points near the ends)")
    p.add_argument("--tol", type=float, default=1e-6, help="relative tolerance of the checks")
    p.add_argument("--json", metavar="FILE", default=None, help="write the results as JSON")
    p.add_argument("--plots", metavar="DIR", default=None,
                   help="write pole-deviation and controllability plots (PNG and PDF) here")
    add_force_arg(p)
    p.set_defaults(func=run_verify)

    a = sub.add_parser("audit", help="check the paper's printed equations against the derivation")
    add_params_arg(a)
    a.add_argument("--samples", type=int, default=400,
                   help="random (angle, parameter set) samples per formula")
    a.add_argument("--seed", type=int, default=20240607, help="seed of the random samples")
    a.add_argument("--json", metavar="FILE", default=None, help="write the audit as JSON")
    add_force_arg(a)
    a.set_defaults(func=run_audit)


def run_verify(args: argparse.Namespace) -> int:
    from workbench.verify.plots import plot_verification
    from workbench.verify.pointwise import default_grid, verify

    if not 3 <= args.points <= MAX_POINTS:
        raise OptionError(f"--points {args.points}; expected an integer in [3, {MAX_POINTS}]")
    if not (args.tol > 0 and args.tol < 1):
        raise OptionError(f"--tol {args.tol!r}; expected a relative tolerance in (0, 1)")
    if args.json:
        check_output_file(args.json, args, "--json")
    if args.plots:
        check_output_dir(args.plots, "--plots")
    prm = load(args)
    res = verify(prm, default_grid(args.points), tol=args.tol)
    print(res.text())
    if args.json:
        print(f"wrote {write_json(args.json, res.to_dict())}")
    if args.plots:
        with staged(Path(args.plots), args, "--plots") as st:
            written = []
            for stem, figure in plot_verification(res).items():
                for ext in (".png", ".pdf"):
                    written.append(st.final(save_figure(figure, st.path / f"{stem}{ext}",
                                                        dpi=150, close=ext == ".pdf")))
        for f in written:
            print(f"wrote {f}")
    return 0 if all(c.status != Verdict.FAILS for c in res.checks) else 1


def run_audit(args: argparse.Namespace) -> int:
    from workbench.verify.audit import audit

    if not 1 <= args.samples <= MAX_SAMPLES:
        raise OptionError(f"--samples {args.samples}; expected an integer in [1, {MAX_SAMPLES}]")
    if args.json:
        check_output_file(args.json, args, "--json")
    prm = load(args)
    res = audit(prm, n_samples=args.samples, seed=args.seed)
    print(res.text())
    if args.json:
        print(f"wrote {write_json(args.json, res.to_dict())}")
    return 0
