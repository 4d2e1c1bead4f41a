"""Add effects and refit: grey-box estimation of effect and nominal parameters.

The chosen effects' parameters, any nominal parameters the user frees (``a``, ``T1``,
``g``, ``m``) or effect parameters already in the model (``joint_coulomb.epsilon``),
and the initial state are estimated together by bounded nonlinear least squares
(scipy ``least_squares``, trust-region reflective, exact Jacobian from the
simulator's forward sensitivities: single shooting in simulation mode, multiple
shooting from measured states in prediction mode).
"""

from __future__ import annotations

from collections.abc import Sequence

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import ParameterError, SolverError
from workbench.files import format_table
from workbench.ident.evidence.compare import compare
from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.problem import FitProblem, FitResult, Horizon
from workbench.model.params import Parameters
from workbench.protocol import ResultProtocol
from workbench.parallel import one_blas_thread

#: Relative rise of the weighted cost that a refit may show and still be kept: rounding
#: (a refit that lands on the start's optimum may cost a few 1e-16 more).
COST_RTOL = 1e-12
#: Further passes of a refit that stopped at its evaluation cap, each with the same cap.
CONTINUE_PASSES = 2


@dataclass
class RefitResult(ResultProtocol):
    """Before and after a refit.

    Attributes
    ----------
    before : FitResult
        Fit of the model as given.
    after : FitResult
        The kept fit: the refit (``kept == "refit"``) or, when the refit's weighted
        cost is higher than the start's, the start (``kept == "start"``: the model
        as given, with the added effects at their null values where they have them).
    added : list of str
        Effects added to the model.
    freed : list of str
        Nominal (or existing effect) parameters that were estimated too.
    params : Parameters
        The parameter set of :attr:`after` (save with ``params.save(path)``).
    attempt : FitResult
        The refit itself, whether kept or not.
    kept : str
        ``"refit"`` or ``"start"``.
    success : bool
        Whether the least-squares refit converged (False e.g. when ``max_nfev``
        was reached); see ``attempt.message``.
    cost_before, cost_attempt : float
        Weighted cost ``sum_c sum_k (r_kc / w_c)^2`` of the start and of the refit.
    """

    before: FitResult
    after: FitResult
    added: list[str]
    freed: list[str]
    params: Parameters
    notes: list[str] = field(default_factory=list)
    attempt: FitResult | None = None
    kept: str = "refit"
    success: bool = True
    cost_before: float = float("nan")
    cost_attempt: float = float("nan")

    def table(self) -> str:
        rows = [{"output": nm, "fit before %": f"{self.before.fit_percent[nm]:.2f}",
                 "fit after %": f"{self.after.fit_percent[nm]:.2f}",
                 "NRMSE before": f"{self.before.nrmse[nm]:.4g}",
                 "NRMSE after": f"{self.after.nrmse[nm]:.4g}"}
                for nm in self.after.fit_percent]
        out = format_table(rows, ["output", "fit before %", "fit after %", "NRMSE before",
                                  "NRMSE after"])
        prow = [{"parameter": k, "value": f"{v['value']:.6g}",
                 "95 % interval": f"[{v['ci95'][0]:.4g}, {v['ci95'][1]:.4g}]"}
                for k, v in self.after.parameters().items() if not k.startswith("x0.")]
        if prow:
            out += "\n" + format_table(prow, ["parameter", "value", "95 % interval"])
        return out

    def to_dict(self) -> dict[str, Any]:
        """What was added and freed, which fit was kept, and the fits before and after."""
        return {"added": list(self.added), "freed": list(self.freed), "kept": self.kept,
                "success": bool(self.success), "cost_before": self.cost_before,
                "cost_attempt": self.cost_attempt, "notes": list(self.notes),
                "before": self.before.to_dict(), "after": self.after.to_dict()}

    def text(self) -> str:
        """The :meth:`table`: fit and NRMSE before and after, the estimates."""
        return self.table()


