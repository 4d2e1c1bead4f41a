"""Reproduce Sect. 6 of the paper and test its headline claim across seeds and conditions.

Writes under ``reports/analyses/reproduce_paper/``:

* ``seeds.json`` / ``seeds.txt``: the experiment of ``workbench reproduce`` for seeds
  0..4 (the noise and the optimiser restarts change; the parameter set does not), with
  the GP-vs-observer reduction of the maximum tracking error for each;
* ``conditions.json`` / ``conditions.txt``: the same comparison on a grid of trajectory
  speed x dry-friction steepness epsilon (the two dimensions of the one-at-a-time sweep
  along which the GP gained ground), to find where, if anywhere, the paper's ~40 %
  reduction appears;
* the figures of seed 0 (``fig3_swingup.png`` ... ``fig7_errors.png``).

Run: ``python analyses/reproduce_paper.py`` (about a minute).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from workbench.files import atomic_write_text, format_table, save_figures, write_json
from workbench.model.params import Parameters
from workbench.sim import paper_trajectory, simulate_swingup, track, train_gp
from workbench.studies import reproduce
from workbench.studies.plots import plot_all

OUT = Path(__file__).resolve().parents[1] / "reports" / "analyses" / "reproduce_paper"


def seeds_study(prm: Parameters, seeds=range(5)):
    rows, runs = [], {}
    for s in seeds:
        r = reproduce(prm, seed=s, check_integration=(s == 0))
        runs[s] = r
        sm = r.summary
        rows.append({
            "seed": s,
            "max none [mm]": 1e3 * sm.max_tracking_error["none"],
            "max obs [mm]": 1e3 * sm.max_tracking_error["observer"],
            "max GP [mm]": 1e3 * sm.max_tracking_error["gp"],
            "GP vs obs max [%]": sm.reduction_percent,
            "GP vs obs rms [%]": sm.reduction_percent_rms,
            "alt GP vs obs [%]": sm.gp_alternative.reduction_percent,
            "GP rmse": sm.gp.rmse_vs_true,
            "hand-over [s]": sm.swingup.time_s,
            "max |x| [m]": sm.swingup.max_abs_x,
        })
    return rows, runs


def conditions_study(prm: Parameters, speeds=(1.0, 1.5, 2.0), eps=(0.05, 0.2, 0.5, 1.0),
                     seeds=(0, 1)):
    rows = []
    for e in eps:
        p = prm.copy()
        p.set_effect("joint_coulomb", {**p.effects["joint_coulomb"], "epsilon": e})
        for s in seeds:
            sw = simulate_swingup(p, seed=s)
            gp = train_gp(sw, seed=s)
            for v in speeds:
                traj = paper_trajectory(p, speed=v)
                mx = {m: track(p, traj, m, gp=gp, seed=s + 1) for m in ("none", "observer", "gp")}
                ok = all(r.status == "ok" for r in mx.values())
                e_obs = mx["observer"].info["max_tracking_error"]
                e_gp = mx["gp"].info["max_tracking_error"]
                rows.append({"epsilon": e, "speed": v, "seed": s, "ok": ok,
                             "max none [mm]": 1e3 * mx["none"].info["max_tracking_error"],
                             "max obs [mm]": 1e3 * e_obs, "max GP [mm]": 1e3 * e_gp,
                             "GP vs obs [%]": 100 * (e_obs - e_gp) / e_obs})
    return rows


def _fmt(rows):
    out = []
    for r in rows:
        out.append({k: (f"{v:.3f}" if isinstance(v, float) else str(v)) for k, v in r.items()})
    return out


def main() -> int:
    t0 = time.perf_counter()
    prm = Parameters.default()
    rows, runs = seeds_study(prm)
    red = np.array([r["GP vs obs max [%]"] for r in rows])
    head = (f"GP- vs observer-based compensation, default parameter set, seeds 0-4: "
            f"reduction of the max tracking error {red.mean():+.1f} % (min {red.min():+.1f}, "
            f"max {red.max():+.1f}); the paper reports about +40 %.")
    atomic_write_text(OUT / "seeds.txt", head + "\n" + format_table(_fmt(rows), list(rows[0])) + "\n")
    write_json(OUT / "seeds.json", {"rows": rows, "summary": runs[0].summary.to_dict(),
                                    "headline": head})
    save_figures(plot_all(runs[0]), OUT)
    cond = conditions_study(prm)
    best = max(cond, key=lambda r: r["GP vs obs [%]"] if r["ok"] else -1e9)
    chead = ("Comparison on a grid of trajectory speed x dry-friction steepness epsilon "
             f"(GP trained per epsilon and seed). Largest GP advantage: "
             f"{best['GP vs obs [%]']:+.1f} % at epsilon = {best['epsilon']}, "
             f"speed = {best['speed']}, seed {best['seed']}.")
    atomic_write_text(OUT / "conditions.txt",
                      chead + "\n" + format_table(_fmt(cond), list(cond[0])) + "\n")
    write_json(OUT / "conditions.json", {"rows": cond, "headline": chead})
    print(head)
    print(format_table(_fmt(rows), list(rows[0])))
    print(chead)
    print(format_table(_fmt(cond), list(cond[0])))
    print(f"wrote {OUT} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
