"""``workbench diagnose``: model versus a measured run, what is missing, refit."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from workbench.clitools import (
    add_force_arg, add_params_arg, check_output_dir, check_output_file, check_outputs_free, load,
    staged, write_json,
)
from workbench.files import save_figures
from workbench.errors import OptionError


#: Largest --horizon k [samples]; k is also at most the run's length (a window longer than
#: the run is the simulation horizon).
MAX_HORIZON = 10 ** 7
#: Figures written into --out (workbench.ident.plots.plot_diagnosis).
FIGURES = ("compare", "residuals_initial", "residuals_final", "ranking", "history")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "diagnose",
        help="compare the model with a measured run, rank the missing physical effects, "
             "add them and refit",
        description="Compare the model with measurements (fit percent as MATLAB compare), "
                    "show where it fails (residual tests), rank the candidate physical "
                    "effects by how much of the misfit each explains (BIC), add effects and "
                    "refit (--add, --auto).")
    p.add_argument("data", metavar="DATA", help="measured run: CSV with header t,u,x,alpha "
                   "(s, m/s, m, rad) or MATLAB .mat with --columns")
    add_params_arg(p)
    p.add_argument("--columns", metavar="MAP", default=None,
                   help="column map, e.g. t=Theta1.time,alpha=Theta1.signals.values "
                        "(':deg' converts degrees; a missing u or x means a free swing)")
    p.add_argument("--time-range", metavar="A:B", default=None, help="use A <= t <= B [s]")
    p.add_argument("--resample", metavar="DT", type=float, default=None,
                   help="interpolate a non-uniform time axis onto a grid of step DT [s]")
    p.add_argument("--add", metavar="EFFECT", nargs="+", default=[],
                   help="effects to add to the model and refit")
    p.add_argument("--auto", action="store_true",
                   help="repeat: add the best significant candidate and refit, until nothing "
                        "significant is missing")
    p.add_argument("--max-steps", type=int, default=4, help="most effects --auto adds")
    p.add_argument("--refit", metavar="NAMES", default="",
                   help="nominal parameters to estimate too, comma separated (a,T1,g,m or "
                        "<effect>.<param>)")
    p.add_argument("--horizon", default="auto",
                   help="'auto' (default), 'simulation' or an integer k (k-step prediction)")
    p.add_argument("--candidates", metavar="EFFECT", nargs="+", default=None,
                   help="restrict the ranking to these effects")
    p.add_argument("--no-parameters", action="store_true",
                   help="do not test whether a nominal value (plant.a, plant.T1, the "
                        "model's friction values) is off: rank the effects only (by default "
                        "the nominal values compete on the same score as the effects)")
    p.add_argument("--max-samples", metavar="N", type=int, default=None,
                   help="size guard: a longer run is decimated (to no "
                        "less than 200 Hz) or cut, and the output says so (default: from "
                        "the memory budget)")
    p.add_argument("--memory-gb", metavar="GB", type=float, default=None,
                   help="memory budget the size guard derives its sample budget from "
                        "(default WORKBENCH_MEMORY_GB, else min(2, half the free RAM))")
    p.add_argument("--jobs", metavar="N", type=int, default=None,
                   help="candidates fitted at once, in threads (default: as the cores and "
                        "the memory budget allow; 1: one after the other)")
    p.add_argument("--json", metavar="FILE", default=None, help="write the JSON report")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write figures and the improved parameter file here (model.toml, or "
                        "model-1.toml, ... if that exists: nothing is overwritten)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force_arg(p)
    p.set_defaults(func=run)


def _horizon(spec: str):
    if spec in ("auto", "simulation", "prediction"):
        return spec
    try:
        k = int(spec)
    except ValueError:
        raise OptionError(f"--horizon {spec!r}; expected auto, simulation, prediction or an "
                          f"integer k") from None
    if not 1 <= k <= MAX_HORIZON:
        raise OptionError(f"--horizon {spec!r}; expected auto, simulation, prediction or an "
                          f"integer k in [1, {MAX_HORIZON}] (and at most the run's samples)")
    return k


def model_path(out: Path, avoid: Path | None = None) -> Path:
    """A new file name for the improved model in ``out``: ``model.toml``, else
    ``model-1.toml``, ``model-2.toml``, ...; never an existing file (earlier results
    are kept) and never ``avoid`` (the ``--params`` input)."""
    avoid = Path(avoid).resolve() if avoid else None
    k = 0
    while True:
        cand = out / ("model.toml" if k == 0 else f"model-{k}.toml")
        if not cand.exists() and cand.resolve() != avoid:
            return cand
        k += 1


def _incomplete(exc, args: argparse.Namespace) -> int:
    """A stage after the ranking failed: the rankings made are printed and, with
    ``--json``, written (``"status": "incomplete"``); exit 1, as an internal error."""
    part = exc.partial
    for i, conc in enumerate(part["ranking_conclusions"]):
        print(f"ranking {i}: {conc}")
    where = ""
    if args.json:
        where = f"; the rankings are written to {write_json(args.json, part)}"
    print(f"diagnose: internal error after the ranking: {part['error']}{where}. "
          f"This is a bug; please report it", file=sys.stderr)
    return 1


def run(args: argparse.Namespace) -> int:
    from workbench.ident.diagnose import DiagnoseIncomplete, diagnose
    from workbench.ident.measurements import load_measurement

    if args.json:
        check_output_file(args.json, args, "--json")
    if args.out:
        check_output_dir(args.out)
        check_outputs_free(args.out, [f"{n}.png" for n in FIGURES], args)
    _horizon(args.horizon)               # a bad value is refused before the data are read
    if len(set(args.add)) != len(args.add):
        dup = sorted({e for e in args.add if args.add.count(e) > 1})
        raise OptionError(f"--add names {dup} more than once; give each effect once")
    params = load(args)
    meas = load_measurement(args.data, columns=args.columns, time_range=args.time_range,
                            resample=args.resample)
    refit = [s.strip() for s in args.refit.split(",") if s.strip()]
    horizon = _horizon(args.horizon)
    if isinstance(horizon, int) and horizon > meas.n:
        raise OptionError(f"--horizon {horizon}: longer than the run ({meas.n} samples); "
                          f"expected k in [1, {meas.n}], or 'simulation'")
    try:
        res = diagnose(meas, params, add=args.add, auto=args.auto, refit=refit,
                       horizon=horizon, max_steps=args.max_steps,
                       candidates=args.candidates, progress=not args.no_progress,
                       parameters=not args.no_parameters, max_samples=args.max_samples,
                       memory_gb=args.memory_gb, n_jobs=args.jobs)
    except DiagnoseIncomplete as exc:
        return _incomplete(exc, args)
    # the run as diagnosed (after the size guard, whose message is among the notes)
    meas = res.measurement
    s = meas.summary()
    print(f"Measurement {s['source']}: {s['samples']} samples, dt {s['dt']:.6g} s, "
          f"t = {s['t_start']:.6g}..{s['t_end']:.6g} s")
    for n in s["notes"]:
        print(f"  note: {n}")
    print(f"Model: effects {list(params.effects)} ({params.path or 'built-in set'})")
    print(f"Horizon: {res.horizon['description']} ({res.horizon['chosen']}"
          f"{': ' + res.horizon['reason'] if res.horizon['reason'] else ''})")
    init = res.initial.fit_percent
    print("Initial fit: " + ", ".join(f"{k} {v:.2f} %" for k, v in init.items())
          + ("" if meas.excited()["x"] else "   (x is not excited: the carriage does not move)"))
    ra = res.initial_residuals
    print("Where it fails (model as given):")
    for nm, sm in ra.summary.items():
        line = (f"  {nm}: residual RMS {sm['rms']:.3g} (noise {sm['noise_std']:.3g}); "
                f"autocorrelation outside the 99 % band at {100 * sm['autocorr_outside_fraction']:.0f} "
                f"% of lags; outside the noise band {100 * sm['time_outside_noise_band_fraction']:.0f} "
                f"% of the time")
        if "xcorr_peak" in sm:
            line += (f"; input cross-correlation peak {sm['xcorr_peak']:+.3f} at lag "
                     f"{sm['xcorr_peak_lag']} samples")
        print(line)
    print(f"  residual acceleration jump at alpha_dot = 0: {ra.equation_error['jump']:.3g} "
          f"rad/s^2, slope {ra.equation_error['slope']:.3g} 1/s")
    print("\nRanking of the candidate effects (model as given):")
    print(res.ranking.table())
    print("\nHistory:")
    print(res.history_table())
    v = res.verdict
    print(f"\nVerdict: {v['headline']}")
    if v["details"]:
        print(f"  {v['details']}")
    print("Final fit: " + ", ".join(f"{k} {x:.2f} %" for k, x in res.final.fit_percent.items()))
    if args.json:
        print(f"wrote {write_json(args.json, res.to_json())}")
    if args.out:
        from workbench.ident.plots import plot_diagnosis

        out = Path(args.out)
        with staged(out, args) as st:
            paths = save_figures(plot_diagnosis(res), st.path, dpi=110)
            name = model_path(out, avoid=getattr(args, "params", None)).name
            pf = res.params_final.save(st.path / name)
            written = [st.final(p) for p in list(paths.values()) + [pf]]
        for p in written:
            print(f"wrote {p}")
    return 0
