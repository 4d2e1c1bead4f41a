"""Figures of the studies' results: the paper's experiment (its Figs. 3-7 together) and
the sweep.

Computing and plotting are separate: every function takes results (and ``ax=None`` where
it draws one figure), draws and returns the figure(s); it never chooses a backend or
writes a file. Save with :func:`workbench.files.save_figure` (or
:func:`workbench.files.save_figures` for the dict of :func:`plot_all`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING
from collections.abc import Sequence

import numpy as np

from workbench.errors import OptionError
from workbench.plotting import axes_for
from workbench.sim.plots import (
    MODE_COLORS, plot_disturbance_time, plot_errors, plot_gp, plot_swingup, plot_tracking,
)

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from workbench.studies.experiment import ReproduceResult
    from workbench.studies.sweep import SweepResult


def plot_all(result: ReproduceResult) -> dict[str, Figure]:
    """All figures of a :class:`~workbench.studies.experiment.ReproduceResult`, by file stem.

    Save them with :func:`workbench.files.save_figures` (``suffix`` ``".png"``, or
    ``".svg"``/``".pdf"`` for vector figures).

    Parameters
    ----------
    result : ReproduceResult
        From :func:`workbench.studies.reproduce`.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Keys ``fig3_swingup``, ``fig4_gp``, ``fig5_disturbance``,
        ``fig5b_disturbance_tracking``, ``fig6_tracking``, ``fig7_errors``.
    """
    return {
        "fig3_swingup": plot_swingup(result.swingup),
        "fig4_gp": plot_gp(result.gp, result.swingup, result.params, result.gp_alt),
        "fig5_disturbance": plot_disturbance_time(
            result.swingup, result.gp, "Disturbance during the swing-up run (Fig. 5)"),
        "fig5b_disturbance_tracking": plot_disturbance_time(
            result.tracking["gp"], result.gp,
            "Disturbance during the tracking run with GP compensation"),
        "fig6_tracking": plot_tracking(result.tracking),
        "fig7_errors": plot_errors(
            result.tracking,
            {"gp_alt": result.tracking_alt} if result.tracking_alt is not None else None),
    }


def _median(values) -> float:
    """Median of the finite values; NaN (a gap in the curve) when a point has none."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")


def plot_sweep(sweep_result: SweepResult, ax: np.ndarray | Sequence[Axes] | None = None,
               quantity: str = "both", ncols: int | None = None) -> Figure:
    """Sweep figure: max tracking error per mode and GP-vs-observer reduction per dimension.

    Parameters
    ----------
    sweep_result : SweepResult
        From :func:`workbench.studies.sweep`.
    ax : array of matplotlib Axes, optional
        Where to draw: 2 x (number of dimensions) for ``"both"``, one per dimension
        otherwise; default a new figure.
    quantity : {"both", "error", "reduction"}
        ``"error"``: the median max tracking error of each mode; ``"reduction"``: the
        reduction of the max tracking error by the GP against the observer [%] (positive:
        the GP is better); ``"both"``: the two rows one above the other.
    ncols : int, optional
        Panels per row for ``"error"`` and ``"reduction"`` (default 3).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.ticker

    if quantity not in ("both", "error", "reduction"):
        raise OptionError(f"quantity = {quantity!r}; expected 'both', 'error' or 'reduction'")
    dims = list(dict.fromkeys(r["dimension"] for r in sweep_result.rows))
    n = len(dims)
    if quantity == "both":
        fig, axes = axes_for(ax, 2, n, figsize=(3.2 * n, 5.8), squeeze=False,
                             layout="constrained")
        err_ax, red_ax = list(axes[0]), list(axes[1])
    else:
        nc = min(ncols or 3, n)
        nr = -(-n // nc)
        fig, axes = axes_for(ax, nr, nc, figsize=(2.5 * nc, 2.3 * nr), squeeze=False,
                             layout="constrained")
        flat = list(np.asarray(axes).ravel())
        for a_ in flat[n:]:
            a_.set_visible(False)
        err_ax = flat[:n] if quantity == "error" else [None] * n
        red_ax = flat[:n] if quantity == "reduction" else [None] * n
    pls = tuple(getattr(sweep_result, "pipelines", ("paper",)))
    for j, dim in enumerate(dims):
        rows = [r for r in sweep_result.rows if r["dimension"] == dim]
        vals = sorted({r["value"] for r in rows})
        if err_ax[j] is not None:
            for mode in ("none", "observer", "gp"):
                med = [_median([r[f"max_{mode}"] for r in rows if r["value"] == v]) for v in vals]
                err_ax[j].plot(vals, 1e3 * np.array(med), "o-", color=MODE_COLORS[mode],
                               label=mode, ms=4)
            err_ax[j].set_ylim(bottom=0)
        if red_ax[j] is not None:
            for i, pl in enumerate(pls):
                key = "reduction_percent" if len(pls) == 1 else f"reduction_percent:{pl}"
                red = [_median([r[key] for r in rows if r["value"] == v]) for v in vals]
                red_ax[j].plot(vals, red, "s-", color="k" if i == 0 else f"C{i}", ms=4,
                               label=pl)
            red_ax[j].axhline(0, color="0.5", lw=0.8)
            red_ax[j].axhline(40, color="tab:red", lw=0.8, ls="--")
        for a_ in (err_ax[j], red_ax[j]):
            if a_ is None:
                continue
            if sweep_result.log_scale.get(dim):
                a_.set_xscale("log")
                a_.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
            a_.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(vals))
            a_.set_xticklabels([f"{v:g}" for v in vals], fontsize=7, rotation=30)
            a_.tick_params(axis="y", labelsize=7)
            a_.grid(alpha=0.3)
            a_.set_xlabel(sweep_result.units.get(dim, dim), fontsize=8)
        if quantity == "both":
            err_ax[j].set_title(dim, fontsize=9)
    first_err = next((a_ for a_ in err_ax if a_ is not None), None)
    first_red = next((a_ for a_ in red_ax if a_ is not None), None)
    if first_err is not None:
        for a_ in err_ax if quantity == "error" else err_ax[:1]:
            a_.set_ylabel("max |y - y_d| [mm]", fontsize=8)
        first_err.legend(fontsize=7)
    if first_red is not None:
        for a_ in red_ax if quantity == "reduction" else red_ax[:1]:
            a_.set_ylabel("reduction [%]", fontsize=8)
        if len(pls) > 1:
            first_red.legend(fontsize=6, title="training pipeline", title_fontsize=6)
    if quantity == "both":
        fig.suptitle("Sweep: where the GP-based compensation helps (median over seeds; "
                     "reduction > 0: the GP is better, dashed: the paper's 40 %)", fontsize=10)
    return fig


__all__ = ["plot_all", "plot_sweep"]
