"""Monte Carlo under parameter uncertainty of the truth plant.

Each run i draws a truth plant from the parameter set's ``[uncertainty]`` table
(:mod:`workbench.model.uncertainty`) with the generator seeded by ``(seed, i)`` (numpy
``SeedSequence``), which also gives the noise seeds of its swing-up and its tracking
run; the controller and observer keep the set's nominal values. So run i is the same
whatever the number of workers, the chunking or the scheduler, and any run can be
re-run alone (:func:`rerun`).

Runs are grouped in chunks (tasks of :func:`workbench.parallel.map_tasks`); each chunk
runs its swing-ups and its tracking runs side by side with
:class:`~workbench.sim.loop.BatchRunner` on the one compiled loop of the truth's effects
(compiled once per process, from the shared cache).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.errors import OptionError, ParameterError
from workbench.validate import check_seed
from workbench.gp.export import zero_loop_vector
from workbench.model.params import Parameters
from workbench.model.uncertainty import sample
from workbench.parallel import map_tasks
from workbench.robust.results import Distribution, MonteCarloSummary, Rate
from workbench.sim.runs import loop_for, simulate_swingup, swingup_samples, track
from workbench.sim.loop import BatchRunner
from workbench.sim.planner import paper_trajectory
from workbench.sim.setup import swingup_setup, tracking_setup
from workbench.status import RunStatus
from workbench.validate import check_count, check_type, is_real
from workbench.model.uncertainty import admissible_range
from workbench.protocol import ResultProtocol

if TYPE_CHECKING:      # annotations only
    from workbench.sim.loop import SimResult


def run_seeds(seed: int, i: int) -> tuple[np.random.Generator, int, int]:
    """Generator of run ``i``'s parameter draws and its swing-up and tracking noise seeds.

    Parameters
    ----------
    seed : int
        Study seed.
    i : int
        Run index.

    Returns
    -------
    (numpy.random.Generator, int, int)
        The run's generator (seeded by ``SeedSequence([seed, i])``) and the noise seeds of
        its swing-up and tracking run.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(i)]))
    s_sw, s_tr = (int(v) for v in rng.integers(0, 2 ** 62, size=2))
    return rng, s_sw, s_tr


#: GP loop form of the Monte Carlo loop: the modes "none" and "observer" never use the GP,
#: and the smallest Chebyshev form keeps the step shorter than the 384-coefficient
#: default (``python benchmarks/bench_montecarlo.py`` prints the ratio; the selector adds
#: an exact 0 for the unused source, so the runs equal
#: :func:`~workbench.sim.runs.track` with the default loop; tested).
NO_GP_FORM: tuple[str, int] = ("cheb", 2)


@lru_cache(maxsize=None)
def _runner(effects: tuple[str, ...], batch: int, threads: int):
    return BatchRunner(loop_for(effects, NO_GP_FORM), batch=batch, n_threads=threads)


def _specs(nominal: Parameters, truth: Parameters, s_sw: int, s_tr: int, mode: str, traj,
           swingup: bool):
    gp = zero_loop_vector(NO_GP_FORM)
    tr = tracking_setup(nominal, traj, s_tr, mode, gp, truth=truth).spec()
    if not swingup:
        return tr, None
    n = swingup_samples(12.0, nominal.design["sample_time"])
    return tr, swingup_setup(nominal, n, s_sw, mode, gp, truth=truth).spec()


