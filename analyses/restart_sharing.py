"""What sharing the restart states among a ranking's candidates costs the right one.

Without alternation (``FitProblem(alternations=0)``) the prediction windows of every
candidate's fit restart from the states fitted under the model as given
(:func:`workbench.ident.fitting.problem.restart_states`), the nominal model of the run; by
default each fit alternates once (:meth:`workbench.ident.fitting.problem.FitProblem.alternate`).
On a balancing run whose truth has a rod inertia (``rod_inertia`` clear, seeds of the
calibration's detection rows), the refit of the rod inertia and the refit of the nominal
``a`` are compared on the criterion V (weights: the sensors' RMS error), with the restart
states fitted under the nominal model (no alternation), under the truth, and under each
candidate's own first fit (one alternation, the default). The truth's V is the reference.

Run: ``python analyses/restart_sharing.py [--seeds 307000 307001 ...]``; writes
``reports/restart-sharing.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from workbench.files import atomic_write_text
from workbench.ident.fitting.problem import FitProblem
from workbench.studies.truth import sensor_noise, truth_run


def one(kind: str, seed: int) -> list[str]:
    meas, model, truth, s = truth_run(kind, seed, "rod_inertia", 0, rates=[200.0, 500.0],
                                      min_s=10.0, max_s=30.0, max_samples=5000)
    w = {nm: v for nm, v in sensor_noise(s).items()}
    v_truth = FitProblem(meas, truth, weights=w).evaluate().V
    eff = tuple(model.effects) + ("rod_inertia",)
    rows = []
    for under, rp in (("nominal model (shared)", None), ("truth", truth)):
        fa = FitProblem(meas, model, weights=w, restart_params=rp, alternations=0).fit(["a"])
        fr = FitProblem(meas, model, effects=eff, weights=w, restart_params=rp,
                        alternations=0).fit(["rod_inertia.r"])
        rows.append((under, fa, fr))
    # one alternation (FitProblem.alternate, the default): the restart states fitted
    # under each candidate's first fit, then the fit repeated
    fa2 = FitProblem(meas, model, weights=w, alternations=1).fit(["a"])
    fr2 = FitProblem(meas, model, effects=eff, weights=w, alternations=1
                     ).fit(["rod_inertia.r"])
    rows.append(("each candidate's own first fit", fa2, fr2))
    out = []
    for under, fa, fr in rows:
        win = "rod_inertia" if fr.V < fa.V else "plant.a"
        out.append(f"{kind:16s}  {seed:6d}  {s['counts']:6d}  {s['rate_hz']:5.0f}  "
                   f"{under:30s}  {fa.V - v_truth:10.1f}  {fr.V - v_truth:10.1f}  {win}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="upright_observer",
                    choices=["upright_none", "upright_observer"])
    ap.add_argument("--seeds", type=int, nargs="+",
                    default=[307000, 307001, 307003, 307005, 307007])
    ap.add_argument("--out", default="reports/restart-sharing")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    lines = ["kind              seed    counts  Hz     restart states fitted under     "
             "V(a) - V*  V(rod) - V*  lower V",
             "----------------  ------  ------  -----  ------------------------------  "
             "----------  -----------  -----------"]
    for seed in args.seeds:
        lines += one(args.kind, seed)
    head = (f"Refits of a and of the rod inertia on runs whose truth has a rod inertia "
            f"(V* = the truth's criterion; {(time.perf_counter() - t0) / 60:.1f} min)")
    txt = head + "\n\n" + "\n".join(lines)
    print(txt)
    atomic_write_text(Path(args.out).with_suffix(".md"), txt + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
