"""Typed results of the robustness analysis (:func:`~workbench.robust.robustness.robustness`)
and of the Monte Carlo study (:func:`~workbench.robust.montecarlo.montecarlo`).

Each class names its fields once; ``to_dict()`` gives the JSON that ``workbench
robustness`` and ``workbench montecarlo`` write (the key names and their order are those
of the JSON files).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import binomtest

from workbench.files import field_values, format_table
from workbench.status import RunStatus
from workbench.protocol import ResultProtocol


# ----------------------------------------------------------------- Monte Carlo
@dataclass
class Rate(ResultProtocol):
    """A success rate with its exact (Clopper-Pearson) confidence interval.

    Attributes
    ----------
    successes, n : int
        Runs that succeeded, runs.
    rate : float or None
        ``successes / n`` (None without runs).
    ci : list of float or None
        [low, high] of the interval (None without runs).
    ci_level : float
        Confidence level [-].
    ci_method : str or None
        How the interval is computed (None without runs).
    """

    successes: int
    n: int
    rate: float | None
    ci: list[float] | None
    ci_level: float
    ci_method: str | None = None

    @classmethod
    def of(cls, k: int, n: int, level: float = 0.95) -> Rate:
        """The rate of ``k`` successes in ``n`` runs.

        Parameters
        ----------
        k, n : int
            Successes and runs.
        level : float
            Confidence level of the interval [-].

        Returns
        -------
        Rate
        """
        if n == 0:
            return cls(successes=0, n=0, rate=None, ci=None, ci_level=level)
        ci = binomtest(k, n).proportion_ci(confidence_level=level, method="exact")
        return cls(successes=int(k), n=int(n), rate=k / n, ci=[float(ci.low), float(ci.high)],
                   ci_level=level, ci_method="Clopper-Pearson (exact)")

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (no ``ci_method`` without runs)."""
        d = field_values(self)
        if self.ci_method is None:
            del d["ci_method"]
        return d


