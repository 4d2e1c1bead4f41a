"""The real free swing of the MultiArm-Pendulum arm: what the loop finds.

Starts from the authors' published viscous-only model
(``workbench/data/multiarm_freeswing_authors.toml``: J th'' = m g a sin(th) - k th'
mapped onto the point-mass model) and runs ``diagnose --auto`` on the measured swing.
Uses the full 10 kHz record in ``../shared/data/multiarm-single-freeswing/`` when it is
present (``--time-range``, default 60:67 s, where the arm swings; it rests after
~66 s), otherwise the 1 kHz excerpt shipped in ``workbench/data``.

Run: ``python analyses/ident_freeswing.py [--source excerpt|shared]``.
Writes ``reports/ident_freeswing.json`` and figures under ``reports/ident_freeswing/``.
"""

from __future__ import annotations

import argparse
from importlib.resources import files
from pathlib import Path

from workbench.files import save_figures, write_json
from workbench.ident.search.diagnose import diagnose
from workbench.ident.data.measurements import load_measurement
from workbench.ident.plots import plot_diagnosis
from workbench.model.params import Parameters

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "multiarm-single-freeswing" / \
    "SingleDataFreeSwing_1_Dt_0_0001.mat"
EXCERPT = files("workbench") / "data" / "multiarm_freeswing_excerpt.csv"
AUTHORS = files("workbench") / "data" / "multiarm_freeswing_authors.toml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", choices=["auto", "shared", "excerpt"], default="auto")
    ap.add_argument("--time-range", default="60:67")
    ap.add_argument("--max-steps", type=int, default=4)
    ap.add_argument("--out", default=str(ROOT / "reports" / "ident_freeswing"))
    args = ap.parse_args(argv)
    use_shared = args.source == "shared" or (args.source == "auto" and SHARED.is_file())
    if use_shared:
        meas = load_measurement(SHARED, columns="t=Theta1.time,alpha=Theta1.signals.values",
                                time_range=args.time_range)
    else:
        meas = load_measurement(EXCERPT, columns="t=t,alpha=alpha", time_range=args.time_range)
    prm = Parameters.load(AUTHORS)
    d = diagnose(meas, prm, auto=True, max_steps=args.max_steps)
    print(f"data: {meas.source} ({meas.n} samples, dt {meas.dt:g} s, {args.time_range} s)")
    print(f"model: authors' viscous-only (a_eff = {prm.plant['a']:.5f} m, m_eff = "
          f"{prm.plant['m']:.5f} kg, b = {prm.effects['joint_viscous']['b']:.4g} N m s)")
    print(f"horizon: {d.horizon['description']}")
    print(d.ranking.table())
    print(d.history_table())
    for it in d.iterations[1:]:
        pars = ", ".join(f"{k} = {v['value']:.4g} [{v['ci95'][0]:.4g}, {v['ci95'][1]:.4g}]"
                         for k, v in it["parameters"].items())
        what = it.get("candidate") or "refit"
        state = "accepted" if it.get("accepted") else "not accepted: " + "; ".join(
            it.get("why_not", []))
        print(f"step {it['step']}: {what}: {pars} ({state})")
    print(f"verdict: {d.verdict['reason']}")
    print(f"fit alpha before {d.initial.fit_percent['alpha']:.2f} %, after "
          f"{d.final.fit_percent['alpha']:.2f} %")
    out = Path(args.out)
    paths = save_figures(plot_diagnosis(d), out, dpi=110)
    d.params_final.save(out / "model.toml", overwrite=True)
    write_json(out.parent / "ident_freeswing.json", d.to_dict())
    print(f"wrote {out.parent / 'ident_freeswing.json'} and {len(paths)} figures in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
