"""Figures of the model-versus-measurement loop (computing lives elsewhere).

Every function takes a result object and ``ax=None`` (python-control's convention, see
:mod:`workbench.plotting`), draws and returns the figure; it never chooses a backend or
writes a file. Save with :func:`workbench.files.save_figure` /
:func:`workbench.files.save_figures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from workbench.plotting import axes_for

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from workbench.ident.diagnose import DiagnoseResult
    from workbench.ident.ranking import Ranking
    from workbench.ident.residuals import ResidualAnalysis

UNIT = {"alpha": "rad", "x": "m"}


def plot_compare(time: np.ndarray, measured: np.ndarray, fits: dict,
                 output_names: Sequence[str] = ("alpha", "x"), title: str = "",
                 ax: Axes | Sequence[Axes] | np.ndarray | None = None) -> Figure:
    """Measured outputs against one or more model outputs, with the residuals.

    Parameters
    ----------
    time : numpy.ndarray, shape (N,)
        Sample times [s].
    measured : numpy.ndarray, shape (N, ny)
        Measured outputs.
    fits : dict of str to tuple
        Label to (model outputs, shape (N, ny); fit percent by output name).
    output_names : sequence of str
        Names of the ny outputs (``"alpha"`` [rad], ``"x"`` [m]).
    title : str
        Title of the top axes.
    ax : array of 2 * (number of fitted outputs) matplotlib Axes, optional
        Where to draw (output, residual per fitted output); default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    chans = [i for i, nm in enumerate(output_names)
             if any(nm in fp for _, fp in fits.values())]
    fig, axes = axes_for(ax, 2 * len(chans), 1, figsize=(10, 3.2 * len(chans)), sharex=True,
                         squeeze=False)
    for k, i in enumerate(chans):
        nm = output_names[i]
        ax, axr = axes[2 * k, 0], axes[2 * k + 1, 0]
        ax.plot(time, measured[:, i], "k", lw=1.0, label="measured")
        for label, (y, fp) in fits.items():
            ax.plot(time, y[:, i], lw=0.9, label=f"{label}: fit {fp.get(nm, np.nan):.1f} %")
            axr.plot(time, measured[:, i] - y[:, i], lw=0.7, label=label)
        ax.set_ylabel(f"{nm} [{UNIT[nm]}]")
        ax.legend(loc="upper right", fontsize=8)
        axr.set_ylabel(f"residual {nm}")
        axr.axhline(0, color="0.5", lw=0.5)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        axes[0, 0].set_title(title, fontsize=10)
    return fig


def plot_residuals(ra: ResidualAnalysis, title: str = "",
                   ax: Sequence[Axes] | np.ndarray | None = None) -> Figure:
    """Residual autocorrelation and residual-input cross-correlation (99 % bands), the
    residual against alpha_dot and the residual acceleration against alpha_dot.

    Parameters
    ----------
    ra : ResidualAnalysis
        From :func:`workbench.ident.residual_analysis`.
    title : str
        Title of the figure.
    ax : 2 x 2 array of matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = axes_for(ax, 2, 2, figsize=(11, 7))
    ax = axes[0, 0]
    for nm, c in ra.autocorr.items():
        ax.plot(ra.lags, c, "o-", ms=3, label=nm)
    ax.axhspan(-ra.bound99, ra.bound99, color="0.85", label="99 % band")
    ax.set_xlabel("lag [samples]")
    ax.set_title("residual autocorrelation", fontsize=10)
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    if ra.xcorr:
        for nm, c in ra.xcorr.items():
            ax.plot(ra.xlags, c, "o-", ms=3, label=nm)
        ax.axhspan(-ra.bound99, ra.bound99, color="0.85", label="99 % band")
        ax.axvline(0, color="0.5", lw=0.5)
        ax.set_title("residual-input cross-correlation (lag > 0: u leads)", fontsize=10)
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "input not excited", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("lag [samples]")
    ax = axes[1, 0]
    for nm, b in ra.binned.get("alpha_dot", {}).items():
        if nm != "alpha":
            continue
        c = np.array(b["centers"])
        ax.fill_between(c, b["lo"], b["hi"], alpha=0.3)
        ax.plot(c, b["mean"], "o-", ms=3, label="alpha residual (bin mean, 99 % band)")
    ax.axhline(0, color="0.5", lw=0.5)
    ax.set_xlabel("alpha_dot [rad/s]")
    ax.set_ylabel("residual [rad]")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    b = ra.equation_error.get("binned_alpha_dot")
    if b:
        c = np.array(b["centers"])
        ax.fill_between(c, b["lo"], b["hi"], alpha=0.3)
        ax.plot(c, b["mean"], "o-", ms=3)
    ax.axhline(0, color="0.5", lw=0.5)
    ax.axvline(0, color="0.5", lw=0.5)
    ax.set_xlabel("alpha_dot [rad/s]")
    ax.set_ylabel("residual acceleration [rad/s^2]")
    ax.set_title(f"equation error: jump {ra.equation_error['jump']:.3g} rad/s^2 at "
                 f"alpha_dot = 0", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot_ranking(ranking: Ranking, ax: Axes | None = None) -> Figure:
    """Scores of the candidates (symmetric log scale; below the line: significant).

    Parameters
    ----------
    ranking : Ranking
        From :func:`workbench.ident.rank_effects`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    cands = ranking.candidates
    fig, ax = axes_for(ax, figsize=(8, 0.35 * max(len(cands), 3) + 1))
    y = np.arange(len(cands))
    sc = [c.score for c in cands]
    ax.barh(y, sc, color=["tab:red" if c.significant else "tab:gray" for c in cands])
    ax.set_yticks(y, [c.effect for c in cands])
    ax.invert_yaxis()
    ax.set_xscale("symlog", linthresh=10)
    ax.axvline(-10, color="k", ls="--", lw=0.8)
    ax.set_xlabel("score (BIC change with effective N; < -10 significant)")
    return fig


