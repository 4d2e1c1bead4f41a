"""Fast fixed-step simulation of a :class:`~workbench.ident.fitting.model.GreyBoxModel` with
forward sensitivities, and the synthetic "truth" runs of the hidden-effect tests.

The simulator integrates ``f`` with the classical Runge-Kutta scheme (``n_sub``
sub-steps per sample), holding the input constant over each sample interval (the
command of a digital controller). One CasADi step function carries the state and its
sensitivities to the free quantities (initial state, nominal and effect parameters,
input time shift); ``mapaccum`` runs it over chunks of :data:`CHUNK` samples, the state
carried from chunk to chunk, so a simulation of 30,000 samples together with its
Jacobian costs tens of milliseconds and the memory of a long run is only its results
(a ``mapaccum`` over a whole 600,000-sample run takes 20 s and 1 GB to build).

Restarts (for k-step-ahead prediction) are part of the same function: at samples
flagged in ``resets`` the state is replaced by an estimate from the measurements.
"""

from __future__ import annotations

from collections.abc import Sequence

from dataclasses import dataclass
from typing import Any
from functools import lru_cache
import threading

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from workbench.errors import InputTypeError, OptionError, ParameterError, SolverError
from workbench.ident.data.filters import savgol
from workbench.ident.data.measurements import Measurement, from_arrays
from workbench.ident.fitting.model import GreyBoxModel, pendulum_model
from workbench.model.compile import compiled
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import Parameters
from workbench.model.plant import rk4
from workbench.model.symbolic import effect_vector
from workbench.protocol import ResultProtocol


#: Samples per call of the mapped step function: a ``mapaccum`` of 4096 steps takes
#: 0.05 s and 1 MB to build (of 16384 steps 0.7 s and 8 MB; of a whole 600,000-sample run
#: 20 s and 1 GB), and the calls' overhead is small against the integration.
CHUNK = 4096


