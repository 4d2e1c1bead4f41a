"""Library of physical effects that can be part of the model.

An effect has a name, a one-line physical meaning, parameters with units, bounds and
defaults, and its CasADi term(s). The foundation provides the joint friction of the
paper's (2), split into its viscous and its dry (Coulomb, smoothed by tanh) part; the
model-versus-measurement loop adds further effects to the same library,
:data:`DEFAULT_LIBRARY`.

An effect class is the one home of what the workbench knows about the effect: its model
terms, its fit settings, its test magnitudes, its robustness margin and its defaults
(see :class:`Effect`). A user adds an effect by subclassing :class:`Effect` (or, for a
joint torque, by decorating one small function with :func:`joint_torque_effect`) and
passing ``DEFAULT_LIBRARY.with_effects(MyEffect())`` as the ``library`` of a parameter
set, a model, a truth run or a ranking: an :class:`EffectLibrary` is immutable, there is
no global registry. Effects enter the model at one of the points in
:data:`ENTRIES` (joint torque, nominal parameters, input path, input signal,
measurement).
:func:`workbench.model.plant.plant` assembles all of them into the one plant that the
simulated rig and the identification share.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar
from collections.abc import Callable, Iterable, Sequence

import math

import casadi as ca

from workbench.errors import ParameterError


@dataclass(frozen=True)
class EffectParamSpec:
    """Schema of one parameter of a physical effect.

    Attributes
    ----------
    name : str
        Key inside the ``[effects.<effect>]`` table.
    default : float
        Value used when the effect is added without a value.
    unit : str
        SI unit.
    lower, upper : float
        Admissible interval (closed).
    meaning : str
        One line.
    """

    name: str
    default: float
    unit: str
    lower: float
    upper: float
    meaning: str


@dataclass(frozen=True)
class EffectMargin:
    """How the robustness margins vary an effect (:func:`workbench.robust.robustness`).

    Attributes
    ----------
    param : str
        The effect parameter the margin search varies.
    good, bad : float
        The search runs from ``good`` (tolerated: the effect absent or harmless) towards
        ``bad``, in the parameter's unit.
    unit : str
        Unit of ``param``.
    meaning : str
        One line.
    always : bool
        Computed for every truth (True), or only for a truth that has the effect.
    """

    param: str
    good: float
    bad: float
    unit: str
    meaning: str
    always: bool = False


# Entry points where an effect enters the model (see Effect):
ENTRIES: tuple[str, ...] = ("joint_torque", "parameters", "command", "input_signal",
                            "measurement")


@dataclass(frozen=True)
class Effect:
    """Base class of a physical effect.

    Subclasses set the class attributes and override the hook of their entry point:

    ``"joint_torque"``
        :meth:`joint_torque`: a torque ``tau`` [N m] that opposes the pendulum motion
        in (1) (friction, drag).
    ``"parameters"``
        :meth:`modify_params`: the effect changes nominal parameters of (5), e.g. the
        effective length (rod inertia) or the velocity-loop time constant.
    ``"command"``
        :meth:`command`: the input path between the commanded velocity ``u`` and the
        velocity loop (3) (saturation, acceleration limit, extra loop dynamics with
        ``n_states`` states of their own).
    ``"input_signal"``
        :meth:`shift`: a time shift of the input signal (dead time); applied to the
        sampled input by the simulator, not inside the CasADi model.
    ``"measurement"``
        :meth:`measure`: the sensors (offsets, scale errors).

    Class attributes used by the model-versus-measurement loop (all optional):
    ``null`` (parameter values at which the effect vanishes), ``start`` (starting
    guesses of a fit, default: the parameter defaults), ``quick`` (parameters fitted in
    the quick ranking fit; the others stay at their start values), ``fit_lower`` /
    ``fit_upper`` (bounds tighter than the admissible ones, for a well-posed fit),
    ``needs`` (what the data must excite: ``"alpha"``, ``"input"``), ``identifiable``
    (False with ``why_not`` when no data can reveal the effect), ``max_step`` (the
    largest Runge-Kutta sub-step [s] the effect needs: one that clips a state within a
    sample interval puts a kink there, where the classical scheme's error falls only as
    the square of the step; simulations of a model with it take
    ``ceil(dt / max_step)`` sub-steps per sample).

    What the studies and the checks know about an effect (all optional):
    ``magnitudes`` (``(clear, subtle)`` parameter values of the effect hidden from the
    model in the hanging run under a rich input: the hidden-effect tests and the
    calibration), ``kind_magnitudes`` (``kind -> (clear, subtle)`` where a kind of run
    needs its own, see :meth:`test_values`), ``excited_in`` (the kinds of run whose data
    excite it: the calibration hides it in those), ``margin`` (an :class:`EffectMargin`: how
    the robustness margins vary it), ``jump_param`` (the parameter ``P`` whose value
    makes the residual acceleration jump ``-2 P / J`` across ``alpha_dot = 0``: the
    ranking compares it with the jump read off the data), ``friction_scale`` (the
    parameter the sweep's ``friction_scale`` multiplies), ``sweep_params`` (sweep
    dimension -> parameter of this effect that it sets), ``state_estimates`` (per own
    state, the data derivative that starts it: ``"xdd"``, the carriage acceleration),
    ``default_values`` (its values in the built-in parameter set; None: not in it) and
    ``default_rationale`` (parameter -> why that default).
    """

    name: ClassVar[str] = ""
    meaning: ClassVar[str] = ""
    entry: ClassVar[str] = "joint_torque"
    params: ClassVar[tuple[EffectParamSpec, ...]] = ()
    null: ClassVar[dict[str, float]] = {}
    start: ClassVar[dict[str, float]] = {}
    quick: ClassVar[tuple[str, ...] | None] = None
    fit_lower: ClassVar[dict[str, float]] = {}
    fit_upper: ClassVar[dict[str, float]] = {}
    n_states: ClassVar[int] = 0
    needs: ClassVar[str] = "alpha"
    max_step: ClassVar[float | None] = None
    identifiable: ClassVar[bool] = True
    why_not: ClassVar[str] = ""
    magnitudes: ClassVar[tuple[dict[str, float], dict[str, float]] | None] = None
    excited_in: ClassVar[tuple[str, ...]] = ()
    kind_magnitudes: ClassVar[dict[str, tuple[dict[str, float], dict[str, float]]]] = {}
    margin: ClassVar[EffectMargin | None] = None
    jump_param: ClassVar[str | None] = None
    friction_scale: ClassVar[str | None] = None
    sweep_params: ClassVar[dict[str, str]] = {}
    state_estimates: ClassVar[tuple[str, ...]] = ()
    default_values: ClassVar[dict[str, float] | None] = None
    default_rationale: ClassVar[dict[str, str]] = {}

    def test_values(self, magnitude: int, kind: str | None = None) -> dict[str, float]:
        """The effect's parameter values when it is hidden in a test run.

        Parameters
        ----------
        magnitude : int
            0 (clear) or 1 (subtle).
        kind : str, optional
            The kind of run (``"hanging"``, ``"freeswing"``, ...): ``kind_magnitudes``
            where it has the kind, else ``magnitudes`` (None: ``magnitudes``).

        Raises
        ------
        ParameterError
            The effect has no test magnitudes.
        """
        own = self.kind_magnitudes.get(kind) if kind is not None else None
        if own is not None:
            return dict(own[magnitude])
        if self.magnitudes is None:
            raise ParameterError(f"effect {self.name!r} has no test magnitudes (its class "
                                 f"sets no 'magnitudes')")
        return dict(self.magnitudes[magnitude])

    def joint_torque(self, alpha: ca.SX, alpha_dot: ca.SX, theta: dict[str, ca.SX]) -> ca.SX:
        """Joint torque of the effect [N m] (positive opposes positive alpha_dot)."""
        return ca.SX(0)

    def modify_params(self, p: dict[str, ca.SX], theta: dict[str, ca.SX]) -> dict[str, ca.SX]:
        """Nominal parameters (``g, a, m, T1, ...`` by name) as the effect changes them."""
        return p

    def command(self, u: ca.SX, X: ca.SX, z: ca.SX, p: dict[str, ca.SX],
                theta: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
        """Input path: ``(u_eff, z_dot)``.

        ``u_eff`` is the command that, put into the first-order loop (3), gives the
        carriage acceleration the effect produces, ``(u_eff - x_dot)/T1``; ``z`` are the
        effect's own ``n_states`` states and ``z_dot`` their derivatives.
        """
        return u, ca.SX(0, 1)

    def measure(self, alpha: ca.SX, x: ca.SX, theta: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
        """Measured ``(alpha, x)`` from the true ones."""
        return alpha, x

    def shift(self, theta: dict[str, float]) -> float:
        """Time shift of the input signal [s] (entry ``"input_signal"``)."""
        return 0.0

    def starts(self, evidence: dict[str, float]) -> list[dict[str, float]]:
        """Starting guesses of a fit (several for a multi-start), from data evidence
        such as quantiles of |u| (keys ``u_abs_q50`` ...); default: ``start``."""
        return [dict(self.start)]

    def explain(self, values: dict[str, float], evidence: dict[str, float]) -> str:
        """One plain-language sentence: what the fitted effect means for these data."""
        vals = ", ".join(f"{k} = {v:.4g}" for k, v in values.items())
        return f"{self.meaning} ({vals})"


class JointViscous(Effect):
    name = "joint_viscous"
    meaning = "viscous damping in the pendulum joint, tau = b * alpha_dot"
    params = (EffectParamSpec("b", 2e-3, "N m s/rad", 0.0, 10.0, "viscous friction coefficient"),)
    null = {"b": 0.0}
    start = {"b": 0.0}
    excited_in = ("hanging", "freeswing", "upright_none", "upright_observer")
    magnitudes = ({"b": 6e-3}, {"b": 2e-3})
    friction_scale = "b"
    default_values = {"b": 2e-3}
    default_rationale = {"b": "ball-bearing joint: the free swing decays over many "
                              "periods (damping time m a^2 / b)"}

    def joint_torque(self, alpha, alpha_dot, theta):
        return theta["b"] * alpha_dot

    def explain(self, values, evidence):
        J = evidence.get("J", float("nan"))
        return (f"the residual acceleration falls with the angular velocity (slope "
                f"{evidence.get('acc_slope', float('nan')):.3g} 1/s; fitted -b/(m a^2) = "
                f"{-values['b'] / J:.3g} 1/s): viscous damping in the joint, "
                f"b = {values['b']:.3g} N m s/rad")


class JointCoulomb(Effect):
    name = "joint_coulomb"
    meaning = "dry (Coulomb) friction in the joint, smoothed: tau = m_R0 tanh(alpha_dot/epsilon)"
    params = (
        EffectParamSpec("m_R0", 1e-2, "N m", 0.0, 10.0, "amplitude of the dry friction torque"),
        EffectParamSpec("epsilon", 0.05, "rad/s", 1e-6, 10.0,
                        "steepness of the smoothed sign at alpha_dot = 0"),
    )
    null = {"m_R0": 0.0}
    start = {"m_R0": 0.0, "epsilon": 0.05}
    quick = ("m_R0",)
    # below a few mrad/s the smoothed sign makes the ODE too stiff for a fixed-step fit
    fit_lower = {"epsilon": 5e-3}
    excited_in = ("hanging", "freeswing", "upright_none", "upright_observer")
    magnitudes = ({"m_R0": 0.01, "epsilon": 0.05}, {"m_R0": 0.003, "epsilon": 0.05})
    margin = EffectMargin("m_R0", 0.0, 0.5, "N m", "dry friction torque in the joint")
    jump_param = "m_R0"
    friction_scale = "m_R0"
    sweep_params = {"epsilon": "epsilon"}
    default_values = {"m_R0": 1e-2, "epsilon": 0.05}
    default_rationale = {"m_R0": "dry friction of about 1 % of the gravity torque m g a",
                         "epsilon": "smooth sign with 0.05 rad/s steepness (epsilon << 1 "
                                    "as in (2))"}

    def joint_torque(self, alpha, alpha_dot, theta):
        return theta["m_R0"] * ca.tanh(alpha_dot / theta["epsilon"])

    def starts(self, evidence):
        """From zero and from the residual acceleration jump across alpha_dot = 0
        (``m_R0 = J |jump| / 2``): from zero alone, a quick fit with the given viscous
        value freed beside it stayed at m_R0 = 3e-17 on a real 5 s swing whose dry
        friction an independent fit puts at 1.2e-3 N m."""
        out = [dict(self.start)]
        J, jump = evidence.get("J"), evidence.get("acc_jump")
        if J is not None and jump is not None and math.isfinite(J * jump) and J * jump != 0:
            out.append({**self.start, "m_R0": float(min(abs(J * jump) / 2, 1.0))})
        return out

    def explain(self, values, evidence):
        J = evidence.get("J", float("nan"))
        return (f"the residual acceleration jumps by {evidence.get('acc_jump', float('nan')):.3g}"
                f" rad/s^2 across alpha_dot = 0 (fitted -2 m_R0/(m a^2) = "
                f"{-2 * values['m_R0'] / J:.3g} rad/s^2): dry friction in the joint, "
                f"m_R0 = {values['m_R0']:.3g} N m")


class JointStribeck(Effect):
    name = "joint_stribeck"
    meaning = ("break-away (Stribeck) friction peak at low speed, tau = sqrt(2e) dF "
               "exp(-(alpha_dot/v_St)^2) alpha_dot/v_St")
    params = (
        EffectParamSpec("dF", 5e-3, "N m", 0.0, 10.0,
                        "break-away torque above the Coulomb level, F_brk - F_C"),
        EffectParamSpec("v_St", 0.1, "rad/s", 1e-3, 10.0, "Stribeck velocity"),
    )
    null = {"dF": 0.0}
    start = {"dF": 0.0, "v_St": 0.1}
    quick = ("dF",)
    fit_lower = {"v_St": 1e-2}
    # no free-swing magnitudes: a free swing passes the low speeds where it acts only at
    # its turning points, so even dF = 0.1 N m (ten times the dry friction of the default
    # rig) leaves a residual 1.0..2.6 times the noise and the amplitude after 28 s 0.003
    # rad smaller (python analyses/freeswing_magnitudes.py --effect joint_stribeck
    # --values '{"dF": 0.1, "v_St": 0.1}' --seeds 103000 103001 103002 103100)
    excited_in = ("hanging", "freeswing", "upright_none", "upright_observer")
    magnitudes = ({"dF": 0.015, "v_St": 0.1}, {"dF": 0.005, "v_St": 0.1})
    jump_param = "dF"

    def joint_torque(self, alpha, alpha_dot, theta):
        s = alpha_dot / theta["v_St"]
        return ca.sqrt(2 * ca.exp(1)) * theta["dF"] * ca.exp(-s * s) * s

    def explain(self, values, evidence):
        return (f"extra friction concentrated at low angular velocity (peak "
                f"{values['dF']:.3g} N m near |alpha_dot| = {values['v_St']:.3g} rad/s; "
                f"residual acceleration jump at alpha_dot = 0: "
                f"{evidence.get('acc_jump', float('nan')):.3g} rad/s^2): Stribeck "
                f"(break-away) friction in the joint")


class JointQuadraticDrag(Effect):
    name = "joint_quadratic_drag"
    meaning = "aerodynamic drag of the arm, tau = c alpha_dot |alpha_dot|"
    params = (EffectParamSpec("c", 1e-3, "N m s^2/rad^2", 0.0, 10.0,
                              "quadratic drag coefficient"),)
    null = {"c": 0.0}
    start = {"c": 0.0}
    excited_in = ("hanging", "freeswing")
    magnitudes = ({"c": 0.04}, {"c": 0.01})
    # free swing: the swing rate reaches 8.2 rad/s, so the hanging run's c = 0.04 N m s^2
    # brakes a 2.4 rad swing to 0.65 rad within 3 s and 0.04 rad within 9 s (at 8.2 rad/s
    # its torque c alpha_dot^2 = 2.7 N m exceeds the gravity torque m g a = 1.23 N m);
    # c = 1e-4 N m s^2, the order of the air drag of a 0.5 m arm with an end mass, leaves
    # 0.64 rad after 28 s against 0.76 rad without drag and a residual 44..103 times the
    # noise level; c = 3e-6 leaves 1.7..3.9 times the noise, c = 1e-6 1.1..1.7 times (the
    # noise floor of diagnose is 1.1): python analyses/freeswing_magnitudes.py
    kind_magnitudes = {"freeswing": ({"c": 1e-4}, {"c": 3e-6})}

    def joint_torque(self, alpha, alpha_dot, theta):
        return theta["c"] * alpha_dot * ca.fabs(alpha_dot)

    def explain(self, values, evidence):
        return (f"damping that grows with the square of the angular velocity (fitted "
                f"c = {values['c']:.3g} N m s^2): air drag on the arm")


class InputDelay(Effect):
    name = "input_delay"
    meaning = "dead time between the velocity command and the carriage, u(t - d)"
    entry = "input_signal"
    needs = "input"
    params = (EffectParamSpec("d", 0.01, "s", 0.0, 0.5, "dead time of the command"),)
    null = {"d": 0.0}
    start = {"d": 0.01}
    fit_upper = {"d": 0.2}
    excited_in = ("hanging", "upright_none", "upright_observer")
    magnitudes = ({"d": 0.02}, {"d": 0.005})
    # observer-based compensation tolerates far less actuator dynamics than the
    # uncompensated loop
    kind_magnitudes = {"upright_observer": ({"d": 0.003}, {"d": 0.0015})}
    margin = EffectMargin("d", 0.0, 0.12, "s", "dead time of the command", always=True)

    def shift(self, theta):
        return float(theta["d"])

    def starts(self, evidence):
        return [{"d": 0.004}, {"d": 0.03}]

    def explain(self, values, evidence):
        lag = evidence.get("xcorr_peak_lag_s")
        where = (f"the residual-input cross-correlation peaks at lag {lag * 1e3:.3g} ms; "
                 if lag is not None and lag == lag else "")
        return (f"{where}the model responds {values['d'] * 1e3:.3g} ms too early: dead "
                f"time in the command path")


class ActuatorLag(Effect):
    name = "actuator_lag"
    meaning = "the velocity loop is slower or faster than (3) says: time constant r * T1"
    entry = "parameters"
    needs = "input"
    params = (EffectParamSpec("r", 1.5, "1", 0.1, 10.0,
                              "ratio of the true velocity-loop time constant to T1"),)
    null = {"r": 1.0}
    start = {"r": 1.0}
    excited_in = ("hanging", "upright_none", "upright_observer")
    magnitudes = ({"r": 2.0}, {"r": 1.3})
    # the balancing loop must survive them (a velocity loop twice as slow loses it)
    kind_magnitudes = {"upright_none": ({"r": 1.3}, {"r": 1.15}),
                       "upright_observer": ({"r": 1.15}, {"r": 1.07})}

    def modify_params(self, p, theta):
        return {**p, "T1": p["T1"] * theta["r"]}

    def explain(self, values, evidence):
        return (f"the carriage follows the command with a time constant {values['r']:.3g} "
                f"times T1: the velocity loop is {'slower' if values['r'] > 1 else 'faster'} "
                f"than modelled (same as refitting T1)")


class ActuatorSecondOrder(Effect):
    name = "actuator_second_order"
    meaning = ("second-order velocity loop, T1 T2 x''' + T1 x'' + x' = u (an extra pole "
               "or a resonance of the drive)")
    entry = "command"
    needs = "input"
    n_states = 1  # z = carriage acceleration
    params = (EffectParamSpec("T2", 0.01, "s", 1e-3, 1.0,
                              "second time constant of the velocity loop"),)
    start = {"T2": 0.01}
    fit_lower = {"T2": 2e-3}
    excited_in = ("hanging", "upright_none", "upright_observer")
    magnitudes = ({"T2": 0.02}, {"T2": 0.006})
    kind_magnitudes = {"upright_none": ({"T2": 0.01}, {"T2": 0.004}),
                       "upright_observer": ({"T2": 0.004}, {"T2": 0.002})}
    margin = EffectMargin("T2", 1e-3, 0.2, "s", "second time constant of the velocity loop",
                          always=True)
    state_estimates = ("xdd",)

    def starts(self, evidence):
        return [{"T2": 0.005}, {"T2": 0.03}]

    def command(self, u, X, z, p, theta):
        xdd = z[0]
        zdot = ((u - X[3]) / p["T1"] - xdd) / theta["T2"]
        # the equivalent command of (3) that gives the acceleration z
        return X[3] + p["T1"] * xdd, zdot

    def explain(self, values, evidence):
        return (f"the carriage acceleration lags the command by a second time constant "
                f"T2 = {values['T2'] * 1e3:.3g} ms: the velocity loop is of second order")


class VelocitySaturation(Effect):
    name = "velocity_saturation"
    meaning = "the commanded velocity is clipped at +-v_sat by the drive"
    entry = "command"
    needs = "input"
    params = (EffectParamSpec("v_sat", 1.0, "m/s", 1e-3, 100.0, "velocity limit"),)
    null = {"v_sat": 100.0}
    excited_in = ("hanging",)
    magnitudes = ({"v_sat": 0.18}, {"v_sat": 0.25})
    margin = EffectMargin("v_sat", 5.0, 0.01, "m/s", "velocity limit of the drive")

    def starts(self, evidence):
        q = [evidence.get(k) for k in ("u_abs_q95", "u_abs_q80")]
        return [{"v_sat": max(float(v), 2e-3)} for v in q if v is not None and v > 0] or \
            [{"v_sat": 1.0}]

    def command(self, u, X, z, p, theta):
        return ca.fmin(ca.fmax(u, -theta["v_sat"]), theta["v_sat"]), ca.SX(0, 1)

    def explain(self, values, evidence):
        return (f"the carriage does not follow commands beyond +-{values['v_sat']:.3g} m/s: "
                f"velocity saturation of the drive")


class AccelerationLimit(Effect):
    name = "acceleration_limit"
    meaning = "the carriage acceleration of the velocity loop is limited to +-a_max"
    entry = "command"
    needs = "input"
    params = (EffectParamSpec("a_max", 5.0, "m/s^2", 1e-2, 1000.0, "acceleration limit"),)
    null = {"a_max": 1000.0}
    # the clip acts on the state x_dot within each sample interval: at 200 Hz, one RK4
    # step per sample left x 1.8 times its noise from the exact solution, 0.5 ms steps
    # 0.013 times (python analyses/integration_error.py)
    max_step = 0.5e-3
    excited_in = ("hanging",)
    magnitudes = ({"a_max": 0.8}, {"a_max": 1.2})

    def starts(self, evidence):
        q = [evidence.get(k) for k in ("xdd_abs_q95", "xdd_abs_q80")]
        return [{"a_max": max(float(v), 2e-2)} for v in q if v is not None and v > 0] or \
            [{"a_max": 5.0}]

    def command(self, u, X, z, p, theta):
        xdd = (u - X[3]) / p["T1"]
        lim = ca.fmin(ca.fmax(xdd, -theta["a_max"]), theta["a_max"])
        return X[3] + p["T1"] * lim, ca.SX(0, 1)

    def explain(self, values, evidence):
        return (f"the carriage acceleration saturates at +-{values['a_max']:.3g} m/s^2: "
                f"current or acceleration limit of the drive")


class RodInertia(Effect):
    name = "rod_inertia"
    meaning = ("the effective length J/(m_p l_c) of the real arm differs from a "
               "(rod inertia): a_eff = r a, with m a^2 kept")
    entry = "parameters"
    params = (EffectParamSpec("r", 1.1, "1", 0.2, 5.0, "ratio a_eff / a"),)
    null = {"r": 1.0}
    start = {"r": 1.0}
    excited_in = ("hanging", "freeswing", "upright_none", "upright_observer")
    magnitudes = ({"r": 1.1}, {"r": 1.03})

    def modify_params(self, p, theta):
        # a physical pendulum moves like a point mass at a_eff; m a^2 (= J) stays
        return {**p, "a": p["a"] * theta["r"], "m": p["m"] / theta["r"] ** 2}

    def explain(self, values, evidence):
        r = values["r"]
        return (f"the swing period is off by {100 * (r ** 0.5 - 1):+.3g} %: the effective "
                f"length is {r:.4g} a (rod inertia or the centre of mass elsewhere)")


class AngleOffset(Effect):
    name = "angle_offset"
    meaning = "encoder zero offset, alpha_measured = alpha + d_alpha"
    entry = "measurement"
    params = (EffectParamSpec("d_alpha", 0.01, "rad", -0.5, 0.5, "angle offset"),)
    null = {"d_alpha": 0.0}
    start = {"d_alpha": 0.0}
    excited_in = ("hanging", "freeswing", "upright_none", "upright_observer")
    magnitudes = ({"d_alpha": 0.01}, {"d_alpha": 0.002})

    def measure(self, alpha, x, theta):
        return alpha + theta["d_alpha"], x

    def explain(self, values, evidence):
        return (f"a constant bias of {values['d_alpha']:.3g} rad in the measured angle "
                f"(mean alpha residual {evidence.get('mean_resid_alpha', float('nan')):.3g} "
                f"rad, asymmetric swing): encoder zero offset")


class PositionOffset(Effect):
    name = "position_offset"
    meaning = "carriage position sensor offset, x_measured = x + d_x"
    entry = "measurement"
    params = (EffectParamSpec("d_x", 0.01, "m", -1.0, 1.0, "position offset"),)
    null = {"d_x": 0.0}
    start = {"d_x": 0.0}
    needs = "x"
    magnitudes = ({"d_x": 0.05}, {"d_x": 0.01})
    identifiable = False
    why_not = ("x enters (5) only through its derivatives: a constant offset of the "
               "measured position equals a shift of the estimated x(0)")

    def measure(self, alpha, x, theta):
        return alpha, x + theta["d_x"]


class AngleScale(Effect):
    name = "angle_scale"
    meaning = "encoder scale error, alpha_measured = k_alpha * alpha"
    entry = "measurement"
    params = (EffectParamSpec("k_alpha", 1.01, "1", 0.5, 2.0, "angle scale factor"),)
    null = {"k_alpha": 1.0}
    start = {"k_alpha": 1.0}
    excited_in = ("hanging", "freeswing")
    magnitudes = ({"k_alpha": 1.02}, {"k_alpha": 1.005})

    def measure(self, alpha, x, theta):
        return theta["k_alpha"] * alpha, x

    def explain(self, values, evidence):
        return (f"the measured angle is {values['k_alpha']:.4g} times the true one: "
                f"encoder scale (counts per revolution) error")


class JointTorqueFunction(Effect):
    """A joint-torque effect made from a plain function ``tau(alpha, alpha_dot, theta)``."""

    def __init__(self, name, meaning, params, fn, null=None, start=None):
        # instance attributes shadow the class defaults (frozen dataclass: use object)
        object.__setattr__(self, "_fn", fn)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "meaning", meaning)
        object.__setattr__(self, "params", tuple(params))
        object.__setattr__(self, "null", dict(null or {}))
        object.__setattr__(self, "start", dict(start or {}))

    def joint_torque(self, alpha, alpha_dot, theta):
        return self._fn(alpha, alpha_dot, theta)


def joint_torque_effect(name: str, meaning: str, params: Sequence[EffectParamSpec],
                        null: dict[str, float] | None = None,
                        start: dict[str, float] | None = None
                        ) -> Callable[[Callable[..., Any]], "JointTorqueFunction"]:
    """Decorator: a joint-torque effect written as one small function.

    The decorated name is bound to the effect (a :class:`JointTorqueFunction`); add it
    to a library with :meth:`EffectLibrary.with_effects`.

    Parameters
    ----------
    name, meaning : str
        Effect name (new) and one-line physical meaning.
    params : sequence of EffectParamSpec
        Its parameters with units and bounds.
    null, start : dict, optional
        Parameter values where the effect vanishes; starting guesses of a fit.

    Examples
    --------
    >>> from workbench.model.effects import EffectParamSpec
    >>> @joint_torque_effect("joint_cubic", "cubic damping, tau = c3 alpha_dot^3",
    ...                      [EffectParamSpec("c3", 0.0, "N m s^3", 0.0, 1.0, "coefficient")],
    ...                      null={"c3": 0.0})
    ... def cubic(alpha, alpha_dot, theta):
    ...     return theta["c3"] * alpha_dot ** 3
    >>> DEFAULT_LIBRARY.with_effects(cubic).get("joint_cubic").meaning
    'cubic damping, tau = c3 alpha_dot^3'
    """
    def wrap(fn: Callable[..., Any]) -> JointTorqueFunction:
        return JointTorqueFunction(name, meaning, params, fn, null, start)
    return wrap


class EffectLibrary:
    """An immutable set of effects, looked up by name.

    The model (:func:`workbench.model.plant.plant`), the parameter sets, the truth runs
    and the ranking receive a library explicitly (a ``library=`` argument, default
    :data:`DEFAULT_LIBRARY`); a library is never changed in place:
    :meth:`with_effects` returns a new one. Two libraries are equal when they hold the
    same effects in the same order: instances of the same class without state of their
    own count as the same effect, any other instance only as itself (so cached models
    are shared between equal libraries, also after a copy or a trip through pickle).

    Parameters
    ----------
    effects : iterable of Effect
        Effect instances with distinct names.

    Raises
    ------
    ParameterError
        An effect without a name, with an unknown entry point, or a name twice.

    Examples
    --------
    >>> lib = EffectLibrary([JointViscous()])
    >>> lib.names()
    ['joint_viscous']
    >>> "joint_viscous" in lib, "joint_coulomb" in lib
    (True, False)
    """

    __slots__ = ("_effects", "_key")

    def __init__(self, effects: Iterable[Effect] = ()):
        effs: dict[str, Effect] = {}
        for e in effects:
            if not isinstance(e, Effect):
                raise ParameterError(f"effect {e!r} has type {type(e).__name__}; expected an "
                                     f"Effect instance")
            if not e.name:
                raise ParameterError(f"effect {e!r} has no name")
            if e.entry not in ENTRIES:
                raise ParameterError(f"effect {e.name!r} has entry {e.entry!r}; expected "
                                     f"one of {ENTRIES}")
            if e.name in effs:
                raise ParameterError(f"an effect named {e.name!r} is already in the library")
            effs[e.name] = e
        object.__setattr__(self, "_effects", effs)
        object.__setattr__(self, "_key", tuple(
            (n, type(e) if not vars(e) else id(e)) for n, e in effs.items()))

    def __setattr__(self, name, value):
        raise AttributeError("an EffectLibrary is immutable; use with_effects")

    def __reduce__(self):
        return (EffectLibrary, (tuple(self._effects.values()),))

    def get(self, name: str) -> Effect:
        """The effect called ``name``.

        Raises
        ------
        ParameterError
            No such effect; the message lists the known ones.
        """
        try:
            return self._effects[name]
        except (KeyError, TypeError):
            raise ParameterError(
                f"unknown effect {name!r}; known effects: {self.names()}") from None

    def names(self) -> list[str]:
        """Names of the library's effects, sorted."""
        return sorted(self._effects)

    def effects(self) -> tuple[Effect, ...]:
        """The effects in the order they were given."""
        return tuple(self._effects.values())

    def with_effects(self, *effects: Effect) -> "EffectLibrary":
        """A new library: this one's effects and ``effects`` (whose names must be new).

        Raises
        ------
        ParameterError
            A name the library already has.
        """
        return EffectLibrary([*self._effects.values(), *effects])

    def __contains__(self, name: object) -> bool:
        return name in self._effects

    def __len__(self) -> int:
        return len(self._effects)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, EffectLibrary) and other._key == self._key

    def __hash__(self) -> int:
        return hash(self._key)

    def __repr__(self) -> str:
        return f"EffectLibrary({self.names()})"


#: The workbench's library of effects.
DEFAULT_LIBRARY = EffectLibrary([
    JointViscous(), JointCoulomb(), JointStribeck(), JointQuadraticDrag(), InputDelay(),
    ActuatorLag(), ActuatorSecondOrder(), VelocitySaturation(), AccelerationLimit(),
    RodInertia(), AngleOffset(), PositionOffset(), AngleScale()])


__all__ = ["AccelerationLimit", "ActuatorLag", "ActuatorSecondOrder", "AngleOffset", "AngleScale",
           "DEFAULT_LIBRARY", "ENTRIES", "Effect", "EffectLibrary", "EffectMargin",
           "EffectParamSpec", "InputDelay", "JointCoulomb", "JointQuadraticDrag",
           "JointStribeck", "JointTorqueFunction", "JointViscous", "PositionOffset",
           "RodInertia", "VelocitySaturation", "joint_torque_effect"]
