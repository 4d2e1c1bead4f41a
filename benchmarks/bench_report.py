"""Benchmark: the default design-review report (target: under 2 minutes on 2 cores).

Builds the report with built-in defaults into a temporary folder and prints, per stage
and in total, the wall-clock time and the processor time (this process and its forked
workers). On a machine shared with other work the wall-clock time grows with the load;
the processor time does not, and on 2 free cores the wall-clock time is at most it (the
sweep and the ablation use both cores, the rest one). So the target is checked on both:
``total CPU / 120 s`` is the load-independent ratio, ``wall / 120 s`` the one of this run
(with the load average it ran under).

As a same-process baseline it also times the stages' computations called directly through
the Python API (no figures, no typesetting), so the report's own overhead is visible.

The report is built as a user builds it, by ``workbench report --out PDF --json JSON``
in this process (its stage lines and the progress inside the stages go to stderr); the
per-stage times are those its JSON records. ``--keep DIR`` keeps the PDF and the JSON.

Run: python benchmarks/bench_report.py [--no-baseline] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

TARGET_S = 120.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-baseline", action="store_true", help="skip the API baseline")
    ap.add_argument("--keep", metavar="DIR", default=None,
                    help="write design-review.pdf and design-review.json into DIR (kept)")
    args = ap.parse_args()
    from workbench.commands import main as workbench
    from workbench.report.build import cpu_time

    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(args.keep) if args.keep else Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        pdf, js = d / "design-review.pdf", d / "design-review.json"
        t0, c0 = time.perf_counter(), cpu_time()
        rc = workbench(["report", "--out", str(pdf), "--json", str(js)])
        total, cpu = time.perf_counter() - t0, cpu_time() - c0
        meta = json.loads(js.read_text())
    load1 = os.getloadavg()[0]
    print(f"workbench report exit code {rc}")
    print(f"load average {load0:.1f} before, {load1:.1f} after, on {os.cpu_count()} cores")
    print(f"{'stage':34s} {'wall [s]':>9s} {'CPU [s]':>9s}")
    for s in meta["sections"]:
        print(f"{s['title'][:34]:34s} {s['seconds']:9.2f} {s['cpu_seconds']:9.2f}  "
              f"{s['status']}")
    print(f"{'total (incl. typesetting)':34s} {total:9.2f} {cpu:9.2f}  ({meta['pages']} pages)")
    print(f"ratio CPU / target {TARGET_S:.0f} s (load-independent): {cpu / TARGET_S:6.2f}  "
          "(<= 1: the work fits the target on 2 free cores)")
    print(f"ratio wall / target {TARGET_S:.0f} s (this run)          : {total / TARGET_S:6.2f}")
    if args.no_baseline:
        return

    # baseline: the same computations without figures and typesetting
    from workbench.certify import certify
    from workbench.report.build import REPORT_ABLATION_SEEDS
    from workbench.studies import DEFAULT_DIMS, reproduce, sweep
    from workbench.verify.audit import audit
    from workbench.verify.pointwise import verify

    t0, c0 = time.perf_counter(), cpu_time()
    audit(seed=1)
    verify()
    certify("controller", maximize=True)
    certify("observer", maximize=True)
    reproduce(seed=1, ablation_seeds=REPORT_ABLATION_SEEDS)
    sweep(seed=1, n_seeds=1, dims=dict(DEFAULT_DIMS), progress=False)
    base, cbase = time.perf_counter() - t0, cpu_time() - c0
    print(f"baseline: computations alone      : {base:9.2f} {cbase:9.2f}  "
          f"(report / baseline: wall {total / base:.2f}, CPU {cpu / cbase:.2f})")


if __name__ == "__main__":
    main()
