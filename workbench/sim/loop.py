"""The closed loop as one CasADi step function, run with ``mapaccum`` in compiled chunks.

One sample k of the digital loop (sample time Ts, zero-order hold):

1. measure alpha_m, x_m from the true state with noise (input ``w``) and quantisation;
2. wrap the angle into [-pi, pi) (the same 2 pi shift for alpha_m and alpha_hat, which
   leaves the observer unchanged), schedule the gains on alpha_m clipped to alpha_clip;
3. pick the disturbance source by ``mode`` (:data:`~workbench.sim.controller.MODES`) and
   differentiate it with the low-pass filter;
4. phase 0 (swing-up): u from :func:`~workbench.design.swingup.swingup_rail`; it hands
   over to phase 1 (tracking) for good at the first sample with |alpha_m| < band and
   |E_tilde| < E_tol E_up. At the hand-over the reference is offset to the current
   output and returns to the planned y_d with the septic smoothstep over return_time,
   so the feedforward does not jump, and the command is blended from the swing-up
   law to the tracking law with the smoothstep over blend_time (bumpless transfer);
5. saturate u at +-u_max, advance the plant (RK4 sub-steps, the truth) and the observer
   (exact zero-order-hold step over the sample, :mod:`workbench.sim.observer`) with the
   held u.

The same function object serves every compensation mode and both phases: ``mode`` and
the initial phase are inputs. :class:`ClosedLoop` chains it over chunks of samples (an
unrolled chain by default, or CasADi's ``mapaccum``), compiles the chunk to C once
(:func:`~workbench.model.compile.compiled`) and checks each chunk for divergence, stopping
at the first bad sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any
from collections.abc import Iterable

import casadi as ca
import numpy as np

from workbench.design.derive import functions
from workbench.design.swingup import SWINGUP_SETTINGS, swingup_rail
from workbench.errors import DomainError, InputTypeError, OptionError
from workbench.gp.export import DEFAULT_LOOP_FORM, loop_compensation
from workbench.model import symbolic
from workbench.model.compile import compiled
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import PARAM_NAMES
from workbench.model.plant import plant
from workbench.sim.controller import MODES, derivative_filter, select, tracking_law, wrap_angle
from workbench.sim.observer import observer_step
from workbench.sim.planner import smoothstep
from workbench.sim.rig import DELAY_CAPACITY, plant_step, quantise, rig_state_names
from workbench.status import RunStatus
from workbench.validate import check_count, is_real
from workbench.protocol import ResultProtocol, dict_text

if TYPE_CHECKING:      # annotations only
    from workbench.model.params import Parameters

class Layout(tuple):
    """The names of a vector's entries in order, with named slices.

    A tuple of str (``len``, ``index``, iteration and slicing as for any tuple) that
    also gives the slice of a run of named entries (:meth:`span`), so code indexes the
    loop's vectors by name, never by a bare number.
    """

    __slots__ = ()

    def span(self, first: str, last: str) -> slice:
        """The slice from entry ``first`` through entry ``last`` (both included).

        Parameters
        ----------
        first, last : str
            Names of the first and the last entry.

        Returns
        -------
        slice
        """
        return slice(self.index(first), self.index(last) + 1)


#: Carried state of the loop (the mapaccum accumulator). The truth plant's own states
#: (effect states, the dead-time buffer; :func:`loop_state_names`) follow these 14.
STATE_LAYOUT: Layout = Layout((
    "alpha", "alpha_dot", "x", "x_dot",                                     # truth
    "alpha_hat", "alpha_dot_hat", "x_hat", "x_dot_hat", "tau_hat",          # observer
    "z_filter", "phase", "t", "t_switch", "y_offset"))
#: Per-sample inputs (the rows of the exogenous-input matrix W).
INPUT_LAYOUT: Layout = Layout(("noise_alpha", "noise_x", "y_d", "y_d1", "y_d2", "y_d3"))
#: Per-sample record (values at the sample instant t_k, before the update).
RECORD_LAYOUT: Layout = Layout(STATE_LAYOUT[:STATE_LAYOUT.index("tau_hat") + 1] + (
    "u", "u_unsat", "y", "y_ref", "tau_true", "tau_gp", "tau_used", "dtau_used",
    "u_fb", "u_ff", "u_dc", "alpha_m", "x_m", "E_tilde_rel", "phase", "v_E", "v_rail",
    "v_kick", "switch"))
#: Loop settings vector (constant over a run).
SETTINGS_LAYOUT: Layout = Layout((
    "Ts", "Tf", "u_max", "band", "E_tol", "return_time", "blend_time", "mode", "quant_alpha",
    "quant_x", "alpha_clip") + SWINGUP_SETTINGS)
#: Design parameter vector ``p`` of the controller and the observer (the loop's ``p``,
#: :meth:`~workbench.model.params.Parameters.vector`).
PARAM_LAYOUT: Layout = Layout(PARAM_NAMES)

#: The truth's [alpha, alpha_dot, x, x_dot] in the loop state (and in the record).
S_TRUTH: slice = STATE_LAYOUT.span("alpha", "x_dot")
#: The observer's [alpha, alpha_dot, x, x_dot, tau_R] in the loop state (and the record).
S_OBSERVER: slice = STATE_LAYOUT.span("alpha_hat", "tau_hat")
#: The measurement-noise rows [alpha, x] of W.
W_NOISE: slice = INPUT_LAYOUT.span("noise_alpha", "noise_x")
#: The rows of W with the planned output y_d and its first three derivatives.
W_REFERENCE: slice = INPUT_LAYOUT.span("y_d", "y_d3")
#: The truth's nominal parameters in ``theta`` (:func:`~workbench.sim.rig.plant_vector`);
#: its effect parameters follow (:data:`THETA_EFFECTS`).
THETA_NOMINAL: slice = slice(0, len(PARAM_LAYOUT))
#: The truth's effect parameters in ``theta``.
THETA_EFFECTS: slice = slice(len(PARAM_LAYOUT), None)

#: Scheduling angle limit: the gains divide by cos(alpha).
ALPHA_CLIP = 1.5

#: Loop settings that are not rig parameters (override per run by keyword):
#: return_time [s], the smooth return of the reference from the hand-over output to the
#: planned y_d (slow against 1/|s_R| so the feedforward stays small); blend_time [s], the
#: bumpless blend from the swing-up to the tracking command (0.1 s spreads the
#: 0.6 m/s difference of the default hand-over over 100 samples).
LOOP_DEFAULTS = {"return_time": 3.0, "blend_time": 0.1}


def loop_state_names(effect_names: Iterable[str], delay_capacity: int = DELAY_CAPACITY,
                     library: EffectLibrary = DEFAULT_LIBRARY) -> tuple[str, ...]:
    """Names of the loop state: :data:`STATE_LAYOUT`, then the truth plant's extra states
    (``truth.<name>``, :func:`workbench.sim.rig.rig_state_names` beyond the first 4)."""
    extra = rig_state_names(effect_names, delay_capacity, library)[4:]
    return STATE_LAYOUT + tuple(f"truth.{n}" for n in extra)


def step_function(effect_names: tuple[str, ...], gp_form: tuple[str, int] = DEFAULT_LOOP_FORM,
                  n_sub: int = 2, delay_capacity: int = DELAY_CAPACITY,
                  library: EffectLibrary = DEFAULT_LIBRARY) -> ca.Function:
    """``loop_step(s, w, p, theta, q, gp) -> (s_next, r)``: one sample of the closed loop.

    Parameters
    ----------
    effect_names : tuple of str
        Effects of the truth plant.
    gp_form : (str, int)
        Parametric form of the GP input (:func:`workbench.gp.export.loop_function`):
        ``("cheb", K)`` (default) or ``("kernel", n)``.
    n_sub : int
        RK4 sub-steps of the plant per sample.
    delay_capacity : int
        Past commands the rig keeps for a dead time (:func:`workbench.sim.rig.plant_step`).
    library : EffectLibrary
        Where the truth's effects are looked up.

    Notes
    -----
    Shapes: s :func:`loop_state_names` (14 plus the truth's extra states), w (6,)
    :data:`INPUT_LAYOUT`, p (7,) :data:`PARAM_LAYOUT` the design parameters of the
    controller and the observer, theta the truth plant's ``[p_true, effect parameters]``
    (:data:`THETA_NOMINAL`, :data:`THETA_EFFECTS`; :func:`workbench.sim.rig.plant_vector`),
    q :data:`SETTINGS_LAYOUT`, gp (size of the form); r :data:`RECORD_LAYOUT`. The
    named slices :data:`S_TRUTH`, :data:`S_OBSERVER`, :data:`W_NOISE` and
    :data:`W_REFERENCE` pick the parts of s, r and w; :mod:`workbench.sim.setup` fills
    them. The plant is the truth (every effect); the controller and the observer use the
    nominal model (5) with ``p``.

    Raises
    ------
    OptionError
        ``n_sub`` is not an integer >= 1.
    """
    return _step_function(tuple(effect_names), tuple(gp_form), check_count(n_sub, "n_sub"),
                          check_count(delay_capacity, "delay_capacity"), library)


@lru_cache(maxsize=None)
def _step_function(effect_names, gp_form, n_sub, delay_capacity, library) -> ca.Function:
    f = functions()
    pl = plant(effect_names, library)
    n_s = len(loop_state_names(effect_names, delay_capacity, library))
    s = ca.SX.sym("s", n_s)
    w = ca.SX.sym("w", len(INPUT_LAYOUT))
    p = ca.SX.sym("p", len(PARAM_LAYOUT))
    theta = ca.SX.sym("theta", len(PARAM_LAYOUT) + pl.n_theta)
    p_true, th_true = theta[THETA_NOMINAL], theta[THETA_EFFECTS]
    q = ca.SX.sym("q", len(SETTINGS_LAYOUT))
    gp_fn = loop_compensation(tuple(gp_form))
    gp = ca.SX.sym("gp", gp_fn.size1_in(2))
    Q = {n: q[i] for i, n in enumerate(SETTINGS_LAYOUT)}
    S = {n: s[i] for i, n in enumerate(STATE_LAYOUT)}
    Wn = {n: w[i] for i, n in enumerate(INPUT_LAYOUT)}

    X = s[S_TRUTH]
    X_rig = ca.vertcat(X, s[len(STATE_LAYOUT):])     # truth state incl. its extra states
    xh = s[S_OBSERVER]
    t = S["t"]
    phase = S["phase"]
    # 1. measurement (the truth's sensors, then noise and quantisation)
    y_sens = pl.h(X_rig[:pl.nx], p_true, th_true)
    alpha_m = quantise(y_sens[0] + Wn["noise_alpha"], Q["quant_alpha"])
    x_m = quantise(y_sens[1] + Wn["noise_x"], Q["quant_x"])
    # 2. wrapping and schedule
    shift = alpha_m - wrap_angle(alpha_m)
    al_w = alpha_m - shift
    xh_w = ca.vertcat(xh[0] - shift, xh[1], xh[2], xh[3])
    al_s = ca.fmin(ca.fmax(al_w, -Q["alpha_clip"]), Q["alpha_clip"])
    # 3. disturbance sources and the filtered derivative
    tau_true = pl.tau_R(X_rig[:pl.nx], p_true, th_true)
    tau_gp = gp_fn(xh[1], xh[4], gp)     # may blend toward tau_hat
    tau = select(Q["mode"], [0, xh[4], tau_gp, tau_true])
    dtau, z_next = derivative_filter(tau, S["z_filter"], Q["Ts"], Q["Tf"])
    # 4. hand-over test (energy from the estimates) and the two laws
    E, E_tilde = f.energy(xh_w[0:4], p)
    E_up = f.E_up(p)
    E_rel = E_tilde / E_up
    go = ca.logic_and(ca.fabs(al_w) < Q["band"], ca.fabs(E_rel) < Q["E_tol"])
    switch = ca.logic_and(phase < 0.5, go)
    phase_n = ca.if_else(ca.logic_or(phase > 0.5, go), 1, 0)
    y_m = symbolic.output()(ca.vertcat(al_w, 0, x_m, 0), p)
    y_off = ca.if_else(switch, y_m - Wn["y_d"], S["y_offset"])
    t_sw = ca.if_else(switch, t, S["t_switch"])
    tau_r = ca.fmin(ca.fmax((t - t_sw) / Q["return_time"], 0), 1)
    sig = smoothstep(tau_r)
    ref = ca.vertcat(Wn["y_d"] + y_off * (1 - sig[0]),
                     Wn["y_d1"] - y_off * sig[1] / Q["return_time"],
                     Wn["y_d2"] - y_off * sig[2] / Q["return_time"] ** 2,
                     Wn["y_d3"] - y_off * sig[3] / Q["return_time"] ** 3)
    u_tr, u_fb, u_ff, u_dc = tracking_law()(xh_w[0:4], al_s, ref, tau, dtau, p)
    sw_q = ca.vertcat(*[Q[n] for n in SWINGUP_SETTINGS])
    _v, u_sw, v_E, v_rail, v_kick = swingup_rail()(xh_w[0:4], t, p, sw_q)
    # bumpless hand-over: blend from the swing-up to the tracking command over blend_time
    beta = smoothstep(ca.fmin(ca.fmax((t - t_sw) / ca.fmax(Q["blend_time"], Q["Ts"]), 0), 1))[0]
    u_un = ca.if_else(phase_n > 0.5, u_sw + beta * (u_tr - u_sw), u_sw)
    u = ca.fmin(ca.fmax(u_un, -Q["u_max"]), Q["u_max"])
    # 5. plant (truth) and observer over the sample, u held
    X_n = plant_step(effect_names, n_sub, delay_capacity, library)(X_rig, u, Q["Ts"], p_true, th_true)
    xh_n = observer_step()(xh, u, alpha_m, x_m, Q["Ts"], p)
    n_truth = len(STATE_LAYOUT[S_TRUTH])     # the rig's state starts with the same four
    nxt = {"z_filter": z_next, "phase": phase_n, "t": t + Q["Ts"], "t_switch": t_sw,
           "y_offset": y_off}
    s_next = ca.vertcat(X_n[:n_truth], xh_n,
                        *[nxt[n] for n in STATE_LAYOUT[S_OBSERVER.stop:]], X_n[n_truth:])
    y_true = symbolic.output()(X, p_true)
    rec = ca.vertcat(X, xh, u, u_un, y_true, ref[0], tau_true, tau_gp, tau, dtau,
                     u_fb, u_ff, u_dc, alpha_m, x_m, E_rel, phase_n, v_E, v_rail, v_kick,
                     switch)
    return ca.Function("loop_step", [s, w, p, theta, q, gp], [s_next, rec],
                       ["s", "w", "p", "theta", "q", "gp"], ["s_next", "r"])


#: How a chunk of samples is built: "unroll" (the chunk as one generated C function that
#: calls the step ``chunk`` times with the constant inputs passed by reference) or
#: "mapaccum" (CasADi's mapaccum; it repeats the constant inputs, among them the
#: 388-entry GP vector, for every sample, which costs memory traffic; kept for comparison).
CHUNK_METHODS: tuple[str, ...] = ("unroll", "mapaccum")


def chunk_function(effect_names: tuple[str, ...], gp_form: tuple[str, int], n_sub: int, chunk: int,
                   compile_: bool = True, method: str = "unroll",
                   delay_capacity: int = DELAY_CAPACITY,
                   library: EffectLibrary = DEFAULT_LIBRARY) -> ca.Function:
    """``loop_chunk(s0, W, p, theta, q, gp) -> (S, R)``: ``chunk`` samples, compiled.

    W is (6, chunk), S (n_s, chunk) the states after each sample (n_s of
    :func:`loop_state_names`), R (n_rec, chunk); the truth's effects are looked up in
    ``library``.

    Raises
    ------
    OptionError
        ``n_sub`` or ``chunk`` is not an integer >= 1, or an unknown ``method``.
    """
    return _chunk_function(tuple(effect_names), tuple(gp_form), check_count(n_sub, "n_sub"),
                           check_count(chunk, "chunk"), bool(compile_), method,
                           check_count(delay_capacity, "delay_capacity"), library)


@lru_cache(maxsize=None)
def _chunk_function(effect_names, gp_form, n_sub, chunk, compile_, method,
                    delay_capacity, library) -> ca.Function:
    step = step_function(effect_names, gp_form, n_sub, delay_capacity, library)
    s0 = ca.MX.sym("s0", step.size1_in(0))
    W = ca.MX.sym("W", step.size1_in(1), chunk)
    ins = [ca.MX.sym(step.name_in(i), step.size1_in(i)) for i in range(2, 6)]
    if method == "mapaccum":
        acc = step.mapaccum("loop_acc", chunk)
        outs = list(acc(s0, W, *[ca.repmat(v, 1, chunk) for v in ins]))
    elif method == "unroll":
        s, S, R = s0, [], []
        for k in range(chunk):
            s, r = step(s, W[:, k], *ins)
            S.append(s)
            R.append(r)
        outs = [ca.horzcat(*S), ca.horzcat(*R)]
    else:
        raise OptionError(f"unknown chunk method {method!r}; expected one of {list(CHUNK_METHODS)}")
    fn = ca.Function(f"loop_chunk_{method}_{chunk}", [s0, W, *ins], outs,
                     ["s0", "W", "p", "theta", "q", "gp"], ["S", "R"])
    return compiled(fn) if compile_ else fn


# ---------------------------------------------------------------- results
@dataclass
class SimResult(ResultProtocol):
    """A closed-loop run.

    Attributes
    ----------
    time : numpy.ndarray, shape (N,)
        Sample instants [s].
    states : numpy.ndarray, shape (N, 4)
        True plant state [alpha, alpha_dot, x, x_dot] at the sample instants.
    inputs : numpy.ndarray, shape (N,)
        Applied (saturated) velocity command u [m/s], held over each sample.
    outputs : numpy.ndarray, shape (N,)
        True controlled output y = x - a sin(alpha) [m].
    reference : numpy.ndarray, shape (N,)
        Desired output in force (planned y_d, plus the hand-over offset) [m].
    estimates : numpy.ndarray, shape (N, 5)
        Observer state [alpha, alpha_dot, x, x_dot, tau_R] (angle not wrapped).
    measurements : numpy.ndarray, shape (N, 2)
        Measured [alpha, x] (noise and quantisation included).
    record : dict of str to numpy.ndarray
        Every recorded signal of :data:`RECORD_LAYOUT` by name, shape (N,).
    phase : numpy.ndarray, shape (N,)
        0 swing-up, 1 tracking (after the sample's hand-over test).
    mode : str
        Compensation source (:data:`~workbench.sim.controller.MODES`).
    status : RunStatus
        ``OK``, ``DIVERGED`` or, for a swing-up that never handed over, ``NO_HANDOVER``.
    message : str
        Human-readable outcome; for a diverged run when and why.
    t_fail : float or None
        Time of the first bad sample [s].
    seed : int or None
        Seed of the measurement noise.
    params_digest : str
        SHA-256 of the parameter set.
    info : dict
        Settings of the run (n_sub, sample time, ...).
    """

    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray
    reference: np.ndarray
    estimates: np.ndarray
    measurements: np.ndarray
    record: dict[str, np.ndarray]
    phase: np.ndarray
    mode: str
    status: RunStatus = RunStatus.OK
    message: str = "completed"
    t_fail: float | None = None
    seed: int | None = None
    params_digest: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the run completed without diverging."""
        return self.status == RunStatus.OK

    @property
    def tracking_error(self) -> np.ndarray:
        """y - y_ref [m], shape (N,)."""
        return self.outputs - self.reference

    def to_dict(self) -> dict[str, Any]:
        """The series and the outcome by name (arrays as they are;
        :func:`workbench.files.to_jsonable` makes them JSON)."""
        return {"time": self.time, "states": self.states, "inputs": self.inputs,
                "outputs": self.outputs, "reference": self.reference,
                "estimates": self.estimates, "measurements": self.measurements,
                "record": dict(self.record), "phase": self.phase, "mode": self.mode,
                "status": self.status, "message": self.message, "t_fail": self.t_fail,
                "seed": self.seed, "params_digest": self.params_digest, "info": dict(self.info)}

    def text(self) -> str:
        """The outcome in one line and the run's settings and numbers (``info``)."""
        t_end = self.time[-1] if len(self.time) else 0.0
        head = (f"{self.mode} run: {self.status}, {len(self.time)} samples to t = "
                f"{t_end:.3f} s; {self.message}")
        return head + ("\n" + dict_text(self.info, 2) if self.info else "")

    def plot(self, ax: Any = None) -> Any:
        """A swing-up: x, alpha and u against time (:func:`workbench.sim.plots.plot_swingup`,
        Fig. 3); a tracking run: y against y_d and the carriage
        (:func:`~workbench.sim.plots.plot_tracking`, Fig. 6).

        Parameters
        ----------
        ax : array of matplotlib Axes (3 for a swing-up, 2 for a tracking run), optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.sim.plots import plot_swingup, plot_tracking

        if "t_switch" in self.info:
            return plot_swingup(self, ax=ax)
        return plot_tracking({self.mode: self}, mode=self.mode, ax=ax)

    def __repr__(self) -> str:  # keep notebooks readable
        return (f"SimResult(mode={self.mode!r}, status={str(self.status)!r}, "
                f"N={len(self.time)}, t_end={self.time[-1] if len(self.time) else 0:.3f} s, "
                f"message={self.message!r})")


def _check_chunk(R: np.ndarray, t0: float, Ts: float, rail_half: float,
                 check_fall: bool) -> tuple[int | None, str]:
    """First bad sample in a chunk's record and the reason, or (None, "")."""
    ri = {n: i for i, n in enumerate(RECORD_LAYOUT)}
    bad_nan = ~np.all(np.isfinite(R), axis=0)
    x = R[ri["x"]]
    alpha = R[ri["alpha"]]
    wrapped = alpha - 2 * math.pi * np.floor(alpha / (2 * math.pi) + 0.5)
    bad_rail = np.abs(x) > rail_half
    bad_fall = (R[ri["phase"]] > 0.5) & (np.abs(wrapped) >= math.pi / 2) if check_fall else \
        np.zeros_like(bad_rail)
    any_bad = bad_nan | bad_rail | bad_fall
    if not any_bad.any():
        return None, ""
    k = int(np.argmax(any_bad))
    t = t0 + k * Ts
    if bad_nan[k]:
        why = "a non-finite value (NaN/inf) appeared in the loop"
    elif bad_rail[k]:
        why = (f"the carriage left the rail: |x| = {abs(x[k]):.4g} m > rail half-length "
               f"{rail_half:.4g} m")
    else:
        why = (f"the pendulum fell in tracking: |alpha| = {abs(wrapped[k]):.4g} rad >= pi/2 "
               "(outside the design domain)")
    return k, f"diverged at t = {t:.3f} s: {why}"


class ClosedLoop:
    """Runner of the closed loop for one truth model and GP size.

    Parameters
    ----------
    effect_names : tuple of str
        Effects of the truth plant.
    gp_form : (str, int)
        Parametric form of the GP input (default the Chebyshev form).
    n_sub : int
        Plant RK4 sub-steps per sample.
    chunk : int
        Samples per compiled chunk (divergence is checked after each chunk).
    compile_ : bool
        Compile the chunk to C (False: CasADi's virtual machine).
    method : {"unroll", "mapaccum"}
        How the chunk is built (:data:`CHUNK_METHODS`).
    delay_capacity : int
        Past commands the rig keeps for a dead time.
    library : EffectLibrary
        Where the truth's effects are looked up.

    Attributes
    ----------
    state_names : tuple of str
        :func:`loop_state_names`; an initial state of only the 14 entries of
        :data:`STATE_LAYOUT` is extended with zeros (the truth's extra states at rest).
    """

    def __init__(self, effect_names, gp_form: tuple[str, int] = DEFAULT_LOOP_FORM, n_sub: int = 2,
                 chunk: int = 250, compile_: bool = True, method: str = "unroll",
                 delay_capacity: int = DELAY_CAPACITY,
                 library: EffectLibrary = DEFAULT_LIBRARY):
        self.effect_names = tuple(effect_names)
        self.library = library
        self.gp_form = (str(gp_form[0]), int(gp_form[1]))
        self.n_sub = check_count(n_sub, "n_sub")
        self.chunk = check_count(chunk, "chunk")
        self.delay_capacity = check_count(delay_capacity, "delay_capacity")
        self.state_names = loop_state_names(self.effect_names, self.delay_capacity, library)
        self.step = step_function(self.effect_names, self.gp_form, self.n_sub,
                                  self.delay_capacity, library)
        self.method = method
        self.fn = chunk_function(self.effect_names, self.gp_form, self.n_sub, self.chunk, compile_,
                                 method, self.delay_capacity, library)

    def initial_state(self, s0) -> np.ndarray:
        """``s0`` extended to the full loop state (the truth's extra states at 0).

        Raises
        ------
        DomainError
            ``s0`` has neither 14 entries nor the full length.
        """
        s0 = np.asarray(s0, dtype=float).reshape(-1)
        n = len(self.state_names)
        if s0.size == n:
            return s0.copy()
        if s0.size != len(STATE_LAYOUT):
            raise DomainError(f"initial loop state has {s0.size} entries; expected "
                              f"{len(STATE_LAYOUT)} or {n} ({self.effect_names})")
        return np.concatenate([s0, np.zeros(n - s0.size)])

    def __repr__(self) -> str:
        return (f"ClosedLoop(effects={self.effect_names}, gp_form={self.gp_form}, "
                f"n_sub={self.n_sub}, chunk={self.chunk}, method={self.method!r})")

    def run(self, s0: np.ndarray, W: np.ndarray, p: np.ndarray, theta: np.ndarray,
            q: np.ndarray, gp: np.ndarray, rail_half: float, check_fall: bool = True,
            stop_on_divergence: bool = True) -> tuple[np.ndarray, np.ndarray, int | None, str]:
        """Run N = W.shape[1] samples.

        The compiled chunk function is called through CasADi's zero-copy buffers, so no
        per-sample Python work and no DM conversion happen.

        Returns
        -------
        S : (14, n) states after each sample; R : (n_rec, n) records; k_fail or None;
        message. ``n`` = N, or the index of the first bad sample + 1 when diverged.
        """
        W = np.asarray(W, dtype=float)
        N = W.shape[1]
        C = self.chunk
        Ts = float(q[SETTINGS_LAYOUT.index("Ts")])
        nchunks = -(-N // C)
        # chunk c occupies the contiguous block [c] (column-major (rows, C) per chunk)
        Wb = np.zeros((nchunks, C, W.shape[0]))
        Wb.reshape(nchunks * C, W.shape[0])[:N] = W.T
        s = self.initial_state(s0)
        Sb = np.zeros((nchunks, C, s.size))
        Rb = np.zeros((nchunks, C, len(RECORD_LAYOUT)))
        consts = [np.ascontiguousarray(v, dtype=float).reshape(-1) for v in (p, theta, q, gp)]
        buf, call = self.fn.buffer()
        buf.set_arg(0, memoryview(s))
        for i, v in enumerate(consts):
            buf.set_arg(2 + i, memoryview(v))
        k_fail, msg, n_done = None, "", N
        for c in range(nchunks):
            buf.set_arg(1, memoryview(Wb[c].reshape(-1)))
            buf.set_res(0, memoryview(Sb[c].reshape(-1)))
            buf.set_res(1, memoryview(Rb[c].reshape(-1)))
            call()
            n_here = min(C, N - c * C)
            k, m = _check_chunk(Rb[c, :n_here].T, c * C * Ts, Ts, rail_half, check_fall)
            if k is not None and stop_on_divergence:
                k_fail, msg, n_done = c * C + k, m, c * C + k + 1
                break
            s[:] = Sb[c, C - 1]
        S = Sb.reshape(nchunks * C, -1)[:n_done].T
        R = Rb.reshape(nchunks * C, -1)[:n_done].T
        return S, R, k_fail, msg


class BatchRunner:
    """Run many closed-loop runs of one loop side by side (CasADi ``map`` over threads).

    All runs share the truth model's effect names, the GP size and the number of samples;
    their parameters, settings, GPs, noise and initial states differ. Each chunk of
    samples is evaluated for all runs at once by ``chunk.map(batch, "thread", n_threads)``.
    A run that diverges is truncated at its first bad sample (its later samples are
    computed but discarded); the batch stops early when every run has diverged.

    Parameters
    ----------
    loop : ClosedLoop
    batch : int
        Runs per mapped call.
    n_threads : int
        Worker threads of the map.
    """

    def __init__(self, loop: ClosedLoop, batch: int = 16, n_threads: int = 2):
        self.loop = loop
        self.batch = int(batch)
        self.n_threads = int(n_threads)
        self.fn = loop.fn.map(self.batch, "thread", self.n_threads)

    def run(self, specs, rail_half, check_fall: bool = True, keep=None):
        """Run every spec.

        Parameters
        ----------
        specs : list of dict
            Keys ``s0`` (14,), ``W`` (6, N_i), ``p``, ``theta`` (the truth's
            :func:`~workbench.sim.rig.plant_vector`), ``q``, ``gp``
            (:meth:`workbench.sim.setup.RunSetup.spec`). Runs of
            different lengths may share a batch (sort by length for efficiency).
        rail_half : float or sequence of float
            Rail half-length per run [m].
        keep : sequence of str, optional
            Record rows to return (default all).

        Returns
        -------
        list of (R_kept, k_fail, message), R_kept of shape (n_keep, n_done).
        """
        keep_idx = [RECORD_LAYOUT.index(k) for k in (keep or RECORD_LAYOUT)]
        out = []
        halfs = np.broadcast_to(np.asarray(rail_half, dtype=float), (len(specs),))
        for b0 in range(0, len(specs), self.batch):
            grp = specs[b0:b0 + self.batch]
            out.extend(self._run_group(grp, halfs[b0:b0 + self.batch], check_fall, keep_idx))
        return out

    def _run_group(self, grp, halfs, check_fall, keep_idx):
        B, C = self.batch, self.loop.chunk
        nr = len(grp)
        lens = [np.asarray(sp["W"]).shape[1] for sp in grp]
        N = max(lens)      # shorter runs are padded; their extra samples are discarded
        Ts = float(grp[0]["q"][SETTINGS_LAYOUT.index("Ts")])
        nchunks = -(-N // C)
        pad = [grp[-1]] * (B - nr)      # unused slots repeat the last run
        allr = list(grp) + pad
        Wb = np.zeros((nchunks, B, C, len(INPUT_LAYOUT)))
        for b, sp in enumerate(allr):
            Wfull = np.zeros((nchunks * C, len(INPUT_LAYOUT)))
            Wsp = np.asarray(sp["W"], dtype=float)
            Wfull[:Wsp.shape[1]] = Wsp.T
            Wb[:, b] = Wfull.reshape(nchunks, C, -1)
        s = np.ascontiguousarray(np.stack([self.loop.initial_state(sp["s0"]) for sp in allr]))
        consts = [np.ascontiguousarray(np.stack([np.asarray(sp[k], float).reshape(-1)
                                                 for sp in allr]))
                  for k in ("p", "theta", "q", "gp")]
        Sc = np.zeros((B, C, s.shape[1]))
        Rb = np.zeros((nchunks, B, C, len(RECORD_LAYOUT)))
        buf, call = self.fn.buffer()
        buf.set_arg(0, memoryview(s.reshape(-1)))
        for i, v in enumerate(consts):
            buf.set_arg(2 + i, memoryview(v.reshape(-1)))
        buf.set_res(0, memoryview(Sc.reshape(-1)))
        fail = [None] * nr
        for c in range(nchunks):
            buf.set_arg(1, memoryview(Wb[c].reshape(-1)))
            buf.set_res(1, memoryview(Rb[c].reshape(-1)))
            call()
            for b in range(nr):
                n_here = min(C, lens[b] - c * C)
                if fail[b] is None and n_here > 0:
                    k, m = _check_chunk(Rb[c, b, :n_here].T, c * C * Ts, Ts, halfs[b], check_fall)
                    if k is not None:
                        fail[b] = (c * C + k, m)
            s[:] = Sc[:, C - 1, :]
            if all(f is not None or lens[b] <= (c + 1) * C for b, f in enumerate(fail)):
                nchunks_done = c + 1
                break
        else:
            nchunks_done = nchunks
        res = []
        for b in range(nr):
            R = Rb[:nchunks_done, b].reshape(nchunks_done * C, -1)
            n_done = lens[b] if fail[b] is None else fail[b][0] + 1
            res.append((R[:n_done, keep_idx].T.copy(), None if fail[b] is None else fail[b][0],
                        "" if fail[b] is None else fail[b][1]))
        return res


#: Range of each loop setting that may be overridden per run: "positive" (> 0),
#: "nonnegative" (>= 0) or (lo, hi) for lo < value < hi. Ts and mode are not overridable:
#: the sample time is the design's (the gains, the observer step and the trajectory use it)
#: and the mode is the ``mode`` argument.
OVERRIDE_RANGES: dict[str, Any] = {
    "Tf": "positive", "u_max": "positive", "band": (0.0, math.pi / 2), "E_tol": "positive",
    "return_time": "positive", "blend_time": "nonnegative", "quant_alpha": "nonnegative",
    "quant_x": "nonnegative", "alpha_clip": (0.0, math.pi / 2), "v_max": "positive",
    "rail_omega": "positive", "rail_zeta": "positive", "kick_accel": "nonnegative",
    "kick_time": "positive", "energy_margin": "nonnegative",
}


def _check_override(key: str, value: Any) -> float:
    if not is_real(value):
        raise InputTypeError(f"loop setting {key} = {value!r} must be a real number, got "
                             f"{type(value).__name__}")
    v = float(value)
    rng = OVERRIDE_RANGES[key]
    if rng == "positive":
        ok, what = np.isfinite(v) and v > 0, "a finite number > 0"
    elif rng == "nonnegative":
        ok, what = np.isfinite(v) and v >= 0, "a finite number >= 0"
    else:
        ok, what = rng[0] < v < rng[1], f"in ({rng[0]:g}, {rng[1]:.6g})"
    if not ok:
        raise DomainError(f"loop setting {key} = {value!r} must be {what}")
    return v


def settings_vector(params: Parameters, mode: str, /, **overrides: float) -> np.ndarray:
    """The loop settings :data:`SETTINGS_LAYOUT` from a parameter set.

    Parameters
    ----------
    params : Parameters
    mode : str
        One of :data:`~workbench.sim.controller.MODES`.
    **overrides
        Values by name (e.g. ``E_tol=0.1``), any of :data:`OVERRIDE_RANGES` within its
        range.

    Raises
    ------
    OptionError
        Unknown mode, unknown setting, or an attempt to override ``Ts`` (set
        ``design.sample_time`` in the parameter set) or ``mode`` (the argument).
    InputTypeError
        A non-numeric override.
    DomainError
        An override outside its range (:data:`OVERRIDE_RANGES`), e.g. ``blend_time=-1``.
    """
    if mode not in MODES:
        raise OptionError(f"unknown compensation mode {mode!r}; expected one of {list(MODES)}")
    d, pl, sm = params.design, params.plant, params.sim
    vals = {
        "Ts": d["sample_time"], "Tf": d["derivative_filter"], "u_max": pl["u_max"],
        "band": d["swingup_band"], "E_tol": d["swingup_energy_tol"],
        "return_time": LOOP_DEFAULTS["return_time"], "blend_time": LOOP_DEFAULTS["blend_time"],
        "mode": float(MODES.index(mode)),
        "quant_alpha": sm["quant_alpha"], "quant_x": sm["quant_x"], "alpha_clip": ALPHA_CLIP,
        "v_max": pl["v_max"], "rail_omega": d["rail_omega"], "rail_zeta": d["rail_zeta"],
        "kick_accel": d["kick_accel"], "kick_time": d["kick_time"],
        "energy_margin": d["swingup_energy_margin"],
    }
    for k, v in overrides.items():
        if k == "Ts":
            raise OptionError(f"loop setting Ts = {v!r} cannot be overridden: the gains, the "
                              "observer and the trajectory use design.sample_time; set it in "
                              "the parameter set")
        if k == "mode":
            raise OptionError(f"loop setting mode = {v!r} cannot be overridden; pass the "
                              "compensation mode as the mode argument")
        if k not in OVERRIDE_RANGES:
            raise OptionError(f"unknown loop setting {k!r}; known: {sorted(OVERRIDE_RANGES)}")
        vals[k] = _check_override(k, v)
    return np.array([vals[n] for n in SETTINGS_LAYOUT], dtype=float)


__all__ = ["BatchRunner", "ClosedLoop", "INPUT_LAYOUT", "Layout", "loop_state_names",
           "OVERRIDE_RANGES", "PARAM_LAYOUT", "RECORD_LAYOUT", "S_OBSERVER", "S_TRUTH",
           "SETTINGS_LAYOUT", "STATE_LAYOUT", "THETA_EFFECTS", "THETA_NOMINAL", "W_NOISE",
           "W_REFERENCE", "SimResult", "chunk_function", "settings_vector", "step_function"]
