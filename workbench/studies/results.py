"""Typed results of the paper's experiment (:func:`~workbench.studies.experiment.reproduce`)
and of the training-pipeline ablation (:func:`~workbench.studies.experiment.ablation`).

Each class names its fields once; ``to_dict()`` gives the JSON that ``workbench
reproduce`` writes (the key names and their order are those of the JSON files).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.sim.loop import SimResult
from workbench.sim.planner import Trajectory
from workbench.files import field_values
from workbench.status import RunStatus
from workbench.protocol import ResultProtocol

#: The paper's reported reduction of the maximum tracking error, GP against observer [%].
PAPER_CLAIM_PERCENT = 40.0
#: The compensation modes of the experiment's comparison, in report order.
COMPARED_MODES: tuple[str, ...] = ("none", "observer", "gp")


@dataclass
class ModeOutcome(ResultProtocol):
    """Outcome of one tracking run of the comparison.

    Attributes
    ----------
    status : RunStatus
        ``OK`` or ``DIVERGED``.
    message : str
    t_fail : float or None
        Time of the first bad sample [s].
    max_tracking_error, rms_tracking_error : float
        Over the run (up to the failure for a diverged run) [m].
    """

    status: RunStatus
    message: str
    t_fail: float | None
    max_tracking_error: float
    rms_tracking_error: float

    @classmethod
    def of(cls, run: SimResult) -> ModeOutcome:
        """The outcome of a tracking run.

        Parameters
        ----------
        run : SimResult
            A run of :func:`~workbench.sim.runs.track`.

        Returns
        -------
        ModeOutcome
        """
        return cls(status=run.status, message=run.message, t_fail=run.t_fail,
                   max_tracking_error=run.info["max_tracking_error"],
                   rms_tracking_error=run.info["rms_tracking_error"])

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class SwingupSummary(ResultProtocol):
    """The learning run (swing-up and hand-over).

    Attributes
    ----------
    time_s : float or None
        Hand-over time [s].
    max_abs_x, max_abs_x_swingup_phase, rail_half_length : float
        Carriage excursion over the run and before the hand-over, and the rail's
        half-length [m].
    status : RunStatus
    handover_max_du : float or None
        Largest command step around the hand-over [m/s].
    handover_saturated : bool or None
    energy_input_J : dict or None
        Energy put in by each part of the swing-up command [J].
    E_up_J : float or None
        Energy of the upright rest position [J].
    """

    time_s: float | None
    max_abs_x: float
    max_abs_x_swingup_phase: float
    rail_half_length: float
    status: RunStatus
    handover_max_du: float | None = None
    handover_saturated: bool | None = None
    energy_input_J: dict[str, float] | None = None
    E_up_J: float | None = None

    @classmethod
    def of(cls, sw: SimResult) -> SwingupSummary:
        """The summary of a :func:`~workbench.sim.runs.simulate_swingup` run.

        Parameters
        ----------
        sw : SimResult

        Returns
        -------
        SwingupSummary
        """
        i = sw.info
        return cls(time_s=i["t_switch"], max_abs_x=i["max_abs_x"],
                   max_abs_x_swingup_phase=i["max_abs_x_swingup"],
                   rail_half_length=i["rail_half_length"], status=sw.status,
                   handover_max_du=i.get("handover_max_du"),
                   handover_saturated=i.get("handover_saturated"),
                   energy_input_J=i.get("energy_input_J"), E_up_J=i.get("E_up_J"))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class GPSummary(ResultProtocol):
    """The paper's GP (kernel (40)) and its error against the true friction.

    Attributes
    ----------
    kernel : str
    n_train, n_available : int
        Training points and swing-up samples they were drawn from.
    hyperparameters : dict of str to float
    at_bounds : list of str
        Hyperparameters at a bound of the optimiser's search.
    log_marginal_likelihood : float
    rmse_vs_true, max_abs_error_vs_true, mean_predicted_std, true_rms : float
        [rad/s^2] over the training input range (:meth:`FrictionGP.error_vs_true`).
    coverage_2sigma : float
    evaluated_on_range : list of float
        [lo, hi] of alpha_dot [rad/s].
    tracking_max_std : float or None
        Largest predicted std met in the GP tracking run [rad/s^2].
    """

    kernel: str
    n_train: int
    n_available: int
    hyperparameters: dict[str, float]
    at_bounds: Any
    log_marginal_likelihood: float
    rmse_vs_true: float
    max_abs_error_vs_true: float
    mean_predicted_std: float
    coverage_2sigma: float
    evaluated_on_range: list[float]
    true_rms: float
    tracking_max_std: float | None

    @classmethod
    def of(cls, gp, kernel: str, n_available: int, error: dict[str, Any],
           tracking: SimResult) -> GPSummary:
        """The summary of a fitted GP.

        Parameters
        ----------
        gp : FrictionGP
            Fitted.
        kernel : str
            Its kernel name.
        n_available : int
            Swing-up samples it could learn from.
        error : dict
            ``gp.error_vs_true(params)``.
        tracking : SimResult
            The GP-compensated tracking run.

        Returns
        -------
        GPSummary
        """
        return cls(kernel=kernel, n_train=gp.n_train_, n_available=n_available,
                   hyperparameters=gp.hyperparameters_, at_bounds=gp.at_bounds_,
                   log_marginal_likelihood=gp.log_marginal_likelihood_,
                   rmse_vs_true=error["rmse"], max_abs_error_vs_true=error["max_abs_error"],
                   mean_predicted_std=error["mean_pred_std"],
                   coverage_2sigma=error["coverage_2sigma"], evaluated_on_range=error["range"],
                   true_rms=error["true_rms"], tracking_max_std=tracking.info.get("gp_max_std"))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class AlternativeGPSummary(ResultProtocol):
    """The optional better kernel reported beside the paper's, and its tracking run.

    Attributes
    ----------
    kernel : str
    delay_s : float
        Time alignment of its training pairs [s].
    n_train : int
    hyperparameters : dict of str to float
    at_bounds : list of str
    rmse_vs_true, max_abs_error_vs_true : float
        [rad/s^2].
    max_tracking_error, rms_tracking_error : float
        [m].
    status : RunStatus
        Of its tracking run.
    message : str
    reduction_percent : float or None
        Against the observer, max error [%], positive when this GP is better (None when
        a run did not complete).
    """

    kernel: str
    delay_s: float
    n_train: int
    hyperparameters: dict[str, float]
    at_bounds: Any
    rmse_vs_true: float
    max_abs_error_vs_true: float
    max_tracking_error: float
    rms_tracking_error: float
    status: RunStatus
    message: str
    reduction_percent: float | None

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class TrajectorySummary(ResultProtocol):
    """The tracked trajectory.

    Attributes
    ----------
    duration_s : float
    speed : float
        Time-scale factor.
    moves : list of dict
        The planned moves.
    """

    duration_s: float
    speed: float
    moves: list[dict[str, Any]]

    @classmethod
    def of(cls, traj: Trajectory) -> TrajectorySummary:
        """The summary of a trajectory.

        Parameters
        ----------
        traj : Trajectory

        Returns
        -------
        TrajectorySummary
        """
        return cls(duration_s=traj.duration, speed=traj.speed,
                   moves=[vars(m) for m in traj.moves])

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class AblationTargets(ResultProtocol):
    """The issue's two targets for the best learned pipeline, measured.

    Attributes
    ----------
    best_below_observer_percent : float
        Reduction of the max error against observer-based compensation [%].
    target_below_observer_percent : float
    met_below_observer : bool
    best_above_oracle_percent : float
        Excess over the oracle's max error [%].
    target_above_oracle_percent : float
    met_near_oracle : bool
    """

    best_below_observer_percent: float
    target_below_observer_percent: float
    met_below_observer: bool
    best_above_oracle_percent: float
    target_above_oracle_percent: float
    met_near_oracle: bool

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class SmootherSummary(ResultProtocol):
    """Error of the smoothed tau_R and of the observer's estimate against the truth
    (medians over the ablation's seeds).

    Attributes
    ----------
    tau_rmse, observer_tau_rmse, true_tau_rms : float
        [rad/s^2].
    tau_lag_s, observer_tau_lag_s : float
        [s].
    alpha_dot_rmse, observer_alpha_dot_rmse : float
        [rad/s].
    q : dict of str to float
        The smoother's noise intensities.
    """

    tau_rmse: float
    tau_lag_s: float
    observer_tau_rmse: float
    observer_tau_lag_s: float
    alpha_dot_rmse: float
    observer_alpha_dot_rmse: float
    true_tau_rms: float
    q: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class LawFitSummary(ResultProtocol):
    """The friction law fitted to each seed's logged swing-up
    (:func:`~workbench.sim.greybox.fit_friction_swingup`), the greybox pipelines' prior
    mean: medians over the seeds, the per-seed numbers and the truth's law.

    Attributes
    ----------
    viscous, coulomb, epsilon : float
        theta_v [1/s], theta_c [rad/s^2], eps [rad/s] (medians).
    q_r : float
        The residual's random-walk intensity [rad^2/s^5] (median).
    tau_rmse, tau_rmse_slow, tau_rmse_fast : float or None
        The reconstructed tau_R (law + residual) against the truth over the swing-up,
        all samples, |alpha_dot| < 0.3 rad/s and above [rad/s^2] (medians).
    tau_coverage_2sigma : float or None
        Share of the samples whose tau_R error is within twice its posterior std (median).
    true_law : dict or None
        theta_v, theta_c, eps of the simulated truth (None when its friction is not
        viscous + Coulomb).
    per_seed : list of dict
        Every seed's :meth:`~workbench.sim.greybox.FrictionLawFit.summary` with ``seed``.
    """

    viscous: float
    coulomb: float
    epsilon: float
    q_r: float
    tau_rmse: float | None
    tau_rmse_slow: float | None
    tau_rmse_fast: float | None
    tau_coverage_2sigma: float | None
    true_law: dict[str, float] | None
    per_seed: list[dict[str, Any]]

    @classmethod
    def of(cls, per_seed: list[dict[str, Any]], params) -> LawFitSummary | None:
        """Medians of the per-seed summaries (None without any).

        Parameters
        ----------
        per_seed : list of dict
            :meth:`FrictionLawFit.summary` of each seed, with ``seed``.
        params : Parameters
            The simulated rig (its truth's law is reported beside the fit).

        Returns
        -------
        LawFitSummary or None
        """
        if not per_seed:
            return None

        def med(k):
            v = [d[k] for d in per_seed if d.get(k) is not None]
            return float(np.median(v)) if v else None

        eff = params.effects
        true = None
        if "joint_viscous" in eff and "joint_coulomb" in eff:
            ma2 = params.plant["m"] * params.plant["a"] ** 2
            true = {"viscous": -eff["joint_viscous"]["b"] / ma2,
                    "coulomb": -eff["joint_coulomb"]["m_R0"] / ma2,
                    "epsilon": eff["joint_coulomb"]["epsilon"]}
        return cls(viscous=med("viscous"), coulomb=med("coulomb"), epsilon=med("epsilon"),
                   q_r=med("q_r"), tau_rmse=med("tau_rmse"), tau_rmse_slow=med("tau_rmse_slow"),
                   tau_rmse_fast=med("tau_rmse_fast"),
                   tau_coverage_2sigma=med("tau_coverage_2sigma"), true_law=true,
                   per_seed=per_seed)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class AblationResult(ResultProtocol):
    """What each ingredient of the GP pipeline does (:func:`~workbench.studies.experiment.ablation`).

    Attributes
    ----------
    table : dict
        Row -> ``max_tracking_error``, ``rms_tracking_error`` [m], ``gp_rmse_vs_true``
        [rad/s^2] (None without a GP): medians over the seeds whose runs completed.
    spread : dict
        Row -> metric -> ``q25_q75``, ``min_max``, ``n`` (None without values).
    per_seed : dict
        Row -> list of the per-seed values.
    best_pipeline : str or None
        The pipeline with the smallest median max error.
    reduction_percent_best : float or None
        Best pipeline against the observer, medians [%], positive when the GP is better.
    targets : AblationTargets or None
    smoother : SmootherSummary or None
    at_bounds : dict
        Per pipeline, the hyperparameters at a search bound, by seed.
    failed : list of dict
        ``seed``, ``row``, ``reason``.
    seeds : list of int
    n_restarts, n_train : int
    sensors : dict
        Quantisation and noise levels of the runs.
    runtime_s : float
    law_fit : LawFitSummary or None
        The grey-box friction law of the greybox pipelines, per seed and medians.
    """

    table: dict[str, dict[str, float | None]]
    spread: dict[str, dict[str, Any]]
    per_seed: dict[str, list]
    best_pipeline: str | None
    reduction_percent_best: float | None
    targets: AblationTargets | None
    smoother: SmootherSummary | None
    at_bounds: dict[str, dict[str, list]]
    failed: list[dict[str, Any]]
    seeds: list[int]
    n_restarts: int
    n_train: int
    sensors: dict[str, float]
    runtime_s: float
    law_fit: LawFitSummary | None = None

    def detail(self) -> dict[str, Any]:
        """The JSON of everything but the table, the best pipeline and its reduction
        (``reproduce.json``'s ``ablation_detail``)."""
        return {"ablation_spread": self.spread, "ablation_per_seed": self.per_seed,
                "targets": None if self.targets is None else self.targets.to_dict(),
                "smoother": None if self.smoother is None else self.smoother.to_dict(),
                "at_bounds": self.at_bounds, "failed": self.failed, "seeds": self.seeds,
                "n_restarts": self.n_restarts, "n_train": self.n_train,
                "sensors": self.sensors, "runtime_s": self.runtime_s,
                "law_fit": None if self.law_fit is None else self.law_fit.to_dict()}

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``ablation`` (the table), ``ablation_spread``,
        ``ablation_per_seed``, ``best_pipeline``, ``reduction_percent_best``, then the rest
        of :meth:`detail`."""
        d = self.detail()
        head = {"ablation": self.table, "ablation_spread": d.pop("ablation_spread"),
                "ablation_per_seed": d.pop("ablation_per_seed"),
                "best_pipeline": self.best_pipeline,
                "reduction_percent_best": self.reduction_percent_best}
        return {**head, **d}


@dataclass
class ReproduceSummary(ResultProtocol):
    """The summary of the paper's experiment (``reproduce.json``).

    Attributes
    ----------
    modes : dict of str to ModeOutcome
        The tracking runs ``"none"``, ``"observer"``, ``"gp"`` (same trajectory and noise).
    reduction_percent, reduction_percent_rms : float or None
        GP against observer, max and RMS error [%]: ``100 (e_observer - e_gp) /
        e_observer``, positive when the GP is better, the sign used everywhere (None
        when a run did not complete).
    reduction_percent_vs_none : dict or None
        Observer and GP against no compensation, max error [%].
    swingup : SwingupSummary
    gp : GPSummary
    trajectory : TrajectorySummary
    seed : int
    params_digest : str
    gp_alternative : AlternativeGPSummary or None
    ablation : AblationResult or None
    warnings : list of str
    integration : dict or None
        :func:`~workbench.sim.runs.integration_check`.
    runtime_s : float
    paper_claim_percent : float
        :data:`PAPER_CLAIM_PERCENT`.
    """

    modes: dict[str, ModeOutcome]
    reduction_percent: float | None
    reduction_percent_rms: float | None
    reduction_percent_vs_none: dict[str, float] | None
    swingup: SwingupSummary
    gp: GPSummary
    trajectory: TrajectorySummary
    seed: int
    params_digest: str
    gp_alternative: AlternativeGPSummary | None = None
    ablation: AblationResult | None = None
    warnings: list[str] = field(default_factory=list)
    integration: dict[str, Any] | None = None
    runtime_s: float = 0.0
    paper_claim_percent: float = PAPER_CLAIM_PERCENT

    @property
    def max_tracking_error(self) -> dict[str, float]:
        """Mode -> max |y - y_ref| [m]."""
        return {m: o.max_tracking_error for m, o in self.modes.items()}

    @property
    def rms_tracking_error(self) -> dict[str, float]:
        """Mode -> RMS of y - y_ref [m]."""
        return {m: o.rms_tracking_error for m, o in self.modes.items()}

    @property
    def status(self) -> dict[str, RunStatus]:
        """Mode -> status of its tracking run."""
        return {m: o.status for m, o in self.modes.items()}

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``workbench reproduce`` (without its ``figures``)."""
        d: dict[str, Any] = {
            "max_tracking_error": self.max_tracking_error,
            "rms_tracking_error": self.rms_tracking_error,
            "reduction_percent": self.reduction_percent,
            "reduction_percent_rms": self.reduction_percent_rms,
            "reduction_percent_vs_none": self.reduction_percent_vs_none,
            "paper_claim_percent": self.paper_claim_percent,
            "status": self.status,
            "status_by_mode": {m: o.to_dict() for m, o in self.modes.items()},
            "swingup": self.swingup.to_dict(),
            "gp": self.gp.to_dict(),
            "trajectory": self.trajectory.to_dict(),
            "seed": self.seed,
            "params_digest": self.params_digest,
        }
        if self.gp_alternative is not None:
            d["gp_alternative"] = self.gp_alternative.to_dict()
        if self.ablation is not None:
            d["ablation"] = self.ablation.table
            d["best_pipeline"] = self.ablation.best_pipeline
            d["reduction_percent_best"] = self.ablation.reduction_percent_best
            d["ablation_detail"] = self.ablation.detail()
        d["warnings"] = list(self.warnings)
        if self.integration is not None:
            d["integration"] = self.integration
        d["runtime_s"] = self.runtime_s
        return d


#: Fields of a stage's JSON beyond ``status`` and ``reason``, by kind of stage.
_STAGE_FIELDS: dict[str, tuple[str, ...]] = {
    "skipped": (),
    "swingup": ("t_fail", "max_abs_x", "rail_half_length"),
    "tracking": ("t_fail", "max_tracking_error", "rms_tracking_error"),
}


@dataclass
class StageOutcome(ResultProtocol):
    """Outcome of one stage of an experiment that failed on the truth plant.

    Attributes
    ----------
    status : RunStatus
        ``OK``, ``DIVERGED``, ``NO_HANDOVER`` (a run's) or ``SKIPPED``.
    reason : str
    t_fail : float or None
        Time of the first bad sample of a run [s].
    max_abs_x, rail_half_length : float or None
        Of the swing-up [m].
    max_tracking_error, rms_tracking_error : float or None
        Of a tracking run [m].
    kind : {"skipped", "swingup", "tracking"}
        Which of the fields the stage has (and its JSON shows).
    """

    status: RunStatus
    reason: str
    t_fail: float | None = None
    max_abs_x: float | None = None
    rail_half_length: float | None = None
    max_tracking_error: float | None = None
    rms_tracking_error: float | None = None
    kind: str = "skipped"

    @classmethod
    def skipped(cls, reason: str) -> StageOutcome:
        """A stage that did not run.

        Parameters
        ----------
        reason : str

        Returns
        -------
        StageOutcome
        """
        return cls(status=RunStatus.SKIPPED, reason=reason)

    @classmethod
    def of_swingup(cls, sw: SimResult) -> StageOutcome:
        """The swing-up stage.

        Parameters
        ----------
        sw : SimResult

        Returns
        -------
        StageOutcome
        """
        return cls(status=sw.status, reason=sw.message, t_fail=sw.t_fail,
                   max_abs_x=sw.info.get("max_abs_x"),
                   rail_half_length=sw.info.get("rail_half_length"), kind="swingup")

    @classmethod
    def of_tracking(cls, run: SimResult) -> StageOutcome:
        """A tracking stage.

        Parameters
        ----------
        run : SimResult

        Returns
        -------
        StageOutcome
        """
        return cls(status=run.status, reason=run.message, t_fail=run.t_fail,
                   max_tracking_error=run.info["max_tracking_error"],
                   rms_tracking_error=run.info["rms_tracking_error"], kind="tracking")

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``status``, ``reason`` and the fields of its kind."""
        return {"status": self.status, "reason": self.reason,
                **{k: getattr(self, k) for k in _STAGE_FIELDS[self.kind]}}


@dataclass
class FailedSummary(ResultProtocol):
    """What is left of the experiment when a stage failed on the truth plant
    (``reproduce.json`` of a failed run).

    Attributes
    ----------
    failed_stage : str
    reason : str
    stages : dict of str to StageOutcome
        Every stage of the experiment in order.
    seed : int
    params_digest : str
    truth_effects : dict
        The truth plant's effects and their parameters.
    status : RunStatus
        ``FAILED``.
    """

    failed_stage: str
    reason: str
    stages: dict[str, StageOutcome]
    seed: int
    params_digest: str
    truth_effects: dict[str, dict[str, float]]
    status: RunStatus = RunStatus.FAILED

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return {"status": self.status, "failed_stage": self.failed_stage,
                "reason": self.reason,
                "stages": {k: v.to_dict() for k, v in self.stages.items()},
                "seed": self.seed, "params_digest": self.params_digest,
                "truth_effects": self.truth_effects}


__all__ = ["AblationResult", "AblationTargets", "AlternativeGPSummary", "COMPARED_MODES",
           "FailedSummary", "GPSummary", "LawFitSummary", "ModeOutcome", "PAPER_CLAIM_PERCENT",
           "ReproduceSummary", "SmootherSummary", "StageOutcome", "SwingupSummary",
           "TrajectorySummary"]
