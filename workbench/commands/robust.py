"""``workbench robustness`` (and ``workbench montecarlo``): the design against model error."""

from __future__ import annotations

import argparse
import csv
import io
import math
from pathlib import Path

import numpy as np

from workbench.commands.tools import (
    add_force_arg, add_params_arg, check_output_dir, check_output_file, check_outputs_free,
    load, staged, write_json,
)
from workbench.errors import OptionError
from workbench.files import atomic_write_text, save_figure
from workbench.model.params import Parameters


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``robustness`` and ``montecarlo`` to the console script.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommand registry of ``workbench``.
    """
    r = sub.add_parser(
        "robustness",
        help="the design against a truth plant: swing-up, tracking, margins",
        description="Run the nominal design on the truth plant (a parameter file, e.g. the "
                    "one `workbench diagnose` writes) against the nominal plant, and find "
                    "how much dead time, extra lag, dry friction, velocity limit and "
                    "parameter error the loop tolerates (bisection in simulation; dead time "
                    "and lag also from the linearised loop with python-control).")
    add_params_arg(r)
    r.add_argument("--truth", metavar="FILE", default=None,
                   help="TOML parameter file of the truth plant (default: --params)")
    r.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    r.add_argument("--modes", default="none,observer",
                   help="compensation modes, comma-separated (default none,observer)")
    r.add_argument("--margins", default=None,
                   help="comma-separated margins (default: dead time, lag, parameter errors "
                        "and the truth's effects)")
    r.add_argument("--angles", default=None,
                   help="frozen angles of the linearised margins [rad], comma-separated "
                        "(default 0,0.2,0.4,0.6)")
    r.add_argument("--json", metavar="FILE", default=None,
                   help="JSON summary (default OUT/robustness.json)")
    r.add_argument("--out", metavar="DIR", default="reports/robustness",
                   help="output directory (default reports/robustness)")
    r.add_argument("--certify-lag", action="store_true",
                   help="with a truth second-order velocity loop: certify the augmented "
                        "linear family and compare the certified range (slow)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force_arg(r)
    r.set_defaults(func=run_robustness)

    m = sub.add_parser(
        "montecarlo",
        help="closed-loop runs with truth plants drawn from the [uncertainty] table",
        description="Monte Carlo under parameter uncertainty: each run draws a truth plant "
                    "from the parameter file's [uncertainty] table (seeded per run), swings "
                    "up and tracks the paper's trajectory with the nominal controller. "
                    "Prints the swing-up success rate with its confidence interval, the "
                    "distributions of max tracking error and hand-over time and the worst "
                    "runs (re-run one with --run I); writes JSON, a tab-separated table "
                    "of all runs (runs.tsv) and a figure.")
    add_params_arg(m)
    m.add_argument("--runs", type=int, default=200, help="number of runs (default 200)")
    m.add_argument("--seed", type=int, default=0, help="study seed (default 0)")
    m.add_argument("--mode", default="observer", help="compensation: none or observer "
                   "(default observer)")
    m.add_argument("--no-swingup", action="store_true", help="tracking runs only")
    m.add_argument("--chunk", type=int, default=64, help="runs per task (default 64)")
    m.add_argument("--workers", type=int, default=None,
                   help="local Dask cluster of N worker processes (default: in this process)")
    m.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://host:8786")
    m.add_argument("--worst", type=int, default=5, help="worst runs listed (default 5)")
    m.add_argument("--run", type=int, default=None, metavar="I",
                   help="re-run run I of the study alone: print it and write its trajectory "
                        "(OUT/run-I/trajectory.tsv) and figures (same seed and params)")
    m.add_argument("--tolerance", type=float, default=None, metavar="MM",
                   help="a run whose max tracking error exceeds MM millimetres is failed "
                        "(default: --tolerance-factor times the nominal run's)")
    m.add_argument("--tolerance-factor", type=float, default=None, metavar="F",
                   help="a run whose max tracking error exceeds F times the nominal "
                        "run's (the nominal plant, run 0's noise) is failed (default 3)")
    m.add_argument("--dashboard", action="store_true",
                   help="with --workers: serve the Dask dashboard and print its address "
                        "(needs the [dask] extra: bokeh)")
    m.add_argument("--json", metavar="FILE", default=None,
                   help="JSON summary (default OUT/montecarlo.json)")
    m.add_argument("--out", metavar="DIR", default="reports/montecarlo",
                   help="output directory (default reports/montecarlo)")
    m.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force_arg(m)
    m.set_defaults(func=run_montecarlo)


def _floats(text: str, what: str) -> list[float]:
    try:
        out = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise OptionError(f"{what} = {text!r}: expected comma-separated numbers") from None
    if not out or not all(math.isfinite(v) for v in out):
        raise OptionError(f"{what} = {text!r}: expected comma-separated finite numbers")
    return out


def _names(text: str | None) -> list[str] | None:
    """Comma-separated names (None: the default); the library checks them before any run."""
    return None if text is None else [t.strip() for t in text.split(",") if t.strip()]


def _count(value: int, what: str, lo: int) -> int:
    if value < lo:
        raise OptionError(f"{what} = {value}: expected an integer >= {lo}")
    return value


def run_robustness(args: argparse.Namespace) -> int:
    """``workbench robustness``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code (0).
    """
    from workbench.robust.plots import plot_delay_margins
    from workbench.robust.robustness import robustness

    out = check_output_dir(args.out)
    if args.json:
        check_output_file(args.json, args, "--json")
    # refuse before the long run, not only when moving the results into place
    check_outputs_free(out, ["delay_margins.png", "robustness.txt"]
                       + ([] if args.json else ["robustness.json"]), args)
    nom = load(args)
    truth = Parameters.load(args.truth) if args.truth else None
    angles = _floats(args.angles, "--angles") if args.angles else None
    modes, margins = _names(args.modes), _names(args.margins)
    if not modes:
        raise OptionError(f"--modes {args.modes!r}: expected comma-separated names from "
                          "['none', 'observer']")
    if margins == []:
        raise OptionError(f"--margins {args.margins!r}: expected comma-separated margin names "
                          "(or leave the option out for the default set)")
    res = robustness(nom, truth, seed=args.seed, modes=modes, margins=margins, angles=angles,
                     progress=not args.no_progress, certify_lag=args.certify_lag)
    sm = res.summary
    lines = sm.text().splitlines()
    jpath = Path(args.json) if args.json else out / "robustness.json"
    with staged(out, args) as st:
        fig = st.final(save_figure(plot_delay_margins(sm), st.path / "delay_margins.png",
                                   dpi=120))
        atomic_write_text(st.path / "robustness.txt", "\n".join(lines) + "\n")
        write_json(jpath if args.json else st.path / "robustness.json", sm.to_dict())
    print("\n".join(lines))
    print(f"runtime {sm.runtime_s:.1f} s; wrote {jpath}, {out / 'robustness.txt'} and {fig}")
    return 0


def _write_runs_table(path: Path, runs: list[dict]) -> None:
    # tab-separated, not .csv: the output rule never replaces a .csv (a measurement file)
    keys = sorted({k for r in runs for k in r["params"]})
    cols = ["run", "outcome", "failed_because", "tracking_status", "max_tracking_error",
            "rms_tracking_error", "swingup_success", "handover_time_s"]
    buf = io.StringIO()
    w = csv.writer(buf, delimiter="\t", lineterminator="\n")
    w.writerow(cols + keys + ["noise_seed_swingup", "noise_seed_tracking"])
    for r in runs:
        w.writerow([r.get(c) for c in cols] + [r["params"][k] for k in keys] + r["noise_seeds"])
    atomic_write_text(path, buf.getvalue())


def _trajectory_table(sw, tr) -> str:
    """Both runs of a re-run as one tab-separated table (``run`` column: swing-up,
    tracking); SI units, angles in rad."""
    buf = io.StringIO()
    w = csv.writer(buf, delimiter="\t", lineterminator="\n")
    w.writerow(["run", "t_s", "alpha_rad", "alpha_dot_rad_s", "x_m", "x_dot_m_s", "u_m_s",
                "y_m", "y_d_m", "phase"])
    for name, r in (("swingup", sw), ("tracking", tr)):
        ref = r.reference if r.reference is not None else np.full(r.time.size, np.nan)
        for k in range(r.time.size):
            w.writerow([name, f"{r.time[k]:.6g}", *(f"{v:.9g}" for v in r.states[k]),
                        f"{r.inputs[k]:.9g}", f"{r.outputs[k]:.9g}", f"{ref[k]:.9g}",
                        int(r.phase[k])])
    return buf.getvalue()


def _write_rerun(prm, seed: int, args: argparse.Namespace) -> int:
    """``--run I``: re-run run I, print it, write its trajectory, figures and JSON into
    OUT/run-I/, and say whether it passes the study's tolerance."""
    from workbench.robust.montecarlo import TOLERANCE_FACTOR, judge, nominal_tolerance, rerun
    from workbench.robust.plots import plot_errors, plot_swingup, plot_tracking

    i = args.run
    out = check_output_dir(Path(args.out) / f"run-{i}")
    check_outputs_free(out, ["trajectory.tsv", "run.json", "swingup.png", "tracking.png",
                             "errors.png"], args)
    truth, sw, tr = rerun(prm, seed, i, args.mode, swingup=True)
    # the study's tolerance: given, or a factor times its nominal run's error
    t = nominal_tolerance(prm, seed, args.mode,
                          None if args.tolerance is None else 1e-3 * args.tolerance,
                          TOLERANCE_FACTOR if args.tolerance_factor is None
                          else args.tolerance_factor)
    tol = t["max_tracking_error"]
    how = ("given" if args.tolerance is not None else
           f"{t['factor']:g} x the nominal run's" if tol is not None
           else "none (nominal run failed)")
    row = judge({"tracking_status": tr.status, "tracking_message": tr.message,
                 "max_tracking_error": tr.info.get("max_tracking_error"),
                 "swingup_success": bool(sw.ok and sw.info.get("t_switch") is not None),
                 "swingup_message": sw.message}, tol)
    e = tr.info.get("max_tracking_error")
    lines = [f"run {i} of seed {seed}: truth " + ", ".join(
                 f"{k} = {v:.6g}" for k, v in truth.plant.items() if k in ("g", "a", "m", "T1"))
             + "; effects " + str(truth.effects),
             f"swing-up: {sw.status} ({sw.message}), hand-over at {sw.info['t_switch']} s",
             f"tracking: {tr.status} ({tr.message}), max |e| = "
             + ("-" if e is None else f"{1e3 * e:.3f} mm"),
             f"outcome: {row['outcome']}" + (f" ({row['failed_because']})"
                                             if row["failed_because"] else "")
             + ("" if tol is None else f"; tolerance {1e3 * tol:.3f} mm ({how})")]
    summary = {"run": i, "seed": seed, "mode": args.mode, "outcome": row["outcome"],
               "failed_because": row["failed_because"],
               "tolerance_max_tracking_error": tol, "tolerance_source": how,
               "truth_plant": dict(truth.plant), "truth_effects": truth.effects,
               "swingup": {"status": sw.status, "message": sw.message,
                           "handover_time_s": sw.info.get("t_switch"),
                           "max_abs_x": float(np.abs(sw.states[:, 2]).max())},
               "tracking": {"status": tr.status, "message": tr.message,
                            "max_tracking_error": e,
                            "rms_tracking_error": tr.info.get("rms_tracking_error")},
               "noise_seeds": [sw.seed, tr.seed]}
    with staged(out, args) as st:
        atomic_write_text(st.path / "trajectory.tsv", _trajectory_table(sw, tr))
        write_json(st.path / "run.json", summary)
        figs = [save_figure(plot_swingup(sw), st.path / "swingup.png", dpi=120),
                save_figure(plot_tracking({args.mode: tr}, mode=args.mode),
                            st.path / "tracking.png", dpi=120),
                save_figure(plot_errors({args.mode: tr}), st.path / "errors.png", dpi=120)]
        written = [st.final(p) for p in [st.path / "trajectory.tsv", st.path / "run.json"] + figs]
    print("\n".join(lines))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def run_montecarlo(args: argparse.Namespace) -> int:
    """``workbench montecarlo``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    int
        The exit code: 0, or 1 when a task failed (its runs are missing; the others are
        written).
    """
    from workbench.robust.montecarlo import TOLERANCE_FACTOR, montecarlo
    from workbench.robust.plots import plot_montecarlo

    runs = _count(args.runs, "--runs", 1)
    _count(args.chunk, "--chunk", 1)
    _count(args.worst, "--worst", 0)
    if args.workers is not None:
        _count(args.workers, "--workers", 1)
    seed = args.seed      # checked by montecarlo() and rerun() before any run
    for opt, v in (("--tolerance", args.tolerance), ("--tolerance-factor", args.tolerance_factor)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise OptionError(f"{opt} {v!r}: expected a positive number")
    if args.mode not in ("none", "observer"):
        raise OptionError(f"--mode {args.mode!r}: expected 'none' or 'observer' (the GP needs "
                          "training data of its own)")
    if args.run is not None:
        if not 0 <= args.run < runs:
            raise OptionError(f"--run {args.run}: expected a run index 0 <= I < --runs "
                              f"({runs}); give the study's --runs to re-run a later run")
        if args.no_swingup:
            raise OptionError("--run I re-runs the swing-up and the tracking run of run I; "
                              "--no-swingup does not apply (leave it out)")
        prm = load(args)
        if not prm.uncertainty:
            raise OptionError("--run: the parameter set has no [uncertainty] table, so there "
                              "is no study to re-run a run of")
        return _write_rerun(prm, seed, args)
    out = check_output_dir(args.out)
    if args.json:
        check_output_file(args.json, args, "--json")
    check_outputs_free(out, ["runs.tsv", "montecarlo.png"]
                       + ([] if args.json else ["montecarlo.json"]), args)
    prm = load(args)
    res = montecarlo(prm, runs=runs, seed=seed, mode=args.mode,
                     swingup=not args.no_swingup, chunk=args.chunk, workers=args.workers,
                     scheduler=args.scheduler, n_worst=args.worst,
                     progress=not args.no_progress,
                     tolerance=None if args.tolerance is None else 1e-3 * args.tolerance,
                     tolerance_factor=(TOLERANCE_FACTOR if args.tolerance_factor is None
                                       else args.tolerance_factor),
                     dashboard=args.dashboard)
    sm = res.summary
    lines = sm.text().splitlines()
    jpath = Path(args.json) if args.json else out / "montecarlo.json"
    # runs that finished are kept and written even when some tasks failed (exit 1 then)
    with staged(out, args) as st:
        _write_runs_table(st.path / "runs.tsv", res.runs)
        fig = st.final(save_figure(plot_montecarlo(res), st.path / "montecarlo.png", dpi=120))
        write_json(jpath if args.json else st.path / "montecarlo.json", sm.to_dict())
    print("\n".join(lines))
    print(f"wrote {jpath}, {out / 'runs.tsv'} and {fig}")
    return 1 if sm.failed_tasks else 0
