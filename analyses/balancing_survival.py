"""Which magnitudes of a hidden effect a balancing run survives: the rig loses the
pendulum, and there is no log to diagnose.

For each value of the effect's parameters, seeded ``truth_run(kind, seed, effect, 0,
...)`` balancing runs (the calibration's sensors and trajectories: 200/500 Hz,
10-30 s, at most 5000 samples) with the effect in the truth at that value, and whether
the workbench's controller kept the pendulum up (``truth_run`` raises ``SolverError``
when it did not). The calibration's detection rows count such runs as "no log"; a
magnitude that no run survives has no detection run at all.

Run: ``python analyses/balancing_survival.py [--kind upright_observer]
[--effect actuator_second_order] [--values '{"T2": 0.004}' '{"T2": 0.003}' ...]
[--seeds 306000 ... | --first 306000 --count 10]``; prints a table.
"""

from __future__ import annotations

import argparse
import json

from workbench.errors import SolverError
from workbench.files import format_table
from workbench.studies import truth as truth_mod

RUN = dict(rates=(200.0, 500.0), min_s=10.0, max_s=30.0, max_samples=5000)


def survives(kind: str, seed: int, effect: str, values: dict[str, float]) -> bool:
    """Whether the balancing run of ``seed`` with ``effect`` at ``values`` keeps the
    pendulum up."""
    try:
        truth_mod.truth_run(kind, seed, effect, 0, hidden_values=values, **RUN)
        return True
    except SolverError:
        return False


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="upright_observer",
                    choices=("upright_none", "upright_observer"))
    ap.add_argument("--effect", default="actuator_second_order")
    ap.add_argument("--values", nargs="+", type=json.loads,
                    default=[{"T2": 0.004}, {"T2": 0.003}, {"T2": 0.0025}, {"T2": 0.002}])
    ap.add_argument("--seeds", nargs="+", type=int, default=None)
    ap.add_argument("--first", type=int, default=306000,
                    help="first seed (the calibration's clear-magnitude seeds of the "
                         "effect: base + 1000 (effect index + 1) + round)")
    ap.add_argument("--count", type=int, default=10)
    args = ap.parse_args(argv)
    seeds = args.seeds or list(range(args.first, args.first + args.count))
    rows = []
    for v in args.values:
        if not isinstance(v, dict):
            ap.error(f"--values {v!r}; expected JSON objects such as '{{\"T2\": 0.004}}'")
        kept = [s for s in seeds if survives(args.kind, s, args.effect, v)]
        rows.append({"values": json.dumps(v), "kept the pendulum": f"{len(kept)} of {len(seeds)}",
                     "lost it (seeds)": " ".join(str(s) for s in seeds if s not in kept)})
        print(f"{args.effect} {v}: {len(kept)} of {len(seeds)}", flush=True)
    print(f"\n{args.kind}, {args.effect} hidden, seeds {seeds[0]}..{seeds[-1]}")
    print(format_table(rows, ["values", "kept the pendulum", "lost it (seeds)"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
