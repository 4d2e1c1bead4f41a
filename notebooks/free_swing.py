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
# # The real free swing: what does the authors' viscous-only model miss?
#
# Data: the single-arm free swing of the MultiArm-Pendulum (K. Kaheman et al.,
# arXiv:2205.06231, MIT licence), 10 kHz encoder record in `../shared/data`. We start
# from the authors' published model J th'' = m g a sin(th) - k th' (mapped onto the
# point-mass model by its effective length) and let the loop say what is missing.

# %%
from pathlib import Path

from importlib.resources import files

from workbench.ident import diagnose, load_measurement, plot_compare, plot_history
from workbench.model.params import Parameters

DATA = Path.cwd().parent.parent / "shared" / "data" / "multiarm-single-freeswing" / \
    "SingleDataFreeSwing_1_Dt_0_0001.mat"
if not DATA.is_file():
    raise FileNotFoundError(f"this notebook needs the real record at {DATA}")
# the first 7 s of the swing, resampled from 10 kHz to 1 kHz (asked for explicitly)
meas = load_measurement(DATA, columns="t=Theta1.time,alpha=Theta1.signals.values",
                        time_range="60:67", resample=1e-3)
model = Parameters.load(files("workbench") / "data" / "multiarm_freeswing_authors.toml")
print(meas.summary())

# %%
result = diagnose(meas, model, auto=True)
print(result.history_table())
print(result.verdict["reason"])

# %%
m = result.measurement
fig = plot_compare(m.time, m.outputs,
                   {"authors' model": (result.initial.outputs, result.initial.fit_percent),
                    "after the loop": (result.final.outputs, result.final.fit_percent)},
                   title="free swing: measured and simulated alpha")
fig = plot_history(result)
print(result.params_final.to_toml(comments=False))
