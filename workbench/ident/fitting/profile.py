"""Profile-likelihood intervals of the parameters a linearisation describes badly.

The 95 % interval of a fitted quantity is by default the Wald interval ``value +-
1.96 stderr`` of the block-sandwich covariance
(:class:`~workbench.ident.fitting.problem.FitResult`).
For a parameter that enters the model far from linearly (the steepness ``epsilon`` of a
smoothed sign, a Stribeck velocity, a dead time, a saturation level) that interval can
be absurd both ways: ``epsilon = 0.00858 +- 3e-8`` (the criterion is flat in it above
the fixed-step limit but the local curvature is not) or ``epsilon -30.7..31.7`` (below
its lower bound). The profile interval is the set of values ``v`` at which the model,
refitted with the parameter held at ``v``, is not worse than the best fit by more than
the 95 % quantile of chi-square(1), on the effective sample size::

    (V(v) - V_best) / tau <= 3.84,   V = sum_c N ln sigma_c^2

(``tau`` the integrated autocorrelation time of the best fit's residual, as in the
ranking's score). Where the criterion stays below the threshold up to the parameter's
fit bound, that side is *unbounded*: the data do not limit the parameter there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from workbench.errors import ParameterError, SolverError
from workbench.ident.fitting.problem import FitProblem, FitResult
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.protocol import ResultProtocol

#: chi-square(1) 95 % quantile: the likelihood-ratio threshold of a 95 % interval.
THRESHOLD = float(stats.chi2.ppf(0.95, 1))


@dataclass
class ProfileInterval(ResultProtocol):
    """A 95 % profile-likelihood interval.

    Attributes
    ----------
    name : str
        The quantity (``joint_coulomb.epsilon``).
    value : float
        Best estimate [its unit].
    lower, upper : float
        Interval ends [its unit]; at the fit bound on an unbounded side.
    lower_bounded, upper_bounded : bool
        False where the criterion stays below the threshold up to the fit bound.
    evaluations : int
        Refits with the parameter held fixed.
    """

    name: str
    value: float
    lower: float
    upper: float
    lower_bounded: bool
    upper_bounded: bool
    evaluations: int

    def to_dict(self) -> dict:
        return {"method": "profile likelihood", "ci95": [self.lower, self.upper],
                "bounded": [self.lower_bounded, self.upper_bounded],
                "evaluations": self.evaluations}

    def text(self) -> str:
        lo = f"{self.lower:.4g}" if self.lower_bounded else f"unbounded (to {self.lower:.4g})"
        hi = f"{self.upper:.4g}" if self.upper_bounded else f"unbounded (to {self.upper:.4g})"
        return f"[{lo}, {hi}] (profile likelihood)"


def needs_profile(name: str, library: EffectLibrary = DEFAULT_LIBRARY) -> bool:
    """Whether a fitted ``"<effect>.<param>"`` gets a profile interval: a parameter
    without a null value (a shape: ``epsilon``, ``v_St``) or any parameter of an effect
    on the command path or the input signal (delays, saturation and rate limits); the
    effect is looked up in ``library``."""
    if "." not in name or name.startswith("x0."):
        return False
    e, pn = name.split(".", 1)
    try:
        eff = library.get(e)
    except ParameterError:  # not an effect: a nominal value (a, T1), linear enough
        return False
    return pn not in eff.null or eff.entry in ("input_signal", "command")


def profile_interval(prob: FitProblem, fit: FitResult, name: str, max_nfev: int = 15,
                     expansions: int = 12, bisections: int = 3) -> ProfileInterval:
    """The 95 % profile-likelihood interval of one fitted quantity.

    Parameters
    ----------
    prob : FitProblem
        The problem ``fit`` was made on.
    fit : FitResult
        The best fit; ``name`` must be among ``fit.names``.
    name : str
    max_nfev : int
        Evaluations of each refit with ``name`` held (warm-started from the best fit).
    expansions, bisections : int
        Steps outward from the Wald end (each four times the last, the last one onto
        the fit bound) and bisections of the crossing.

    Returns
    -------
    ProfileInterval
    """
    j = fit.names.index(name)
    v0 = float(fit.values[j])
    lo_b, hi_b = prob.bounds(name)
    others = [nm for nm in fit.names if nm != name]
    start = {nm: float(v) for nm, v in zip(fit.names, fit.values) if nm != name}
    tau = max(float(fit.tau), 1.0)
    kind, i = prob._decode(name)
    count = [0]

    def excess(v: float) -> float:
        """(V(v) - V_best) / tau - threshold (> 0: outside the interval)."""
        p, theta = fit.p.copy(), fit.theta.copy()
        (theta if kind == "theta" else p)[i] = v
        count[0] += 1
        try:
            fr = prob.fit(others, start=start, p=p, theta=theta, x0=fit.x0,
                          max_nfev=max_nfev, alternations=0)
        except SolverError:
            return np.inf       # no model there: outside
        return (min(fr.V, np.inf) - fit.V) / tau - THRESHOLD

    se = float(fit.stderr[j])
    scale = max(abs(v0), 1e-12)
    h0 = se if np.isfinite(se) and 1e-6 * scale < se < 10 * scale else 0.1 * scale

    def side(sign: int) -> tuple[float, bool]:
        bound = hi_b if sign > 0 else lo_b
        inside, h = v0, h0
        for i in range(expansions + 1):
            v = v0 + sign * 1.96 * h
            if i == expansions or (sign > 0 and v >= bound) or (sign < 0 and v <= bound):
                v = bound
            if excess(v) > 0:
                outside = v
                break
            inside = v
            if v == bound:
                # the data do not limit the parameter on this side
                return float(bound), False
            h *= 4.0
        for _ in range(bisections):
            mid = 0.5 * (inside + outside)
            if excess(mid) > 0:
                outside = mid
            else:
                inside = mid
        return float(0.5 * (inside + outside)), True

    lower, lb = side(-1)
    upper, ub = side(+1)
    return ProfileInterval(name=name, value=v0, lower=lower, upper=upper, lower_bounded=lb,
                           upper_bounded=ub, evaluations=count[0])


__all__ = ["THRESHOLD", "ProfileInterval", "needs_profile", "profile_interval"]