def run_chunk(task: dict) -> list[dict[str, Any]]:
    """Runs ``task["indices"]`` of a Monte Carlo study (a pure function of ``task``).

    ``task`` keys: ``params`` (the nominal set with its uncertainty), ``seed``,
    ``indices``, ``mode``, ``swingup``, ``batch``, ``threads``; ``nominal`` (optional,
    True: the nominal plant instead of a drawn one, with the same noise seeds).

    Parameters
    ----------
    task : dict
        The chunk, as built by :func:`montecarlo`.

    Returns
    -------
    list of dict
        One row per run: ``run``, ``params`` (drawn values, SI units), ``noise_seeds``,
        tracking outcome (``max_tracking_error`` [m] ...) and, with swing-ups, the
        swing-up outcome (``handover_time_s`` [s] ...).
    """
    nom: Parameters = task["params"]
    Ts = nom.design["sample_time"]
    traj = paper_trajectory(nom)
    runner = _runner(tuple(nom.effects), int(task["batch"]), int(task["threads"]))
    half = nom.plant["rail_length"] / 2
    rows, tr_specs, sw_specs = [], [], []
    for i in task["indices"]:
        rng, s_sw, s_tr = run_seeds(task["seed"], i)
        # the nominal reference run: the nominal plant with run i's noise
        truth, drawn = (nom, {}) if task.get("nominal") else sample(nom, nom.uncertainty, rng)
        tr, sw = _specs(nom, truth, s_sw, s_tr, task["mode"], traj, task["swingup"])
        tr_specs.append(tr)
        if sw is not None:
            sw_specs.append(sw)
        rows.append({"run": int(i), "params": drawn, "noise_seeds": [s_sw, s_tr]})
    out = runner.run(tr_specs, half, keep=("y", "y_ref"))
    for row, ((y, y_ref), k, msg) in zip(rows, out):
        e = np.abs(y - y_ref)
        row["tracking_status"] = RunStatus.OK if k is None else RunStatus.DIVERGED
        row["tracking_message"] = msg or "completed"
        row["max_tracking_error"] = float(e.max()) if k is None else None
        row["rms_tracking_error"] = float(np.sqrt(np.mean(e ** 2))) if k is None else None
    if sw_specs:
        out = runner.run(sw_specs, half, keep=("switch", "x"))
        for row, ((switch, x), k, msg) in zip(rows, out):
            sw_idx = np.flatnonzero(switch > 0.5)
            t_sw = float(sw_idx[0] * Ts) if len(sw_idx) else None
            row["swingup_success"] = bool(k is None and t_sw is not None)
            row["handover_time_s"] = t_sw
            row["swingup_max_abs_x"] = float(np.abs(x).max())
            row["swingup_message"] = msg or ("completed" if t_sw is not None else "no hand-over")
    return rows


