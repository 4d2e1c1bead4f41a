"""``workbench certify`` and ``workbench check-certificate``."""

from __future__ import annotations

import argparse
from datetime import datetime, timezone
from pathlib import Path

from workbench.commands.tools import (
    add_force_arg, add_params_arg, check_output_dir, check_output_file, load, write_json,
)
from workbench.files import save_figure

DEFAULT_OUT = Path("reports") / "certificates"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "certify",
        help="common quadratic Lyapunov certificates for the controller (18) and observer (30)",
        description="Search a constant P > 0 with A(alpha)^T P + P A(alpha) <= -2 gamma P for "
                    "all |alpha| <= alpha_max (LMI, cvxpy + Clarabel), prove it between grid "
                    "points, check it without a solver, and write a JSON certificate and a "
                    "one-page PDF. Without --alpha-max the largest range is searched.")
    add_params_arg(p)
    p.add_argument("--system", choices=("controller", "observer", "both"), default="both",
                   help="controller closed loop A_R, observer error dynamics A_Ocl, or both "
                        "(default both)")
    grp = p.add_mutually_exclusive_group()
    grp.add_argument("--alpha-max", type=float, metavar="X", default=None,
                     help="certify |alpha| <= X [rad], 0 < X < pi/2; without --gamma the "
                          "largest decay rate for this range is searched")
    grp.add_argument("--maximize", action="store_true",
                     help="search the largest certified range (bisection to 1e-3 rad); "
                          "the default when --alpha-max is not given")
    p.add_argument("--gamma", type=float, metavar="G", default=None,
                   help="decay rate [1/s] to certify (default: 0 with --maximize, the "
                        "largest one with --alpha-max)")
    p.add_argument("--cells", type=int, default=None,
                   help="cells of [0, alpha_max] (default 64 for the controller's grid-chord "
                        "method, doubled once when only the chord remainder fails; 1 for the "
                        "observer's exact polytope)")
    p.add_argument("--kappa", type=float, default=None,
                   help="bound on cond(P) in the scaled coordinates (default 1e5)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write a summary of the results (all systems) as JSON")
    p.add_argument("--out", metavar="DIR", default=str(DEFAULT_OUT),
                   help=f"directory of the certificates and PDFs (default {DEFAULT_OUT})")
    p.add_argument("--no-pdf", action="store_true", help="do not write the PDF pages")
    add_force_arg(p)
    p.set_defaults(func=run_certify)

    c = sub.add_parser("check-certificate",
                       help="re-check a certificate file without an SDP solver",
                       description="Rebuild A(alpha) from the parameters in the file and check "
                                   "P > 0 and the Lyapunov inequality over the range by the "
                                   "stated method, and compare every descriptive field with "
                                   "what was proven. Exit 0 when valid, 1 with the reasons "
                                   "when not, 2 for a usage error.")
    c.add_argument("file", metavar="FILE", help="certificate JSON written by 'workbench certify'")
    c.add_argument("--params", metavar="RIG", default=None,
                   help="TOML parameter file of the rig: rejected unless the certificate was "
                        "proven for exactly this parameter set")
    c.set_defaults(func=run_check)


def _unique(out: Path, stem: str, suffix: str) -> Path:
    p = out / f"{stem}{suffix}"
    k = 2
    while p.exists():
        p = out / f"{stem}-{k}{suffix}"
        k += 1
    return p


def run_certify(args: argparse.Namespace) -> int:
    from workbench.certify.certificate import certify, paper_claim_check
    from workbench.certify.family import DEFAULT_KAPPA
    from workbench.certify.plots import plot_certificate

    if args.json:
        check_output_file(args.json, args, "--json")
    check_output_dir(args.out)
    prm = load(args)
    systems = ["controller", "observer"] if args.system == "both" else [args.system]
    maximize = args.alpha_max is None
    kw = {"cells": args.cells, "kappa": DEFAULT_KAPPA if args.kappa is None else args.kappa}
    out = Path(args.out)
    origin = prm.path or "built-in defaults"
    print(f"Stability certificates, parameter set {origin} (sha256 {prm.digest(uncertainty=False)[:16]}), "
          f"s_R = {prm.design['s_R']:g}, s_O = {prm.design['s_O']:g} 1/s")
    summary: dict = {"params": prm.to_mapping(), "params_digest": prm.digest(uncertainty=False), "systems": {}}
    code = 0
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    for system in systems:
        if maximize:
            cert = certify(system, prm, maximize=True, gamma=args.gamma, **kw)
        else:
            cert = certify(system, prm, alpha_max=args.alpha_max, gamma=args.gamma, **kw)
        print()
        print(cert.text())
        entry = {"status": cert.status, "statement": cert.statement,
                 "alpha_max": cert.alpha_max, "gamma": cert.gamma, "margin": cert.margin,
                 "limit": cert.limit, "method": cert.method, "certificate": None, "pdf": None}
        claim_range = cert.alpha_max if cert.ok else (args.alpha_max or cert.alpha_max)
        claim = paper_claim_check(prm, claim_range, system,
                                  lmi=cert if cert.ok and cert.gamma == 0 else None)
        name = "(18) A_R + A_R^T < 0" if system == "controller" else "(31) with P_O = I"
        print(f"  paper claim {name} on |alpha| <= {claim_range:.4f} rad: "
              + ("holds (proven)" if claim.identity_holds else
                 f"FAILS, lambda_max(A + A^T) = {claim.max_eig:.4g} at |alpha| = "
                 f"{abs(claim.worst_alpha):.4f} rad"))
        entry["paper_claim"] = claim.to_dict()
        if cert.ok:
            stem = f"{system}_{stamp}_{prm.digest(uncertainty=False)[:8]}"
            f = cert.write(_unique(out, stem, ".json"))
            entry["certificate"] = str(f)
            print(f"  wrote {f}")
            if not args.no_pdf:
                pdf = save_figure(plot_certificate(cert), _unique(out, stem, ".pdf"), dpi=150,
                                  bbox_inches=None)
                entry["pdf"] = str(pdf)
                print(f"  wrote {pdf}")
        else:
            print("  no certificate written")
            code = 1
        summary["systems"][system] = entry
    if args.json:
        print(f"\nwrote {write_json(args.json, summary)}")
    return code


def run_check(args: argparse.Namespace) -> int:
    from workbench.certify.check import check_certificate

    rig = load(args) if args.params else None
    res = check_certificate(args.file, params=rig)
    print(f"{args.file}: {res.text()}")
    return 0 if res.ok else 1


__all__ = ["register", "run_certify", "run_check"]
