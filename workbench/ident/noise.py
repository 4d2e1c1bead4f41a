"""The noise level of a sampled channel, from its third differences (the definition in
:mod:`workbench.ident.residuals`). A module of its own, importing nothing of the package,
so the size guard, which the measurement loader imports, can use it too."""

from __future__ import annotations

import numpy as np
from scipy import stats


def quantisation_step(y: np.ndarray) -> float:
    """The step ``q`` of the grid every sample of ``y`` lies on [its unit], 0.0 when the
    channel is not quantised (or constant)."""
    y = np.asarray(y, float)
    levels = np.unique(np.round(y, 12))
    steps = np.diff(levels)
    q = float(np.min(steps)) if steps.size else 0.0
    # quantised: every sample on the grid of the smallest step (also a carriage that
    # travels over more levels than there are samples)
    if q > 0 and bool(np.all(np.abs((y - levels[0]) / q
                                    - np.round((y - levels[0]) / q)) < 1e-3)):
        return q
    return 0.0


def noise_level(y: np.ndarray) -> float:
    """Measurement noise std of a sampled signal [its unit] (see module docstring).

    On quantised data the third differences are whole multiples of the step ``q``, so
    their median absolute deviation jumps between 0 and ``q``; there the mean absolute
    deviation (continuous, ``sqrt(pi/2)`` times it for a Gaussian) estimates the noise
    and the quantisation error together, and ``q/sqrt(12)`` is the floor.
    """
    d3 = np.diff(y, 3)
    q = quantisation_step(y)
    if q > 0:
        dev = np.abs(d3 - np.median(d3))
        s = float(np.sqrt(np.pi / 2) * np.mean(dev)) / np.sqrt(20.0)
        return float(max(s, q / np.sqrt(12.0)))
    return float(stats.median_abs_deviation(d3, scale="normal")) / np.sqrt(20.0)


__all__ = ["noise_level", "quantisation_step"]
