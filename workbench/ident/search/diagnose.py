"""The whole loop: compare, see where the model fails, rank the missing effects, add
them and refit, until nothing significant is left.

:func:`diagnose` is what ``workbench diagnose`` runs; its :class:`DiagnoseResult`
holds every number of the JSON report (:meth:`DiagnoseResult.to_dict`) and the
objects the plot functions of :mod:`workbench.ident.plots` draw.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import time
from dataclasses import dataclass, field

import numpy as np

from workbench.errors import InputTypeError, OptionError, SolverError
from workbench.files import format_table
from workbench.ident.search.acceptance import (ACCEPTANCE, NOISE_RATIO, Trial,
                                               ci_excludes, ci_excludes_null, judge,
                                               resolution_why)
from workbench.ident.evidence.confirm import HELDOUT_ALPHA, confirm, heldout_error, split
from workbench.ident.evidence.energy import energy_test
from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.modelfile import model_table, sensors_line, with_measured_sensors
from workbench.ident.fitting.fitpool import fit_threads
from workbench.ident.data.noise import quantisation_step
from workbench.ident.fitting.problem import FitProblem, FitResult, Horizon
from workbench.ident.search.ranking import (MAX_REWEIGHT, MIN_IMPROVEMENT, SCORE_THRESHOLD,
                                     Candidate, Ranking, fit_base, free_name,
                                     friction_partners, is_parameter, ml_weights, rank_effects, score_against,
                                     weights_settled)
from workbench.ident.fitting.profile import needs_profile, profile_interval
from workbench.ident.search.refit import refit as refit_fn
from workbench.ident.search.stretch import free_run
from workbench.ident.evidence.residuals import ResidualAnalysis, residual_analysis
from workbench.ident.data.size import fit_to_budget, memory_budget
from workbench.model.params import Parameters
from workbench.validate import is_integer
from workbench.protocol import ResultProtocol
from workbench.parallel import one_blas_thread


@dataclass
class DiagnoseResult(ResultProtocol):
    """Everything the loop found.

    Attributes
    ----------
    measurement : Measurement
    params_initial, params_final : Parameters
        The model handed in and the improved one (save with ``params_final.save``); its
        ``[sim]`` holds the sensors of the run
        (:func:`~workbench.ident.fitting.modelfile.with_measured_sensors`).
    initial : FitResult
        The model as given (only the initial state estimated).
    initial_residuals, final_residuals : ResidualAnalysis
    ranking : Ranking
        The ranking of the model as given (after freeing ``refit``).
    rankings : list of Ranking
        One per step of the loop (the last one says what is left).
    iterations : list of dict
        ``step``, ``added``, ``fit_percent``, ``heldout_error`` (mean weighted squared
        error on the held-out blocks), ``parameters``, ``score``; for a tested effect
        also ``candidate``, ``accepted``, ``heldout`` (before, after, p-value),
        ``ci_excludes_null``, ``kept`` (``"refit"`` or ``"start"``), ``converged``,
        ``why_not`` and ``notes`` (see :class:`~workbench.ident.search.refit.RefitResult`);
        ``candidates``: per ranked candidate its held-out error before and after. With
        ``refit``, step 1 is the refit (``refit``: the names), with
        ``beyond_resolution`` (on a k-step-prediction run: the refit's held-out error
        beyond the encoders' resolution against the values as given, see
        :func:`~workbench.ident.evidence.confirm.confirm`; else None) and ``warning``.
    verdict : dict
        ``missing``, ``significant``, ``reason``; ``refit_warning``: why a requested
        refit's values do not hold (its error beyond the resolution rose), or None.
    final : FitResult
    """

    measurement: Measurement
    params_initial: Parameters
    params_final: Parameters
    horizon: dict
    initial: FitResult
    initial_residuals: ResidualAnalysis
    ranking: Ranking
    rankings: list[Ranking]
    iterations: list[dict]
    verdict: dict
    final: FitResult
    final_residuals: ResidualAnalysis
    settings: dict = field(default_factory=dict)
    timing_s: float = 0.0
    problems: dict = field(default_factory=dict, repr=False)
    final_intervals: dict = field(default_factory=dict)

    def final_parameters(self) -> dict[str, dict]:
        """The final model's estimated values (the initial state left out).

        Returns
        -------
        dict of str to dict
            Per quantity: ``value``, ``stderr``, ``ci95`` (the 95 % interval: the profile
            likelihood's for the parameters :func:`~workbench.ident.fitting.profile.needs_profile`
            names, else Wald; None when the final fit did not converge), ``interval``
            (``"wald"``, ``"profile likelihood"`` or ``"none: the fit did not
            converge"``), ``bounded`` (both ends limited by the data) and ``converged``.
        """
        out = {}
        for k, v in self.final.parameters().items():
            if k.startswith("x0."):
                continue
            d = {**v, "interval": "wald", "bounded": [True, True],
                 "converged": bool(self.final.success)}
            if k in self.final_intervals:
                pi = self.final_intervals[k]
                d.update(ci95=list(pi["ci95"]), interval=pi["method"], bounded=pi["bounded"])
            if not self.final.success:
                d.update(ci95=None, interval="none: the fit did not converge")
            out[k] = d
        return out

    def text(self) -> str:
        """What ``workbench diagnose`` prints after the run, the model and the horizon:
        the initial fit and where it fails, the ranking, the history, the verdict and the
        final model."""
        meas = self.measurement
        init = self.initial.fit_percent
        lines = ["Initial fit: " + ", ".join(f"{k} {v:.2f} %" for k, v in init.items())
                 + ("" if meas.excited()["x"] else
                    "   (x is not excited: the carriage does not move)")]
        ra = self.initial_residuals
        lines.append("Where it fails (model as given):")
        for nm, sm in ra.summary.items():
            line = (f"  {nm}: residual RMS {sm['rms']:.3g} (noise {sm['noise_std']:.3g}); "
                    f"autocorrelation outside the 99 % band at "
                    f"{100 * sm['autocorr_outside_fraction']:.0f} % of lags; outside the noise "
                    f"band {100 * sm['time_outside_noise_band_fraction']:.0f} % of the time")
            if "xcorr_peak" in sm:
                line += (f"; input cross-correlation peak {sm['xcorr_peak']:+.3f} at lag "
                         f"{sm['xcorr_peak_lag']} samples")
            lines.append(line)
        lines += [f"  residual acceleration jump at alpha_dot = 0: "
                  f"{ra.equation_error['jump']:.3g} rad/s^2, slope "
                  f"{ra.equation_error['slope']:.3g} 1/s",
                  "\nRanking of the candidate effects (model as given):",
                  self.ranking.table(),
                  "\nHistory:",
                  self.history_table()]
        v = self.verdict
        lines.append(f"\nVerdict: {v['headline']}")
        if v["details"]:
            lines.append(f"  {v['details']}")
        lines += ["Final fit: " + ", ".join(f"{k} {x:.2f} %"
                                            for k, x in self.final.fit_percent.items()),
                  f"\nFinal model: effects {list(self.params_final.effects) or 'none'}",
                  model_table(self.params_final, self.final, self.final_parameters()),
                  sensors_line(self.params_final) + " (measured on this run)"]
        return "\n".join(lines)

    def plot(self, ax=None):
        """Fit per output and the held-out error along the loop's steps
        (:func:`workbench.ident.plots.plot_history`; every figure of the result:
        :func:`~workbench.ident.plots.plot_diagnosis`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.ident.plots import plot_history

        return plot_history(self, ax=ax)

    def to_dict(self) -> dict:
        """The JSON report (plain types; non-finite numbers become null on writing)."""
        exc = self.measurement.excited()
        not_exc = [nm for nm in ("alpha", "x") if not exc[nm]]
        note = ("x is not excited (the carriage does not move): only alpha is fitted"
                if "x" in not_exc else "")
        return {
            "measurement": self.measurement.summary(),
            "horizon": self.horizon,
            "model": {"effects": list(self.params_initial.effects),
                      "digest": self.params_initial.digest()},
            "initial": {"fit_percent": dict(self.initial.fit_percent),
                        "nrmse": dict(self.initial.nrmse),
                        "nrmse_convention": "||y - yhat|| / ||y - mean(y)|| (0 is perfect)",
                        "not_excited": not_exc, "note": note,
                        "x0": self.initial.x0[:4].tolist(),
                        "residuals": self.initial_residuals.to_dict()},
            "ranking": self.ranking.to_list(),
            "ranking_conclusion": self.ranking.reason,
            "iterations": self.iterations,
            "verdict": self.verdict,
            "final": {"fit_percent": dict(self.final.fit_percent),
                      "nrmse": dict(self.final.nrmse),
                      "effects": list(self.params_final.effects),
                      "parameters": self.final_parameters(),
                      "converged": bool(self.final.success),
                      "effect_values": self.params_final.effects,
                      "sim": dict(self.params_final.sim),
                      "digest": self.params_final.digest(),
                      "plant": {k: self.params_final.plant[k] for k in ("g", "a", "m", "T1")},
                      "remaining": self.rankings[-1].to_list()[:5],
                      "residuals": self.final_residuals.to_dict()},
            "settings": self.settings,
            "timing_s": self.timing_s,
        }

    @staticmethod
    def _heldout_final(it: dict) -> float:
        """A step's held-out error in the final channel weights (the one set every
        column of the history uses; the decision itself used the weights of its time)."""
        return float(it.get("heldout_error_final_weights", it["heldout_error"]))

    def history_table(self) -> str:
        """Step, effect tested, accepted or not, the held-out error (the metric that
        decides) and the fit per output: the error falling step by step."""
        rows = []
        for it in self.iterations:
            if it.get("candidate"):
                label = it["candidate"] + ("" if it["accepted"] else
                                           " (added on request)" if it.get("forced")
                                           else " (rejected)")
            else:
                label = ("refit " + ",".join(it["refit"]) if it.get("refit")
                         else "(model as given)")
            rows.append({"step": it["step"], "effect": label,
                         "held-out err": f"{self._heldout_final(it):.4g}",
                         **{f"fit {k} %": f"{v:.2f}" for k, v in it["fit_percent"].items()},
                         "score": "" if it["score"] is None else f"{it['score']:.1f}",
                         "p held-out": f"{it['heldout']['p_value']:.2g}" if "heldout" in it
                         else ""})
        energy = any((it.get("heldout") or {}).get("energy", {}).get("applies")
                     for it in self.iterations)
        for r, it in zip(rows, self.iterations):
            en = (it.get("heldout") or {}).get("energy")
            if energy:
                r["p energy"] = f"{en['p_value']:.2g}" if en and en.get("applies") else ""
        cols = ["step", "effect", "held-out err"] + \
            [f"fit {k} %" for k in self.iterations[0]["fit_percent"]] + ["score", "p held-out"] \
            + (["p energy"] if energy else [])
        notes = [f"step {it['step']}: {n}" for it in self.iterations for n in it.get("notes", [])
                 if it.get("accepted")]
        notes += [f"step {it['step']}: confirmed by the energy balance of "
                  f"{it['heldout']['energy']['half_cycles']} half cycles (one-sided p = "
                  f"{it['heldout']['energy']['p_value']:.2g}); the held-out blocks alone "
                  f"gave p = {it['heldout']['p_value']:.2g}"
                  for it in self.iterations if it.get("accepted")
                  and (it.get("heldout") or {}).get("energy_confirms")
                  and not it["heldout"]["fell"]]
        notes += [f"step {it['step']}: channel weights re-estimated for the accepted model; "
                  f"every held-out error above is in the final weights"
                  for it in self.iterations if it.get("reweighted")]
        notes += [f"after the loop: {r['why']}" for r in self.verdict.get("pruned", [])
                  if r["removed"]]
        return format_table(rows, cols) + "".join("\n" + n for n in notes)


def _param_dict(fit: FitResult, prefix_effect: str | None, freed) -> dict:
    out = {}
    for k, v in fit.parameters().items():
        if k.startswith("x0."):
            continue
        if prefix_effect and k.startswith(prefix_effect + ".") or k in freed:
            out[k] = v
    return out


#: a candidate rejected only by the held-out test that removes at least this share of the
#: residual variance on the training blocks is named in an "unexplained" verdict: the run
#: was too short to decide (wording only; no decision depends on it)
NEAR_MISS_SHARE = 0.5
#: significant candidates tested per step, best first, before the loop stops
MAX_TRIES = 3
#: a final residual above this many times its noise level, and not white or correlated
#: with the input, is a misfit the library does not explain
UNEXPLAINED_RATIO = 1.5
#: ... and outside its noise band over at least this fraction of the run (a transient
#: of the initial-state estimate alone is not a missing effect)
UNEXPLAINED_BAND_FRACTION = 0.05
#: library effects confirmed on held-out data are named only when together they explain
#: at least this share of the worst channel's misfit beyond the noise, or the rest is
#: noise; below it they only come closest (an effect outside the library, issue 26)
NAME_SHARE = 0.5


def _ratio(rms: float, noise: float) -> float:
    """``rms / noise`` as a float that never overflows (the noise level is never 0:
    :func:`workbench.ident.data.noise.noise_level`; a corrupt 0 reads as infinite)."""
    rms, noise = float(rms), float(noise)
    if noise > 0 and np.isfinite(noise):
        with np.errstate(over="ignore"):
            return float(np.float64(rms) / np.float64(noise))
    return float("inf") if rms > 0 else 1.0


class DiagnoseIncomplete(SolverError):
    """A stage after the ranking failed; ``partial`` holds every ranking and step made
    (the JSON a caller writes so that the work is never lost) and ``cause`` the error."""

    def __init__(self, message: str, partial: dict, cause: BaseException) -> None:
        super().__init__(message)
        self.partial = partial
        self.cause = cause


def unexplained_misfit(initial: ResidualAnalysis, final: ResidualAnalysis) -> dict:
    """Whether the final residual is a misfit rather than noise, and where it is.

    A channel's residual is a misfit when its RMS is above :data:`UNEXPLAINED_RATIO`
    times the channel's noise level, it leaves its noise band over at least
    :data:`UNEXPLAINED_BAND_FRACTION` of the run, and it is not white (more than 5 % of
    the autocorrelation lags outside the 99 % band) or correlated with the input.

    Returns
    -------
    dict
        ``unexplained`` (bool), ``channel`` (the worst channel), ``ratio`` (its RMS over
        its noise), ``explained`` (fraction of the worst channel's misfit variance beyond
        the noise that the final model removed compared with the initial one, in [0, 1]),
        ``why`` and ``where`` (sentences: the tests that fail; the first time windows
        outside the noise band and the variables the binned residual depends on).
    """
    summ = final.summary
    ratio = {nm: _ratio(sm["rms"], sm["noise_std"]) for nm, sm in summ.items()}
    worst = max(ratio, key=ratio.get)
    bad = {nm: ratio[nm] > UNEXPLAINED_RATIO
           and summ[nm]["time_outside_noise_band_fraction"] >= UNEXPLAINED_BAND_FRACTION
           and (not summ[nm]["white"] or bool(summ[nm].get("xcorr_significant")))
           for nm in summ}
    sm = summ[worst]
    why = [f"RMS {ratio[worst]:.3g} x the noise",
           f"{100 * sm['autocorr_outside_fraction']:.0f} % of the autocorrelation lags "
           f"outside the 99 % band"]
    if sm.get("xcorr_significant"):
        why.append(f"correlated with the input (peak {sm['xcorr_peak']:.2f} at lag "
                   f"{sm['xcorr_peak_lag_s'] * 1e3:.0f} ms)")
    r0 = initial.summary.get(worst, sm)
    with np.errstate(over="ignore", invalid="ignore"):
        ex0 = max(np.float64(_ratio(r0["rms"], r0["noise_std"])) ** 2 - 1.0, 0.0)
        exf = max(np.float64(ratio[worst]) ** 2 - 1.0, 0.0)
        explained = (float(np.clip(1.0 - exf / ex0, 0.0, 1.0))
                     if ex0 > 0 and np.isfinite(ex0) else 0.0)
    wins = final.windows.get(worst, [])[:3]
    where = [f"{100 * sm['time_outside_noise_band_fraction']:.0f} % of the run outside "
             f"the noise band"
             + (" (first: " + ", ".join(f"{a:.2f}..{b:.2f} s" for a, b, *_ in wins) + ")"
                if wins else "")]
    dep = []
    for var, per in final.binned.items():
        b = per.get(worst) if isinstance(per, dict) else None
        if not b or not b.get("mean"):
            continue
        off = np.mean([(lo > 0) or (hi < 0) for lo, hi in zip(b["lo"], b["hi"])])
        if off >= 0.3:
            dep.append((float(off), var))
    if dep:
        where.append("the binned residual depends on " + ", ".join(
            f"{v} ({100 * f:.0f} % of bins off zero)" for f, v in sorted(dep, reverse=True)))
    return {"unexplained": bool(any(bad.values())), "channel": worst,
            "ratio": float(ratio[worst]), "explained": explained,
            "why": ", ".join(why), "where": "; ".join(where),
            "channels": {nm: bool(v) for nm, v in bad.items()}}


def _share(explained: float) -> tuple[str, str]:
    """The explained and remaining shares in words, precise enough that neither reads 0 %
    or 100 % unless it is (99.5 % explained is not "100 %, 0 % remains")."""
    rest = 1.0 - explained
    small = min(explained, rest)
    if small <= 0:
        return f"{100 * explained:.0f} %", f"{100 * rest:.0f} %"
    dec = max(0, int(np.ceil(-np.log10(100 * small) - 1e-9))) if 100 * small < 1 else 0
    return f"{100 * explained:.{dec}f} %", f"{100 * rest:.{dec}f} %"


def _refit_warning(fit: FitResult, names: Sequence[str], br: dict, alpha: float) -> str:
    """Why the values of a requested refit do not hold: the resolution test of
    :func:`~workbench.ident.evidence.confirm.confirm` rose (``br``) against the values as given."""
    vals = ", ".join(f"{nm} = {fit.values[j]:.4g} (95 % interval [{fit.ci95[j][0]:.4g}, "
                     f"{fit.ci95[j][1]:.4g}])" for j, nm in enumerate(fit.names)
                     if nm in names)
    return (f"the refit of {', '.join(names)} fits the encoders' quantisation: {vals}; "
            f"against the values as given its held-out error beyond the encoders' "
            f"resolution rises ({br['before']:.4g} -> {br['after']:.4g}, one-sided p = "
            f"{br['p_rise']:.2g} < {alpha:g}): it lowers the error inside the measured "
            f"cells by predicting outputs the encoders rule out. On a closed-loop log from a "
            f"coarse encoder such a refit's values and intervals do not hold (docs/"
            f"diagnose.md, \"Refits on balancing logs\"); what follows starts from it, as asked")


def _current_value(params: Parameters, candidate: str) -> float:
    if candidate.startswith("plant."):
        return float(params.plant[candidate.split(".", 1)[1]])
    e, pn = candidate.split(".", 1)
    return float(params.effects[e][pn])


class _Loop:
    """One run of the diagnose loop: the training split, the channel weights, the model
    as it grows, and the record of every step (the state :func:`diagnose` works on)."""

    def __init__(self, meas: Measurement, params: Parameters, refit: list[str], horizon,
                 candidates, progress: bool, refit_nfev: int, parameters: bool,
                 n_jobs: int = 1) -> None:
        self.meas, self.params, self.refit = meas, params, refit
        self.n_jobs = n_jobs
        self.candidates, self.progress = candidates, progress
        self.refit_nfev, self.parameters = refit_nfev, parameters
        # the model as given: only the initial state estimated, on the whole run
        self.prob_given = FitProblem(self.meas, self.params, horizon=horizon)
        self.hz = self.prob_given.horizon
        self.initial_raw = self.prob_given.fit(self.prob_given.x0_names(), max_nfev=40)
        self.sp = split(self.meas.n, self.meas.dt, self.hz)
        self.train = self.sp.train
        # reference fit on the training blocks with the freed nominal parameters and ML
        # channel weights
        self.base, self.weights, self.prob0 = fit_base(meas, params, refit=refit,
                                                       horizon=self.hz, mask=self.train)
        self.ch, self.w = self.prob0.channels, self.prob0._w
        self.noise = {nm: max(meas.noise_std(nm), 1e-15) for nm in self.prob0.channel_names}
        # a free swing (the carriage at rest, the angle simulated over the whole run): its
        # friction laws are also tested on the energy of its turning points
        ex = meas.excited()
        self.free_swing = bool(self.hz.kind != "prediction" and ex["alpha"] and not ex["x"]
                               and not ex["u"] and "alpha" in self.noise)
        # where the input feeds the measurements back (the k-step predictor: the model's
        # simulation diverges, as under a balancing controller), a finding must not buy
        # its fit by predicting outputs the encoders rule out (confirm.beyond_resolution)
        self.steps = (np.array([quantisation_step(meas.outputs[:, i]) for i in self.ch])
                      if self.hz.kind == "prediction" else None)
        self.initial = self.prob0.evaluate(self.initial_raw.names, self.initial_raw.values)
        self.ra0 = residual_analysis(self.meas, problem=self.prob0, fit=self.initial)
        self.given_train = (self.base if not refit
                            else self.prob0.fit(self.prob0.x0_names(), max_nfev=40))
        self.iterations = [{"step": 0, "added": None,
                            "fit_percent": dict(self.initial.fit_percent),
                            "heldout_error": self.heldout(self.given_train),
                            "parameters": {}, "score": None, "significant": None,
                            "accepted": None}]
        # a refit the user asked for on a closed-loop log: does it buy its fit inside the
        # encoders' cells (as the candidates must not)? It is kept as asked, and said.
        self.refit_warning = None
        resolution = None
        if self.refit and self.steps is not None:
            ho = confirm(self.given_train, self.base, self.ch, self.w, self.sp,
                         steps=self.steps)
            resolution = ho["beyond_resolution"]
            if resolution["rose"]:
                self.refit_warning = _refit_warning(self.base, self.refit, resolution,
                                                    HELDOUT_ALPHA)
        if self.refit:
            self.iterations.append({"step": 1, "added": None, "refit": list(self.refit),
                                    "fit_percent": dict(self.base.fit_percent),
                                    "heldout_error": self.heldout(self.base),
                                    "parameters": _param_dict(self.base, None, self.refit),
                                    "score": None, "significant": None, "accepted": None,
                                    "beyond_resolution": resolution,
                                    "warning": self.refit_warning})
        self.cur_params, self.cur_fit = self.params, self.base
        # every step's fit, to give its held-out error in the final weights
        self.step_fits: list[tuple[dict, FitResult]] = [(self.iterations[0],
                                                         self.given_train)]
        self.rankings: list[Ranking] = []
        self.added: list[str] = []
        self.found_significant: list[str] = []
        self.rejected: list[dict] = []
        self.freed: list[str] = []     # nominal values found off and refitted from then on
        self.pruned: list[dict] = []   # the backward check of the findings (prune)
        self.evidence = residual_analysis(self.meas, problem=self.prob0, fit=self.base).evidence
        self.tested_fit: tuple[FitResult, Parameters] | None = None

    def confirm(self, before: FitResult, after: FitResult, effect: str | None) -> dict:
        """The held-out confirmation of ``after`` against ``before``
        (:func:`~workbench.ident.evidence.confirm.confirm`); on a free swing, a joint-friction
        ``effect`` is also confirmed by the energy balance of the turning points
        (:func:`~workbench.ident.evidence.energy.energy_test`) where the held-out error
        fell and did not rise beyond the encoders' resolution."""
        ho = confirm(before, after, self.ch, self.w, self.sp, steps=self.steps)
        if (effect is None or not self.free_swing
                or self.params.library.get(effect).entry != "joint_torque"
                or effect not in after.effects):
            return ho
        en = energy_test(self.meas, after, effect, self.params.library,
                         self.noise["alpha"], quantisation_step(self.meas.alpha),
                         alpha=ho["alpha"])
        rose = bool(ho.get("beyond_resolution", {}).get("rose"))
        by_energy = bool(en["confirmed"] and ho["after"] < ho["before"] and not rose)
        ho = {**ho, "energy": en, "energy_confirms": by_energy}
        if by_energy and not ho["confirmed"]:
            ho["confirmed"] = True
        return ho

    def heldout(self, fit: FitResult) -> float:
        """Weighted squared error of ``fit`` on the held-out blocks."""
        return heldout_error(fit, self.ch, self.w, self.sp.test)

    def cand_heldout(self, r: Ranking) -> list[dict]:
        e0 = self.heldout(self.cur_fit)
        return [{"effect": c.effect, "score": c.score, "heldout_before": e0,
                 "heldout_after": self.heldout(c.fit)}
                for c in r.candidates if c.fit is not None]

    def step(self, effect: str, start: dict | None, forced: bool, commit: bool = True) -> dict:
        # the effects added earlier are refitted together with the new one: their
        # estimates were biased by what was still missing
        earlier = [f"{e}.{ps.name}" for e in self.added if e in self.cur_params.effects
                   for ps in self.params.library.get(e).params]
        par = is_parameter(effect, self.cur_params)
        partners: list[str] = []
        if par:
            fn = free_name(effect)
            v0 = _current_value(self.cur_params, effect)
            st = dict(start or {})
            if effect in st:
                st[fn] = st.pop(effect)
            rr = refit_fn(self.meas, self.cur_params, add=[],
                          free=self.refit + self.freed + earlier + [fn],
                          horizon=self.hz, weights=self.weights, start=st or None,
                          before=self.cur_fit, mask=self.train, max_nfev=self.refit_nfev)
            k = 1
        else:
            # a friction law is fitted with the given law's amplitudes free, so that it
            # can replace it (ranking.friction_partners); they count in k
            partners = [nm for nm in friction_partners(effect, self.cur_params,
                                                       self.refit + self.freed)
                        if nm not in earlier]
            rr = refit_fn(self.meas, self.cur_params, add=[effect],
                          free=self.refit + self.freed + earlier + partners,
                          horizon=self.hz, weights=self.weights, start=start, before=self.cur_fit,
                          mask=self.train, max_nfev=self.refit_nfev)
            k = len(self.params.library.get(effect).params) + len(partners)
        converged = bool(rr.success and rr.kept == "refit")
        # a refit that did not converge (after its continued passes) is never scored or
        # confirmed: where it stopped says nothing about the effect
        sc = (score_against(self.cur_fit, rr.after, k) if converged
              else {"score": None, "delta_bic": None, "improvement": None})
        ho = self.confirm(self.cur_fit, rr.after, None if par else effect)
        if not converged:
            ho = {**ho, "confirmed": False, "not_tested": "the refit did not converge"}
        # a residual at its noise level leaves nothing a candidate could explain: an
        # "improvement" below the noise floor fits the quantisation, not the plant
        ratio = {nm: float(np.sqrt(np.mean(self.cur_fit.residuals[self.train, i] ** 2))
                           / self.noise[nm])
                 for i, nm in zip(self.ch, self.prob0.channel_names)}
        # the acceptance tests (search/acceptance.py): accepted when every one passes
        verdicts = judge(Trial(candidate=effect, refit=rr, converged=converged, score=sc,
                               heldout=ho, residual_to_noise=ratio,
                               max_nfev=self.refit_nfev, null_value=v0 if par else None,
                               free_name=fn if par else None, library=self.params.library),
                         ACCEPTANCE)
        in_sample = verdicts["in_sample_significant"].passed
        null_out = verdicts["ci_excludes_null"].passed
        above = verdicts["above_noise_floor"].passed
        accepted = all(v.passed for v in verdicts.values())
        why = [r for v in verdicts.values() for r in v.reasons]
        fell = {nm: (self.cur_fit.fit_percent[nm], rr.after.fit_percent[nm])
                for nm in rr.after.fit_percent
                if rr.after.fit_percent[nm] < self.cur_fit.fit_percent[nm] - 1e-9}
        notes = list(rr.notes)
        if accepted and fell:
            notes.append("the held-out error (the deciding metric: weighted squared error of "
                         "all fitted outputs on data the fit did not see) fell by "
                         f"{-100 * ho['relative_change']:.2f} %, while the fit percent of "
                         + ", ".join(f"{nm} went {a:.2f} -> {b:.2f} %"
                                     for nm, (a, b) in fell.items())
                         + ": the fit percent weighs one output alone over the whole run, the "
                           "criterion balances the outputs by their noise level")
        rec = {"step": len(self.iterations), "added": effect if (accepted or forced) and commit
               else None, "candidate": effect, "accepted": accepted, "forced": forced,
               "fit_percent": dict(rr.after.fit_percent),
               "heldout_error": ho["after"], "heldout": ho,
               "parameters": (_param_dict(rr.after, None, [fn]) if par
                              else _param_dict(rr.after, effect, self.refit + partners)),
               "refitted_with": [] if par else partners,
               "kind": "parameter" if par else "effect",
               "score": sc["score"], "significant": accepted,
               "improvement": sc["improvement"], "in_sample_significant": in_sample,
               "ci_excludes_null": null_out, "residual_to_noise": ratio,
               "above_noise_floor": above,
               # whether the refit converged and was kept (else the start)
               "kept": rr.kept, "converged": converged,
               "why_not": why, "notes": notes}
        if commit:
            self.iterations.append(rec)
            self.step_fits.append((rec, rr.after))
        else:
            # the tested candidate (not added): what remains after it is described with it
            self.tested_fit = (rr.after, rr.params)
        if (accepted or forced) and commit:
            self.cur_params, self.cur_fit = rr.params, rr.after
            self.added.append(effect)
            if par:
                self.freed.append(fn)
            else:
                # the given law's values moved with the new one: refitted from then on
                self.freed.extend(partners)
            if accepted:
                self.found_significant.append(effect)
            rw = self.reweight()
            if rw is not None:
                rec["reweighted"] = rw
                self.step_fits[-1] = (rec, self.cur_fit)
            p_new = FitProblem(self.meas, self.cur_params, horizon=self.hz,
                               weights=self.weights, mask=self.train)
            self.evidence = residual_analysis(self.meas, problem=p_new, fit=self.cur_fit).evidence
        elif not accepted and commit:
            self.rejected.append(rec)
        return rec

    def reweight(self) -> dict | None:
        """Maximum-likelihood channel weights of the model just accepted.

        The weights came from the nominal model's misfit: a channel that a missing effect
        spoilt (x under a slower velocity loop, 100 times its noise) kept a loose weight,
        the prediction windows' estimated states then traded it for the other channel,
        and the next step found a nominal value that "explained" the trade (a balancing
        log with a second-order velocity loop: T2 found, then the dry friction m_R0 set
        to zero). Reweighted by the accepted model's residuals on the training blocks (at
        least the noise level) and refitted until the weights settle; the held-out errors
        of the steps after it are in the new weights (the history also gives every
        step's error in the final weights).

        Returns
        -------
        dict or None
            The new ``weights`` and the held-out error before and after, or None when the
            weights stayed within 10 %.
        """
        before = self.heldout(self.cur_fit)
        changed = False
        for _ in range(MAX_REWEIGHT):
            new = ml_weights(self.cur_fit, self.prob0, self.train)
            if weights_settled(new, self.weights):
                break
            prob = FitProblem(self.meas, self.cur_params, horizon=self.hz, weights=new,
                              mask=self.train)
            names = list(self.cur_fit.names)
            try:
                fr = prob.fit(names, start=dict(zip(names, (float(v) for v in
                                                            self.cur_fit.values))),
                              p=self.cur_fit.p, theta=self.cur_fit.theta, x0=self.cur_fit.x0,
                              max_nfev=40)
            except SolverError:   # the fit in the old weights stands
                break
            self.weights, self.w, self.cur_fit = dict(new), prob._w, fr
            changed = True
        if not changed:
            return None
        return {"weights": dict(self.weights), "heldout_error_before": before,
                "heldout_error": self.heldout(self.cur_fit)}

    @staticmethod
    def start_of(c: Candidate) -> dict[str, float]:
        """Where the refit of a ranked candidate starts: every value of its quick fit,
        the initial state included (with a simulation horizon the current model's
        initial state made up for what the candidate explains: a free swing refitted
        with the right rod length from the wrong-length initial state fell into a worse
        minimum and kept the start, see ``tests/test_ident_kinds.py``)."""
        if c.fit is None:
            return {k: v["value"] for k, v in c.parameters.items()}
        return dict(zip(c.fit.names, (float(v) for v in c.fit.values)))

    def rank(self, prm: Parameters) -> Ranking:
        cand = None if self.candidates is None else [c for c in self.candidates
                                                if c not in prm.effects]
        return rank_effects(self.meas, prm, candidates=cand, refit=self.refit + self.freed,
                            horizon=self.hz,
                            base=self.cur_fit, weights=self.weights, evidence=self.evidence,
                            progress=self.progress, mask=self.train, parameters=self.parameters,
                            n_jobs=self.n_jobs)

    def run(self, add, auto: bool, max_steps: int) -> tuple[str, dict | None]:
        """Rank, add the requested effects, then (``auto``) test and add candidates;
        returns why the loop stopped and, without ``auto``, the tested best candidate."""
        first = self.rank(self.params)
        self.rankings.append(first)
        self.iterations[-1]["candidates"] = self.cand_heldout(first)
        for e in add:
            start = None
            for c in self.rankings[-1].candidates:
                if c.effect == e:
                    start = self.start_of(c)
            self.step(e, start, forced=True)
        if add:
            self.rankings.append(self.rank(self.cur_params))
            self.iterations[-1]["candidates"] = self.cand_heldout(self.rankings[-1])
        stop = ""
        tested = None
        if auto:
            while len(self.added) < max_steps + len(add):
                r = self.rankings[-1]
                if not r.significant:
                    stop = r.reason
                    break
                # the best candidate first; when the held-out data or the tests reject it,
                # the next significant ones (a refit of a nominal value can win the ranking
                # by soaking up part of an effect it does not describe)
                tries, tie = near_tie_order([c for c in r.candidates if c.significant],
                                            self.heldout)
                tries = tries[:MAX_TRIES]
                first_rec = None
                for best in tries:
                    rec = self.step(best.effect, self.start_of(best), forced=False)
                    rec["collinear_with"] = list(best.collinear_with)
                    if tie:
                        rec["near_tie"] = tie
                    first_rec = first_rec or (best, rec)
                    if rec["accepted"] or not rec["above_noise_floor"]:
                        break          # accepted, or nothing above the noise to explain
                if not rec["accepted"]:
                    b0, r0 = first_rec
                    stop = (f"the best candidate, {b0.effect}, was not accepted: "
                            + "; ".join(r0["why_not"])
                            + (f" (nor the next: {', '.join(c.effect for c in tries[1:])})"
                               if len(tries) > 1 else ""))
                    break
                self.rankings.append(self.rank(self.cur_params))
                self.iterations[-1]["candidates"] = self.cand_heldout(self.rankings[-1])
            else:
                stop = f"stopped after max_steps = {max_steps} added effects"
            self.prune()
        elif self.rankings[-1].significant:
            # without --auto the best candidate is tested (not added), so the verdict holds
            best = self.rankings[-1].best
            tested = self.step(best.effect, self.start_of(best), forced=False, commit=False)
        return stop, tested

    def prune(self) -> None:
        """Backward check: every finding but the last must still be needed beside the
        later ones.

        A finding accepted early can stand in for part of one found later: a subtle dry
        friction in a free swing whose first refit did not converge was read as a larger
        viscous coefficient, then the dry friction was found and the viscous coefficient
        came back to within 1.2 % of its given value, both named (calibration seed
        102103). Each earlier finding is taken out of the final model (an effect removed,
        a nominal value put back to the given one), the rest refitted on the training
        blocks, and the finding stays only if the model with it passes the test of a
        step against the model without it: the information criterion and the held-out
        confirmation. The last finding passed exactly that test when it was added. The
        record of each check is in ``verdict["pruned"]``.
        """
        for f in list(self.found_significant[:-1]):
            par = is_parameter(f, self.cur_params)
            if (par and not f.startswith("plant.")
                    and f.split(".", 1)[0] not in self.params.effects):
                continue        # a value of an effect the loop added: no given value
            others = [e for e in self.added if e in self.cur_params.effects and e != f]
            eff_free = [f"{e}.{ps.name}" for e in others
                        for ps in self.params.library.get(e).params]
            if par:
                fn = free_name(f)
                v0 = _current_value(self.params, f)
                prm = self.cur_params.copy()
                if f.startswith("plant."):
                    prm = prm.replace(**{fn: v0})
                else:
                    e, pn = f.split(".", 1)
                    prm.effects[e][pn] = v0
                free = [x for x in self.refit + self.freed if x != fn] + eff_free
                k = 1
            else:
                prm = self.cur_params.without_effect(f)
                free = self.refit + self.freed + eff_free
                k = len(self.params.library.get(f).params)
            # a freed value of the removed effect goes with it
            free = [x for x in free if "." not in x or x.split(".", 1)[0] in prm.effects]
            prob = FitProblem(self.meas, prm, horizon=self.hz, weights=self.weights,
                              mask=self.train)
            names = list(dict.fromkeys(prob.x0_names() + free))
            st = {nm: float(v) for nm, v in zip(self.cur_fit.names, self.cur_fit.values)
                  if nm in names}
            x0 = prob.x0_guess.copy()
            x0[:4] = self.cur_fit.x0[:4]
            try:
                without = prob.fit(names, start=st, x0=x0, max_nfev=self.refit_nfev)
            except SolverError:
                continue        # no model without it: the finding stands
            sc = score_against(without, self.cur_fit, k)
            in_sample = bool(sc["score"] < SCORE_THRESHOLD
                             and sc["improvement"] >= MIN_IMPROVEMENT)
            ho = self.confirm(without, self.cur_fit, None if par else f)
            needed = in_sample and bool(ho["confirmed"])
            rec = {"finding": f, "removed": not needed, "score": sc["score"],
                   "improvement": sc["improvement"], "in_sample_significant": in_sample,
                   "heldout": ho, "heldout_without": ho["before"],
                   "heldout_with": ho["after"]}
            if not needed:
                why = []
                if not in_sample:
                    why.append(f"score {sc['score']:.1f} (needs < {SCORE_THRESHOLD:g}), "
                               f"residual variance -{100 * max(sc['improvement'], 0):.2f} %")
                if not ho["confirmed"]:
                    why.append(f"held-out error {ho['before']:.4g} without it, "
                               f"{ho['after']:.4g} with it, one-sided p = "
                               f"{ho['p_value']:.2g}")
                    if ho.get("beyond_resolution", {}).get("rose"):
                        why.append(resolution_why(ho["beyond_resolution"], ho["alpha"]))
                rec["why"] = (f"{f} was found on the way, but beside "
                              f"{', '.join(x for x in self.found_significant if x != f)} "
                              f"the model does not need it ({'; '.join(why)}): taken out, "
                              f"not named")
                self.cur_params, self.cur_fit = prob.params_with(without), without
                self.found_significant.remove(f)
                if f in self.added:
                    self.added.remove(f)
                if par and fn in self.freed:
                    self.freed.remove(fn)
            self.pruned.append(rec)

    def result(self, add, auto: bool, max_steps: int, stop: str, tested: dict | None,
               t_start: float) -> DiagnoseResult:
        """The accepted model refitted on the whole run, and the verdict in words."""
        # every step's held-out error again in the final weights (the decisions used the
        # weights of their time): the history compares like with like, in one set
        for rec, fit in self.step_fits:
            rec["heldout_error_final_weights"] = self.heldout(fit)
        if tested is not None and self.tested_fit is not None:
            tested["heldout_error_final_weights"] = self.heldout(self.tested_fit[0])
        last = self.rankings[-1]
        # the accepted model refitted on the whole run
        final_fit, final_params, final_prob = _final_fit(
            self.meas, self.params, self.cur_params, self.cur_fit,
            [e for e in self.added if e in self.cur_params.effects], self.refit + self.freed,
            self.hz, self.weights, self.initial_raw)
        ra_f = residual_analysis(self.meas, problem=final_prob, fit=final_fit)
        # the parameters a linearisation describes badly get profile intervals (only on
        # a converged fit: elsewhere no interval is given at all)
        intervals = {nm: profile_interval(final_prob, final_fit, nm).to_dict()
                     for nm in final_fit.names if final_fit.success
                     and needs_profile(nm, self.params.library)}
        # a nominal value found off early can soak up part of what a later finding
        # explains (a wrong T1 first read as a wrong a); when the final fit of the whole
        # run puts it back within its 95 % interval of the given value it is not named
        withdrawn = []
        for e in list(self.found_significant):
            fn = free_name(e)
            if is_parameter(e, self.params) and fn in final_fit.names:
                v0 = _current_value(self.params, e)
                out, why = ci_excludes(final_fit, fn, v0, f"the given value {v0:.4g}")
                if not out:
                    self.found_significant.remove(e)
                    withdrawn.append(f"{e} was found off on the way, but the final fit of "
                                     f"the whole run puts it back: {why[0]}; not named")
        proposed = []
        if tested is not None and tested["accepted"]:
            proposed = [tested["candidate"]]
        elif auto and stop.startswith("stopped after") and last.significant and last.best:
            proposed = [last.best.effect]
        # what remains is described after everything the verdict names: the final model,
        # or, without --auto, the model with the proposed candidate as it was tested
        ra_left, after = ra_f, "the final model"
        if tested is not None and tested["accepted"] and self.tested_fit is not None:
            t_fit, t_params = self.tested_fit
            t_prob = FitProblem(self.meas, t_params, horizon=self.hz, weights=self.weights,
                                mask=self.train)
            ra_left = residual_analysis(self.meas, problem=t_prob, fit=t_fit)
            after = f"the model with {tested['candidate']}"
        left = unexplained_misfit(self.ra0, ra_left)
        # where the library effects found explain less than NAME_SHARE of the misfit and
        # the rest is not noise, none of them is named: they come closest, no more (a
        # carriage force that ripples with position is no saturation of the drive)
        named_all = list(dict.fromkeys(self.found_significant + proposed))
        closest = []
        if named_all and left["unexplained"] and left["explained"] < NAME_SHARE:
            ex, _ = _share(left["explained"])
            closest = [{"name": e, "explained_together": left["explained"]}
                       for e in named_all]
            withdrawn.append(
                f"{', '.join(named_all)} {'was' if len(named_all) == 1 else 'were'} "
                f"confirmed on held-out data but {'explains' if len(named_all) == 1 else 'explain'}"
                f" only {ex} of the {left['channel']} misfit beyond the noise (less than "
                f"{100 * NAME_SHARE:g} %): not named, closest of the library")
            self.found_significant = []
            proposed = []
            # the model written is the one given: nothing the verdict does not name
            final_fit, final_params, final_prob = _final_fit(
                self.meas, self.params, self.params, self.given_train, [], self.refit,
                self.hz, self.weights, self.initial_raw)
            ra_f = residual_analysis(self.meas, problem=final_prob, fit=final_fit)
        missing = list(dict.fromkeys(self.found_significant + proposed))
        significant = bool(missing)
        together = {it["candidate"]: it.get("collinear_with", []) for it in self.iterations
                    if it.get("accepted")}
        named = [e + (f" (one finding with {', '.join(together[e])}: the data cannot tell them "
                      f"apart)" if together.get(e) else "") for e in self.found_significant]
        unexplained = bool(left["unexplained"])
        # the headline: one of three, and what the JSON says
        if significant:
            outcome = "found"
            head = (f"found {', '.join(self.found_significant)}" if self.found_significant
                    else f"proposed {', '.join(proposed)}")
            if self.found_significant and proposed and proposed[0] not in self.found_significant:
                head += f"; proposed {', '.join(proposed)}"
            if unexplained:
                head += "; something else remains that the library does not name"
        elif unexplained:
            outcome = "unexplained"
            head = "something is missing that the library does not name"
        else:
            outcome = "nothing_missing"
            head = "nothing significant is missing"
        parts = [self.refit_warning] if self.refit_warning else []
        if self.found_significant:
            parts.append(f"found and added {', '.join(named)} (fit "
                         + ", ".join(f"{k} {self.initial.fit_percent[k]:.2f} -> "
                                     f"{final_fit.fit_percent[k]:.2f} %"
                                     for k in final_fit.fit_percent)
                         + f"; held-out error {self.heldout(self.given_train):.4g} -> "
                           f"{self.heldout(self.cur_fit):.4g} in the final weights)")
        # the given friction values refitted beside a new law (ranking.friction_partners)
        refitted = {}
        for it in self.iterations:
            for nm in it.get("refitted_with", []) if it.get("added") else []:
                if nm in final_fit.names and not closest:
                    e, pn = nm.split(".", 1)
                    refitted[nm] = {"given": float(self.params.effects[e][pn]),
                                    "final": final_fit.value(nm)}
        if refitted:
            parts.append("refitted with the new friction law: " + ", ".join(
                f"{nm} {d['given']:.4g} -> {d['final']:.4g}" for nm, d in refitted.items()))
        parts += withdrawn
        parts += [r["why"] for r in self.pruned if r["removed"]]
        forced_only = [e for e in add if e not in self.found_significant]
        if forced_only:
            parts.append(f"added {', '.join(forced_only)} on request, but it was not confirmed")
        if proposed:
            c = last.best
            parts.append(f"proposed: {c.effect} (score {c.score:.1f}, confirmed on held-out "
                         f"data" + (")" if tested else " not yet tested)") + f": {c.explanation}"
                         + (f"; collinear with {', '.join(c.collinear_with)}"
                            if c.collinear_with else "")
                         + (f"; run with --add {c.effect} or --auto to add it" if tested
                            else ""))
        # why nothing (more) was named, in words that never contradict the headline
        none_more = ("no further library effect is significant" if self.found_significant
                     else "no library effect is significant")
        if tested is not None and not tested["accepted"]:
            tail = (f"{none_more}: the best candidate, {tested['candidate']}, was not "
                    f"confirmed: " + "; ".join(tested["why_not"]))
        elif auto and stop.startswith("the best"):
            tail = f"{none_more}: " + stop
        elif auto and stop.startswith("stopped"):
            tail = stop
        elif not last.significant:
            tail = last.reason.replace("nothing significant is missing", none_more, 1)
        else:
            tail = ""
        if closest:
            tail = ""
        parts.append(tail)
        # how much of the misfit is left after what was named (never name a library effect
        # that only partly explains the misfit without saying so), and whether what is left
        # is noise (never call a residual that is not noise "nothing missing")
        remaining = {nm: {"rms": sm["rms"], "noise_std": sm["noise_std"],
                          "ratio_to_noise": _ratio(sm["rms"], sm["noise_std"])}
                     for nm, sm in ra_left.summary.items()}
        if closest:
            remaining = {nm: {"rms": sm["rms"], "noise_std": sm["noise_std"],
                              "ratio_to_noise": _ratio(sm["rms"], sm["noise_std"])}
                         for nm, sm in ra_f.summary.items()}
        if significant or forced_only or unexplained:
            worst = left["channel"]
            r = _ratio(ra_left.summary[worst]["rms"], ra_left.summary[worst]["noise_std"])
            rem = (f"what remains after {after}: the {worst} residual RMS is {r:.3g} times "
                   f"its noise level")
            if unexplained:
                ex, rest = _share(left["explained"])
                r0 = _ratio(self.ra0.summary[worst]["rms"],
                            ra_left.summary[worst]["noise_std"])
                what = (f"the effects {('proposed' if proposed and not self.found_significant else 'named')}"
                        f" explain {ex} of the {worst} misfit beyond the noise, {rest} remains"
                        + (f" (of a misfit {r0:.3g} times the noise at the start: the rest "
                           f"is still {r:.3g} times it)" if left["explained"] > 0.9 else "")
                        if significant or forced_only else
                        (f"the closest library effects explain {ex} of it together"
                         if closest else "no library effect explains it"))
                # a candidate that explains most of the misfit on the training blocks and
                # failed only the held-out test: the run is too short to decide, which the
                # words must not hide behind "the library does not name it"
                near = [r for r in self.rejected + ([tested] if tested and not
                                                    tested["accepted"] else [])
                        if r.get("why_not") and (r.get("improvement") or 0) >= NEAR_MISS_SHARE
                        and all(w.startswith("the held-out error") for w in r["why_not"])]
                if near and not (significant or forced_only or closest):
                    c = near[0]  # the first tried: the best ranked of them
                    rem += (f" and it is not noise ({left['why']}): no library effect is "
                            f"confirmed on held-out data, though {c['candidate']} removes "
                            f"{100 * c['improvement']:.3g} % of the residual variance on the "
                            f"training blocks: a longer run (more than "
                            f"{c['heldout']['n_blocks']} held-out blocks) would decide. If it "
                            f"is still not confirmed, something is missing that the library "
                            f"does not name. Where: {left['where']}. Add it as a user-defined "
                            f"effect (@joint_torque_effect, or an Effect subclass for the input "
                            f"path or the sensors) and run diagnose --add with it")
                else:
                    rem += (f" and it is not noise ({left['why']}): {what}; something is "
                            f"missing that the library does not name. Where: {left['where']}. "
                            f"Add it as a user-defined effect (@joint_torque_effect, or an "
                            f"Effect subclass for the input path or the sensors) and run "
                            f"diagnose --add with it")
            parts.append(rem)
        details = "; ".join(p for p in parts if p)
        reason = "; ".join([head] + ([details] if details else []))
        verdict = {"outcome": outcome, "headline": head, "details": details,
                   "missing": missing, "significant": significant, "reason": reason,
                   "added": [e for e in self.added if not closest], "proposed": proposed,
                   "remaining": remaining, "remaining_after": after,
                   "findings": [{"name": e, "cannot_be_told_apart_from": together.get(e, [])}
                                for e in self.found_significant],
                   "closest": closest, "refitted": refitted,
                   "unexplained": unexplained, "unexplained_detail": left,
                   "refit_warning": self.refit_warning,
                   "pruned": self.pruned,
                   "rejected": [{"candidate": r["candidate"], "why_not": r["why_not"]}
                                for r in self.rejected] + ([{"candidate": tested["candidate"],
                                                        "why_not": tested["why_not"]}]
                                                      if tested and not tested["accepted"]
                                                      else []),
                   "criterion": f"on the training blocks score = dV/tau + k ln(N/tau) < "
                                f"{SCORE_THRESHOLD:g} and residual variance reduced by >= "
                                f"{100 * MIN_IMPROVEMENT:g} %; refit converged; 95 % intervals "
                                f"exclude the null values; held-out error lower, one-sided "
                                f"p < {HELDOUT_ALPHA:g} over the held-out blocks"
                                + ("" if self.steps is None else
                                   f", and its part beyond the encoders' resolution not "
                                   f"higher at p < {HELDOUT_ALPHA:g}")
                                + f"; the current residual RMS above {NOISE_RATIO:g} x the "
                                  f"noise level in one output; named only where the effects "
                                  f"explain at least {100 * NAME_SHARE:g} % of a misfit that "
                                  f"is not noise"}
        settings = {"add": list(add), "auto": bool(auto), "refit": self.refit,
                    "max_steps": max_steps,
                    "parameters": bool(self.parameters),
                    "weights": self.weights, "weights_initial": dict(self.prob0.weights),
                    "score_threshold": SCORE_THRESHOLD,
                    "min_improvement": MIN_IMPROVEMENT, "heldout_alpha": HELDOUT_ALPHA,
                    "split": self.sp.to_dict(self.meas.dt)}
        if tested is not None:
            settings["tested"] = tested
        return DiagnoseResult(measurement=self.meas, params_initial=self.params,
                              params_final=final_params,
                              horizon=self.hz.to_dict(self.meas.dt), initial=self.initial,
                              initial_residuals=self.ra0, ranking=self.rankings[0],
                              rankings=self.rankings, iterations=self.iterations,
                              verdict=verdict, final=final_fit, final_residuals=ra_f,
                              final_intervals=intervals,
                              settings=settings, timing_s=time.perf_counter() - t_start,
                              problems={"initial": self.prob0, "final": final_prob})

    def partial(self, exc: BaseException, t_start: float) -> dict:
        """What the loop had when a later stage failed: every ranking and step made
        (plain types), so that minutes of ranking are never thrown away."""
        return {"status": "incomplete",
                "error": f"{type(exc).__name__}: {str(exc)[:500]}",
                "measurement": self.meas.summary(),
                "horizon": self.hz.to_dict(self.meas.dt),
                "model": {"effects": list(self.params.effects),
                          "digest": self.params.digest()},
                "initial": {"fit_percent": dict(self.initial.fit_percent)},
                "rankings": [r.to_list() for r in self.rankings],
                "ranking_conclusions": [r.reason for r in self.rankings],
                "iterations": self.iterations,
                "added": list(self.added),
                "timing_s": time.perf_counter() - t_start}


@one_blas_thread
def diagnose(meas: Measurement, params: Parameters, add: Sequence[str] = (),
             auto: bool = False, refit: Sequence[str] = (),
             horizon: Horizon | str | int | None = None, max_steps: int = 4,
             candidates: Sequence[str] | None = None,
             progress: bool = False, refit_nfev: int = 80,
             parameters: bool = True, max_samples: int | None = None,
             memory_gb: float | None = None, n_jobs: int | None = None,
             trim: str = "auto") -> DiagnoseResult:
    """Run the model-versus-measurement loop.

    Every fit of the loop uses the training blocks of the run only; a candidate effect
    is accepted when (i) its refit improves the information criterion on the training
    blocks (score below ``SCORE_THRESHOLD`` and residual variance down by at least
    ``MIN_IMPROVEMENT``), (ii) the refit converged, (iii) the 95 % interval of each of
    its parameters excludes the value at which the effect vanishes, (iv) it lowers
    the error on the held-out blocks significantly
    (:func:`workbench.ident.evidence.confirm.confirm`), and (v) the current residual is above its
    noise level. With a k-step-prediction horizon the initial state of every prediction
    window is estimated from that window (see
    :meth:`~workbench.ident.fitting.problem.FitProblem._weighted`), and a candidate whose error
    beyond the encoders' resolution rises significantly on the held-out blocks is refused
    (:func:`workbench.ident.evidence.confirm.beyond_resolution`): it fits the quantisation error
    that the controller feeds back into the input. After the loop the model
    with the accepted effects is refitted on the whole run.

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        The model to test (nominal values and ``[effects.*]``).
    add : sequence of str
        Effects to add (and refit) before anything else, in this order (added even when
        not confirmed; the history says whether they were).
    auto : bool
        Repeat: rank, test the best candidate (and, when it is rejected, the next
        significant ones, :data:`MAX_TRIES` in all), add the first accepted; until
        nothing significant is missing, no tested candidate is accepted, or
        ``max_steps`` effects were added.
    refit : sequence of str
        Nominal parameters (``a``, ``T1``, ...) estimated in every fit.
    horizon : see :func:`~workbench.ident.fitting.problem.choose_horizon`
    max_steps : int
        At most this many effects added by ``auto``.
    candidates : sequence of str, optional
        Effects the ranking considers (default: all of the model's library, not in the model).
    progress : bool
        Progress bar over the candidates.
    refit_nfev : int
        Evaluations allowed to the refit of a step.
    parameters : bool
        Also consider refitting each nominal value the data can identify
        (``plant.a``, ``plant.T1``, the model's effect values such as
        ``joint_viscous.b``; :func:`~workbench.ident.search.ranking.parameter_candidates`) on
        the same score and tests as the effects; an accepted one is named
        ``"plant.<key>"`` (or ``"<effect>.<param>"``) in the verdict and stays free in
        the later steps. On by default (``False``: effects only, the nominal values
        taken as given).
    max_samples, memory_gb : optional
        Size guard (:func:`workbench.ident.data.size.fit_to_budget`): a run longer than the
        sample budget (default: derived from the memory budget) is decimated or cut
        first; the measurement's notes and ``settings["size"]`` say what was done.
    n_jobs : int or None
        Candidates of each ranking fitted at once, in threads
        (:func:`workbench.ident.fitting.fitpool.fit_threads`; None: as the cores and the memory
        budget allow); ``settings["threads"]`` records it. The verdict does not depend
        on it.
    trim : {"auto", "off"}
        ``"auto"``: a leading or trailing stretch that no model fits (a hand release, a
        kick, a clamp; :func:`~workbench.ident.search.stretch.free_run`) is cut before the loop,
        and the verdict says where (``verdict["trimmed"]``, ``settings["trim"]``);
        ``"off"``: the whole run.

    Returns
    -------
    DiagnoseResult
    """
    t_start = time.perf_counter()
    if trim not in ("auto", "off"):
        raise OptionError(f"trim = {trim!r}; expected 'auto' or 'off'")
    if not isinstance(meas, Measurement):
        raise InputTypeError(f"meas = {type(meas).__name__}; expected a Measurement "
                             f"(workbench.ident.load_measurement or from_arrays)")
    if not isinstance(params, Parameters):
        raise InputTypeError(f"params = {type(params).__name__}; expected a Parameters "
                             f"(workbench.model.params.Parameters.default() or .load)")
    recorded = meas     # the sensors of the final model: the run as recorded
    meas, size = fit_to_budget(meas, max_samples=max_samples, memory_gb=memory_gb,
                               carriage=_carriage(params))
    span = (float(meas.time[0]), float(meas.time[-1]))
    free = free_run(meas, params) if trim == "auto" else None
    if free is not None and free.cut:
        meas = meas.window(free.start, free.end)
        meas.notes.append(free.describe(*span))
    refit = list(refit)
    if not is_integer(max_steps) \
            or max_steps < 1:
        raise OptionError(f"max_steps = {max_steps!r}; expected an integer >= 1")
    for e in add:
        params.library.get(e)
    n_threads = fit_threads(n_jobs, meas.n, memory_budget(memory_gb))
    loop = _Loop(meas, params, refit, horizon, candidates, progress, refit_nfev, parameters,
                 n_threads)
    try:
        stop, tested = loop.run(add, auto, max_steps)
        res = loop.result(add, auto, max_steps, stop, tested, t_start)
    except (KeyboardInterrupt, MemoryError, DiagnoseIncomplete):
        raise
    except Exception as exc:
        if not loop.rankings:
            raise
        # minutes of ranking are never thrown away by a later stage's failure
        raise DiagnoseIncomplete(
            f"diagnose failed after {len(loop.rankings)} ranking(s): "
            f"{type(exc).__name__}: {str(exc)[:300]}", loop.partial(exc, t_start), exc) from exc
    res.settings["size"] = size.to_dict()
    res.settings["threads"] = n_threads
    res.params_final = with_measured_sensors(res.params_final, recorded)
    res.settings["trim"] = {"mode": trim, **(free.to_dict() if free is not None else {})}
    if free is not None and free.cut:
        # where the loop ran is part of the verdict: its findings hold for that span
        said = free.describe(*span)
        v = res.verdict
        v["trimmed"] = free.to_dict()
        v["details"] = "; ".join(p for p in (said, v["details"]) if p)
        v["reason"] = "; ".join([v["headline"], v["details"]])
    else:
        res.verdict["trimmed"] = None
    return res


def _carriage(params: Parameters) -> tuple[float, float]:
    """(T1, a) of the model [s, m], for the size guard's held-input check."""
    return float(params.plant["T1"]), float(params.plant["a"])


#: candidates whose scores are within this fraction (at least ``NEAR_TIE_ABS``) of the
#: best are a near tie: the training blocks cannot order them
NEAR_TIE_REL, NEAR_TIE_ABS = 0.05, 10.0
#: within one finding (candidates the data cannot tell apart) the one whose held-out
#: error is lower by more than this fraction goes first: on the real free swing a
#: larger viscous coefficient and dry friction are one finding on the training blocks,
#: and dry friction leaves the lower held-out error (the shared-record test of
#: ``tests/test_ident_kinds.py``); a wrong T1 and an actuator lag leave the same
ONE_FINDING_MARGIN = 0.1


def near_tie_order(sig: list, heldout: Callable[[FitResult], float]
                   ) -> tuple[list, dict | None]:
    """The significant candidates in the order they are tried: by score, except that those
    whose scores are a near tie with the best (within ``NEAR_TIE_REL`` of it, at least
    ``NEAR_TIE_ABS``) are ordered by their error on the held-out blocks, lowest first;
    candidates marked as one finding (``collinear_with``, also outside the band of scores)
    move together, behind the best scored of them unless another leaves a held-out error
    lower by more than :data:`ONE_FINDING_MARGIN` (a
    dead time and a second-order velocity loop scored -1081 and -1077 on the balancing log
    ``truth_run("upright_none", 206000, "actuator_second_order", 0, rates=(200, 500),
    min_s=10, max_s=30, max_samples=5000)``, whose truth is the second-order loop: the
    ranking table of its ``diagnose``; on the held-out blocks the latter was better).

    Parameters
    ----------
    sig : list of Candidate
        Significant candidates, best score first.
    heldout : callable
        ``heldout(fit) -> float``, the held-out error of a candidate's fit.

    Returns
    -------
    order : list of Candidate
    tie : dict or None
        When the order changed: the tied candidates with their scores and held-out errors.
    """
    if len(sig) < 2:
        return list(sig), None
    b = sig[0].score
    # the near ties, and what the best cannot be told apart from (one finding, whatever
    # the gap of their scores against the base)
    tied = [c for c in sig if c.fit is not None
            and (c.score - b <= max(NEAR_TIE_ABS, NEAR_TIE_REL * abs(b))
                 or c.effect in getattr(sig[0], "collinear_with", ()))]
    # candidates the data cannot tell apart are one finding: they stay behind the best of
    # them in score order (a wrong T1 and an actuator lag: the nominal value is named),
    # unless one of them leaves a held-out error lower by more than ONE_FINDING_MARGIN
    groups: list[list] = []
    for c in tied:
        home = next((g for g in groups if c.effect in getattr(g[0], "collinear_with", ())),
                    None)
        if home is None:
            groups.append([c])
        else:
            home.append(c)
    if len(tied) < 2:
        return list(sig), None
    err = {c.effect: heldout(c.fit) for c in tied}
    for g in groups:
        low = min(g, key=lambda c: err[c.effect])
        if err[low.effect] < (1.0 - ONE_FINDING_MARGIN) * err[g[0].effect]:
            g.remove(low)
            g.insert(0, low)
    by = [c for g in sorted(groups, key=lambda g: err[g[0].effect]) for c in g]
    if [c.effect for c in by] == [c.effect for c in tied]:
        return list(sig), None
    rest = [c for c in sig if c not in tied]
    return by + rest, {"candidates": [{"effect": c.effect, "score": c.score,
                                       "heldout_after": err[c.effect]} for c in by],
                       "rule": f"scores within max({NEAR_TIE_ABS:g}, {100 * NEAR_TIE_REL:g} % "
                               f"of the best), and what the best cannot be told apart from: "
                               f"tried in the order of their held-out error (within one "
                               f"finding the best scored first unless another's is lower by "
                               f"more than {100 * ONE_FINDING_MARGIN:g} %)"}


def _final_fit(meas, params, cur_params, cur_fit, added, refit, hz, weights, initial_raw):
    """The accepted model refitted on the whole run (its effects' parameters, the freed
    nominal ones and the initial state); the training-block fit where that is better."""
    prob = FitProblem(meas, cur_params, horizon=hz, weights=weights)
    names = prob.x0_names() + list(refit) + [f"{e}.{ps.name}" for e in added
                                             for ps in params.library.get(e).params]
    if not added and not refit:
        fr = prob.evaluate(initial_raw.names, initial_raw.values)
        return fr, cur_params, prob
    st = {nm: v for nm, v in zip(cur_fit.names, cur_fit.values) if nm in names}
    try:
        fr = prob.fit(names, start=st, p=cur_fit.p, theta=cur_fit.theta, x0=cur_fit.x0,
                      max_nfev=40)
    except SolverError:  # the training-block fit stands
        return prob.evaluate(cur_fit.names, cur_fit.values, p=cur_fit.p, theta=cur_fit.theta,
                             x0=cur_fit.x0), cur_params, prob
    # the weights came from the nominal model's misfit: a channel that a missing effect
    # spoilt (x under a slower velocity loop, 100 times its noise) kept a loose weight,
    # and the prediction windows' estimated states then trade that channel for the other
    # and leave it far above its noise. Maximum likelihood of the accepted model:
    # reweight by its residuals (at least the noise level) until the weights settle.
    for _ in range(MAX_REWEIGHT):
        new = ml_weights(fr, prob)
        if weights_settled(new, prob.weights):
            break
        try:
            nprob = FitProblem(meas, cur_params, horizon=hz, weights=new)
            nfr = nprob.fit(names, start=dict(zip(fr.names, fr.values)), p=fr.p,
                            theta=fr.theta, x0=fr.x0, max_nfev=40)
        except SolverError:  # the last fit stands
            break
        prob, fr = nprob, nfr
    return fr, prob.params_with(fr), prob


__all__ = ["DiagnoseIncomplete", "DiagnoseResult", "MAX_TRIES", "NAME_SHARE", "NEAR_MISS_SHARE", "NEAR_TIE_ABS", "NEAR_TIE_REL",
           "NOISE_RATIO",
           "ONE_FINDING_MARGIN", "UNEXPLAINED_BAND_FRACTION", "UNEXPLAINED_RATIO",
           "ci_excludes_null", "diagnose", "near_tie_order", "unexplained_misfit"]
