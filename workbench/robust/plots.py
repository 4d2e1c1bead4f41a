"""Figures of the robustness analysis (computing is in :mod:`workbench.robust`)."""

from __future__ import annotations


def plot_delay_margins(summary: dict, ax=None):
    """Delay margin of the linearised loops over the angle, and the simulated margins.

    Parameters
    ----------
    summary : dict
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
    dm = summary["delay_margin_s"]
    sf = dm["linearised_state_feedback"]
    ax.plot(sf["alpha"], [1e3 * v for v in sf["value"]], "o-", label="linearised, state feedback")
    for m, tab in dm["linearised_observer_based"].items():
        line, = ax.plot(tab["alpha"], [1e3 * v for v in tab["value"]], "s-",
                        label=f"linearised, observer based ({m})")
        s = dm["simulated"].get(m)
        if s is not None:
            ax.axhline(1e3 * s, ls="--", color=line.get_color(),
                       label=f"simulated, 12-s tracking ({m})")
    ax.set_yscale("log")
    ax.set_xlabel("frozen angle alpha [rad]")
    ax.set_ylabel("delay margin [ms]")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    return fig


__all__ = ["plot_delay_margins"]
