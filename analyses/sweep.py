"""The one-at-a-time sweep of part 6 of issue 4: where the GP helps and where it does not.

Equivalent to ``workbench sweep --seeds 3 --out reports/sweep`` (friction magnitude,
measurement noise, s_O, trajectory speed, GP training size and the dry-friction
steepness epsilon, 3 seeds each). Writes ``reports/sweep/sweep.png``, ``sweep.txt`` and
``sweep.json``.

Run: ``python analyses/sweep.py [--seeds N]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from workbench.files import atomic_write_text, save_figure, write_json
from workbench.model.params import Parameters
from workbench.studies.plots import plot_sweep
from workbench.studies.sweep import sweep

OUT = Path(__file__).resolve().parents[1] / "reports" / "sweep"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    res = sweep(Parameters.default(), seed=args.seed, n_seeds=args.seeds)
    head = (f"Sweep (medians over seeds {res.seeds}); {res.n_runs} closed-loop runs in "
            f"{res.runtime_s:.1f} s. 'GP vs obs' > 0: the GP-based compensation has the "
            "smaller max tracking error.")
    table = res.table()
    atomic_write_text(OUT / "sweep.txt", head + "\n" + table + "\n")
    write_json(OUT / "sweep.json", res.to_dict())
    fig = save_figure(plot_sweep(res), OUT / "sweep.png")
    print(head)
    print(table)
    print(f"wrote {OUT / 'sweep.txt'}, {OUT / 'sweep.json'}, {fig}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
