"""Seeded truth runs of every kind a rig produces, for calibration and tests.

``truth_run(kind, seed, hidden=None, magnitude=0, ...)`` draws the sensors at random
(encoder counts per revolution log-uniform in [1024, 10000], position resolution
1e-5 m, white noise of 1e-5..3e-4 rad and 1e-6..1e-5 m, a sample rate from ``rates``,
a duration in [``min_s``, ``max_s``] s with at most ``max_samples`` samples) and
simulates one run of the default rig (viscous and dry joint friction), with one
library effect hidden from the model if asked:

``hanging``
    open-loop hanging pendulum under a rich velocity command (multisine or PRBS);
``freeswing``
    free swing from 1.6..2.4 rad from hanging (it passes the horizontal), no
    carriage motion and no carriage position in the data;
``upright_none``, ``upright_observer``
    balancing and sideways moves under the workbench's own controller and observer
    (:func:`workbench.sim.track`), without and with observer-based compensation; the
    simulated rig is the one declared plant (:mod:`workbench.model.plant`), so it
    carries every library effect.

The hidden effect's magnitudes come from its class
(:meth:`~workbench.model.effects.Effect.test_values`, :func:`magnitude_values`): its
``magnitudes`` (made for the hanging run under a rich input) except where its
``kind_magnitudes`` give the kind its own: where the open-loop "clear" magnitude makes the
controller lose the pendulum (a velocity loop twice as slow) and where it stops a free
swing within seconds (quadratic drag). The effects come from a ``library`` (default
:data:`~workbench.model.effects.DEFAULT_LIBRARY`); an effect outside it
(:mod:`workbench.studies.outside`) is simulated with a second library that has it, never
by changing the first.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from workbench.errors import OptionError, ParameterError, SolverError
from workbench.studies.outside import outside_effect
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import Parameters
from workbench.model.symbolic import effect_vector
from workbench.validate import is_real
from workbench.ident.data.measurements import Measurement, from_arrays
from workbench.ident.evidence.compare import compare
from workbench.ident.fitting.problem import FitProblem, Horizon
from workbench.ident.fitting.model import pendulum_model
from workbench.ident.fitting.simulate import magnitude_effects, multisine, prbs, synthetic_run
from workbench.sim import paper_trajectory, track

KINDS = ("hanging", "freeswing", "upright_none", "upright_observer")

def magnitude_values(kind: str, hidden: str, magnitude: int,
                     library: EffectLibrary = DEFAULT_LIBRARY) -> dict[str, float]:
    """The hidden effect's parameter values in a run of ``kind``.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    hidden : str
        An effect of ``library`` with test magnitudes
        (:func:`~workbench.ident.fitting.simulate.magnitude_effects`).
    magnitude : int
        0 (clear) or 1 (subtle).
    library : EffectLibrary
        Where ``hidden`` is looked up.

    Returns
    -------
    dict of str to float
        The effect's :meth:`~workbench.model.effects.Effect.test_values`: its
        ``kind_magnitudes`` where it has the kind, else its ``magnitudes``.

    Raises
    ------
    OptionError
        Unknown kind or magnitude.
    ParameterError
        An effect without magnitudes.
    """
    if kind not in KINDS:
        raise OptionError(f"kind = {kind!r}; expected one of {KINDS}")
    if isinstance(magnitude, bool) or magnitude not in (0, 1):
        raise OptionError(f"magnitude = {magnitude!r}; expected 0 (clear) or 1 (subtle)")
    eff = library.get(hidden) if hidden in library else None
    if eff is None or (eff.magnitudes is None and kind not in eff.kind_magnitudes):
        raise ParameterError(f"hidden = {hidden!r} has no magnitudes; expected one of "
                             f"{sorted(magnitude_effects(library))}")
    return eff.test_values(magnitude, kind)


def detect_effects(kind: str, library: EffectLibrary = DEFAULT_LIBRARY) -> tuple[str, ...]:
    """The effects of ``library`` that a run of ``kind`` excites
    (:attr:`~workbench.model.effects.Effect.excited_in`) and that have test magnitudes,
    in the library's order: those the calibration hides in its detection runs.

    Raises
    ------
    OptionError
        Unknown kind.
    """
    if kind not in KINDS:
        raise OptionError(f"kind = {kind!r}; expected one of {KINDS}")
    return tuple(e.name for e in library.effects()
                 if kind in e.excited_in and e.magnitudes is not None)


def sensors(rng: np.random.Generator, rates: Sequence[float], min_s: float, max_s: float,
            max_samples: int) -> dict:
    counts = int(round(np.exp(rng.uniform(np.log(1024), np.log(10000)))))
    fs = float(rng.choice(rates))
    dur = float(min(rng.uniform(min_s, max_s), max_samples / fs))
    return {"counts": counts, "quant_alpha": 2 * np.pi / counts, "quant_x": 1e-5,
            "noise_alpha": float(np.exp(rng.uniform(np.log(1e-5), np.log(3e-4)))),
            "noise_x": float(np.exp(rng.uniform(np.log(1e-6), np.log(1e-5)))),
            "rate_hz": fs, "duration_s": dur}


def truth_run(kind: str, seed: int, hidden: str | None = None, magnitude: int = 0,
              rates: Sequence[float] = (200.0, 500.0, 1000.0), min_s: float = 10.0,
              max_s: float = 30.0, max_samples: int = 12000, outside: str | None = None,
              wrong: tuple[str, float] | None = None, clean: bool = False,
              quantise: bool = True, hidden_values: dict[str, float] | None = None,
              library: EffectLibrary = DEFAULT_LIBRARY
              ) -> tuple[Measurement, Parameters, Parameters, dict]:
    """One seeded run of ``kind`` (see the module docstring).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    seed : int
        Seeds the sensors, the input and the noise.
    hidden : str, optional
        An effect of ``library`` in the truth but not in the model.
    magnitude : int
        0 (clear) or 1 (subtle) magnitude of ``hidden`` (:func:`magnitude_values`).
    rates : sequence of float
        Sample rates drawn from [Hz].
    min_s, max_s : float
        Range of the run's duration [s].
    max_samples : int
        At most this many samples (the duration is cut to it).
    outside : str, optional
        An effect the library does not have (:data:`workbench.studies.outside.OUTSIDE`),
        in the truth only: the truth's set has ``library`` with that effect added
        (``truth.library``); the model's has ``library``, which does not know it.
    wrong : (str, float), optional
        ``(key, factor)``: the truth's nominal value ``key`` (``"a"``, ``"T1"``, ...) is
        ``factor`` times the model's (the model's value is off; nothing else is).
    clean : bool
        Return the same run without noise and quantisation (the true outputs at the
        sample instants; in a closed-loop run the controller still saw the noisy ones),
        for :func:`effect_trace` (:func:`truth_pair` gives both from one simulation).
    quantise : bool
        False: the sensors' quantisation is replaced by white noise of the same RMS
        (``q / sqrt(12)``, added to the drawn white noise), the same draws otherwise: to
        tell what the encoder grid does from what the noise level does.
    hidden_values : dict of str to float, optional
        ``hidden``'s values in the truth instead of ``magnitude``'s (to try a magnitude
        the tables do not hold, for example how large an effect a balancing run survives);
        checked and completed with the effect's defaults as by ``Parameters.set_effect``.
    library : EffectLibrary
        The effects of the model and the truth (default
        :data:`~workbench.model.effects.DEFAULT_LIBRARY`).

    Returns
    -------
    meas : Measurement
    model : Parameters
        The model handed to the loop (``hidden`` left out; the truth otherwise).
    truth : Parameters
    sensors : dict
        What was drawn (counts, noise, rate, duration, input, ...).

    Raises
    ------
    OptionError
        Unknown kind or magnitude.
    ParameterError
        An unknown hidden effect, or ``hidden_values`` without ``hidden``.
    SolverError
        The closed-loop run diverged.
    """
    want = ("clean",) if clean else ("noisy",)
    out, model, truth, s = _checked_run(kind, seed, hidden, magnitude, rates, min_s, max_s,
                                        max_samples, outside, wrong, want, quantise,
                                        hidden_values, library)
    return out[want[0]], model, truth, s


def truth_pair(kind: str, seed: int, hidden: str | None = None, magnitude: int = 0,
               rates: Sequence[float] = (200.0, 500.0, 1000.0), min_s: float = 10.0,
               max_s: float = 30.0, max_samples: int = 12000, outside: str | None = None,
               wrong: tuple[str, float] | None = None, quantise: bool = True,
               hidden_values: dict[str, float] | None = None,
               library: EffectLibrary = DEFAULT_LIBRARY
               ) -> tuple[Measurement, Measurement, Parameters, Parameters, dict]:
    """The run of :func:`truth_run` and the same run without noise and quantisation,
    from one simulation of the rig (the oracle :func:`effect_trace` needs both).

    Parameters are those of :func:`truth_run`.

    Returns
    -------
    meas, clean : Measurement
    model, truth : Parameters
    sensors : dict
    """
    out, model, truth, s = _checked_run(kind, seed, hidden, magnitude, rates, min_s, max_s,
                                        max_samples, outside, wrong, ("noisy", "clean"),
                                        quantise, hidden_values, library)
    return out["noisy"], out["clean"], model, truth, s


def _checked_run(kind, seed, hidden, magnitude, rates, min_s, max_s, max_samples, outside,
                 wrong, want, quantise=True, hidden_values=None, library=DEFAULT_LIBRARY):
    if not isinstance(quantise, (bool, np.bool_)):
        raise OptionError(f"quantise = {quantise!r}; expected True or False")
    if kind not in KINDS:
        raise OptionError(f"kind = {kind!r}; expected one of {KINDS}")
    if magnitude not in (0, 1):
        raise OptionError(f"magnitude = {magnitude!r}; expected 0 (clear) or 1 (subtle)")
    if not isinstance(library, EffectLibrary):
        raise OptionError(f"library = {library!r}; expected an EffectLibrary")
    if hidden is not None:
        library.get(hidden)
    if hidden_values is not None:
        if hidden is None:
            raise ParameterError(f"hidden_values = {hidden_values!r} without hidden; "
                                 f"expected the effect they belong to")
        if not isinstance(hidden_values, Mapping):
            raise ParameterError(f"hidden_values = {hidden_values!r}; expected a mapping of "
                                 f"{hidden}'s parameters to values")
    if wrong is not None:
        key, factor = wrong
        keys = sorted(Parameters.default().plant)
        if key not in keys or not is_real(factor) or factor <= 0:
            raise ParameterError(f"wrong = {wrong!r}; expected (a nominal key of {keys}, "
                                 f"a factor > 0)")
    if outside is not None:
        eff, values, _ = outside_effect(outside)
        # the truth's library has the outside effect; the model's does not
        return _truth_run(kind, seed, hidden, magnitude, rates, min_s, max_s,
                          max_samples, (outside, values), wrong, want, quantise,
                          hidden_values, library, library.with_effects(eff))
    return _truth_run(kind, seed, hidden, magnitude, rates, min_s, max_s, max_samples, None,
                      wrong, want, quantise, hidden_values, library, library)


def _truth_run(kind, seed, hidden, magnitude, rates, min_s, max_s, max_samples, outside,
               wrong, want, quantise, hidden_values, library, truth_library):
    rng = np.random.default_rng(seed)
    s = sensors(rng, rates, min_s, max_s, max_samples)
    if not quantise:
        # the same error RMS, white: sensor_noise(s) is unchanged
        for ch in ("alpha", "x"):
            s[f"noise_{ch}"] = float(np.hypot(s[f"noise_{ch}"], s[f"quant_{ch}"] / np.sqrt(12)))
            s[f"quant_{ch}"] = 0.0
        s["quantised"] = False
    dt = 1.0 / s["rate_hz"]
    base = Parameters.default(library)
    mp = base.to_mapping()
    mp["sim"].update(noise_std_alpha=s["noise_alpha"], noise_std_x=s["noise_x"],
                     quant_alpha=s["quant_alpha"], quant_x=s["quant_x"])
    mp["design"]["sample_time"] = dt
    base = Parameters.from_mapping(mp, origin="calibration", library=library)
    truth = base.with_library(truth_library)
    model = base.copy()
    if hidden is not None:
        truth.set_effect(hidden, dict(hidden_values) if hidden_values is not None
                         else magnitude_values(kind, hidden, magnitude, library))
        model = model.without_effect(hidden)
    if outside is not None:
        truth.set_effect(*outside)
    if wrong is not None:
        truth = truth.replace(**{wrong[0]: truth.plant[wrong[0]] * float(wrong[1])})
    out = _run_kind(kind, truth, s, rng, want, f"{kind} seed {seed}")
    return out, model, truth, s


def _run_kind(kind, truth, s, rng, want, label, excitation=None, amplitude=None,
              alpha0=None):
    """Simulate one run of ``kind`` on the rig ``truth`` with the sensors ``s``; the
    choices left as None are drawn from ``rng`` (in the order the calibration draws
    them). Updates ``s`` with what was drawn; returns the runs of ``want``."""
    dt = 1.0 / s["rate_hz"]
    if kind in ("hanging", "freeswing"):
        if kind == "hanging":
            u_kind = str(rng.choice(["multisine", "prbs"])) if excitation is None \
                else excitation
            amp = {} if amplitude is None else {"amplitude": float(amplitude)}
            t, u = (multisine if u_kind == "multisine" else prbs)(
                s["duration_s"], dt, seed=int(rng.integers(2 ** 31)), **amp)
            a0 = float(rng.uniform(0.0, 0.3)) if alpha0 is None else float(alpha0)
            x0 = [np.pi - a0, 0.0, 0.0, 0.0]
            s["input"] = u_kind
            s["alpha0_from_hanging"] = a0
        else:
            t = np.arange(int(round(s["duration_s"] / dt))) * dt
            u = np.zeros_like(t)
            a0 = float(rng.uniform(1.6, 2.4)) if alpha0 is None else float(alpha0)
            x0 = [np.pi - a0, 0.0, 0.0, 0.0]
            s["alpha0_from_hanging"] = a0
        noise_seed = int(rng.integers(2 ** 31))
        out = {}
        for w in want:
            noise = (dict(noise_alpha=0.0, noise_x=0.0, quant_alpha=0.0, quant_x=0.0)
                     if w == "clean" else
                     dict(noise_alpha=s["noise_alpha"], noise_x=s["noise_x"],
                          quant_alpha=s["quant_alpha"], quant_x=s["quant_x"]))
            meas = synthetic_run(truth, t, u, x0, seed=noise_seed, **noise,
                                 source=label + (" (clean)" if w == "clean" else ""))
            if kind == "freeswing":
                # no carriage position in the data (as in the real free swings)
                meas = from_arrays(meas.time, meas.u, np.zeros(meas.n), meas.alpha,
                                   source=meas.source,
                                   measured={"t": True, "x": False, "u": False,
                                             "alpha": True})
            out[w] = meas
        return out
    # the paper's task (1 s hold, then 11 s of moves at speed 1) fitted to the duration;
    # no faster than 2 and smaller moves when fast, so the carriage stays on the rail
    speed = min(2.0, 11.0 / max(s["duration_s"] - 1.0, 1.0))
    amp = float(rng.uniform(0.1, 0.3)) * min(1.0, (1.5 / speed) ** 2) if amplitude is None \
        else float(amplitude)
    traj = paper_trajectory(truth, speed=speed, amplitude=amp)
    mode = "none" if kind == "upright_none" else "observer"
    res = track(truth, traj, compensation=mode, seed=int(rng.integers(2 ** 31)))
    s.update(amplitude_m=amp, speed=speed, compensation=mode, status=res.status)
    if not res.ok:
        raise SolverError(f"closed-loop run {res.status}: {res.message}")
    out = {}
    if "clean" in want:
        # the truth's sensors (offset, scale) on the true states, before noise and
        # quantisation; sensor effects read only the first four states
        pm = pendulum_model(list(truth.effects), truth.library)
        X = np.hstack([res.states, np.zeros((res.time.size, pm.nx - 4))])
        y = np.asarray(pm.h.map(res.time.size)(X.T, truth.vector(),
                                                np.array(effect_vector(truth))))
        out["clean"] = from_arrays(res.time, res.inputs, y[1], y[0],
                                   source=f"{label} (clean)")
    if "noisy" in want:
        out["noisy"] = from_arrays(res.time, res.inputs, res.measurements[:, 1],
                                   res.measurements[:, 0], source=label)
    s["duration_s"] = float(res.time[-1])
    return out




#: the kinds :func:`rig_run` makes, and the excitations of a hanging run
RIG_KINDS = KINDS
EXCITATIONS = ("multisine", "prbs")


def rig_run(truth: Parameters, kind: str, seed: int = 0, rate_hz: float = 1000.0,
            duration_s: float = 30.0, excitation: str | None = "multisine",
            amplitude: float | None = None, alpha0: float | None = None
            ) -> tuple[Measurement, dict]:
    """One run of the rig ``truth`` with its sensors: ``workbench simulate``.

    The same simulation as the calibration's :func:`truth_run` (its kinds, inputs and
    sensor model), with the rig given instead of drawn: every effect of ``truth`` is in
    the simulated plant, and the sensors are its ``[sim]`` values (white noise
    ``noise_std_alpha`` [rad] and ``noise_std_x`` [m], then quantisation to
    ``quant_alpha`` [rad] and ``quant_x`` [m]; 0 leaves a channel unquantised).

    Parameters
    ----------
    truth : Parameters
        The rig: nominal values, ``[effects.*]`` and ``[sim]``.
    kind : str
        ``"hanging"`` (open loop under a rich velocity command), ``"freeswing"`` (a free
        swing, carriage at rest), ``"upright_none"`` or ``"upright_observer"``
        (balancing and sideways moves under the workbench's controller and observer,
        without and with observer-based compensation).
    seed : int
        Seeds the input, the start and the noise (what is not given below).
    rate_hz : float
        Sample rate [Hz]; the controller of a balancing run samples at it too.
    duration_s : float
        Length of the run [s] (a balancing run's task is fitted to it).
    excitation : str or None
        Hanging: the velocity command, ``"multisine"`` or ``"prbs"``; None draws one
        from the seed.
    amplitude : float, optional
        Hanging: peak of the velocity command [m/s] (default 0.3); balancing: the
        amplitude of the sideways moves [m] (default drawn from the seed, 0.1..0.3 m,
        smaller for fast tasks).
    alpha0 : float, optional
        Hanging and free swing: start angle from hanging [rad] (default drawn from the
        seed: 0..0.3 rad hanging, 1.6..2.4 rad free swing).

    Returns
    -------
    meas : Measurement
    info : dict
        ``kind``, ``seed``, ``rate_hz``, ``duration_s`` (of the run made), the sensors
        (``noise_alpha``, ``noise_x``, ``quant_alpha``, ``quant_x``, ``counts`` per
        revolution or None), what was drawn (``input``, ``alpha0_from_hanging``,
        ``amplitude_m``, ...) and ``effects`` (the rig's effects and values).

    Raises
    ------
    OptionError
        Unknown kind or excitation; a rate, duration or amplitude that is not a positive
        number; a rate too slow for the velocity loop (``rate_hz * T1 <= 1``); fewer than
        10 samples.
    SolverError
        The balancing run lost the pendulum.
    """
    if not isinstance(truth, Parameters):
        raise OptionError(f"truth = {type(truth).__name__}; expected a Parameters")
    if kind not in KINDS:
        raise OptionError(f"kind = {kind!r}; expected one of {KINDS}")
    if excitation is not None and excitation not in EXCITATIONS:
        raise OptionError(f"excitation = {excitation!r}; expected one of {EXCITATIONS}")
    for name, v in (("rate_hz", rate_hz), ("duration_s", duration_s)):
        if not is_real(v) or not np.isfinite(v) or v <= 0:
            raise OptionError(f"{name} = {v!r}; expected a positive number")
    if amplitude is not None and (not is_real(amplitude) or not np.isfinite(amplitude)
                                  or amplitude <= 0):
        raise OptionError(f"amplitude = {amplitude!r}; expected a positive number")
    if alpha0 is not None and (not is_real(alpha0) or not np.isfinite(alpha0)):
        raise OptionError(f"alpha0 = {alpha0!r}; expected a number [rad]")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptionError(f"seed = {seed!r}; expected an integer >= 0")
    T1 = truth.plant["T1"]
    if rate_hz * T1 <= 1.0:
        raise OptionError(f"rate_hz = {rate_hz!r} Hz: the sample interval {1 / rate_hz:.3g} s "
                          f"is not below the velocity loop's time constant T1 = {T1:g} s; "
                          f"expected a rate above {1 / T1:g} Hz")
    n = int(round(duration_s * rate_hz))
    if n < 10:
        raise OptionError(f"duration_s = {duration_s!r} s at {rate_hz:g} Hz gives {n} "
                          f"sample(s); at least 10 are needed")
    rig = truth.replace(sample_time=1.0 / float(rate_hz))
    sim = rig.sim
    qa = sim["quant_alpha"]
    s = {"counts": int(round(2 * np.pi / qa)) if qa > 0 else None, "quant_alpha": qa,
         "quant_x": sim["quant_x"], "noise_alpha": sim["noise_std_alpha"],
         "noise_x": sim["noise_std_x"], "rate_hz": float(rate_hz),
         "duration_s": float(duration_s)}
    rng = np.random.default_rng(int(seed))
    label = f"simulated {kind} run, seed {int(seed)}"
    meas = _run_kind(kind, rig, s, rng, ("noisy",), label, excitation=excitation,
                     amplitude=amplitude, alpha0=alpha0)["noisy"]
    if kind == "hanging":
        s["amplitude_m_per_s"] = 0.3 if amplitude is None else float(amplitude)
    info = {"kind": kind, "seed": int(seed), **s, "samples": meas.n,
            "effects": {k: dict(v) for k, v in rig.effects.items()}}
    return meas, info


def sensor_noise(s: dict) -> dict[str, float]:
    """The RMS of a run's measurement error per output [rad, m]: white noise and the
    quantisation's uniform error, ``sqrt(noise^2 + q^2 / 12)`` (``s`` as returned by
    :func:`truth_run`)."""
    return {"alpha": float(np.hypot(s["noise_alpha"], s["quant_alpha"] / np.sqrt(12))),
            "x": float(np.hypot(s["noise_x"], s["quant_x"] / np.sqrt(12)))}


#: an effect is excited in a run when the part of its trace that the nominal model cannot
#: absorb is at least this many times the sensors' RMS error in one output
EXCITED_RATIO = 1.0


def effect_trace(clean: Measurement, model: Parameters, s: dict,
                 horizon: Horizon | None = None) -> dict:
    """The oracle: how visible a run's hidden fault is at its sensors' resolution.

    The model handed to the loop (the fault left out) is fitted, as ``compare`` does (on
    the horizon the loop used: initial state estimated in simulation, each window
    restarted from the state estimate in prediction; each output weighted by its
    sensor's RMS error, as a maximum-likelihood fit), to the same run *without* noise
    and quantisation (``truth_run(..., clean=True)``). What it cannot follow is the
    fault's trace that no estimated state absorbs; its RMS against the sensors' RMS error
    (:func:`sensor_noise`) says whether the run can show the fault at all.

    Parameters
    ----------
    clean : Measurement
        The noise-free run.
    model : Parameters
        The model handed to the loop.
    s : dict
        The run's sensors (as returned by :func:`truth_run`).
    horizon : Horizon, optional
        The loop's horizon (default: chosen on ``clean``).

    Returns
    -------
    dict
        ``trace_rms`` and ``noise_rms`` per compared output [rad, m], ``ratio`` (their
        largest ratio), ``excited`` (``ratio >= EXCITED_RATIO``) and the ``horizon`` kind.
    """
    noise = sensor_noise(s)
    exc = clean.excited()
    # weighted by the sensors' error, as a maximum-likelihood fit: no output is given
    # up to follow another
    prob = FitProblem(clean, model, horizon=horizon,
                      weights={nm: noise[nm] for nm in ("alpha", "x") if exc[nm]})
    res = compare(clean, problem=prob)
    names = [nm for nm in res.output_names if nm in res.fit_percent]
    r = res.residuals
    trace = {nm: float(np.sqrt(np.mean(r[:, res.output_names.index(nm)] ** 2)))
             for nm in names}
    ratio = max(trace[nm] / noise[nm] for nm in names)
    return {"trace_rms": trace, "noise_rms": {nm: noise[nm] for nm in names},
            "ratio": float(ratio), "excited": bool(ratio >= EXCITED_RATIO),
            "horizon": res.horizon.kind}


__all__ = ["EXCITATIONS", "EXCITED_RATIO", "KINDS", "detect_effects",
           "RIG_KINDS", "effect_trace", "magnitude_values", "rig_run", "sensor_noise",
           "sensors", "truth_pair", "truth_run"]
