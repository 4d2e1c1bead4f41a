"""Closed-loop simulation of the rig and the paper's experiment (Sect. 5-6).

Python API (stable, used by notebooks and the design-review report):

``simulate_swingup(params, seed)`` -> SimResult
    Energy-based swing-up from hanging rest, hand-over, return to the centre.
``track(params, trajectory, compensation="none"|"observer"|"gp", gp=None, seed=0)`` -> SimResult
    A tracking run; the three modes share one compiled step function.
``workbench.gp.train_gp(swingup_result, n_train=300)`` -> FrictionGP
``reproduce(params, seed)`` -> ReproduceResult
    The whole experiment; ``.summary`` the typed ReproduceSummary (``.to_dict()`` its JSON).
``sweep(...)`` -> SweepResult
    Where the GP helps: friction, noise, s_O, trajectory speed, training size.
``plot_*``
    Figures corresponding to the paper's Figs. 3-7 and the sweep (separate from computing):
    ``plot_swingup`` (Fig. 3), ``plot_gp`` (Fig. 4), ``plot_disturbance_time`` (Fig. 5),
    ``plot_tracking`` (Fig. 6), ``plot_errors`` (Fig. 7), ``plot_all``, ``plot_sweep``.
    Each returns its figure (``plot_all`` a dict of them) and writes nothing.

Example::

    from workbench.files import save_figures
    from workbench.sim import reproduce, plot_all
    res = reproduce(seed=0)           # ReproduceResult; res.summary.to_dict() is the JSON
    save_figures(plot_all(res), "reports/reproduce")
"""

from workbench.gp import FrictionGP, train_gp
from workbench.sim.controller import MODES
from workbench.sim.experiment import (
    PIPELINES, ReproduceResult, ablation, check_seed, integration_check, loop_for,
    realistic_sensors, reproduce, simulate_swingup, track, train_pipeline,
)
from workbench.sim.loop import SimResult
from workbench.sim.results import AblationResult, ReproduceSummary
from workbench.sim.planner import Move, Trajectory, paper_trajectory, plan
from workbench.sim.plots import (
    plot_all, plot_disturbance_time, plot_errors, plot_gp, plot_swingup, plot_sweep, plot_tracking,
)
from workbench.sim.sweep import DEFAULT_DIMS, SweepResult, sweep, tracking_batch

__all__ = ["AblationResult", "DEFAULT_DIMS", "FrictionGP", "MODES", "Move", "PIPELINES", "ReproduceResult", "ReproduceSummary",
           "SimResult", "ablation", "realistic_sensors", "train_pipeline",
           "SweepResult", "Trajectory", "check_seed", "integration_check", "loop_for",
           "paper_trajectory", "plan", "plot_all", "plot_disturbance_time", "plot_errors",
           "plot_gp", "plot_swingup", "plot_sweep", "plot_tracking", "reproduce",
           "simulate_swingup", "sweep", "track", "tracking_batch", "train_gp"]