def plot_history(result: DiagnoseResult,
                 ax: Sequence[Axes] | np.ndarray | None = None) -> Figure:
    """Fit percent per output and the held-out error (the metric that decides) against
    the step of the loop; a rejected candidate is labelled "(rejected)".

    Parameters
    ----------
    result : DiagnoseResult
        From :func:`workbench.ident.diagnose`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    its = result.iterations
    fig, ax = axes_for(ax, figsize=(7, 4))
    steps = [it["step"] for it in its]
    for nm in its[0]["fit_percent"]:
        ax.plot(steps, [it["fit_percent"].get(nm, np.nan) for it in its], "o-", label=nm)
    labels = []
    for it in its:
        if it.get("candidate"):
            labels.append(it["candidate"] + ("" if it["accepted"] or it.get("forced")
                                             else " (rejected)"))
        else:
            labels.append("refit" if it.get("refit") else "given")
    ax.set_xticks(steps, labels, rotation=20, ha="right")
    ax.set_ylabel("fit [%] (" + result.horizon["kind"] + ")")
    ax.set_xlabel("step: effect tested")
    ax.grid(alpha=0.3)
    if all("heldout_error" in it for it in its):
        ax2 = ax.twinx()
        # the numbers of the history table: every step in the final channel weights
        ax2.semilogy(steps, [result._heldout_final(it) for it in its], "k--s", mfc="none",
                     label="held-out error")
        ax2.set_ylabel("held-out error (weighted MSE, final weights)")
        ax2.legend(loc="lower right")
    ax.legend(loc="lower left")
    return fig


def plot_diagnosis(result: DiagnoseResult) -> dict[str, Figure]:
    """All figures of a :class:`~workbench.ident.diagnose.DiagnoseResult`, by file stem.

    Save them with :func:`workbench.files.save_figures` (``suffix`` ``".png"``, or
    ``".svg"``/``".pdf"`` for vector figures).

    Parameters
    ----------
    result : DiagnoseResult
        From :func:`workbench.ident.diagnose`.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Keys ``compare``, ``residuals_initial``, ``residuals_final``, ``ranking``,
        ``history``.
    """
    m = result.measurement
    return {
        "compare": plot_compare(m.time, m.outputs,
                                {"as given": (result.initial.outputs, result.initial.fit_percent),
                                 "final": (result.final.outputs, result.final.fit_percent)},
                                title=f"{m.source}: {result.horizon['description']}"),
        "residuals_initial": plot_residuals(result.initial_residuals, "model as given"),
        "residuals_final": plot_residuals(result.final_residuals, "final model"),
        "ranking": plot_ranking(result.ranking),
        "history": plot_history(result),
    }


__all__ = ["plot_compare", "plot_diagnosis", "plot_history", "plot_ranking", "plot_residuals"]
