"""Robustness of the design to the model error: truth against nominal, margins.

:func:`robustness` compares the closed loop on the nominal plant (the parameter set the
controller and observer are designed from, with its own effects) and on a truth plant
(a parameter file, e.g. the one ``workbench diagnose`` writes): swing-up success,
hand-over time, rail use, tracking errors. It then finds, for dead time, extra lag,
dry friction, a velocity limit and parameter errors (and every other effect of the truth
with a margin, :attr:`~workbench.model.effects.Effect.margin`), the value the loop
tolerates, one effect at a time on the nominal plant, by bisection in closed-loop simulation: the largest (or, for a
limit, the smallest) value for which the 12-s tracking run neither diverges nor has a
maximum tracking error above ``error_factor`` (2) times the nominal run's. For the dead
time and the second-order lag it also gives the margins of the linearised loop
(:mod:`workbench.robust.linear`), for the state-feedback and the observer-based loop.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any
from collections.abc import Sequence

from tqdm import tqdm

from workbench.errors import OptionError
from types import MappingProxyType

from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import Parameters
from workbench.robust.augmented import lag_certificate
from workbench.robust.linear import DEFAULT_ANGLES, lag_margin, linear_delay_margins
from workbench.robust.results import (
    LinearMargins, Margin, MarginsCompared, RobustnessSummary, SwingupMetrics, TrackingMetrics,
)
from workbench.sim.runs import simulate_swingup, track
from workbench.validate import check_seed, check_type
from workbench.sim.planner import paper_trajectory
from workbench.status import RunStatus
from workbench.protocol import ResultProtocol

if TYPE_CHECKING:      # annotations only
    from workbench.sim.planner import Trajectory


@dataclass(frozen=True)
class MarginSpec:
    """How to vary one quantity of the truth for a margin.

    ``kind`` ``"effect"``: the effect ``name`` with parameter ``param`` set to the value;
    ``"ratio"``: the plant parameter ``param`` multiplied by the value. The search runs
    from ``good`` (the nominal value, tolerated) towards ``bad``.
    """

    name: str
    param: str
    kind: str
    good: float
    bad: float
    unit: str
    meaning: str


#: The margins of plant parameters (the effects' margins are their classes',
#: :attr:`~workbench.model.effects.Effect.margin`), ``key`` -> spec; all always computed.
RATIO_SPECS: MappingProxyType = MappingProxyType({
    "a_ratio_up": MarginSpec("a", "a", "ratio", 1.0, 3.0, "x nominal",
                             "true length / nominal length (longer)"),
    "a_ratio_down": MarginSpec("a", "a", "ratio", 1.0, 0.3, "x nominal",
                               "true length / nominal length (shorter)"),
    "T1_ratio": MarginSpec("T1", "T1", "ratio", 1.0, 10.0, "x nominal",
                           "true / nominal velocity-loop time constant"),
})


def margin_specs(library: EffectLibrary = DEFAULT_LIBRARY) -> dict[str, MarginSpec]:
    """The quantities the margins are found for, ``key`` -> spec: every effect of
    ``library`` that has a :attr:`~workbench.model.effects.Effect.margin` (key: its
    name), then :data:`RATIO_SPECS`.

    Parameters
    ----------
    library : EffectLibrary
        Whose effects' margins.

    Returns
    -------
    dict of str to MarginSpec
    """
    out = {e.name: MarginSpec(e.name, e.margin.param, "effect", e.margin.good, e.margin.bad,
                              e.margin.unit, e.margin.meaning)
           for e in library.effects() if e.margin is not None}
    out.update(RATIO_SPECS)
    return out


def always_margins(library: EffectLibrary = DEFAULT_LIBRARY) -> tuple[str, ...]:
    """The margins computed for every truth: the effects whose margin is marked
    ``always`` and the plant parameters' (the others when the truth has the effect).

    Parameters
    ----------
    library : EffectLibrary
        Whose effects' margins.

    Returns
    -------
    tuple of str
        Keys of :func:`margin_specs`.
    """
    return tuple(e.name for e in library.effects() if e.margin is not None
                 and e.margin.always) + tuple(RATIO_SPECS)


#: The margins of the default library (:func:`margin_specs`).
MARGIN_SPECS: MappingProxyType = MappingProxyType(margin_specs())
#: Margins always computed with the default library (the others when the truth has the
#: effect).
ALWAYS = always_margins()


@dataclass
class RobustnessResult(ResultProtocol):
    """What :func:`robustness` found; ``summary.to_dict()`` is the JSON of ``workbench
    robustness``.

    Attributes
    ----------
    summary : RobustnessSummary
    runs : dict
        Kept runs by name (none so far).
    """

    summary: RobustnessSummary
    runs: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The summary's JSON (``workbench robustness --json``)."""
        return self.summary.to_dict()

    def text(self) -> str:
        """The summary in plain text."""
        return self.summary.text()

    def plot(self, ax: Any = None) -> Any:
        """The summary's figure (:meth:`RobustnessSummary.plot`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        return self.summary.plot(ax)


def _variant(base: Parameters, spec: MarginSpec, value: float) -> Parameters:
    if spec.kind == "ratio":
        return base.replace(**{spec.param: base.plant[spec.param] * value})
    out = base.copy()
    vals = dict(out.effects.get(spec.name, {}))
    vals[spec.param] = value
    out.set_effect(spec.name, vals)
    return out


def _check_params(x, name) -> Parameters:
    return check_type(x, Parameters, f"{name} must be a workbench Parameters set")


def _run_metrics(nominal, truth, traj, mode, seed) -> TrackingMetrics:
    r = track(nominal, traj, compensation=mode, seed=seed, truth=truth)
    return TrackingMetrics(status=r.status, message=r.message,
                           max_tracking_error=r.info["max_tracking_error"],
                           rms_tracking_error=r.info["rms_tracking_error"],
                           max_abs_x=r.info["max_abs_x"])


def _swingup_metrics(nominal, truth, seed) -> SwingupMetrics:
    r = simulate_swingup(nominal, seed=seed, truth=truth)
    return SwingupMetrics(success=r.status == RunStatus.OK and r.info["t_switch"] is not None,
                          status=r.status, message=r.message,
                          handover_time_s=r.info["t_switch"], max_abs_x=r.info["max_abs_x"],
                          rail_half_length=r.info["rail_half_length"])


def find_margin(nominal: Parameters, spec: MarginSpec, mode: str, traj: Trajectory, seed: int,
                reference_error: float, error_factor: float = 2.0, rtol: float = 0.02,
                max_iter: int = 12) -> Margin:
    """The value of one quantity the loop tolerates, by bisection in simulation.

    A value is tolerated when the tracking run on the nominal plant with that value
    does not diverge and its maximum tracking error stays below ``error_factor`` times
    ``reference_error``. The start value ``spec.good`` is tested first: a loop that
    fails already there has no margin (``tolerated`` None), not one of ``spec.good``.

    Parameters
    ----------
    nominal : Parameters
        The design and the nominal plant the quantity is varied on.
    spec : MarginSpec
        The quantity (its unit is ``spec.unit``).
    mode : {"none", "observer"}
        Compensation of the tracking runs.
    traj : Trajectory
        Reference of the tracking runs.
    seed : int
        Noise seed of every run.
    reference_error : float
        Max tracking error of the nominal run [m].
    error_factor : float
        Tolerated error as a multiple of ``reference_error`` [-].
    rtol : float
        Relative tolerance of the bisection [-].
    max_iter : int
        Most bisection steps.

    Returns
    -------
    Margin
        ``tolerated`` (the last tolerated value; None when not even ``spec.good`` is),
        ``failed_at`` (the first failing one seen, None when even ``spec.bad`` is
        tolerated), ``failure`` (why it failed), ``bounded`` (True when the search limit
        itself was tolerated), ``unit``, ``evaluations``, ``method``.
    """
    def test(v):
        m = _run_metrics(nominal, _variant(nominal, spec, v), traj, mode, seed)
        if m.status != RunStatus.OK:
            return False, f"{m.status}: {m.message}"
        if not m.max_tracking_error <= error_factor * reference_error:
            return False, (f"max tracking error {1e3 * m.max_tracking_error:.3g} mm > "
                           f"{error_factor:g} x nominal {1e3 * reference_error:.3g} mm")
        return True, ""

    good, bad = spec.good, spec.bad
    out = {"unit": spec.unit, "meaning": spec.meaning, "mode": mode,
           "method": (f"bisection in closed-loop simulation (12-s tracking, compensation "
                      f"{mode!r}, seed {seed}): tolerated = no divergence and max tracking "
                      f"error <= {error_factor:g} x the nominal run's; relative tolerance "
                      f"{rtol:g}")}
    ok, why = test(good)
    if not ok:
        return Margin(**out, tolerated=None, failed_at=good, bounded=False,
                      failure=f"not tolerated even at {spec.param} = {good:g} {spec.unit} "
                              f"(the search's start): {why}", evaluations=1)
    ok, why = test(bad)
    n = 2
    if ok:
        return Margin(**out, tolerated=bad, failed_at=None, failure=None, bounded=True,
                      evaluations=n)
    for _ in range(max_iter):
        if abs(bad - good) <= rtol * max(abs(good), abs(bad)):
            break
        mid = 0.5 * (good + bad)
        ok_m, why_m = test(mid)
        n += 1
        if ok_m:
            good = mid
        else:
            bad, why = mid, why_m
    return Margin(**out, tolerated=good, failed_at=bad, failure=why, bounded=False,
                  evaluations=n)


def robustness(nominal: Parameters | None = None, truth: Parameters | None = None, seed: int = 0,
               modes: Sequence[str] = ("none", "observer"), margins: Sequence[str] | None = None,
               angles: Sequence[float] | None = None, error_factor: float = 2.0, rtol: float = 0.02,
               progress: bool = False, certify_lag: bool = False) -> RobustnessResult:
    """Swing-up and tracking with the truth against the nominal plant, and the margins.

    Parameters
    ----------
    nominal : Parameters, optional
        The design model (controller, observer) and the nominal plant (default set).
    truth : Parameters, optional
        The simulated rig's plant (default: ``nominal``).
    seed : int
        Noise seed of every run (the same for all, so differences come from the plant).
    modes : sequence of {"none", "observer"}
        Compensation modes analysed (the GP needs training data of its own).
    margins : sequence of str, optional
        Keys of :func:`margin_specs` of the nominal set's library (default
        :func:`always_margins` plus the truth's effects that have a margin).
    angles : sequence of float, optional
        Frozen angles of the linearised margins (default
        :data:`workbench.robust.linear.DEFAULT_ANGLES`).
    error_factor, rtol : float
        Failure criterion (error above ``error_factor`` x nominal) and the bisection's
        relative tolerance [-].
    progress : bool
        Show a progress bar over the margin searches.
    certify_lag : bool
        When the truth has ``actuator_second_order``: certify the augmented linear
        family (:func:`workbench.robust.augmented.lag_certificate`, slow) and say
        whether the certified range shrinks (key ``lag_certificate``).

    Returns
    -------
    RobustnessResult
        ``summary`` (:class:`~workbench.robust.results.RobustnessSummary`) with ``nominal`` and ``truth`` (swing-up and tracking metrics per
        mode), ``margins`` (per quantity and mode: tolerated value, how it was found,
        the truth's value and whether it lies inside), ``delay_margin_s``
        (``simulated``, ``linearised_state_feedback``, ``linearised_observer_based``),
        ``lag_margin_T2_s`` (the same for the second time constant), ``agreement``
        (words), ``seed``, ``runtime_s``.
    """
    t0 = _time.perf_counter()
    nom = Parameters.default() if nominal is None else _check_params(nominal, "nominal")
    tru = nom if truth is None else _check_params(truth, "truth")
    seed = check_seed(seed)
    modes = tuple(modes)
    bad = [m for m in modes if m not in ("none", "observer")]
    if bad or not modes:
        raise OptionError(f"modes {list(modes)}: expected a non-empty subset of "
                          "['none', 'observer']")
    specs = margin_specs(nom.library)
    always = always_margins(nom.library)
    if margins is None:
        keys = list(always) + [k for k in specs if k not in always
                               and specs[k].name in tru.effects]
    else:
        keys = list(margins)
        unknown = [k for k in keys if k not in specs]
        if unknown:
            raise OptionError(f"unknown margin(s) {unknown}; expected from {list(specs)}")
    if certify_lag and "actuator_second_order" not in tru.effects:
        raise OptionError("certify_lag needs a truth with the actuator_second_order effect "
                          f"(the truth's effects: {list(tru.effects) or 'none'}); add "
                          "[effects.actuator_second_order] T2 = ... to the truth file")
    angles = DEFAULT_ANGLES if angles is None else tuple(float(a) for a in angles)
    traj = paper_trajectory(nom)
    tracking: dict[str, dict[str, TrackingMetrics]] = {"nominal": {}, "truth": {}}
    for m in modes:
        tracking["nominal"][m] = _run_metrics(nom, nom, traj, m, seed)
        tracking["truth"][m] = _run_metrics(nom, tru, traj, m, seed)
    swing = {"nominal": _swingup_metrics(nom, nom, seed), "truth": _swingup_metrics(nom, tru, seed)}
    marg: dict[str, dict[str, Margin]] = {}
    it = [(k, m) for k in keys for m in modes]
    if progress:
        it = tqdm(it, desc="margins", unit="search")
    for k, m in it:
        spec = specs[k]
        ref = tracking["nominal"][m]
        if ref.status != RunStatus.OK:
            marg.setdefault(k, {})[m] = Margin(
                tolerated=None, failure=f"the nominal run itself failed: {ref.message}")
            continue
        res = find_margin(nom, spec, m, traj, seed, ref.max_tracking_error, error_factor, rtol)
        tv = _truth_value(tru, nom, spec)
        if tv is not None and res.tolerated is None:
            res.truth_value, res.truth_inside = tv, False
        elif tv is not None:
            inc = spec.bad > spec.good
            res.truth_value = tv
            res.truth_inside = bool(tv <= res.tolerated if inc else tv >= res.tolerated)
        marg.setdefault(k, {})[m] = res
    lin = linear_delay_margins(nom, angles)
    Ts = nom.design["sample_time"]

    def simulated(key):
        return {m: marg[key][m].tolerated if m in marg.get(key, {}) else None for m in modes}

    summary = RobustnessSummary(
        nominal_digest=nom.digest(), truth_digest=tru.digest(),
        truth_differs=nom.digest() != tru.digest(),
        truth_effects={k: dict(v) for k, v in tru.effects.items()},
        swingup=swing, tracking=tracking, margins=marg,
        delay_margin_s=MarginsCompared(
            simulated=simulated("input_delay"),
            linearised_state_feedback=LinearMargins.of_delay(lin["state_feedback"]),
            linearised_observer_based={m: LinearMargins.of_delay(lin["observer_based"][m])
                                       for m in modes}),
        lag_margin_T2_s=MarginsCompared(
            simulated=simulated("actuator_second_order"),
            linearised_state_feedback=LinearMargins.of_lag(
                lag_margin(nom, "state_feedback", angles)),
            linearised_observer_based={m: LinearMargins.of_lag(lag_margin(nom, m, angles))
                                       for m in modes}),
        sample_time_s=Ts, error_factor=error_factor, seed=seed)
    if certify_lag:
        summary.lag_certificate = lag_certificate(nom, tru.effects["actuator_second_order"]["T2"])
    summary.agreement = _agreement(summary.delay_margin_s, summary.lag_margin_T2_s, modes, Ts)
    summary.runtime_s = _time.perf_counter() - t0
    return RobustnessResult(summary=summary)


def _truth_value(tru: Parameters, nom: Parameters, spec: MarginSpec):
    if spec.kind == "ratio":
        return tru.plant[spec.param] / nom.plant[spec.param]
    if spec.name in tru.effects:
        return tru.effects[spec.name][spec.param]
    return None


#: Band of agreement of a simulated and a linearised margin: +- this fraction of the
#: expected value (the run passes through several angles, with friction and saturation,
#: and judges a finite run; the bisection's own tolerance is 2 %).
AGREEMENT_BAND = 0.15


def _compare(s: float, expected: float, band: float) -> str:
    """The verdict in words, from the numbers."""
    d = s - expected
    if abs(d) <= band:
        return (f"agree within the band of +-{band:.4g} s (simulation {d:+.4g} s, "
                f"{100 * d / expected:+.0f} %)")
    if d > 0:
        return (f"DISAGREE: simulation tolerates {d:.4g} s more than the linearised loop "
                f"(band +-{band:.4g} s); the 12-s run judges a finite run (error at most "
                "doubled), so an oscillation that grows slowly beyond the linear stability "
                "limit can still pass")
    return (f"DISAGREE: simulation tolerates {-d:.4g} s less than the linearised loop "
            f"(band +-{band:.4g} s): the nonlinear loop (other angles on the trajectory, "
            "friction, saturation, the doubled-error criterion) fails earlier")


def _agreement(delay: MarginsCompared, lag: MarginsCompared, modes, Ts: float,
               band: float = AGREEMENT_BAND) -> list[str]:
    """Sentences comparing the simulated with the linearised margins, verdict from the
    numbers: the simulated dead time against the linearised one at the angle nearest 0
    minus Ts/2 (the zero-order hold), the simulated T2 against the linearised one."""
    out = []
    for cmp, lab in ((delay, "dead time"), (lag, "second time constant T2")):
        for m in modes:
            s = cmp.simulated.get(m)
            lin = cmp.linearised_observer_based[m]
            if s is None or not lin.value:
                continue
            j = min(range(len(lin.alpha)), key=lambda i: abs(lin.alpha[i]))
            a0, v = lin.alpha[j], lin.value[j]
            if cmp is delay:
                expected = v - Ts / 2
                how = (f"{v:.4g} s at alpha = {a0:g} rad minus Ts/2 = {Ts / 2:.4g} s for the "
                       f"zero-order hold: expected {expected:.4g} s")
            else:
                expected = v
                how = f"{v:.4g} s at alpha = {a0:g} rad"
            verdict = _compare(s, expected, band * abs(expected))
            out.append(f"{lab}, compensation {m!r}: simulation tolerates {s:.4g} s; linearised "
                       f"observer-based loop {how} (smallest over the angles "
                       f"{min(lin.value):.4g} s): {verdict}.")
    return out


__all__ = ["ALWAYS", "MARGIN_SPECS", "RATIO_SPECS", "MarginSpec", "always_margins",
           "margin_specs", "RobustnessResult", "find_margin",
           "robustness"]
