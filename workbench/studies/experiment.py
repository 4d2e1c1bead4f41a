"""The paper's experiment (Sect. 5.2 and 6) on the simulated rig: a study.

* :func:`workbench.sim.simulate_swingup`: energy-based swing-up from the hanging rest
  position with the observer running, hand-over, return to the centre.
* :func:`workbench.gp.train_gp`: GP of tau_R_hat over alpha_dot_hat from that run.
* :func:`workbench.sim.track`: a tracking run with compensation ``"none"``,
  ``"observer"``, ``"gp"``.
* :func:`reproduce`: all of it, the comparison and the JSON summary; :func:`ablation`:
  what each ingredient of the GP's training pipeline does.
"""

from __future__ import annotations

import copy
import multiprocessing as mp
import time as _time
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable
from collections.abc import Mapping, Sequence

import numpy as np

from workbench.errors import DataError, InputTypeError, OptionError, SimulationError
from workbench.gp import FrictionGP, observer_delay, train_gp
from workbench.model.params import Parameters
from workbench.parallel import forked_worker_signals
from workbench.sim.planner import Trajectory, paper_trajectory
from workbench.sim.loop import SimResult
from workbench.sim.greybox import FrictionLawFit, fit_friction_law, fit_friction_swingup
from workbench.sim.runs import integration_check, simulate_swingup, track
from workbench.sim.smoother import DEFAULT_Q, smooth_record, smooth_swingup
from workbench.status import RunStatus
from workbench.studies.results import (
    COMPARED_MODES, AblationResult, AblationTargets, AlternativeGPSummary, FailedSummary,
    GPSummary, LawFitSummary, ModeOutcome, ReproduceSummary, SmootherSummary, StageOutcome,
    SwingupSummary, TrajectorySummary,
)
from workbench.validate import check_count, check_params, check_seed, is_sequence
from workbench.protocol import ResultProtocol

if TYPE_CHECKING:      # annotations only
    from workbench.sim.smoother import SmootherResult


def _params(params) -> Parameters:
    return check_params(params, Parameters)


class DesignFailed(SimulationError):
    """The nominal design fails on the truth plant of the parameter set: a (negative)
    result, not bad input.

    Attributes
    ----------
    summary : FailedSummary
        ``status`` (``RunStatus.FAILED``), ``failed_stage``, ``reason``, ``stages`` (per stage of
        the experiment its ``status`` and ``reason``, and for the tracking runs that do
        not need the failed stage their errors [m]), ``seed``, ``params_digest``,
        ``truth_effects``; ``to_dict()`` is the JSON.
    """

    def __init__(self, message: str, summary: FailedSummary):
        super().__init__(message)
        self.summary = summary


def _failed_swingup(prm: Parameters, sw: SimResult, seed: int, traj: Trajectory,
                    ablation_seeds: int, message: str) -> DesignFailed:
    """What is left of the experiment when the swing-up diverged on the truth plant.

    The tracking runs without the GP start upright and need no swing-up, so they run;
    the GP stages have no training data.
    """
    skip = "skipped: no training data (the swing-up diverged)"
    stages = {"swingup": StageOutcome.of_swingup(sw), "gp": StageOutcome.skipped(skip)}
    for mode in ("none", "observer"):
        r = track(prm, traj, compensation=mode, seed=seed + 1)
        stages[f"tracking_{mode}"] = StageOutcome.of_tracking(r)
    stages["tracking_gp"] = StageOutcome.skipped(skip)
    stages["ablation"] = StageOutcome.skipped(skip if ablation_seeds
                                              else "not requested (ablation_seeds = 0)")
    summary = FailedSummary(failed_stage="swingup", reason=message, stages=stages, seed=seed,
                            params_digest=prm.digest(),
                            truth_effects={k: dict(v) for k, v in prm.effects.items()})
    return DesignFailed(message, summary)


