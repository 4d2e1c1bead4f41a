"""The plausible physical range of every scalar parameter (units of
:data:`workbench.model.params.FIELDS`): the parameter set and its ``[uncertainty]`` table
check against the same bounds."""

from __future__ import annotations

__all__ = ["PLAUSIBLE"]

#: Plausible physical range [lower, upper] of every scalar (units of :data:`FIELDS`). A value
#: outside is refused: far outside it the derived gains overflow to inf/nan (a = 1e300) or
#: the discretised loop is meaningless, and such a value is a typo, not a rig.
PLAUSIBLE: dict[str, tuple[float, float]] = {
    "plant.g": (1e-2, 1e3), "plant.a": (1e-3, 1e2), "plant.m": (1e-6, 1e4),
    "plant.T1": (1e-6, 1e2), "plant.rail_length": (1e-3, 1e3), "plant.u_max": (1e-6, 1e3),
    "plant.v_max": (1e-6, 1e5),
    "design.s_R": (-1e4, -1e-6), "design.s_O": (-1e5, -1e-6), "design.k_E": (1e-6, 1e4),
    "design.swingup_band": (1e-6, 1.5), "design.sample_time": (1e-7, 10.0),
    "design.derivative_filter": (1e-7, 1e2), "design.swingup_energy_tol": (1e-6, 10.0),
    "design.swingup_energy_margin": (0.0, 10.0), "design.rail_omega": (1e-6, 1e3),
    "design.rail_zeta": (1e-6, 1e3), "design.kick_accel": (0.0, 1e5),
    "design.kick_time": (1e-6, 1e3),
    "sim.noise_std_x": (0.0, 1e3), "sim.noise_std_alpha": (0.0, 1e3),
    "sim.quant_x": (0.0, 1e3), "sim.quant_alpha": (0.0, 1e3),
}