@dataclass
class ModelResponse(ResultProtocol):
    """The response of a grey-box model to a sampled input (python-control's names).

    Attributes
    ----------
    time : numpy.ndarray, shape (N,)
        Sample instants [s].
    states : numpy.ndarray, shape (N, nx)
        Model states at the samples.
    inputs : numpy.ndarray, shape (N,)
        Velocity command u held over each sample [m/s].
    outputs : numpy.ndarray, shape (N, ny)
        Model outputs (``alpha`` [rad], ``x`` [m]).
    sensitivities : numpy.ndarray, shape (N, ny, nz), or None
        d outputs / d free quantities.
    """

    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray
    sensitivities: np.ndarray | None = None

    def to_dict(self) -> dict[str, Any]:
        """The series by name (arrays as they are; the sensitivities left out)."""
        return {"time": self.time, "states": self.states, "inputs": self.inputs,
                "outputs": self.outputs}

    def plot(self, ax: Any = None) -> Any:
        """The outputs and the input against time
        (:func:`workbench.ident.plots.plot_response`).

        Parameters
        ----------
        ax : array of (outputs + 1) matplotlib Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.ident.plots import plot_response

        return plot_response(self, ax=ax)


def free_key(model: GreyBoxModel, free: tuple[tuple[str, int], ...]) -> tuple:
    return (model.effects, free)


def _dense(F: ca.Function) -> bool:
    """Whether every input and output of ``F`` is dense (its buffer is then the matrix in
    column-major order)."""
    return (all(F.sparsity_in(i).is_dense() for i in range(F.n_in()))
            and all(F.sparsity_out(i).is_dense() for i in range(F.n_out())))


class Simulator:
    """Simulate a grey-box model on a uniform sample grid.

    Parameters
    ----------
    model : GreyBoxModel
    dt : float
        Sample interval [s].
    n_sub : int or None
        Runge-Kutta sub-steps per sample; None: ``model.substeps(dt)`` (one, or finer
        where an effect needs it, :attr:`GreyBoxModel.max_step`).

    Notes
    -----
    Free quantities are given as ``("x0", i)``, ``("p", i)``, ``("theta", j)`` or
    ``("xr", i)`` (state i at every restart, for predictors with estimated window states).
    A dead time (``theta`` index ``model.shift_index``) switches the held input within
    each sample interval at its exact instant (as a rig does); each part is integrated
    by ``n_sub`` sub-steps, and the dead time's sensitivity is the derivative of that
    step with respect to the switching instant.
    """

    def __init__(self, model: GreyBoxModel, dt: float, n_sub: int | None = None):
        if not dt > 0:
            raise OptionError(f"dt = {dt!r} s must be positive")
        if n_sub is None:
            n_sub = model.substeps(float(dt))
        if int(n_sub) < 1:
            raise OptionError(f"n_sub = {n_sub!r} must be a positive integer")
        self.model = model
        self.dt = float(dt)
        self.n_sub = int(n_sub)
        self._maps: dict = {}

    # -- construction of the CasADi functions -------------------------------------------
    def _step(self, free: tuple[tuple[str, int], ...]) -> ca.Function:
        return _step_function(self.model, self.dt, self.n_sub, free).vm

    def _mapped(self, free, n, step: ca.Function | None = None):
        step = self._step(free) if step is None else step
        key = (free, n, id(step))
        if key not in self._maps:
            if len(self._maps) > 64:
                self._maps.clear()
            self._maps[key] = (step, step.mapaccum("simN", n))
        return self._maps[key][1]

    def _chunks(self, free, xa0, W, p, theta):
        """Run the step function over the columns of ``W`` in chunks of :data:`CHUNK`
        samples, carrying the augmented state; yields (start, stop, outputs chunk).

        The mapped function reads and writes NumPy memory directly (CasADi's
        ``Function.buffer``): the same evaluation as a call, bit for bit, without the
        conversion of every output to a Python list and back (``python
        benchmarks/bench_ident.py``: the ranking of the 30 s run took 28.9 s, against
        43.0 and 53.2 s with calls on the same day). Functions with a sparse input or
        output (none of the step functions here) take the call."""
        n = W.shape[1]
        # one function for the whole run: the VM's, or its compiled twin once the work
        # done with it pays for the compile (the same numbers, bit for bit)
        step = _step_function(self.model, self.dt, self.n_sub, free).function(n)
        xa = np.ascontiguousarray(xa0, dtype=float)
        p = np.ascontiguousarray(p, dtype=float)
        theta = np.ascontiguousarray(theta, dtype=float)
        Wf = np.asfortranarray(W, dtype=float)  # no copy for run's own W
        tiled: dict = {}
        for i0 in range(0, n, CHUNK):
            i1 = min(n, i0 + CHUNK)
            F = self._mapped(free, i1 - i0, step)
            if not _dense(F):
                acc, out = F(xa, Wf[:, i0:i1], p, theta)
                xa = np.asarray(acc[:, -1].full()).ravel()
                yield i0, i1, out.full()
                continue
            m = i1 - i0
            if m not in tiled:
                # the map takes p and theta per step; a call repeats a column itself
                tiled[m] = (np.tile(p, m), np.tile(theta, m))
            buf, evaluate = F.buffer()
            acc = np.empty((m, F.size1_out(0)))
            out = np.empty((m, F.size1_out(1)))
            chunk = Wf[:, i0:i1].ravel(order="F")
            for k, arg in enumerate((xa, chunk) + tiled[m]):
                buf.set_arg(k, memoryview(arg))
            buf.set_res(0, memoryview(acc.reshape(-1)))
            buf.set_res(1, memoryview(out.reshape(-1)))
            evaluate()
            xa = acc[-1].copy()
            yield i0, i1, out.T

    # -- evaluation -----------------------------------------------------------------------
    def run(self, x0, u, p, theta, free=(), resets=None, xhat=None,
            time=None) -> ModelResponse:
        """Simulate from ``x0`` with the sampled input ``u``.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        u : array_like, shape (N,)
            Input samples (held over each interval) [m/s].
        p : array_like, shape (n_p,)
        theta : array_like, shape (n_theta,)
        free : tuple of (str, int)
            Quantities to compute sensitivities for.
        resets : array_like of bool, shape (N,), optional
            Restart from ``xhat`` at these samples (their sensitivity restarts at 0).
        xhat : array_like, shape (N, nx), optional
            State estimates used at the restarts.

        Returns
        -------
        ModelResponse
        """
        m = self.model
        free = tuple(free)
        u = np.asarray(u, dtype=float).reshape(-1)
        n = u.size
        theta = np.asarray(theta, dtype=float).reshape(-1)
        p = np.asarray(p, dtype=float).reshape(-1)
        nz = len(free)
        # column-major, as CasADi stores it: each chunk is one contiguous block
        W = np.zeros((4 + m.nx, n), order="F")
        if m.shift_index is None:
            W[0] = u
        else:
            # a dead time d = (k + f) dt: the command of k + 1 samples ago over the first
            # f dt of each interval, that of k samples ago over the rest (the step splits
            # there; f enters it symbolically, so d's sensitivity is exact)
            W[0], W[1], W[2] = delayed_pair(u, self.dt, float(theta[m.shift_index]))
        if resets is not None:
            r = np.asarray(resets, dtype=bool).reshape(-1)
            W[3] = r
            W[4:] = np.asarray(xhat, dtype=float).T
        xa0 = np.zeros(m.nx * (1 + nz))
        xa0[:m.nx] = np.asarray(x0, dtype=float).reshape(-1)
        for j, (kind, i) in enumerate(free):
            if kind == "x0" or (kind == "xr" and resets is not None):
                xa0[m.nx + j * m.nx + i] = 1.0
        # results written chunk by chunk into their final arrays (no full-length copy)
        states = np.empty((n, m.nx))
        y = np.empty((n, m.ny))
        sens = np.empty((n, m.ny, nz)) if nz else None
        for i0, i1, out in self._chunks(free, xa0, W, p, theta):
            if not np.all(np.isfinite(out)):
                bad = i0 + int(np.flatnonzero(~np.all(np.isfinite(out), axis=0))[0])
                raise SolverError(f"the simulation diverged (non-finite state) at sample "
                                  f"{bad} of {n}; the parameters may make the model unstable "
                                  f"or too stiff for the step {self.dt / self.n_sub:g} s")
            states[i0:i1] = out[:m.nx].T
            y[i0:i1] = out[m.nx:m.nx + m.ny].T
            if nz:
                sens[i0:i1] = out[m.nx + m.ny:].T.reshape(i1 - i0, nz, m.ny).transpose(0, 2, 1)
        t = np.arange(n) * self.dt if time is None else np.asarray(time)
        return ModelResponse(time=t, states=states, inputs=u, outputs=y, sensitivities=sens)


def integration_error(model: GreyBoxModel, dt: float, x0: ArrayLike, u: ArrayLike,
                      p: ArrayLike, theta: ArrayLike, n_subs: Sequence[int],
                      reference: int = 128) -> np.ndarray:
    """RMS distance of each output from its near-exact solution, per sub-step count.

    Parameters
    ----------
    model : GreyBoxModel
    dt : float
        Sample time, s.
    x0 : array_like, shape (nx,)
        Initial state.
    u : array_like, shape (N,)
        Held input per sample (the carriage velocity command), m/s.
    p, theta : array_like
        Plant and effect parameter vectors.
    n_subs : sequence of int
        Runge-Kutta sub-steps per sample to compare.
    reference : int
        Sub-steps of the solution taken as exact.

    Returns
    -------
    numpy.ndarray, shape (len(n_subs), n_outputs)
        RMS of each output's difference from the reference, in the outputs' units
        (alpha in rad, x in m).
    """
    def out(n):
        return Simulator(model, dt, n_sub=n).run(x0, u, p, theta).outputs

    exact = out(int(reference))
    return np.array([np.sqrt(np.mean((out(n) - exact) ** 2, axis=0)) for n in n_subs])


SymArg = ca.SX | ca.MX | float


def sample_map(model: GreyBoxModel, X: SymArg, u: SymArg, ub: SymArg, k: SymArg,
               p: SymArg, th: SymArg, dt: float, n_sub: int) -> ca.SX | ca.MX:
    """The state one sample interval on (symbolic): ``n_sub`` Runge-Kutta steps with the
    held input ``u`` [m/s], or with a dead time (``th[model.shift_index]`` = (k + f) dt)
    the input ``ub`` of one sample earlier up to the switching instant f dt, ``u`` after
    it.

    Parameters
    ----------
    model : GreyBoxModel
    X : casadi.SX, shape (nx,)
        State at the start of the interval.
    u, ub : casadi.SX or float
        Held input and the one before it [m/s].
    k : casadi.SX or float
        Whole samples of the dead time (``floor(d / dt)``; unused without one).
    p, th : casadi.SX
        Nominal and effect parameters.
    dt : float
        Sample interval [s].
    n_sub : int
        Runge-Kutta sub-steps per part of the interval.

    Returns
    -------
    casadi.SX, shape (nx,)
    """
    if model.shift_index is None:
        return rk4(model.f, X, u, p, th, dt, n_sub)
    # the switching instant within the interval, r = d - k dt in [0, dt): exact, as
    # the rig switches (an input averaged over the interval smooths a fast command
    # and was mistaken for an actuator lag)
    r = th[model.shift_index] - k * dt
    return rk4(model.f, rk4(model.f, X, ub, p, th, r, n_sub), u, p, th, dt - r, n_sub)


#: Samples simulated with a step function on CasADi's virtual machine before it is
#: compiled to machine code (:func:`workbench.model.compile.compiled`, cached on disk):
#: one whole run of a 30 s log at 1 kHz, about what the compile costs, so a fit's many
#: evaluations of a long run use the compiled step while a short test's one-off
#: simulation never waits for gcc (``python benchmarks/bench_ident.py`` times
#: ``diagnose --auto`` with and without compiling). With gcc's ``-O2`` and no ``-march``
#: the compiled step gives the VM's results bit for bit (tests/test_ident.py), so where
#: the switch falls changes no number.
JIT_AFTER_SAMPLES = 30_000


class _Step:
    """A step function on CasADi's VM, and its compiled twin once the work pays for it."""

    def __init__(self, vm: ca.Function):
        self.vm = vm
        self.fast: ca.Function | None = None
        self.samples = 0
        self._lock = threading.Lock()

    def function(self, n: int) -> ca.Function:
        """The function to simulate ``n`` more samples with."""
        if self.fast is not None:
            return self.fast
        with self._lock:
            if self.fast is None:
                self.samples += int(n)
                if self.samples >= JIT_AFTER_SAMPLES:
                    # compiled() returns the VM function itself when there is no compiler
                    # or WORKBENCH_JIT=0
                    self.fast = compiled(self.vm)
        return self.fast if self.fast is not None else self.vm


