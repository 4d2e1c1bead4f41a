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

from workbench.ident.measurements import Measurement, from_arrays, load_measurement
from workbench.ident.model import (GreyBoxModel, pendulum_model, physical_pendulum_params,
                                   point_mass_equivalent)
from workbench.ident.compare import CompareResult, compare, fit_percent, nrmse

__all__ = ["Measurement", "from_arrays", "load_measurement", "GreyBoxModel", "pendulum_model",
           "physical_pendulum_params", "point_mass_equivalent", "CompareResult", "compare",
           "fit_percent", "nrmse"]
