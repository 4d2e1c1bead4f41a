"""Closed-loop runs on the simulated rig: the simulator's API.

* :func:`simulate_swingup`: energy-based swing-up from the hanging rest position with
  the observer running, hand-over to the tracking controller, return to the centre.
* :func:`track`: a tracking run with compensation ``"none"``, ``"observer"``, ``"gp"``
  (or ``"oracle"``, the true tau_R, for tests), all through one compiled step function.
* :func:`loop_for`: the cached compiled loop of a truth model; :func:`integration_check`:
  how accurate its integration is.

The paper's experiment built on them (:func:`workbench.studies.experiment.reproduce`,
the ablation) is a study, in :mod:`workbench.studies`.
"""

from __future__ import annotations

import time as _time
import warnings
from functools import lru_cache
from typing import Any
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from workbench.design.derive import functions
from workbench.errors import DomainError, InputTypeError, OptionError
from workbench.gp import ExtrapolationWarning, FrictionGP
from workbench.gp.export import DEFAULT_LOOP_FORM, zero_loop_vector
from workbench.model import symbolic
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import Parameters
from workbench.sim.controller import MODES
from workbench.sim.loop import (
    RECORD_LAYOUT, S_OBSERVER, S_TRUTH, SETTINGS_LAYOUT, STATE_LAYOUT, ClosedLoop, SimResult,
)
from workbench.sim.planner import Trajectory, paper_trajectory
from workbench.sim.rig import step_error
from workbench.sim.setup import RunSetup, swingup_setup, tracking_setup
from workbench.status import RunStatus
from workbench.validate import (  # noqa: F401  (check_seed re-exported: sim.runs)
    check_count, check_params, check_seed, check_type, is_real)

_RI = {n: i for i, n in enumerate(RECORD_LAYOUT)}


# ----------------------------------------------------------------- helpers
def _params(params) -> Parameters:
    return check_params(params, Parameters)


def _mode(compensation: Any) -> str:
    if not isinstance(compensation, str) or compensation not in MODES:
        raise OptionError(f"unknown compensation mode {compensation!r}; expected one of "
                          f"{list(MODES)}")
    return compensation


def loop_for(effect_names: Iterable[str], gp_form: tuple[str, int] = DEFAULT_LOOP_FORM,
             n_sub: int = 2, library: EffectLibrary = DEFAULT_LIBRARY) -> ClosedLoop:
    """The (cached) compiled closed loop for a truth model and GP loop form.

    Every compensation mode of a truth model uses this one object (the mode is an input
    of its step function); with the default Chebyshev form so does every GP. The truth's
    effects are looked up in ``library`` (``truth.library``).
    """
    return _loop_for(tuple(effect_names), (str(gp_form[0]), int(gp_form[1])),
                     check_count(n_sub, "n_sub"), library)


@lru_cache(maxsize=None)
def _loop_for(effect_names, gp_form, n_sub, library) -> ClosedLoop:
    return ClosedLoop(effect_names, gp_form=gp_form, n_sub=n_sub, library=library)


def _gp_data(gp, compensation: str) -> tuple[tuple[str, int], np.ndarray]:
    if gp is None:
        if compensation == "gp":
            raise OptionError("compensation='gp' needs a trained GP: pass gp=train_gp(...)")
        return DEFAULT_LOOP_FORM, zero_loop_vector(DEFAULT_LOOP_FORM)
    if not isinstance(gp, FrictionGP) or not hasattr(gp, "model_"):
        raise InputTypeError(f"gp must be a fitted FrictionGP, got {gp!r}")
    return gp.loop_data()


def _result(params: Parameters, S: np.ndarray, R: np.ndarray, k_fail, msg: str, mode: str,
            seed: int, info: dict) -> SimResult:
    Ts = params.design["sample_time"]
    n = R.shape[1]
    rec = {name: R[i].copy() for i, name in enumerate(RECORD_LAYOUT)}
    status, t_fail = RunStatus.OK, None
    if k_fail is not None:
        status, t_fail = RunStatus.DIVERGED, k_fail * Ts
    res = SimResult(
        time=np.arange(n) * Ts, states=R[S_TRUTH].T.copy(), inputs=rec["u"],
        outputs=rec["y"], reference=rec["y_ref"], estimates=R[S_OBSERVER].T.copy(),
        measurements=np.column_stack([rec["alpha_m"], rec["x_m"]]), record=rec,
        phase=rec["phase"], mode=mode, status=status, message=msg or "completed",
        t_fail=t_fail, seed=seed, params_digest=params.digest(), info=info)
    res.info["final_loop_state"] = dict(zip(STATE_LAYOUT, S[:, -1].tolist())) if S.size else {}
    return res


