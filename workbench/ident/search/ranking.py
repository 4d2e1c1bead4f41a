"""Which physical effect is missing: rank the candidates of the effect library.

Every effect of the library not yet in the model is added in turn and its parameters are
refitted quickly (with the initial state and any nominal parameters the user frees),
from one or a few starting guesses; by default each nominal value the data can identify
(:func:`parameter_candidates`: ``plant.a``, ``plant.T1``, the model's friction values) is
a candidate too, refitted alone on the same score. The score is the change of the Bayesian
information criterion computed with the effective sample size of the candidate's
residual (see :mod:`workbench.ident.fitting.problem`)::

    score = dV / tau + k ln(N / tau),   dV = sum_c N ln(sigma_c^2 / sigma_c0^2)

(``k`` the candidate's number of fitted parameters, ``tau`` the integrated
autocorrelation time of its residual); more negative is better. A candidate is
*significant* when ``score < -10`` (very strong evidence on the BIC scale) and it
lowers the residual variance by at least 1 % (geometric mean over the channels).
When no candidate is significant the verdict is "nothing significant is missing".

Candidates whose corrections of the model output are nearly parallel (correlation
> 0.95) and whose fits the information criterion does not separate (compared with
each other on one autocorrelation time, by at most ``-SCORE_THRESHOLD``) cannot be
told apart on the data; they are reported as collinear instead of picking one at
random. When the best candidate is an effect collinear with a significant refit of a
given value (``actuator_lag`` and ``plant.T1``), the refit is ranked first: it adds
nothing to the model.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from dataclasses import dataclass, field, replace

import numpy as np

from workbench.errors import ParameterError, SolverError
from workbench.files import format_table
from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.model import pendulum_model
from workbench.ident.fitting.fitpool import fit_threads, in_threads
from workbench.ident.fitting.problem import FitProblem, FitResult, Horizon
from workbench.ident.evidence.residuals import residual_analysis
from workbench.model.effects import DEFAULT_LIBRARY, Effect, EffectLibrary
from workbench.model.params import Parameters
from workbench.status import RankingStatus
from workbench.protocol import ResultProtocol
from workbench.parallel import one_blas_thread

SCORE_THRESHOLD = -10.0
MIN_IMPROVEMENT = 0.01
COLLINEAR_CORR = 0.95


@dataclass
class Candidate(ResultProtocol):
    """One candidate effect after its quick refit.

    Attributes
    ----------
    effect : str
    status : RankingStatus
        ``RANKED``, ``NOT_EXCITED``, ``NOT_IDENTIFIABLE`` or ``FAILED``.
    score : float
        BIC change with the effective sample size (more negative is better).
    delta_bic : float
        Plain BIC change with N samples.
    delta_fit_percent : float
        Change of the fit percent, averaged over the fitted outputs.
    delta_fit_by_output, fit_percent : dict of str to float
    improvement : float
        Relative reduction of the residual variance (geometric mean over channels).
    parameters : dict
        Fitted effect parameters: value, stderr, ci95, unit.
    explanation : str
    significant : bool
    collinear_with : list of str
    reason : str
        Why a candidate was skipped or failed.
    converged : bool
        Whether the quick fit converged within its evaluations; where it did not, its
        intervals are not shown (the loop's refit, continued, decides).
    fit : FitResult or None
        The candidate's quick refit, kept without ``outputs`` and ``states`` (None):
        on long runs a ranking holds many fits, and the residuals say everything the
        loop uses (the outputs are the measurements minus them).
    """

    effect: str
    status: RankingStatus = RankingStatus.RANKED
    score: float = float("nan")
    delta_bic: float = float("nan")
    delta_fit_percent: float = float("nan")
    delta_fit_by_output: dict[str, float] = field(default_factory=dict)
    fit_percent: dict[str, float] = field(default_factory=dict)
    improvement: float = float("nan")
    parameters: dict[str, dict] = field(default_factory=dict)
    explanation: str = ""
    significant: bool = False
    collinear_with: list[str] = field(default_factory=list)
    parameter_correlations: list[str] = field(default_factory=list)
    reason: str = ""
    fit: FitResult | None = field(default=None, repr=False)
    converged: bool = True

    def to_dict(self) -> dict:
        return {"effect": self.effect, "status": self.status, "score": self.score,
                "delta_bic": self.delta_bic, "delta_fit_percent": self.delta_fit_percent,
                "delta_fit_by_output": self.delta_fit_by_output,
                "fit_percent": self.fit_percent, "improvement": self.improvement,
                "parameters": self.parameters, "explanation": self.explanation,
                "significant": self.significant, "collinear_with": self.collinear_with,
                "parameter_correlations": self.parameter_correlations, "reason": self.reason,
                "converged": self.converged}


@dataclass
class Ranking:
    """Candidates best first, the skipped ones, and the conclusion.

    Attributes
    ----------
    base : FitResult
        The model before any candidate (the reference of every score).
    candidates : list of Candidate
        Ranked, best (most negative score) first.
    skipped : list of Candidate
        Not excited, not identifiable or failed, with the reason.
    significant : bool
    reason : str
    """

    base: FitResult
    candidates: list[Candidate]
    skipped: list[Candidate]
    significant: bool
    reason: str
    horizon: str = ""

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates else None

    def to_list(self) -> list[dict]:
        return [c.to_dict() for c in self.candidates] + [c.to_dict() for c in self.skipped]

    def table(self) -> str:
        """A table a person can read (one line per candidate, best first)."""
        rows = []
        for i, c in enumerate(self.candidates, 1):
            pars = ", ".join(f"{k if v.get('refitted_with') else k.split('.', 1)[-1]}="
                             f"{v['value']:.4g}"
                             + (f"+-{1.96 * v['stderr']:.2g}" if c.converged else "")
                             for k, v in c.parameters.items())
            if not c.converged and pars:
                pars += " (quick fit not converged)"
            ev = c.explanation if c.significant or i <= 3 else ""
            if c.collinear_with:
                ev += f" [cannot be told apart from {', '.join(c.collinear_with)}]"
            if c.parameter_correlations:
                ev += " [collinear estimates: " + "; ".join(c.parameter_correlations) + "]"
            rows.append({"#": i, "effect": c.effect, "score": f"{c.score:.1f}",
                         "dfit %": f"{c.delta_fit_percent:+.2f}",
                         "sig": "yes" if c.significant else "no", "parameters": pars,
                         "evidence": ev})
        for c in self.skipped:
            rows.append({"#": "-", "effect": c.effect, "score": "", "dfit %": "",
                         "sig": c.status, "parameters": "", "evidence": c.reason})
        out = format_table(rows, ["#", "effect", "score", "dfit %", "sig", "parameters",
                                  "evidence"], {"parameters": 34, "evidence": 60})
        return out + "\n" + self.reason


def _effect_params(prob: FitProblem, effect: str, quick: bool) -> list[str]:
    eff = prob.model.library.get(effect)
    names = [ps.name for ps in eff.params]
    if quick and eff.quick is not None:
        names = [n for n in names if n in eff.quick]
    return [f"{effect}.{n}" for n in names]


def _unit(name: str, library: EffectLibrary) -> str:
    """The unit of an ``"<effect>.<param>"`` quantity (the effect of ``library``)."""
    e, pn = name.split(".", 1)
    return {ps.name: ps.unit for ps in library.get(e).params}.get(pn, "")


def _partner_note(partners: Sequence[str], fit: FitResult, prob: FitProblem) -> str:
    """The given friction values a candidate's fit moved (see :func:`friction_partners`)."""
    moved = []
    for nm in partners:
        v0, v = prob.current(nm), fit.value(nm)
        moved.append(f"{nm} {v0:.4g} -> {v:.4g}")
    return ("; fitted with the given friction refitted: " + ", ".join(moved)) if moved else ""


def _param_report(fit: FitResult, effect: str, library: EffectLibrary) -> dict[str, dict]:
    eff = library.get(effect)
    units = {ps.name: ps.unit for ps in eff.params}
    out = {}
    for nm, d in fit.parameters().items():
        if nm.startswith(effect + "."):
            out[nm] = {**d, "unit": units.get(nm.split(".", 1)[1], "")}
    return out


def friction_partners(effect: str, params: Parameters, fixed: Sequence[str] = ()
                      ) -> list[str]:
    """The given values a candidate is fitted together with, so that laws compete.

    A joint-torque candidate (a second friction law) fitted beside the model's joint-torque
    effects at their given values can only add torque: on a 60 s free swing whose given
    viscous ``b`` is too large, Coulomb's quick fit went to ``m_R0 = 9e-8`` and quadratic
    drag to ``c = 2.7e-7``, because the right model has *less* viscous friction. Freeing
    the given law's amplitudes (the parameters with a null value: ``joint_viscous.b``,
    ``joint_coulomb.m_R0``) lets the new law replace the old, not only add to it. They
    count in the candidate's number of parameters, so "Coulomb with ``b`` refitted" is
    scored against "``b`` refitted alone" (a parameter candidate) on equal terms.

    Parameters
    ----------
    effect : str
        The candidate.
    params : Parameters
        The current model.
    fixed : sequence of str
        Quantities already estimated in every fit (``--refit`` and values found off):
        not counted twice.

    Returns
    -------
    list of str
        ``"<effect>.<param>"`` names (empty for a candidate that is not a joint torque).
    """
    lib = params.library
    if lib.get(effect).entry != "joint_torque":
        return []
    return [f"{e}.{pn}" for e in params.effects if e != effect
            and lib.get(e).entry == "joint_torque"
            for pn in lib.get(e).null if f"{e}.{pn}" not in fixed]


def fit_candidate(meas: Measurement, params: Parameters, base: FitResult, effect: str,
                  weights: dict[str, float], horizon: Horizon | str | int | None,
                  refit: Sequence[str] = (), evidence: dict[str, float] | None = None,
                  quick: bool = True, max_nfev: int = 25,
                  mask: np.ndarray | None = None) -> tuple[FitResult, FitProblem]:
    """Add ``effect`` to the model of ``params`` and refit its parameters.

    Returns the best fit over the effect's starting guesses and its problem.
    """
    eff = params.library.get(effect)
    effects = tuple(params.effects) + (effect,)
    # ranked on the current model's integration grid: the quick fit only orders the
    # candidates; the step that adds one (refit, held-out test) integrates as finely as
    # the candidate needs (an acceleration limit: 0.5 ms sub-steps, ten per sample at
    # 200 Hz on every candidate of a null run otherwise)
    n_sub = pendulum_model(tuple(params.effects), params.library).substeps(meas.dt)
    prob = FitProblem(meas, params, effects=effects, horizon=horizon, weights=weights,
                      mask=mask, n_sub=n_sub)
    # start from the base fit's nominal values, effect values and initial state
    theta = prob.theta0.copy()
    for j, (en, pn) in enumerate(prob.model.theta_layout):
        if en != effect:
            theta[j] = base.theta[list(_layout_of(base, params)).index((en, pn))]
    x0 = prob.x0_guess.copy()
    x0[:4] = base.x0[:4]
    names = (prob.x0_names() + list(refit) + friction_partners(effect, params, refit)
             + _effect_params(prob, effect, quick))
    best = None
    for st in eff.starts(evidence or {}):
        # parameters outside the quick fit keep their start through ``th``
        start = {f"{effect}.{k}": v for k, v in st.items() if f"{effect}.{k}" in names}
        th = theta.copy()
        for k, v in st.items():
            th[prob.model.theta_index(effect, k)] = v
        # from the base fit's initial state, or the one read off the data where the
        # base's is far off (FitProblem.better_state)
        xs = prob.better_state([x0, prob.x0_guess], p=base.p, theta=th)
        try:
            fr = prob.fit(names, start=start, p=base.p, theta=th, x0=xs, max_nfev=max_nfev,
                          alternations=0)
        except SolverError:
            continue
        if best is None or fr.V < best.V:
            best = fr
    if best is None:
        raise SolverError(f"every fit of {effect} diverged")
    return _own(prob, best, max_nfev), prob


def _own(prob: FitProblem, fit: FitResult, max_nfev: int) -> FitResult:
    """A candidate's quick fit repeated on restart states fitted under its own model and
    in its own maximum-likelihood weights (:meth:`FitProblem.alternate`), so that every
    candidate, effect or nominal value, is scored as the base fit is: on its own terms."""
    return prob.alternate(fit, max_nfev=max_nfev, alternations=prob.alternations,
                          weights=ml_weights(fit, prob, prob.mask))


def _layout_of(fit: FitResult, params: Parameters):
    return pendulum_model(fit.effects, params.library).theta_layout


def score_against(base: FitResult, fr: FitResult, k: int) -> dict[str, float]:
    """Score of a candidate fit against the base fit (see module docstring)."""
    dV = fr.V - base.V
    tau = max(fr.tau, 1.0)
    n = fr.n_samples
    nch = max(1, len(fr.sigma2))
    return {"score": float(dV / tau + k * np.log(n / tau)),
            "delta_bic": float(dV + k * np.log(n)),
            "improvement": float(1.0 - np.exp(dV / (n * nch)))}


def applicable(effect: str, meas: Measurement, model_effects: Iterable[str],
               library: EffectLibrary = DEFAULT_LIBRARY
               ) -> tuple[bool, RankingStatus | str, str]:
    """Whether a candidate can be tested on these data: (ok, status, reason); the status
    is ``""`` when it can (the candidate looked up in ``library``)."""
    eff = library.get(effect)
    exc = meas.excited()
    if not eff.identifiable:
        return False, RankingStatus.NOT_IDENTIFIABLE, eff.why_not
    if eff.needs == "input" and not (exc["u"] and exc["x"]):
        return False, RankingStatus.NOT_EXCITED, ("the carriage does not move in these "
                                                  "data, so the input path cannot be tested")
    if eff.needs == "x" and not exc["x"]:
        return False, RankingStatus.NOT_EXCITED, "x is not measured or constant"
    return True, "", ""


def parameter_candidates(meas: Measurement, params: Parameters,
                         refit: Sequence[str] = ()) -> list[str]:
    """Nominal values the data can identify, as candidates: ``plant.a``, ``plant.T1``
    (only when the carriage moves: T1 acts through it) and the parameters of the
    model's effects that have a null value (``joint_viscous.b``, ``joint_coulomb.m_R0``);
    those freed in ``refit`` are left out."""
    exc = meas.excited()
    out = []
    for k in ("a", "T1"):
        if k in refit or (k == "T1" and not (exc["u"] and exc["x"])):
            continue
        out.append(f"plant.{k}")
    for e in params.effects:
        for pn in params.library.get(e).null:
            if f"{e}.{pn}" not in refit:
                out.append(f"{e}.{pn}")
    return out


def free_name(candidate: str) -> str:
    """The quantity a parameter candidate frees (``plant.a`` -> ``a``)."""
    return candidate.split(".", 1)[1] if candidate.startswith("plant.") else candidate


def is_parameter(candidate: str, params: Parameters) -> bool:
    return candidate.startswith("plant.") or (
        "." in candidate and candidate.split(".", 1)[0] in params.effects)


def fit_parameter(meas: Measurement, params: Parameters, base: FitResult, name: str,
                  weights: dict[str, float], horizon: Horizon | str | int | None,
                  refit: Sequence[str] = (), max_nfev: int = 25,
                  mask: np.ndarray | None = None) -> tuple[FitResult, FitProblem]:
    """Refit one nominal value (``plant.a``) or model effect value on the base fit."""
    prob = FitProblem(meas, params, horizon=horizon, weights=weights, mask=mask)
    names = prob.x0_names() + list(refit) + [free_name(name)]
    st = {nm: v for nm, v in zip(base.names, base.values) if nm in names}
    fr = prob.fit(names, start=st, p=base.p, theta=base.theta, x0=base.x0,
                  max_nfev=max_nfev, alternations=0)
    return _own(prob, fr, max_nfev), prob


@one_blas_thread
def rank_effects(meas: Measurement, params: Parameters,
                 candidates: Sequence[str] | None = None, refit: Sequence[str] = (),
                 horizon: Horizon | str | int | None = None, base: FitResult | None = None,
                 weights: dict[str, float] | None = None, evidence: dict | None = None,
                 progress: bool = False, max_nfev: int = 25, mask: np.ndarray | None = None,
                 parameters: bool = True, n_jobs: int | None = None,
                 library: EffectLibrary | None = None) -> Ranking:
    """Rank the candidate effects by how much of the misfit each explains.

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        The current model (its effects are not candidates).
    candidates : sequence of str, optional
        Effects to try (default: every effect of the library not in the model).
    refit : sequence of str
        Nominal parameters (``a``, ``T1``, ...) freed in every fit.
    horizon : see :func:`~workbench.ident.fitting.problem.choose_horizon`
    base : FitResult, optional
        Fit of the current model (computed when not given).
    weights : dict, optional
        Channel weights (default: residual RMS of the base model).
    evidence : dict, optional
        Residual-analysis evidence for starting guesses and explanations.
    progress : bool
        Show a progress bar over the candidates (tqdm, on stderr).
    max_nfev : int
        Evaluations allowed to each candidate's quick fit.
    mask : array_like of bool, shape (N,), optional
        Samples the fits use (default all; :func:`~workbench.ident.search.diagnose.diagnose`
        passes its training part and keeps the rest for the held-out confirmation).
    parameters : bool
        Also rank refits of the nominal values (:func:`parameter_candidates`) on the
        same score: "plant.a is off by ..." against "an effect is missing" (default;
        ``False`` ranks the effects only).
    n_jobs : int or None
        Candidates fitted at once, each in a thread (CasADi evaluates without holding
        the GIL). None: as many as :func:`~workbench.ident.fitting.fitpool.fit_threads` allows
        (the cores, and the fits of this run the memory budget holds); 1: one after the
        other. The ranking is the same either way.
    library : EffectLibrary, optional
        The effects to choose from (default ``params.library``, which is
        :data:`~workbench.model.effects.DEFAULT_LIBRARY` unless the set was given
        another); it must hold the model's effects.

    Returns
    -------
    Ranking

    Raises
    ------
    OptionError
        ``n_jobs`` not None or a positive integer.
    """
    n_threads = fit_threads(n_jobs, meas.n)    # checked before any fit
    if library is not None:
        params = params.with_library(library)
    lib = params.library
    refit = list(refit)
    if base is None or weights is None:
        base, weights, prob0 = fit_base(meas, params, refit=refit, horizon=horizon,
                                        mask=mask)
    else:
        prob0 = FitProblem(meas, params, horizon=horizon, weights=weights, mask=mask)
    if evidence is None:
        evidence = residual_analysis(meas, problem=prob0, fit=base).evidence
    if candidates is None:
        candidates = [e for e in lib.names() if e not in params.effects]
    else:
        for c in candidates:
            lib.get(c)
            if c in params.effects:
                raise ParameterError(f"candidate {c!r} is already in the model")

    def rank_parameter(c: str) -> Candidate:
        try:
            fr, prob = fit_parameter(meas, params, base, c, weights, prob0.horizon, refit,
                                     max_nfev=max_nfev, mask=mask)
        except SolverError as exc:
            return Candidate(effect=c, status=RankingStatus.FAILED, reason=str(exc))
        sc = score_against(base, fr, 1)
        dfit = {nm: fr.fit_percent[nm] - base.fit_percent[nm] for nm in fr.fit_percent}
        fn = free_name(c)
        v, v0 = fr.value(fn), prob.current(fn)
        d = fr.parameters()[fn]
        return Candidate(
            effect=c, score=sc["score"], delta_bic=sc["delta_bic"],
            delta_fit_percent=float(np.mean(list(dfit.values()))), delta_fit_by_output=dfit,
            fit_percent=dict(fr.fit_percent), improvement=sc["improvement"],
            parameters={c: {**d, "unit": ""}},
            explanation=(f"{c} is off by {100 * (v / v0 - 1):+.1f} % ({v:.4g} fitted against "
                         f"{v0:.4g} given)") if v0 else f"{c} = {v:.4g} (given 0)",
            significant=bool(sc["score"] < SCORE_THRESHOLD
                             and sc["improvement"] >= MIN_IMPROVEMENT), fit=_slim(fr),
            converged=bool(fr.success))

    def rank_effect(c: str) -> Candidate:
        ok, status, why = applicable(c, meas, params.effects, lib)
        if not ok:
            return Candidate(effect=c, status=status, reason=why)
        try:
            fr, prob = fit_candidate(meas, params, base, c, weights, prob0.horizon, refit,
                                     evidence, quick=True, max_nfev=max_nfev, mask=mask)
        except SolverError as exc:
            return Candidate(effect=c, status=RankingStatus.FAILED, reason=str(exc))
        partners = friction_partners(c, params, refit)
        k = len(_effect_params(prob, c, True)) + len(partners)
        sc = score_against(base, fr, k)
        dfit = {nm: fr.fit_percent[nm] - base.fit_percent[nm] for nm in fr.fit_percent}
        pars = _param_report(fr, c, lib)
        fitted = fr.parameters()
        pars.update({nm: {**fitted[nm], "unit": _unit(nm, lib), "refitted_with": c}
                     for nm in partners})
        values = {nm.split(".", 1)[1]: float(fr.theta[prob.model.theta_index(c, nm.split(".", 1)[1])])
                  for nm in [f"{c}.{ps.name}" for ps in lib.get(c).params]}
        cand = Candidate(effect=c, score=sc["score"], delta_bic=sc["delta_bic"],
                         delta_fit_percent=float(np.mean(list(dfit.values()))),
                         delta_fit_by_output=dfit, fit_percent=dict(fr.fit_percent),
                         improvement=sc["improvement"], parameters=pars,
                         explanation=lib.get(c).explain(values, evidence)
                         + _consistency_note(lib.get(c), values, evidence)
                         + _partner_note(partners, fr, prob),
                         significant=bool(sc["score"] < SCORE_THRESHOLD
                                          and sc["improvement"] >= MIN_IMPROVEMENT),
                         fit=_slim(fr), converged=bool(fr.success))
        # strongly correlated estimates inside the candidate's fit
        for i in range(len(fr.names)):
            for j in range(i + 1, len(fr.names)):
                cij = fr.corr[i, j]
                if np.isfinite(cij) and abs(cij) > 0.99 and not (
                        fr.names[i].startswith("x0.") and fr.names[j].startswith("x0.")):
                    cand.parameter_correlations.append(
                        f"{fr.names[i]} and {fr.names[j]} correlate at {cij:+.3f}")
        return cand

    jobs = ([(rank_parameter, c) for c in (parameter_candidates(meas, params, refit)
                                           if parameters else [])]
            + [(rank_effect, c) for c in candidates])
    ranked, skipped = [], []
    # in the candidates' order whatever the threads' order: the same ranking, ties included
    for cand in in_threads(jobs, n_threads, progress=progress):
        (ranked if cand.status == RankingStatus.RANKED else skipped).append(cand)
    ranked.sort(key=lambda c: c.score)
    _collinearity(base, ranked, weights)
    # of candidates the data cannot tell apart, a refit of a given value comes first: it
    # explains the same misfit with nothing added to the model (actuator_lag and plant.T1
    # reach the same score to the digit: which was first was the order of the loop)
    if ranked and ranked[0].collinear_with and not is_parameter(ranked[0].effect, params):
        twins = [c for c in ranked if c.effect in ranked[0].collinear_with
                 and is_parameter(c.effect, params) and c.significant]
        if twins:
            ranked.remove(twins[0])
            ranked.insert(0, twins[0])
    significant = bool(ranked and ranked[0].significant)
    if significant:
        top = ranked[0]
        reason = (f"{top.effect} explains the misfit best (score {top.score:.1f} < "
                  f"{SCORE_THRESHOLD:g}, residual variance -{100 * top.improvement:.1f} %): "
                  f"{top.explanation}")
        if top.collinear_with:
            reason += (f". It cannot be told apart from {', '.join(top.collinear_with)} on "
                       f"these data (their corrections of the output are collinear)")
    else:
        best = ranked[0] if ranked else None
        reason = ("nothing significant is missing: no candidate improves the information "
                  f"criterion by more than {-SCORE_THRESHOLD:g}")
        if best is not None:
            reason += (f" (best: {best.effect}, score {best.score:.1f}, residual variance "
                       f"-{100 * max(best.improvement, 0):.2f} %)")
    return Ranking(base=base, candidates=ranked, skipped=skipped, significant=significant,
                   reason=reason, horizon=prob0.horizon.describe(meas.dt))


def _consistency_note(effect: Effect, values: dict, evidence: dict) -> str:
    """A comment where an explanation quotes two numbers that disagree: the residual
    acceleration jump of the model's equation error and the jump the fitted friction
    makes (``-2 P / J`` with ``P`` the effect's ``jump_param``: ``m_R0`` for dry
    friction, ``dF`` for Stribeck)."""
    J = evidence.get("J")
    jump = evidence.get("acc_jump")
    if not J or jump is None or not np.isfinite(jump):
        return ""
    if effect.jump_param is None:
        return ""
    fitted = -2.0 * values.get(effect.jump_param, 0.0) / J
    if fitted == 0 or (np.sign(fitted) == np.sign(jump) and 0.5 <= jump / fitted <= 2.0):
        return ""
    return (f" [the residual jump ({jump:.3g} rad/s^2) and the fitted one ({fitted:.3g} "
            f"rad/s^2) disagree: the residual jump is read off smoothed derivatives of the "
            f"data and carries everything else the model misses, the fitted one is the "
            f"effect alone; the fit and the held-out test decide, not the jump]")


def _slim(fit: FitResult) -> FitResult:
    """The fit without its N-long ``outputs`` and ``states`` (see :class:`Candidate`)."""
    return replace(fit, outputs=None, states=None)


def _indistinct(a: Candidate, b: Candidate) -> bool:
    """Whether the data prefer neither of two candidates: their fits' information
    criterion, compared directly, differs by at most ``-SCORE_THRESHOLD``.

    The two fits are compared on ``(V_a - V_b) / tau + (k_a - k_b) ln(N / tau)`` with
    ``tau`` the larger of their residuals' autocorrelation times and ``k`` the fitted
    parameters, not on their scores against the base: each score divides by its own
    ``tau``, so two fits with the same residual can score hundreds apart when their
    ``tau`` differ. Example: an angle offset and an angle scale error near the hanging
    position, ``truth_run("hanging", 11100, "angle_offset", 1, rates=(200, 500),
    max_samples=5000)`` ranked by ``diagnose(meas, model, auto=True)``: scores -3301 and
    -2774 (``tau`` 1.0 and 1.19) for ``V`` changes of -3308.5 and -3301.1 (see
    ``tests/test_ident_kinds.py::test_offset_and_scale_one_finding_when_close``).
    """
    fa, fb = a.fit, b.fit
    tau = max(fa.tau, fb.tau, 1.0)
    ka = len(a.parameters) or 1
    kb = len(b.parameters) or 1
    d = (fa.V - fb.V) / tau + (ka - kb) * np.log(fa.n_samples / tau)
    return bool(abs(d) <= -SCORE_THRESHOLD)


def _collinearity(base: FitResult, ranked: list[Candidate], weights) -> None:
    """Mark candidates whose output corrections are nearly parallel (correlation above
    :data:`COLLINEAR_CORR`) and between whose fits the data do not decide
    (:func:`_indistinct`)."""
    imp = [c for c in ranked if c.score < 0 and c.fit is not None]
    if len(imp) < 2:
        return
    ch = [i for i, nm in enumerate(("alpha", "x")) if nm in base.fit_percent]
    w = np.array([weights[nm] for nm in ("alpha", "x") if nm in base.fit_percent])
    vecs = {}
    for c in imp:
        # the candidate's correction of the outputs: its residual change
        d = (base.residuals[:, ch] - c.fit.residuals[:, ch]) / w
        vecs[c.effect] = d.ravel()
    for i, a in enumerate(imp):
        for b in imp[i + 1:]:
            va, vb = vecs[a.effect], vecs[b.effect]
            den = np.linalg.norm(va) * np.linalg.norm(vb)
            if den == 0:
                continue
            corr = float(va @ vb / den)
            if corr > COLLINEAR_CORR and _indistinct(a, b):
                a.collinear_with.append(b.effect)
                b.collinear_with.append(a.effect)


MAX_REWEIGHT = 5


def ml_weights(fit: FitResult, prob: FitProblem,
               mask: np.ndarray | None = None) -> dict[str, float]:
    """Channel weights of maximum likelihood for ``fit``: each fitted channel's residual
    RMS over ``mask`` (default: the whole run), at least its noise level
    (:func:`~workbench.ident.evidence.residuals.noise_level`) [rad, m]."""
    m = slice(None) if mask is None else mask
    return {nm: max(float(np.sqrt(np.mean(fit.residuals[m, i] ** 2))),
                    prob.meas.noise_std(nm), 1e-12)
            for i, nm in zip(prob.channels, prob.channel_names)}


def weights_settled(new: dict[str, float], old: dict[str, float]) -> bool:
    """Whether every channel weight changed by less than 10 %."""
    return all(abs(np.log(new[k] / old[k])) < np.log(1.1) for k in new)


def fit_base(meas: Measurement, params: Parameters, refit: Sequence[str] = (),
             horizon: Horizon | str | int | None = None, max_nfev: int = 40,
             mask: np.ndarray | None = None) -> tuple[FitResult, dict[str, float], FitProblem]:
    """Fit the current model (initial state and freed nominal parameters) and derive
    the channel weights (residual RMS, at least the noise level).

    Returns
    -------
    fit : FitResult
    weights : dict of str to float
    problem : FitProblem
    """
    prob = FitProblem(meas, params, horizon=horizon, mask=mask)
    names = prob.x0_names() + list(refit)
    fr = prob.fit(names, max_nfev=max_nfev)
    # reweighting towards maximum likelihood of the multi-output model: each channel's
    # weight is its residual RMS (at least its noise level), repeated until the weights
    # settle (a first fit with the outputs' spread as weights trades one channel's
    # fit for the other's; with profiled window states that trade leaks the angle's
    # noise into the position residual)
    weights = None
    for _ in range(MAX_REWEIGHT):
        new = ml_weights(fr, prob, prob.mask)
        settled = weights is not None and weights_settled(new, weights)
        weights = new
        if settled:
            break
        prob = FitProblem(meas, params, horizon=prob.horizon, weights=weights, mask=mask)
        fr = prob.fit(names, start=dict(zip(names, fr.values)), p=fr.p, x0=fr.x0,
                      max_nfev=max_nfev)
    return fr, weights, prob


__all__ = ["COLLINEAR_CORR", "Candidate", "MAX_REWEIGHT", "MIN_IMPROVEMENT", "Ranking",
           "SCORE_THRESHOLD", "applicable", "fit_base", "fit_candidate", "fit_parameter",
           "free_name", "is_parameter", "ml_weights", "parameter_candidates", "rank_effects",
           "score_against", "weights_settled"]
