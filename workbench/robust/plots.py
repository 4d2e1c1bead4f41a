"""Figures of the robustness analysis (computing is in :mod:`workbench.robust`)."""

from __future__ import annotations

from typing import TYPE_CHECKING
from collections.abc import Sequence

import numpy as np

from workbench.plotting import axes_for
from workbench.robust.results import RobustnessSummary
# the figures of a Monte Carlo run re-run alone (``montecarlo --run I``)
from workbench.sim.plots import plot_errors, plot_swingup, plot_tracking

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from workbench.robust.montecarlo import MonteCarloResult


def plot_delay_margins(summary: RobustnessSummary, ax: Axes | None = None) -> Figure:
    """Delay margin of the linearised loops over the angle, and the simulated margins.

    Parameters
    ----------
    summary : RobustnessSummary
        :attr:`RobustnessResult.summary`.
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
    else:
        fig = ax.figure
    dm = summary.delay_margin_s
    sf = dm.linearised_state_feedback
    ax.plot(sf.alpha, [1e3 * v for v in sf.value], "o-", label="linearised, state feedback")
    for m, tab in dm.linearised_observer_based.items():
        line, = ax.plot(tab.alpha, [1e3 * v for v in tab.value], "s-",
                        label=f"linearised, observer based ({m})")
        s = dm.simulated.get(m)
        if s is not None:
            ax.axhline(1e3 * s, ls="--", color=line.get_color(),
                       label=f"simulated, 12-s tracking ({m})")
    ax.set_yscale("log")
    ax.set_xlabel("frozen angle alpha [rad]")
    ax.set_ylabel("delay margin [ms]")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def plot_montecarlo(result: MonteCarloResult, ax: Axes | Sequence[Axes] | None = None) -> Figure:
    """Histograms of the max tracking error and (with swing-ups) the hand-over time.

    Parameters
    ----------
    result : MonteCarloResult
        From :func:`workbench.robust.montecarlo.montecarlo`.
    ax : matplotlib.axes.Axes or pair of Axes, optional
        One axes: the error histogram only; a pair: also the hand-over times (with
        swing-ups). Default: a new figure with what the result has.

    Returns
    -------
    matplotlib.figure.Figure
    """
    sw = result.summary.handover_time_s is not None
    if ax is None:
        n = 2 if sw else 1
        fig, axes = axes_for(None, 1, n, figsize=(9 if sw else 5, 3.4), squeeze=False,
                             layout="constrained")
    else:
        given = 1 if hasattr(ax, "hist") else np.asarray(ax, dtype=object).size
        # one axes: the error histogram only; else exactly the axes the result needs
        fig, axes = axes_for(ax, 1, 1 if given == 1 else (2 if sw else 1), squeeze=False)
    axes = np.atleast_1d(np.asarray(axes, dtype=object)).reshape(-1)
    e = [1e3 * r["max_tracking_error"] for r in result.runs if r["max_tracking_error"] is not None]
    axes[0].hist(e, bins=40)
    axes[0].set_xlabel("max |y - y_d| [mm]")
    axes[0].set_ylabel("runs")
    tol = (result.summary.tolerance or {}).get("max_tracking_error")
    n_failed = len(result.summary.failed_runs)
    if tol is not None:
        axes[0].axvline(1e3 * tol, color="tab:red", ls="--", lw=1.0,
                        label=f"tolerance {1e3 * tol:.2f} mm")
        axes[0].legend(fontsize=7)
    axes[0].set_title(f"{len(e)} of {len(result.runs)} tracking runs completed"
                      + (f"; {n_failed} failed" if tol is not None else ""), fontsize=9)
    if sw and len(axes) > 1:
        t = [r["handover_time_s"] for r in result.runs if r.get("handover_time_s") is not None]
        axes[1].hist(t, bins=40)
        axes[1].set_xlabel("hand-over time [s]")
        s = result.summary.swingup_success
        axes[1].set_title(f"swing-up success {100 * (s.rate or 0):.1f} % "
                          f"(95 % CI {100 * s.ci[0]:.1f}-{100 * s.ci[1]:.1f} %)"
                          if s.ci else "no runs", fontsize=9)
    return fig


__all__ = ["plot_delay_margins", "plot_errors", "plot_montecarlo", "plot_swingup",
           "plot_tracking"]
