"""Memory of ``workbench diagnose --auto`` per sample (grounds ``BYTES_PER_SAMPLE``).

Writes two driven runs (u, x, alpha at 1 kHz) of different lengths, runs
``workbench diagnose RUN --auto`` on each in a fresh process and prints the peak resident
memory and the marginal bytes per sample, next to the figure the size guard's memory estimate
uses (:data:`workbench.ident.data.size.BYTES_PER_SAMPLE`).

Usage::

    python benchmarks/mem_diagnose.py [--seconds 5 20]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def peak_rss_kb(argv: list[str]) -> tuple[int, float]:
    """Peak RSS [kB] and wall time [s] of one child process (GNU time when present)."""
    code = ("import resource, subprocess, sys, time; t0 = time.perf_counter(); "
            "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode; "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, "
            "time.perf_counter() - t0, rc)")
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                         check=True).stdout.split()
    if out[2] != "0":
        raise SystemExit(f"{' '.join(argv)} exited with {out[2]}")
    return int(out[0]), float(out[1])


def main(argv=None) -> int:
    from workbench.ident.data.size import BYTES_PER_SAMPLE

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, nargs=2, default=[5.0, 20.0],
                    help="lengths of the two runs [s] (default 5 20)")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for T in a.seconds:
            t = np.arange(0, T, 1e-3)
            u = 0.2 * np.sin(2 * t) + 0.1 * np.sin(7 * t)
            x = np.cumsum(u) * 1e-3
            f = Path(tmp) / f"run{T:g}.csv"
            np.savetxt(f, np.column_stack([t, u, x, 0.02 * np.sin(5 * t)]), delimiter=",",
                       header="t,u,x,alpha", comments="")
            kb, sec = peak_rss_kb([sys.executable, "-m", "workbench", "diagnose", str(f),
                                   "--auto", "--no-progress"])
            rows.append((t.size, kb, sec))
            print(f"{t.size:7d} samples: peak RSS {kb / 1024:.1f} MB, {sec:.1f} s", flush=True)
    (n0, k0, _), (n1, k1, _) = rows
    per = (k1 - k0) * 1024 / (n1 - n0)
    print(f"marginal memory: {per:.0f} bytes per sample; the size guard's estimate uses "
          f"{BYTES_PER_SAMPLE} bytes per sample")
    return 0


if __name__ == "__main__":
    sys.exit(main())
