"""Sweep: where does the GP-based compensation help, and where not?

One dimension at a time around the parameter set in force (the others at their
nominal values), for several noise seeds:

``friction_scale``  scale of the friction amplitudes (b and m_R0 of (2)) [-]
``noise_std``       measurement noise std of alpha [rad] and x [m]
``s_O``             observer eigenvalue [rad/s]
``speed``           trajectory time-scale factor [-]
``n_train``         GP training points [-]
``epsilon``         steepness of the dry friction tanh(alpha_dot/epsilon) [rad/s]
``encoder_counts``  counts per revolution of the angle encoder: quantisation step
                    2 pi / counts [rad] (40,000 is the realistic 10,000-line encoder
                    of :data:`~workbench.studies.experiment.REALISTIC_SENSORS`)

For every point and seed: a swing-up run (the learning phase), a GP fitted to its
observer estimates, and three tracking runs (none, observer, GP) with the same noise.
``pipelines`` adds the training pipeline as a dimension of its own
(:data:`~workbench.studies.experiment.PIPELINES`: paper, delay_aligned, smoothed,
smoothed+basis): one GP and one GP tracking run per pipeline at every point, so each
dimension shows where each ingredient matters.
Runs of one kind are mapped over threads with :class:`~workbench.sim.loop.BatchRunner`;
every GP enters in the Chebyshev loop form, so one compiled loop serves every run.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any
from collections.abc import Iterable, Sequence

import numpy as np

from workbench.errors import DomainError, OptionError
from workbench.files import format_table
from workbench.gp import FrictionGP
from workbench.gp.export import DEFAULT_LOOP_FORM, zero_loop_vector
from workbench.model.effects import DEFAULT_LIBRARY, EffectLibrary
from workbench.model.params import Parameters
from workbench.sim.runs import swingup_samples
from workbench.sim.loop import BatchRunner, ClosedLoop
from workbench.sim.planner import paper_trajectory
from workbench.sim.setup import swingup_setup, tracking_setup
from workbench.parallel import check_workers, map_tasks
from workbench.studies.experiment import PIPELINES, fit_pipeline_gp, pipeline_data
from workbench.sim.greybox import fit_friction_law
from workbench.sim.smoother import smooth_record
from workbench.status import RunStatus
from workbench.validate import (
    check_count, check_seed, check_type, is_integer, is_real, is_sequence,
)
from workbench.protocol import ResultProtocol

DEFAULT_DIMS: dict[str, tuple[float, ...]] = {
    "friction_scale": (0.25, 0.5, 1.0, 2.0, 4.0),
    "noise_std": (1e-7, 1e-6, 1e-5, 1e-4, 1e-3),
    "s_O": (-10.0, -20.0, -30.0, -50.0, -80.0),
    "speed": (0.5, 0.75, 1.0, 1.5, 2.0),
    "n_train": (25, 50, 100, 200, 400),
    "epsilon": (0.01, 0.05, 0.2, 0.5, 1.0),
    "encoder_counts": (1024, 2048, 4096, 8192, 16384, 40000, 65536),
}
UNITS = {"friction_scale": "friction scale [-]", "noise_std": "noise std [rad, m]",
         "s_O": "s_O [rad/s]", "speed": "trajectory speed [-]", "n_train": "GP points [-]",
         "epsilon": "epsilon [rad/s]", "encoder_counts": "encoder counts per revolution [-]"}
LOG_SCALE = {"friction_scale": True, "noise_std": True, "n_train": True, "epsilon": True,
             "encoder_counts": True}
#: The modes tracked without a GP at every point (the GP runs follow, one per pipeline).
_MODES: tuple[str, ...] = ("none", "observer")
_KEEP = ("y", "y_ref", "alpha_dot_hat", "tau_hat", "phase", "switch", "x", "alpha_m", "x_m",
         "u", "alpha_dot", "tau_true")


@dataclass
class SweepResult(ResultProtocol):
    """Rows of the sweep and how they were made.

    Attributes
    ----------
    rows : list of dict
        One per (dimension, value, seed): ``max_none``, ``max_observer``, ``max_gp``,
        ``rms_*`` [m], ``reduction_percent`` (GP vs observer, max error),
        ``gp_rmse`` [rad/s^2] against the true friction, ``t_switch`` [s],
        ``swingup_status`` (:class:`~workbench.status.RunStatus`), ``status``
        (``RunStatus.OK`` or what failed, the swing-up
        included: after a swing-up that diverged or never handed over no GP is
        trained and the GP errors are NaN). With several pipelines, also
        ``max_gp:<pipeline>``, ``rms_gp:<pipeline>``, ``gp_rmse:<pipeline>`` and
        ``reduction_percent:<pipeline>`` for each (the unsuffixed keys are the first
        pipeline's).
    dims : dict of str to tuple
    seeds : list of int
    n_runs : int
        Closed-loop runs simulated.
    runtime_s : float
    failed_tasks : list of dict
        Tasks that failed (``stage``, ``task``, ``runs``, ``error``); their runs are
        NaN in ``rows`` with the reason in ``status``, the other runs are kept.
    """

    rows: list[dict[str, Any]]
    dims: dict[str, tuple]
    seeds: list[int]
    n_runs: int
    runtime_s: float
    params_digest: str = ""
    units: dict[str, str] = field(default_factory=lambda: dict(UNITS))
    log_scale: dict[str, bool] = field(default_factory=lambda: dict(LOG_SCALE))
    pipelines: tuple[str, ...] = ("paper",)
    failed_tasks: list[dict[str, Any]] = field(default_factory=list)

    def summary_rows(self) -> list[dict[str, Any]]:
        """Median over seeds per (dimension, value), formatted for a table.

        ``GP vs obs [%]`` is the reduction of the max tracking error by the GP against
        the observer (positive: the GP is better); a value without a run that completed
        is ``n/a`` and ``why not`` says what happened (:func:`short_reason`).
        """
        out = []
        for dim in self.dims:
            for v in self.dims[dim]:
                rs = [r for r in self.rows if r["dimension"] == dim and r["value"] == v]
                if not rs:
                    continue

                def med(k):
                    vals = [r[k] for r in rs if r[k] is not None and np.isfinite(r[k])]
                    return float(np.median(vals)) if vals else float("nan")

                def mm(k):
                    m = med(k)
                    return f"{1e3 * m:.3f}" if np.isfinite(m) else "n/a"

                def pct(k):
                    m = med(k)
                    return f"{m:+.1f}" if np.isfinite(m) else "n/a"

                g = med("gp_rmse")
                row = {
                    "dimension": dim, "value": f"{v:g}",
                    "max none [mm]": mm("max_none"),
                    "max obs [mm]": mm("max_observer"),
                    "max GP [mm]": mm("max_gp"),
                    "GP vs obs [%]": pct("reduction_percent"),
                    "GP rmse [rad/s^2]": f"{g:.4f}" if np.isfinite(g) else "n/a",
                }
                for pl in self.pipelines[1:]:
                    row[f"{pl} vs obs [%]"] = pct("reduction_percent:" + pl)
                row["ok"] = f"{sum(r['status'] == RunStatus.OK for r in rs)}/{len(rs)}"
                row["why not"] = "; ".join(dict.fromkeys(
                    short_reason(r["status"]) for r in rs if r["status"] != RunStatus.OK))
                out.append(row)
        return out

    def table(self) -> str:
        """Plain-text table (medians over seeds)."""
        rows = self.summary_rows()
        cols = list(rows[0]) if rows else []
        return format_table(rows, cols)

    def text(self) -> str:
        """What ``workbench sweep`` prints and writes to ``sweep.txt``: a head line and
        the :meth:`table`."""
        return (f"Sweep (medians over seeds {self.seeds}); {self.n_runs} closed-loop runs in "
                f"{self.runtime_s:.1f} s. 'GP vs obs' > 0: the GP-based compensation has the "
                "smaller max tracking error.\n" + self.table())

    def plot(self, ax: Any = None) -> Any:
        """Max tracking error per mode and the GP's reduction per dimension
        (:func:`workbench.studies.plots.plot_sweep`).

        Parameters
        ----------
        ax : array of matplotlib Axes, optional
            Where to draw (see :func:`~workbench.studies.plots.plot_sweep`); default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.studies.plots import plot_sweep

        return plot_sweep(self, ax=ax)

    def to_dict(self) -> dict[str, Any]:
        return {"rows": self.rows, "summary": self.summary_rows(),
                "dims": {k: list(v) for k, v in self.dims.items()}, "seeds": self.seeds,
                "n_runs": self.n_runs, "runtime_s": self.runtime_s,
                "params_digest": self.params_digest, "pipelines": list(self.pipelines),
                "failed_tasks": self.failed_tasks}


def encoder_step(counts: float) -> float:
    """Quantisation step [rad] of an encoder with ``counts`` counts per revolution."""
    return 2.0 * np.pi / float(counts)


def _scale_friction(prm: Parameters, k: float) -> Parameters:
    # every effect of the set that names a friction amplitude (Effect.friction_scale)
    out = prm.copy()
    for eff in prm.library.effects():
        if eff.friction_scale is not None and eff.name in out.effects:
            vals = dict(out.effects[eff.name])
            vals[eff.friction_scale] = vals[eff.friction_scale] * k
            out.set_effect(eff.name, vals)
    return out


def effect_dimension(dim: str, library: EffectLibrary = DEFAULT_LIBRARY
                     ) -> tuple[str, str] | None:
    """``(effect, parameter)`` that the sweep dimension ``dim`` sets, from the effects'
    :attr:`~workbench.model.effects.Effect.sweep_params` (None: not an effect's)."""
    for eff in library.effects():
        if dim in eff.sweep_params:
            return eff.name, eff.sweep_params[dim]
    return None


def missing_dimensions(params: Parameters, dims: Iterable[str]) -> dict[str, str]:
    """The dimensions of ``dims`` that set a parameter of an effect ``params`` does not
    have: dimension -> that effect."""
    out = {}
    for d in dims:
        ep = effect_dimension(d, params.library)
        if ep is not None and ep[0] not in params.effects:
            out[d] = ep[0]
    return out


def _variant(prm: Parameters, dim: str, value: float) -> tuple[Parameters, float, int | None]:
    """Parameter set, trajectory speed and GP size for one sweep point."""
    speed, n_train = 1.0, None
    if dim == "friction_scale":
        prm = _scale_friction(prm, value)
    elif dim == "noise_std":
        prm = prm.replace(noise_std_x=value, noise_std_alpha=value)
    elif dim == "s_O":
        prm = prm.replace(s_O=value)
    elif dim == "speed":
        speed = float(value)
    elif dim == "n_train":
        n_train = int(value)
    elif dim == "encoder_counts":
        prm = prm.replace(quant_alpha=encoder_step(value))
    elif effect_dimension(dim, prm.library) is not None:
        name, key = effect_dimension(dim, prm.library)
        prm = prm.copy()
        if name not in prm.effects:
            raise DomainError(f"the {dim} sweep needs the {name} effect in the model")
        vals = dict(prm.effects[name])
        vals[key] = float(value)
        prm.set_effect(name, vals)
    else:
        raise OptionError(f"unknown sweep dimension {dim!r}; expected one of {list(DEFAULT_DIMS)}")
    return prm, speed, n_train


def _check_values(dim: str, vals: Any) -> tuple[float, ...]:
    """The values of one sweep dimension as floats; OptionError naming a bad one."""
    if not is_sequence(vals):
        raise OptionError(f"sweep dimension {dim!r} needs a sequence of numbers, got {vals!r}")
    out = []
    for v in vals:
        if not is_real(v) \
                or not np.isfinite(v):
            raise OptionError(f"sweep dimension {dim!r}: value {v!r} is not a finite number")
        if dim == "n_train" and (float(v) != int(v) or v < 3):
            # int() would silently truncate 25.5 to 25
            raise OptionError(f"sweep dimension 'n_train': value {v!r} must be an integer >= 3")
        if dim == "encoder_counts" and (float(v) != int(v) or v < 4):
            raise OptionError(f"sweep dimension 'encoder_counts': value {v!r} must be an "
                              "integer >= 4 (counts per revolution)")
        out.append(float(v))
    if not out:
        raise OptionError(f"sweep dimension {dim!r} has no values")
    return tuple(out)


def sweep(params: Parameters | None = None, seed: int = 0, n_seeds: int = 3,
          dims: dict[str, Any] | None = None, n_train: int = 300, swingup_duration: float = 10.0,
          batch: int = 16, n_threads: int = 2, progress: bool = True,
          pipelines: Sequence[str] = ("paper",), workers: int | None = None,
          scheduler: str | None = None) -> SweepResult:
    """Run the one-at-a-time sweep.

    The stages: the learning runs (:func:`_learning_runs`), the GPs fitted to them
    (:func:`_fit_gps`), the tracking runs (:func:`_tracking_runs`) and the rows
    (:func:`_row`).

    Parameters
    ----------
    params : Parameters, optional
        Nominal set (default set when omitted).
    seed : int
        First noise seed; seeds ``seed .. seed + n_seeds - 1`` are used.
    n_seeds : int
        Seeds per point (medians are reported).
    dims : dict, optional
        Dimension name -> values (subset of :data:`DEFAULT_DIMS`; default all).
    n_train : int
        Nominal GP size.
    swingup_duration : float
        Length of each learning run [s].
    batch, n_threads : int
        Runs per mapped call and its threads.
    progress : bool
        Show a tqdm progress bar.
    pipelines : sequence of str
        Training pipelines (:data:`~workbench.studies.experiment.PIPELINES`); the first gives
        the unsuffixed GP columns.
    workers, scheduler
        Run the swing-up and tracking batches as tasks on a local Dask cluster of
        ``workers`` processes or on the scheduler at ``scheduler``
        (:func:`workbench.parallel.map_tasks`; default in this process, ``n_threads``
        threads per batch). The results do not depend on where the tasks run (tested).

    Returns
    -------
    SweepResult
    """
    t0 = _time.perf_counter()
    prm0 = Parameters.default() if params is None else params
    check_type(prm0, Parameters, "params must be a Parameters set")
    seed = check_seed(seed)
    if not is_integer(n_seeds) or n_seeds < 1:
        raise OptionError(f"n_seeds = {n_seeds!r} must be a positive integer")
    check_count(n_train, "n_train", lo=3)
    if not is_sequence(pipelines) or not list(pipelines) \
            or any(pl not in PIPELINES for pl in pipelines):
        raise OptionError(f"pipelines must be a non-empty sequence from {list(PIPELINES)}, "
                          f"got {pipelines!r}")
    pipelines = tuple(dict.fromkeys(pipelines))
    dims = dict(DEFAULT_DIMS if dims is None else dims)
    for d, vals in dims.items():
        if d not in DEFAULT_DIMS:
            raise OptionError(f"unknown sweep dimension {d!r}; expected one of {list(DEFAULT_DIMS)}")
        dims[d] = _check_values(d, vals)
    seeds = list(range(seed, seed + n_seeds))
    points = [(d, v) for d in dims for v in dims[d]]
    variants = {pt: _variant(prm0, *pt) for pt in points}
    names = tuple(prm0.effects)
    for prm, _s, _n in variants.values():
        if tuple(prm.effects) != names:
            raise DomainError("all sweep points must share the truth model's effects")
    remote = check_workers(workers) is not None or scheduler is not None
    tasks = _Tasks(names, batch, 1 if remote else n_threads, workers, scheduler, progress)
    key_of = {pt: variants[pt][0].digest() for pt in points}
    sw_out, n_sw = _learning_runs(points, variants, key_of, seeds, swingup_duration, tasks)
    gps, gp_info = _fit_gps(points, variants, key_of, seeds, n_train, pipelines, sw_out,
                            swingup_duration)
    tr_out, n_tr = _tracking_runs(points, variants, key_of, seeds, n_train, pipelines, gps,
                                  tasks)
    rows = []
    for pt in points:
        _prm, speed, n_pt = variants[pt]
        n_here = n_pt or n_train
        for s in seeds:
            runs = {m: tr_out[(pt, s, m)] for m in _MODES + tuple("gp:" + pl for pl in pipelines)
                    if (pt, s, m) in tr_out}
            rows.append(_row(pt, s, n_here, speed, gp_info[(key_of[pt], s, n_here)], runs,
                             pipelines))
    return SweepResult(rows=rows, dims=dims, seeds=seeds, n_runs=n_sw + n_tr,
                       runtime_s=_time.perf_counter() - t0, params_digest=prm0.digest(),
                       pipelines=pipelines, failed_tasks=tasks.failed)


@dataclass
class _Tasks:
    """Runs groups of specs as tasks of :func:`workbench.parallel.map_tasks`; a failed
    task's runs become ``("task failed", message)`` and the task is kept in ``failed``."""

    effects: tuple[str, ...]
    batch: int
    threads: int
    workers: int | None
    scheduler: str | None
    progress: bool
    failed: list[dict[str, Any]] = field(default_factory=list)

    def run(self, groups, desc: str) -> list:
        """Each group (form, specs, halfs) as one task; the results in group order."""
        tasks = [{"effects": self.effects, "form": f, "batch": self.batch,
                  "threads": self.threads, "specs": sp, "half": h, "keep": _KEEP}
                 for f, sp, h in groups]
        rep = map_tasks(run_specs, tasks, workers=self.workers, scheduler=self.scheduler,
                        progress=self.progress, desc=desc,
                        weights=[len(t["specs"]) for t in tasks])
        for i, msg in sorted(rep.errors.items()):
            self.failed.append({"stage": desc, "task": i, "runs": len(tasks[i]["specs"]),
                                "error": msg})
            rep.results[i] = [("task failed", msg)] * len(tasks[i]["specs"])
        return rep.results


def _learning_runs(points, variants, key_of, seeds, duration: float, tasks: _Tasks):
    """Stage 1: one swing-up per distinct parameter set and seed; (digest, seed) -> the
    runner's result, and the number of runs."""
    sw_keys, sw_specs, sw_half = [], [], []
    for pt in points:
        prm = variants[pt][0]
        for s in seeds:
            if (key_of[pt], s) in sw_keys:
                continue
            sw_keys.append((key_of[pt], s))
            sw_specs.append(_swingup_spec(prm, s, duration))
            sw_half.append(prm.plant["rail_length"] / 2)
    sw_out = {}
    starts = range(0, len(sw_specs), tasks.batch)
    groups = [(DEFAULT_LOOP_FORM, sw_specs[i0:i0 + tasks.batch], sw_half[i0:i0 + tasks.batch])
              for i0 in starts]
    for i0, res in zip(starts, tasks.run(groups, "sweep swing-ups")):
        sw_out.update(zip(sw_keys[i0:i0 + tasks.batch], res))
    return sw_out, len(sw_specs)


def _fit_gps(points, variants, key_of, seeds, n_train: int, pipelines, sw_out,
             duration: float):
    """Stage 2: the GPs, one per learning run, training size and pipeline (None where no
    GP is trained or it has no loop form), and per (digest, seed, size) the learning
    run's outcome and the GP errors."""
    gps, gp_info = {}, {}
    for pt in points:
        prm, _speed, n_pt = variants[pt]
        n_here = n_pt or n_train
        for s in seeds:
            gkey = (key_of[pt], s, n_here)
            if gkey not in gp_info:
                gp_info[gkey] = _fit_point(prm, s, n_here, pipelines, sw_out[(key_of[pt], s)],
                                           duration, gps, gkey)
    return gps, gp_info


def _fit_point(prm: Parameters, s: int, n_here: int, pipelines, out, duration: float, gps,
               gkey) -> dict[str, Any]:
    """The GPs of one learning run (into ``gps[gkey + (pipeline,)]``) and its info."""
    if isinstance(out[0], str):      # ("task failed", msg)
        why = f"not run (swing-up task failed: {out[1]})"
        for pl in pipelines:
            gps[gkey + (pl,)] = None
        return {"t_switch": None, "swingup_status": RunStatus.TASK_FAILED,
                "swingup_message": why,
                "gp_rmse": float("nan"), "gp_skipped": why,
                **{"gp_rmse:" + pl: float("nan") for pl in pipelines}}
    ki = {k: i for i, k in enumerate(_KEEP)}
    R, k, msg = out
    sel = R[ki["phase"]] < 0.5
    info = {"t_switch": None,
            "swingup_status": RunStatus.OK if k is None else RunStatus.DIVERGED,
            "swingup_message": msg}
    sw_idx = np.flatnonzero(R[ki["switch"]] > 0.5)
    if len(sw_idx):
        info["t_switch"] = float(sw_idx[0] * prm.design["sample_time"])
    elif k is None:
        info["swingup_status"] = RunStatus.NO_HANDOVER
        info["swingup_message"] = (f"no hand-over within {duration:g} s")
    # the paper learns from a completed swing-up only: no GP from a failed one
    skip = None
    if info["swingup_status"] != RunStatus.OK:
        skip = f"not run (swing-up {info['swingup_status']})"
    elif sel.sum() < 10:
        skip = f"not run ({int(sel.sum())} swing-up samples)"
    if skip:
        for pl in pipelines:
            gps[gkey + (pl,)] = None
            info["gp_rmse:" + pl] = float("nan")
        return {**info, "gp_rmse": float("nan"), "gp_skipped": skip}
    rec = {name: R[ki[name], sel] for name in _KEEP}
    smoothed = None
    if any(pl.startswith("smoothed") for pl in pipelines):
        smoothed = smooth_record(rec["alpha_m"], rec["x_m"], rec["u"], prm)[0]
    law = None
    if any(pl.startswith("greybox") for pl in pipelines):
        law = fit_friction_law(rec["alpha_m"], rec["x_m"], rec["u"], prm)
    for pl in pipelines:
        X, y, opts = pipeline_data(pl, rec, prm, smoothed, law)
        gp = fit_pipeline_gp(X, y, opts, n_train=n_here, seed=s, n_restarts=0)
        info["gp_rmse:" + pl] = gp.error_vs_true(prm)["rmse"]
        try:
            gp.loop_data()
        except OptionError as exc:      # no loop form: no tracking run, say why
            gp = None
            info["gp_skipped:" + pl] = f"not run ({exc})"
        gps[gkey + (pl,)] = gp
    return {**info, "gp_rmse": info["gp_rmse:" + pipelines[0]]}


def _tracking_runs(points, variants, key_of, seeds, n_train: int, pipelines, gps,
                   tasks: _Tasks):
    """Stage 3: the tracking runs (none, observer, one per pipeline with a GP);
    (point, seed, mode) -> the runner's result, and the number of runs."""
    tr_specs, tr_half, tr_index, tr_form = [], [], [], []
    for pt in points:
        prm, speed, n_pt = variants[pt]
        traj = paper_trajectory(prm, speed=speed)
        n_here = n_pt or n_train
        for s in seeds:
            runs = [(m, None) for m in _MODES] + [
                ("gp:" + pl, gps[(key_of[pt], s, n_here, pl)]) for pl in pipelines]
            for mode, gp in runs:
                if mode.startswith("gp") and gp is None:
                    continue
                form, gvec = gp.loop_data() if gp is not None else \
                    (DEFAULT_LOOP_FORM, zero_loop_vector(DEFAULT_LOOP_FORM))
                tr_specs.append(_track_spec(prm, traj, s + 1, mode.split(":")[0], gvec))
                tr_half.append(prm.plant["rail_length"] / 2)
                tr_index.append((pt, s, mode))
                tr_form.append(form)
    grps = []
    for form in dict.fromkeys(tr_form):
        # runs of one form and similar length side by side
        idx = sorted((i for i, f in enumerate(tr_form) if f == form),
                     key=lambda i: tr_specs[i]["W"].shape[1])
        grps += [(form, idx[i0:i0 + tasks.batch]) for i0 in range(0, len(idx), tasks.batch)]
    results = tasks.run([(f, [tr_specs[i] for i in g], [tr_half[i] for i in g])
                         for f, g in grps], "sweep tracking")
    tr_out = {}
    for (_f, g), res in zip(grps, results):
        for i, r in zip(g, res):
            tr_out[tr_index[i]] = r
    return tr_out, len(tr_specs)


def _row(pt, s: int, n_here: int, speed: float, info: dict[str, Any], runs: dict[str, Any],
         pipelines) -> dict[str, Any]:
    """The row of one point and seed from its learning run's ``info`` and its tracking
    runs by mode (``runs``; a mode without a run is missing)."""
    ki = {k: i for i, k in enumerate(_KEEP)}
    row: dict[str, Any] = {"dimension": pt[0], "value": pt[1], "seed": s,
                           "n_train": n_here, "speed": speed,
                           "t_switch": info["t_switch"], "gp_rmse": info["gp_rmse"],
                           "swingup_status": info["swingup_status"]}
    status = []
    if info["swingup_status"] != RunStatus.OK:
        status.append(f"swing-up {info['swingup_status']}: {info['swingup_message']}")
    for mode in _MODES + tuple("gp:" + pl for pl in pipelines):
        col = mode if len(pipelines) > 1 or not mode.startswith("gp") else "gp"
        r = runs.get(mode)
        if r is None:
            row[f"max_{col}"] = row[f"rms_{col}"] = float("nan")
            why = info.get("gp_skipped:" + mode[3:], info.get("gp_skipped", "not run"))
            status.append(f"{col}: {why}")
            continue
        if isinstance(r[0], str):       # ("task failed", msg)
            row[f"max_{col}"] = row[f"rms_{col}"] = float("nan")
            status.append(f"{col}: not run (task failed: {r[1]})")
            continue
        R, k, msg = r
        e = R[ki["y"]] - R[ki["y_ref"]]
        if k is not None:
            status.append(f"{col}: {msg}")
            row[f"max_{col}"] = row[f"rms_{col}"] = float("nan")
        else:
            row[f"max_{col}"] = float(np.abs(e).max())
            row[f"rms_{col}"] = float(np.sqrt(np.mean(e ** 2)))
    mo = row["max_observer"]
    for pl in pipelines:
        col = "gp:" + pl if len(pipelines) > 1 else "gp"
        mg = row[f"max_{col}"]
        red = 100.0 * (mo - mg) / mo if np.isfinite(mo) and np.isfinite(mg) \
            else float("nan")
        if len(pipelines) > 1:
            row[f"reduction_percent:{pl}"] = red
            row[f"gp_rmse:{pl}"] = info.get("gp_rmse:" + pl, float("nan"))
        if pl == pipelines[0]:
            row["reduction_percent"] = red
            if len(pipelines) > 1:
                row["max_gp"], row["rms_gp"] = row[f"max_{col}"], row[f"rms_{col}"]
    row["status"] = RunStatus.OK if not status else "; ".join(status)
    return row


#: Short words for the reasons of a run that did not complete (first match wins).
_REASONS = (("pendulum fell", "pendulum fell"), ("left the rail", "carriage hit the rail end"),
            ("non-finite", "numerical blow-up (NaN/inf)"), ("no hand-over", "no hand-over"),
            (RunStatus.NO_HANDOVER, "no hand-over"), ("task failed", "task failed"),
            ("swing-up samples", "too few swing-up samples for a GP"))


def short_reason(status: str) -> str:
    """What a sweep row's ``status`` says in a few words, e.g. ``"swing-up: pendulum fell"``.

    Parameters
    ----------
    status : str
        A row's ``status`` (``"ok"`` or the ``"; "``-joined reasons of its runs).

    Returns
    -------
    str
        ``""`` for ``"ok"``; otherwise per run the run and a short reason (the GP runs
        that were not trained because the swing-up failed are left out: the swing-up
        says it), e.g. ``"swing-up: carriage hit the rail end"``.

    Examples
    --------
    >>> short_reason("observer: diverged at t = 3.1 s: the pendulum fell in tracking: ...")
    'observer: pendulum fell'
    """
    if status == RunStatus.OK:
        return ""
    parts = []
    for item in str(status).split("; "):
        run, _, why = item.partition(": ")
        run = run.split(" ")[0] if run.startswith("swing-up") else run
        if run.startswith("gp") and "not run (swing-up" in why and "task failed" not in why:
            continue            # no GP without a swing-up: the swing-up's reason says it
        words = next((w for key, w in _REASONS if key in item), why[:40] or item[:40])
        parts.append(f"{run}: {words}")
    return "; ".join(dict.fromkeys(parts))


@lru_cache(maxsize=None)
def _batch_runner(effects: tuple[str, ...], form: tuple, batch: int, threads: int) -> BatchRunner:
    return BatchRunner(ClosedLoop(effects, gp_form=form), batch=batch, n_threads=threads)


def run_specs(task: dict) -> list:
    """One task of the sweep: a group of run specs on the (per-process cached) runner.

    ``task`` keys ``effects``, ``form``, ``batch``, ``threads``, ``specs``, ``half``,
    ``keep``; returns :meth:`BatchRunner.run`'s list.
    """
    runner = _batch_runner(tuple(task["effects"]), tuple(task["form"]), int(task["batch"]),
                           int(task["threads"]))
    return runner.run(task["specs"], task["half"], keep=task["keep"])


def _swingup_spec(prm: Parameters, seed: int, duration: float) -> dict:
    n = swingup_samples(duration, prm.design["sample_time"])
    return swingup_setup(prm, n, seed, "observer", zero_loop_vector(DEFAULT_LOOP_FORM)).spec()


def _track_spec(prm: Parameters, traj, seed: int, mode: str, gvec: np.ndarray) -> dict:
    return tracking_setup(prm, traj, seed, mode, gvec).spec()


def tracking_batch(params: Parameters, n_runs: int, gp: FrictionGP | None = None, seed: int = 0,
                   modes: Sequence[str] = ("none", "observer", "gp"), vary: float = 0.2,
                   batch: int = 16, n_threads: int = 2,
                   gp_form: tuple | None = None) -> dict[str, Any]:
    """Many 12-s tracking runs with randomly varied friction (for the speed benchmark).

    Each run scales the friction amplitudes by a factor uniform in [1 - vary, 1 + vary]
    (seeded) and cycles through ``modes``.

    Parameters
    ----------
    params : Parameters
        Nominal set (truth and design).
    n_runs : int
        Number of runs.
    gp : FrictionGP, optional
        Fitted GP for the ``"gp"`` mode (without one that mode is left out).
    seed : int
        Seed of the friction factors; run i has noise seed ``seed + i``.
    modes : sequence of str
        Compensation modes, cycled over the runs.
    vary : float
        Relative spread of the friction factors.
    batch, n_threads : int
        Runs per mapped call and its threads.
    gp_form : tuple, optional
        Loop form of the GP when ``gp`` is None (default
        :data:`~workbench.gp.export.DEFAULT_LOOP_FORM`); the unused GP source adds an
        exact 0, so the runs do not depend on it, only the step time does.

    Returns
    -------
    dict
        ``n_runs``, ``runtime_s``, ``max_errors`` (array) [m], ``n_diverged``, ``seed``
        (of the friction factors; run i has noise seed ``seed + i``),
        ``friction_factors`` (array, per run), ``modes`` (per run) and ``gp_form``.
    """
    t0 = _time.perf_counter()
    seed = check_seed(seed)
    n_runs = check_count(n_runs, "n_runs")
    rng = np.random.default_rng(seed)
    blank = DEFAULT_LOOP_FORM if gp_form is None else tuple(gp_form)
    form, gvec = gp.loop_data() if gp is not None else (blank, zero_loop_vector(blank))
    if gp is None:
        modes = tuple(m for m in modes if m != "gp")
    loop = ClosedLoop(tuple(params.effects), gp_form=form, library=params.library)
    runner = BatchRunner(loop, batch=batch, n_threads=n_threads)
    traj = paper_trajectory(params)
    specs, factors, run_modes = [], [], []
    for i in range(n_runs):
        factors.append(float(rng.uniform(1 - vary, 1 + vary)))
        run_modes.append(modes[i % len(modes)])
        prm = _scale_friction(params, factors[-1])
        specs.append(_track_spec(prm, traj, seed + i, run_modes[-1], gvec))
    out = runner.run(specs, params.plant["rail_length"] / 2, keep=("y", "y_ref"))
    errs = np.array([np.abs(y - y_ref).max() if k is None else np.nan
                     for (y, y_ref), k, _m in out])
    return {"n_runs": n_runs, "runtime_s": _time.perf_counter() - t0, "max_errors": errs,
            "n_diverged": int(np.sum([k is not None for _R, k, _m in out])), "seed": seed,
            "friction_factors": np.array(factors), "modes": run_modes, "gp_form": form}


__all__ = ["DEFAULT_DIMS", "SweepResult", "effect_dimension", "encoder_step",
           "missing_dimensions", "short_reason", "sweep",
           "tracking_batch"]