@one_blas_thread
def refit(meas: Measurement, params: Parameters, add: Sequence[str] = (),
          free: Sequence[str] = (), horizon: Horizon | str | int | None = None,
          weights: dict[str, float] | None = None, start: dict[str, float] | None = None,
          before: FitResult | None = None, max_nfev: int = 60,
          mask: np.ndarray | None = None) -> RefitResult:
    """Add effects to the model and estimate their parameters (and freed ones).

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        Current model.
    add : sequence of str
        Effects to add (all their parameters are estimated).
    free : sequence of str
        Further quantities to estimate: nominal ``a``, ``T1``, ``g``, ``m`` or
        ``<effect>.<param>`` of an effect in the model.
    horizon : see :func:`~workbench.ident.fitting.problem.choose_horizon`
    weights : dict, optional
        Channel weights (default: each output's std).
    start : dict, optional
        Starting values by name (e.g. from a ranking's quick fit).
    before : FitResult, optional
        Fit of the current model (computed with the initial state and ``free``
        estimated when not given).
    max_nfev : int
        Evaluations allowed to the refit.
    mask : array_like of bool, shape (N,), optional
        Samples the fit uses (default all).

    Returns
    -------
    RefitResult
    """
    add = list(add)
    for e in add:
        params.library.get(e)
        if e in params.effects:
            raise ParameterError(f"effect {e!r} is already in the model; free its "
                                 f"parameters with --refit {e}.<param> instead")
    prob0 = FitProblem(meas, params, horizon=horizon, weights=weights, mask=mask)
    free = [f for f in free]
    free_existing = [f for f in free if "." not in f or f.split(".", 1)[0] in params.effects]
    if before is None:
        before = prob0.fit(prob0.x0_names() + free_existing, max_nfev=max_nfev)
    effects = tuple(params.effects) + tuple(add)
    prob = FitProblem(meas, params, effects=effects, horizon=prob0.horizon,
                      weights=prob0.weights, mask=mask)
    lib = params.library
    names = prob.x0_names() + free + [f"{e}.{ps.name}" for e in add for ps in lib.get(e).params]
    names = list(dict.fromkeys(names))
    # starting values: the current fit for shared quantities, the start dict, defaults
    st = {nm: v for nm, v in zip(before.names, before.values) if nm in names}
    st.update(start or {})
    theta = prob.theta0.copy()
    for j, (en, pn) in enumerate(prob.model.theta_layout):
        if en in params.effects:
            theta[j] = params.effects[en][pn]
    x0 = prob.x0_guess.copy()
    x0[:4] = before.x0[:4]
    if add:
        # a new effect: start from the earlier fit's initial state or, where that one is
        # far off, from the state read off the data (FitProblem.better_state)
        th_st = theta.copy()
        for nm, v in st.items():
            kind, i = prob._decode(nm)
            if kind == "theta":
                th_st[i] = v
        x0 = prob.better_state([x0, prob.x0_guess], p=before.p, theta=th_st)
        st.update({nm: prob.current(nm, before.p, theta, x0) for nm in prob.x0_names()
                   if nm in names})
    attempt = prob.fit(names, start=st, p=before.p, theta=theta, x0=x0, max_nfev=max_nfev)
    notes = []
    # a fit stopped by the evaluation cap is continued from where it stopped: a Stribeck
    # refit at its 80-evaluation cap printed an interval of width 6e-5 on v_St, an
    # artefact of where it stopped
    passes = 1
    while not attempt.success and passes <= CONTINUE_PASSES and _capped(attempt):
        try:
            nxt = prob.fit(names, start=dict(zip(attempt.names, attempt.values)),
                           p=attempt.p, theta=attempt.theta, x0=attempt.x0, max_nfev=max_nfev)
        except SolverError:
            break
        nxt = dataclasses.replace(nxt, nfev=attempt.nfev + nxt.nfev)
        attempt, passes = nxt, passes + 1
    if passes > 1:
        notes.append(f"the refit was continued {passes - 1} time(s) after reaching its "
                     f"evaluation cap ({attempt.nfev} evaluations in all)")
    if not attempt.success:
        notes.append(f"the refit did not converge ({attempt.message}; {attempt.nfev} "
                     f"evaluations, at most {max_nfev} per pass, {passes} pass(es)): it is "
                     f"not scored, and its intervals are not reported")
    # keep the better of the refit and the start (a fit must not make things worse)
    c_before, c_attempt = _cost(prob, before), _cost(prob, attempt)
    # a tie within rounding is no rise (a null effect refitted to 0 may cost 1e-16 more,
    # and its interval, which includes 0, must be seen)
    if c_attempt <= c_before * (1 + COST_RTOL):
        return RefitResult(before=before, after=attempt, added=add, freed=free,
                           params=prob.params_with(attempt), notes=notes, attempt=attempt,
                           kept="refit", success=attempt.success, cost_before=c_before,
                           cost_attempt=c_attempt)
    notes.append(f"the refit raised the weighted cost from {c_before:.6g} to {c_attempt:.6g}: "
                 f"kept the start")
    kept_fit, kept_params = before, params
    # the start expressed in the enlarged model: added effects at their null values
    null = {f"{e}.{pn}": v for e in add for pn, v in lib.get(e).null.items()}
    if add and all(any(f"{e}.{pn}" in null for pn in [ps.name for ps in lib.get(e).params])
                   for e in add):
        st0 = {nm: v for nm, v in zip(before.names, before.values) if nm in names}
        st0.update(null)
        cand = prob.evaluate(names, [st0.get(nm, prob.current(nm, before.p, theta, x0))
                                     for nm in names], p=before.p, theta=theta, x0=x0)
        if _cost(prob, cand) <= c_before * (1 + 1e-9) + 1e-12:
            kept_fit, kept_params = cand, prob.params_with(cand)
    return RefitResult(before=before, after=kept_fit, added=add, freed=free,
                       params=kept_params, notes=notes, attempt=attempt, kept="start",
                       success=attempt.success, cost_before=c_before, cost_attempt=c_attempt)


