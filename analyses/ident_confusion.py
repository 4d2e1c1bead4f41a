"""Confusion matrix of the effect ranking: every effect of the library hidden in turn.

For each effect and each of two magnitudes (clear, subtle; see
``workbench.ident.simulate.HIDDEN_MAGNITUDES``) a hanging-pendulum run under a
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
import time

from workbench.files import format_table, write_json
from workbench.ident.ranking import rank_effects
from workbench.ident.simulate import HIDDEN_MAGNITUDES, hidden_case
from workbench.model.effects import get_effect


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="run length [s]")
    ap.add_argument("--dt", type=float, default=2e-3, help="sample interval [s]")
    ap.add_argument("--noise-runs", type=int, default=10, help="noise-only runs")
    ap.add_argument("--seed", type=int, default=100, help="first seed")
    ap.add_argument("--effects", nargs="+", default=None, help="subset of effects")
    ap.add_argument("--out", default="reports/ident_confusion.json")
    args = ap.parse_args(argv)
    effects = args.effects or list(HIDDEN_MAGNITUDES)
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
            rec = {"hidden": e, "magnitude": ["clear", "subtle"][mag],
                   "values": truth.effects[e], "seed": seed, "ranked_first": top,
                   "score": r.best.score if r.best else None,
                   "collinear_with": r.best.collinear_with if r.best else [],
                   "second": second, "correct": top == e}
            records.append(rec)
            print(f"{e:22s} {rec['magnitude']:6s} -> {top:22s} score {rec['score']:.1f}"
                  f"{' collinear: ' + ','.join(rec['collinear_with']) if rec['collinear_with'] else ''}",
                  flush=True)
    labels = effects + ["nothing"]
    short = [str(k + 1) for k in range(len(effects))] + ["none"]
    for k, e in enumerate(effects):
        row = {"hidden": f"{k + 1} {e}"}
        for lab, sh in zip(labels, short):
            n = sum(1 for r in records if r["hidden"] == e and r["ranked_first"] == lab)
            row[sh] = str(n) if n else "."
        rows.append(row)
    print("\nConfusion matrix (rows: hidden effect, 2 magnitudes each; columns: the effect "
          "ranked first, by row number; none = nothing significant):")
    print(format_table(rows, ["hidden"] + short))
    for r in records:
        # an effect no data can reveal is correctly answered by "nothing"
        if not get_effect(r["hidden"]).identifiable:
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
    rate = sum(f["significant"] for f in fd) / max(1, len(fd))
    print(f"\nfalse-discovery rate on noise-only runs: {rate:.3f} ({sum(f['significant'] for f in fd)}"
          f" of {len(fd)})")
    print(f"total time {time.perf_counter() - t0:.0f} s")
    write_json(args.out, {"settings": vars(args), "records": records, "noise_only": fd,
                          "false_discovery_rate": rate, "correct": correct,
                          "total": len(records)})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
