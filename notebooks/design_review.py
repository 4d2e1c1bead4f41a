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
# # Design review: inverted pendulum on a velocity-controlled carriage
#
# Derive, verify, certify and simulate the extended-linearisation design of
# Aschemann and Tarín with the workbench's Python API. Every number below is computed
# in this notebook.

# %%
import matplotlib.pyplot as plt
import numpy as np

from workbench.design import formula, gains
from workbench.model.params import Parameters

params = Parameters.default()
print(params.to_toml(comments=False))

# %% [markdown]
# ## Derivation
# The gains are derived by the program from the symbolic CasADi model; here they are
# printed in si(alpha) = sin(alpha)/alpha and cos(alpha).

# %%
for i in range(4):
    print(f"k_R{i + 1} =", formula("k_R", (i, 0)))
print("H_O =", formula("H_O"))

# %%
alpha = np.linspace(-1.5, 1.5, 601)
g = gains(alpha, params)
fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
ax[0].plot(alpha, g.k_R, label=[f"k_R{i}" for i in range(1, 5)])
ax[0].set_xlabel("alpha [rad]")
ax[0].set_title("state feedback k_R(alpha)")
ax[0].legend()
ax[1].plot(alpha, g.k_V, label=[f"k_V{i}" for i in range(4)])
ax[1].set_xlabel("alpha [rad]")
ax[1].set_title("feedforward k_V(alpha)")
ax[1].legend();

# %% [markdown]
# ## Pointwise verification (python-control)

# %%
from workbench.verify.pointwise import verify

res = verify(params)
for c in res.checks:
    print(f"{c.name:18s} {c.status:9s} worst {c.worst:.3g} at alpha = {c.worst_alpha:+.4f}")
assert all(c.status != "fails" for c in res.checks)

# %%
from workbench.verify.plots import plot_conditioning, plot_pole_deviation

fig = plot_pole_deviation(res)
fig = plot_conditioning(res)

# %% [markdown]
# ## Audit of the printed equations

# %%
from workbench.verify.audit import audit

aud = audit(params)
print(aud.counts())
for e in aud.ordered():
    if e.status == "fails":
        print(f"({e.id}) {e.corrected}")

# %% [markdown]
# ## Stability certificates (common quadratic Lyapunov functions, cvxpy + Clarabel)

# %%
from workbench.certify import certify, check_certificate, plot_lyapunov

for system in ("controller", "observer"):
    cert = certify(system, params, maximize=True)
    print(cert.summary())
    print("independent re-check:", check_certificate(cert.to_dict()).ok)
    fig = plot_lyapunov(cert)

# %% [markdown]
# ## Simulation: swing-up, GP learning, GP- vs observer-based compensation

# %%
from workbench.studies import reproduce

res = reproduce(params, seed=0)
s = res.summary
for mode in ("none", "observer", "gp"):
    print(f"{mode:9s} max error {1e3 * s.max_tracking_error[mode]:7.3f} mm, "
          f"rms {1e3 * s.rms_tracking_error[mode]:7.3f} mm")
print(f"GP vs observer (max error): {s.reduction_percent:+.1f} % reduction "
      "(negative: the GP is worse); the paper reports about +40 %")

# %% [markdown]
# The same figures as the report and `workbench reproduce` (Figs. 3-7 of the paper).

# %%
from workbench.sim import plot_errors, plot_gp, plot_swingup

fig = plot_swingup(res.swingup)
fig = plot_gp(res.gp, res.swingup, params, res.gp_alt)
fig = plot_errors(res.tracking)
