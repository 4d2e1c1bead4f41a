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

from workbench.ident.evidence.check import TRANSIENT_T1
from workbench.plotting import axes_for

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from workbench.ident.evidence.check import ModelCheck
    from workbench.ident.search.diagnose import DiagnoseResult
    from workbench.ident.search.ranking import Ranking
    from workbench.ident.evidence.residuals import ResidualAnalysis
    from workbench.ident.fitting.simulate import ModelResponse

UNIT = {"alpha": "rad", "x": "m"}
#: points per line above which a time series is drawn as its envelope (the minimum and
#: maximum of each of MAX_POINTS / 2 equal slices, in time order): at the figures' width
#: of about 1100 pixels the drawing is the same, and a 30 s log at 1 kHz draws in a tenth
#: of the time
MAX_POINTS = 4000


def envelope(time: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """The samples of a long series that its drawing shows: in each of ``max_points / 2``
    equal slices of the samples the smallest and the largest value, in time order, and
    the first and last sample.

    Parameters
    ----------
    time : numpy.ndarray, shape (N,)
        Sample times [s].
    y : numpy.ndarray, shape (N,)
        Values.
    max_points : int
        Most points kept; a series no longer than that is returned as it is.

    Returns
    -------
    time, y : numpy.ndarray, shape (M,)
        M <= max_points + 2 samples of the series (all of them when N <= max_points);
        the extremes of every slice are kept, so the range of the series is too.
    """
    time, y = np.asarray(time, dtype=float), np.asarray(y, dtype=float)
    n = y.size
    if n <= max_points:
        return time, y
    bins = max(max_points // 2, 1)
    per = -(-n // bins)
    pad = np.concatenate([y, np.full(bins * per - n, y[-1])]).reshape(bins, per)
    base = np.arange(bins) * per
    bad = np.isnan(pad)                     # a gap is neither extreme
    lo = np.argmin(np.where(bad, np.inf, pad), axis=1)
    hi = np.argmax(np.where(bad, -np.inf, pad), axis=1)
    idx = np.unique(np.clip(np.concatenate([base + lo, base + hi, [0, n - 1]]), 0, n - 1))
    return time[idx], y[idx]


def _line(ax: Axes, time: np.ndarray, y: np.ndarray, *args, **kw) -> None:
    ax.plot(*envelope(time, y), *args, **kw)


def plot_compare(time: np.ndarray, measured: np.ndarray, fits: dict,
                 output_names: Sequence[str] = ("alpha", "x"), title: str = "",
                 ax: Axes | Sequence[Axes] | np.ndarray | None = None,
                 transient_s: float = 0.0) -> Figure:
    """Measured outputs against one or more model outputs, with the residuals.

    Each model keeps one colour in the output and the residual panels; the legends sit
    above the panels, off the data.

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
        Title of the figure.
    ax : array of 2 * (number of fitted outputs) matplotlib Axes, optional
        Where to draw (output, residual per fitted output); default a new figure.
    transient_s : float
        Length of the estimated initial state's transient from the first sample [s]
        (e.g. five time constants of the velocity loop); shaded in the residual panels,
        whose vertical range then covers the residual after it, so that a wrong initial
        state (a spike at t = 0) does not flatten the rest. The extreme value left off
        the axis is written above the panel. 0: no transient.

    Returns
    -------
    matplotlib.figure.Figure
    """
    chans = [i for i, nm in enumerate(output_names)
             if any(nm in fp for _, fp in fits.values())]
    height = 3.4 * len(chans)
    fig, axes = axes_for(ax, 2 * len(chans), 1, figsize=(10, height), sharex=True,
                         squeeze=False)
    if ax is None:
        # a fixed layout (a layout engine measures every artist on each drawing): room
        # above each output panel for its legend, and above all for the title
        fig.subplots_adjust(left=0.1, right=0.98, bottom=0.5 / height,
                            top=1.0 - (0.55 if title else 0.3) / height, hspace=0.32)
    time = np.asarray(time, dtype=float)
    after = time >= time[0] + transient_s if transient_s > 0 else np.ones(time.size, bool)
    for k, i in enumerate(chans):
        nm = output_names[i]
        ax, axr = axes[2 * k, 0], axes[2 * k + 1, 0]
        _line(ax, time, measured[:, i], "k", lw=1.0, label="measured")
        res = []
        for j, (label, (y, fp)) in enumerate(fits.items()):
            color = f"C{j}"
            _line(ax, time, y[:, i], lw=0.9, color=color,
                  label=f"{label}: fit {fp.get(nm, np.nan):.1f} %")
            r = measured[:, i] - y[:, i]
            _line(axr, time, r, lw=0.7, color=color)
            res.append(r)
        ax.set_ylabel(f"{nm} [{UNIT[nm]}]")
        ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=len(fits) + 1,
                  fontsize=8, frameon=False, borderaxespad=0.2)
        axr.set_ylabel(f"residual {nm} [{UNIT[nm]}]")
        axr.axhline(0, color="0.5", lw=0.5)
        if transient_s > 0 and after.any() and not after.all():
            _clip_transient(axr, time, np.array(res), after)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _clip_transient(axr: Axes, time: np.ndarray, res: np.ndarray, after: np.ndarray) -> None:
    """Shade the initial-state transient; when its residual reaches beyond the rest's
    range, fit the axis to the rest and write the extreme value left off."""
    t_end = float(time[np.argmax(after)])
    axr.axvspan(float(time[0]), t_end, color="0.9", lw=0, zorder=0)
    lo, hi = float(res[:, after].min()), float(res[:, after].max())
    pad = 0.1 * max(hi - lo, 1e-15)
    lo, hi = lo - pad, hi + pad
    before = res[:, ~after]
    j = np.unravel_index(np.argmax(np.abs(before)), before.shape)
    peak = float(before[j])
    if lo <= before.min() and before.max() <= hi:
        return
    axr.set_ylim(lo, hi)
    # above the panel, as the legends: off the data
    axr.text(0.0, 1.02, f"initial-state transient (shaded, {t_end - float(time[0]):.2g} s): "
             f"residual {peak:+.3g} at t = {float(time[j[1]]):.3g} s, off the axis",
             transform=axr.transAxes, ha="left", va="bottom", fontsize=7)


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
    if ax is None:      # a fixed layout, as plot_compare
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.9 if title else 0.94,
                            hspace=0.3, wspace=0.22)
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
    """All figures of a :class:`~workbench.ident.search.diagnose.DiagnoseResult`, by file stem.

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
    transient = 0.0 if result.horizon.get("kind") == "prediction" else \
        TRANSIENT_T1 * float(result.params_initial.plant["T1"])
    return {
        "compare": plot_compare(m.time, m.outputs,
                                {"as given": (result.initial.outputs, result.initial.fit_percent),
                                 "final": (result.final.outputs, result.final.fit_percent)},
                                title=f"{m.source}: {result.horizon['description']}",
                                transient_s=transient),
        "residuals_initial": plot_residuals(result.initial_residuals, "model as given"),
        "residuals_final": plot_residuals(result.final_residuals, "final model"),
        "ranking": plot_ranking(result.ranking),
        "history": plot_history(result),
    }


def plot_check(check: ModelCheck) -> dict[str, Figure]:
    """The figures of ``workbench compare``, by file stem.

    Parameters
    ----------
    check : ModelCheck
        From :func:`workbench.ident.evidence.check.check_model`.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        ``compare`` (measured against the model, residuals; the initial-state transient
        shaded) and ``residuals`` (whiteness, input cross-correlation, the binned
        residual and the equation error, :func:`plot_residuals`).
    """
    m, c = check.measurement, check.comparison
    return {
        "compare": plot_compare(m.time, m.outputs, {"model": (c.predicted, c.fit_percent)},
                                output_names=c.output_names,
                                title=f"{m.source}: {c.horizon.describe(m.dt)}",
                                transient_s=check.transient_s),
        "residuals": plot_residuals(check.residuals, "model as given"),
    }


def plot_response(response: ModelResponse, ax: Sequence[Axes] | np.ndarray | None = None,
                  output_names: Sequence[str] = ("alpha", "x")) -> Figure:
    """A simulated model response: each output and the input against time.

    Parameters
    ----------
    response : ModelResponse
        From :meth:`workbench.ident.fitting.simulate.Simulator.run`.
    ax : array of (outputs + 1) matplotlib Axes, optional
        Where to draw; default a new figure.
    output_names : sequence of str
        Names of the outputs (``"alpha"`` [rad], ``"x"`` [m]).

    Returns
    -------
    matplotlib.figure.Figure
    """
    y = np.asarray(response.outputs).reshape(len(response.time), -1)
    fig, axes = axes_for(ax, y.shape[1] + 1, 1, figsize=(7.5, 2.0 * (y.shape[1] + 1)),
                         sharex=True)
    axes = np.asarray(axes).reshape(-1)
    units = {"alpha": "rad", "x": "m"}
    for i in range(y.shape[1]):
        nm = output_names[i] if i < len(output_names) else f"y{i}"
        axes[i].plot(response.time, y[:, i], lw=1.0)
        axes[i].set_ylabel(f"{nm} [{units.get(nm, '-')}]")
        axes[i].grid(alpha=0.3)
    axes[-1].step(response.time, response.inputs, where="post", lw=1.0, color="tab:green")
    axes[-1].set_ylabel("u [m/s]")
    axes[-1].set_xlabel("t [s]")
    axes[-1].grid(alpha=0.3)
    axes[0].set_title("Model response", fontsize=10)
    return fig


__all__ = ["MAX_POINTS", "envelope", "plot_check", "plot_compare", "plot_diagnosis",
           "plot_history", "plot_ranking", "plot_residuals", "plot_response"]
