"""The noise level and resolution of a sampled channel, as the data come.

A channel may be a raw floating-point signal, an encoder's angle (counts times a scale,
perhaps offset), or either of them as another tool printed it: a CSV with four to eight
decimals rounds every value to its printed resolution, so the grid of a 12-bit encoder
written with ``%.6f`` prints its steps as 0.001533 and 0.001534 rad. :func:`resolution`
finds what the data can tell: the printed resolution (the decimals every value has), the
encoder grid (its step from a least-squares fit of the levels against their indices,
checked to the printed resolution) and from both the floor of the noise level.

The noise level is estimated from differences of order 3 to 6 (third differences are
the definition in :mod:`workbench.ident.evidence.residuals`), the smallest of the four estimates:
white noise gives each order the same level (its k-th difference has the variance
C(2k, k) sigma^2), while the motion leaks into the k-th difference as (omega dt)^k, so
at 100-200 Hz a carriage under a rich input read 1.2-6.5 times its noise from third
differences and 1.05-3.3 times from the least of them. Given the inputs, the part of
each difference their differences explain is taken out first (:func:`_input_part`: the
motion a switching or noisy command drives); the carriage then reads 0.99-1.02 times its
noise (``python analyses/noise_orders.py``, which prints the ratios per channel). On an encoder's grid the scale is the clipped RMS of the
differences (:func:`_grid_scale`). A module of its own, importing nothing of the
package, so the size guard, which the measurement loader imports, can use it too.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
from workbench.protocol import ResultProtocol

#: decimals tried for the printed resolution (beyond this a value is a full double)
MAX_DECIMALS = 12
#: share of the samples that must lie on the grid (a few interpolated or corrupted
#: samples, as from a resampled dropped sample, do not hide an encoder)
GRID_SHARE = 0.99
#: a step is a single grid step when it is within this factor of the smallest step
#: (rounding to the printed resolution moves a step by at most one resolution)
SINGLE_STEP = 1.5
#: the quantile of the steps between distinct levels taken as the first guess of the grid
#: step (a channel that skips levels moving fast still has this share of single steps)
STEP_QUANTILE = 0.05

#: the median absolute deviation of a standard normal variable, scipy.special.ndtri(0.75)
NORMAL_MAD = 0.6744897501960817
#: orders of the differences the noise level is estimated from (the least estimate)
ORDERS = (3, 4, 5, 6)


@dataclass(frozen=True)
class Resolution(ResultProtocol):
    """What a channel's values tell about its sensor.

    Attributes
    ----------
    step : float
        Step of the grid the samples lie on [the channel's unit]; 0.0 when the channel
        is not quantised (or constant).
    printed : float
        The printed resolution: 10^-d for the fewest decimals d that every value has
        (0.0 for full-precision numbers).
    decimals : int or None
        That d, or None.
    on_grid : float
        Share of the samples within the tolerance of the grid (1.0 without a grid).
    floor : float
        The smallest noise level the data allow [unit]: ``step / sqrt(12)`` on a grid,
        ``printed / sqrt(12)`` otherwise, and never 0 for a channel that varies.
    """

    step: float
    printed: float
    decimals: int | None
    on_grid: float
    floor: float

    def to_dict(self) -> dict:
        return {"step": self.step, "printed": self.printed, "decimals": self.decimals,
                "on_grid": self.on_grid, "floor": self.floor}


def printed_decimals(y: np.ndarray) -> int | None:
    """The fewest decimals ``d`` (0..``MAX_DECIMALS``) that every finite value of ``y``
    has, as a CSV printed with ``%.{d}f`` leaves them; None for full-precision values."""
    y = np.asarray(y, float)
    y = y[np.isfinite(y)]
    if y.size == 0:
        return None
    # the double nearest a printed decimal is within a few ulps of it
    tol = 8 * np.finfo(float).eps * max(1.0, float(np.max(np.abs(y))))
    for d in range(MAX_DECIMALS + 1):
        if np.all(np.abs(y - np.round(y, d)) <= tol):
            return d
    return None


def _grid_fit(levels: np.ndarray, q: float, tol: float) -> tuple[float, float]:
    """Least-squares fit ``level = c + k q`` of the distinct levels on their grid
    indices ``k`` (rounded with the step ``q``), twice more on the levels the fit leaves
    near the grid (a few off-grid levels must not shift it): the refined step and the
    offset."""
    k = np.round((levels - levels[0]) / q)
    keep = np.ones(levels.size, bool)
    c = float(levels[0])
    for _ in range(3):
        if np.ptp(k[keep]) == 0:
            return q, c
        q, c = (float(v) for v in np.polyfit(k[keep], levels[keep], 1))
        r = np.abs(levels - (c + k * q))
        keep = r <= 3.0 * float(np.median(r)) + tol
    return q, c


#: share of samples equal to their predecessor from which a channel that is off any grid
#: overall takes the grid of those samples as its noise floor (a resampled encoder)
REST_SHARE = 0.05


def resolution(y: np.ndarray) -> Resolution:
    """The printed resolution and the encoder grid of a channel (see module docstring).

    The grid's step is found from the smallest step between distinct levels, refined by
    the mean of the single steps (rounding to the printed resolution telescopes out of
    it) and then by a least-squares fit of every level on its index, so that a grid of
    thousands of levels printed with six decimals keeps its indices. Every sample must
    then lie within the printed resolution (plus rounding of the doubles) of the fitted
    grid; at least :data:`GRID_SHARE` of them.

    Parameters
    ----------
    y : numpy.ndarray, shape (N,)
        The channel [its unit].

    Returns
    -------
    Resolution
    """
    y = np.asarray(y, float)
    y = y[np.isfinite(y)]
    dec = printed_decimals(y)
    printed = 10.0 ** -dec if dec is not None else 0.0
    levels = np.unique(np.round(y, MAX_DECIMALS)) if y.size else y
    scale = max(1.0, float(np.max(np.abs(y)))) if y.size else 1.0
    eps = 64 * np.finfo(float).eps * scale
    steps = np.diff(levels)
    step = 0.0
    share = 1.0
    if steps.size:
        # the smallest populated step: a few off-grid levels (interpolated samples) make
        # smaller steps, too few to move this quantile
        q0 = float(np.quantile(steps, STEP_QUANTILE))
        single = steps[(steps >= q0 / SINGLE_STEP) & (steps <= SINGLE_STEP * q0)]
        # rounding to the printed resolution: 0.001533 and 0.001534 for one step
        q = float(np.mean(single)) if single.size else q0
        tol = 0.5 * printed + eps + 1e-6 * q
        if q > 2 * tol:
            for _ in range(2):
                q, c = _grid_fit(levels, q, tol)
            on = np.abs(y - (c + q * np.round((y - c) / q))) <= 2 * tol
            share = float(np.mean(on))
            if share >= GRID_SHARE:
                step = q
        elif printed > 0:
            # the steps are the printed resolution itself: the print is the grid
            step = printed
    rest_step = 0.0
    if step == 0 and y.size >= 40:
        # a resampled encoder (``--resample``): the samples at rest keep their grid, the
        # interpolated ones between do not. Their grid is the floor, not the doubles'
        # resolution: the noise level of such a channel read 1e-11..1e-14 otherwise
        rest = y[1:][np.diff(y) == 0]
        if rest.size >= max(20, REST_SHARE * y.size) and np.unique(rest).size >= 2:
            rest_step = resolution(rest).step
    if step > 0:
        floor = step / np.sqrt(12.0)
    elif rest_step > 0:
        # linear interpolation between two samples with independent cell errors keeps
        # (1 - w)^2 + w^2 of their variance, 2/3 on average over the weight w
        floor = rest_step / np.sqrt(12.0) * np.sqrt(2.0 / 3.0)
    elif printed > 0:
        floor = printed / np.sqrt(12.0)
    else:
        # full-precision values: the doubles' own resolution at the channel's scale
        floor = eps / np.sqrt(12.0)
    return Resolution(step=float(step), printed=float(printed), decimals=dec,
                      on_grid=share if step > 0 else 1.0, floor=float(floor))


def quantisation_step(y: np.ndarray) -> float:
    """The step ``q`` of the grid the samples of ``y`` lie on [its unit], 0.0 when the
    channel is not quantised (or constant); rounded, scaled and offset grids included
    (:func:`resolution`)."""
    return resolution(y).step


#: lags of the input's differences, in samples, that :func:`noise_level` takes out of
#: the outputs' (see :func:`_input_part`)
INPUT_LAGS = (-2, -1, 0, 1)


def _input_part(dk: np.ndarray, u: np.ndarray | None, k: int) -> np.ndarray:
    """The ``k``-th differences ``dk`` of an output (shape (N - k,)) less their
    least-squares fit on the ``(k - 2)``-th differences of the inputs ``u`` (shape
    (N, m)) at the lags :data:`INPUT_LAGS`; ``dk`` itself without inputs that vary.

    The carriage follows the commanded velocity through its loop, held between samples:
    ``x[j+1] - (1 + p) x[j] + p x[j-1] = b0 u[j] + b1 u[j-1]``. The k-th difference of x
    is then the (k-2)-th difference of the command at two lags plus ``1 - p`` times the
    (k-1)-th difference of x, which is one order smoother. A command that switches (a
    PRBS) or follows a noisy feedback moves x at every sample, and at 100-200 Hz that
    motion read as noise (1.1-1.5 times the truth in the corpus's x, on cases c00-044,
    c00-066 and c00-072). The inputs are known without the outputs' noise, so the fit
    removes the motion they drive and leaves the noise's differences (less ``m * 4``
    degrees of freedom of thousands). The lags reach one sample into the future and two
    back (a dead time or a lag in the actuator)."""
    if u is None:
        return dk
    u = np.asarray(u, float).reshape(dk.size + k, -1)
    du = np.diff(u, k - 2, axis=0)                       # du[j] holds u[j .. j+k-2]
    rows = np.arange(-min(INPUT_LAGS), min(dk.size, du.shape[0] - max(INPUT_LAGS)))
    cols = [du[rows + lag, c] for c in range(du.shape[1]) if np.ptp(du[:, c]) > 0
            for lag in INPUT_LAGS]
    if not cols or rows.size < 10 * len(cols):
        return dk
    a = np.column_stack(cols)
    beta = np.linalg.lstsq(a, dk[rows], rcond=None)[0]
    return dk[rows] - a @ beta


#: entries beyond this many times the mean-absolute-deviation scale are left out of the
#: RMS of :func:`_grid_scale` (a Gaussian loses 6e-7 of its variance there)
CLIP = 5.0


def _grid_scale(d: np.ndarray) -> float:
    """The std of a quantised channel's differences (or polynomial residuals) ``d``: their
    RMS about the median, leaving out entries beyond :data:`CLIP` times the Gaussian
    scale of the mean absolute deviation (a few the motion leaks into).

    Not the mean absolute deviation itself: for white errors of any distribution the
    variance of the differences is the error's variance times their gain, while the
    mean absolute deviation is the std only for a Gaussian. An encoder's error is far
    from one: two or three levels where a noise below the step dithers it, a slope times
    a uniform stamp error on a jittered log. The corpus's encoder channels read 0.78 of
    the truth on a 2 kHz balancing run's angle with a noise of 0.23 steps (c00-089) and
    0.85 on a 100 Hz hanging run's x jittered by 0.18 intervals (c00-000); their RMS
    reads 0.98 and 1.05."""
    r = d - np.median(d)
    s0 = float(np.sqrt(np.pi / 2) * np.mean(np.abs(r)))
    if s0 == 0:
        return 0.0
    r = r[np.abs(r) <= CLIP * s0]
    return float(np.sqrt(np.mean(r ** 2)))


def noise_level(y: np.ndarray, u: np.ndarray | None = None) -> float:
    """Measurement noise std of a sampled signal [its unit] (see module docstring),
    never below the floor of :func:`resolution` (never 0 for a channel that varies).

    The least of the estimates from the differences of orders :data:`ORDERS`. On
    quantised data the differences are whole multiples of the step ``q``, so
    their median absolute deviation jumps between 0 and ``q``; there the mean absolute
    deviation (continuous, ``sqrt(pi/2)`` times it for a Gaussian) sets the scale of the
    clipped RMS (:func:`_grid_scale`) that estimates the noise and the quantisation
    error together, and ``q/sqrt(12)`` is the floor.

    Limits: every estimate here (differences, polynomial residuals) takes the error to be
    white. Where a grid's rounding of the motion itself dominates it (a white noise of a
    few hundredths of the step), the error is a function of the motion and correlated
    from sample to sample: the corpus's encoder angle at 5 kHz with a noise of 0.027
    steps (c00-077) and its carriage printed with four decimals at 200 Hz (c00-060) read
    1.15 and 1.10 times the truth, and the residuals of their errors alone read the same.

    Parameters
    ----------
    y : numpy.ndarray, shape (N,)
        The channel's samples on a uniform grid.
    u : numpy.ndarray, shape (N,) or (N, m), optional
        The inputs on the same grid: the part of each difference their differences
        explain is taken out first (:func:`_input_part`: the motion a switching or
        noisy command drives, which differences at low rates read as noise).

    Returns
    -------
    float
    """
    y = np.asarray(y, float)
    res = resolution(y)
    est = []
    for k in ORDERS:
        dk = np.diff(y, k)
        if dk.size == 0:
            break
        dk = _input_part(dk, u, k)
        c = np.sqrt(float(comb(2 * k, k)))
        if res.step > 0:
            est.append(_grid_scale(dk) / c)
        else:
            # scipy.stats.median_abs_deviation(dk, scale="normal"), bit for bit, without
            # importing scipy.stats (a second of a command's start)
            est.append(float(np.median(np.abs(dk - np.median(dk))) / NORMAL_MAD) / c)
    if not est:
        return float(res.floor)
    return float(max(min(est), res.floor))


#: neighbours on each side of a sample in the interpolating polynomials of
#: :func:`noise_level_irregular` (a cubic and a quintic; the least estimate)
HALF_WIDTHS = (2, 3)


def _lagrange_residuals(t: np.ndarray, y: np.ndarray, h: int) -> np.ndarray:
    """Each interior sample minus the polynomial through its ``h`` neighbours on each
    side (at the true instants), divided by its noise gain ``sqrt(1 + sum l_i^2)``: for
    white noise of std sigma every entry has std sigma, whatever the spacing."""
    n = t.size
    j = np.arange(h, n - h)
    offs = [o for o in range(-h, h + 1) if o != 0]
    tj = t[j]
    r = y[j].copy()
    gain = np.ones(j.size)
    for a in offs:
        la = np.ones(j.size)
        for b in offs:
            if b != a:
                la *= (tj - t[j + b]) / (t[j + a] - t[j + b])
        r -= la * y[j + a]
        gain += la ** 2
    return r / np.sqrt(gain)


def _input_part_irregular(t: np.ndarray, z: np.ndarray, u: np.ndarray | None,
                          h: int) -> np.ndarray:
    """The residuals ``z`` of :func:`_lagrange_residuals` (half width ``h``) of an output
    less their least-squares fit on the inputs' residuals of half width ``h - 1`` at the
    lags :data:`INPUT_LAGS`: the irregular instants' counterpart of :func:`_input_part`
    (the polynomial through ``h`` neighbours a side takes out the motion to order
    ``2 h - 1``; the carriage's position is the command's second integral, so the
    command's residuals two orders lower hold what of its switching reaches them).

    Without it a hanging run's carriage, decimated by the size guard to 200 Hz from a
    log with dropped samples, read 1.19 and 1.24 times the truth (corpus cases c00-057
    and c00-009)."""
    if u is None or h < 2:
        return z
    u = np.asarray(u, float).reshape(t.size, -1)
    lo, hi = -min(INPUT_LAGS), max(INPUT_LAGS)
    # z[j] belongs to sample j + h; the inputs' residuals of half width h - 1 to j + h - 1
    cols = []
    for c in range(u.shape[1]):
        if np.ptp(u[:, c]) == 0:
            continue
        zu = _lagrange_residuals(t, u[:, c], h - 1)[1:-1]      # aligned with z
        for lag in INPUT_LAGS:
            cols.append(zu[lo + lag:zu.size - hi + lag])
    if not cols:
        return z
    zz = z[lo:z.size - hi]
    if zz.size < 10 * len(cols):
        return z
    a = np.column_stack(cols)
    beta = np.linalg.lstsq(a, zz, rcond=None)[0]
    return zz - a @ beta


def noise_level_irregular(t: np.ndarray, y: np.ndarray, u: np.ndarray | None = None
                          ) -> float:
    """Measurement noise std of samples ``y`` taken at the irregular instants ``t``
    (jittered or dropped samples) [the unit of ``y``], never below the floor of
    :func:`resolution`.

    Differences of samples at irregular instants mix the timing error with the noise
    (the slope times the jitter). Here each sample is compared with the polynomial
    through its neighbours at their true instants (a cubic and a quintic,
    :data:`HALF_WIDTHS`), which follows the motion to fourth or sixth order whatever the
    spacing; the least of the two robust estimates, as :func:`noise_level` does with its
    orders. This is the noise of the samples as written, before any interpolation.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Sample instants [s], strictly increasing.
    y : numpy.ndarray, shape (N,)
        Samples.
    u : numpy.ndarray, shape (N,) or (N, m), optional
        The inputs at the same instants: the part of each residual theirs explain is
        taken out first (:func:`_input_part_irregular`).

    Returns
    -------
    float
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    res = resolution(y)
    est = []
    for h in HALF_WIDTHS:
        if t.size < 2 * h + 1 + 8:
            break
        z = _input_part_irregular(t, _lagrange_residuals(t, y, h), u, h)
        if res.step > 0:
            est.append(_grid_scale(z))
        else:
            est.append(float(np.median(np.abs(z - np.median(z))) / NORMAL_MAD))
    if not est:
        return float(res.floor)
    return float(max(min(est), res.floor))


def interpolation_gain(t: np.ndarray, t_new: np.ndarray) -> float:
    """The factor by which linear interpolation from ``t`` onto ``t_new`` scales the
    std of white noise: ``sqrt(mean((1 - f)^2 + f^2))`` over the new instants, where
    ``f`` is each one's fraction of the way between its two neighbours (1 where every
    new instant is an old one; sqrt(2/3) for fractions spread evenly).

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Old instants [s], strictly increasing.
    t_new : numpy.ndarray, shape (M,)
        New instants within ``t[0]..t[-1]`` [s].

    Returns
    -------
    float
    """
    t = np.asarray(t, float)
    t_new = np.asarray(t_new, float)
    i = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, t.size - 2)
    f = np.clip((t_new - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0)
    return float(np.sqrt(np.mean((1.0 - f) ** 2 + f ** 2)))


def noise_level_resampled(t: np.ndarray, y: np.ndarray, t_new: np.ndarray,
                          u: np.ndarray | None = None) -> float:
    """Noise std of the samples ``t_new`` linearly interpolated from the samples ``y``
    taken at the irregular instants ``t`` [the unit of ``y``]: the noise of the samples
    they were interpolated from (:func:`noise_level_irregular`) times the interpolation's
    gain (:func:`interpolation_gain`).

    Only the samples the new ones were interpolated from count: a window of the run, or
    the first part the size guard kept, has its own error (an encoder's error at rest is
    a constant up to half a step: two free swings that end at rest read 1.26 and 1.46
    times the error of their first, swinging part, cases c00-070 and c00-058 of the
    corpus). Where
    the new instants are ``f >= 2`` old intervals apart (the size guard kept every f-th
    grid sample), so are the samples the estimate compares: at a high rate an encoder's
    or a print's rounding error is correlated from sample to sample, and the decimated
    record's samples are not.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Instants of the samples as written [s], strictly increasing.
    y : numpy.ndarray, shape (N,)
        The samples as written.
    t_new : numpy.ndarray, shape (M,)
        Uniform instants within ``t[0]..t[-1]`` [s] (M >= 2).
    u : numpy.ndarray, shape (N,) or (N, m), optional
        The inputs as written, at ``t`` (see :func:`noise_level_irregular`).

    Returns
    -------
    float
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    t_new = np.asarray(t_new, float)
    i0 = max(int(np.searchsorted(t, t_new[0], side="right")) - 1, 0)
    i1 = min(int(np.searchsorted(t, t_new[-1], side="left")) + 1, t.size)
    t, y = t[i0:i1], y[i0:i1]
    if u is not None:
        u = np.asarray(u, float)
        u = u.reshape(u.shape[0], -1)[i0:i1]
    f = int(round(float(np.median(np.diff(t_new))) / float(np.median(np.diff(t)))))
    gain = interpolation_gain(t, t_new)
    if f >= 2 and t.size // f >= 2 * max(HALF_WIDTHS) + 1 + 8:
        t, y = t[::f], y[::f]
        u = None if u is None else u[::f]
    return noise_level_irregular(t, y, u) * gain


__all__ = ["GRID_SHARE", "HALF_WIDTHS", "CLIP", "INPUT_LAGS", "interpolation_gain",
           "noise_level_irregular", "noise_level_resampled", "MAX_DECIMALS", "ORDERS", "REST_SHARE", "NORMAL_MAD", "Resolution", "noise_level", "printed_decimals",
           "quantisation_step", "resolution"]