@dataclass
class Distribution(ResultProtocol):
    """Spread of a quantity over the runs that have it.

    Attributes
    ----------
    n : int
        Values (None values left out).
    mean, std, min, q05, median, q95, max : float or None
        Their statistics (None when ``n`` is 0), in the quantity's unit.
    """

    n: int
    mean: float | None = None
    std: float | None = None
    min: float | None = None
    q05: float | None = None
    median: float | None = None
    q95: float | None = None
    max: float | None = None

    @classmethod
    def of(cls, values) -> Distribution:
        """The distribution of the values that are not None.

        Parameters
        ----------
        values : iterable of float or None

        Returns
        -------
        Distribution
        """
        v = np.asarray([x for x in values if x is not None], float)
        if v.size == 0:
            return cls(n=0)
        q = np.quantile(v, [0.05, 0.5, 0.95])
        return cls(n=int(v.size), mean=float(v.mean()), std=float(v.std()),
                   min=float(v.min()), q05=float(q[0]), median=float(q[1]),
                   q95=float(q[2]), max=float(v.max()))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (``{"n": 0}`` without values)."""
        return {"n": 0} if self.n == 0 else field_values(self)


#: Failed runs printed by name (all are in the JSON and runs.tsv).
MAX_FAILED_LISTED = 20


def _pct(rate: Rate) -> str:
    if rate.rate is None:
        return "no runs"
    return (f"{100 * rate.rate:.1f} % ({rate.successes} of {rate.n}; 95 % CI "
            f"{100 * rate.ci[0]:.1f}-{100 * rate.ci[1]:.1f} %)")



@dataclass
class MonteCarloSummary(ResultProtocol):
    """The summary of a Monte Carlo study (``montecarlo.json``).

    Attributes
    ----------
    runs, runs_completed : int
        Runs asked for and runs that finished (a failed task's runs are missing).
    seed : int
    mode : str
        Compensation of the runs.
    seeding : str
        How run i is seeded.
    uncertainty : dict
        The parameter set's ``[uncertainty]`` table.
    params_digest : str
    uncertainty_drawn : dict
        Per uncertain key the std of the values drawn and, for a truncated normal, its
        range and a note.
    tracking_success : Rate
    max_tracking_error, rms_tracking_error : Distribution
        Of the completed tracking runs [m].
    worst : list of dict
        The worst runs (rows of :func:`~workbench.robust.montecarlo.run_chunk`).
    failed_tasks : dict
        Task index -> ``runs`` (first and last) and ``error``.
    where : str
        Where the runs ran.
    task_retries : dict
        Re-runs Dask made (:class:`~workbench.parallel.TaskReport`).
    n_workers : int or None
    chunk : int
        Runs per task.
    runtime_s : float
    runs_per_s : float or None
    swingup_success : Rate or None
        With swing-ups only.
    handover_time_s : Distribution or None
        With swing-ups only [s].
    tolerance : dict or None
        ``max_tracking_error`` [m] a run may reach, ``nominal_max_tracking_error`` [m],
        ``factor`` and ``source`` (how the bound was set).
    passed : Rate or None
        Runs that are ``"ok"``: tracking completed within the tolerance and, with
        swing-ups, handed over.
    failed_runs : list of dict
        Every failed run: ``run``, ``failed_because``, ``max_tracking_error``,
        ``tracking_status``, ``params``, ``noise_seeds``.
    dashboard : str or None
        Address of the Dask dashboard the study ran with (None: none).
    """

    runs: int
    runs_completed: int
    seed: int
    mode: str
    seeding: str
    uncertainty: dict[str, Any]
    params_digest: str
    uncertainty_drawn: dict[str, Any]
    tracking_success: Rate
    max_tracking_error: Distribution
    rms_tracking_error: Distribution
    worst: list[dict[str, Any]]
    failed_tasks: dict[str, Any]
    where: str
    task_retries: Any
    n_workers: int | None
    chunk: int
    runtime_s: float
    runs_per_s: float | None
    swingup_success: Rate | None = None
    handover_time_s: Distribution | None = None
    tolerance: dict[str, Any] | None = None
    passed: Rate | None = None
    failed_runs: list[dict[str, Any]] = field(default_factory=list)
    dashboard: str | None = None

    def text(self) -> str:
        """The plain-text summary (what ``workbench montecarlo`` prints)."""
        lines = [f"Monte Carlo: {self.runs_completed} of {self.runs} runs (seed {self.seed}, "
                 f"compensation {self.mode!r}, {self.where}) in {self.runtime_s:.1f} s "
                 f"({self.runs_per_s:.1f} runs/s)",
                 "uncertainty: " + ", ".join(
                     f"{k} {v['dist']} "
                     + (f"std {v['std']:g} (truncated)" if v["dist"] == "normal"
                                            else f"[{v['low']:g}, {v['high']:g}]")
                     for k, v in self.uncertainty.items())]
        if self.swingup_success is not None:
            lines.append("swing-up success: " + _pct(self.swingup_success))
            h = self.handover_time_s
            if h.n:
                lines.append(f"hand-over time [s]: median {h.median:.3f}, 5-95 % "
                             f"{h.q05:.3f}-{h.q95:.3f}, max {h.max:.3f}")
        lines.append("tracking completed: " + _pct(self.tracking_success))
        e = self.max_tracking_error
        if e.n:
            lines.append(f"max tracking error [mm]: median {1e3 * e.median:.3f}, 5-95 % "
                         f"{1e3 * e.q05:.3f}-{1e3 * e.q95:.3f}, max {1e3 * e.max:.3f}")
        tol = self.tolerance or {}
        if tol.get("max_tracking_error") is not None:
            nom = tol.get("nominal_max_tracking_error")
            lines.append(f"tolerance: max |e| <= {1e3 * tol['max_tracking_error']:.3f} mm ("
                         + (f"{tol['factor']:g} x the nominal run's {1e3 * nom:.3f} mm"
                            if tol.get("factor") is not None else "given")
                         + "); a run beyond it, or whose tracking or swing-up fails, is failed")
        elif tol:
            lines.append(f"tolerance: {tol.get('source')}")
        if self.passed is not None:
            lines.append("runs ok: " + _pct(self.passed))
        if self.failed_runs:
            lines.append(f"FAILED runs ({len(self.failed_runs)}; re-run one with --run I):")
            shown = self.failed_runs[:MAX_FAILED_LISTED]
            lines += [f"  run {f['run']}: {f['failed_because']}" for f in shown]
            if len(self.failed_runs) > len(shown):
                lines.append(f"  ... and {len(self.failed_runs) - len(shown)} more (all in the "
                             "JSON and runs.tsv)")
        rows = [{"run": w["run"], "outcome": w.get("outcome", w["tracking_status"]),
                 "max |e| [mm]": "-" if w["max_tracking_error"] is None
                 else f"{1e3 * w['max_tracking_error']:.3f}",
                 "swing-up": "" if "swingup_success" not in w else
                 (RunStatus.OK if w["swingup_success"] else w["swingup_message"]),
                 "parameters": ", ".join(f"{k} = {v:.5g}" for k, v in w["params"].items())}
                for w in self.worst]
        if rows:
            lines.append("worst runs (re-run one with --run I):")
            lines.append(format_table(rows, ["run", "outcome", "max |e| [mm]", "swing-up",
                                             "parameters"], {"swing-up": 40}))
        for i, f in self.failed_tasks.items():
            lines.append(f"FAILED task {i} (runs {f['runs'][0]}-{f['runs'][1]}): {f['error']}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``workbench montecarlo``."""
        d = field_values(self)
        for k in ("tracking_success", "max_tracking_error", "rms_tracking_error"):
            d[k] = d[k].to_dict()
        for k in ("swingup_success", "handover_time_s", "passed"):
            if d[k] is None:
                del d[k]
            else:
                d[k] = d[k].to_dict()
        return d


# ----------------------------------------------------------------- robustness
@dataclass
class SwingupMetrics(ResultProtocol):
    """A swing-up on one plant.

    Attributes
    ----------
    success : bool
        Completed and handed over.
    status : RunStatus
    message : str
    handover_time_s : float or None
        [s].
    max_abs_x, rail_half_length : float
        Carriage excursion and the rail's half-length [m].
    """

    success: bool
    status: RunStatus
    message: str
    handover_time_s: float | None
    max_abs_x: float
    rail_half_length: float

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class TrackingMetrics(ResultProtocol):
    """A 12-s tracking run on one plant.

    Attributes
    ----------
    status : RunStatus
    message : str
    max_tracking_error, rms_tracking_error : float
        Up to the failure for a diverged run [m].
    max_abs_x : float
        Carriage excursion [m].
    """

    status: RunStatus
    message: str
    max_tracking_error: float
    rms_tracking_error: float
    max_abs_x: float

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return field_values(self)


@dataclass
class Margin(ResultProtocol):
    """The value of one quantity the loop tolerates (:func:`~workbench.robust.find_margin`).

    Attributes
    ----------
    tolerated : float or None
        The last tolerated value (None when not even the search's start is, or when the
        nominal run itself failed).
    failure : str or None
        Why the first failing value failed (None when even the search limit is tolerated).
    unit, meaning, mode, method : str or None
        The quantity's unit and meaning, the compensation and how the margin was found
        (None when the nominal run failed and there was no search).
    failed_at : float or None
        The first failing value seen.
    bounded : bool or None
        True when the search limit itself was tolerated.
    evaluations : int or None
        Simulations of the search.
    truth_value : float or None
        The truth plant's value of the quantity (None when the truth has none).
    truth_inside : bool or None
        Whether it is tolerated.
    """

    tolerated: float | None
    failure: str | None
    unit: str | None = None
    meaning: str | None = None
    mode: str | None = None
    method: str | None = None
    failed_at: float | None = None
    bounded: bool | None = None
    evaluations: int | None = None
    truth_value: float | None = None
    truth_inside: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: only ``tolerated`` and ``failure`` without a search, the truth's
        value when there is one."""
        if self.method is None:
            return {"tolerated": self.tolerated, "failure": self.failure}
        d: dict[str, Any] = {"unit": self.unit, "meaning": self.meaning, "mode": self.mode,
                             "method": self.method, "tolerated": self.tolerated,
                             "failed_at": self.failed_at}
        # the key order of the files: a search that failed at its start lists bounded first
        tail = ("bounded", "failure") if self.tolerated is None else ("failure", "bounded")
        d.update({k: getattr(self, k) for k in tail})
        d["evaluations"] = self.evaluations
        if self.truth_value is not None:
            d["truth_value"], d["truth_inside"] = self.truth_value, self.truth_inside
        return d


@dataclass
class LinearMargins(ResultProtocol):
    """A margin of the linearised loop at each frozen angle.

    Attributes
    ----------
    alpha : list of float
        Frozen angles [rad].
    value : list of float
        The margin at each angle [s].
    min : float
        The smallest over the angles [s].
    phase_margin_deg : list of float or None
        Of the limiting crossover at each angle [deg] (delay margins only).
    crossover_rad_s : list of float or None
        The limiting crossover frequency at each angle [rad/s] (delay margins only).
    """

    alpha: list[float]
    value: list[float]
    min: float
    phase_margin_deg: list[float] | None = None
    crossover_rad_s: list[float | None] | None = None

    @classmethod
    def of_delay(cls, tab: dict[str, Any]) -> LinearMargins:
        """From a table of :func:`~workbench.robust.linear.linear_delay_margins`.

        Parameters
        ----------
        tab : dict
            ``alpha``, ``value``, ``min`` and ``details`` (per angle).

        Returns
        -------
        LinearMargins
        """
        return cls(alpha=tab["alpha"], value=tab["value"], min=tab["min"],
                   phase_margin_deg=[d["phase_margin_deg"] for d in tab["details"]],
                   crossover_rad_s=[d["crossover_rad_s"] for d in tab["details"]])

    @classmethod
    def of_lag(cls, tab: dict[str, Any]) -> LinearMargins:
        """From :func:`~workbench.robust.linear.lag_margin`.

        Parameters
        ----------
        tab : dict
            ``alpha``, ``value``, ``min``.

        Returns
        -------
        LinearMargins
        """
        return cls(alpha=tab["alpha"], value=tab["value"], min=tab["min"])

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (a lag margin has no phase margins and crossovers)."""
        d = field_values(self)
        if self.phase_margin_deg is None:
            del d["phase_margin_deg"], d["crossover_rad_s"]
        return d


@dataclass
class MarginsCompared(ResultProtocol):
    """A margin found in simulation against the linearised loops' (dead time or T2).

    Attributes
    ----------
    simulated : dict of str to float or None
        Mode -> the tolerated value in simulation [s] (None: not found).
    linearised_state_feedback : LinearMargins
    linearised_observer_based : dict of str to LinearMargins
        By mode.
    """

    simulated: dict[str, float | None]
    linearised_state_feedback: LinearMargins
    linearised_observer_based: dict[str, LinearMargins]

    def to_dict(self) -> dict[str, Any]:
        """The JSON form."""
        return {"simulated": self.simulated,
                "linearised_state_feedback": self.linearised_state_feedback.to_dict(),
                "linearised_observer_based": {m: t.to_dict() for m, t in
                                              self.linearised_observer_based.items()}}


@dataclass
class RobustnessSummary(ResultProtocol):
    """The summary of the robustness analysis (``robustness.json``).

    Attributes
    ----------
    nominal_digest, truth_digest : str
    truth_differs : bool
    truth_effects : dict
        The truth plant's effects and their parameters.
    swingup : dict of str to SwingupMetrics
        ``"nominal"`` and ``"truth"``.
    tracking : dict of str to dict of str to TrackingMetrics
        Plant -> mode -> run.
    margins : dict of str to dict of str to Margin
        Quantity (:data:`~workbench.robust.robustness.MARGIN_SPECS`) -> mode -> margin.
    delay_margin_s, lag_margin_T2_s : MarginsCompared
        Dead time and second time constant, simulated and linearised [s].
    sample_time_s : float
    error_factor : float
        Tolerated error as a multiple of the nominal run's [-].
    seed : int
    lag_certificate : dict or None
        :func:`~workbench.robust.augmented.lag_certificate` (with ``certify_lag``).
    agreement : list of str
        The simulated against the linearised margins, in words.
    runtime_s : float
    """

    nominal_digest: str
    truth_digest: str
    truth_differs: bool
    truth_effects: dict[str, dict[str, float]]
    swingup: dict[str, SwingupMetrics]
    tracking: dict[str, dict[str, TrackingMetrics]]
    margins: dict[str, dict[str, Margin]]
    delay_margin_s: MarginsCompared
    lag_margin_T2_s: MarginsCompared
    sample_time_s: float
    error_factor: float
    seed: int
    lag_certificate: dict[str, Any] | None = None
    agreement: list[str] = field(default_factory=list)
    runtime_s: float = 0.0

    def text(self) -> str:
        """The plain-text summary (what ``workbench robustness`` prints)."""
        lines = ["Robustness of the design to the truth plant (seed %d)" % self.seed]
        rows = [{"plant": k, "swing-up": RunStatus.OK if v.success else v.status,
                 "hand-over [s]": "-" if v.handover_time_s is None else f"{v.handover_time_s:.3f}",
                 "max |x| [m]": f"{v.max_abs_x:.3f}"} for k, v in self.swingup.items()]
        lines.append(format_table(rows, ["plant", "swing-up", "hand-over [s]", "max |x| [m]"]))
        rows = []
        for plant_, by_mode in self.tracking.items():
            for m, v in by_mode.items():
                rows.append({"plant": plant_, "compensation": m, "status": v.status,
                             "max |e| [mm]": f"{1e3 * v.max_tracking_error:.3f}",
                             "rms [mm]": f"{1e3 * v.rms_tracking_error:.3f}"})
        lines.append(format_table(rows, ["plant", "compensation", "status", "max |e| [mm]",
                                         "rms [mm]"]))
        rows = []
        for k, by_mode in self.margins.items():
            for m, v in by_mode.items():
                tol = v.tolerated
                rows.append({"margin": k, "compensation": m,
                             "tolerated": "-" if tol is None else
                             f"{'>= ' if v.bounded else ''}{tol:.4g} {v.unit or ''}",
                             "truth": "" if v.truth_value is None else
                             f"{v.truth_value:.4g} ({'inside' if v.truth_inside else 'OUTSIDE'})",
                             "fails by": v.failure or ""})
        lines.append(format_table(rows, ["margin", "compensation", "tolerated", "truth",
                                         "fails by"],
                                  {"fails by": 60}))
        dm = self.delay_margin_s
        lines.append("delay margin [ms]: simulated " + ", ".join(
            f"{m} {1e3 * v:.3g}" for m, v in dm.simulated.items() if v is not None)
            + "; linearised state feedback min " + f"{1e3 * dm.linearised_state_feedback.min:.3g}"
            + "; linearised observer based min " + ", ".join(
                f"{m} {1e3 * t.min:.3g}" for m, t in dm.linearised_observer_based.items()))
        lines.extend(self.agreement)
        if self.lag_certificate is not None:
            lines.append("certificate: " + self.lag_certificate["statement"])
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``workbench robustness``."""
        d: dict[str, Any] = {
            "nominal_digest": self.nominal_digest, "truth_digest": self.truth_digest,
            "truth_differs": self.truth_differs, "truth_effects": self.truth_effects,
            "swingup": {k: v.to_dict() for k, v in self.swingup.items()},
            "tracking": {k: {m: v.to_dict() for m, v in by.items()}
                         for k, by in self.tracking.items()},
            "margins": {k: {m: v.to_dict() for m, v in by.items()}
                        for k, by in self.margins.items()},
            "delay_margin_s": self.delay_margin_s.to_dict(),
            "lag_margin_T2_s": self.lag_margin_T2_s.to_dict(),
            "sample_time_s": self.sample_time_s, "error_factor": self.error_factor,
            "seed": self.seed,
        }
        if self.lag_certificate is not None:
            d["lag_certificate"] = self.lag_certificate
        d["agreement"] = list(self.agreement)
        d["runtime_s"] = self.runtime_s
        return d

    def plot(self, ax: Any = None) -> Any:
        """The delay margins over the angle and the simulated margins
        (:func:`workbench.robust.plots.plot_delay_margins`).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.robust.plots import plot_delay_margins

        return plot_delay_margins(self, ax=ax)


__all__ = ["Distribution", "LinearMargins", "Margin", "MarginsCompared", "MonteCarloSummary",
           "Rate", "RobustnessSummary", "SwingupMetrics", "TrackingMetrics"]
