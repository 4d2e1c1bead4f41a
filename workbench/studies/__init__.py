"""The studies: the paper's experiment, the ablation, the sweep and the calibration's
truth runs, built on the library (:mod:`workbench.sim`, :mod:`workbench.ident`, ...).

Python API (what the analyses, the report and the commands call):

``reproduce(params, seed)`` -> ReproduceResult
    The paper's whole experiment (Sect. 5-6); ``.summary`` the typed ReproduceSummary
    (``.to_dict()`` its JSON).
``ablation(params, seeds)`` -> AblationResult
    What each ingredient of the GP's training pipeline does.
``sweep(...)`` -> SweepResult
    Where the GP helps: friction, noise, s_O, trajectory speed, training size.
``truth_run(kind, seed, hidden=None, ...)``, ``rig_run(truth, kind)``
    Seeded runs of every kind a rig produces (:mod:`workbench.studies.truth`), with
    effects outside the library from :mod:`workbench.studies.outside`.
``plot_all``, ``plot_sweep``
    Their figures (:mod:`workbench.studies.plots`).

Example::

    from workbench.files import save_figures
    from workbench.studies import reproduce, plot_all
    res = reproduce(seed=0)           # ReproduceResult; res.summary.to_dict() is the JSON
    save_figures(plot_all(res), "reports/reproduce")
"""

from workbench.studies.experiment import (
    PIPELINES, ReproduceResult, ablation, realistic_sensors, reproduce, train_pipeline,
)
from workbench.studies.plots import plot_all, plot_sweep
from workbench.studies.results import AblationResult, ReproduceSummary
from workbench.studies.sweep import DEFAULT_DIMS, SweepResult, sweep, tracking_batch
from workbench.studies.truth import rig_run, truth_pair, truth_run

__all__ = ["AblationResult", "DEFAULT_DIMS", "PIPELINES", "ReproduceResult", "ReproduceSummary",
           "SweepResult", "ablation", "plot_all", "plot_sweep", "realistic_sensors",
           "reproduce", "rig_run", "sweep", "tracking_batch", "train_pipeline", "truth_pair",
           "truth_run"]
