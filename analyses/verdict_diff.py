"""Are two calibration studies' verdicts the same, run by run? (a refactor's check)

Reads two JSON files that ``analyses/ident_calibration.py`` wrote with the same settings
at two commits (for example before and after a change that must not alter any decision:
``--quick``, or ``--only SEED ...`` for chosen runs) and compares, per seed, what
``diagnose --auto`` decided: the effects named missing, the horizon, the findings, the
"unexplained" flag, the reason (its words and numbers), the status, the samples and the
sensors drawn. Prints each run that differs, field by field, and the count; exit 1 when
any differs or a seed is in one file only.

Run: ``python analyses/verdict_diff.py BEFORE.json AFTER.json``.
"""

from __future__ import annotations

import argparse
import json
import sys

#: What a run's verdict is made of (every field of a run of ident_calibration but its time).
KEYS = ("missing", "horizon", "findings", "unexplained", "reason", "status", "samples",
        "sensors")


def runs(path: str) -> dict[int, dict]:
    """The runs of a study by seed."""
    with open(path) as fh:
        return {r["seed"]: r for r in json.load(fh)["runs"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    args = ap.parse_args(argv)
    a, b = runs(args.before), runs(args.after)
    same = diff = 0
    for s in sorted(set(a) | set(b)):
        if s not in a or s not in b:
            print(f"seed {s}: only in {'before' if s in a else 'after'}")
            diff += 1
            continue
        d = [k for k in KEYS if a[s].get(k) != b[s].get(k)]
        if not d:
            same += 1
            continue
        diff += 1
        print(f"seed {s} ({a[s]['kind']}, {a[s].get('hidden')}): differs in {d}")
        for k in d:
            print(f"   before {k}: {a[s].get(k)!r}\n   after  {k}: {b[s].get(k)!r}")
    commits = [sorted({r.get("commit") for r in x.values()}) for x in (a, b)]
    print(f"{same} runs identical in {', '.join(KEYS)}; {diff} differ "
          f"(commits {commits[0]} -> {commits[1]})")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
