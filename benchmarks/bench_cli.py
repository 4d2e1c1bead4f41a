"""Start-up time of the command line: ``workbench --help`` and ``workbench --version``.

Target (issue 27): each under 1 s. Every command is run as a user runs it, a fresh
process through the installed ``workbench`` script (``python -m workbench`` when the
script is not on the path), ``--repeat`` times; the median wall time is printed with its
ratio to the baseline measured in the same process the same way: a bare Python start
(``python -c pass``). ``--also`` adds the start of one sub-command's own help (which
imports that command's module, e.g. ``diagnose``).

Run: ``python benchmarks/bench_cli.py [--repeat 7] [--also diagnose compare]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

TARGET_S = 1.0


def _workbench() -> list[str]:
    script = Path(sys.executable).with_name("workbench")
    if script.is_file():
        return [str(script)]
    found = shutil.which("workbench")
    return [found] if found else [sys.executable, "-m", "workbench"]


def _median_wall(cmd: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of each command (median)")
    ap.add_argument("--also", nargs="*", default=[], metavar="COMMAND",
                    help="sub-commands whose --help is timed too (no target)")
    args = ap.parse_args(argv)
    wb = _workbench()
    base = _median_wall([sys.executable, "-c", "pass"], args.repeat)
    print(f"baseline: python -c pass, median of {args.repeat}: {base:.3f} s")
    print(f"\n{'command':32s} {'median [s]':>10s} {'target':>7s} {'/baseline':>10s}")
    rows = [("workbench --help", wb + ["--help"], TARGET_S),
            ("workbench --version", wb + ["--version"], TARGET_S)]
    rows += [(f"workbench {c} --help", wb + [c, "--help"], None) for c in args.also]
    for name, cmd, target in rows:
        t = _median_wall(cmd, args.repeat)
        verdict = "" if target is None else ("ok" if t < target else "SLOW")
        print(f"{name:32s} {t:10.3f} {'-' if target is None else f'{target:g}':>7s} "
              f"{t / base:10.1f}  {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