@lru_cache(maxsize=256)
def _step_function(model: GreyBoxModel, dt: float, n_sub: int,
                   free: tuple[tuple[str, int], ...]) -> _Step:
    return _Step(_step_vm(model, dt, n_sub, free))


def _step_vm(model: GreyBoxModel, dt: float, n_sub: int,
             free: tuple[tuple[str, int], ...]) -> ca.Function:
    nx = model.nx
    n_p = model.f.size1_in(2)
    nth = model.f.size1_in(3)
    nz = len(free)
    xa = ca.SX.sym("xa", nx * (1 + nz))
    w = ca.SX.sym("w", 4 + nx)
    p = ca.SX.sym("p", n_p)
    th = ca.SX.sym("th", nth)
    X = xa[:nx]
    S = ca.reshape(xa[nx:], nx, nz) if nz else ca.SX(nx, 0)
    uk, ubk, kk, rk, Xh = w[0], w[1], w[2], w[3], w[4:]
    Xin = X + rk * (Xh - X)
    E = np.zeros((n_p + nth, nz))
    # ("xr", i): the state i at every restart (its sensitivity restarts at the unit
    # vector, so a predictor can estimate each window's initial state)
    Er = np.zeros((nx, nz))
    for j, (kind, i) in enumerate(free):
        if kind == "p":
            E[i, j] = 1.0
        elif kind == "theta":
            E[n_p + i, j] = 1.0
        elif kind == "xr":
            Er[i, j] = 1.0
        elif kind != "x0":
            raise OptionError(f"unknown free quantity {kind!r}")
    Sin = (1 - rk) * S + (rk * ca.DM(Er) if nz and Er.any() else 0)
    # the sample map and its Jacobians on purely symbolic arguments, then applied to Xin
    Xs = ca.SX.sym("Xs", nx)
    us = ca.SX.sym("us")
    ubs = ca.SX.sym("ubs")
    ks = ca.SX.sym("ks")
    ys = model.h(Xs, p, th)
    Xn = sample_map(model, Xs, us, ubs, ks, p, th, dt, n_sub)
    q = ca.vertcat(p, th)
    inner_out = [ys, Xn]
    if nz:
        inner_out += [ca.jacobian(ys, Xs), ca.jacobian(ys, q), ca.jacobian(Xn, Xs),
                      ca.jacobian(Xn, q)]
    inner = ca.Function("sample_map", [Xs, us, ubs, ks, p, th], inner_out)
    res = inner(Xin, uk, ubk, kk, p, th)
    y, Xnext = res[0], res[1]
    outs = [Xin, y]
    if nz:
        Hx, Hq, Fx, Fq = res[2:]
        Em = ca.DM(E)
        dy = ca.mtimes(Hx, Sin) + ca.mtimes(Hq, Em)
        Sn = ca.mtimes(Fx, Sin) + ca.mtimes(Fq, Em)
        outs.append(ca.vec(dy))
        xa_next = ca.vertcat(Xnext, ca.vec(Sn))
    else:
        xa_next = Xnext
    return ca.Function("step", [xa, w, p, th], [xa_next, ca.vertcat(*outs)])


