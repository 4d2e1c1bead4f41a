"""Free-swing magnitudes of a hidden joint effect: how much of the swing it leaves, and
how far above the noise the model without it misfits.

For each value of the effect's parameters (by default the quadratic drag of
the effect class's ``magnitudes``, its free-swing ``kind_magnitudes`` and a value below
them): the swing
amplitude from hanging (max of ``|alpha - pi|`` over 2 s windows starting at the times
printed) of a noise-free 30 s free swing from 2.4 rad at 500 Hz, with and without the
effect; then, on seeded ``truth_run("freeswing", seed, ...)`` runs (200/500 Hz, 10-30 s,
at most 5000 samples), the RMS of the alpha residual of the model without the effect
over the noise level (what ``diagnose`` tests against its noise floor,
``NOISE_RATIO``) and what ``diagnose(auto=True, max_steps=2)`` names.

Run: ``python analyses/freeswing_magnitudes.py [--effect joint_quadratic_drag]
[--values '{"c": 0.04}' ...] [--seeds 104100 104101 104102 104103]``; prints a table.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from workbench.files import format_table

WINDOWS_S = (0.0, 1.0, 3.0, 7.0, 28.0)


def amplitudes(effect: str | None, values: dict[str, float], a0: float = 2.4,
               duration: float = 30.0, dt: float = 2e-3) -> list[float]:
    """Swing amplitude [rad] from hanging in 2 s windows starting at :data:`WINDOWS_S`."""
    from workbench.ident.fitting.simulate import synthetic_run
    from workbench.model.params import Parameters

    truth = Parameters.default()
    if effect is not None:
        truth.set_effect(effect, values)
    t = np.arange(int(round(duration / dt))) * dt
    m = synthetic_run(truth, t, np.zeros_like(t), [np.pi - a0, 0.0, 0.0, 0.0], seed=0,
                      noise_alpha=0.0, noise_x=0.0, quant_alpha=0.0, quant_x=0.0)
    d = np.abs(m.alpha - np.pi)
    return [float(d[(t >= s) & (t < s + 2.0)].max()) for s in WINDOWS_S]


def peak_rate(a0: float = 2.4, dt: float = 2e-3) -> float:
    """Largest swing rate [rad/s] of the default rig's free swing from ``a0`` [rad]."""
    from workbench.ident.fitting.simulate import synthetic_run
    from workbench.model.params import Parameters

    t = np.arange(int(round(4.0 / dt))) * dt
    m = synthetic_run(Parameters.default(), t, np.zeros_like(t), [np.pi - a0, 0.0, 0.0, 0.0],
                      seed=0, noise_alpha=0.0, noise_x=0.0, quant_alpha=0.0, quant_x=0.0)
    return float(np.max(np.abs(np.gradient(m.alpha, t))))


def diagnosed(effect: str, values: dict[str, float], seed: int) -> dict:
    """Residual-to-noise ratio of the model without ``effect`` and the verdict."""
    import workbench.studies.truth as truth_mod
    from workbench.ident.search.diagnose import diagnose
    from workbench.ident.search.ranking import fit_base
    from workbench.ident.evidence.residuals import noise_level

    meas, model, _, s = truth_mod.truth_run("freeswing", seed, effect, 0,
                                            rates=(200.0, 500.0), min_s=10.0, max_s=30.0,
                                            max_samples=5000, hidden_values=values)
    base, _, prob = fit_base(meas, model)
    i = prob.channels[prob.channel_names.index("alpha")]
    ratio = float(np.sqrt(np.mean(base.residuals[:, i] ** 2)) / noise_level(meas.alpha))
    v = diagnose(meas, model, auto=True, max_steps=2).verdict
    return {"ratio": ratio, "missing": v["missing"], "unexplained": v["unexplained"],
            "rate_hz": s["rate_hz"], "samples": meas.n}


def main(argv=None) -> int:
    from workbench.model.effects import DEFAULT_LIBRARY

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--effect", default="joint_quadratic_drag")
    ap.add_argument("--values", nargs="+", default=None,
                    help="JSON parameter dicts (default: the hanging and free-swing "
                         "magnitudes of --effect and one value a third of the subtle one)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[104100, 104101, 104102, 104103])
    args = ap.parse_args(argv)
    if args.values is None:
        eff = DEFAULT_LIBRARY.get(args.effect)
        mags = [("hanging clear", eff.test_values(0)),
                ("hanging subtle", eff.test_values(1))]
        own = eff.kind_magnitudes.get("freeswing")
        if own is not None:
            mags += [("freeswing clear", own[0]), ("freeswing subtle", own[1]),
                     ("below", {k: v / 3 for k, v in own[1].items()})]
    else:
        mags = [("given", json.loads(v)) for v in args.values]
    rows = [{"values": "none", "what": "model", **{f"amp {s:g} s": f"{a:.3f}" for s, a in
                                                   zip(WINDOWS_S, amplitudes(None, {}))}}]
    for what, vals in mags:
        amp = amplitudes(args.effect, vals)
        runs = [diagnosed(args.effect, vals, sd) for sd in args.seeds]
        rows.append({"values": json.dumps(vals), "what": what,
                     **{f"amp {s:g} s": f"{a:.3f}" for s, a in zip(WINDOWS_S, amp)},
                     "resid/noise": " ".join(f"{r['ratio']:.3g}" for r in runs),
                     "found": f"{sum(args.effect in r['missing'] for r in runs)} / {len(runs)}",
                     "unexplained": str(sum(bool(r["unexplained"]) for r in runs))})
    cols = ["values", "what"] + [f"amp {s:g} s" for s in WINDOWS_S] + [
        "resid/noise", "found", "unexplained"]
    from workbench.model.params import Parameters

    pl = Parameters.default().plant
    w = peak_rate()
    print(f"free swing from 2.4 rad, {args.effect}; seeds {args.seeds}; peak swing rate "
          f"{w:.3g} rad/s, gravity torque m g a = {pl['m'] * pl['g'] * pl['a']:.3g} N m"
          + "".join(f"; {what}: c alpha_dot^2 = {v['c'] * w ** 2:.3g} N m at the peak rate"
                    for what, v in mags if args.effect == "joint_quadratic_drag"))
    print(format_table(rows, cols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
