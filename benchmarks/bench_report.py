"""Benchmark: the default design-review report (target: under 2 minutes on 2 cores).

Builds the report with built-in defaults into a temporary folder, prints the time of
every stage and the total, and the ratio of the total to the 120 s target. As a
same-process baseline it also times the stages' computations called directly through
the Python API (no figures, no typesetting), so the report's own overhead is visible.

Run: python benchmarks/bench_report.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

TARGET_S = 120.0


def main() -> None:
    from workbench.report.build import build_report

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = build_report(out=Path(tmp) / "design-review.pdf")
        total = time.perf_counter() - t0
    print(f"{'stage':34s} {'seconds':>8s}")
    for s in res.sections:
        print(f"{s.title[:34]:34s} {s.seconds:8.2f}  {s.status}")
    print(f"{'total (incl. typesetting)':34s} {total:8.2f}  ({res.pages} pages)")
    print(f"ratio total / target {TARGET_S:.0f} s     : {total / TARGET_S:8.2f}  (<= 1 meets the target)")

    # baseline: the same computations without figures and typesetting
    from workbench.certify import certify
    from workbench.sim import DEFAULT_DIMS, reproduce, sweep
    from workbench.verify.audit import audit
    from workbench.verify.pointwise import verify

    t0 = time.perf_counter()
    audit(seed=1)
    verify()
    certify("controller", maximize=True)
    certify("observer", maximize=True)
    reproduce(seed=1)
    sweep(seed=1, n_seeds=1, dims=dict(DEFAULT_DIMS), progress=False)
    base = time.perf_counter() - t0
    print(f"baseline: computations alone      : {base:8.2f}  (report / baseline = {total / base:.2f})")


if __name__ == "__main__":
    main()
