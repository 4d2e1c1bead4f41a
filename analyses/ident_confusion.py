"""Confusion matrix of the effect ranking: every effect of the library hidden in turn.

For each effect and each of two magnitudes (clear, subtle; see
the effect classes' ``magnitudes``) a hanging-pendulum run under a
multisine velocity command is simulated from the truth plant (default rig plus the
hidden effect; the friction effects of the default set are hidden by removing them
from the model), with encoder quantisation 1.57e-4 rad, noise 5e-5 rad / 1e-5 m.
The model handed to the ranking lacks the hidden effect. The script prints the
confusion matrix (hidden effect against the effect ranked first, or "nothing" when
no candidate is significant) and the false-discovery rate on noise-only runs
(model = truth).

Run: ``python analyses/ident_confusion.py [--duration 10] [--dt 0.002] [--noise-runs 10]``
(takes minutes). Writes ``reports/ident_confusion.json``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from scipy import stats

from workbench.files import format_table, write_json
from workbench.ident.search.ranking import rank_effects
from workbench.ident.fitting.simulate import hidden_case, magnitude_effects
from workbench.model.effects import DEFAULT_LIBRARY
from workbench.provenance import git_commit


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="run length [s]")
    ap.add_argument("--dt", type=float, default=2e-3, help="sample interval [s]")
    ap.add_argument("--noise-runs", type=int, default=10, help="noise-only runs")
    ap.add_argument("--seed", type=int, default=100, help="first seed")
    ap.add_argument("--effects", nargs="+", default=None, help="subset of effects")
    ap.add_argument("--out", default="reports/ident_confusion.json")
    ap.add_argument("--force", action="store_true",
                    help="replace an existing --out (else it is refused before any run)")
    args = ap.parse_args(argv)
    if Path(args.out).exists() and not args.force:
        # a study's results are never replaced by accident, and refused before the runs
        ap.error(f"--out {args.out} exists (an earlier study); expected another --out, or "
                 f"--force to replace it")
    # what made the study: the command as typed and the code's commit, recorded in the JSON
    command = shlex.join(["python", "analyses/ident_confusion.py",
                          *(sys.argv[1:] if argv is None else argv)])
    commit = git_commit(dirty=True)
    effects = args.effects or magnitude_effects()
    rows, records = [], []
    t0 = time.perf_counter()
    for i, e in enumerate(effects):
        for mag in (0, 1):
            seed = args.seed + 2 * i + mag
            meas, model, truth = hidden_case([e], mag, duration=args.duration, dt=args.dt,
                                             seed=seed)
            r = rank_effects(meas, model)
            top = r.best.effect if r.significant else "nothing"
            second = r.candidates[1].effect if len(r.candidates) > 1 else ""
            collinear = list(r.best.collinear_with) if r.best and r.significant else []
            # a finding the data cannot tell from the hidden effect (actuator_lag and
            # plant.T1) names it: one finding, as the loop reports it
            rec = {"hidden": e, "magnitude": ["clear", "subtle"][mag],
                   "values": truth.effects[e], "seed": seed, "ranked_first": top,
                   "score": r.best.score if r.best else None,
                   "collinear_with": collinear, "second": second,
                   "found": top == e or e in collinear, "correct": top == e or e in collinear}
            records.append(rec)
            print(f"{e:22s} {rec['magnitude']:6s} -> {top:22s} score {rec['score']:.1f}"
                  f"{' collinear: ' + ','.join(rec['collinear_with']) if rec['collinear_with'] else ''}",
                  flush=True)
    short = [str(k + 1) for k in range(len(effects))] + ["param", "none"]

    def column(r) -> str:
        # the hidden effect's own column when the finding names it (also as one finding
        # with a collinear candidate); a nominal-value refit otherwise goes to "param"
        if r["found"]:
            return str(effects.index(r["hidden"]) + 1)
        if r["ranked_first"] == "nothing":
            return "none"
        if r["ranked_first"] in effects:
            return str(effects.index(r["ranked_first"]) + 1)
        return "param"

    for k, e in enumerate(effects):
        row = {"hidden": f"{k + 1} {e}"}
        for sh in short:
            n = sum(1 for r in records if r["hidden"] == e and column(r) == sh)
            row[sh] = str(n) if n else "."
        rows.append(row)
    print("\nConfusion matrix (rows: hidden effect, 2 magnitudes each; columns: the effect "
          "ranked first, by row number, counting a finding that names the hidden effect "
          "as one with a candidate the data cannot tell from it; param = a nominal "
          "value's refit; none = nothing significant):")
    print(format_table(rows, ["hidden"] + short))
    for r in records:
        # an effect no data can reveal is correctly answered by "nothing"
        if not DEFAULT_LIBRARY.get(r["hidden"]).identifiable:
            r["correct"] = r["ranked_first"] == "nothing"
    correct = sum(r["correct"] for r in records)
    print(f"\ncorrect: {correct} of {len(records)} (for position_offset, not identifiable by "
          f"construction, 'nothing' is the right answer)")
    fd = []
    for k in range(args.noise_runs):
        seed = args.seed + 1000 + k
        meas, model, truth = hidden_case([], None, duration=args.duration, dt=args.dt,
                                         seed=seed)
        r = rank_effects(meas, model)
        fd.append({"seed": seed, "significant": r.significant,
                   "best": r.best.effect if r.best else None,
                   "score": r.best.score if r.best else None})
        print(f"noise-only seed {seed}: {'FALSE DISCOVERY ' + r.best.effect if r.significant else 'nothing significant'}"
              f" (best {r.best.effect} score {r.best.score:.1f})", flush=True)
    k_fd = sum(f["significant"] for f in fd)
    rate = k_fd / max(1, len(fd))
    # Clopper-Pearson, as the calibration study gives its rates
    lo = 0.0 if k_fd == 0 else stats.beta.ppf(0.025, k_fd, len(fd) - k_fd + 1)
    hi = 1.0 if k_fd == len(fd) else stats.beta.ppf(0.975, k_fd + 1, len(fd) - k_fd)
    print(f"\nfalse-discovery rate on noise-only runs: {rate:.3f} ({k_fd} of {len(fd)}; 95 % "
          f"CI {100 * lo:.1f}-{100 * hi:.1f} %)")
    print(f"total time {time.perf_counter() - t0:.0f} s")
    write_json(args.out, {"study": "ident_confusion",
                          "settings": {**vars(args), "command": command, "commit": commit},
                          "wall_s": time.perf_counter() - t0,
                          "records": records, "noise_only": fd,
                          "false_discovery_rate": rate,
                          "false_discovery_ci95": [float(lo), float(hi)], "correct": correct,
                          "total": len(records)})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
