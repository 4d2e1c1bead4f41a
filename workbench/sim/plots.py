"""Figures of closed-loop runs, corresponding to the paper's Figs. 3-7.

Computing and plotting are separate: every function takes results and ``ax=None``
(python-control's convention, see :mod:`workbench.plotting`), draws and returns the
figure; it never chooses a backend or writes a file. Save with
:func:`workbench.files.save_figure` (or :func:`workbench.files.save_figures` for the
dict of :func:`workbench.studies.plots.plot_all`). The figures of the studies' results
(the whole experiment, the sweep) are in :mod:`workbench.studies.plots`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING
from collections.abc import Mapping, Sequence

import numpy as np

from workbench.gp import training_data, true_friction
from workbench.model.symbolic import OBSERVER_STATES
from workbench.plotting import axes_for

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from workbench.gp import FrictionGP
    from workbench.model.params import Parameters
    from workbench.sim.loop import SimResult
    from workbench.sim.smoother import SmootherResult

#: line colour per compensation mode (and the truth)
MODE_COLORS = {"none": "0.55", "observer": "tab:blue", "gp": "tab:red", "gp_alt": "tab:purple",
           "oracle": "tab:green", "true": "k"}


def _pi_label(v: float) -> str:
    """Tick label of a multiple of pi (0, pi, -pi, 2 pi, ...)."""
    k = int(round(v / np.pi))
    return "0" if k == 0 else {1: "\u03c0", -1: "\u2212\u03c0"}.get(k, f"{k}\u03c0".replace("-", "\u2212"))


def plot_swingup(swingup: SimResult, ax: np.ndarray | Sequence[Axes] | None = None) -> Figure:
    """Fig. 3: carriage position x(t) and pendulum angle alpha(t) during the swing-up.

    Parameters
    ----------
    swingup : SimResult
        From :func:`workbench.sim.simulate_swingup`.
    ax : array of 3 matplotlib Axes, optional
        Where to draw (x, alpha, u); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = axes_for(ax, 3, 1, figsize=(7.5, 6.5), sharex=True)
    t = swingup.time
    half = swingup.info.get("rail_half_length")
    ax[0].plot(t, swingup.states[:, 2], color="tab:blue", lw=1.2, label="x(t)")
    if half:
        for s in (-1, 1):
            ax[0].axhline(s * half, color="k", ls="--", lw=0.8)
        ax[0].text(t[0], half * 0.92, " rail end", va="top", fontsize=8)
    ax[0].set_ylabel("x [m]")
    alpha = swingup.states[:, 0]
    ax[1].plot(t, alpha, color="tab:red", lw=1.2, label="alpha(t)")
    # reference lines (upright 2 pi k, hanging pi + 2 pi k) only where the data are: the
    # axis follows the angle instead of the lines
    lo, hi = float(np.min(alpha)), float(np.max(alpha))
    pad = 0.08 * max(hi - lo, 1.0)
    for k in range(int(np.floor((lo - pad) / np.pi)), int(np.ceil((hi + pad) / np.pi)) + 1):
        if lo - pad <= k * np.pi <= hi + pad:
            ax[1].axhline(k * np.pi, color="0.7", lw=0.6, ls="-" if k % 2 == 0 else ":")
    ax[1].set_ylim(lo - pad, hi + pad)
    ticks = [k * np.pi for k in range(int(np.ceil((lo - pad) / np.pi)),
                                      int(np.floor((hi + pad) / np.pi)) + 1)]
    if 2 <= len(ticks) <= 6:
        ax[1].set_yticks(ticks, [_pi_label(v) for v in ticks])
    ax[1].set_ylabel("alpha [rad]")
    ax[2].plot(t, swingup.inputs, color="tab:green", lw=1.0, label="u (applied)")
    ax[2].set_ylabel("u [m/s]")
    ax[2].set_xlabel("t [s]")
    ts = swingup.info.get("t_switch")
    for a_ in ax:
        if ts is not None:
            a_.axvline(ts, color="k", lw=0.8, ls=":")
        a_.grid(alpha=0.3)
    title = "Energy-based swing-up (Fig. 3)"
    if ts is not None:
        title += f": hand-over at t = {ts:.3f} s, max |x| = {swingup.info['max_abs_x']:.3f} m"
    ax[0].set_title(title, fontsize=10)
    return fig