def _run(params: Parameters, loop: ClosedLoop, setup: RunSetup, check_fall: bool = True):
    """Run a set-up on ``loop``; the record, the outcome and the loop settings by name."""
    su = setup
    S, R, k, msg = loop.run(su.s0, su.W, su.p, su.theta, su.q, su.gp,
                            params.plant["rail_length"] / 2, check_fall)
    return S, R, k, msg, dict(zip(SETTINGS_LAYOUT, su.q.tolist()))


# --------------------------------------------------------------- swing-up
def swingup_samples(duration: Any, Ts: float) -> int:
    """Samples of a run of ``duration`` [s] at sample time ``Ts`` [s]: round(duration / Ts).

    Raises
    ------
    InputTypeError
        ``duration`` is not a real number.
    DomainError
        Fewer than 2 samples (the hand-over and energy statistics need at least two).
    """
    if not is_real(duration):
        raise InputTypeError(f"duration = {duration!r} must be a real number [s], got "
                             f"{type(duration).__name__}")
    if not (np.isfinite(duration) and duration > 0):
        raise DomainError(f"duration = {duration!r} s must be positive")
    n = int(round(float(duration) / Ts))
    if n < 2:
        raise DomainError(f"duration = {duration!r} s gives {n} sample(s) at the sample time "
                          f"{Ts:g} s; at least 2 samples (duration >= {1.5 * Ts:g} s) are needed")
    return n


def simulate_swingup(params: Parameters | None = None, seed: int = 0, duration: float = 12.0,
                     compensation: str = "observer", gp: FrictionGP | None = None, n_sub: int = 2,
                     truth: Parameters | None = None, **settings: float) -> SimResult:
    """Energy-based swing-up from alpha(0) = -pi, alpha_dot(0) = 0, then hand-over.

    The swing-up law is :func:`workbench.design.swingup.swingup_rail` (derived energy
    law aimed at E_up (1 + energy_margin), rail keeping, kick); the observer runs from
    t = 0. At the hand-over the tracking controller takes over (blended over
    blend_time) and brings the end mass back to y = 0 over return_time.

    Parameters
    ----------
    params : Parameters, optional
        Default set when omitted.
    seed : int
        Seed of the measurement noise.
    duration : float
        Simulated time [s]; at least 2 samples (DomainError otherwise).
    compensation : str
        Disturbance compensation used after the hand-over (``"observer"`` as in the
        paper's learning phase; ``"none"``, ``"gp"``).
    gp : FrictionGP, optional
        Needed for ``compensation="gp"``.
    n_sub : int
        Plant RK4 sub-steps per sample, an integer >= 1 (OptionError otherwise).
    truth : Parameters, optional
        The simulated rig's plant (parameters and every effect) when it differs from the
        design model ``params`` the controller and observer use (default: ``params``).
    **settings
        Loop settings by name (:data:`~workbench.sim.loop.OVERRIDE_RANGES`), e.g.
        ``energy_margin=0.1``, ``rail_omega=0.8``, ``kick_accel=3.0``.

    Returns
    -------
    SimResult
        ``status`` is ``RunStatus.OK``, ``NO_HANDOVER`` (never reached the band) or
        ``DIVERGED``; ``info["t_switch"]`` is the hand-over time [s].
    """
    prm = _params(params)
    seed = check_seed(seed)
    mode = _mode(compensation)
    Ts = prm.design["sample_time"]
    n = swingup_samples(duration, Ts)
    gp_form, gpvec = _gp_data(gp, mode)
    tru = prm if truth is None else _params(truth)
    loop = loop_for(tuple(tru.effects), gp_form, n_sub, tru.library)
    setup = swingup_setup(prm, n, seed, mode, gpvec, truth=tru, settings=settings)
    t0 = _time.perf_counter()
    S, R, k, msg, q = _run(prm, loop, setup)
    res = _result(prm, S, R, k, msg, mode, seed, {"kind": "swingup", "n_sub": int(n_sub),
                                                  "loop_settings": q, "loop_id": id(loop.fn)})
    res.info["runtime_s"] = _time.perf_counter() - t0
    _swingup_info(prm, res)
    return res


