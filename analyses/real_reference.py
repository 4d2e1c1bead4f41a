"""An independent reference analysis of the real free swings, with numpy and scipy alone.

The workbench's verdict on a real log (``workbench diagnose --auto``) can only be judged
against an analysis that does not share its code. This script is that analysis: it reads
each log itself (numpy for CSV, ``scipy.io.loadmat`` for MATLAB files), imports nothing
of the workbench, and for each log

1. finds where the free motion starts: the first time the Savitzky-Golay angular
   velocity exceeds a few noise levels (the motion onset), and the first time the
   equation error of the free-swing ODE, fitted on the later, clearly free part, falls
   inside its noise band and stays there (the free start; a hand release holds the
   pendulum or moves it before letting go). The fits run from the free start; the same
   fits from the first sample are reported beside them;
2. fits the free-swing ODE of the pendulum about its hanging equilibrium, theta the
   angle from it (theta = alpha - c, c the reading at the true vertical, fitted),

       theta'' = -w2 sin(theta) - beta theta' - mu tanh(theta'/eps) - gamma theta'|theta'|

   integrated with ``scipy.integrate.solve_ivp`` (with its forward sensitivities, so the
   Jacobian is exact), by ``scipy.optimize.least_squares`` of the simulated angle to the
   whole log from a free initial state. Candidate models: viscous only, + Coulomb
   (mu, eps), + quadratic drag (gamma), + both; each with w2 fixed to the authors' value
   g/a and with w2 free (a correction of the effective length a = g/w2). BIC from the
   Gaussian likelihood of the residuals chooses one; intervals from the Jacobian (also
   widened for the residuals' lag-1 autocorrelation) and, for eps, from the profile
   likelihood;
3. held-out halves: the parameters fitted on the first half predict the second (only
   the held-out half's initial angle and velocity are fitted, 2 numbers), and the swap;
   the held-out RMS per model;
4. an energy-decay regression that does not depend on phase: at each turning point
   (omega = 0) the energy per unit inertia is E = w2 (1 - cos theta); its loss over each
   half cycle is regressed (``scipy.optimize.nnls``) on the half cycle's integrals of
   omega^2 (viscous), |omega| (Coulomb) and |omega|^3 (quadratic); an F-test
   (``scipy.stats.f``) of adding each term to the other two. The test is made on the
   turning-point energies themselves (E_k = E_0 - sum of the losses before k), whose
   errors are independent, and on the per-half-cycle losses (whose errors are not:
   neighbours share a turning point), both reported;
5. the reference verdict per effect: present when the BIC's choice includes it, the
   held-out RMS falls with it in both directions, and (for a friction law) the energy
   test finds it at p < 0.01 (for w2: the interval excludes the authors' value);
   "contested" when these disagree. In the model of the effects present, the authors'
   viscous value outside its interval reads "viscous_off", and the vertical's reading c
   off pi "angle_offset".

A synthetic control swing with a known Coulomb friction and a hand-release start
(seeded noise and a 0.01 deg grid, as the rotary logs) runs through the same steps, so
the study shows that the reference recovers what it claims to detect.

Run::

    nice -n 10 python analyses/real_reference.py [--logs rip_free_01 ...] [--data DIR]
        [--out reports/studies/real_reference.json] [--force]
    python analyses/real_reference.py --merge PART.json ... [--out ...]
    python analyses/real_reference.py --file LOG --columns t=t,alpha=alpha --params TOML

The study JSON (command, seed, commit, per-log results and the verdicts) is written
atomically; ``docs/gen_trust.py`` renders it in docs/trust.md. Takes a few minutes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import scipy.io as sio
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares, nnls
from scipy.signal import savgol_coeffs, savgol_filter
from scipy.stats import f as f_dist

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
OUT = ROOT / "reports" / "studies" / "real_reference.json"
SEED = 20260
#: the real logs this study knows: file under --data, column map, the authors' model
#: (under --data, or in the repository), decimation of the ODE fit's grid
LOGS = {
    "rip_free_01": ("rotary-freeswing/rip_free_01.csv", "t=t,alpha=alpha",
                    "rotary-freeswing/authors-model.toml", 1),
    "rip_free_02": ("rotary-freeswing/rip_free_02.csv", "t=t,alpha=alpha",
                    "rotary-freeswing/authors-model.toml", 1),
    "multiarm_freeswing": ("multiarm-single-freeswing/SingleDataFreeSwing_1_Dt_0_0001.mat",
                           "t=Theta1.time,alpha=Theta1.signals.values",
                           "repo:workbench/data/multiarm_freeswing_authors.toml", 10),
}
#: significance level of the energy test
ALPHA = 0.01
#: the candidate models: name -> (Coulomb, quadratic drag)
LAWS = {"viscous": (False, False), "viscous+coulomb": (True, False),
        "viscous+quadratic": (False, True), "viscous+coulomb+quadratic": (True, True)}
EPS_BOUNDS = (1e-4, 10.0)
#: tolerances of the integration: its error stays far below the encoders' steps
#: (1.6e-4 rad and more)
RTOL, ATOL = 1e-7, 1e-9


class ReferenceError(ValueError):
    """A log, a column map or a parameter file the reference cannot use."""


# ---- reading ---------------------------------------------------------------------------

@dataclass
class Log:
    """A free swing as read: time [s] and angle alpha [rad] (0 upright, about pi hanging).

    Attributes
    ----------
    name, source : str
        Label and file.
    t, alpha : ndarray, shape (n,)
        Time [s], strictly increasing and uniform; angle [rad].
    """

    name: str
    source: str
    t: np.ndarray
    alpha: np.ndarray

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(np.median(np.diff(self.t)))


def _parse_columns(spec: str) -> dict[str, str]:
    out = {}
    for part in spec.split(","):
        if "=" not in part:
            raise ReferenceError(f"column map entry {part!r}; expected NAME=SOURCE, e.g. "
                                 f"t=t,alpha=alpha")
        k, v = (s.strip() for s in part.split("=", 1))
        if k not in ("t", "alpha") or not v:
            raise ReferenceError(f"column map entry {part!r}; expected t=... and alpha=...")
        out[k] = v
    if set(out) != {"t", "alpha"}:
        raise ReferenceError(f"column map {spec!r} lacks {sorted({'t', 'alpha'} - set(out))}")
    return out


def _mat_get(data: dict, dotted: str, path: Path) -> np.ndarray:
    obj = data
    for i, key in enumerate(dotted.split(".")):
        obj = obj.get(key) if isinstance(obj, dict) else getattr(obj, key, None)
        if obj is None:
            raise ReferenceError(f"{path}: no {'.'.join(dotted.split('.')[:i + 1])!r} in the "
                                 f"file (variables: "
                                 f"{sorted(k for k in data if not k.startswith('__'))})")
    return np.asarray(obj, dtype=float).reshape(-1)


def read_log(path: str | os.PathLike, columns: str, name: str | None = None) -> Log:
    """Read a free swing from CSV (header line) or MATLAB ``.mat``.

    Parameters
    ----------
    path : path-like
        The file.
    columns : str
        ``t=SOURCE,alpha=SOURCE``: CSV column names or dotted ``.mat`` paths; ``:deg``
        after a source converts degrees.
    name : str, optional
        Label (default: the file's stem).

    Returns
    -------
    Log

    Raises
    ------
    ReferenceError
        Missing file or column, non-finite values, a time axis that is not strictly
        increasing and uniform, fewer than 200 samples.
    """
    p = Path(path)
    if not p.is_file():
        raise ReferenceError(f"log {str(p)!r} does not exist or is not a file; expected a "
                             f"CSV or .mat free swing")
    cmap = _parse_columns(columns)
    raw = {}
    if p.suffix.lower() == ".mat":
        data = sio.loadmat(p, squeeze_me=True, struct_as_record=False)
        for k, src in cmap.items():
            raw[k] = _mat_get(data, src.removesuffix(":deg"), p)
    else:
        try:
            arr = np.genfromtxt(p, delimiter=",", names=True, dtype=float)
        except ValueError as exc:
            raise ReferenceError(f"{p}: {exc}; expected a CSV with a header line") from None
        names = arr.dtype.names or ()
        for k, src in cmap.items():
            col = src.removesuffix(":deg")
            if col not in names:
                raise ReferenceError(f"{p}: no column {col!r}; columns: {list(names)}")
            raw[k] = np.asarray(arr[col], dtype=float).reshape(-1)
    for k, src in cmap.items():
        if src.endswith(":deg"):
            raw[k] = np.deg2rad(raw[k])
    t, a = raw["t"], raw["alpha"]
    if t.size != a.size or t.size < 200:
        raise ReferenceError(f"{p}: t has {t.size} samples, alpha {a.size}; expected the "
                             f"same number, at least 200")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
        raise ReferenceError(f"{p}: NaN or inf in t or alpha; expected finite samples")
    d = np.diff(t)
    if np.any(d <= 0) or np.ptp(d) > 1e-3 * np.median(d):
        raise ReferenceError(f"{p}: the time axis is not strictly increasing and uniform "
                             f"(steps {d.min():.3g}..{d.max():.3g} s)")
    return Log(name or p.stem, str(p), t, a)


def read_authors(path: str | os.PathLike) -> dict:
    """The authors' free-swing constants from a workbench parameter file (TOML, read with
    ``tomllib``): w2 = g/a [1/s^2] and beta = b/(m a^2) [1/s] of the point-mass model.

    Raises
    ------
    ReferenceError
        Missing file, or no [plant] g, a, m or [effects.joint_viscous] b.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            d = tomllib.load(fh)
    except OSError as exc:
        raise ReferenceError(f"parameter file {str(p)!r}: {exc.strerror}; expected the "
                             f"authors' model (TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ReferenceError(f"parameter file {str(p)!r}: {exc}; expected TOML") from None
    try:
        g, a, m = (float(d["plant"][k]) for k in ("g", "a", "m"))
        b = float(d["effects"]["joint_viscous"]["b"])
    except (KeyError, TypeError, ValueError):
        raise ReferenceError(f"parameter file {str(p)!r}: expected [plant] g, a, m and "
                             f"[effects.joint_viscous] b") from None
    return {"source": str(p), "g": g, "a": a, "m": m, "b": b, "w2": g / a,
            "beta": b / (m * a * a)}


# ---- derivatives, start and end of the free motion ----------------------------------

def _window(dt: float, seconds: float) -> int:
    n = max(7, int(round(seconds / dt)))
    return n + 1 - n % 2


def derivatives(t: np.ndarray, y: np.ndarray, seconds: float = 0.031):
    """Savitzky-Golay angular velocity [rad/s] and acceleration [rad/s^2] (cubic, a window
    of about ``seconds``)."""
    dt = float(np.median(np.diff(t)))
    w = _window(dt, seconds)
    return (savgol_filter(y, w, 3, deriv=1, delta=dt),
            savgol_filter(y, w, 3, deriv=2, delta=dt))


def quantum(y: np.ndarray) -> float:
    """The smallest nonzero step between samples [rad] (the encoder's resolution as
    printed; 0 for a constant signal)."""
    d = np.abs(np.diff(y))
    d = d[d > 1e-12]
    return float(d.min()) if d.size else 0.0


def motion_onset(t: np.ndarray, y: np.ndarray, k: float = 4.0) -> dict:
    """The first sample whose Savitzky-Golay angular velocity exceeds ``k`` times its noise
    level: the noise of the samples (quantisation q/sqrt(12), or the robust scatter of the
    third differences if larger) times the derivative filter's gain."""
    dt = float(np.median(np.diff(t)))
    om, _ = derivatives(t, y)
    w = _window(dt, 0.031)
    gain = float(np.sqrt(np.sum(savgol_coeffs(w, 3, deriv=1, delta=dt) ** 2)))
    d3 = np.diff(y, 3)
    sy = max(quantum(y) / math.sqrt(12),
             1.4826 * float(np.median(np.abs(d3 - np.median(d3)))) / math.sqrt(20))
    lim = k * sy * gain
    over = np.abs(om) > lim
    i = int(np.argmax(over)) if over.any() else 0
    return {"motion_onset": float(t[i]), "noise_omega": sy * gain, "noise_alpha": sy}


def find_end(t: np.ndarray, y: np.ndarray) -> dict:
    """The end of the motion: the last change of the reading (a dry-friction stop leaves
    the angle constant to the end of the log)."""
    ch = np.nonzero(np.diff(y) != 0)[0]
    last = int(ch[-1]) + 1 if ch.size else len(t) - 1
    rest = float(t[-1] - t[last])
    return {"t_end_motion": float(t[last]) if rest > 0.5 else float(t[-1]),
            "rest_s": rest, "rest_angle": float(y[-1]) if rest > 0.5 else None}


# ---- the ODE and its fit -----------------------------------------------------------

@dataclass
class Model:
    """One candidate: which friction laws, and whether w2 is free."""

    coulomb: bool
    quadratic: bool
    w2_free: bool

    @property
    def name(self) -> str:
        law = next(k for k, v in LAWS.items() if v == (self.coulomb, self.quadratic))
        return f"{law}, w2 {'free' if self.w2_free else 'fixed'}"

    def names(self) -> list[str]:
        """Names of the fitted numbers, in order: th0 [rad], om0 [rad/s], c [rad],
        w2 [1/s^2], beta [1/s], mu [rad/s^2], log_eps [ln rad/s], gamma [1/rad]."""
        out = ["th0", "om0", "c"] + (["w2"] if self.w2_free else []) + ["beta"]
        out += ["mu", "log_eps"] if self.coulomb else []
        out += ["gamma"] if self.quadratic else []
        return out


def _unpack(model: Model, p: np.ndarray, w2_fixed: float, eps_fixed: float | None):
    d = dict(zip(model.names(), p))
    w2 = d.get("w2", w2_fixed)
    mu = d.get("mu", 0.0)
    eps = math.exp(d["log_eps"]) if "log_eps" in d else (eps_fixed or 1.0)
    return d["th0"], d["om0"], d["c"], w2, d["beta"], mu, eps, d.get("gamma", 0.0)


def simulate(model: Model, p: np.ndarray, t: np.ndarray, w2_fixed: float,
             sens: bool = True, eps_fixed: float | None = None):
    """The simulated angle alpha(t) = c + theta(t) [rad] and its Jacobian with respect to
    the fitted numbers (shape (n, len(p)), from the forward sensitivity equations).

    ``t`` may run backwards (t[0] > t[-1]): the ODE is then integrated back in time.
    """
    th0, om0, c, w2, beta, mu, eps, gamma = _unpack(model, p, w2_fixed, eps_fixed)
    names = model.names()
    dyn = [n for n in names if n not in ("th0", "om0", "c")]
    m = len(dyn)

    # rows of the forcing terms df/dp in the flattened state (theta, omega, S_th0, ...)
    force = [3 + 2 * (2 + j) for j in range(m)]

    def rhs(_t, z):
        th, om = z[0], z[1]
        x = om / eps
        th_ = math.tanh(x) if abs(x) < 40 else math.copysign(1.0, x)
        sech2 = 1.0 - th_ * th_
        s_th = math.sin(th)
        acc = -w2 * s_th - beta * om - mu * th_ - gamma * om * abs(om)
        if not sens:
            return [om, acc]
        a21 = -w2 * math.cos(th)
        a22 = -beta - mu / eps * sech2 - 2.0 * gamma * abs(om)
        out = np.empty_like(z)
        out[0], out[1] = om, acc
        out[2::2] = z[3::2]
        out[3::2] = a21 * z[2::2] + a22 * z[3::2]
        vals = {"w2": -s_th, "beta": -om, "mu": -th_, "log_eps": mu * sech2 * x,
                "gamma": -om * abs(om)}
        for i, n in zip(force, dyn):
            out[i] += vals[n]
        return out

    z0 = [th0, om0]
    if sens:
        S0 = np.zeros((2 + m, 2))
        S0[0, 0] = 1.0
        S0[1, 1] = 1.0
        z0 = np.concatenate([z0, S0.reshape(-1)])
    dtmax = abs(t[1] - t[0]) * 20
    sol = solve_ivp(rhs, (t[0], t[-1]), z0, t_eval=t, method="RK45", rtol=RTOL,
                    atol=ATOL, max_step=dtmax)
    if not sol.success or sol.y.shape[1] != t.size:
        raise FloatingPointError(f"solve_ivp: {sol.message}")
    y = c + sol.y[0]
    if not sens:
        return y, None
    J = np.empty((t.size, len(names)))
    S = sol.y[2:].reshape(-1, 2, t.size)
    col = {n: i for i, n in enumerate(names)}
    J[:, col["th0"]] = S[0, 0]
    J[:, col["om0"]] = S[1, 0]
    J[:, col["c"]] = 1.0
    for j, n in enumerate(dyn):
        J[:, col[n]] = S[2 + j, 0]
    return y, J


def _bounds(model: Model):
    lo, hi = [], []
    for n in model.names():
        lo.append({"w2": 1e-3, "beta": 0.0, "mu": 0.0, "gamma": 0.0,
                   "log_eps": math.log(EPS_BOUNDS[0])}.get(n, -np.inf))
        hi.append({"log_eps": math.log(EPS_BOUNDS[1])}.get(n, np.inf))
    return np.array(lo), np.array(hi)


@dataclass
class Fit:
    """A least-squares fit of one model to one stretch of a log."""

    model: str
    names: list[str]
    p: list[float]
    rss: float
    n: int
    k: int
    rms: float
    bic: float
    nfev: int
    converged: bool
    message: str
    ci95: dict = field(default_factory=dict)
    ci95_ar1: dict = field(default_factory=dict)
    rho1: float = 0.0

    def value(self, name: str, default=None):
        """A fitted number by name (``eps`` for exp(log_eps))."""
        if name == "eps" and "log_eps" in self.names:
            return math.exp(self.p[self.names.index("log_eps")])
        return self.p[self.names.index(name)] if name in self.names else default


def fit_model(model: Model, t, y, w2_fixed: float, p0: np.ndarray,
              eps_fixed: float | None = None, free: list[str] | None = None,
              max_nfev: int = 200) -> tuple[Fit, np.ndarray]:
    """Least squares of the simulated angle to ``y`` from ``p0``.

    ``free`` restricts the fitted numbers to those names (the rest stay at ``p0``).
    Returns the fit and the full parameter vector.
    """
    names = model.names()
    idx = [i for i, n in enumerate(names) if free is None or n in free]
    lo, hi = _bounds(model)
    p0 = np.clip(np.asarray(p0, float), lo + 1e-12, hi - 1e-12)
    p0 = np.where(np.isfinite(lo) & (p0 <= lo), lo + 1e-9, p0)
    full = p0.copy()

    def res(q):
        full[idx] = q
        try:
            yh, _ = simulate(model, full, t, w2_fixed, sens=False, eps_fixed=eps_fixed)
        except FloatingPointError:
            return np.full(t.size, 1e3)
        return yh - y

    def jac(q):
        full[idx] = q
        try:
            _, J = simulate(model, full, t, w2_fixed, sens=True, eps_fixed=eps_fixed)
        except FloatingPointError:
            return np.zeros((t.size, len(idx)))
        return J[:, idx]

    sol = least_squares(res, p0[idx], jac=jac, bounds=(lo[idx], hi[idx]), method="trf",
                        x_scale="jac", max_nfev=max_nfev, xtol=1e-10, ftol=1e-12)
    full[idx] = sol.x
    r = sol.fun
    rss = float(r @ r)
    n, k = t.size, len(idx)
    bic = n * math.log(rss / n) + k * math.log(n)
    fit = Fit(model.name, [names[i] for i in idx], [float(v) for v in sol.x], rss, n, k,
              math.sqrt(rss / n), bic, int(sol.nfev), bool(sol.status > 0), sol.message)
    # intervals: Gauss-Newton covariance s^2 (J'J)^-1; widened for the lag-1
    # autocorrelation of the residuals, sqrt((1 + rho)/(1 - rho))
    J = sol.jac
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if n > 3 and np.std(r) > 0 else 0.0
    infl = math.sqrt((1 + rho) / max(1 - rho, 1e-12))
    try:
        cov = np.linalg.pinv(J.T @ J) * rss / max(n - k, 1)
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        se = np.full(k, np.nan)
    for nm, v, s in zip(fit.names, sol.x, se):
        fit.ci95[nm] = [float(v - 1.96 * s), float(v + 1.96 * s)]
        fit.ci95_ar1[nm] = [float(v - 1.96 * s * infl), float(v + 1.96 * s * infl)]
    fit.rho1 = rho
    return fit, full


def _embed(src: Model, p: np.ndarray, dst: Model, w2_fixed: float, extra: dict) -> np.ndarray:
    """A start for ``dst`` from a fit of ``src`` (new numbers from ``extra``)."""
    d = dict(zip(src.names(), p))
    d.setdefault("w2", w2_fixed)
    d.update({k: v for k, v in extra.items() if k not in d})
    return np.array([d[n] for n in dst.names()])


def base_fit(t, y, w2a: float, beta_a: float) -> np.ndarray:
    """The viscous model with w2 fixed, fitted on growing windows (1 s, 2 s, ..., the
    whole stretch: a simulation-error fit needs the phase right before it sees many
    periods); returns its parameter vector."""
    om, _ = derivatives(t, y)
    p = np.array([y[0] - np.pi, om[0], np.pi, beta_a])
    base = Model(False, False, False)
    span = 1.0
    while span < t[-1] - t[0]:
        sl = t <= t[0] + span
        _, p = fit_model(base, t[sl], y[sl], w2a, p, max_nfev=60)
        span *= 2
    return p


def fit_all(t, y, w2a: float, p_base: np.ndarray, extra_start: dict) -> dict:
    """Every candidate model fitted to (t, y); returns {name: (Model, Fit, p)}.

    A simulation-error fit has local minima, so each model is fitted from several starts
    and the best kept: the optimum of the best nested model fitted before it (new
    numbers from ``extra_start``: mu and gamma from the energy regression), for a model
    with w2 fixed also its w2-free counterpart's optimum, and for a Coulomb law each of
    these with a sharp (eps = 0.02 rad/s) and a smooth (eps = 2 rad/s) sign as well. The
    models with w2 free are fitted first (from :func:`base_fit`'s ``p_base``).
    """
    base = Model(False, False, False)
    out = {}
    order = [Model(c, q, w) for w in (True, False) for (c, q) in LAWS.values()]
    for m in order:
        nested = [(base, None, p_base)] + [
            v for v in out.values() if v[0].coulomb <= m.coulomb
            and v[0].quadratic <= m.quadratic and v[0].w2_free <= m.w2_free]
        src_m, _, src_p = min(nested, key=lambda v: math.inf if v[1] is None else v[1].rss) \
            if len(nested) > 1 else nested[0]
        srcs = [(src_m, src_p)]
        twin = Model(m.coulomb, m.quadratic, True)
        if not m.w2_free and twin.name in out:
            srcs.append((twin, out[twin.name][2]))
        starts = []
        for sm, sp in srcs:
            q = _embed(sm, sp, m, w2a, extra_start)
            starts.append(q)
            if m.coulomb:
                i = m.names().index("log_eps")
                for le in (math.log(0.02), math.log(2.0)):
                    if abs(q[i] - le) > 1e-9:
                        q2 = q.copy()
                        q2[i] = le
                        starts.append(q2)
        best = None
        for q in starts:
            f, pp = fit_model(m, t, y, w2a, q)
            if best is None or f.rss < best[0].rss:
                best = (f, pp)
        out[m.name] = (m, *best)
    return {Model(c, q, w).name: out[Model(c, q, w).name]
            for w in (False, True) for (c, q) in LAWS.values()}


def heldout(m: Model, p_full: np.ndarray, t, y, w2a: float, split: int) -> dict:
    """Held-out RMS [rad]: fit the model on one half (from the whole stretch's optimum),
    then on the other half fit only its initial angle and velocity (the dynamics and c
    from the training half) and take the RMS of that half's residual."""
    halves = {"first": slice(0, split), "second": slice(split, t.size)}
    out = {}
    for train, test in (("first", "second"), ("second", "first")):
        st, ss = halves[train], halves[test]
        tt, yt = t[st], y[st]
        # the training half's initial state: from the whole fit's trajectory there
        p0 = p_full.copy()
        i0 = st.start
        if i0 > 0:
            p0[:2] = _state_at(m, p_full, t, w2a, i0)
        _, pt = fit_model(m, tt, yt, w2a, p0)
        # test half: only th0, om0 at its first sample
        j0 = ss.start
        q0 = pt.copy()
        q0[:2] = _state_at(m, p_full, t, w2a, j0) if j0 > 0 else p_full[:2]
        ft, _ = fit_model(m, t[ss], y[ss], w2a, q0, free=["th0", "om0"], max_nfev=60)
        out[f"{train}->{test}"] = ft.rms
    out["mean"] = float(np.mean([out["first->second"], out["second->first"]]))
    return out


def _state_at(m: Model, p: np.ndarray, t, w2a: float, i: int) -> np.ndarray:
    th0, om0, *_ = _unpack(m, p, w2a, None)
    _, _, _, w2, beta, mu, eps, gamma = _unpack(m, p, w2a, None)

    def rhs(_t, z):
        return [z[1], -w2 * math.sin(z[0]) - beta * z[1] - mu * math.tanh(z[1] / eps)
                - gamma * z[1] * abs(z[1])]

    sol = solve_ivp(rhs, (t[0], t[i]), [th0, om0], rtol=1e-9, atol=1e-11,
                    max_step=abs(t[1] - t[0]) * 20)
    return sol.y[:, -1]


def eps_profile(m: Model, p: np.ndarray, t, y, w2a: float, fit: Fit) -> dict:
    """Profile likelihood of eps for a Coulomb model: eps fixed on a log grid, the other
    numbers refitted; 95 % interval where n ln(RSS/RSS_min) <= 3.84 (and with n the
    effective number of samples for the residuals' lag-1 autocorrelation), "unbounded"
    when it reaches an end of the grid (the data cannot tell a sharper or a smoother
    sign)."""
    names = m.names()
    i = names.index("log_eps")
    e_opt = math.exp(p[i])
    grid = np.exp(np.linspace(math.log(EPS_BOUNDS[0]), math.log(EPS_BOUNDS[1]), 13))
    grid = np.unique(np.concatenate([grid[np.abs(np.log(grid / e_opt)) > 0.1], [e_opt]]))
    free = [n for n in names if n != "log_eps"]
    rss = []
    # start from the optimum and walk outwards both ways (warm starts)
    order = np.argsort(np.abs(np.log(grid) - math.log(e_opt)))
    starts = {}
    for j in order:
        near = [jj for jj in starts if abs(jj - j) == 1]
        q = starts[near[0]].copy() if near else p.copy()
        q[i] = math.log(grid[j])
        f, q = fit_model(m, t, y, w2a, q, free=free, max_nfev=80)
        starts[j] = q
        rss.append((j, f.rss))
    rss = np.array([r for _, r in sorted(rss)])
    rmin = min(float(rss.min()), fit.rss)
    dev = fit.n * np.log(rss / rmin)
    # the same with the effective number of samples n (1 - rho)/(1 + rho)
    scale = (1 - fit.rho1) / (1 + fit.rho1)
    out = {"grid": grid.tolist(), "deviance": dev.tolist(), "eps": e_opt,
           "eps_profile_min": float(grid[int(np.argmin(rss))]),
           "profile_below_fit": bool(rss.min() < fit.rss * (1 - 1e-9))}
    for key, d in (("ci95", dev), ("ci95_ar1", dev * scale)):
        inside = d <= 3.84
        out[key] = [float(grid[inside].min()), float(grid[inside].max())]
        out[key + "_unbounded"] = [bool(inside[0]), bool(inside[-1])]
    return out


# ---- the energy-decay regression ------------------------------------------------------

def turning_points(t, y, om, c: float, seconds: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and angles theta [rad] (from c) of the turning points: sign changes of
    omega, each refined by a parabola fitted to the samples within +-``seconds``."""
    s = np.sign(om)
    idx = np.nonzero((s[:-1] * s[1:] < 0))[0]
    dt = float(np.median(np.diff(t)))
    h = max(3, int(round(seconds / dt)))
    tk, thk = [], []
    for i in idx:
        a, b = max(i - h, 0), min(i + h + 1, t.size)
        if b - a < 7:
            continue
        tt = t[a:b] - t[i]
        cf = np.polyfit(tt, y[a:b], 2)
        if cf[0] == 0:
            continue
        tv = -cf[1] / (2 * cf[0])
        if abs(tv) > seconds:
            tv = 0.0
        tk.append(t[i] + tv)
        thk.append(np.polyval(cf, tv) - c)
    return np.array(tk), np.array(thk)


def energy_regression(t, y, c: float, w2: float, t_end: float | None = None,
                      min_amplitude: float | None = None) -> dict:
    """Energy-decay regression over the half cycles between turning points.

    Parameters
    ----------
    t, y : ndarray, shape (n,)
        Time [s] and angle [rad] of the free swing (from its free start).
    c, w2 : float
        The reading at the vertical [rad] and w2 [1/s^2] (energy per unit inertia
        E = omega^2/2 + w2 (1 - cos theta)).
    t_end : float, optional
        Last time [s] used (the end of the motion).
    min_amplitude : float, optional
        Half cycles whose turning angles are below this [rad] are left out (default: 20
        encoder steps, where a turning angle is no longer measured).

    Returns
    -------
    dict
        Coefficients (beta [1/s], mu [rad/s^2], gamma [1/rad]) of the level and the
        per-half-cycle regressions, the F-test p-value of each term against the other
        two, and which terms are significant at ALPHA.
    """
    om, _ = derivatives(t, y)
    tk, thk = turning_points(t, y, om, c)
    q = np.diff(np.unique(y))
    q = float(q.min()) if q.size else 0.0
    amin = min_amplitude if min_amplitude is not None else 20 * q
    keep = np.abs(thk) > amin
    if t_end is not None:
        keep &= tk <= t_end
    # the turning points from the first to the last kept one, consecutive
    ks = np.nonzero(keep)[0]
    if ks.size < 6:
        return {"half_cycles": int(max(ks.size - 1, 0)), "note": "too few half cycles"}
    ks = np.arange(ks[0], ks[-1] + 1)
    ks = ks[keep[ks]]
    tk, thk = tk[ks], thk[ks]
    E = w2 * (1 - np.cos(thk))
    I = []
    for a, b in zip(tk[:-1], tk[1:]):
        sl = (t >= a) & (t <= b)
        w = om[sl]
        tt = t[sl]
        I.append([np.trapezoid(w ** 2, tt), np.trapezoid(np.abs(w), tt),
                  np.trapezoid(np.abs(w) ** 3, tt)])
    I = np.array(I)
    dE = E[:-1] - E[1:]
    terms = ["viscous", "coulomb", "quadratic"]

    def ftests(A, b, fixed_cols):
        # A: the regressors (fixed_cols always in); terms the last three columns
        full, rf = nnls(A, b)
        n, kf = A.shape
        pv = {}
        for j, nm in enumerate(terms):
            cols = [i for i in range(kf) if i != fixed_cols + j]
            _, rr = nnls(A[:, cols], b)
            F = max(rr ** 2 - rf ** 2, 0.0) / (rf ** 2 / max(n - kf, 1)) if rf > 0 else np.inf
            pv[nm] = float(f_dist.sf(F, 1, max(n - kf, 1)))
        return full, pv, rf

    # levels: E_k = E_0 - sum_{j<k} (beta I2 + mu I1 + gamma I3)_j
    C = np.vstack([np.zeros(3), np.cumsum(I, axis=0)])
    A_lev = np.column_stack([np.ones(len(E)), -C])
    x_lev, p_lev, r_lev = ftests(A_lev, E, 1)
    x_hc, p_hc, r_hc = ftests(I, dE, 0)
    return {"half_cycles": int(len(dE)), "t_span": [float(tk[0]), float(tk[-1])],
            "amplitude_first_last": [float(abs(thk[0])), float(abs(thk[-1]))],
            "coef_levels": dict(zip(["E0", "beta", "mu", "gamma"], map(float, x_lev))),
            "p_levels": p_lev, "rms_levels": float(r_lev / math.sqrt(len(E))),
            "coef_half_cycle": dict(zip(["beta", "mu", "gamma"], map(float, x_hc))),
            "p_half_cycle": p_hc,
            "significant": [n for n in terms if p_lev[n] < ALPHA]}


# ---- one log ------------------------------------------------------------------------

def _params_of(fit: Fit) -> dict:
    out = {}
    for nm in fit.names:
        v = fit.value(nm)
        lo, hi = fit.ci95[nm]
        lo2, hi2 = fit.ci95_ar1[nm]
        if nm == "log_eps":
            out["eps"] = [math.exp(v), math.exp(lo), math.exp(hi)]
        else:
            out[nm] = [v, lo, hi, lo2, hi2]
    return out


def free_start(t, y, authors: dict, onset: float, end: dict, k: float = 4.0,
               lead: float = 0.5) -> dict:
    """Where the free swing starts: the ODE with every friction law and w2 free, fitted
    from ``onset + lead`` s (surely free after a hand release) to the end of the log, is
    integrated backwards to the first sample; the free swing starts at the first sample
    from which on the measured angle stays within ``k`` times that fit's RMS residual (and
    at least 3 encoder steps) of the backward prediction for 50 ms.

    Returns
    -------
    dict
        ``free_start`` [s], ``t_check`` [s] (where the backward prediction starts),
        ``tolerance`` [rad], ``rms_check_fit`` [rad], ``method``.
    """
    i_c = int(np.searchsorted(t, min(onset + lead, t[0] + 0.25 * (t[-1] - t[0]))))
    tc, yc = t[i_c:], y[i_c:]
    p_base = base_fit(tc, yc, authors["w2"], authors["beta"])
    vis = Model(False, False, True)
    fv, pv = fit_model(vis, tc, yc, authors["w2"],
                       _embed(Model(False, False, False), p_base, vis, authors["w2"], {}))
    en = energy_regression(tc, yc, fv.value("c"), fv.value("w2"), t_end=end["t_end_motion"])
    ce = en.get("coef_levels", {})
    full = Model(True, True, True)
    start = _embed(vis, pv, full, authors["w2"],
                   {"mu": max(ce.get("mu", 0.0), 0.1 * authors["beta"]),
                    "log_eps": math.log(0.02), "gamma": max(ce.get("gamma", 0.0), 1e-4)})
    ff, pf = fit_model(full, tc, yc, authors["w2"], start)
    tol = max(k * ff.rms, 3 * quantum(y))
    i0 = 0
    if i_c > 0:
        back = t[:i_c + 1][::-1]
        yb, _ = simulate(full, pf, back, authors["w2"], sens=False)
        dev = np.abs(yb - y[:i_c + 1][::-1])[::-1]
        # the first sample from which on the prediction holds for `hold` s: a model error
        # on the first large swings may leave the band for a moment, a hand holds it
        # outside until the release
        hold = min(_window(float(np.median(np.diff(t))), 0.05), i_c)
        ok = np.convolve((dev <= tol).astype(float), np.ones(hold), mode="valid") >= hold
        i0 = int(np.argmax(ok)) if ok.any() else i_c
    return {"free_start": float(t[i0]), "t_check": float(t[i_c]), "tolerance": tol,
            "rms_check_fit": ff.rms,
            "method": (f"the ODE with Coulomb and quadratic drag, w2 free, fitted from "
                       f"{lead:g} s after the motion onset and integrated backwards: the "
                       f"first sample from which on the angle stays within {k:g} x its RMS "
                       f"residual (>= 3 encoder steps) of it for 50 ms")}


def _say(msg: str) -> None:
    print(f"  [{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def analyse_stretch(t, y, authors: dict, end: dict, with_heldout: bool = True,
                    profile: bool = True) -> dict:
    """Steps 2-5 on one stretch of a log (from its chosen start): every model, the
    held-out halves, the profile of eps for the best Coulomb model, the energy test."""
    w2a, beta_a = authors["w2"], authors["beta"]
    # the viscous fit with w2 free gives c and w2 for the energy regression, whose
    # coefficients start the friction laws
    p_base = base_fit(t, y, w2a, beta_a)
    vis = Model(False, False, True)
    fv, _ = fit_model(vis, t, y, w2a, _embed(Model(False, False, False), p_base, vis, w2a, {}))
    c0, w2_0 = fv.value("c"), fv.value("w2")
    en = energy_regression(t, y, c0, w2_0, t_end=end["t_end_motion"])
    ce = en.get("coef_levels", {})
    extra = {"mu": max(ce.get("mu", 0.0), 0.1 * beta_a),
             "log_eps": math.log(0.02), "gamma": max(ce.get("gamma", 0.0), 1e-4)}
    fits = fit_all(t, y, w2a, p_base, extra)
    _say(f"{len(fits)} models fitted on {t[0]:g}..{t[-1]:g} s")
    bic_min = min(f.bic for _, f, _ in fits.values())
    chosen = min(fits, key=lambda k: fits[k][1].bic)
    i_end = int(np.searchsorted(t, end["t_end_motion"]))
    split = max(i_end // 2, 50)
    rows = []
    for name, (m, f, pp) in fits.items():
        row = {"model": name, "k": f.k, "rms": f.rms, "bic": f.bic, "dbic": f.bic - bic_min,
               "converged": f.converged, "nfev": f.nfev, "rho1": f.rho1,
               "params": _params_of(f)}
        if with_heldout:
            row["heldout"] = heldout(m, pp, t, y, w2a, split)
        rows.append(row)
    if with_heldout:
        _say("held-out halves done")
    cm = min((k for k in fits if fits[k][0].coulomb), key=lambda k: fits[k][1].bic)
    m, f, pp = fits[cm]
    prof = dict(eps_profile(m, pp, t, y, w2a, f), model=cm) if profile else None
    if profile:
        _say("eps profile done")
    return {"t_fit": [float(t[0]), float(t[-1])], "samples": int(t.size),
            "split_at": float(t[split]), "models": rows, "chosen": chosen,
            "eps_profile": prof, "energy": en,
            "energy_inputs": {"c": c0, "w2": w2_0}}


def verdict(res: dict, authors: dict) -> dict:
    """The reference verdict from one stretch's results (rules in the module docstring)."""
    rows = {r["model"]: r for r in res["models"]}
    chosen = Model(*LAWS[res["chosen"].rsplit(",", 1)[0]], res["chosen"].endswith("free"))
    en = res["energy"]
    out, evidence = {}, {}

    def ho(name):
        h = rows[name].get("heldout")
        return h

    def better(with_, without):
        a, b = ho(with_), ho(without)
        if a is None or b is None:
            return None
        return bool(a["first->second"] < b["first->second"]
                    and a["second->first"] < b["second->first"])

    def model_name(c, q, w):
        return Model(c, q, w).name

    for eff, attr in (("dry_friction", "coulomb"), ("quadratic_drag", "quadratic")):
        bic = bool(getattr(chosen, attr))
        other = dict(coulomb=chosen.coulomb, quadratic=chosen.quadratic)
        other[attr] = True
        w_ = model_name(other["coulomb"], other["quadratic"], chosen.w2_free)
        other[attr] = False
        wo = model_name(other["coulomb"], other["quadratic"], chosen.w2_free)
        h = better(w_, wo)
        term = {"coulomb": "coulomb", "quadratic": "quadratic"}[attr]
        e = (en["p_levels"][term] < ALPHA) if "p_levels" in en else None
        evidence[eff] = {"bic": bic, "heldout": h, "energy": e,
                         "energy_p": en.get("p_levels", {}).get(term)}
        votes = [v for v in (bic, h, e) if v is not None]
        out[eff] = all(votes)
        evidence[eff]["contested"] = any(votes) and not all(votes)
    bic = chosen.w2_free
    w_ = model_name(chosen.coulomb, chosen.quadratic, True)
    wo = model_name(chosen.coulomb, chosen.quadratic, False)
    h = better(w_, wo)
    w2 = rows[w_]["params"]["w2"]
    excl = not (w2[3] <= authors["w2"] <= w2[4])
    evidence["a_correction"] = {"bic": bic, "heldout": h, "ci_excludes_authors": excl,
                                "w2": w2[0], "w2_authors": authors["w2"],
                                "a": authors["g"] / w2[0], "a_authors": authors["a"]}
    votes = [v for v in (bic, h, excl) if v is not None]
    out["a_correction"] = all(votes)
    evidence["a_correction"]["contested"] = any(votes) and not all(votes)
    # the model of the effects found: the authors' viscous value and the vertical's
    # reading judged in it (not in a model with a term the evidence does not support)
    found = Model(out["dry_friction"], out["quadratic_drag"], out["a_correction"]).name
    beta = rows[found]["params"]["beta"]
    out["viscous_off"] = not (beta[3] <= authors["beta"] <= beta[4])
    evidence["viscous_off"] = {"beta": beta[0], "beta_ci95_ar1": beta[3:5],
                               "beta_authors": authors["beta"]}
    cc = rows[found]["params"]["c"]
    out["angle_offset"] = not (cc[3] <= math.pi <= cc[4])
    evidence["angle_offset"] = {"c_minus_pi": cc[0] - math.pi,
                                "ci95_ar1": [cc[3] - math.pi, cc[4] - math.pi]}
    evidence["model"] = {"name": found, "rms": rows[found]["rms"],
                         "params": {k: v[0] for k, v in rows[found]["params"].items()}}
    return {"effects": out, "evidence": evidence}


def analyse_log(log: Log, authors: dict, decimate: int = 1, from_t0: bool = True,
                with_heldout: bool = True, rest_keep: float = 2.0) -> dict:
    """The whole reference analysis of one log: start, fits from the free start (and from
    the first sample), held-out halves, energy regression, verdict.

    A log that ends at rest (a dry-friction stop) is fitted up to ``rest_keep`` s after
    the motion ends: the rest beyond holds no information on the swing, and integrating
    the stiff stop for long costs most of the time.
    """
    t0 = time.perf_counter()
    _say(f"{log.name}: {log.t.size} samples")
    st = motion_onset(log.t, log.alpha)
    end = find_end(log.t, log.alpha)
    t, y = log.t[::decimate], log.alpha[::decimate]
    keep = t <= end["t_end_motion"] + rest_keep
    t, y = t[keep], y[keep]
    st.update(free_start(t, y, authors, st["motion_onset"], end))
    _say(f"free start {st['free_start']:.3f} s")
    i0 = int(np.searchsorted(t, st["free_start"]))
    res = analyse_stretch(t[i0:], y[i0:], authors, end, with_heldout)
    out = {"name": log.name, "source": log.source, "samples": int(log.t.size),
           "dt": log.dt, "decimate": decimate, "t_range": [float(log.t[0]), float(log.t[-1])],
           "rest_keep": rest_keep, "authors": authors, "start": st, "end": end,
           "from_start": res, "verdict": verdict(res, authors)}
    if from_t0 and i0 > 0:
        r0 = analyse_stretch(t, y, authors, end, with_heldout, profile=False)
        out["from_t0"] = r0
        out["verdict_from_t0"] = verdict(r0, authors)
    out["wall_s"] = time.perf_counter() - t0
    return out


# ---- a synthetic control ---------------------------------------------------------------

def synthetic_swing(seed: int = SEED, duration: float = 5.0, dt: float = 1e-3,
                    hold: float = 0.15, w2: float = 120.0, beta: float = 0.3,
                    mu: float = 1.5, eps: float = 0.01, gamma: float = 0.0,
                    c: float = np.pi + 0.002, theta0: float = -2.0, counts: int = 4000,
                    grid_deg: float = 0.01, noise: float = 2e-4) -> Log:
    """A free swing with known friction, as the rotary logs were recorded: held at
    ``theta0`` [rad] for ``hold`` s, then released; seeded white noise ``noise`` [rad]
    (vibration), an encoder of ``counts`` per revolution, printed on a ``grid_deg`` grid.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, dt)
    sol = solve_ivp(lambda _t, z: [z[1], -w2 * math.sin(z[0]) - beta * z[1]
                                   - mu * math.tanh(z[1] / eps) - gamma * z[1] * abs(z[1])],
                    (hold, t[-1]), [theta0, 0.0], t_eval=t[t >= hold], rtol=1e-10,
                    atol=1e-12, max_step=dt)
    th = np.concatenate([np.full(int(np.sum(t < hold)), theta0), sol.y[0]])
    qe = 2 * np.pi / counts
    y = np.round((c + th + noise * rng.standard_normal(t.size)) / qe) * qe
    q = np.deg2rad(grid_deg)
    y = np.round(y / q) * q
    return Log("synthetic", f"synthetic_swing(seed={seed})", t, y)


# ---- output --------------------------------------------------------------------------

def _git_commit() -> tuple[str, bool]:
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                    cwd=ROOT, capture_output=True, text=True).stdout.strip())
    except (OSError, subprocess.CalledProcessError):
        return "unknown", True
    return sha, dirty


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def dumps(study: dict) -> str:
    """The study as JSON text: one line per top-level key and per log's part (small
    diffs, readable)."""
    study = _clean(study)
    parts = []
    for k, v in study.items():
        if k == "logs":
            body = []
            for log in v:
                inner = ",\n".join(f"   {json.dumps(kk)}: {json.dumps(vv, allow_nan=False)}"
                                   for kk, vv in log.items())
                body.append("  {\n" + inner + "\n  }")
            parts.append(f" \"logs\": [\n" + ",\n".join(body) + "\n ]")
        else:
            parts.append(f" {json.dumps(k)}: {json.dumps(v, allow_nan=False)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def summary_line(r: dict) -> str:
    """One log's result in words."""
    fs = r["from_start"]
    rows = {m["model"]: m for m in fs["models"]}
    ch = rows[fs["chosen"]]
    v = r["verdict"]["effects"]
    ps = ", ".join(f"{k} {vals[0]:.4g}" for k, vals in ch["params"].items()
                   if k not in ("th0", "om0"))
    return (f"{r['name']}: free start {r['start']['free_start']:.3f} s (motion onset "
            f"{r['start']['motion_onset']:.3f} s); chosen {fs['chosen']} (RMS "
            f"{ch['rms']:.3g} rad; {ps}); verdict "
            + ", ".join(f"{k}={'yes' if val else 'no'}" for k, val in v.items()))