def plot_gp(gp: FrictionGP, swingup: SimResult, params: Parameters,
            gp_alt: FrictionGP | None = None,
            ax: np.ndarray | Sequence[Axes] | None = None) -> Figure:
    """Fig. 4: true tau_R(alpha_dot), the training data and the learned GP (mean +- 2 std).

    Parameters
    ----------
    gp : FrictionGP
        Fitted (:func:`workbench.gp.train_gp`).
    swingup : SimResult
        The swing-up run it learned from.
    params : Parameters
        The rig (for the true friction curve).
    gp_alt : FrictionGP, optional
        A second GP drawn beside it (alternative kernel).
    ax : array of 2 matplotlib Axes, optional
        Where to draw (full range, zoom); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    X, y = training_data(swingup)
    lo, hi = gp.input_range_
    span = hi - lo
    grid = np.linspace(lo - 0.3 * span, hi + 0.3 * span, 800)
    mu, sd = gp.predict(grid, return_std=True, warn=False)
    fig, ax = axes_for(ax, 2, 1, figsize=(7.5, 7), gridspec_kw={"height_ratios": [3, 2]})
    for a_, zoom in ((ax[0], None), (ax[1], 1.0)):
        a_.plot(X, y, ".", ms=1.5, color="0.75", label="observer estimates (all)")
        a_.plot(gp.X_train_[:, 0], gp.y_train_, ".", ms=3, color="tab:orange",
                label=f"training points (n = {gp.n_train_})")
        a_.plot(grid, true_friction(params, grid), color="k", lw=1.5, label="true tau_R")
        a_.plot(grid, mu, color=MODE_COLORS["gp"], lw=1.5, label=f"GP mean ({gp.kernel})")
        a_.fill_between(grid, mu - 2 * sd, mu + 2 * sd, color=MODE_COLORS["gp"], alpha=0.15,
                        label="GP mean +- 2 std")
        if gp_alt is not None:
            mu2 = gp_alt.predict(grid, warn=False)
            a_.plot(grid, mu2, color=MODE_COLORS["gp_alt"], lw=1.2, ls="--",
                    label=f"GP mean ({gp_alt.kernel}, delay-aligned data)")
        a_.axvspan(lo, hi, color="tab:green", alpha=0.05)
        a_.set_ylabel("tau_R [rad/s^2]")
        a_.grid(alpha=0.3)
        if zoom:
            a_.set_xlim(-zoom, zoom)
            a_.set_title("zoom |alpha_dot| < 1 rad/s (the tracking range)", fontsize=9)
    ax[0].set_title("Friction term and learned GP (Fig. 4); shaded band: training input "
                    "range", fontsize=10)
    ax[1].set_xlabel("alpha_dot [rad/s]")
    ax[0].legend(fontsize=7, loc="upper right")
    return fig


def plot_disturbance_time(run: SimResult, gp: FrictionGP, title: str = "",
                          ax: Axes | None = None) -> Figure:
    """Fig. 5: true tau_R, the observer's estimate and the GP prediction over time.

    Parameters
    ----------
    run : SimResult
        A swing-up or tracking run.
    gp : FrictionGP
        Fitted; evaluated at the observer's alpha_dot estimate.
    title : str
        Axes title (default: the paper's figure).
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = run.time
    mu = gp.predict(run.estimates[:, OBSERVER_STATES.index("alpha_dot")], warn=False)
    fig, ax = axes_for(ax, 1, 1, figsize=(7.5, 3.6))
    ax.plot(t, run.record["tau_true"], color="k", lw=1.4, label="tau_R (true)")
    ax.plot(t, run.estimates[:, OBSERVER_STATES.index("tau_R")], color=MODE_COLORS["observer"], lw=0.9,
            label="tau_R,O (observer)")
    ax.plot(t, mu, color=MODE_COLORS["gp"], lw=1.1, ls="--", label="tau_R,GP (GP at alpha_dot_hat)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tau_R [rad/s^2]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Disturbance over time (Fig. 5)", fontsize=10)
    return fig


def plot_tracking(runs: Mapping[str, SimResult], mode: str = "gp",
                  ax: np.ndarray | Sequence[Axes] | None = None) -> Figure:
    """Fig. 6: desired and simulated output y(t) (the given mode) and the carriage.

    Parameters
    ----------
    runs : dict of str to SimResult
        Tracking runs by compensation mode.
    mode : str
        The mode drawn.
    ax : array of 2 matplotlib Axes, optional
        Where to draw (y, alpha and x); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    r = runs[mode]
    fig, ax = axes_for(ax, 2, 1, figsize=(7.5, 5), sharex=True)
    ax[0].plot(r.time, r.reference, color="k", lw=1.5, label="y_d (desired)")
    ax[0].plot(r.time, r.outputs, color=MODE_COLORS.get(mode, "tab:red"), lw=1.0, ls="--",
               label=f"y (compensation: {mode})")
    ax[0].set_ylabel("y [m]")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ax[0].set_title("Tracking of the sideways trajectory (Fig. 6)", fontsize=10)
    ax[1].plot(r.time, r.states[:, 0], color="tab:orange", lw=1.0, label="alpha")
    ax[1].set_ylabel("alpha [rad]")
    ax2 = ax[1].twinx()
    ax2.plot(r.time, r.states[:, 2], color="tab:blue", lw=1.0, label="x")
    ax2.set_ylabel("x [m]", color="tab:blue")
    ax[1].set_xlabel("t [s]")
    ax[1].grid(alpha=0.3)
    return fig


def plot_errors(runs: Mapping[str, SimResult], extra: Mapping[str, SimResult] | None = None,
                ax: Axes | None = None) -> Figure:
    """Fig. 7: tracking errors y - y_d of the compensation modes.

    Parameters
    ----------
    runs : dict of str to SimResult
        Tracking runs by compensation mode.
    extra : dict of str to SimResult, optional
        Further runs drawn beside them (e.g. ``{"gp_alt": ...}``).
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = axes_for(ax, 1, 1, figsize=(7.5, 3.8))
    items = list(runs.items()) + (list(extra.items()) if extra else [])
    names = {"gp_alt": "gp (se+linear, delay-aligned)"}
    for name, r in items:
        e = r.tracking_error
        ax.plot(r.time, 1e3 * e, lw=1.0, color=MODE_COLORS.get(name, None),
                ls=":" if name == "none" else "-",
                label=f"{names.get(name, name)}: max {1e3 * np.abs(e).max():.2f} mm, "
                      f"rms {1e3 * np.sqrt(np.mean(e ** 2)):.2f} mm")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("y - y_d [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    ax.set_title("Tracking errors: observer- vs GP-based compensation (Fig. 7)", fontsize=10)
    return fig


def plot_smoother(result: SmootherResult, ax: Axes | None = None) -> Figure:
    """The smoothed disturbance tau_R with its 95 % band, and the Kalman filter's.

    Parameters
    ----------
    result : SmootherResult
        From :func:`workbench.sim.smoother.smooth_swingup`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = axes_for(ax, 1, 1, figsize=(7.5, 3.2))
    t, tau, s = result.time, result.states[:, 4], result.std[:, 4]
    ax.fill_between(t, tau - 1.96 * s, tau + 1.96 * s, color="tab:blue", alpha=0.2,
                    label="95 % band")
    ax.plot(t, tau, color="tab:blue", lw=1.0, label="smoothed")
    ax.plot(t, result.filtered[:, 4], color="tab:orange", lw=0.8, ls="--",
            label="filtered (causal)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tau_R [rad/s^2]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Disturbance reconstructed by the fixed-interval smoother", fontsize=10)
    return fig


__all__ = ["MODE_COLORS", "plot_disturbance_time", "plot_errors", "plot_gp", "plot_smoother",
           "plot_swingup", "plot_tracking"]