@dataclass
class ReproduceResult(ResultProtocol):
    """Everything :func:`reproduce` computed.

    Attributes
    ----------
    summary : ReproduceSummary
        The typed summary; ``summary.to_dict()`` is the JSON (see :func:`reproduce`).
    swingup : SimResult
    gp : FrictionGP
        The paper's kernel (40).
    tracking : dict of str to SimResult
        ``"none"``, ``"observer"``, ``"gp"`` on the same trajectory and noise.
    trajectory : Trajectory
    gp_alt : FrictionGP or None
        The optional better kernel, reported beside the paper's.
    tracking_alt : SimResult or None
        GP compensation with ``gp_alt``.
    params : Parameters
    seed : int
    runtime_s : float
    """

    summary: ReproduceSummary
    swingup: SimResult
    gp: Any
    tracking: dict[str, SimResult]
    trajectory: Trajectory
    gp_alt: Any = None
    tracking_alt: SimResult | None = None
    params: Parameters | None = None
    seed: int = 0
    runtime_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The summary's JSON (``reproduce.json`` without the figures and the runtime)."""
        return self.summary.to_dict()

    def text(self) -> str:
        """The summary in plain text."""
        return self.summary.text()

    def plot(self, ax: Any = None) -> Any:
        """The tracking errors of the compensation modes
        (:func:`workbench.sim.plots.plot_errors`, Fig. 7; every figure:
        :func:`~workbench.studies.plots.plot_all`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.studies.plots import plot_errors

        return plot_errors(self.tracking, {"gp_alt": self.tracking_alt}
                           if self.tracking_alt is not None else None, ax=ax)


def reproduce(params: Parameters | None = None, seed: int = 0, n_train: int = 300,
              kernel: str = "se", alt_kernel: str | None = "se+linear",
              alt_delay: float | str = "observer", trajectory: Trajectory | None = None,
              check_integration: bool = True, ablation_seeds: int = 1,
              ablation_restarts: int = 0,
              progress: Callable[[str], None] | None = None) -> ReproduceResult:
    """Run the paper's experiment: swing-up, GP learning, three tracking runs.

    The stages: the swing-up (:func:`simulate_swingup`), the GP fitted to it, the
    comparison of the modes on one trajectory and noise (:func:`_compare_modes`), the
    alternative kernel (:func:`_alternative`), the ablation (:func:`ablation`) and the
    integration check (:func:`integration_check`).

    Parameters
    ----------
    params : Parameters, optional
    seed : int
        Seeds the swing-up noise (``seed``), the tracking noise (``seed + 1``, the same
        for all modes) and the GP optimiser restarts (``seed``).
    n_train : int
        GP training points subsampled (evenly in time) from the swing-up.
    kernel : str
        The paper's ``"se"`` by default.
    alt_kernel : str or None
        An additional GP variant reported beside the paper's (None: skip): this kernel,
        trained on pairs time-aligned by ``alt_delay``.
    alt_delay : float or "observer"
        Alignment [s] of the alternative's training pairs; ``"observer"`` uses the
        observer's estimate lag 3/|s_O| (:func:`workbench.gp.observer_delay`).
    trajectory : Trajectory, optional
        Default the 12-s :func:`~workbench.sim.planner.paper_trajectory`.
    check_integration : bool
        Also rerun the GP tracking run with 4x finer plant steps and check sampled
        steps against CVODES (reported under ``"integration"``).
    ablation_seeds : int
        Seeds ``seed .. seed + ablation_seeds - 1`` of the ablation (:func:`ablation`;
        0 skips it).
    ablation_restarts : int
        Optimiser restarts of the ablation's GP fits.
    progress : callable, optional
        Called with a short message as each step starts (swing-up, GP training,
        tracking, ...) and after each seed of the ablation.

    Raises
    ------
    DesignFailed
        The swing-up diverged on the truth plant (e.g. a dead time the design does not
        tolerate); its ``summary`` gives the status and reason of every stage.

    Returns
    -------
    ReproduceResult
        ``summary`` (:class:`~workbench.studies.results.ReproduceSummary`) holds ``modes``
        (per mode ``status``, ``message``, ``t_fail`` and the errors, measured up to the
        failure for a diverged run; ``max_tracking_error`` and ``rms_tracking_error``
        map ``"none"``, ``"observer"``, ``"gp"`` to metres), ``reduction_percent`` (GP
        against observer, max error; ``reduction_percent_rms`` for the RMS; all three
        reductions are None when any tracking run did not complete, with the reason in
        ``warnings``), ``warnings`` (also the GP hyperparameters at a search bound),
        ``swingup`` (``time_s``, ``max_abs_x``, ``rail_half_length``, ...), ``gp``
        (``n_train``, ``hyperparameters``, ``rmse_vs_true``, ...), ``seed``,
        ``runtime_s`` and more; with the ablation ``ablation``
        (:class:`~workbench.studies.results.AblationResult`: row -> medians of
        ``max_tracking_error``, ``rms_tracking_error`` [m], ``gp_rmse_vs_true``
        [rad/s^2], ``best_pipeline``, ``reduction_percent_best`` (best pipeline against
        the observer, medians over the ablation's seeds), spread, per-seed values,
        targets, smoother error, bound hits, failures).
    """
    t_start = _time.perf_counter()
    prm = _params(params)
    seed = check_seed(seed)
    check_count(ablation_seeds, "ablation_seeds", lo=0)
    say = progress or (lambda msg: None)
    say("swing-up")
    sw = simulate_swingup(prm, seed=seed)
    traj = paper_trajectory(prm) if trajectory is None else trajectory
    if sw.status == RunStatus.DIVERGED:
        raise _failed_swingup(prm, sw, seed, traj, int(ablation_seeds), (
            f"the swing-up run failed: {sw.message}"
            + ("; `workbench robustness --truth FILE` shows which effect of the truth plant "
               "the design does not tolerate and by how much"
               # an effect beyond the built-in set's (Effect.default_values)
               if any(prm.library.get(e).default_values is None for e in prm.effects)
               else "")))
    say("GP training")
    gp = train_gp(sw, n_train=n_train, kernel=kernel, seed=seed)
    say("tracking: " + ", ".join(COMPARED_MODES))
    runs, notes = _compare_modes(prm, traj, gp, seed)
    gp_alt = run_alt = delay = None
    if alt_kernel:
        say(f"alternative kernel {alt_kernel}")
        gp_alt, run_alt, delay, alt_notes = _alternative(prm, sw, traj, n_train, alt_kernel,
                                                         alt_delay, seed)
        notes |= alt_notes
    modes = {m: ModeOutcome.of(r) for m, r in runs.items()}
    red, red_rms, red_none = _reductions(modes, notes)
    for g in (gp, gp_alt):
        if g is not None and g.bound_warning():
            notes.add(g.bound_warning())
    summary = ReproduceSummary(
        modes=modes, reduction_percent=red, reduction_percent_rms=red_rms,
        reduction_percent_vs_none=red_none, swingup=SwingupSummary.of(sw),
        gp=GPSummary.of(gp, kernel, int((sw.phase < 0.5).sum()), gp.error_vs_true(prm),
                        runs["gp"]),
        trajectory=TrajectorySummary.of(traj), seed=seed, params_digest=prm.digest())
    if gp_alt is not None:
        summary.gp_alternative = _alternative_summary(prm, gp_alt, run_alt, alt_kernel, delay,
                                                      modes, notes)
    if ablation_seeds:
        summary.ablation = ablation(prm, seeds=range(seed, seed + int(ablation_seeds)),
                                    n_train=n_train, n_restarts=ablation_restarts,
                                    trajectory=traj, progress=progress)
        notes |= _ablation_notes(summary.ablation)
    summary.warnings = sorted(notes)
    if check_integration:
        say("integration check")
        summary.integration = integration_check(prm, runs["gp"], traj, gp, seed + 1)
    runtime = _time.perf_counter() - t_start
    summary.runtime_s = runtime
    return ReproduceResult(summary=summary, swingup=sw, gp=gp, tracking=runs, trajectory=traj,
                           gp_alt=gp_alt, tracking_alt=run_alt, params=prm, seed=seed,
                           runtime_s=runtime)


def _compare_modes(prm: Parameters, traj: Trajectory, gp, seed: int
                   ) -> tuple[dict[str, SimResult], set[str]]:
    """The tracking runs of :data:`~workbench.studies.results.COMPARED_MODES` with the same
    noise (seed + 1), and the warnings they gave."""
    runs = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for mode in COMPARED_MODES:
            runs[mode] = track(prm, traj, compensation=mode, gp=gp, seed=seed + 1)
    return runs, {str(w.message) for w in caught}


def _alternative(prm: Parameters, sw: SimResult, traj: Trajectory, n_train: int,
                 alt_kernel: str, alt_delay: float | str, seed: int):
    """The alternative GP (trained on time-aligned pairs), its tracking run, its alignment
    [s] and the warnings of the run."""
    delay = observer_delay(prm) if alt_delay == "observer" else float(alt_delay)
    gp_alt = train_gp(sw, n_train=n_train, kernel=alt_kernel, seed=seed, delay=delay)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_alt = track(prm, traj, compensation="gp", gp=gp_alt, seed=seed + 1)
    return gp_alt, run_alt, delay, {str(w.message) for w in caught}


def _reductions(modes: dict[str, ModeOutcome], notes: set[str]):
    """GP against observer (max and RMS error) and both against no compensation [%];
    all None, with the reason added to ``notes``, when a tracking run did not complete."""
    failed = {m: o for m, o in modes.items() if o.status != RunStatus.OK}
    if failed:
        # an error measured up to a divergence is not comparable with a completed run's
        notes.add("no headline comparison (reduction_percent = None): tracking run(s) "
                  + "; ".join(f"{m} {o.status}: {o.message}" for m, o in failed.items()))
        return None, None, None
    mx = {m: o.max_tracking_error for m, o in modes.items()}
    rms = {m: o.rms_tracking_error for m, o in modes.items()}
    red = 100.0 * (mx["observer"] - mx["gp"]) / mx["observer"]
    red_rms = 100.0 * (rms["observer"] - rms["gp"]) / rms["observer"]
    red_none = {m: 100.0 * (mx["none"] - mx[m]) / mx["none"] for m in ("observer", "gp")}
    return red, red_rms, red_none


def _alternative_summary(prm: Parameters, gp_alt, run_alt: SimResult, alt_kernel: str,
                         delay: float, modes: dict[str, ModeOutcome],
                         notes: set[str]) -> AlternativeGPSummary:
    """The alternative kernel's summary; a note when its tracking run did not complete."""
    ea = gp_alt.error_vs_true(prm)
    alt_ok = run_alt.status == RunStatus.OK and modes["observer"].status == RunStatus.OK
    if run_alt.status != RunStatus.OK:
        notes.add(f"alternative GP ({alt_kernel}) tracking run {run_alt.status}: "
                  f"{run_alt.message}; its reduction_percent = None")
    obs = modes["observer"].max_tracking_error
    return AlternativeGPSummary(
        kernel=alt_kernel, delay_s=delay, n_train=gp_alt.n_train_,
        hyperparameters=gp_alt.hyperparameters_, at_bounds=gp_alt.at_bounds_,
        rmse_vs_true=ea["rmse"], max_abs_error_vs_true=ea["max_abs_error"],
        max_tracking_error=run_alt.info["max_tracking_error"],
        rms_tracking_error=run_alt.info["rms_tracking_error"],
        status=run_alt.status, message=run_alt.message,
        reduction_percent=100.0 * (obs - run_alt.info["max_tracking_error"]) / obs
        if alt_ok else None)


def _ablation_notes(ab: AblationResult) -> set[str]:
    """Warnings of the ablation: its failed rows and hyperparameters at a search bound."""
    notes = {f"ablation seed {f['seed']}, {f['row']}: {f['reason']}" for f in ab.failed}
    for row, hits in ab.at_bounds.items():
        if hits:
            notes.add(f"ablation {row}: GP hyperparameter(s) at a search bound for seed(s) "
                      + ", ".join(f"{k} ({', '.join(v)})" for k, v in hits.items()))
    return notes


#: Training pipelines that learn from the logged swing-up, in ablation order: the paper as
#: printed (simultaneous observer estimates, kernel (40)); pairs time-aligned by the
#: observer's lag 3/|s_O|; targets from the fixed-interval smoother
#: (:mod:`workbench.sim.smoother`), kernel (40); smoothed targets with the explicit
#: viscous + Coulomb basis (:mod:`workbench.gp.basis`).
#: smoothed+basis+blend: the same GP, its compensation blended toward the observer's
#: estimate by the GP variance (weight var / (var + s^2), s the RMS difference of the
#: observer's estimate and the smoothed tau_R over the swing-up: no truth used).
#: greybox: the friction law (2) fitted to the whole logged swing-up
#: (:mod:`workbench.sim.greybox`) as the GP's prior mean, kernel (40) on the residual
#: it leaves, with the smoother's posterior variance of each target as its noise and the
#: law's posterior (over eps and its coefficients) in the predictive variance.
#: greybox+blend: that GP blended toward the observer's estimate as above.
PIPELINES: tuple[str, ...] = ("paper", "delay_aligned", "smoothed", "smoothed+basis",
                              "smoothed+basis+blend", "greybox", "greybox+blend")
#: Rows of the ablation: the pipelines, then the references: kernel (40) fitted to the
#: true friction at the swing-up's true alpha_dot (upper bound of learning), the oracle
#: (true tau_R in (37)), observer-based and no compensation.
ABLATION_ROWS: tuple[str, ...] = PIPELINES + ("true_curve", "oracle", "observer", "none")
#: The realistic sensors of the issue: encoder quantisation [rad], white noise std of
#: both measurements [rad, m].
REALISTIC_SENSORS = {"quant_alpha": 1.57e-4, "noise_std_alpha": 1e-5, "noise_std_x": 1e-5}


def realistic_sensors(params: Parameters | None = None) -> Parameters:
    """The parameter set with :data:`REALISTIC_SENSORS` (quantised encoder, 1e-5 noise)."""
    return _params(params).replace(**REALISTIC_SENSORS)


def pipeline_data(pipeline: str, record: Mapping[str, np.ndarray], params: Parameters,
                  smoothed: np.ndarray | None = None, law_fit: FrictionLawFit | None = None
                  ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Training inputs, targets and kernel of one pipeline from a logged swing-up phase.

    Parameters
    ----------
    pipeline : str
        One of :data:`PIPELINES` or ``"true_curve"``.
    record : mapping of str to array (N,)
        The swing-up phase of the loop's record: ``alpha_dot_hat``, ``tau_hat`` (paper,
        delay_aligned), ``alpha_m``, ``x_m``, ``u`` (smoothed pipelines), ``alpha_dot``,
        ``tau_true`` (true_curve only).
    params : Parameters
    smoothed : array (N, 5), optional
        Smoothed states to reuse.
    law_fit : FrictionLawFit, optional
        The grey-box fit of the record to reuse (greybox pipelines).

    Returns
    -------
    X, y : arrays (M,); options : dict
        Keyword settings of :class:`~workbench.gp.FrictionGP` (``kernel``, ``blend_std``,
        ``mean_law``, ``law_posterior``) and, for the greybox pipelines, ``y_var``, the
        targets' variances for :meth:`~workbench.gp.FrictionGP.fit`
        (:func:`fit_pipeline_gp` passes it on).

    Raises
    ------
    OptionError
        Unknown pipeline.
    """
    if pipeline == "paper":
        return np.asarray(record["alpha_dot_hat"]), np.asarray(record["tau_hat"]), {"kernel": "se"}
    if pipeline == "delay_aligned":
        d = int(round(observer_delay(params) / params.design["sample_time"]))
        X, y = np.asarray(record["alpha_dot_hat"]), np.asarray(record["tau_hat"])
        if len(X) - d < 3:
            raise DataError(f"{len(X)} swing-up samples are too few for a delay of {d} samples")
        return X[:len(X) - d], y[d:], {"kernel": "se"}
    if pipeline in ("smoothed", "smoothed+basis", "smoothed+basis+blend"):
        if smoothed is None:
            smoothed = smooth_record(record["alpha_m"], record["x_m"], record["u"], params)[0]
        opts: dict[str, Any] = {"kernel": "se" if pipeline == "smoothed" else "se+basis"}
        if pipeline.endswith("+blend"):
            diff = np.asarray(record["tau_hat"]) - smoothed[:, 4]
            opts["blend_std"] = max(float(np.sqrt(np.mean(diff ** 2))), 1e-9)
        return smoothed[:, 1], smoothed[:, 4], opts
    if pipeline in ("greybox", "greybox+blend"):
        if law_fit is None:
            law_fit = fit_friction_law(record["alpha_m"], record["x_m"], record["u"], params)
        opts = {"kernel": "se", "mean_law": law_fit.law,
                "law_posterior": law_fit.posterior(), "y_var": law_fit.residual_std ** 2}
        if pipeline.endswith("+blend"):
            diff = np.asarray(record["tau_hat"]) - law_fit.tau
            opts["blend_std"] = max(float(np.sqrt(np.mean(diff ** 2))), 1e-9)
        return law_fit.alpha_dot, law_fit.tau, opts
    if pipeline == "true_curve":
        return np.asarray(record["alpha_dot"]), np.asarray(record["tau_true"]), {"kernel": "se"}
    raise OptionError(f"unknown training pipeline {pipeline!r}; expected one of "
                      f"{list(PIPELINES) + ['true_curve']}")


def fit_pipeline_gp(X: np.ndarray, y: np.ndarray, opts: Mapping[str, Any], n_train: int = 300,
                    seed: int = 0, n_restarts: int = 2) -> FrictionGP:
    """The :class:`~workbench.gp.FrictionGP` of one pipeline's data
    (:func:`pipeline_data`): its options as settings, ``y_var`` given to ``fit``."""
    o = dict(opts)
    y_var = o.pop("y_var", None)
    return FrictionGP(n_train=n_train, n_restarts=n_restarts, random_state=seed,
                      **o).fit(X, y, y_var=y_var)


def train_pipeline(swingup_result: SimResult, params: Parameters, pipeline: str, n_train: int = 300,
                   seed: int = 0, n_restarts: int = 2,
                   smoothed: SmootherResult | None = None,
                   law_fit: FrictionLawFit | None = None) -> FrictionGP:
    """Fit the GP of one training pipeline (:data:`PIPELINES` or ``"true_curve"``).

    Parameters
    ----------
    swingup_result : SimResult
        The logged swing-up.
    params : Parameters
        The parameter set of the run (the smoother's model and noise levels).
    pipeline : str
        One of :data:`PIPELINES`, or ``"true_curve"`` (kernel (40) on the true friction
        at the true alpha_dot, from the simulation's record: an upper bound, not a
        pipeline a rig can run).
    n_train, seed, n_restarts
        GP size, optimiser seed and restarts.
    smoothed : SmootherResult, optional
        Reuse this smoother run (otherwise computed for the smoothed pipelines).
    law_fit : FrictionLawFit, optional
        Reuse this grey-box fit (otherwise computed for the greybox pipelines).

    Raises
    ------
    OptionError
        Unknown pipeline.
    DataError
        No swing-up phase to learn from.
    """
    sel = swingup_result.phase < 0.5
    if sel.sum() < 10:
        raise DataError(f"the run has {int(sel.sum())} swing-up samples, too few to learn from")
    rec = {k: v[sel] for k, v in swingup_result.record.items()}
    X, y, opts = pipeline_data(pipeline, rec, params,
                               None if smoothed is None else smoothed.states, law_fit)
    return fit_pipeline_gp(X, y, opts, n_train=n_train, seed=seed, n_restarts=n_restarts)


_ABLATION_ARGS: tuple | None = None


def _ablation_seed(s: int) -> dict[str, Any]:
    """One seed of :func:`ablation` (arguments in ``_ABLATION_ARGS``; runs in a worker)."""
    prm, traj, n_train, n_restarts = _ABLATION_ARGS
    out: dict[str, Any] = {"rows": {}, "failed": [], "bounds": {}, "smoother": None,
                           "law_fit": None}
    sw = simulate_swingup(prm, seed=s)
    if sw.status != RunStatus.OK:
        out["failed"].append({"seed": s, "row": "all",
                              "reason": f"swing-up {sw.status}: {sw.message}"})
        return out
    sm = smooth_swingup(sw, prm)
    out["smoother"] = sm.info
    lf = fit_friction_swingup(sw, prm)
    out["law_fit"] = lf.summary()
    sel = sw.phase < 0.5
    rec = {k: v[sel] for k, v in sw.record.items()}
    fitted: dict[str, Any] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # extrapolation is reported by the std
        for row in ABLATION_ROWS:
            gp = None
            if row.endswith("+blend") and row[:-len("+blend")] in fitted:
                # the same GP as without blending; only its compensation differs
                gp = copy.deepcopy(fitted[row[:-len("+blend")]])
                for cached in ("_cheb", "_blend_vec", "_blend_key"):
                    gp.__dict__.pop(cached, None)
                gp.blend_std = pipeline_data(row, rec, prm, sm.states, lf)[2]["blend_std"]
            elif row in PIPELINES or row == "true_curve":
                gp = train_pipeline(sw, prm, row, n_train=n_train, seed=s,
                                    n_restarts=n_restarts, smoothed=sm, law_fit=lf)
                fitted[row] = gp
                if gp.at_bounds_:
                    out["bounds"][row] = list(gp.at_bounds_)
            if gp is not None:
                try:
                    gp.loop_data()
                except OptionError as exc:      # no loop form for this GP: say so, go on
                    out["failed"].append({"seed": s, "row": row, "reason": str(exc)})
                    continue
            mode = "gp" if gp is not None else row
            run = track(prm, traj, compensation=mode, gp=gp, seed=s + 1)
            if run.status != RunStatus.OK:
                out["failed"].append({"seed": s, "row": row, "reason": run.message})
                continue
            out["rows"][row] = {
                "seed": s, "max_tracking_error": run.info["max_tracking_error"],
                "rms_tracking_error": run.info["rms_tracking_error"],
                **_gp_accuracy(gp, prm)}
    return out


#: |alpha_dot| [rad/s] below which :func:`_gp_accuracy` reports the slow-speed error (the
#: dry-friction step; the balancing pendulum's rates during tracking).
SLOW_RAD_S = 0.3


def _gp_accuracy(gp: FrictionGP | None, prm: Parameters) -> dict[str, float | None]:
    """The ablation's GP metrics against the true friction (None without a GP):
    ``gp_rmse_vs_true`` over the training inputs, ``gp_rmse_slow_vs_true`` over
    |alpha_dot| < :data:`SLOW_RAD_S`, and ``gp_coverage_2sigma`` (share of the grid over
    the training inputs where the error is within twice the predicted std)."""
    if gp is None:
        return {"gp_rmse_vs_true": None, "gp_rmse_slow_vs_true": None,
                "gp_coverage_2sigma": None}
    full = gp.error_vs_true(prm)
    slow = gp.error_vs_true(prm, lo=-SLOW_RAD_S, hi=SLOW_RAD_S)
    return {"gp_rmse_vs_true": full["rmse"], "gp_rmse_slow_vs_true": slow["rmse"],
            "gp_coverage_2sigma": full["coverage_2sigma"]}


def ablation(params: Parameters | None = None, seeds: Sequence[int] = (0,), n_train: int = 300,
             n_restarts: int = 0, trajectory: Trajectory | None = None,
             n_jobs: int = 2, progress: Callable[[str], None] | None = None) -> AblationResult:
    """What each ingredient of the GP pipeline does: every row of :data:`ABLATION_ROWS`.

    Per seed s: a swing-up (noise seed s), the smoother over it, one GP per pipeline
    (optimiser seed s, ``n_restarts`` restarts) and the true-curve GP, and tracking runs
    of the same trajectory with the same noise (seed s + 1) for each GP, the oracle, the
    observer and no compensation. The seeds run in ``n_jobs`` forked worker processes
    (serially for one seed, or where fork is unavailable); the results do not depend on it.
    ``progress`` (optional) is called with ``"ablation seed k of n"`` after each seed.

    Returns
    -------
    AblationResult
        ``table``: row -> ``max_tracking_error``, ``rms_tracking_error`` [m] and
        ``gp_rmse_vs_true`` [rad/s^2] (None for rows without a GP), medians over the
        seeds whose runs completed; ``spread``: row -> metric -> [25 %, 75 %]
        quantiles and [min, max]; ``per_seed``; ``best_pipeline`` (the pipeline
        with the smallest median max error); ``reduction_percent_best`` (best pipeline
        against the observer, medians); ``targets`` (the issue's two targets, measured);
        ``smoother`` (median RMSE and lag of the smoothed tau_R and of the observer's
        estimate against the truth); ``at_bounds`` (per pipeline, the hyperparameters at
        a search bound, by seed); ``failed`` (seed, row, reason); ``seeds``,
        ``n_restarts``, ``runtime_s``. ``to_dict()`` is its JSON.
    """
    t0 = _time.perf_counter()
    prm = _params(params)
    if not is_sequence(seeds):
        raise InputTypeError(f"seeds must be a sequence of integers, got {seeds!r}")
    seeds = [check_seed(s) for s in seeds]
    if not seeds:
        raise OptionError("ablation needs at least one seed")
    traj = paper_trajectory(prm) if trajectory is None else trajectory
    check_count(n_jobs, "n_jobs")
    jobs = min(int(n_jobs), len(seeds))
    results = _run_ablation_seeds(prm, traj, int(n_train), int(n_restarts), seeds, jobs,
                                  progress)
    per_seed: dict[str, list] = {r: [] for r in ABLATION_ROWS}
    failed, bounds, sm_info = [], {r: {} for r in PIPELINES + ("true_curve",)}, []
    law_info = []
    for s, res in zip(seeds, results):
        failed += res["failed"]
        if res["smoother"] is not None:
            sm_info.append(res["smoother"])
        if res.get("law_fit") is not None:
            law_info.append({"seed": s, **res["law_fit"]})
        for row, v in res["rows"].items():
            per_seed[row].append(v)
        for row, hits in res["bounds"].items():
            bounds[row][str(s)] = hits
    table, spread = _ablation_medians(per_seed)
    best, red_best, targets = _ablation_targets(table)
    return AblationResult(
        table=table, spread=spread, per_seed=per_seed, best_pipeline=best,
        reduction_percent_best=red_best, targets=targets, smoother=_smoother_medians(sm_info),
        at_bounds=bounds, failed=failed, seeds=seeds, n_restarts=int(n_restarts),
        n_train=int(n_train),
        sensors={k: prm.sim[k] for k in ("quant_alpha", "quant_x", "noise_std_alpha",
                                         "noise_std_x")},
        runtime_s=_time.perf_counter() - t0, law_fit=LawFitSummary.of(law_info, prm))


def _run_ablation_seeds(prm: Parameters, traj: Trajectory, n_train: int, n_restarts: int,
                        seeds: list[int], jobs: int,
                        progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """:func:`_ablation_seed` for every seed, in ``jobs`` forked workers when there are
    more than one (and fork is available), else serially; results in seed order."""
    global _ABLATION_ARGS
    _ABLATION_ARGS = (prm, traj, n_train, n_restarts)
    try:
        if jobs > 1 and "fork" in mp.get_all_start_methods():
            # the seeds are independent: one forked worker per core (the compiled loop and
            # the imports are inherited, nothing is re-initialised)
            with mp.get_context("fork").Pool(jobs, initializer=forked_worker_signals) as pool:
                out = []
                for res in pool.imap(_ablation_seed, seeds, chunksize=1):   # in seed order
                    out.append(res)
                    if progress:
                        progress(f"ablation seed {len(out)} of {len(seeds)}")
                return out
        out = []
        for s in seeds:
            out.append(_ablation_seed(s))
            if progress:
                progress(f"ablation seed {len(out)} of {len(seeds)}")
        return out
    finally:
        _ABLATION_ARGS = None


def _ablation_medians(per_seed: dict[str, list]):
    """Per row and metric the median over the seeds and its spread (None without values)."""
    metrics = ("max_tracking_error", "rms_tracking_error", "gp_rmse_vs_true",
               "gp_rmse_slow_vs_true", "gp_coverage_2sigma")
    table, spread = {}, {}
    for row, vals in per_seed.items():
        table[row], spread[row] = {}, {}
        for m in metrics:
            v = np.array([d[m] for d in vals if d.get(m) is not None], dtype=float)
            table[row][m] = float(np.median(v)) if v.size else None
            spread[row][m] = {"q25_q75": [float(np.quantile(v, 0.25)), float(np.quantile(v, 0.75))],
                              "min_max": [float(v.min()), float(v.max())], "n": int(v.size)} \
                if v.size else None
    return table, spread


def _ablation_targets(table: dict[str, dict[str, float | None]]):
    """The best learned pipeline, its reduction against the observer [%] and the issue's
    two targets measured (None where a reference row has no value)."""
    learned = [r for r in PIPELINES if table[r]["max_tracking_error"] is not None]
    best = min(learned, key=lambda r: table[r]["max_tracking_error"]) if learned else None
    obs = table["observer"]["max_tracking_error"]
    orc = table["oracle"]["max_tracking_error"]
    red_best = targets = None
    if best is not None and obs and orc:
        b = table[best]["max_tracking_error"]
        red_best = 100.0 * (obs - b) / obs
        above = 100.0 * (b - orc) / orc
        targets = AblationTargets(
            best_below_observer_percent=red_best, target_below_observer_percent=40.0,
            met_below_observer=bool(red_best >= 40.0), best_above_oracle_percent=above,
            target_above_oracle_percent=25.0, met_near_oracle=bool(above <= 25.0))
    return best, red_best, targets


def _smoother_medians(sm_info: list[dict[str, Any]]) -> SmootherSummary | None:
    """Medians over the seeds of the smoother's and the observer's errors."""
    if not sm_info:
        return None
    keys = ("tau_rmse", "tau_lag_s", "observer_tau_rmse", "observer_tau_lag_s",
            "alpha_dot_rmse", "observer_alpha_dot_rmse", "true_tau_rms")
    return SmootherSummary(**{k: float(np.median([d[k] for d in sm_info])) for k in keys},
                           q=dict(DEFAULT_Q))


def ablation_table(ab: AblationResult) -> list[dict[str, str]]:
    """Rows of the ablation for a text or report table (medians, [25 %, 75 %] spread).

    Parameters
    ----------
    ab : AblationResult
        Of :func:`ablation`.

    Returns
    -------
    list of dict
        Per row of the ablation its cells by column name.
    """
    def cell(row, m, scale, fmt):
        v, sp = ab.table[row].get(m), ab.spread[row].get(m)
        if v is None:
            return "-"
        lo, hi = sp["q25_q75"]
        return f"{scale * v:{fmt}} [{scale * lo:{fmt}}, {scale * hi:{fmt}}]"

    out = []
    for row in ab.table:
        sp = ab.spread[row]["max_tracking_error"]
        out.append({"row": row + (" (best)" if row == ab.best_pipeline else ""),
                    "max |e| [mm]": cell(row, "max_tracking_error", 1e3, ".2f"),
                    "rms [mm]": cell(row, "rms_tracking_error", 1e3, ".2f"),
                    "GP rmse [rad/s^2]": cell(row, "gp_rmse_vs_true", 1.0, ".4f"),
                    f"|z| < {SLOW_RAD_S:g} [rad/s^2]": cell(row, "gp_rmse_slow_vs_true", 1.0,
                                                            ".4f"),
                    "2 sd cover": cell(row, "gp_coverage_2sigma", 1.0, ".2f"),
                    "seeds": str(sp["n"] if sp else 0)})
    return out


__all__ = ["ABLATION_ROWS", "DesignFailed", "PIPELINES", "REALISTIC_SENSORS", "ReproduceResult",
           "ablation", "ablation_table", "pipeline_data", "realistic_sensors", "reproduce",
           "train_pipeline"]
