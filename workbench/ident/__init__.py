"""Model versus measurements: compare, see where the model fails, find which physical
effect is missing, add it, refit and watch the error fall.

Python API (the CLI ``workbench diagnose`` calls the same functions)::

    from workbench.ident import load_measurement, compare, residual_analysis, \\
        rank_effects, refit, diagnose
    meas = load_measurement("run.csv")                # or .mat with columns=...
    cmp = compare(meas, params)                       # fit percent per output
    res = residual_analysis(meas, params)             # where it fails
    ranking = rank_effects(meas, params)              # which effect is missing
    print(ranking.table())
    result = diagnose(meas, params, auto=True)        # the whole loop
    result.to_json()
"""

import sys
import types
from importlib import import_module

from workbench.ident.measurements import Measurement, from_arrays, load_measurement
from workbench.ident.model import (GreyBoxModel, pendulum_model, physical_pendulum_params,
                                   point_mass_equivalent)
from workbench.ident.compare import CompareResult, compare, fit_percent, nrmse

__all__ = ["Measurement", "from_arrays", "load_measurement", "GreyBoxModel", "pendulum_model",
           "physical_pendulum_params", "point_mass_equivalent", "CompareResult", "compare",
           "fit_percent", "nrmse"]
from workbench.ident.residuals import ResidualAnalysis, residual_analysis
from workbench.ident.ranking import Candidate, Ranking, rank_effects
from workbench.ident.refit import GreyBoxEstimator, RefitResult, refit
from workbench.ident.plots import (plot_compare, plot_diagnosis, plot_history, plot_ranking,
                                   plot_residuals)
from workbench.ident.simulate import Simulator, hidden_case, magnitude_effects, synthetic_run

__all__ += ["ResidualAnalysis", "residual_analysis", "Candidate", "Ranking", "rank_effects",
            "GreyBoxEstimator", "RefitResult", "refit", "DiagnoseResult", "diagnose",
            "plot_compare", "plot_diagnosis", "plot_history", "plot_ranking", "plot_residuals",
            "Simulator", "hidden_case", "magnitude_effects", "synthetic_run"]


# diagnose (and with it the profile likelihood's scipy.stats and the stretch finder's
# scipy.signal, a second of imports) loads on first use, so that `workbench compare`
# starts without it
_LAZY = {"diagnose": "diagnose", "DiagnoseResult": "diagnose"}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'workbench.ident' has no attribute {name!r}")
    value = getattr(import_module(f"workbench.ident.{_LAZY[name]}"), name)
    setattr(sys.modules[__name__], name, value)
    return value


class _Package(types.ModuleType):
    """The package's module type: the import system binds a loaded submodule to the
    package under its name; for ``diagnose`` the package's attribute stays the
    function of that name (as when the package imported it eagerly)."""

    def __setattr__(self, name: str, value) -> None:
        if name in _LAZY and isinstance(value, types.ModuleType):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
