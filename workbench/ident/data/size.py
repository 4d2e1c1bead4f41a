"""The size guard of the diagnose loop: a run too long for the memory budget is
decimated or cut, and says so.

The loop's peak memory grows linearly with the number of samples (simulations with
forward sensitivities, Jacobians, residuals, the ranking's fits). :func:`sample_budget`
turns a memory budget into the largest number of samples the whole loop may hold, from
the measured cost per sample (:data:`BYTES_PER_SAMPLE`, :data:`BASE_BYTES`; measured by
``python benchmarks/bench_ident.py --memory``). :func:`fit_to_budget` brings a longer run
within it:

1. **decimated** by an integer factor q: the outputs by keeping every q-th sample (no
   anti-alias filter: the pendulum's signals lie far below the new Nyquist frequency, and
   unfiltered the noise stays white and on the encoder's grid, as the loop's noise level
   and whiteness tests assume), the input, which the model holds between samples, by its
   mean over each new sample interval; as long as the new sample rate stays at least :data:`MIN_RATE_HZ` (well
   above the pendulum's dynamics, a few Hz);
   and, given the model's carriage loop (``carriage=(T1, a)``, as diagnose does), as
   long as holding the block means instead of the samples adds a model error of at most
   :data:`HOLD_ERROR_FRACTION` of the noise (:func:`hold_error`: a command that switches
   within a new interval moves the carriage differently from its mean);
2. else decimated as far as those limits allow and then **cut** to its first samples.

Either way the record's notes and the returned :class:`SizeDecision` say exactly what was
done (samples and rate before and after, the time span kept); nothing happens silently.
The memory budget (:func:`memory_budget`) is also what the loader checks before it reads
a file (:data:`LOAD_BYTES_PER_SAMPLE`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.errors import OptionError
from workbench.validate import DEFAULT_BUDGET, is_integer, is_real, memory_budget
from workbench.protocol import ResultProtocol

__all__ = ["BASE_BYTES", "BYTES_PER_SAMPLE", "DEFAULT_BUDGET", "LOAD_BYTES_PER_SAMPLE",
           "HOLD_ERROR_FRACTION", "MIN_RATE_HZ", "MIN_SAMPLES", "SizeDecision", "fit_to_budget",
           "hold_error", "memory_budget",
           "sample_budget"]

# DEFAULT_BUDGET, the 2 GB of issue 9, and memory_budget() live in workbench.validate: every
# command checks its cost estimates against the same budget
#: Peak resident memory of the loop that does not grow with the run [bytes]: interpreter,
#: NumPy, SciPy, CasADi and its compiled functions. ``python benchmarks/bench_ident.py
#: --stage auto --duration 30``: ``diagnose --auto`` on the 30 s run at 1 kHz peaks at 271
#: MiB, of which about 66 MiB grow with the run (at the per-sample cost below); 256 MiB
#: leaves a margin.
BASE_BYTES = 256 * 2 ** 20
#: Marginal peak resident memory of ``diagnose --auto`` per sample [bytes]. ``python
#: benchmarks/bench_ident.py --stage auto --duration 600`` (and ``--duration 30``):
#: 1529 MiB on the 600 s run at 1 kHz against 271 MiB on the 30 s run, 2314 bytes per
#: further sample; ``python benchmarks/mem_diagnose.py`` (5 and 20 s runs) gives 2807.
#: 2.8 kB lets a 2 GiB budget hold 671,000 samples (the 10-minute log at 1 kHz).
BYTES_PER_SAMPLE = 2_800
#: Memory to read a CSV file per row [bytes] (Python's parsed rows before they become
#: arrays), which the loader checks before reading. ``bench_ident.py --memory`` (stage
#: ``load``): about 430 bytes per row of a 4-column file of 600,000 rows; 1 kB leaves
#: room for more columns.
LOAD_BYTES_PER_SAMPLE = 1_000
#: Lowest sample rate a decimation may leave [Hz]: well above the pendulum's dynamics
#: (swing frequency about 1 Hz, the actuator's and the friction's a few tens of Hz).
MIN_RATE_HZ = 200.0
#: Fewest samples a size guard may leave.
MIN_SAMPLES = 1000
#: Largest model error a decimation may add by holding the input's block mean instead of
#: its samples, as a fraction of the output's noise level (RMS over the kept samples,
#: :func:`hold_error`): a 5 kHz hanging run under a PRBS decimated by 20 (the command
#: switching mid-interval) left the true model 0.79 times the noise off in x, and diagnose
#: named T1, a dead time and an acceleration limit (calibration seed 70008). At a quarter
#: the residual RMS stays within 3 % of the noise even if no fit absorbs any of it, a
#: third of the loop's 10 % noise floor.
HOLD_ERROR_FRACTION = 0.25


def sample_budget(memory_gb: float | None = None) -> int:
    """Most samples the diagnose loop may hold within the budget:
    ``(budget - BASE_BYTES) / BYTES_PER_SAMPLE`` (at least :data:`MIN_SAMPLES`).

    Parameters
    ----------
    memory_gb : float, optional
        Budget [GiB] (default :func:`memory_budget`).
    """
    return max(MIN_SAMPLES, (memory_budget(memory_gb) - BASE_BYTES) // BYTES_PER_SAMPLE)


@dataclass
class SizeDecision(ResultProtocol):
    """What the size guard did to a run.

    Attributes
    ----------
    action : str
        ``"none"``, ``"decimated"``, ``"cut"`` or ``"decimated and cut"``.
    samples_before, samples_after : int
    rate_before_hz, rate_after_hz : float
    factor : int
        Decimation factor (1: not decimated).
    t_start, t_end : float
        Time span kept [s].
    max_samples : int
        The sample budget that applied.
    message : str
        One sentence saying what was done ("" when nothing was).
    hold_error : float
        The model error the decimation's held input adds (:func:`hold_error`), as a
        fraction of the output's noise level (0 when not decimated; nan when no carriage
        model was given).
    hold_limited : bool
        The decimation stopped short of the budget's factor because a coarser one would
        add more than :data:`HOLD_ERROR_FRACTION` of the noise.
    """

    action: str
    samples_before: int
    samples_after: int
    rate_before_hz: float
    rate_after_hz: float
    factor: int
    t_start: float
    t_end: float
    max_samples: int
    message: str = ""
    hold_error: float = float("nan")
    hold_limited: bool = False

    def to_dict(self) -> dict:
        """Plain types, for the JSON report."""
        return dataclasses.asdict(self)


def _check_options(max_samples, memory_gb, min_rate_hz) -> int:
    if max_samples is not None and memory_gb is not None:
        raise OptionError(f"max_samples = {max_samples!r} and memory_gb = {memory_gb!r}; "
                          f"give at most one of them")
    if max_samples is not None:
        if not is_integer(max_samples) or max_samples < MIN_SAMPLES:
            raise OptionError(f"max_samples = {max_samples!r}; expected an integer >= "
                              f"{MIN_SAMPLES}")
        budget = int(max_samples)
    else:
        budget = sample_budget(memory_gb)
    if not (is_real(min_rate_hz) and math.isfinite(min_rate_hz) and min_rate_hz > 0):
        raise OptionError(f"min_rate_hz = {min_rate_hz!r}; expected a positive rate [Hz]")
    return budget


def _hold_mean(v: np.ndarray, q: int) -> np.ndarray:
    """The mean of every block of q samples (the last one may be shorter), the input that,
    held over the new sample interval, moves the plant as the q held samples did. An
    anti-alias filter sampled and held instead lags the input by half a new sample
    interval: on a 10 kHz log decimated to 200 Hz a dead time of 2.5 ms that the rig does
    not have, which diagnose named as an actuator effect."""
    starts = np.arange(0, v.size, q)
    return np.add.reduceat(v, starts) / np.diff(np.append(starts, v.size))


def hold_error(u: np.ndarray, dt: float, q: int, T1: float) -> np.ndarray:
    """Carriage-position error [m] that holding each block mean of ``q`` input samples
    leaves, at the samples a decimation by ``q`` keeps.

    The carriage follows the velocity command through the first-order loop (3),
    ``x_ddot = (u - x_dot) / T1``. Holding a block's mean instead of its samples keeps the
    block's commanded displacement but not where in the block the command changed; the
    linear loop turns that difference into an x error, computed exactly here (zero-order
    hold at the original step ``dt``, driven by the samples minus their block means).

    Parameters
    ----------
    u : numpy.ndarray, shape (N,)
        Held input samples [m/s].
    dt : float
        Their sample time [s].
    q : int
        Decimation factor.
    T1 : float
        Time constant of the velocity loop [s].

    Returns
    -------
    numpy.ndarray, shape (ceil(N / q),)
    """
    from scipy.signal import lfilter    # scipy.signal: a second of imports, here only

    du = u - np.repeat(_hold_mean(u, q), q)[:u.size]
    e = math.exp(-dt / T1)
    # v[k+1] = e v[k] + (1 - e) du[k];  x[k+1] = x[k] + T1 (1 - e) v[k] + (dt - T1 (1 - e)) du[k]
    v = lfilter([0.0, 1.0 - e], [1.0, -e], du)
    x = np.concatenate([[0.0], np.cumsum(T1 * (1 - e) * v + (dt - T1 * (1 - e)) * du)])
    return x[:u.size:q]


def _hold_ratio(meas: Any, q: int, T1: float, a: float, noise: float | None = None) -> float:
    """:func:`hold_error`'s RMS against the noise level of x and, through the rod
    (an angle error of about the carriage's over ``a``), of alpha: the larger ratio.
    ``noise``: :func:`_hold_noise` of the run, if already known."""
    err = float(np.sqrt(np.mean(hold_error(meas.u, meas.dt, q, T1) ** 2)))
    return err / (_hold_noise(meas, a) if noise is None else noise)


def _hold_noise(meas: Any, a: float) -> float:
    """The smaller of x's noise level and ``a`` times alpha's [m] (x only when measured)."""
    levels = [a * meas.noise_std("alpha")]
    if meas.measured.get("x", True):
        levels.append(meas.noise_std("x"))
    return max(min(levels), 1e-15)


# meas is a workbench.ident.data.measurements.Measurement; that module imports this one (the
# budget of its loader), so the type stays unnamed here
def fit_to_budget(meas: Any, max_samples: int | None = None,
                  memory_gb: float | None = None,
                  min_rate_hz: float = MIN_RATE_HZ,
                  carriage: tuple[float, float] | None = None) -> tuple[Any, SizeDecision]:
    """The run within the sample budget: as given, decimated, or decimated and cut.

    Parameters
    ----------
    meas : Measurement
    max_samples : int, optional
        Sample budget (at least :data:`MIN_SAMPLES`); default :func:`sample_budget`.
    memory_gb : float, optional
        Memory budget [GiB] the sample budget is derived from (instead of
        ``max_samples``).
    min_rate_hz : float
        Lowest sample rate a decimation may leave [Hz].
    carriage : (float, float), optional
        ``(T1, a)`` of the model [s, m]: the decimation factor is then also the largest
        one whose held input adds at most :data:`HOLD_ERROR_FRACTION` of the noise level
        (:func:`hold_error`; the run is cut where that leaves too many samples). Without
        it only the rate limit applies.

    Returns
    -------
    meas : Measurement
        ``meas`` itself when it fits; else a new record (time, input and outputs
        decimated by an integer factor q, ``time[::q]``; or its first ``max_samples``
        samples) whose notes end with the decision's message.
    decision : SizeDecision

    Raises
    ------
    OptionError
        Both ``max_samples`` and ``memory_gb`` given, ``max_samples`` not an integer
        >= :data:`MIN_SAMPLES`, ``memory_gb`` or ``min_rate_hz`` not positive,
        ``carriage`` not two positive numbers.
    """
    budget = _check_options(max_samples, memory_gb, min_rate_hz)
    if carriage is not None:
        ok = (isinstance(carriage, (tuple, list)) and len(carriage) == 2
              and all(is_real(v) and math.isfinite(v) and v > 0 for v in carriage))
        if not ok:
            raise OptionError(f"carriage = {carriage!r}; expected (T1 [s], a [m]), two "
                              f"positive numbers")
    n, fs = meas.n, 1.0 / meas.dt
    t0 = float(meas.time[0])
    if n <= budget:
        return meas, SizeDecision("none", n, n, fs, fs, 1, t0, float(meas.time[-1]), budget,
                                  hold_error=0.0)
    q_need = math.ceil(n / budget)
    q_max = int(math.floor(fs / min_rate_hz * (1 + 1e-9)))
    q = max(1, min(q_need, q_max))
    q_rate, ratio = q, 0.0
    if carriage is not None and q > 1:
        # the largest factor whose held block means stay within the model's accuracy;
        # not monotone in q (a command switching on a grid of p samples is held exactly
        # by every divisor of p), so each factor is tried from the largest down
        noise = _hold_noise(meas, float(carriage[1]))
        while q > 1:
            ratio = _hold_ratio(meas, q, float(carriage[0]), float(carriage[1]), noise)
            if ratio <= HOLD_ERROR_FRACTION:
                break
            q -= 1
        if q == 1:
            ratio = 0.0
    elif q > 1:
        ratio = float("nan")
    # ceil(n / q) samples after decimation (time[::q])
    t, u, y = meas.time, meas.inputs, meas.outputs
    if q > 1:
        t = t[::q].copy()
        # the input is held between samples (the model's zero-order hold): its block
        # means. The outputs: every q-th sample, unfiltered. The pendulum's signals lie far
        # below the new Nyquist frequency (at least 100 Hz), so nothing of them aliases;
        # the noise stays white and on the encoder's grid, as the loop's noise level and
        # whiteness tests assume (an anti-alias filter coloured it: a 10 kHz null run
        # decimated to 200 Hz was called unexplained)
        u = np.column_stack([_hold_mean(u[:, j], q) for j in range(u.shape[1])])
        y = y[::q].copy()
    parts = []
    if q > 1:
        parts.append(f"decimated by {q} (outputs: every {q}th sample, their noise kept "
                     f"white and on the sensor grid, the signals far below the new "
                     f"Nyquist frequency; input: its mean over each new sample "
                     f"interval, as it is held) from {n} samples at {fs:.6g} Hz to {t.size} "
                     f"samples at {fs / q:.6g} Hz over t = {t0:.6g}..{float(t[-1]):.6g} s "
                     f"(the run: {t0:.6g}..{float(meas.time[-1]):.6g} s)"
                     + (f"; the held means add a model error of {ratio:.2g} times the "
                        f"noise level" if ratio == ratio else ""))
    limited = q < q_rate
    if limited:
        parts.append(f"{'decimated only by ' + str(q) if q > 1 else 'not decimated'}, not "
                     f"by {q_rate}: holding the input's block means over a coarser grid "
                     f"would add a model error above {HOLD_ERROR_FRACTION:g} times the "
                     f"noise level (the carriage loop (3) with the model's T1 = "
                     f"{float(carriage[0]):.4g} s)")
    cut = t.size > budget
    if cut:
        keep = budget
        parts.append(f"cut to the first {keep} of {t.size} samples (t = {t0:.6g}.."
                     f"{float(t[keep - 1]):.6g} s of {t0:.6g}..{float(t[-1]):.6g} s)"
                     + (f": decimating {'further ' if q > 1 else ''}would "
                        + ("add that model error" if limited else
                           f"leave less than {min_rate_hz:g} Hz") if q_need > q else ""))
        t, u, y = t[:keep].copy(), u[:keep].copy(), y[:keep].copy()
    action = " and ".join((["decimated"] if q > 1 else []) + (["cut"] if cut else []))
    msg = (f"size guard: the run has {n} samples, more than the budget of {budget} "
           f"({'max_samples' if max_samples is not None else _budget_words(memory_gb)}); "
           + "; then ".join(parts)
           + "; use --time-range A:B to choose the part, or raise the budget "
             "(--max-samples, --memory-gb, WORKBENCH_MEMORY_GB)")
    # the outputs keep every q-th sample, each with the noise it had; a resampled run's
    # written samples go along (Measurement.written), and its noise_std is that of the
    # written samples the kept part was interpolated from
    new = dataclasses.replace(meas, time=t, inputs=u, outputs=y, notes=list(meas.notes) + [msg],
                              measured=dict(meas.measured), units=dict(meas.units),
                              noise=dict(meas.noise))
    return new, SizeDecision(action, n, int(t.size), fs, fs / q, q, t0, float(t[-1]), budget,
                             msg, hold_error=ratio, hold_limited=limited)


def _budget_words(memory_gb) -> str:
    b = memory_budget(memory_gb)
    return (f"{b / 2 ** 30:.3g} GiB of memory at {BYTES_PER_SAMPLE} bytes per sample "
            f"above {BASE_BYTES / 2 ** 20:.0f} MiB, at least {MIN_SAMPLES}")
