"""Map of the certified range alpha_max against s_R (controller) and s_O (observer).

For every value the largest range with a common quadratic Lyapunov function is found by
bisection (to 1e-3 rad, gamma = 0), the range from which a dual certificate proves that
none exists, and the largest certified decay rate on |alpha| <= --gamma-fraction x
alpha_max (bisection to 1e-3 1/s, cond(D P D) <= 1e4). All other
parameters are the default set (or --params). Each cvxpy problem is built once per
shape and re-solved for every value.

Writes (never overwriting; a numbered name is used if a file exists):
  reports/certify_map.png, reports/certify_map.pdf  the figure
  reports/certify_map.json                          the numbers

Run: python analyses/certify_map.py [--params FILE] [--gamma-fraction 0.5]
     [--s-R -1 -2 ...] [--s-O -5 -10 ...] [--out reports] [--workers N | --scheduler ADDR]

With --workers N (a local Dask cluster) or --scheduler ADDRESS the values are split into
tasks of --chunk values each (default: an equal share per worker), each a range_map of
its values; without them every map is one task in this process, as before.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

S_R = [-1.0, -1.5, -2.0, -3.0, -4.0, -6.0, -8.0, -10.0, -12.0, -15.0, -20.0]
S_O = [-5.0, -10.0, -15.0, -20.0, -30.0, -40.0, -60.0, -80.0]


def _unique(path: Path) -> Path:
    k = 2
    out = path
    while out.exists():
        out = path.with_name(f"{path.stem}-{k}{path.suffix}")
        k += 1
    return out


def map_task(task: dict):
    """One task: the range map of a chunk of values (a pure function of the task)."""
    from workbench.certify import range_map

    return range_map(task["system"], task["parameter"], task["values"], task["params"],
                     gamma_fraction=task["gamma_fraction"])


def _merge(parts):
    import numpy as np

    from workbench.certify import RangeMap

    first = parts[0]
    cat = {k: np.concatenate([getattr(p, k) for p in parts])
           for k in ("values", "alpha_max", "alpha_nonexistence", "gamma", "gamma_alpha")}
    return RangeMap(first.system, first.parameter, cat["values"], cat["alpha_max"],
                    cat["alpha_nonexistence"], [x for p in parts for x in p.limited_by],
                    cat["gamma"], cat["gamma_alpha"], first.gamma_fraction)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", metavar="FILE", default=None)
    ap.add_argument("--gamma-fraction", type=float, default=0.5,
                    help="decay rates on |alpha| <= this fraction of the certified range")
    ap.add_argument("--s-R", type=float, nargs="+", default=S_R, dest="s_R")
    ap.add_argument("--s-O", type=float, nargs="+", default=S_O, dest="s_O")
    ap.add_argument("--out", default="reports")
    ap.add_argument("--workers", type=int, default=None,
                    help="local Dask cluster of N worker processes (default: in this process)")
    ap.add_argument("--scheduler", default=None, help="existing Dask scheduler address")
    ap.add_argument("--chunk", type=int, default=None, help="values per task")
    args = ap.parse_args(argv)

    from workbench.certify import plot_range_map
    from workbench.files import save_figure, write_json
    from workbench.model.params import load_params
    from workbench.parallel import map_tasks

    prm = load_params(args.params)
    t0 = time.perf_counter()
    remote = args.workers is not None or args.scheduler is not None
    tasks = []
    for system, par, vals in (("controller", "s_R", args.s_R), ("observer", "s_O", args.s_O)):
        n = args.chunk or (math.ceil(len(vals) / (args.workers or 2)) if remote else len(vals))
        tasks += [{"system": system, "parameter": par, "values": vals[i:i + n], "params": prm,
                   "gamma_fraction": args.gamma_fraction} for i in range(0, len(vals), n)]
    rep = map_tasks(map_task, tasks, workers=args.workers, scheduler=args.scheduler,
                    progress=True, desc="range-map tasks")
    # a failed task loses its values only: the others are printed and written, exit 1
    failed = [{"task": i, "system": tasks[i]["system"], "parameter": tasks[i]["parameter"],
               "values": list(tasks[i]["values"]), "error": m}
              for i, m in sorted(rep.errors.items())]
    maps = [_merge(parts) for parts in
            ([r for t, r in zip(tasks, rep.results) if t["system"] == s and r is not None]
             for s in ("controller", "observer")) if parts]
    elapsed = time.perf_counter() - t0
    if not maps:
        for f in failed:
            print(f"FAILED task {f['task']} ({f['system']}, {f['parameter']} = {f['values']}): "
                  f"{f['error']}")
        print("certify_map: every task failed; nothing written")
        return 1
    for m in maps:
        print(f"{m.system}: certified alpha_max against {m.parameter} "
              f"(decay rate on |alpha| <= {m.gamma_fraction:g} alpha_max)")
        print(f"  {m.parameter:>7s}  alpha_max [rad]  [deg]   no CQLF from [rad]    limited by  "
              f"decay on [rad]  gamma_max [1/s]")
        for v, a, n, lb, g, ga in zip(m.values, m.alpha_max, m.alpha_nonexistence, m.limited_by,
                                      m.gamma, m.gamma_alpha):
            nn = "-" if math.isnan(n) else f"{n:.4f}"
            print(f"  {v:7.2f}  {a:15.4f}  {math.degrees(a):6.2f}   {nn:>18s}  {lb:>12s}  "
                  f"{ga:14.4f}  {g:15.4f}")
    print(f"computed in {elapsed:.1f} s")
    out = Path(args.out)
    figure = plot_range_map(maps)
    fig = save_figure(figure, _unique(out / "certify_map.png"), dpi=150, bbox_inches=None,
                      close=False)
    pdf = save_figure(figure, _unique(out / "certify_map.pdf"), dpi=150, bbox_inches=None)
    data = {"params": prm.to_mapping(), "params_digest": prm.digest(),
            "gamma_fraction": args.gamma_fraction, "seconds": elapsed, "where": rep.where,
            "maps": [m.to_dict() for m in maps], "failed_tasks": failed}
    js = write_json(_unique(out / "certify_map.json"), data)
    print(f"wrote {fig}\nwrote {pdf}\nwrote {js}")
    for f in failed:
        print(f"FAILED task {f['task']} ({f['system']}, {f['parameter']} = {f['values']}): "
              f"{f['error']}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