def map_columns(f: ca.Function, n: int, *args: np.ndarray) -> list[np.ndarray]:
    """Evaluate ``f`` on ``n`` columns, :data:`CHUNK` at a time.

    Parameters
    ----------
    f : casadi.Function
    n : int
        Number of columns.
    *args : numpy.ndarray
        Inputs of ``f``; an input with ``n`` columns is sliced, any other is passed
        to every column as it is.

    Returns
    -------
    list of numpy.ndarray
        Every output of ``f``, shape (size, n). (``f.map(n)`` over a whole 600,000-sample
        run takes 4 s and 220 MB to build.)
    """
    outs = []
    for i0 in range(0, n, CHUNK):
        i1 = min(n, i0 + CHUNK)
        sl = [a[:, i0:i1] if np.ndim(a) == 2 and np.shape(a)[1] == n else a for a in args]
        res = _map_function(f, i1 - i0)(*sl)
        res = res if isinstance(res, (list, tuple)) else [res]
        outs.append([np.asarray(r) for r in res])
    return [np.concatenate([o[k] for o in outs], axis=1) for k in range(len(outs[0]))]


@lru_cache(maxsize=32)
def _map_function(f: ca.Function, n: int) -> ca.Function:
    return f.map(n)


def delayed_pair(u: np.ndarray, dt: float, d: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two held commands that a dead time ``d`` [s] puts in each sample interval.

    With ``d = (k + f) dt``, ``0 <= f < 1``, the input over interval ``j`` is
    ``u[j - k - 1]`` for its first ``f dt`` and ``u[j - k]`` for the rest. Before the
    record starts the first sample is held.

    Returns
    -------
    u_late, u_early : numpy.ndarray, shape (N,)
        ``u[j - k]`` and ``u[j - k - 1]`` [m/s].
    k : numpy.ndarray, shape (N,)
        The whole samples of the delay (the same ``k`` in every entry).

    Raises
    ------
    ParameterError
        ``d`` is negative or not finite.
    """
    if not (np.isfinite(d) and d >= 0):
        raise ParameterError(f"dead time d = {d!r} s; expected a finite value >= 0")
    u = np.asarray(u, dtype=float)
    k = int(np.floor(d / dt))
    pad = np.concatenate([np.full(k + 1, u[0]), u])
    return pad[1:1 + u.size], pad[:u.size], np.full(u.size, float(k))


def shifted_input(u: np.ndarray, dt: float, d: float) -> np.ndarray:
    """Input delayed by ``d`` [s], averaged over each sample interval.

    The input is held over each sample interval; the delayed signal averaged over an
    interval is ``(1 - f) u[k - n] + f u[k - n - 1]`` with ``d = (n + f) dt``. Before
    the record starts the first sample is held. The equation-error residuals use it (one
    input value per sample); the simulator switches the held input at the delayed instant
    instead (:func:`delayed_pair`).

    Parameters
    ----------
    u : numpy.ndarray, shape (N,)
        Held input samples.
    dt : float
        Sample interval [s].
    d : float
        Dead time [s]; ``d <= 0`` returns the input unchanged.

    Returns
    -------
    numpy.ndarray, shape (N,)
    """
    u = np.asarray(u, dtype=float)
    if d <= 0:
        return u.copy()
    s = d / dt
    n = int(np.floor(s))
    f = s - n
    pad = np.concatenate([np.full(n + 1, u[0]), u])
    return (1 - f) * pad[1:1 + u.size] + f * pad[:u.size]     # u[k - n], u[k - n - 1]


def savgol_window(n: int, dt: float, window_s: float = 0.02) -> int:
    """Samples of the Savitzky-Golay window of :func:`derivatives`: about ``window_s``
    [s] at sample interval ``dt`` [s], odd, at least 7, within a run of ``n`` samples."""
    w = max(7, int(round(window_s / dt)) | 1)
    return min(w, n - (1 - n % 2))


def derivatives(y: np.ndarray, dt: float, window_s: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed signal and its first two derivatives (Savitzky-Golay, cubic).

    Parameters
    ----------
    y : numpy.ndarray, shape (N,)
    dt : float
        Sample interval [s].
    window_s : float
        Window length [s] (at least 7 samples).
    """
    n = y.size
    w = savgol_window(n, dt, window_s)
    if w < 5:
        return y.copy(), np.gradient(y, dt), np.gradient(np.gradient(y, dt), dt)
    return (savgol(y, w, 3, deriv=0), savgol(y, w, 3, deriv=1, delta=dt),
            savgol(y, w, 3, deriv=2, delta=dt))


def state_estimate(meas: Measurement, model: GreyBoxModel,
                   window_s: float = 0.02) -> np.ndarray:
    """States ``[alpha, alpha_dot, x, x_dot, 0...]`` estimated from the measurements.

    Returns
    -------
    numpy.ndarray, shape (N, nx)
    """
    a, ad, _ = derivatives(meas.alpha, meas.dt, window_s)
    x, xd, xdd = derivatives(meas.x, meas.dt, window_s)
    X = np.zeros((meas.n, model.nx))
    X[:, 0], X[:, 1], X[:, 2], X[:, 3] = a, ad, x, xd
    # an effect's own states start from the data derivative it names
    # (Effect.state_estimates: "xdd", the carriage acceleration)
    guess = {"xdd": xdd}
    for j, nm in enumerate(model.state_names[4:], start=4):
        en, _, k = nm.rpartition(".z")
        own = model.library.get(en).state_estimates
        if int(k) < len(own):
            X[:, j] = guess[own[int(k)]]
    return X


# -- synthetic truth runs --------------------------------------------------------------------
def multisine(duration: float, dt: float, amplitude: float = 0.3, f_min: float = 0.2,
              f_max: float = 4.0, n_freq: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A random-phase multisine velocity command (zero mean, so the carriage stays near
    its start), amplitude scaled to ``amplitude`` [m/s] peak.

    Returns
    -------
    t, u : numpy.ndarray, shape (N,)
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / dt))) * dt
    f = np.geomspace(f_min, f_max, n_freq)
    ph = rng.uniform(0, 2 * np.pi, n_freq)
    u = np.sum(np.sin(2 * np.pi * f[None, :] * t[:, None] + ph[None, :]) / np.sqrt(f)[None, :],
               axis=1)
    # fade in and out over 0.5 s so the run starts and ends at rest
    ramp = np.clip(np.minimum(t, t[-1] - t) / 0.5, 0, 1)
    u = u * ramp
    return t, amplitude * u / np.max(np.abs(u))


