"""The whole loop: compare, see where the model fails, rank the missing effects, add
them and refit, until nothing significant is left.

:func:`diagnose` is what ``workbench diagnose`` runs; its :class:`DiagnoseResult`
holds every number of the JSON report (:meth:`DiagnoseResult.to_json`) and the
objects the plot functions of :mod:`workbench.ident.plots` draw.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from workbench.errors import OptionError
from workbench.files import format_table
from workbench.ident.measurements import Measurement
from workbench.ident.problem import FitProblem, FitResult
from workbench.ident.ranking import (MIN_IMPROVEMENT, SCORE_THRESHOLD, Ranking, fit_base,
                                     rank_effects, score_against)
from workbench.ident.refit import refit as refit_fn
from workbench.ident.residuals import ResidualAnalysis, residual_analysis
from workbench.model.effects import get_effect
from workbench.model.params import Parameters


@dataclass
class DiagnoseResult:
    """Everything the loop found.

    Attributes
    ----------
    measurement : Measurement
    params_initial, params_final : Parameters
        The model handed in and the improved one (save with ``params_final.save``).
    initial : FitResult
        The model as given (only the initial state estimated).
    initial_residuals, final_residuals : ResidualAnalysis
    ranking : Ranking
        The ranking of the model as given (after freeing ``refit``).
    rankings : list of Ranking
        One per step of the loop (the last one says what is left).
    iterations : list of dict
        ``step``, ``added``, ``fit_percent``, ``parameters``, ``score``; for an added
        effect also ``kept`` (``"refit"`` or ``"start"``), ``converged`` and ``notes``
        (see :class:`~workbench.ident.refit.RefitResult`).
    verdict : dict
        ``missing``, ``significant``, ``reason``.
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

    def to_json(self) -> dict:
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
                      "parameters": {k: v for k, v in self.final.parameters().items()
                                     if not k.startswith("x0.")},
                      "effect_values": self.params_final.effects,
                      "plant": {k: self.params_final.plant[k] for k in ("g", "a", "m", "T1")},
                      "remaining": self.rankings[-1].to_list()[:5],
                      "residuals": self.final_residuals.to_dict()},
            "settings": self.settings,
            "timing_s": self.timing_s,
        }

    def history_table(self) -> str:
        """Step, effect added, fit per output, score: the error falling step by step."""
        rows = []
        for it in self.iterations:
            label = it["added"] or ("refit " + ",".join(it["refit"]) if it.get("refit")
                                    else "(model as given)")
            rows.append({"step": it["step"], "added": label,
                         **{f"fit {k} %": f"{v:.2f}" for k, v in it["fit_percent"].items()},
                         "score": "" if it["score"] is None else f"{it['score']:.1f}"})
        cols = ["step", "added"] + [f"fit {k} %" for k in self.iterations[0]["fit_percent"]] + \
            ["score"]
        return format_table(rows, cols)


def _param_dict(fit: FitResult, prefix_effect: str | None, freed) -> dict:
    out = {}
    for k, v in fit.parameters().items():
        if k.startswith("x0."):
            continue
        if prefix_effect and k.startswith(prefix_effect + ".") or k in freed:
            out[k] = v
    return out


