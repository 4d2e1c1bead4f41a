"""The held-out test on short free swings: 0.2 s blocks against the short-run design.

On seeded 5 s free swings at 1 kHz (``workbench.studies.truth.truth_run("freeswing", ...)``,
sensors drawn per run) the held-out confirmation of one candidate is computed under two
block designs: the fixed 0.2 s blocks (12 held-out blocks on 5 s) and the design
:func:`workbench.ident.evidence.confirm.split` now chooses (blocks halved to 0.1 s when fewer than
``TARGET_BLOCKS`` held-out blocks of 0.2 s fit: 24 on 5 s). Each design fits the model
and the candidate on its own training blocks (the candidate with the given friction
value refitted beside it, as the diagnose loop does) and tests them on its held-out
blocks with the sign-flip test that decides in ``diagnose``.

Cases (the model handed over is the truth except for what is named):

``null``
    the model is the truth; the candidate ``joint_quadratic_drag`` is not in it: a
    confirmation is a false one.
``power``
    the truth's dry friction (``joint_coulomb``, subtle magnitude) is hidden from the
    model; the candidate is ``joint_coulomb``: a confirmation is a detection.

Rates with exact (Clopper-Pearson) 95 % intervals (:func:`scipy.stats.binomtest`) and the
one-sided 95 % upper bound of the false-confirmation rate. The seed of every run is
``SEED0 + i`` and reported. The study goes compactly (one list per run, the columns named
in ``columns``) into the committed home of the studies,
``reports/studies/heldout_short.json``, which ``docs/gen_trust.py`` renders; it is
refused from a checkout with uncommitted changes (the commit it records must be the
code that ran).

Run: ``python analyses/heldout_short.py [--runs 20] [--duration 5] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

from workbench.files import atomic_write_text
from workbench.ident.evidence.confirm import (BLOCK_S, HELDOUT_ALPHA, TARGET_BLOCKS, _sign_flip,
                                     split)
from workbench.ident.fitting.problem import Horizon
from workbench.ident.search.ranking import fit_base, friction_partners
from workbench.ident.search.refit import refit
from workbench.studies.truth import truth_run

SEED0 = 500_000
CASES = {"null": (None, "joint_quadratic_drag"), "power": ("joint_coulomb", "joint_coulomb")}


def block_changes(before, after, channels, w, sp) -> np.ndarray:
    """Per held-out block change of the weighted squared error (as confirm computes)."""
    d = (((after.residuals[:, channels] / w) ** 2)
         - ((before.residuals[:, channels] / w) ** 2)).sum(axis=1)
    ids = sp.block[sp.test]
    return np.bincount(ids, weights=d[sp.test])[np.unique(ids)]


def one(seed: int, case: str, duration: float) -> dict:
    hidden, cand = CASES[case]
    meas, model, truth, s = truth_run("freeswing", seed, hidden=hidden,
                                      magnitude=1, rates=(1000.0,), min_s=duration,
                                      max_s=duration, max_samples=int(duration * 1000) + 10)
    hz = Horizon("simulation", None, "user")
    out = {"seed": seed, "case": case}
    for name, target in (("fixed 0.2 s", 0), ("short-run design", TARGET_BLOCKS)):
        sp = split(meas.n, meas.dt, hz, BLOCK_S, target=target)
        base, weights, prob0 = fit_base(meas, model, horizon=hz, mask=sp.train)
        rr = refit(meas, model, add=[cand], free=friction_partners(cand, model), horizon=hz,
                   weights=weights, before=base, mask=sp.train, max_nfev=80)
        db = block_changes(base, rr.after, prob0.channels, prob0._w, sp)
        p = _sign_flip(db, "less")
        out[name] = {"p": p, "blocks": int(db.size), "block_s": sp.block_len * meas.dt,
                     "converged": bool(rr.success),
                     "confirmed": bool(rr.success and p < HELDOUT_ALPHA and db.sum() < 0)}
    return out


#: the fields of each run in the committed study, in this order
COLUMNS = ("seed", "case", "p_fixed", "blocks_fixed", "confirmed_fixed", "p_short",
           "blocks_short", "confirmed_short")


def _row(r: dict) -> list:
    a, b = r["fixed 0.2 s"], r["short-run design"]
    return [r["seed"], r["case"], a["p"], a["blocks"], a["confirmed"], b["p"], b["blocks"],
            b["confirmed"]]


def rate(k: int, n: int) -> dict:
    if n == 0:
        return {"k": 0, "n": 0}
    ci = stats.binomtest(k, n).proportion_ci(0.95, method="exact")
    up = stats.binomtest(k, n, alternative="less").proportion_ci(0.95, method="exact").high
    return {"k": k, "n": n, "rate": k / n, "ci95": [ci.low, ci.high], "upper95": up}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="runs per case")
    ap.add_argument("--duration", type=float, default=5.0, help="run length [s]")
    ap.add_argument("--out", default="reports/studies/heldout_short.json")
    args = ap.parse_args(argv)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, check=False).stdout.strip()
    if dirty:
        print(f"heldout_short: the checkout has uncommitted changes ({dirty.splitlines()[0]} "
              f"...); commit them first, so the study names the code that ran",
              file=sys.stderr)
        return 2
    t0 = time.time()
    runs = []
    for case in CASES:
        for i in range(args.runs):
            r = one(SEED0 + i, case, args.duration)
            runs.append(r)
            print(json.dumps(r), flush=True)
    summary = {}
    for case in CASES:
        rs = [r for r in runs if r["case"] == case]
        summary[case] = {d: rate(sum(r[d]["confirmed"] for r in rs), len(rs))
                         for d in ("fixed 0.2 s", "short-run design")}
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False).stdout.strip()
    except OSError:
        commit = ""
    study = {"study": "heldout_short", "command": " ".join(["python"] + sys.argv),
             "seed": SEED0, "commits": {commit: len(runs)}, "duration_s": args.duration,
             "alpha": HELDOUT_ALPHA, "target_blocks": TARGET_BLOCKS, "summary": summary,
             "columns": COLUMNS, "runs": [_row(r) for r in runs],
             "wall_s": round(time.time() - t0, 1)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, "{\n" + ",\n".join(
        f" {json.dumps(k)}: " + ("[\n" + ",\n".join("  " + json.dumps(r) for r in v) + "\n ]"
                                 if k == "runs" else json.dumps(v))
        for k, v in study.items()) + "\n}\n")
    print("case    design             confirmed  rate   95 % interval")
    for case, rows in summary.items():
        for d, v in rows.items():
            print(f"{case:7s} {d:18s} {v['k']:3d}/{v['n']:<3d}    {v['rate']:.2f}   "
                  f"[{v['ci95'][0]:.2f}, {v['ci95'][1]:.2f}]")
    print(f"wrote {args.out} (seeds {SEED0}..{SEED0 + args.runs - 1})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
