"""The model-versus-measurement commands.

``workbench simulate``: a run of the rig in a parameter file (the calibration's truth
runs), written as a measurement file. ``workbench compare``: a model against a measured
run, the residual tests and where it fails, without ranking. ``workbench diagnose``:
what is missing, add it, refit.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from workbench.commands.forked import ForkedCall
from workbench.commands.tools import (
    add_force_arg, add_params_arg, check_output_dir, check_output_file, check_outputs_free, load,
    staged, write_json,
)
from workbench.files import save_figure, save_figures
from workbench.errors import OptionError

if TYPE_CHECKING:      # annotations only
    from workbench.ident.evidence.check import ModelCheck


#: Largest --horizon k [samples]; k is also at most the run's length (a window longer than
#: the run is the simulation horizon).
MAX_HORIZON = 10 ** 7
#: Figures written into --out (workbench.ident.plots.plot_diagnosis).
FIGURES = ("compare", "residuals_initial", "residuals_final", "ranking", "history")


#: Files written into compare's --out (workbench.ident.plots.plot_check, the series CSV).
COMPARE_FIGURES = ("compare", "residuals")
COMPARE_SERIES = "series.csv"
#: --kind of simulate: the truth runs of workbench.studies.truth (balancing: --compensation)
SIM_KINDS = ("hanging", "freeswing", "balancing")
DATA_HELP = ("measured run: CSV with header t,u,x,alpha (s, m/s, m, rad) or MATLAB .mat "
             "with --columns")


def _add_data_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", metavar="DATA", help=DATA_HELP)
    add_params_arg(p)
    p.add_argument("--columns", metavar="MAP", default=None,
                   help="column map, e.g. t=Theta1.time,alpha=Theta1.signals.values "
                        "(':deg' converts degrees; a missing u or x means a free swing)")
    p.add_argument("--time-range", metavar="A:B", default=None, help="use A <= t <= B [s]")
    p.add_argument("--resample", metavar="DT", type=float, default=None,
                   help="interpolate a non-uniform time axis onto a grid of step DT [s]")


def register(sub: argparse._SubParsersAction) -> None:
    _register_simulate(sub)
    _register_compare(sub)
    p = sub.add_parser(
        "diagnose",
        help="compare the model with a measured run, rank the missing physical effects, "
             "add them and refit",
        description="Compare the model with measurements (fit percent as MATLAB compare), "
                    "show where it fails (residual tests), rank the candidate physical "
                    "effects by how much of the misfit each explains (BIC), add effects and "
                    "refit (--add, --auto).")
    _add_data_args(p)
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
    p.add_argument("--trim", choices=("auto", "off"), default="auto",
                   help="auto (default): cut a leading or trailing stretch that no model "
                        "fits (a hand release, a kick, a clamp) and say where; off: use the "
                        "whole run")
    p.add_argument("--json", metavar="FILE", default=None, help="write the JSON report")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write figures and the improved parameter file here (model.toml, or "
                        "model-1.toml, ... if that exists: nothing is overwritten)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force_arg(p)
    p.set_defaults(func=run)


def _register_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a run of the rig in a parameter file (every effect in it) and "
             "write it as a measurement file",
        description="Simulate one run of the rig described by --params: every effect of "
                    "the file and its values, the sensors of its [sim] table unless given "
                    "here (white noise, then quantisation), the sample rate, duration, "
                    "excitation and seed below. The same simulation as the calibration's "
                    "truth runs (workbench.studies.truth): put an effect in the file, leave "
                    "it out of the model you compare, and watch diagnose find it. Writes "
                    "t,u,x,alpha (s, m/s, m, rad) to --out (.csv, or .mat with those "
                    "variables); an existing file is never replaced.")
    add_params_arg(p)
    p.add_argument("--kind", choices=SIM_KINDS, required=True,
                   help="hanging: open loop under a rich velocity command; freeswing: a "
                        "free swing, carriage at rest; balancing: upright under the "
                        "workbench's controller and observer, with sideways moves")
    p.add_argument("--out", metavar="FILE", required=True,
                   help="the run to write: FILE.csv or FILE.mat (never replaced)")
    p.add_argument("--seed", type=int, default=0,
                   help="seeds the input, the start and the noise (default 0; printed)")
    p.add_argument("--rate", metavar="HZ", type=float, default=None,
                   help="sample rate [Hz] (default 1 / design.sample_time of the file)")
    p.add_argument("--duration", metavar="S", type=float, default=30.0,
                   help="length of the run [s] (default 30)")
    p.add_argument("--counts", metavar="N", type=int, default=None,
                   help="angle encoder counts per revolution: alpha quantised to 2 pi / N "
                        "(default: [sim] quant_alpha of the file)")
    p.add_argument("--quant-x", metavar="M", type=float, default=None,
                   help="position quantisation step [m] (default: [sim] quant_x; 0: off)")
    p.add_argument("--noise-alpha", metavar="RAD", type=float, default=None,
                   help="white noise std on alpha [rad] (default: [sim] noise_std_alpha)")
    p.add_argument("--noise-x", metavar="M", type=float, default=None,
                   help="white noise std on x [m] (default: [sim] noise_std_x)")
    p.add_argument("--input", choices=("multisine", "prbs"), default="multisine",
                   help="hanging: the velocity command (default multisine, 0.2..4 Hz)")
    p.add_argument("--amplitude", metavar="A", type=float, default=None,
                   help="hanging: peak velocity command [m/s] (default 0.3); balancing: "
                        "amplitude of the sideways moves [m] (default drawn from the seed, "
                        "0.1..0.3 m)")
    p.add_argument("--alpha0", metavar="RAD", type=float, default=None,
                   help="hanging, freeswing: start angle from hanging [rad] (default drawn "
                        "from the seed: 0..0.3 hanging, 1.6..2.4 free swing)")
    p.add_argument("--compensation", choices=("none", "observer"), default="none",
                   help="balancing: the controller's disturbance compensation (default none)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write the run's record (seed, sensors, excitation, the rig)")
    add_force_arg(p)
    p.set_defaults(func=run_simulate)


def _register_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare the model with a measured run: fit per output, residual tests, where "
             "it fails (no ranking)",
        description="Simulate the model with the measured input (initial state estimated, "
                    "as MATLAB compare) and print the fit per output (fit percent = "
                    "100 (1 - ||y - yhat|| / ||y - mean(y)||), NRMSE), the residual tests "
                    "(whiteness and input cross-correlation with 99 % bands, as MATLAB "
                    "resid) and where the model fails (time windows outside the noise "
                    "band, the variables the binned residual depends on, the equation "
                    "error). Nothing is ranked, added or refitted: diagnose does that. "
                    "--out writes compare.png, residuals.png and series.csv (measured, "
                    "model and residual series).")
    _add_data_args(p)
    p.add_argument("--horizon", default="auto",
                   help="'auto' (default), 'simulation' or an integer k (k-step prediction)")
    p.add_argument("--json", metavar="FILE", default=None, help="write the JSON report")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write compare.png, residuals.png and series.csv here (an existing "
                        "series.csv is never replaced: choose a new folder)")
    add_force_arg(p)
    p.set_defaults(func=run_compare)


def run_simulate(args: argparse.Namespace) -> int:
    from workbench.ident.data.export import measurement_columns, write_series
    from workbench.studies.truth import rig_run

    out = check_output_file(args.out, args, "--out")
    if out.suffix.lower() not in (".csv", ".mat"):
        raise OptionError(f"--out {args.out!r}; expected a file name ending in .csv or .mat")
    if args.json:
        check_output_file(args.json, args, "--json")
    # the ranges of the numbers are checked before any work (workbench.commands.options)
    params = load(args)
    sim = {}
    if args.counts is not None:
        sim["quant_alpha"] = 2 * math.pi / args.counts
    for key, v in (("quant_x", args.quant_x), ("noise_std_alpha", args.noise_alpha),
                   ("noise_std_x", args.noise_x)):
        if v is not None:
            sim[key] = v
    truth = params.replace(**sim) if sim else params
    rate = args.rate if args.rate is not None else 1.0 / truth.design["sample_time"]
    kind = args.kind if args.kind != "balancing" else f"upright_{args.compensation}"
    meas, info = rig_run(truth, kind, seed=args.seed, rate_hz=rate, duration_s=args.duration,
                         excitation=args.input if kind == "hanging" else None,
                         amplitude=args.amplitude, alpha0=args.alpha0)
    src = params.path or "the built-in set"
    effects = "; ".join(f"{e} ({', '.join(f'{k} = {v:g}' for k, v in vals.items())})"
                        for e, vals in info["effects"].items()) or "none"
    print(f"Simulated a {args.kind} run of the rig in {src}, seed {info['seed']}")
    print(f"  effects: {effects}")
    print(f"  {meas.n} samples at {info['rate_hz']:g} Hz (dt {meas.dt:.6g} s), "
          f"t = {meas.time[0]:.6g}..{meas.time[-1]:.6g} s")
    if kind == "hanging":
        print(f"  excitation: {info['input']} velocity command, peak "
              f"{info['amplitude_m_per_s']:g} m/s; start {info['alpha0_from_hanging']:.4g} "
              f"rad from hanging")
    elif kind == "freeswing":
        print(f"  free swing from {info['alpha0_from_hanging']:.4g} rad from hanging, "
              f"carriage at rest (u = 0, x = 0 in the file)")
    else:
        print(f"  balancing, compensation {info['compensation']}: sideways moves of "
              f"{info['amplitude_m']:.4g} m at speed {info['speed']:.3g} (the paper's task)")
    enc = (f"{info['counts']} counts/rev (step {info['quant_alpha']:.4g} rad)"
           if info["counts"] else "not quantised")
    print(f"  sensors: alpha encoder {enc}, white noise {info['noise_alpha']:.4g} rad; "
          f"x step {info['quant_x']:.4g} m, white noise {info['noise_x']:.4g} m")
    write_series(out, measurement_columns(meas))
    print(f"wrote {out} (t,u,x,alpha: s, m/s, m, rad)")
    if args.json:
        rec = {**info, "file": str(out), "params": params.path,
               "rig": truth.replace(sample_time=1.0 / info["rate_hz"]).to_mapping()}
        print(f"wrote {write_json(args.json, rec)}")
    return 0


def run_compare(args: argparse.Namespace) -> int:
    from workbench.ident.evidence.check import check_model
    from workbench.ident.data.export import write_series
    from workbench.ident.data.measurements import load_measurement

    if args.json:
        check_output_file(args.json, args, "--json")
    if args.out:
        check_output_dir(args.out)
        check_outputs_free(args.out, [f"{n}.png" for n in COMPARE_FIGURES] + [COMPARE_SERIES],
                           args)
    # the figures are drawn in a child that imports matplotlib while this process reads
    # and fits, and draws while this one writes the series (workbench.commands.forked)
    with (ForkedCall("workbench.ident.plots", prepare=warm_up_figures) if args.out
          else contextlib.nullcontext()) as fc:
        params = load(args)
        meas = load_measurement(args.data, columns=args.columns, time_range=args.time_range,
                                resample=args.resample)
        chk = check_model(meas, params, horizon=_horizon(args.horizon))
        print(chk.text())
        if args.json:
            print(f"wrote {write_json(args.json, chk.to_dict())}")
        if args.out:
            out = Path(args.out)
            with staged(out, args) as st:
                try:
                    fc.submit(compare_figures, chk, st.path)
                    series = write_series(st.path / COMPARE_SERIES, chk.series())
                    written = [st.final(p) for p in fc.result() + [series]]
                except BaseException:
                    # the child ends before the staging folder is removed: it must not
                    # write into (and so make again) a folder already cleaned up
                    fc.close()
                    raise
            for p in written:
                print(f"wrote {p}")
    return 0


def warm_up_figures() -> None:
    """Draw a throw-away figure to memory: matplotlib's first drawing loads the fonts and
    fills its caches, which the child of ``compare --out`` does while the fit runs."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1.5), layout="constrained")
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0], label="a")
    ax.set_title("t", fontsize=10)
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    fig.savefig(io.BytesIO(), format="png", dpi=50)


def compare_figures(chk: "ModelCheck", folder: Path) -> list[Path]:
    """Draw compare's figures of ``chk`` and save them in ``folder``; the paths written.
    The figures lay themselves out (constrained): no second drawing to trim them."""
    from workbench.ident.plots import plot_check

    return [save_figure(fig, Path(folder) / f"{name}.png", dpi=110, bbox_inches=None)
            for name, fig in plot_check(chk).items()]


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
    from workbench.ident.search.diagnose import DiagnoseIncomplete, diagnose
    from workbench.ident.data.measurements import load_measurement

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
                       memory_gb=args.memory_gb, n_jobs=args.jobs, trim=args.trim)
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
    print(res.text())
    if args.json:
        print(f"wrote {write_json(args.json, res.to_dict())}")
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
