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
    result.to_dict()

The package is four concept sub-packages, each importing only those before it
(``docs/architecture.toml``, ``[subpackages.ident]``):

- :mod:`workbench.ident.data`: the measured run (loading, noise level, size guard,
  filters, written series);
- :mod:`workbench.ident.fitting`: a model fitted to it (grey-box models, simulation with
  sensitivities, the least-squares problem, fits in threads, profile intervals, the model
  file);
- :mod:`workbench.ident.evidence`: what the data say about a fit (compare, residual
  tests, held-out confirmation, the model check);
- :mod:`workbench.ident.search`: what the model is missing (ranking, refit, stretches no
  model explains, the diagnose loop).

:mod:`workbench.ident.plots` draws their results; this module re-exports the public API.
"""

import sys
from importlib import import_module

from workbench.ident.data.measurements import Measurement, from_arrays, load_measurement
from workbench.ident.fitting.model import (GreyBoxModel, pendulum_model,
                                           physical_pendulum_params, point_mass_equivalent)
from workbench.ident.evidence.compare import CompareResult, compare, fit_percent, nrmse

__all__ = ["Measurement", "from_arrays", "load_measurement", "GreyBoxModel", "pendulum_model",
           "physical_pendulum_params", "point_mass_equivalent", "CompareResult", "compare",
           "fit_percent", "nrmse"]
from workbench.ident.evidence.residuals import ResidualAnalysis, residual_analysis
from workbench.ident.search.ranking import Candidate, Ranking, rank_effects
from workbench.ident.search.refit import GreyBoxEstimator, RefitResult, refit
from workbench.ident.plots import (plot_compare, plot_diagnosis, plot_history, plot_ranking,
                                   plot_residuals)
from workbench.ident.fitting.simulate import (Simulator, hidden_case, magnitude_effects,
                                              synthetic_run)

__all__ += ["ResidualAnalysis", "residual_analysis", "Candidate", "Ranking", "rank_effects",
            "GreyBoxEstimator", "RefitResult", "refit", "DiagnoseResult", "diagnose",
            "plot_compare", "plot_diagnosis", "plot_history", "plot_ranking", "plot_residuals",
            "Simulator", "hidden_case", "magnitude_effects", "synthetic_run"]


# diagnose (and with it the profile likelihood's scipy.stats and the stretch finder's
# scipy.signal, a second of imports) loads on first use, so that `workbench compare`
# starts without it; its module is workbench.ident.search.diagnose, so loading it binds
# nothing named diagnose here
_LAZY = {"diagnose": "workbench.ident.search.diagnose",
         "DiagnoseResult": "workbench.ident.search.diagnose"}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'workbench.ident' has no attribute {name!r}")
    value = getattr(import_module(_LAZY[name]), name)
    setattr(sys.modules[__name__], name, value)
    return value
