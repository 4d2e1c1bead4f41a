"""Axes handling shared by the ``plot_*`` functions (python-control's convention).

Every plot function takes ``ax=None`` and returns the :class:`matplotlib.figure.Figure`
it drew in: without ``ax`` it opens a new figure (through pyplot, so a notebook shows
it), with ``ax`` it draws into the axes given. No plot function chooses a backend or
writes a file; saving is a separate step (:func:`workbench.files.save_figure`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.errors import InputTypeError, OptionError

if TYPE_CHECKING:      # annotations only
    from matplotlib.figure import Figure


def axes_for(ax: Any, nrows: int = 1, ncols: int = 1, **subplots_kw: Any) -> tuple[Figure, Any]:
    """The figure and axes a plot function draws in.

    Parameters
    ----------
    ax : matplotlib.axes.Axes, array of Axes or None
        Axes given by the caller (``nrows * ncols`` of them, any array shape), or None
        for a new figure.
    nrows, ncols : int
        Layout of a new figure, and the number of axes expected when ``ax`` is given.
    **subplots_kw
        Passed to :func:`matplotlib.pyplot.subplots` for a new figure (``figsize``,
        ``sharex``, ``gridspec_kw``, ...).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : matplotlib.axes.Axes or numpy.ndarray of Axes
        One Axes when ``nrows == ncols == 1``, else an array of shape (nrows, ncols)
        (or (nrows,) / (ncols,) for a single row or column, as ``plt.subplots`` does).

    Raises
    ------
    InputTypeError
        ``ax`` is not an Axes or an array of them (e.g. a file path: plot functions
        write no file).
    OptionError
        ``ax`` holds a different number of axes than the plot needs.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        return plt.subplots(nrows, ncols, **subplots_kw)
    if isinstance(ax, (list, tuple, np.ndarray)):
        arr = np.asarray(ax, dtype=object)
    else:                                  # one Axes (or a wrong value, reported below)
        arr = np.empty(1, dtype=object)
        arr[0] = ax
    bad = [a for a in arr.reshape(-1) if not (hasattr(a, "figure") and hasattr(a, "plot"))]
    if bad:
        raise InputTypeError(
            f"ax = {bad[0]!r} ({type(bad[0]).__name__}) is not a matplotlib Axes; plot "
            "functions draw and return a figure and write no file: save it with "
            "workbench.files.save_figure")
    if arr.size != nrows * ncols:
        raise OptionError(f"ax holds {arr.size} axes; this plot needs {nrows * ncols} "
                          f"({nrows} x {ncols})")
    flat = arr.reshape(-1)
    fig = flat[0].figure
    if nrows * ncols == 1:
        return fig, flat[0]
    squeeze = subplots_kw.get("squeeze", True)
    shape = (nrows, ncols) if not squeeze or (nrows > 1 and ncols > 1) else (nrows * ncols,)
    return fig, flat.reshape(shape)


__all__ = ["axes_for"]
