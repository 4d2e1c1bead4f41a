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
# # Model versus measurements on a run with a hidden effect
#
# The workbench's truth simulator produces a hanging-pendulum run under a rich carriage
# input from a plant with dry joint friction that the model handed to the loop does not
# have. The loop compares, shows where the model fails, ranks the candidate effects,
# adds the best one, refits and shows the error fall. Seeded: every number is
# reproducible.

# %%
from workbench.ident import (compare, diagnose, hidden_case, plot_history, plot_ranking,
                             plot_residuals, rank_effects)

SEED = 3
meas, model, truth = hidden_case(["joint_coulomb"], magnitude=0, duration=10.0, seed=SEED)
print("effects in the truth:", list(truth.effects))
print("effects in the model:", list(model.effects))

# %% [markdown]
# ## Compare: fit per output (MATLAB `compare` definition)

# %%
cmp = compare(meas, model)
print(cmp.horizon.kind, "-", cmp.horizon.reason)
print({k: round(v, 2) for k, v in cmp.fit_percent.items() if v is not None})

# %% [markdown]
# ## Which effect is missing?

# %%
ranking = rank_effects(meas, model)
print(ranking.table())
assert ranking.candidates[0].effect == "joint_coulomb"
fig = plot_ranking(ranking)

# %% [markdown]
# ## Add it, refit, watch the error fall

# %%
result = diagnose(meas, model, auto=True)
print(result.history_table())
print(result.verdict["reason"])
fig = plot_history(result)

# %% [markdown]
# Residuals of the model as given and of the final model (whiteness, 99 % bands)

# %%
fig = plot_residuals(result.initial_residuals, "model as given")
fig = plot_residuals(result.final_residuals, "final model")
