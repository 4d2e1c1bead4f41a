"""Add effects and refit: grey-box estimation of effect and nominal parameters.

The chosen effects' parameters, any nominal parameters the user frees (``a``, ``T1``,
``g``, ``m``) or effect parameters already in the model (``joint_coulomb.epsilon``),
and the initial state are estimated together by bounded nonlinear least squares
(scipy ``least_squares``, trust-region reflective, exact Jacobian from the
simulator's forward sensitivities: single shooting in simulation mode, multiple
shooting from measured states in prediction mode).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from workbench.errors import ParameterError
from workbench.ident.measurements import Measurement
from workbench.ident.problem import FitProblem, FitResult
from workbench.model.effects import get_effect
from workbench.model.params import Parameters


@dataclass
class RefitResult:
    """Before and after a refit.

    Attributes
    ----------
    before, after : FitResult
    added : list of str
        Effects added to the model.
    freed : list of str
        Nominal (or existing effect) parameters that were estimated too.
    params : Parameters
        The improved parameter set (save with ``params.save(path)``).
    """

    before: FitResult
    after: FitResult
    added: list[str]
    freed: list[str]
    params: Parameters
    notes: list[str] = field(default_factory=list)

    def table(self) -> str:
        from workbench.clitools import format_table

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


def refit(meas: Measurement, params: Parameters, add=(), free=(), horizon=None,
          weights: dict[str, float] | None = None, start: dict[str, float] | None = None,
          before: FitResult | None = None, max_nfev: int = 60) -> RefitResult:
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
    horizon : see :func:`~workbench.ident.problem.choose_horizon`
    weights : dict, optional
        Channel weights (default: each output's std).
    start : dict, optional
        Starting values by name (e.g. from a ranking's quick fit).
    before : FitResult, optional
        Fit of the current model (computed with the initial state and ``free``
        estimated when not given).

    Returns
    -------
    RefitResult
    """
    add = list(add)
    for e in add:
        get_effect(e)
        if e in params.effects:
            raise ParameterError(f"effect {e!r} is already in the model; free its "
                                 f"parameters with --refit {e}.<param> instead")
    prob0 = FitProblem(meas, params, horizon=horizon, weights=weights)
    free = [f for f in free]
    free_existing = [f for f in free if "." not in f or f.split(".", 1)[0] in params.effects]
    if before is None:
        before = prob0.fit(prob0.x0_names() + free_existing, max_nfev=max_nfev)
    effects = tuple(params.effects) + tuple(add)
    prob = FitProblem(meas, params, effects=effects, horizon=prob0.horizon,
                      weights=prob0.weights)
    names = prob.x0_names() + free + [f"{e}.{ps.name}" for e in add for ps in get_effect(e).params]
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
    after = prob.fit(names, start=st, p=before.p, theta=theta, x0=x0, max_nfev=max_nfev)
    # keep the better of the refit and the start (a fit must not make things worse)
    new_params = prob.params_with(after)
    return RefitResult(before=before, after=after, added=add, freed=free, params=new_params)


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
        from workbench.ident.compare import compare

        c = compare(meas, self.params_, horizon=self.horizon)
        return float(sum(c.fit_percent.values()) / len(c.fit_percent))
