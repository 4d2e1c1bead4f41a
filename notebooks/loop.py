# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The loop from Python: simulate, compare, diagnose, compare again
#
# The quick start (`docs/quickstart.md`) from Python, with the figures inline. The rig is
# the built-in set (viscous and dry friction in the joint) with a 10,000-count encoder
# and white noise; the model handed to the loop lacks the dry friction. Seeded: every
# number is reproducible.

# %%
import math
import tempfile
from pathlib import Path

from workbench.ident.evidence.check import check_model
from workbench.ident.search.diagnose import diagnose
from workbench.ident.fitting.modelfile import model_table, sensors_line
from workbench.ident.plots import plot_check, plot_compare, plot_history
from workbench.studies.truth import rig_run
from workbench.model.params import Parameters

rig = Parameters.default().replace(quant_alpha=2 * math.pi / 10000, noise_std_alpha=5e-5,
                                   quant_x=1e-5, noise_std_x=1e-5)
meas, info = rig_run(rig, "hanging", seed=1, rate_hz=500.0, duration_s=10.0)
model = rig.without_effect("joint_coulomb")
print("the rig's effects:  ", list(rig.effects))
print("the model's effects:", list(model.effects))
print(f"{meas.n} samples at {info['rate_hz']:g} Hz, {info['input']} input, seed {info['seed']}")

# %% [markdown]
# ## Compare: the fit per output, the residual tests, where the model fails
#
# `check_model` is what `workbench compare` prints: the initial state is estimated (as
# MATLAB `compare`), nothing is ranked or refitted.

# %%
before = check_model(meas, model)
print(before.fit_table())
print()
print(before.residual_table())
print()
print("\n".join(before.failures()))
figs = plot_check(before)

# %% [markdown]
# ## Diagnose: rank the candidate effects, add the confirmed one, refit

# %%
result = diagnose(meas, model, auto=True, progress=False)
print("Verdict:", result.verdict["headline"])
if result.verdict["details"]:
    print(" ", result.verdict["details"])
print()
print(model_table(result.params_final, result.final, result.final_parameters()))
print(sensors_line(result.params_final))

# %% [markdown]
# ## Watch the error fall: one table and one figure across the steps
#
# The fit per output and the held-out error (the metric that decides) after each step,
# every step in the final channel weights: the figure plots the table's numbers.

# %%
print(result.history_table())
fig = plot_history(result)

# %% [markdown]
# ## The written model is the diagnosed model
#
# Saved and loaded again, it is the same set of values (its effects, the fitted values
# and the sensors measured on the run in `[sim]`).

# %%
with tempfile.TemporaryDirectory() as tmp:
    path = result.params_final.save(Path(tmp) / "model.toml")
    loaded = Parameters.load(path)
print("effects:", list(loaded.effects), "- the same set:",
      loaded.digest() == result.params_final.digest())

# %% [markdown]
# ## Compare again, and the two models against the run

# %%
after = check_model(meas, loaded)
print(after.fit_table())
print()
print("\n".join(after.failures()))
fig = plot_compare(meas.time, meas.outputs,
                   {"as given": (before.comparison.predicted, before.comparison.fit_percent),
                    "with the effect found": (after.comparison.predicted,
                                              after.comparison.fit_percent)},
                   title="the model as given and after diagnose",
                   transient_s=before.transient_s)
