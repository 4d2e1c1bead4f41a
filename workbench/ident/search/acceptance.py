"""The acceptance tests of the diagnose loop: when a candidate is added to the model.

Each test is a named check object with its threshold: called with the :class:`Trial` of
one candidate (its refit, score, held-out confirmation and the current residual against
the noise), it returns a :class:`Verdict` (passed or not, and why not, in words). A
candidate is accepted when every check of :data:`ACCEPTANCE` passes; the reasons of the
failed ones, in the order of :data:`ACCEPTANCE`, are the step's ``why_not``
(``docs/diagnose.md``, "Confirmed on held-out data").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from workbench.ident.fitting.problem import FitResult
from workbench.ident.search.ranking import MIN_IMPROVEMENT, SCORE_THRESHOLD
from workbench.ident.search.refit import RefitResult
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary

#: a candidate is tested only while the current residual RMS of at least one output is
#: above this many times its noise level (below it an "improvement" fits the encoder's
#: quantisation, not the plant)
NOISE_RATIO = 1.1


@dataclass(frozen=True)
class Trial:
    """What the acceptance tests see of one candidate.

    Attributes
    ----------
    candidate : str
        The effect, or the nominal value (``plant.a``, ``<effect>.<param>``).
    refit : RefitResult
        Its refit on the training blocks.
    converged : bool
        Whether the refit converged and was kept.
    score : dict
        ``score``, ``delta_bic`` and ``improvement`` against the current fit (None
        each when the refit did not converge).
    heldout : dict
        The held-out confirmation (:func:`~workbench.ident.evidence.confirm.confirm`).
    residual_to_noise : dict
        The current model's residual RMS on the training blocks over the noise level,
        per output.
    max_nfev : int
        Evaluations per pass the refit was allowed.
    null_value : float or None
        For a nominal value: the given value its interval must exclude; None for an
        effect (its parameters' null values, from the library).
    free_name : str or None
        For a nominal value: its name among the fitted quantities.
    library : EffectLibrary
        The effect library (the null values of an effect's parameters).
    """

    candidate: str
    refit: RefitResult
    converged: bool
    score: dict
    heldout: dict
    residual_to_noise: dict[str, float]
    max_nfev: int
    null_value: float | None = None
    free_name: str | None = None
    library: EffectLibrary = field(default=DEFAULT_LIBRARY, repr=False)


@dataclass(frozen=True)
class Verdict:
    """One acceptance test's answer: ``passed``, and ``reasons`` (in words) when not."""

    name: str
    passed: bool
    reasons: tuple[str, ...] = ()


def resolution_why(br: dict, alpha: float) -> str:
    """Why a candidate that fits the quantisation is refused (see
    :func:`~workbench.ident.evidence.confirm.confirm`)."""
    return (f"its held-out error beyond the encoders' resolution rises ({br['before']:.4g} "
            f"-> {br['after']:.4g}, one-sided p = {br['p_rise']:.2g} < {alpha:g}): it "
            f"lowers the error inside the measured quantisation cells by predicting outputs "
            f"the encoders rule out, which is how a wrong model fits the quantisation error "
            f"that the controller feeds back into the input")


def ci_excludes(fit: FitResult, name: str, v0: float, what: str) -> tuple[bool, list[str]]:
    """Whether the 95 % interval of ``name`` is finite and excludes ``v0`` (``what`` in
    words); the reason in words when not."""
    j = fit.names.index(name)
    lo, hi = fit.ci95[j]
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo <= v0 <= hi:
        return False, [f"{name} = {fit.values[j]:.4g}, 95 % interval [{lo:.4g}, {hi:.4g}] "
                       f"includes {what}"]
    return True, []


def ci_excludes_null(fit: FitResult, effect: str, library: EffectLibrary = DEFAULT_LIBRARY
                     ) -> tuple[bool, list[str]]:
    """Whether every parameter of ``effect`` (of ``library``) that has a null value has a
    95 % interval excluding it (and a finite standard error); the offending ones in
    words."""
    eff = library.get(effect)
    bad = []
    for pn, v0 in eff.null.items():
        nm = f"{effect}.{pn}"
        if nm not in fit.names:
            continue
        j = fit.names.index(nm)
        lo, hi = fit.ci95[j]
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo <= v0 <= hi:
            bad.append(f"{nm} = {fit.values[j]:.4g}, 95 % interval [{lo:.4g}, {hi:.4g}] "
                       f"includes the null value {v0:g}")
    return not bad, bad


@dataclass(frozen=True)
class AboveNoiseFloor:
    """The current residual is above its noise level in at least one output: RMS above
    ``threshold`` times the noise (else nothing is left to explain)."""

    name: str = "above_noise_floor"
    threshold: float = NOISE_RATIO

    def __call__(self, trial: Trial) -> Verdict:
        ratio = trial.residual_to_noise
        if any(v > self.threshold for v in ratio.values()):
            return Verdict(self.name, True)
        return Verdict(self.name, False, (
            "the residual of the current model is at its noise level ("
            + ", ".join(f"{nm} RMS {v:.3g} x the noise" for nm, v in ratio.items())
            + f", needs > {self.threshold:g} in one output): nothing left to explain",))


@dataclass(frozen=True)
class InformationCriterion:
    """On the training blocks the information criterion improves: score below
    ``threshold`` and the residual variance down by at least ``min_improvement``
    (a refit that did not converge fails it without a reason of its own)."""

    name: str = "in_sample_significant"
    threshold: float = SCORE_THRESHOLD
    min_improvement: float = MIN_IMPROVEMENT

    def __call__(self, trial: Trial) -> Verdict:
        if not trial.converged:
            return Verdict(self.name, False)
        sc = trial.score
        if sc["score"] < self.threshold and sc["improvement"] >= self.min_improvement:
            return Verdict(self.name, True)
        return Verdict(self.name, False, (
            f"the information criterion on the training blocks does not improve "
            f"enough (score {sc['score']:.1f}, needs < {self.threshold:g}; "
            f"residual variance -{100 * max(sc['improvement'], 0):.2f} %, needs "
            f">= {100 * self.min_improvement:g} %)",))


@dataclass(frozen=True)
class Converged:
    """The refit converged (after its continued passes) and was kept; where a refit that
    did not converge stopped says nothing about the effect."""

    name: str = "converged"

    def __call__(self, trial: Trial) -> Verdict:
        if trial.converged:
            return Verdict(self.name, True)
        rr = trial.refit
        return Verdict(self.name, False, (
            "the refit did not converge" + (f" ({rr.attempt.message}; "
                                            f"{rr.attempt.nfev} evaluations, at most "
                                            f"{trial.max_nfev} per pass)"
                                            if rr.attempt is not None else "")
            + ("; the start was kept" if rr.kept == "start" else ""),))


@dataclass(frozen=True)
class IntervalExcludesNull:
    """The 95 % interval (block-sandwich covariance) of each new parameter excludes the
    value at which the effect vanishes (of a nominal value: the value as given)."""

    name: str = "ci_excludes_null"

    def __call__(self, trial: Trial) -> Verdict:
        if not trial.converged:
            return Verdict(self.name, False)
        if trial.free_name is not None:
            v0 = trial.null_value
            ok, why = ci_excludes(trial.refit.after, trial.free_name, v0,
                                  f"the given value {v0:.4g}")
        else:
            ok, why = ci_excludes_null(trial.refit.after, trial.candidate, trial.library)
        return Verdict(self.name, ok, tuple(why))


@dataclass(frozen=True)
class HeldOutFalls:
    """The error on the held-out blocks falls significantly (the one-sided sign-flip
    test of :func:`~workbench.ident.evidence.confirm.confirm`, at its ``alpha``); on a free
    swing a joint-friction law also passes where its held-out error fell and the energy
    balance of the turning points needs it (``energy_confirms``,
    :func:`~workbench.ident.evidence.energy.energy_test`, at the same ``alpha``)."""

    name: str = "heldout_falls"

    def __call__(self, trial: Trial) -> Verdict:
        ho = trial.heldout
        if ho["fell"] or ho.get("energy_confirms"):
            return Verdict(self.name, True)
        if not trial.converged:
            return Verdict(self.name, False)
        en = ho.get("energy")
        energy = ""
        if en is not None:
            energy = (f"; the energy balance of {en.get('half_cycles', 0)} half cycles: "
                      + (f"one-sided p = {en['p_value']:.2g}" if en["applies"]
                         else en.get("why", "not applicable")))
        return Verdict(self.name, False, (
            f"the held-out error does not fall significantly ({ho['before']:.4g} "
            f"-> {ho['after']:.4g}, one-sided p = {ho['p_value']:.2g} over "
            f"{ho['n_blocks']} held-out blocks, needs < {ho['alpha']:g}{energy})",))


@dataclass(frozen=True)
class NoRiseBeyondResolution:
    """On a k-step-prediction run the held-out error beyond the encoders' resolution does
    not rise (a candidate that fits the quantisation is refused)."""

    name: str = "no_rise_beyond_resolution"

    def __call__(self, trial: Trial) -> Verdict:
        ho = trial.heldout
        br = ho.get("beyond_resolution")
        if br is not None and br["rose"]:
            return Verdict(self.name, False, (resolution_why(br, ho["alpha"]),))
        return Verdict(self.name, True)


#: the acceptance tests in the order their reasons are given
ACCEPTANCE: tuple[Callable[[Trial], Verdict], ...] = (
    AboveNoiseFloor(), InformationCriterion(), Converged(), IntervalExcludesNull(),
    HeldOutFalls(), NoRiseBeyondResolution())


def judge(trial: Trial, checks: Sequence[Callable[[Trial], Verdict]] = ACCEPTANCE
          ) -> dict[str, Verdict]:
    """Every check's :class:`Verdict` on ``trial``, by name, in the order of ``checks``."""
    return {v.name: v for v in (c(trial) for c in checks)}


__all__ = ["ACCEPTANCE", "AboveNoiseFloor", "Converged", "HeldOutFalls", "InformationCriterion",
           "IntervalExcludesNull", "NOISE_RATIO", "NoRiseBeyondResolution", "Trial", "Verdict",
           "ci_excludes", "ci_excludes_null", "judge", "resolution_why"]