def prbs(duration: float, dt: float, amplitude: float = 0.3, hold: float = 0.15,
         seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A pseudo-random binary velocity command (+-``amplitude`` [m/s], switching at
    multiples of ``hold`` [s]), drift-free: every random level is followed by its
    negative for the same ``hold``, so the commanded displacement returns to zero every
    ``2 hold`` and stays within ``amplitude * hold`` [m] of the start.

    Returns
    -------
    t, u : numpy.ndarray, shape (N,)
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / dt))) * dt
    n_hold = max(1, int(round(hold / dt)))
    first = rng.choice([-1.0, 1.0], size=t.size // (2 * n_hold) + 1)
    # (level, -level) pairs: the integral of each pair is zero (no drift of the carriage)
    levels = np.column_stack([first, -first]).ravel()
    u = np.repeat(levels, n_hold)[:t.size] * amplitude
    return t, u


def synthetic_run(params: Parameters, t: np.ndarray, u: np.ndarray, x0: ArrayLike,
                  seed: int = 0,
                  noise_alpha: float = 5e-5, noise_x: float = 1e-5,
                  quant_alpha: float = 1.57e-4, quant_x: float = 1e-5,
                  n_sub: int | None = None,
                  source: str = "synthetic") -> Measurement:
    """Simulate the "truth" plant of ``params`` (all its effects) and measure it.

    The truth uses ``n_sub`` Runge-Kutta sub-steps per sample (None: four times the
    fits', ``4 * model.substeps(dt)``), then adds white noise and quantises like an
    encoder.

    Returns
    -------
    Measurement
    """
    model = pendulum_model(list(params.effects), params.library)
    dt = float(t[1] - t[0])
    sim = Simulator(model, dt, n_sub=4 * model.substeps(dt) if n_sub is None else n_sub)
    x0 = np.concatenate([np.asarray(x0, float), np.zeros(model.nx - 4)])
    res = sim.run(x0, u, params.vector(), np.array(effect_vector(params)))
    rng = np.random.default_rng(seed)
    al = res.outputs[:, 0] + noise_alpha * rng.standard_normal(t.size)
    xx = res.outputs[:, 1] + noise_x * rng.standard_normal(t.size)
    if quant_alpha > 0:
        al = quant_alpha * np.round(al / quant_alpha)
    if quant_x > 0:
        xx = quant_x * np.round(xx / quant_x)
    notes = [f"synthetic run: effects {sorted(params.effects)}, seed {seed}, noise "
             f"{noise_alpha:g} rad / {noise_x:g} m, quantisation {quant_alpha:g} rad / "
             f"{quant_x:g} m"]
    return from_arrays(t, u, xx, al, source=source, notes=notes)


def magnitude_effects(library: EffectLibrary = DEFAULT_LIBRARY) -> list[str]:
    """The effects of ``library`` that have test magnitudes (``Effect.magnitudes``), in
    the library's order: those the hidden-effect tests and the calibration can hide."""
    return [e.name for e in library.effects() if e.magnitudes is not None]


def hidden_case(hidden: Sequence[str], magnitude: int | None = 0, duration: float = 10.0,
                dt: float = 2e-3, seed: int = 0, params: Parameters | None = None,
                u_kind: str = "multisine") -> tuple[Measurement, Parameters, Parameters]:
    """A hanging-pendulum run with effects hidden from the model.

    Parameters
    ----------
    hidden : sequence of str
        Effects in the truth but not in the returned model (effects of the set's library
        with test magnitudes, :attr:`~workbench.model.effects.Effect.magnitudes`: made
        for the default rig under the multisine here, |u| <= 0.3 m/s). The default set's friction
        effects (``joint_viscous``, ``joint_coulomb``) are hidden by removing them from
        the model; any other effect is added to the truth.
    magnitude : int
        0 (clear) or 1 (subtle) of the effects' ``magnitudes``; ``None`` for the
        defaults of the default set.
    duration, dt : float
        Length and sample interval of the run [s].
    seed : int
        Seed of the input phases and of the measurement noise.
    params : Parameters, optional
        The truth's starting set (default :meth:`Parameters.default`).
    u_kind : str
        ``"multisine"`` or ``"prbs"``.

    Returns
    -------
    meas : Measurement
    model : Parameters
        The model handed to the loop (the hidden effects left out).
    truth : Parameters

    Raises
    ------
    ParameterError
        An effect without hidden-case magnitudes, or one named twice.
    OptionError
        ``magnitude`` not 0, 1 or None; ``u_kind`` unknown.
    InputTypeError
        ``hidden`` is a single string instead of a sequence.
    """
    if isinstance(hidden, str):
        raise InputTypeError(f"hidden = {hidden!r}; expected a sequence of effect names, "
                             f"e.g. [{hidden!r}]")
    hidden = list(hidden)
    if magnitude is not None and (isinstance(magnitude, bool) or magnitude not in (0, 1)):
        raise OptionError(f"magnitude = {magnitude!r}; expected 0 (clear), 1 (subtle) or "
                          f"None (the default set's values)")
    base = Parameters.default() if params is None else params
    lib = base.library
    for e in hidden:
        if e not in lib or lib.get(e).magnitudes is None:
            raise ParameterError(f"hidden effect {e!r} has no hidden-case magnitudes; "
                                 f"expected one of {magnitude_effects(lib)}")
    if len(set(hidden)) != len(hidden):
        raise ParameterError(f"hidden = {hidden}; each effect may be hidden only once")
    truth = base.copy()
    model = base.copy()
    for e in hidden:
        vals = lib.get(e).test_values(magnitude) if magnitude is not None else None
        truth.set_effect(e, vals)
        model = model.without_effect(e)
    if u_kind == "multisine":
        t, u = multisine(duration, dt, seed=seed)
    elif u_kind == "prbs":
        t, u = prbs(duration, dt, seed=seed)
    else:
        raise OptionError(f"u_kind = {u_kind!r}; expected 'multisine' or 'prbs'")
    meas = synthetic_run(truth, t, u, [np.pi - 0.2, 0.0, 0.0, 0.0], seed=seed,
                         source=f"synthetic (hidden: {', '.join(hidden) or 'none'})")
    return meas, model, truth


__all__ = ["CHUNK", "ModelResponse", "Simulator", "derivatives", "savgol_window", "free_key",
           "delayed_pair", "hidden_case", "magnitude_effects", "map_columns", "multisine", "prbs",
           "sample_map", "shifted_input",
           "state_estimate", "synthetic_run"]
