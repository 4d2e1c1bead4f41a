"""Energy balance of a free swing: a test of a friction law that does not depend on phase.

On a whole-run simulation of a free swing, the held-out blocks of
:mod:`workbench.ident.evidence.confirm` are compared sample by sample. Where the model
still misses something (a residual many times the noise, as on real rigs), the phase of
the simulated swing drifts, and a block's error depends more on where in the swing it
lies than on the friction law. On a real 5 s swing of a rotary pendulum
(``rip_free_02``, trimmed to its free part 0.179..4.87 s), dry friction lowered the
held-out error from 1.007 to 0.750, yet the blocks' changes ran from -332 to +203 and the
one-sided p-value was 0.14 over 23 blocks. An independent fit (analyses/real_reference.py)
finds the dry friction there by the energy the swing loses per half cycle, which does
not depend on phase.

This module makes that test with the model's own functions:

- the turning points of the measured angle (sign changes of its Savitzky-Golay
  derivative, each refined by a parabola fitted to the samples within 20 ms);
- at a turning point the swing has no kinetic energy, so between turning points k and
  k+1 the change of the potential energy per unit inertia, ``V(alpha_{k+1}) -
  V(alpha_k)``, equals the work of the joint torques, ``integral of tau_R alpha_dot dt``.
  ``V`` is the integral of minus the model's acceleration at rest, ``f([alpha, 0, 0,
  0], 0)[1]`` (the plant's ``f``, with every parameter effect), along the angle; each
  law's work is its disturbance acceleration (the plant's ``tau_R`` with the other laws'
  amplitudes at their null values) along the measured angle and angular velocity;
- the levels ``V(alpha_k) - V(alpha_0) = v0 + sum_L c_L W_L,k`` (``W_L,k`` the law's work
  up to turning point k) by weighted least squares, each level divided by the model's
  acceleration at its turning angle, so that every level's error is an error of the
  measured turning angle (independent between turning points, as the differences of
  neighbours are not), and a one-sided t-test that the candidate's coefficient is
  positive (its fitted law, at its fitted shape, explains energy the current laws do
  not).

:func:`energy_test` gives the p-value; the diagnose loop uses it as a second confirmation
of a joint-friction candidate on a free swing (see ``diagnose.md``). Its false-discovery
rate is measured with the rest by ``analyses/ident_calibration.py`` (free swings) and
``analyses/heldout_short.py`` (5 s free swings).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import OptionError
from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.criterion import autocorr_time
from workbench.ident.fitting.problem import FitResult
from workbench.ident.fitting.simulate import derivatives, savgol_window
from workbench.model.effects import EffectLibrary
from workbench.model.plant import plant
from workbench.protocol import ResultProtocol

#: Savitzky-Golay window of the angular velocity [s]
VELOCITY_WINDOW_S = 0.02
#: turning points are refined by a parabola over +-this [s]
PARABOLA_S = 0.02
#: half cycles at least: fewer leave too few levels for the regression's error
MIN_HALF_CYCLES = 6
#: a half cycle counts where its swing (the difference of its turning angles) exceeds
#: this many times the larger of the angle's noise level and its encoder step
MIN_SWING = 40.0


@dataclass
class TurningPoints(ResultProtocol):
    """Turning points of a measured swing.

    Attributes
    ----------
    time : numpy.ndarray, shape (K,)
        Times [s] (refined between samples).
    angle : numpy.ndarray, shape (K,)
        Angles there [rad].
    index : numpy.ndarray of int, shape (K,)
        The sample at or after each sign change of the angular velocity.
    """

    time: np.ndarray
    angle: np.ndarray
    index: np.ndarray


def turning_points(time: np.ndarray, alpha: np.ndarray, omega: np.ndarray,
                   hysteresis: float = 0.0, parabola_s: float = PARABOLA_S) -> TurningPoints:
    """Turning points: where ``omega`` changes sign, each refined by a parabola.

    The sign changes with hysteresis (from + to - only once ``omega < -hysteresis``, and
    back once ``omega > hysteresis``), so that the velocity's noise about zero near a
    turning point makes one turning point, at the extremum of the angle in between.

    Parameters
    ----------
    time, alpha, omega : numpy.ndarray, shape (N,)
        Time [s], angle [rad] and angular velocity [rad/s].
    hysteresis : float
        Velocity [rad/s] ``omega`` must pass beyond zero for a change of sign.
    parabola_s : float
        Half width [s] of the samples each parabola is fitted to.
    """
    h_om = float(hysteresis)
    above = omega > h_om
    below = omega < -h_om
    ii = np.flatnonzero(above | below)
    sg = np.where(above[ii], 1, -1)
    idx = []
    # between the last sample beyond the threshold of one sign and the first of the other
    for j in np.flatnonzero(sg[1:] != sg[:-1]):
        lo, hi = int(ii[j]), int(ii[j + 1])
        seg = alpha[lo:hi + 1]
        idx.append(lo + int(np.argmax(seg) if sg[j] > 0 else np.argmin(seg)))
    dt = float(np.median(np.diff(time)))
    h = max(3, int(round(parabola_s / dt)))
    tk, ak, ik = [], [], []
    for i in idx:
        a, b = max(i - h, 0), min(i + h + 1, time.size)
        if b - a < 7:
            continue
        tt = time[a:b] - time[i]
        cf = np.polyfit(tt, alpha[a:b], 2)
        tv = -cf[1] / (2 * cf[0]) if cf[0] != 0 else 0.0
        if not abs(tv) <= parabola_s:
            tv = 0.0
        tk.append(time[i] + tv)
        ak.append(float(np.polyval(cf, tv)))
        ik.append(i)
    return TurningPoints(time=np.array(tk), angle=np.array(ak), index=np.array(ik, int))


def energy_test(meas: Measurement, fit: FitResult, candidate: str, library: EffectLibrary,
                noise: float, step: float = 0.0, alpha: float = 0.005) -> dict:
    """One-sided test that ``candidate`` explains energy losses of a free swing.

    Parameters
    ----------
    meas : Measurement
        A free swing (the carriage at rest).
    fit : FitResult
        The fit of the model with the candidate (its friction laws' shapes, and the
        candidate's, are taken from it; the amplitudes are fitted here).
    candidate : str
        A joint-torque effect of ``fit.effects``.
    library : EffectLibrary
    noise : float
        Noise level of the angle [rad].
    step : float
        Encoder step of the angle [rad] (0: not quantised).
    alpha : float
        Level of the one-sided test.

    Returns
    -------
    dict
        ``applies`` (False, with ``why``, where the swing has too few half cycles),
        ``half_cycles``, ``laws`` (the current laws, then the candidate),
        ``scale`` (each law's fitted coefficient over the one its fitted amplitude gives:
        1 where the energy balance agrees with the simulation's fit), ``t``, ``dof``,
        ``p_value``, ``alpha`` and ``confirmed`` (``p_value < alpha``).

    Raises
    ------
    OptionError
        ``candidate`` not a joint-torque effect of ``fit``, or ``alpha`` outside (0, 1).
    """
    from scipy import stats     # scipy.stats: a second of imports, not for compare

    if not 0 < alpha < 1:
        raise OptionError(f"alpha = {alpha!r}; expected 0 < alpha < 1")
    if candidate not in fit.effects or library.get(candidate).entry != "joint_torque":
        raise OptionError(f"candidate {candidate!r} is not a joint-torque effect of the fit "
                          f"(effects {list(fit.effects)})")
    laws = [e for e in fit.effects if library.get(e).entry == "joint_torque"
            and e != candidate] + [candidate]
    pl = plant(fit.effects, library)
    layout = pl.theta_layout
    theta = np.asarray(fit.theta, float).copy()
    # the amplitudes are fitted here: a candidate fitted to nothing keeps its shape at
    # the library's default amplitude
    ce = library.get(candidate)
    default = {ps.name: float(ps.default) for ps in ce.params}
    for pn, v0 in ce.null.items():
        j = layout.index((candidate, pn))
        if abs(theta[j] - v0) <= 1e-12 * abs(default[pn]):
            theta[j] = default[pn]
    p = np.asarray(fit.p, float)
    t = meas.time
    al = meas.alpha
    _, om, _ = derivatives(al, meas.dt, VELOCITY_WINDOW_S)
    # the velocity's noise: the Savitzky-Golay derivative of white noise of the angle's
    # level (at least an encoder step's q/sqrt(12)); four times it is the hysteresis
    from scipy.signal import savgol_coeffs

    gain = float(np.linalg.norm(savgol_coeffs(savgol_window(t.size, meas.dt,
                                                            VELOCITY_WINDOW_S), 3,
                                              deriv=1, delta=meas.dt)))
    tp = turning_points(t, al, om, hysteresis=4 * gain * max(noise, step / np.sqrt(12)))
    out = {"laws": laws, "alpha": alpha, "applies": False, "confirmed": False,
           "p_value": 1.0}
    floor = MIN_SWING * max(noise, step, 1e-12)
    swing = np.abs(np.diff(tp.angle))
    ok = np.nonzero(swing > floor)[0]
    if ok.size < MIN_HALF_CYCLES:
        out.update(half_cycles=int(ok.size),
                   why=f"{ok.size} half cycles swing more than {floor:.3g} rad; the energy "
                       f"test needs {MIN_HALF_CYCLES}")
        return out
    # the consecutive half cycles from the first to the last that swing enough
    first, last = int(ok[0]), int(ok[-1])
    ks = np.arange(first, last + 2)
    tk, ak = tp.time[ks], tp.angle[ks]
    nx = pl.f.size1_in(0)
    # the model's acceleration at rest along the angle: V' = -f([alpha, 0, 0, 0], 0)[1]
    def acc_rest(a: np.ndarray) -> np.ndarray:
        X = np.zeros((nx, a.size))
        X[0] = a
        return np.asarray(pl.f.map(a.size)(X, 0.0, p, theta))[1]

    V = np.zeros(ks.size)
    for j in range(1, ks.size):
        s = np.linspace(ak[j - 1], ak[j], 257)
        V[j] = V[j - 1] - np.trapezoid(acc_rest(s), s)
    # each law's disturbance acceleration along the measured swing, the others at null
    X = np.zeros((nx, t.size))
    X[0], X[1] = al, om
    work = []
    for law in laws:
        th = theta.copy()
        for j, (e, pn) in enumerate(layout):
            if e in laws and e != law and pn in library.get(e).null:
                th[j] = library.get(e).null[pn]
        tr = np.asarray(pl.tau_R.map(t.size)(X, p, th)).ravel()
        pw = tr * om
        # work from turning point to turning point, the ends at the refined instants
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (pw[1:] + pw[:-1]) * np.diff(t))])
        wk = np.interp(tk, t, cum)
        work.append(wk - wk[0])
    W = np.column_stack(work)
    # each level's error is the turning angle's times the acceleration there
    g = np.abs(acc_rest(ak))
    wts = 1.0 / np.maximum(g, 1e-3 * max(float(np.max(g)), 1e-12))
    A = np.column_stack([np.ones(ks.size), W]) * wts[:, None]
    y = V * wts
    n, k = A.shape
    dof = n - k
    half = ks.size - 1
    if dof < 2:
        out.update(half_cycles=int(half), why=f"{half} half cycles leave {dof} degrees of "
                                              f"freedom for {k} coefficients")
        return out
    # unit columns: a candidate fitted to almost nothing has a column of 1e-10, which
    # the normal equations must not lose
    norm = np.linalg.norm(A, axis=0)
    norm[norm == 0] = 1.0
    An = A / norm
    coef_n, *_ = np.linalg.lstsq(An, y, rcond=None)
    r = y - An @ coef_n
    # neighbouring turning angles share an encoder cell while the swing decays slowly:
    # the levels' errors are then correlated, and the variance is widened by their
    # integrated autocorrelation time, the degrees of freedom counted in its units
    tau = autocorr_time(r, lags=max(1, min(10, n // 5)))
    dof_eff = n / tau - k
    if dof_eff < 2:
        out.update(half_cycles=int(half), tau=float(tau),
                   why=f"{half} half cycles leave {dof_eff:.1f} effective degrees of "
                       f"freedom for {k} coefficients")
        return out
    s2 = float(r @ r) / dof * tau
    G = An.T @ An
    try:
        cinv = np.linalg.inv(G)
    except np.linalg.LinAlgError:
        cinv = np.linalg.pinv(G)
    se = float(np.sqrt(max(s2 * cinv[-1, -1], 0.0)))
    c = float(coef_n[-1])
    # the candidate explains losses when its coefficient is positive: its work (negative,
    # a loss) lowers V the way the measured turning angles do
    tstat = c / se if se > 0 else 0.0
    pv = float(stats.t.sf(tstat, dof_eff))
    coef = coef_n / norm
    out.update(applies=True, half_cycles=int(half), t_span=[float(tk[0]), float(tk[-1])],
               scale=dict(zip(laws, map(float, coef[1:]))), t=float(tstat),
               dof=float(dof_eff), tau=float(tau), p_value=pv, confirmed=bool(pv < alpha),
               rms_angle=float(np.sqrt(float(r @ r) / n)) if n else 0.0)
    return out


__all__ = ["MIN_HALF_CYCLES", "MIN_SWING", "PARABOLA_S", "TurningPoints", "VELOCITY_WINDOW_S",
           "energy_test", "turning_points"]