@dataclass
class MonteCarloResult(ResultProtocol):
    """A Monte Carlo study; ``summary.to_dict()`` is the JSON of ``workbench montecarlo``.

    Attributes
    ----------
    summary : MonteCarloSummary
    runs : list of dict
        One row per run (:func:`run_chunk`), by run index.
    """

    summary: MonteCarloSummary
    runs: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The summary's JSON (``workbench montecarlo --json``)."""
        return self.summary.to_dict()

    def text(self) -> str:
        """The summary in plain text."""
        return self.summary.text()

    def plot(self, ax: Any = None) -> Any:
        """Histograms of the runs (:func:`workbench.robust.plots.plot_montecarlo`).

        Parameters
        ----------
        ax : matplotlib Axes (one, or two with swing-ups), optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.robust.plots import plot_montecarlo

        return plot_montecarlo(self, ax=ax)


#: Default tolerance of a run: its max tracking error at most this many times the nominal
#: run's (the nominal plant with run 0's noise). A choice, not a measurement: a run that
#: tracks three times worse than the design point is an outlier a reviewer should see
#: (``--tolerance MM`` or ``--tolerance-factor F`` set another bound).
TOLERANCE_FACTOR = 3.0


def _tolerance(nominal_error: float | None, tolerance: float | None, factor: float
               ) -> dict[str, Any]:
    """The tolerance on the max tracking error [m] and where it comes from."""
    if tolerance is not None:
        return {"max_tracking_error": float(tolerance), "source": "given (--tolerance)",
                "factor": None, "nominal_max_tracking_error": nominal_error}
    if nominal_error is None:
        return {"max_tracking_error": None, "factor": float(factor),
                "nominal_max_tracking_error": None,
                "source": "none: the nominal run did not complete"}
    return {"max_tracking_error": float(factor) * nominal_error, "factor": float(factor),
            "nominal_max_tracking_error": nominal_error,
            "source": f"{factor:g} x the nominal run's max tracking error"}


def nominal_tolerance(params: Parameters, seed: int = 0, mode: str = "observer",
                      tolerance: float | None = None,
                      factor: float = TOLERANCE_FACTOR) -> dict[str, Any]:
    """The tolerance on a study's max tracking error and where it comes from.

    Without ``tolerance`` it is ``factor`` times the max tracking error of the study's
    nominal run: the nominal plant tracking the paper's trajectory with run 0's noise
    (:func:`run_chunk` with ``nominal``), the same for the study and for ``--run I``.

    Parameters
    ----------
    params : Parameters
        The study's nominal set.
    seed : int
        The study's seed.
    mode : {"none", "observer"}
        Compensation, as in the study.
    tolerance : float, optional
        A given bound [m] (then no nominal run is made).
    factor : float
        Times the nominal run's max tracking error.

    Returns
    -------
    dict
        ``max_tracking_error`` [m] (None when the nominal run did not complete),
        ``nominal_max_tracking_error`` [m], ``factor`` and ``source``.
    """
    if tolerance is not None:
        return _tolerance(None, tolerance, factor)
    nominal = run_chunk({"params": params, "seed": seed, "indices": [0], "mode": mode,
                         "swingup": False, "batch": 1, "threads": 1, "nominal": True})[0]
    return _tolerance(nominal["max_tracking_error"], None, factor)


def judge(row: dict[str, Any], tol: float | None) -> dict[str, Any]:
    """Mark a run ``"ok"`` or ``"failed"``, with why (in place; returns the row).

    A run fails when its tracking run did not complete, when its max tracking error
    exceeds the tolerance ``tol`` [m], or when its swing-up did not hand over.

    Parameters
    ----------
    row : dict
        A row of :func:`run_chunk`.
    tol : float or None
        Tolerance on the max tracking error [m] (None: not checked).

    Returns
    -------
    dict
        The row with ``outcome`` (``"ok"`` or ``"failed"``) and ``failed_because``.
    """
    why = []
    if row["tracking_status"] != RunStatus.OK:
        why.append(f"tracking {row['tracking_status']}: {row['tracking_message']}")
    elif tol is not None and row["max_tracking_error"] > tol:
        why.append(f"max |e| = {1e3 * row['max_tracking_error']:.3f} mm > tolerance "
                   f"{1e3 * tol:.3f} mm")
    if "swingup_success" in row and not row["swingup_success"]:
        why.append(f"swing-up: {row['swingup_message']}")
    row["outcome"] = "ok" if not why else "failed"
    row["failed_because"] = "; ".join(why)
    return row


def _drawn_spread(params: Parameters, rows) -> dict[str, Any]:
    """Per uncertain key the spread actually drawn: a normal is truncated to the
    admissible range by redrawing, so its std parameter is not the std of the draws."""
    out = {}
    for key, spec in sorted(params.uncertainty.items()):
        v = np.asarray([r["params"][key] for r in rows], float)
        lo, hi = admissible_range(key, params.library)
        d = {"std_drawn": float(v.std()) if v.size else None, "n": int(v.size)}
        if spec["dist"] == "normal":
            d.update(truncated_to=[lo, hi], note=(
                f"normal with std {spec['std']:g} about the nominal value, truncated to the "
                f"admissible range ({lo:g}, {hi:g}) by redrawing: 'std' is the untruncated "
                "distribution's, std_drawn that of the values drawn"))
        out[key] = d
    return out


_check_count = check_count


def montecarlo(params: Parameters, runs: int = 200, seed: int = 0, mode: str = "observer",
               swingup: bool = True, chunk: int = 64, batch: int = 16, threads: int = 1,
               workers: int | None = None, scheduler: str | None = None, n_worst: int = 5,
               progress: bool = False, tolerance: float | None = None,
               tolerance_factor: float = TOLERANCE_FACTOR, dashboard: bool = False
               ) -> MonteCarloResult:
    """Closed-loop runs with truth plants drawn from ``params.uncertainty``.

    Parameters
    ----------
    params : Parameters
        Nominal set (controller, observer, nominal truth) with an ``[uncertainty]`` table.
    runs : int
        Number of runs.
    seed : int
        Study seed; run i is seeded by ``(seed, i)``.
    mode : {"none", "observer"}
        Compensation of the tracking runs and after the swing-up's hand-over.
    swingup : bool
        Also a 12-s swing-up per run (success, hand-over time); False: tracking only.
    chunk : int
        Runs per task.
    batch : int
        Runs side by side per mapped call of the compiled loop.
    threads : int
        Threads of the mapped call.
    workers, scheduler
        See :func:`workbench.parallel.map_tasks` (None: in this process).
    n_worst : int
        Worst runs listed (largest max tracking error, diverged first).
    progress : bool
        Show a progress bar (advancing per run).
    tolerance : float, optional
        A run whose max tracking error exceeds this [m] is failed (default:
        ``tolerance_factor`` times the nominal run's, the nominal plant tracked with run
        0's noise).
    tolerance_factor : float
        See ``tolerance`` (default :data:`TOLERANCE_FACTOR`).
    dashboard : bool
        With ``workers``: start the local cluster with its Dask dashboard and print its
        address (needs bokeh, the ``[dask]`` extra).

    Returns
    -------
    MonteCarloResult
        ``summary`` (:class:`~workbench.robust.results.MonteCarloSummary`): ``runs``, ``seed``, ``uncertainty``, ``swingup_success``
        (rate with its 95 % confidence interval), ``tracking_success``,
        ``handover_time_s`` and ``max_tracking_error`` distributions (quantiles),
        ``uncertainty_drawn`` (per key the std of the drawn values and, for a truncated
        normal, its range and a note), ``worst`` (run index, drawn parameters, noise
        seeds, outcome), ``failed_tasks`` (kept apart: the finished runs are
        summarised), ``task_retries`` (re-runs Dask made,
        :class:`~workbench.parallel.TaskReport`), ``runtime_s``, ``runs_per_s``,
        ``where``, ``tolerance`` (the bound on the max tracking error, the nominal run's
        error and where the bound comes from), ``passed`` (rate of the runs that are
        ``"ok"``: tracking completed within the tolerance and, with swing-ups, handed
        over), ``failed_runs`` (every failed run: index, why, error, drawn parameters,
        noise seeds); ``runs`` one row per run, with ``outcome`` and ``failed_because``
        (:func:`judge`).

    Raises
    ------
    ParameterError
        The set has no ``[uncertainty]`` table.
    """
    check_type(params, Parameters, "params must be a workbench Parameters set")
    if not params.uncertainty:
        raise ParameterError("the parameter set has no [uncertainty] table; add one, e.g. "
                             "[uncertainty] a = {normal = 0.01}, T1 = {uniform = [0.04, 0.06]}")
    seed = check_seed(seed)
    runs = _check_count(runs, "runs")
    chunk = _check_count(chunk, "chunk")
    batch = _check_count(batch, "batch")
    threads = _check_count(threads, "threads")
    n_worst = _check_count(n_worst, "n_worst", 0)
    if tolerance is not None and not (is_real(tolerance) and math.isfinite(tolerance)
                                      and tolerance > 0):
        raise OptionError(f"tolerance = {tolerance!r}: expected a positive number [m] (the "
                          "bound on a run's max tracking error)")
    if not (is_real(tolerance_factor) and math.isfinite(tolerance_factor)
            and tolerance_factor > 0):
        raise OptionError(f"tolerance_factor = {tolerance_factor!r}: expected a positive "
                          "number (times the nominal run's max tracking error)")
    if mode not in ("none", "observer"):
        raise OptionError(f"mode {mode!r}: expected 'none' or 'observer' (the GP needs "
                          "training data of its own)")
    tasks = [{"params": params, "seed": seed, "indices": list(range(i, min(i + chunk, runs))),
              "mode": mode, "swingup": bool(swingup), "batch": batch, "threads": threads}
             for i in range(0, runs, chunk)]
    t0 = _time.perf_counter()
    tol = nominal_tolerance(params, seed, mode, tolerance, tolerance_factor)
    rep = map_tasks(run_chunk, tasks, workers=workers, scheduler=scheduler, progress=progress,
                    desc="runs", weights=[len(t["indices"]) for t in tasks],
                    dashboard=dashboard)
    rows = [judge(r, tol["max_tracking_error"]) for res in rep.results if res is not None
            for r in res]
    runtime = _time.perf_counter() - t0
    failed = {str(i): {"runs": [tasks[i]["indices"][0], tasks[i]["indices"][-1]], "error": m}
              for i, m in rep.errors.items()}
    tr_ok = [r["tracking_status"] == RunStatus.OK for r in rows]

    def badness(r):
        return math.inf if r["max_tracking_error"] is None else r["max_tracking_error"]

    worst = sorted(rows, key=lambda r: (-badness(r), r["run"]))[:n_worst]
    summary = MonteCarloSummary(
        runs=runs, runs_completed=len(rows), seed=seed, mode=mode,
        seeding="run i: numpy SeedSequence([seed, i]) draws the parameters and the noise "
                "seeds of its swing-up and tracking run",
        uncertainty=params.uncertainty, params_digest=params.digest(),
        uncertainty_drawn=_drawn_spread(params, rows),
        tracking_success=Rate.of(sum(tr_ok), len(rows)),
        max_tracking_error=Distribution.of(r["max_tracking_error"] for r in rows),
        rms_tracking_error=Distribution.of(r["rms_tracking_error"] for r in rows),
        worst=worst, failed_tasks=failed, where=rep.where, task_retries=rep.retries,
        n_workers=rep.n_workers, chunk=chunk, runtime_s=runtime,
        runs_per_s=len(rows) / runtime if runtime > 0 else None, tolerance=tol,
        passed=Rate.of(sum(r["outcome"] == RunStatus.OK for r in rows), len(rows)),
        failed_runs=[{k: r.get(k) for k in ("run", "failed_because", "max_tracking_error",
                                            "tracking_status", "params", "noise_seeds")}
                     for r in sorted(rows, key=lambda r: r["run"]) if r["outcome"] != RunStatus.OK],
        dashboard=rep.dashboard)
    if swingup:
        summary.swingup_success = Rate.of(sum(r["swingup_success"] for r in rows), len(rows))
        summary.handover_time_s = Distribution.of(r["handover_time_s"] for r in rows)
    return MonteCarloResult(summary=summary, runs=sorted(rows, key=lambda r: r["run"]))


def rerun(params: Parameters, seed: int, run: int, mode: str = "observer",
          swingup: bool = True) -> tuple[Parameters, SimResult, SimResult]:
    """Re-run run ``run`` of a study alone with :func:`~workbench.sim.runs.track`
    and :func:`~workbench.sim.runs.simulate_swingup` (for its figures).

    Parameters
    ----------
    params : Parameters
        The study's nominal set with its ``[uncertainty]`` table.
    seed : int
        The study's seed.
    run : int
        Index of the run (>= 0).
    mode : {"none", "observer"}
        Compensation, as in the study.
    swingup : bool
        Must be True: a re-run reproduces both runs of run ``run`` (False raises
        OptionError, so that ``--run`` with ``--no-swingup`` is not silently ignored).

    Returns
    -------
    (Parameters, SimResult, SimResult)
        The drawn truth, its swing-up and its tracking run.
    """
    seed = check_seed(seed)
    if mode not in ("none", "observer"):
        raise OptionError(f"mode {mode!r}: expected 'none' or 'observer'")
    check_type(params, Parameters, "params must be a workbench Parameters set")
    if not swingup:
        raise OptionError("--run I re-runs the swing-up and the tracking run of run I; "
                          "--no-swingup does not apply (leave it out)")
    rng, s_sw, s_tr = run_seeds(seed, _check_count(run, "run", 0))
    truth, _d = sample(params, params.uncertainty, rng)
    sw = simulate_swingup(params, seed=s_sw, compensation=mode, truth=truth)
    tr = track(params, compensation=mode, seed=s_tr, truth=truth)
    return truth, sw, tr


__all__ = ["TOLERANCE_FACTOR", "MonteCarloResult", "judge", "montecarlo", "nominal_tolerance",
           "rerun", "run_chunk", "run_seeds"]