def _swingup_info(prm: Parameters, res: SimResult) -> None:
    """Hand-over time, rail use, input at the hand-over and the energy budget."""
    sw = np.flatnonzero(res.record["switch"] > 0.5)
    half = prm.plant["rail_length"] / 2
    info = res.info
    info["rail_half_length"] = half
    info["max_abs_x"] = float(np.abs(res.states[:, 2]).max())
    if len(sw) == 0:
        info["t_switch"] = None
        if res.status == RunStatus.OK:
            res.status = RunStatus.NO_HANDOVER
            res.message = (f"no hand-over within {res.time[-1] + res.time[1]:.3g} s: the "
                           "pendulum never entered the band with the energy close to E_up")
        pre = np.ones(len(res.time), bool)
    else:
        k = int(sw[0])
        info["t_switch"] = float(res.time[k])
        pre = np.arange(len(res.time)) < k
        blend = info["loop_settings"]["blend_time"] + 0.05
        win = (res.time >= res.time[k] - 0.01) & (res.time <= res.time[k] + blend)
        du = np.abs(np.diff(res.inputs))
        info["handover_max_du"] = float(du[win[1:]].max()) if win[1:].any() else 0.0
        info["handover_max_abs_u"] = float(np.abs(res.inputs[win]).max())
        info["handover_saturated"] = bool(np.abs(res.record["u_unsat"][win]).max()
                                          > prm.plant["u_max"])
        info["swingup_max_du"] = float(du[:max(k - 1, 1)].max())
    info["max_abs_x_swingup"] = float(np.abs(res.states[pre, 2]).max())
    info["max_abs_u_swingup"] = float(np.abs(res.inputs[pre]).max())
    # energy budget of the swing-up: input through each part of the command
    f = functions().energy_rate
    npre = int(pre.sum())
    if npre > 1:
        Ts = prm.design["sample_time"]
        X = res.states[pre].T
        _Edot, dEdv = f.map(npre)(X, np.zeros((1, npre)), np.zeros((1, npre)),
                                  np.tile(prm.vector()[:, None], (1, npre)))
        dEdv = np.asarray(dEdv).ravel()
        parts = {k: float(np.sum(dEdv * res.record[k][pre]) * Ts)
                 for k in ("v_E", "v_rail", "v_kick")}
        info["energy_input_J"] = parts
        info["E_up_J"] = float(functions().E_up(prm.vector()))


# --------------------------------------------------------------- tracking
def track(params: Parameters | None = None, trajectory: Trajectory | None = None,
          compensation: str = "none", gp: FrictionGP | None = None, seed: int = 0, n_sub: int = 2,
          initial_state: ArrayLike | None = None, loop: ClosedLoop | None = None,
          truth: Parameters | None = None, **settings: float) -> SimResult:
    """Track a desired output trajectory from the upright rest position.

    Parameters
    ----------
    params : Parameters, optional
    trajectory : Trajectory, optional
        Default :func:`~workbench.sim.planner.paper_trajectory` (12 s).
    compensation : {"none", "observer", "gp", "oracle"}
        Source of tau in (37): nothing, the observer's estimate, the GP prediction at the
        estimated alpha_dot, or the true tau_R (an oracle, for tests).
    gp : FrictionGP, optional
        Needed for ``"gp"``; when given, every mode uses the same compiled loop.
    seed : int
        Seed of the measurement noise (same seed: same noise in every mode).
    n_sub : int
        Plant RK4 sub-steps per sample, an integer >= 1 (OptionError otherwise).
    initial_state : array_like, shape (4,), optional
        True initial state [alpha, alpha_dot, x, x_dot] (default: upright at rest at
        y_d(0)); the observer starts from the true alpha(0) and x(0) (no measurement
        noise) with zero rates and zero disturbance estimate.
    loop : ClosedLoop, optional
        Use this loop (e.g. an uncompiled one) instead of the cached compiled
        :func:`loop_for`; its GP form must match the GP's, and ``n_sub`` is the loop's.
    truth : Parameters, optional
        The simulated rig's plant when it differs from the design model ``params``
        (default: ``params``).
    **settings
        Loop settings by name (:data:`~workbench.sim.loop.OVERRIDE_RANGES`).

    Returns
    -------
    SimResult
        ``status`` ``RunStatus.DIVERGED`` with ``message`` and ``t_fail`` if the pendulum fell,
        the carriage left the rail or a value became non-finite; the data up to that
        sample are kept.

    Warns
    -----
    ExtrapolationWarning
        With ``"gp"``, when the run drove alpha_dot_hat far outside the GP's training
        inputs (``info["gp_max_std"]`` gives the largest predicted std).
    """
    prm = _params(params)
    seed = check_seed(seed)
    mode = _mode(compensation)
    traj = paper_trajectory(prm) if trajectory is None else trajectory
    check_type(traj, Trajectory, "trajectory must be a Trajectory")
    Ts = prm.design["sample_time"]
    if abs(traj.sample_time - Ts) > 1e-15:
        raise DomainError(f"trajectory sample time {traj.sample_time!r} s differs from "
                          f"design.sample_time = {Ts!r} s")
    gp_form, gpvec = _gp_data(gp, mode)
    tru = prm if truth is None else _params(truth)
    if loop is None:
        loop = loop_for(tuple(tru.effects), gp_form, n_sub, tru.library)
    elif not isinstance(loop, ClosedLoop) or loop.gp_form != tuple(gp_form) \
            or loop.effect_names != tuple(tru.effects) or loop.library != tru.library:
        raise OptionError(f"loop {loop!r} does not match the GP form {gp_form} and the "
                          f"effects {tuple(tru.effects)}")
    n_sub = loop.n_sub
    setup = tracking_setup(prm, traj, seed, mode, gpvec, truth=tru,
                           initial_state=initial_state, settings=settings)
    t0 = _time.perf_counter()
    S, R, k, msg, q = _run(prm, loop, setup)
    res = _result(prm, S, R, k, msg, mode, seed,
                  {"kind": "tracking", "n_sub": int(n_sub), "speed": traj.speed,
                   "loop_settings": q, "gp_form": gp_form, "loop_id": id(loop.fn)})
    res.info["runtime_s"] = _time.perf_counter() - t0
    e = res.tracking_error
    res.info["max_tracking_error"] = float(np.abs(e).max())
    res.info["rms_tracking_error"] = float(np.sqrt(np.mean(e ** 2)))
    res.info["max_abs_x"] = float(np.abs(res.states[:, 2]).max())
    res.info["max_abs_alpha"] = float(np.abs(res.states[:, 0]).max())
    res.info["saturated_fraction"] = float(np.mean(np.abs(res.record["u_unsat"])
                                                   > prm.plant["u_max"]))
    if mode == "gp":
        _gp_extrapolation(gp, res)
    return res


