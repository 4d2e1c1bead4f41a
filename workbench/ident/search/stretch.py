"""Where a run is not free: a hand release, a kick or a clamp that no model explains.

A free swing whose first 0.15 s is still held by hand (the rod at rest away from its
equilibrium) makes every model fail there, and a loop run on the whole record spends
its fits on those samples: the real swings of a rotary pendulum were reported as "100 %
of the run outside the noise band (first: 0.00..4.77 s)" instead of pointing at the
start. The stretch is found model-based but fit-free, by the equation error of the
pendulum's acceleration::

    e(t) = alpha''(t) - f_alpha(x, alpha, x', alpha', u)

with the derivatives from a Savitzky-Golay fit of the measured angle and position and
``f_alpha`` the model's own right-hand side (the CasADi function ``f`` of
:func:`~workbench.ident.fitting.model.pendulum_model`). A model that is only a little wrong (a
friction law missing, a length off by a few percent) raises ``e`` all along the swing in
proportion to the motion; a hand on the rod raises it by the whole gravity torque,
``w^2 sin(alpha)``, where the rod does not move at all. A leading (or trailing)
stretch of windows whose error RMS exceeds ``RATIO`` times the median window RMS of the
run, where the error is also at least ``SHARE`` of the acceleration (measured or modelled),
and that covers at most ``MAX_SHARE`` of it, is reported; the loop then runs on the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.model import pendulum_model
from workbench.ident.fitting.problem import theta_vector
from workbench.model.params import Parameters
from workbench.protocol import ResultProtocol

#: a window is "not free" where its equation-error RMS exceeds this many times the
#: median window RMS of the run ...
RATIO = 3.0
#: ... and the error is at least this share of the acceleration there (measured or
#: modelled, the larger): a held rod does not accelerate where the model says it must
#: (share near 1), while a missing friction law leaves a share of 0.1-0.4 at the
#: turning points of a real swing and a rod at rest leaves an error at the noise level
SHARE = 0.4
#: at most this share of the run is cut at either end (a longer stretch is the run,
#: not a transient: the model is wrong, and the loop must say so)
MAX_SHARE = 0.3
#: window of the error RMS and of the derivative fit [s]
WINDOW_S = 0.05


@dataclass
class FreeRun(ResultProtocol):
    """The part of a run that a model can explain.

    Attributes
    ----------
    start, end : float
        Time span of the free part [s].
    lead, trail : float
        Duration cut at the beginning and at the end [s] (0: none).
    ratio_lead, ratio_trail : float
        Equation-error RMS of the cut stretch over the run's median window RMS.
    window_s : float
        Window of the test [s].
    """

    start: float
    end: float
    lead: float
    trail: float
    ratio_lead: float
    ratio_trail: float
    window_s: float

    @property
    def cut(self) -> bool:
        return self.lead > 0 or self.trail > 0

    def describe(self, t0: float, t1: float) -> str:
        """One sentence for the verdict (empty when nothing was cut)."""
        parts = []
        if self.lead > 0:
            parts.append(f"the first {self.lead:.3g} s fits no model (the equation error "
                         f"of the angular acceleration is {self.ratio_lead:.3g} times its "
                         f"level in the rest of the run: a hand release, a kick or a clamp)")
        if self.trail > 0:
            parts.append(f"the last {self.trail:.3g} s fits no model (equation error "
                         f"{self.ratio_trail:.3g} times its level elsewhere)")
        if not parts:
            return ""
        return (" and ".join(parts) + f"; the loop ran on {self.start:.4g}..{self.end:.4g} s "
                f"of {t0:.4g}..{t1:.4g} s (--trim off keeps the whole run)")

    def to_dict(self) -> dict:
        return {"start": self.start, "end": self.end, "lead_s": self.lead,
                "trail_s": self.trail, "ratio_lead": self.ratio_lead,
                "ratio_trail": self.ratio_trail, "window_s": self.window_s,
                "ratio_threshold": RATIO, "max_share": MAX_SHARE}


def equation_error(meas: Measurement, params: Parameters) -> np.ndarray:
    """The pendulum's equation error ``alpha'' - f_alpha`` at every sample [rad/s^2].

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        The model (its effects' values as given).

    Returns
    -------
    numpy.ndarray, shape (N,)
    """
    return _errors(meas, params)[0]


def _errors(meas: Measurement, params: Parameters
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`equation_error` with the two accelerations it is the difference of:
    ``(error, measured, modelled)``, each shape (N,) [rad/s^2] (the measured one from
    the Savitzky-Golay fit)."""
    dt = meas.dt
    w = _filter_length(meas)
    deriv = {nm: [signal.savgol_filter(meas.outputs[:, i], w, 3, deriv=d, delta=dt)
                  for d in (0, 1, 2)] for i, nm in enumerate(meas.output_names)}
    model = pendulum_model(tuple(params.effects), params.library)
    src = {"alpha": deriv["alpha"][0], "alpha_dot": deriv["alpha"][1],
           "x": deriv["x"][0], "x_dot": deriv["x"][1]}
    # an effect's own states (a second-order loop) start at rest: only alpha'' is read
    X = np.array([src.get(nm, np.zeros(meas.n)) for nm in model.state_names])
    f = model.f.map(meas.n)
    xdot = np.asarray(f(X, meas.u[None, :], params.vector(), theta_vector(model, params)))
    model_acc = xdot[model.state_names.index("alpha_dot")]
    return deriv["alpha"][2] - model_acc, deriv["alpha"][2], model_acc


def _filter_length(meas: Measurement) -> int:
    """Samples of the Savitzky-Golay window: about ``WINDOW_S``, odd, within the run."""
    w = max(7, 2 * int(round(WINDOW_S / meas.dt / 2)) + 1)
    return min(w, meas.n - (1 - meas.n % 2))


def free_run(meas: Measurement, params: Parameters) -> FreeRun:
    """The span of ``meas`` outside a leading or trailing stretch no model fits.

    Parameters
    ----------
    meas : Measurement
    params : Parameters

    Returns
    -------
    FreeRun
        ``start``/``end`` the whole run when nothing stands out (or the run holds fewer
        than 20 windows, too few to call a stretch an exception).
    """
    t = meas.time
    whole = FreeRun(float(t[0]), float(t[-1]), 0.0, 0.0, 1.0, 1.0, WINDOW_S)
    nw = max(1, int(round(WINDOW_S / meas.dt)))
    nb = meas.n // nw
    if nb < 20:
        return whole
    err, acc, model_acc = _errors(meas, params)

    def wrms(v):
        return np.sqrt(np.mean(v[:nb * nw].reshape(nb, nw) ** 2, axis=1))

    rms = wrms(err)
    level = float(np.median(rms))
    if not np.isfinite(level) or level <= 0:
        return whole
    share = rms / np.maximum(np.maximum(wrms(acc), wrms(model_acc)), 1e-300)
    bad = (rms > RATIO * level) & (share > SHARE)
    # the filter's first and last half windows are extrapolated (its second derivative
    # there is poor on any swing): a window holding them takes the verdict of its inner
    # neighbour (a truth run's last 0.1 s read 4.5 times the level otherwise)
    edge = -(-(_filter_length(meas) // 2) // nw)        # windows touched, rounded up
    for k in range(edge - 1, -1, -1):
        bad[k], bad[nb - 1 - k] = bad[k + 1], bad[nb - 2 - k]
    lead = int(np.argmin(bad)) if not bad.all() else nb
    trail = int(np.argmin(bad[::-1])) if not bad.all() else nb
    if lead + trail > MAX_SHARE * nb or lead + trail >= nb:
        return whole
    # one more window on each cut side: the stretch's edge smears into the next window
    # through the derivative filter
    i0 = (lead + 1) * nw if lead else 0
    i1 = meas.n - 1 - ((trail + 1) * nw if trail else 0)
    if i1 - i0 < 10 * nw:
        return whole
    ratio = (lambda sel: float(np.sqrt(np.mean(rms[sel] ** 2)) / level) if sel.size else 1.0)
    return FreeRun(start=float(t[i0]), end=float(t[i1]),
                   lead=float(t[i0] - t[0]), trail=float(t[-1] - t[i1]),
                   ratio_lead=ratio(np.arange(lead)), ratio_trail=ratio(np.arange(nb - trail, nb)),
                   window_s=nw * meas.dt)


__all__ = ["MAX_SHARE", "RATIO", "SHARE", "WINDOW_S", "FreeRun", "equation_error", "free_run"]
