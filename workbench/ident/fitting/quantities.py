"""The free quantities of a fit: their names, bounds and values.

A fit estimates any named quantities: the initial state ``x0.<state>``, the nominal
parameters :data:`NOMINAL_FREE` (within :data:`NOMINAL_BOUNDS`) and effect parameters
``<effect>.<param>`` (within the effect's fit bounds). :class:`FreeQuantities` decodes a
name into where it lives (the initial state, the nominal vector ``p``, the effect vector
``theta``), assembles the vectors a simulation takes and writes a fit back into a
parameter set; :class:`~workbench.ident.fitting.problem.FitProblem` has it as a base.
"""

from __future__ import annotations

import numpy as np

from workbench.errors import ParameterError
from workbench.model.params import PARAM_NAMES, Parameters

NOMINAL_FREE = ("g", "a", "m", "T1")
NOMINAL_BOUNDS = {"g": (9.0, 10.5), "a": (1e-3, 10.0), "m": (1e-4, 100.0), "T1": (1e-3, 2.0)}


class FreeQuantities:
    """The naming of a fitting problem's free quantities (a base of
    :class:`~workbench.ident.fitting.problem.FitProblem`, which sets ``model``,
    ``effects``, ``horizon``, ``carriage_fixed``, ``params``, ``p0``, ``theta0`` and
    ``x0_guess``)."""

    def all_free_names(self) -> list[str]:
        x0 = [f"x0.{s}" for s in self.model.state_names[:4]]
        th = [f"{e}.{p}" for e, p in self.model.theta_layout]
        return x0 + list(NOMINAL_FREE) + th

    def x0_names(self) -> list[str]:
        if self.horizon.kind == "prediction":
            return []
        if self.carriage_fixed:
            return [f"x0.{s}" for s in self.model.state_names[:2]]
        return [f"x0.{s}" for s in self.model.state_names[:4]]

    def _decode(self, name: str) -> tuple[str, int]:
        if name.startswith("x0."):
            s = name[3:]
            if s not in self.model.state_names:
                raise ParameterError(f"unknown state {s!r} in {name!r}")
            return ("x0", self.model.state_names.index(s))
        if name in PARAM_NAMES:
            if name not in NOMINAL_FREE:
                raise ParameterError(f"{name!r} is a design parameter; only {NOMINAL_FREE} "
                                     f"can be refitted")
            return ("p", PARAM_NAMES.index(name))
        if "." in name:
            e, pn = name.split(".", 1)
            return ("theta", self.model.theta_index(e, pn))
        raise ParameterError(f"cannot refit {name!r}: expected one of {NOMINAL_FREE}, an "
                             f"effect parameter '<effect>.<param>' of {list(self.effects)}, "
                             f"or 'x0.<state>'")

    def bounds(self, name: str) -> tuple[float, float]:
        kind, i = self._decode(name)
        if kind == "x0":
            return (-np.inf, np.inf)
        if kind == "p":
            return NOMINAL_BOUNDS[name]
        e, pn = self.model.theta_layout[i]
        eff = self.model.library.get(e)
        spec = {ps.name: ps for ps in eff.params}[pn]
        return (eff.fit_lower.get(pn, spec.lower), eff.fit_upper.get(pn, spec.upper))

    def _nudge(self, name: str) -> float:
        kind, i = self._decode(name)
        if kind != "theta":
            return 1e-9
        e, pn = self.model.theta_layout[i]
        spec = {ps.name: ps for ps in self.model.library.get(e).params}[pn]
        lo, hi = self.bounds(name)
        return max(1e-3 * abs(spec.default), 1e-9 * (hi - lo), 1e-12)

    def current(self, name: str, p=None, theta=None, x0=None) -> float:
        kind, i = self._decode(name)
        p = self.p0 if p is None else p
        theta = self.theta0 if theta is None else theta
        x0 = self.x0_guess if x0 is None else x0
        return float({"x0": x0, "p": p, "theta": theta}[kind][i])

    def _assemble(self, names, z, p=None, theta=None, x0=None):
        p = (self.p0 if p is None else p).copy()
        theta = (self.theta0 if theta is None else theta).copy()
        x0 = (self.x0_guess if x0 is None else x0).copy()
        for nm, v in zip(names, z):
            kind, i = self._decode(nm)
            {"x0": x0, "p": p, "theta": theta}[kind][i] = v
        return p, theta, x0

    def params_with(self, fit: FitResult) -> Parameters:
        """The parameter set with the fitted nominal and effect values."""
        mapping = self.params.to_mapping()
        for nm in NOMINAL_FREE:
            mapping["plant"][nm] = float(fit.p[PARAM_NAMES.index(nm)])
        eff = {}
        for j, (en, pn) in enumerate(self.model.theta_layout):
            eff.setdefault(en, {})[pn] = float(fit.theta[j])
        mapping["effects"] = eff
        return Parameters.from_mapping(mapping, origin="diagnose refit")


__all__ = ["FreeQuantities", "NOMINAL_BOUNDS", "NOMINAL_FREE"]