def _gp_extrapolation(gp, res: SimResult) -> None:
    ad = res.estimates[:, symbolic.OBSERVER_STATES.index("alpha_dot")]
    dist = gp.distance_outside(ad)
    k = int(np.argmax(dist))
    # the predicted std on a coarse subsample plus the farthest point (cheap)
    pts = np.append(ad[::max(1, len(ad) // 200)], ad[k])
    _mu, sd = gp.predict(pts, return_std=True, warn=False)
    res.info["gp_max_std"] = float(sd.max())
    res.info["gp_max_distance_length_scales"] = float(dist[k])
    if dist[k] > gp.extrapolation_margin:
        warnings.warn(f"GP compensation at t = {res.time[k]:.3f} s used "
                      f"alpha_dot_hat = {ad[k]:.4g} rad/s, {dist[k]:.3g} length scales outside "
                      f"the training inputs {gp.input_range_}; predicted std there "
                      f"{sd[-1]:.3g} rad/s^2", ExtrapolationWarning, stacklevel=3)


def integration_check(params: Parameters, run: SimResult, trajectory: Trajectory,
                      gp: FrictionGP | None, seed: int, factor: int = 4) -> dict[str, Any]:
    """Accuracy of the plant integration for a tracking run.

    Reruns the same run with ``factor`` times finer RK4 sub-steps (on CasADi's virtual
    machine, which needs no compilation) and compares, and checks 100 sampled steps
    against CVODES (tolerance 1e-12).

    Returns
    -------
    dict
        ``n_sub``, ``n_sub_fine``, ``max_state_diff`` (per state, over the run),
        ``max_error_diff`` (difference of the max tracking error) [m],
        ``cvodes_step_error`` (max abs error per state over the sampled steps).
    """
    n_sub = int(run.info["n_sub"])
    form = tuple(run.info["gp_form"])
    vm = ClosedLoop(tuple(params.effects), gp_form=form, n_sub=n_sub * factor, compile_=False,
                    library=params.library)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # any extrapolation warning was given already
        fine = track(params, trajectory, compensation=run.mode, gp=gp, seed=seed, loop=vm)
    n = min(len(fine.time), len(run.time))
    diff = np.abs(fine.states[:n] - run.states[:n]).max(axis=0)
    se = step_error(params, run.states, run.inputs, n_sub, n_check=100, seed=0)
    return {"n_sub": n_sub, "n_sub_fine": n_sub * factor,
            "max_state_diff": dict(zip(symbolic.STATE_NAMES, diff.tolist())),
            "max_error_diff": abs(fine.info["max_tracking_error"] - run.info["max_tracking_error"]),
            "cvodes_step_error": se["max_abs_error"]}


__all__ = ["check_seed", "integration_check", "loop_for", "simulate_swingup",
           "swingup_samples", "track"]
