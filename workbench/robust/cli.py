"""``workbench robustness`` (and ``workbench montecarlo``): the design against model error."""

from __future__ import annotations

from pathlib import Path

from workbench.clitools import add_params_arg, format_table, load, write_json


def register(sub) -> None:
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
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=run_robustness)


def _floats(text: str, what: str) -> list[float]:
    from workbench.errors import OptionError

    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise OptionError(f"{what} = {text!r}: expected comma-separated numbers") from None


def _names(text: str | None):
    return None if text is None else [t.strip() for t in text.split(",") if t.strip()]


def robustness_lines(sm: dict) -> list[str]:
    """The plain-text summary of a robustness result."""
    lines = ["Robustness of the design to the truth plant (seed %d)" % sm["seed"]]
    sw = sm["swingup"]
    rows = [{"plant": k, "swing-up": "ok" if v["success"] else v["status"],
             "hand-over [s]": "-" if v["handover_time_s"] is None else f"{v['handover_time_s']:.3f}",
             "max |x| [m]": f"{v['max_abs_x']:.3f}"} for k, v in sw.items()]
    lines.append(format_table(rows, ["plant", "swing-up", "hand-over [s]", "max |x| [m]"]))
    rows = []
    for plant_, by_mode in sm["tracking"].items():
        for m, v in by_mode.items():
            rows.append({"plant": plant_, "compensation": m, "status": v["status"],
                         "max |e| [mm]": f"{1e3 * v['max_tracking_error']:.3f}",
                         "rms [mm]": f"{1e3 * v['rms_tracking_error']:.3f}"})
    lines.append(format_table(rows, ["plant", "compensation", "status", "max |e| [mm]",
                                     "rms [mm]"]))
    rows = []
    for k, by_mode in sm["margins"].items():
        for m, v in by_mode.items():
            tol = v.get("tolerated")
            rows.append({"margin": k, "compensation": m,
                         "tolerated": "-" if tol is None else
                         f"{'>= ' if v.get('bounded') else ''}{tol:.4g} {v.get('unit', '')}",
                         "truth": "" if "truth_value" not in v else
                         f"{v['truth_value']:.4g} ({'inside' if v['truth_inside'] else 'OUTSIDE'})",
                         "fails by": v.get("failure") or ""})
    lines.append(format_table(rows, ["margin", "compensation", "tolerated", "truth", "fails by"],
                              {"fails by": 60}))
    dm = sm["delay_margin_s"]
    lines.append("delay margin [ms]: simulated " + ", ".join(
        f"{m} {1e3 * v:.3g}" for m, v in dm["simulated"].items() if v is not None)
        + "; linearised state feedback min " + f"{1e3 * dm['linearised_state_feedback']['min']:.3g}"
        + "; linearised observer based min " + ", ".join(
            f"{m} {1e3 * t['min']:.3g}" for m, t in dm["linearised_observer_based"].items()))
    lines.extend(sm["agreement"])
    return lines


def run_robustness(args) -> int:
    from workbench.model.params import Parameters, atomic_write_text
    from workbench.robust.plots import plot_delay_margins
    from workbench.robust.robustness import robustness

    nom = load(args)
    truth = Parameters.load(args.truth) if args.truth else None
    angles = _floats(args.angles, "--angles") if args.angles else None
    res = robustness(nom, truth, seed=args.seed, modes=_names(args.modes),
                     margins=_names(args.margins), angles=angles,
                     progress=not args.no_progress)
    sm = res.summary
    out = Path(args.out)
    lines = robustness_lines(sm)
    fig = plot_delay_margins(sm)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "delay_margins.png", dpi=120)
    atomic_write_text(out / "robustness.txt", "\n".join(lines) + "\n")
    jpath = Path(args.json) if args.json else out / "robustness.json"
    write_json(jpath, sm)
    print("\n".join(lines))
    print(f"runtime {sm['runtime_s']:.1f} s; wrote {jpath}, {out / 'robustness.txt'} and "
          f"{out / 'delay_margins.png'}")
    return 0