def diagnose(meas: Measurement, params: Parameters, add=(), auto: bool = False, refit=(),
             horizon=None, max_steps: int = 4, candidates=None,
             progress: bool = False) -> DiagnoseResult:
    """Run the model-versus-measurement loop.

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        The model to test (nominal values and ``[effects.*]``).
    add : sequence of str
        Effects to add (and refit) before anything else, in this order.
    auto : bool
        Repeat: rank, add the best candidate if it is significant, refit; until nothing
        significant is missing or ``max_steps`` effects were added.
    refit : sequence of str
        Nominal parameters (``a``, ``T1``, ...) estimated in every fit.
    horizon : see :func:`~workbench.ident.problem.choose_horizon`
    candidates : sequence of str, optional
        Effects the ranking considers (default: all registered, not in the model).
    progress : bool
        Progress bar over the candidates.

    Returns
    -------
    DiagnoseResult
    """
    t_start = time.perf_counter()
    refit = list(refit)
    if max_steps < 1:
        raise OptionError(f"max_steps = {max_steps!r}; expected >= 1")
    for e in add:
        get_effect(e)
    # the model as given: only the initial state estimated
    prob_given = FitProblem(meas, params, horizon=horizon)
    hz = prob_given.horizon
    initial_raw = prob_given.fit(prob_given.x0_names(), max_nfev=40)
    # reference fit with the freed nominal parameters and ML channel weights
    base, weights, prob0 = fit_base(meas, params, refit=refit, horizon=hz)
    initial = prob0.evaluate(initial_raw.names, initial_raw.values)
    ra0 = residual_analysis(meas, problem=prob0, fit=initial)
    iterations = [{"step": 0, "added": None, "fit_percent": dict(initial.fit_percent),
                   "parameters": {}, "score": None, "significant": None}]
    if refit:
        iterations.append({"step": 1, "added": None, "refit": list(refit),
                           "fit_percent": dict(base.fit_percent),
                           "parameters": _param_dict(base, None, refit),
                           "score": None, "significant": None})
    cur_params, cur_fit = params, base
    rankings: list[Ranking] = []
    added: list[str] = []
    found_significant: list[str] = []
    evidence = residual_analysis(meas, problem=prob0, fit=base).evidence

    def step(effect: str, start: dict | None):
        nonlocal cur_params, cur_fit, evidence
        # the effects added earlier are refitted together with the new one: their
        # estimates were biased by what was still missing
        earlier = [f"{e}.{ps.name}" for e in added for ps in get_effect(e).params]
        rr = refit_fn(meas, cur_params, add=[effect], free=refit + earlier, horizon=hz,
                      weights=weights, start=start, before=cur_fit)
        k = len(get_effect(effect).params)
        sc = score_against(cur_fit, rr.after, k)
        sig = bool(sc["score"] < SCORE_THRESHOLD and sc["improvement"] >= MIN_IMPROVEMENT)
        cur_params, cur_fit = rr.params, rr.after
        added.append(effect)
        if sig:
            found_significant.append(effect)
        iterations.append({"step": len(iterations), "added": effect,
                           "fit_percent": dict(rr.after.fit_percent),
                           "parameters": _param_dict(rr.after, effect, refit),
                           "score": sc["score"], "significant": sig,
                           "improvement": sc["improvement"],
                           # whether the refit converged and was kept (else the start)
                           "kept": rr.kept, "converged": rr.success,
                           "notes": list(rr.notes)})
        p_new = FitProblem(meas, cur_params, horizon=hz, weights=weights)
        evidence = residual_analysis(meas, problem=p_new, fit=cur_fit).evidence

    first = rank_effects(meas, params, candidates=candidates, refit=refit, horizon=hz,
                         base=base, weights=weights, evidence=evidence, progress=progress)
    rankings.append(first)
    for e in add:
        start = None
        for c in rankings[-1].candidates:
            if c.effect == e:
                start = {k: v["value"] for k, v in c.parameters.items()}
        step(e, start)
    if add:
        cand = None if candidates is None else [c for c in candidates
                                                if c not in cur_params.effects]
        rankings.append(rank_effects(meas, cur_params, candidates=cand, refit=refit,
                                     horizon=hz, base=cur_fit, weights=weights,
                                     evidence=evidence, progress=progress))
    if auto:
        while len(added) < max_steps + len(add):
            r = rankings[-1]
            if not r.significant:
                break
            best = r.best
            step(best.effect, {k: v["value"] for k, v in best.parameters.items()})
            cand = None if candidates is None else [c for c in candidates
                                                    if c not in cur_params.effects]
            rankings.append(rank_effects(meas, cur_params, candidates=cand, refit=refit,
                                         horizon=hz, base=cur_fit, weights=weights,
                                         evidence=evidence, progress=progress))
    last = rankings[-1]
    prob_f = FitProblem(meas, cur_params, horizon=hz, weights=weights)
    ra_f = residual_analysis(meas, problem=prob_f, fit=cur_fit)
    proposed = [last.best.effect] if (last.significant and last.best) else []
    missing = list(dict.fromkeys(found_significant + [e for e in add if e not in
                                                      found_significant] + proposed))
    significant = bool(found_significant or proposed)
    if not significant:
        reason = last.reason if not add else (
            f"added {', '.join(add)} on request, but it did not improve the information "
            f"criterion significantly; " + last.reason)
    else:
        parts = []
        if found_significant:
            parts.append(f"found and added {', '.join(found_significant)} (fit "
                         + ", ".join(f"{k} {initial.fit_percent[k]:.2f} -> "
                                     f"{cur_fit.fit_percent[k]:.2f} %"
                                     for k in cur_fit.fit_percent) + ")")
        if proposed:
            c = last.best
            parts.append(f"proposed: {c.effect} (score {c.score:.1f}): {c.explanation}"
                         + (f"; collinear with {', '.join(c.collinear_with)}"
                            if c.collinear_with else ""))
        if not last.significant:
            parts.append("after that nothing significant is missing")
        reason = "; ".join(parts)
    verdict = {"missing": missing, "significant": significant, "reason": reason,
               "added": added, "proposed": proposed,
               "criterion": f"score = dV/tau + k ln(N/tau) < {SCORE_THRESHOLD:g} and residual "
                            f"variance reduced by >= {100 * MIN_IMPROVEMENT:g} %"}
    settings = {"add": list(add), "auto": bool(auto), "refit": refit, "max_steps": max_steps,
                "weights": weights, "score_threshold": SCORE_THRESHOLD,
                "min_improvement": MIN_IMPROVEMENT}
    return DiagnoseResult(measurement=meas, params_initial=params, params_final=cur_params,
                          horizon=hz.to_dict(meas.dt), initial=initial, initial_residuals=ra0,
                          ranking=first, rankings=rankings, iterations=iterations,
                          verdict=verdict, final=cur_fit, final_residuals=ra_f,
                          settings=settings, timing_s=time.perf_counter() - t_start,
                          problems={"initial": prob0, "final": prob_f})

