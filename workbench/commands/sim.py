"""``workbench reproduce`` and ``workbench sweep``: the paper's experiment on the simulated rig."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.commands.tools import (
    add_force_arg, add_params_arg, check_output_dir, check_output_file, check_outputs_free,
    format_table, load, staged,
    write_json,
)
from workbench.errors import OptionError
from workbench.files import atomic_write_text, save_figure, save_figures
from workbench.status import RunStatus


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="swing-up, GP learning, GP- vs observer-based compensation (Sect. 5-6)",
        description="Run the paper's experiment on the simulated rig: energy-based swing-up "
                    "from hanging rest, GP learning from the observer's estimates, and the "
                    "same trajectory tracked with no, observer-based and GP-based "
                    "compensation. Writes the figures (Figs. 3-7), a comparison table and a "
                    "JSON summary.")
    add_params_arg(p)
    p.add_argument("--seed", type=int, default=0, help="noise and optimiser seed (default 0)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="JSON summary (default OUT/reproduce.json)")
    p.add_argument("--out", metavar="DIR", default="reports/reproduce",
                   help="output directory for figures and table (default reports/reproduce)")
    p.add_argument("--n-train", type=int, default=300, help="GP training points (default 300)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-integration-check", action="store_true",
                   help="skip the finer-step and CVODES accuracy check")
    p.add_argument("--ablation-seeds", type=int, default=1, metavar="N",
                   help="seeds SEED..SEED+N-1 of the training-pipeline ablation (default 1; "
                        "0 skips it)")
    p.add_argument("--realistic-sensors", action="store_true",
                   help="quantised encoder (1.57e-4 rad) and 1e-5 white noise on both "
                        "measurements instead of the parameter set's sensors")
    add_force_arg(p)
    p.set_defaults(func=run_reproduce)

    s = sub.add_parser(
        "sweep",
        help="where does the GP help? friction, noise, s_O, speed, GP size, epsilon, encoder",
        description="One-at-a-time sweep around the parameter set: for each point and seed a "
                    "swing-up, a GP fit and three tracking runs. Writes a figure, a table "
                    "and JSON.")
    add_params_arg(s)
    s.add_argument("--seed", type=int, default=0, help="first noise seed (default 0)")
    s.add_argument("--seeds", type=int, default=3, help="seeds per point (default 3)")
    s.add_argument("--dims", default=None,
                   help="comma-separated dimensions (default all: friction_scale,noise_std,"
                        "s_O,speed,n_train,epsilon,encoder_counts)")
    s.add_argument("--n-train", type=int, default=300, help="nominal GP size (default 300)")
    s.add_argument("--out", metavar="DIR", default="reports/sweep",
                   help="output directory (default reports/sweep)")
    s.add_argument("--json", metavar="FILE", default=None,
                   help="JSON rows (default OUT/sweep.json)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--pipelines", default="paper",
                   help="comma-separated GP training pipelines, a dimension of their own "
                        "(default paper; from paper,delay_aligned,smoothed,smoothed+basis,"
                        "smoothed+basis+blend,greybox,greybox+blend)")
    s.add_argument("--realistic-sensors", action="store_true",
                   help="sweep around the realistic sensors (quantised encoder, 1e-5 "
                        "noise) instead of the parameter set's")
    s.add_argument("--workers", type=int, default=None,
                   help="local Dask cluster of N worker processes (default: in this process)")
    s.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://host:8786")
    add_force_arg(s)
    s.set_defaults(func=run_sweep)


def _percent(value) -> str:
    """A reduction in percent, or why there is none (a tracking run did not complete)."""
    return "n/a (a tracking run did not complete; see the warnings)" if value is None \
        else f"{value:+.1f} %"


def run_reproduce(args: argparse.Namespace) -> int:
    from workbench.studies.experiment import reproduce
    from workbench.studies.plots import plot_all

    from workbench.studies.experiment import DesignFailed, ablation_table, realistic_sensors
    from workbench.studies.results import COMPARED_MODES

    out = check_output_dir(args.out)
    if args.json:
        check_output_file(args.json, args, "--json")
    # refuse before the long run, not only when moving the results into place
    check_outputs_free(out, ["comparison.txt"] + ([] if args.json else ["reproduce.json"]), args)
    prm = load(args)
    if args.realistic_sensors:
        prm = realistic_sensors(prm)
    try:
        res = reproduce(prm, seed=args.seed, n_train=args.n_train,
                        check_integration=not args.no_integration_check,
                        ablation_seeds=args.ablation_seeds)
    except DesignFailed as exc:     # the design fails on the truth plant: a result
        return _write_failed(exc.summary, out, args)
    sm = res.summary
    mx, rms, status = sm.max_tracking_error, sm.rms_tracking_error, sm.status
    rows = [{"compensation": m,
             "max |y - y_d| [mm]": f"{1e3 * mx[m]:.3f}",
             "rms [mm]": f"{1e3 * rms[m]:.3f}",
             "status": status[m]} for m in COMPARED_MODES]
    ga = sm.gp_alternative
    if ga is not None:
        rows.append({"compensation": f"gp ({ga.kernel}, aligned {ga.delay_s:.3g} s)",
                     "max |y - y_d| [mm]": f"{1e3 * ga.max_tracking_error:.3f}",
                     "rms [mm]": f"{1e3 * ga.rms_tracking_error:.3f}",
                     "status": ga.status})
    table = format_table(rows, ["compensation", "max |y - y_d| [mm]", "rms [mm]", "status"])
    sw, g = sm.swingup, sm.gp
    lines = [
        f"Reproduction of Sect. 6 (seed {sm.seed}, params sha256 {sm.params_digest[:16]})",
        table,
        f"GP vs observer, max error: {_percent(sm.reduction_percent)} "
        f"(positive = GP better; the paper reports about +40 %)",
        f"GP vs observer, RMS error: {_percent(sm.reduction_percent_rms)}",
        f"swing-up: hand-over at {sw.time_s} s, max |x| = {sw.max_abs_x:.3f} m "
        f"(rail half-length {sw.rail_half_length:.3f} m), status {sw.status}",
        f"GP ({g.kernel}): n_train = {g.n_train} of {g.n_available} samples, "
        + ", ".join(f"{k} = {v:.4g}" for k, v in g.hyperparameters.items())
        + f"; rmse vs true tau_R = {g.rmse_vs_true:.4g} rad/s^2 "
          f"(true RMS {g.true_rms:.4g}), mean predicted std {g.mean_predicted_std:.4g}",
    ]
    ab = sm.ablation
    if ab is not None:
        rows = ablation_table(ab)
        lines += [f"Training-pipeline ablation, medians [25 %, 75 %] over seeds {ab.seeds} "
                  f"(GP rmse against the true friction over the training inputs):",
                  format_table(rows, list(rows[0]))]
        tg = ab.targets
        if tg:
            lines.append(
                f"best pipeline {ab.best_pipeline}: {tg.best_below_observer_percent:+.1f} % "
                f"below observer-based (target >= 40 %: {'met' if tg.met_below_observer else 'NOT met'}), "
                f"{tg.best_above_oracle_percent:+.1f} % above the oracle (target <= 25 %: "
                f"{'met' if tg.met_near_oracle else 'NOT met'})")
        smo = ab.smoother
        if smo:
            lines.append(f"smoother: tau_R rmse {smo.tau_rmse:.4g} rad/s^2, lag "
                         f"{1e3 * smo.tau_lag_s:.3g} ms (observer estimate: rmse "
                         f"{smo.observer_tau_rmse:.4g} rad/s^2, lag "
                         f"{1e3 * smo.observer_tau_lag_s:.3g} ms); medians over the seeds")
    for w in sm.warnings:
        lines.append(f"warning: {w}")
    data = sm.to_dict()
    with staged(out, args) as st:
        if not args.no_figures:
            figs = save_figures(plot_all(res), st.path)
            data["figures"] = {k: str(st.final(v)) for k, v in figs.items()}
        atomic_write_text(st.path / "comparison.txt", "\n".join(lines) + "\n")
        data["runtime_s"] = res.runtime_s
        jpath = Path(args.json) if args.json else out / "reproduce.json"
        write_json(jpath if args.json else st.path / "reproduce.json", data)
    print("\n".join(lines))
    print(f"runtime {res.runtime_s:.2f} s; wrote {jpath}" + ("" if args.no_figures else f" and figures in {out}/"))
    failed = [m for m in COMPARED_MODES if status[m] != RunStatus.OK]
    if len(failed) == len(COMPARED_MODES):   # nothing to compare: a negative result
        states = ", ".join(f"{m}: {status[m]}" for m in failed)
        print(f"every tracking run failed ({states}); the comparison has no result (exit 1)")
        return 1
    return 0


def _write_failed(sm, out: Path, args) -> int:
    """Write the JSON and the summary of an experiment the truth plant made fail
    (``sm`` a :class:`~workbench.studies.results.FailedSummary`); exit 1."""
    rows = [{"stage": k, "status": v.status, "reason": v.reason,
             "max |y - y_d| [mm]": "" if v.max_tracking_error is None
             else f"{1e3 * v.max_tracking_error:.3f}"} for k, v in sm.stages.items()]
    lines = [f"Reproduction of Sect. 6 (seed {sm.seed}, params sha256 "
             f"{sm.params_digest[:16]}): FAILED at the {sm.failed_stage} stage on the "
             f"truth plant (effects {sorted(sm.truth_effects)})",
             format_table(rows, ["stage", "status", "max |y - y_d| [mm]", "reason"],
                          {"reason": 70}),
             sm.reason]
    with staged(out, args) as st:
        atomic_write_text(st.path / "comparison.txt", "\n".join(lines) + "\n")
        jpath = Path(args.json) if args.json else out / "reproduce.json"
        write_json(jpath if args.json else st.path / "reproduce.json", sm.to_dict())
    print("\n".join(lines))
    print(f"wrote {jpath}; the design fails on this plant: a negative result (exit 1)")
    return 1


def run_sweep(args: argparse.Namespace) -> int:
    from workbench.studies.sweep import DEFAULT_DIMS, sweep

    out = check_output_dir(args.out)
    if args.json:
        check_output_file(args.json, args, "--json")
    check_outputs_free(out, ["sweep.png", "sweep.txt"] + ([] if args.json else ["sweep.json"]),
                       args)
    prm = load(args)
    if args.realistic_sensors:
        from workbench.studies.experiment import realistic_sensors

        prm = realistic_sensors(prm)
    dims = None
    if args.dims:
        names = [d.strip() for d in args.dims.split(",") if d.strip()]
        bad = [d for d in names if d not in DEFAULT_DIMS]
        if bad:
            raise OptionError(f"unknown sweep dimension(s) {bad}; expected from {list(DEFAULT_DIMS)}")
        dims = {d: DEFAULT_DIMS[d] for d in names}
    pipelines = tuple(pl.strip() for pl in args.pipelines.split(",") if pl.strip())
    res = sweep(prm, seed=args.seed, n_seeds=args.seeds, dims=dims, n_train=args.n_train,
                progress=not args.no_progress, pipelines=pipelines, workers=args.workers,
                scheduler=args.scheduler)
    text = res.text()
    with staged(out, args) as st:
        fig = st.final(save_figure(res.plot(), st.path / "sweep.png"))
        atomic_write_text(st.path / "sweep.txt", text + "\n")
        jpath = Path(args.json) if args.json else out / "sweep.json"
        write_json(jpath if args.json else st.path / "sweep.json", res.to_dict())
    print(text)
    print(f"wrote {jpath}, {out / 'sweep.txt'} and {fig}")
    for f in res.failed_tasks:     # finished runs are kept above; the answer is incomplete
        print(f"FAILED {f['stage']} task {f['task']} ({f['runs']} runs): {f['error']}")
    return 1 if res.failed_tasks else 0
