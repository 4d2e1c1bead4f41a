"""How often does ``diagnose --refit a`` warn that its refit fits the encoders'
quantisation, and how often is the refit's interval wrong?

On balancing logs (k-step prediction) a refit the user asks for is checked like a
candidate: its held-out error beyond the encoders' resolution against the values as
given (:func:`~workbench.ident.evidence.confirm.confirm` with ``steps``, one-sided p < 0.005). The
check only warns; the refit is kept as asked. This script measures it on the
calibration's null runs of ``upright_none`` (the model is the truth) and on the same
seeds with the true rod 15 % longer than the model's (``wrong=("a", 1.15)``): the
refit's 95 % interval misses the truth ("interval wrong") or holds, and the warning
fires or not, per encoder class (below / from 4096 counts).

Run: ``python analyses/refit_check.py [--runs 20] [--seed 0] [--out
reports/refit-check]``; writes ``OUT.md`` and ``OUT.json``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from workbench.files import write_study
from workbench.ident.search.diagnose import _Loop
from workbench.studies.truth import KINDS, truth_run

KIND = "upright_none"
COARSE = 4096
CASES = (("null run", None), ("rod 15 % longer", ("a", 1.15)))


def one(seed: int, wrong) -> dict:
    meas, model, truth, sen = truth_run(KIND, seed, None, 0, rates=[200.0, 500.0],
                                        min_s=10.0, max_s=30.0, max_samples=5000,
                                        wrong=wrong)
    # the diagnose loop's own set-up (split, weights, refit and its check), without the
    # ranking that diagnose runs next: the check is made there
    loop = _Loop(meas, model, refit=["a"], horizon=None, candidates=None, progress=False,
                 refit_nfev=80, parameters=True, n_jobs=1)
    fit = loop.base
    j = fit.names.index("a")
    lo, hi = fit.ci95[j]
    a_true = float(truth.plant["a"])
    br = loop.iterations[1]["beyond_resolution"]
    return {"seed": seed, "wrong": list(wrong) if wrong else None, "counts": sen["counts"],
            "rate_hz": sen["rate_hz"], "a_model": float(model.plant["a"]), "a_true": a_true,
            "a_refit": float(fit.values[j]), "ci95": [float(lo), float(hi)],
            "interval_wrong": not lo <= a_true <= hi,
            "warned": loop.refit_warning is not None,
            "p_rise": None if br is None else br["p_rise"]}


def _ci(k: int, n: int) -> str:
    if n == 0:
        return "-"
    lo = 0.0 if k == 0 else stats.beta.ppf(0.025, k, n - k + 1)
    hi = 1.0 if k == n else stats.beta.ppf(0.975, k + 1, n - k)
    return f"{100 * lo:.0f}-{100 * hi:.0f} %"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20, help="seeds (each a null and a wrong run)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="reports/refit-check")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs {args.runs}; expected a positive integer")
    t0 = time.perf_counter()
    base = args.seed * 1_000_000 + KINDS.index(KIND) * 100_000
    rows = []
    for i in range(args.runs):
        for lab, wrong in CASES:
            r = one(base + i, wrong)
            r["case"] = lab
            rows.append(r)
            print(f"{lab:16s} seed {r['seed']} {r['counts']:5d} counts: a {r['a_refit']:.4g} "
                  f"[{r['ci95'][0]:.4g}, {r['ci95'][1]:.4g}] truth {r['a_true']:.4g} "
                  f"interval {'wrong' if r['interval_wrong'] else 'holds'}, "
                  f"{'warned' if r['warned'] else 'no warning'} (p_rise {r['p_rise']:.2g})",
                  flush=True)
    lines = [f"`diagnose --refit a` on {args.runs} seeds of `{KIND}` (seed {args.seed}; 200 "
             f"or 500 Hz, 10-30 s, <= 5000 samples; {(time.perf_counter() - t0) / 60:.1f} "
             f"min). Warned: the refit's held-out error beyond the encoders' resolution "
             f"rose (p < 0.005). 95 % Clopper-Pearson intervals.", "",
             "| run | encoder | runs | interval wrong | warned when wrong | warned when it "
             "holds | mean refit error % |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for lab, _ in CASES:
        for enc, sel in ((f"< {COARSE}", lambda c: c < COARSE),
                         (f">= {COARSE}", lambda c: c >= COARSE)):
            rs = [r for r in rows if r["case"] == lab and sel(r["counts"])]
            wr = [r for r in rs if r["interval_wrong"]]
            ok = [r for r in rs if not r["interval_wrong"]]
            kw, ko = sum(r["warned"] for r in wr), sum(r["warned"] for r in ok)
            err = (f"{np.mean([100 * (r['a_refit'] / r['a_true'] - 1) for r in rs]):+.1f}"
                   if rs else "-")
            lines.append(f"| {lab} | {enc} | {len(rs)} | {len(wr)} of {len(rs)} | "
                         f"{kw} of {len(wr)} ({_ci(kw, len(wr))}) | "
                         f"{ko} of {len(ok)} ({_ci(ko, len(ok))}) | {err} |")
    text = ("# The refit's resolution check\n\n`python analyses/refit_check.py --runs "
            f"{args.runs} --seed {args.seed}`\n\n" + "\n".join(lines) + "\n")
    write_study(args.out, text, {"settings": vars(args), "rows": rows})
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
