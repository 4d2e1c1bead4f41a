"""The two signal-processing steps of the residual tests, without importing
:mod:`scipy.signal`.

Importing :mod:`scipy.signal` takes about a second (it parses the docstrings of all its
functions at import), more than half of what ``workbench compare`` may take. The
functions here compute the same numbers from the same building blocks
(:mod:`scipy.fft`, :func:`scipy.linalg.lstsq`, :func:`scipy.ndimage.convolve1d`), in the
same order of operations, so their results are bit for bit those of
:func:`scipy.signal.correlate` (``method="fft"``) and :func:`scipy.signal.savgol_filter`
(``mode="interp"``) for one-dimensional real data (``tests/test_loop_commands.py``
compares them).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft as sp_fft
from scipy.linalg import lstsq
from scipy.ndimage import convolve1d

from workbench.errors import OptionError


def correlate_full(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cross-correlation ``c[k] = sum_t a[t + k] b[t]`` at every lag, through the FFT.

    Parameters
    ----------
    a : numpy.ndarray, shape (Na,)
    b : numpy.ndarray, shape (Nb,)
        Real series.

    Returns
    -------
    c : numpy.ndarray, shape (Na + Nb - 1,)
        ``scipy.signal.correlate(a, b, mode="full", method="fft")``.
    lags : numpy.ndarray of int, shape (Na + Nb - 1,)
        The lag k of each value, ``-(Nb - 1) .. Na - 1``
        (``scipy.signal.correlation_lags(Na, Nb, mode="full")``).

    Raises
    ------
    OptionError
        Not one-dimensional, empty or complex.
    """
    a, b = np.asarray(a), np.asarray(b)
    if a.ndim != 1 or b.ndim != 1 or a.size == 0 or b.size == 0 or \
            np.iscomplexobj(a) or np.iscomplexobj(b):
        raise OptionError(f"correlate_full: shapes {a.shape}, {b.shape}; expected two "
                          f"non-empty one-dimensional real series")
    a, b = a.astype(float, copy=False), b[::-1].astype(float, copy=False)
    n = a.size + b.size - 1
    nfft = sp_fft.next_fast_len(n, True)
    sp1 = sp_fft.rfftn(a, [nfft], axes=[0])
    sp2 = sp_fft.rfftn(b, [nfft], axes=[0])
    c = sp_fft.irfftn(sp1 * sp2, [nfft], axes=[0])[:n].copy()
    return c, np.arange(-(b.size - 1), a.size)


def _savgol_coeffs(window: int, polyorder: int, deriv: int, delta: float) -> np.ndarray:
    pos = window // 2
    x = np.arange(-pos, window - pos, dtype=np.float64)[::-1]     # for a convolution
    order = np.arange(polyorder + 1, dtype=np.float64).reshape(-1, 1)
    A = x ** order
    y = np.zeros(polyorder + 1, dtype=np.float64)
    y[deriv] = float(math.factorial(deriv)) / (delta ** deriv)
    cond = np.finfo(np.float64).eps * max(A.shape[-1], A.shape[-2])
    return lstsq(A, y, cond=cond)[0]


def _polyfit(x: np.ndarray, y: np.ndarray, deg: int) -> np.ndarray:
    order = deg + 1
    powers = np.arange(order, dtype=x.dtype)[::-1]
    lhs = x[:, None] ** powers[None, :]
    scale = np.sqrt(np.sum(lhs * lhs, axis=0))
    lhs /= scale
    c = lstsq(lhs, y, cond=x.shape[0] * np.finfo(x.dtype).eps)[0]
    return (c.T / scale).T


def _polyder(p: np.ndarray, m: int) -> np.ndarray:
    if m == 0:
        return p
    n = p.shape[0]
    if n <= m:
        return np.zeros_like(p[:1, ...])
    dp = np.array(p[:-m, ...], copy=True)
    for k in range(m):
        rng = np.arange(n - k - 1, m - k - 1, -1, dtype=p.dtype)
        dp *= rng.reshape((n - m,) + (1,) * (p.ndim - 1))
    return dp


def _fit_edge(x, start, stop, interp_start, interp_stop, polyorder, deriv, delta, y):
    edge = x[start:stop].reshape(stop - start, -1)
    coeffs = _polyder(_polyfit(np.arange(0, stop - start, dtype=x.dtype), edge, polyorder),
                      deriv)
    i = np.arange(interp_start - start, interp_stop - start, dtype=coeffs.dtype).reshape(-1, 1)
    values = np.zeros_like(i)
    for j in range(coeffs.shape[0]):
        values = values * i + coeffs[j, ...]
    y[interp_start:interp_stop] = (values / (delta ** deriv)).reshape(-1)


def savgol(y: np.ndarray, window: int, polyorder: int, deriv: int = 0,
           delta: float = 1.0) -> np.ndarray:
    """Savitzky-Golay smoothing or differentiation of a series, the ends fitted by a
    polynomial over the first and last window.

    Parameters
    ----------
    y : numpy.ndarray, shape (N,)
        Real series.
    window : int
        Odd window length [samples], ``polyorder < window <= N``.
    polyorder : int
        Degree of the local polynomial.
    deriv : int
        Order of the derivative (0: smoothing).
    delta : float
        Sample interval [s] the derivative is taken against.

    Returns
    -------
    numpy.ndarray, shape (N,)
        ``scipy.signal.savgol_filter(y, window, polyorder, deriv, delta, mode="interp")``.

    Raises
    ------
    OptionError
        An even window, a window longer than the series or not above ``polyorder``.
    """
    x = np.asarray(y)
    if x.dtype != np.float64 and x.dtype != np.float32:
        x = x.astype(np.float64)
    if x.ndim != 1 or window % 2 == 0 or not polyorder < window <= x.size:
        raise OptionError(f"savgol: window {window} on {x.shape} samples, polyorder "
                          f"{polyorder}; expected one series, an odd window, "
                          f"polyorder < window <= N")
    if deriv > polyorder:
        coeffs = np.zeros(window, dtype=np.float64)
    else:
        coeffs = _savgol_coeffs(window, polyorder, deriv, delta)
    out = convolve1d(x, coeffs, axis=-1, mode="constant")
    half = window // 2
    n = x.shape[0]
    _fit_edge(x, 0, window, 0, half, polyorder, deriv, delta, out)
    _fit_edge(x, n - window, n, n - half, n, polyorder, deriv, delta, out)
    return out


__all__ = ["correlate_full", "savgol"]
