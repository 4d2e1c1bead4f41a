"""Figures of the pointwise verification (computing is in :mod:`workbench.verify.pointwise`).

Every function takes a :class:`~workbench.verify.pointwise.VerifyResult` and ``ax=None``
(python-control's convention, see :mod:`workbench.plotting`), draws and returns the
figure; none chooses a backend or writes a file.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from workbench.plotting import axes_for
from workbench.verify.pointwise import EPS

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from workbench.verify.pointwise import VerifyResult


def plot_pole_deviation(result: VerifyResult, ax: Axes | None = None) -> Figure:
    """Relative deviation of the placed poles and characteristic coefficients over alpha.

    Parameters
    ----------
    result : VerifyResult
        From :func:`workbench.verify.pointwise.verify`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = axes_for(ax, figsize=(7, 4))
    al = result.alpha
    ax.semilogy(al, np.maximum(result.controller_coeff_error, EPS / 10),
                label="controller: char. poly coefficients")
    ax.semilogy(al, result.controller_eig_deviation,
                label="controller: max |lambda - s_R| / |s_R|")
    ax.semilogy(al, result.controller_eig_floor, "--",
                label="eig round-off floor (eps||A_R||)^(1/4)/|s_R|")
    ax.semilogy(al, np.maximum(result.observer_coeff_error, EPS / 10),
                label="observer: char. poly coefficients")
    ax.semilogy(al, result.observer_eig_deviation, label="observer: max |lambda - s_O| / |s_O|")
    ax.set_xlabel("alpha [rad]")
    ax.set_ylabel("relative deviation")
    ax.set_title("Pole placement over |alpha| < pi/2")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def plot_conditioning(result: VerifyResult, ax: Axes | None = None) -> Figure:
    """Conditioning of the controllability matrix Q_S and of the observability matrix.

    Parameters
    ----------
    result : VerifyResult
        From :func:`workbench.verify.pointwise.verify`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = axes_for(ax, figsize=(7, 4))
    al = result.alpha
    ax.semilogy(al, result.ctrb_cond, label="cond(Q_S) (2-norm)")
    ax.semilogy(al, np.abs(result.det_Q_S), label="|det Q_S|")
    ax.semilogy(al, result.obsv_cond, label="cond(obsv(A_O, C))")
    ax.set_xlabel("alpha [rad]")
    ax.set_title("Controllability and observability over |alpha| < pi/2")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_verification(result: VerifyResult) -> dict[str, Figure]:
    """Both figures, by file stem (``pole_deviation``, ``controllability``).

    Parameters
    ----------
    result : VerifyResult
        From :func:`workbench.verify.pointwise.verify`.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
    """
    return {"pole_deviation": plot_pole_deviation(result),
            "controllability": plot_conditioning(result)}


__all__ = ["plot_conditioning", "plot_pole_deviation", "plot_verification"]