def _capped(fit: FitResult) -> bool:
    """Whether a fit stopped because it used up its evaluations (scipy's status 0)."""
    return "maximum number of function evaluations" in fit.message.lower()


def _cost(prob: FitProblem, fit: FitResult) -> float:
    """Weighted least-squares cost of ``fit`` on the channels and weights of ``prob``."""
    r = fit.residuals[prob.mask][:, prob.channels] / prob._w[None, :]
    return float(np.sum(r ** 2))


class GreyBoxEstimator:
    """scikit-learn style wrapper of :func:`refit`.

    Parameters
    ----------
    params : Parameters
        Starting model.
    add : sequence of str
        Effects to add.
    free : sequence of str
        Further quantities to estimate.
    horizon : optional

    Attributes
    ----------
    params_ : Parameters
        Fitted parameter set (after :meth:`fit`).
    result_ : RefitResult
    fit_percent_ : dict of str to float
    """

    def __init__(self, params: Parameters, add=(), free=(), horizon=None):
        self.params = params
        self.add = tuple(add)
        self.free = tuple(free)
        self.horizon = horizon

    def fit(self, meas: Measurement) -> "GreyBoxEstimator":
        self.result_ = refit(meas, self.params, add=self.add, free=self.free,
                             horizon=self.horizon)
        self.params_ = self.result_.params
        self.fit_percent_ = dict(self.result_.after.fit_percent)
        return self

    def score(self, meas: Measurement) -> float:
        """Mean fit percent of the fitted model on ``meas`` (simulation)."""
        c = compare(meas, self.params_, horizon=self.horizon)
        return float(sum(c.fit_percent.values()) / len(c.fit_percent))


__all__ = ["GreyBoxEstimator", "RefitResult", "refit"]