def merge(paths: list[Path]) -> dict:
    """One study from parts (each a study of some of the logs, made by a run with
    ``--logs``): the logs in the order of the parts, each part's command and commit kept.

    Raises
    ------
    ValueError
        A part that is not a real_reference study, parts of different commits or made on
        a checkout with uncommitted changes, or a log in two parts.
    """
    parts = []
    for p in paths:
        s = json.loads(p.read_text())
        if s.get("study") != "real_reference":
            raise ValueError(f"{p} is a {s.get('study')!r} study; expected real_reference")
        parts.append((p, s))
    commits = {c for _, s in parts for c in s["commits"]}
    if len(commits) != 1 or any(s["settings"].get("dirty") for _, s in parts):
        raise ValueError(f"parts of commits {sorted(commits)} (or with uncommitted changes); "
                         f"expected parts of one clean commit")
    logs, seen = [], set()
    for p, s in parts:
        for r in s["logs"]:
            if r["name"] in seen:
                raise ValueError(f"log {r['name']!r} is in two parts ({p})")
            seen.add(r["name"])
            logs.append(r)
    (sha,) = commits
    first = parts[0][1]
    settings = dict(first["settings"], merged_from=[
        {"file": str(p), "command": s["command"], "commit": s["settings"].get("commit"),
         "logs": [r["name"] for r in s["logs"]], "runs": len(s["logs"]),
         "kept": len(s["logs"])} for p, s in parts])
    return {"study": "real_reference", "command": None, "seed": first["seed"],
            "commits": {sha: len(logs)}, "settings": settings,
            "wall_s": sum(s.get("wall_s") or 0 for _, s in parts), "logs": logs}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", nargs="*", default=None, metavar="NAME",
                    help=f"the known logs to analyse (default: all of {list(LOGS)}; none "
                         f"given: the synthetic control alone)")
    ap.add_argument("--file", default=None, help="analyse this log instead (CSV or .mat)")
    ap.add_argument("--columns", default="t=t,alpha=alpha",
                    help="with --file: t=SOURCE,alpha=SOURCE")
    ap.add_argument("--params", default=None, help="with --file: the authors' model (TOML)")
    ap.add_argument("--decimate", type=int, default=1,
                    help="with --file: every N-th sample for the ODE fit")
    ap.add_argument("--data", default=str(DATA), help="folder of the real logs")
    ap.add_argument("--no-control", action="store_true",
                    help="leave out the synthetic control swing")
    ap.add_argument("--no-heldout", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--merge", nargs="+", default=None, metavar="PART",
                    help="assemble the study from parts made by runs with --logs (same "
                         "commit; the control once), run nothing")
    ap.add_argument("--out", default=str(OUT), help="the study JSON to write")
    ap.add_argument("--force", action="store_true", help="replace --out if it exists")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.force:
        ap.error(f"{out} exists; expected --force to replace it, or another --out")
    if args.decimate < 1:
        ap.error(f"--decimate {args.decimate}; expected an integer >= 1")
    if args.merge:
        try:
            study = merge([Path(p) for p in args.merge])
        except (OSError, ValueError) as exc:
            ap.error(f"--merge: {exc}")
        study["command"] = "python analyses/real_reference.py " + " ".join(
            sys.argv[1:] if argv is None else argv)
        write_atomic(out, dumps(study))
        print(f"wrote {out}: {[r['name'] for r in study['logs']]} from {len(args.merge)} "
              f"parts, commits {study['commits']}")
        return 0
    jobs = []
    try:
        if args.file:
            if not args.params:
                ap.error("--file needs --params (the authors' model, a TOML parameter file)")
            log = read_log(args.file, args.columns)
            jobs.append((log, read_authors(args.params), args.decimate))
        elif args.logs is None or args.logs:
            data = Path(args.data)
            if not data.is_dir():
                ap.error(f"--data {str(data)!r} is not a folder; expected the folder of the "
                         f"real logs (../shared/data)")
            for name in list(LOGS) if args.logs is None else args.logs:
                if name not in LOGS:
                    ap.error(f"--logs {name!r}; expected one of {list(LOGS)}")
                f, cols, prm, dec = LOGS[name]
                prm = ROOT / prm[5:] if prm.startswith("repo:") else data / prm
                jobs.append((read_log(data / f, cols, name), read_authors(prm), dec))
    except ReferenceError as exc:
        ap.error(str(exc))
    if not jobs and args.no_control:
        ap.error("--logs with no names and --no-control: nothing to analyse")
    sha, dirty = _git_commit()
    command = "python analyses/real_reference.py" + (
        "" if argv is None and len(sys.argv) == 1 else " " + " ".join(
            sys.argv[1:] if argv is None else argv))
    t0 = time.perf_counter()
    results = []
    if not args.no_control:
        syn = synthetic_swing(SEED)
        truth = {"source": "synthetic", "g": 9.81, "a": 9.81 / 120.0, "m": 1.0, "b": 0.0,
                 "w2": 120.0, "beta": 0.3}
        r = analyse_log(syn, truth, 1, from_t0=False, with_heldout=not args.no_heldout)
        r["truth"] = {"w2": 120.0, "beta": 0.3, "mu": 1.5, "eps": 0.01, "gamma": 0.0,
                      "c": np.pi + 0.002, "free_start": 0.15}
        results.append(r)
        print(summary_line(r), flush=True)
    for log, authors, dec in jobs:
        r = analyse_log(log, authors, dec, with_heldout=not args.no_heldout)
        results.append(r)
        print(summary_line(r), flush=True)
    study = {"study": "real_reference", "command": command, "seed": SEED,
             "commits": {sha: len(results)},
             "settings": {"commit": sha, "dirty": dirty, "alpha": ALPHA,
                          "eps_bounds": list(EPS_BOUNDS), "numpy": np.__version__,
                          "scipy": __import__("scipy").__version__,
                          "seed_use": "the synthetic control swing's noise"},
             "wall_s": time.perf_counter() - t0, "logs": results}
    write_atomic(out, dumps(study))
    print(f"wrote {out} ({time.perf_counter() - t0:.0f} s, commit {sha}"
          f"{', uncommitted changes' if dirty else ''})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
