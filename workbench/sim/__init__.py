"""Closed-loop simulation of the rig: the simulator.

Python API (stable, used by notebooks, the studies and the design-review report):

``simulate_swingup(params, seed)`` -> SimResult
    Energy-based swing-up from hanging rest, hand-over, return to the centre.
``track(params, trajectory, compensation="none"|"observer"|"gp", gp=None, seed=0)`` -> SimResult
    A tracking run; the three modes share one compiled step function.
``workbench.gp.train_gp(swingup_result, n_train=300)`` -> FrictionGP
``plot_*``
    Figures of runs corresponding to the paper's Figs. 3-7 (separate from computing):
    ``plot_swingup`` (Fig. 3), ``plot_gp`` (Fig. 4), ``plot_disturbance_time`` (Fig. 5),
    ``plot_tracking`` (Fig. 6), ``plot_errors`` (Fig. 7). Each returns its figure and
    writes nothing.

The paper's experiment (``reproduce``), the ablation and the sweep built on these runs
are studies: :mod:`workbench.studies`.
"""

from workbench.gp import FrictionGP, train_gp
from workbench.sim.controller import MODES
from workbench.sim.runs import check_seed, integration_check, loop_for, simulate_swingup, track
from workbench.sim.loop import SimResult
from workbench.sim.planner import Move, Trajectory, paper_trajectory, plan
from workbench.sim.plots import (
    plot_disturbance_time, plot_errors, plot_gp, plot_swingup, plot_tracking,
)

__all__ = ["FrictionGP", "MODES", "Move", "SimResult", "Trajectory", "check_seed",
           "integration_check", "loop_for", "paper_trajectory", "plan",
           "plot_disturbance_time", "plot_errors", "plot_gp", "plot_swingup", "plot_tracking",
           "simulate_swingup", "track", "train_gp"]
