"""The status vocabularies of the workbench's results, one :class:`enum.StrEnum` each.

A member is its string: it compares equal to it (``Verdict.HOLDS == "holds"``), formats
and serialises to JSON as it, so files and reports read the same words as before and a
status read back from a file compares equal to the member.

>>> Verdict.of(True), CertificateStatus("certified")
(<Verdict.HOLDS: 'holds'>, <CertificateStatus.CERTIFIED: 'certified'>)
>>> f"{Verdict.FAILS}", Verdict.FAILS == "fails"
('fails', True)
"""

from __future__ import annotations

from enum import StrEnum


class Verdict(StrEnum):
    """Verdict of a check: of a printed formula (audit) or over the grid (pointwise).

    The audit gives ``HOLDS`` or ``FAILS``; a pointwise check may also ``DEGRADE``
    (exceed its tolerance only near the ends |alpha| -> pi/2, with the cause stated).
    """

    HOLDS = "holds"
    DEGRADES = "degrades"
    FAILS = "fails"

    @classmethod
    def of(cls, ok: bool) -> Verdict:
        """``HOLDS`` when ``ok`` is true, else ``FAILS``.

        Parameters
        ----------
        ok : bool
            Whether the check passed.

        Returns
        -------
        Verdict
        """
        return cls.HOLDS if ok else cls.FAILS


class CertificateStatus(StrEnum):
    """Outcome of a certificate search (:func:`workbench.certify.certify`)."""

    #: P passed the independent check: a proof.
    CERTIFIED = "certified"
    #: The LMI has no solution with the given cells and conditioning bound.
    INFEASIBLE = "infeasible"
    #: The solver claims a margin the independent check does not find.
    INACCURATE = "inaccurate"
    #: The solver failed (no finite P, or a status other than optimal).
    SOLVER_FAILURE = "solver_failure"


class StageStatus(StrEnum):
    """Outcome of a stage of the design-review report (:func:`workbench.report.build_report`)."""

    #: The stage ran.
    OK = "ok"
    #: The stage failed as a stage may (the failure is reported on the title page).
    FAILED = "failed"


class RunStatus(StrEnum):
    """Outcome of a closed-loop simulation run (:class:`~workbench.sim.loop.SimResult`
    ``status``), of a stage of the paper's experiment and of the runs of the sweep and the
    Monte Carlo study."""

    #: The run completed (a swing-up also handed over to the tracking controller).
    OK = "ok"
    #: A swing-up that completed without entering the hand-over band.
    NO_HANDOVER = "no_handover"
    #: The run stopped at its first bad sample (pendulum fallen, rail end, non-finite).
    DIVERGED = "diverged"
    #: The task computing the run failed (a worker's error; the run has no outcome).
    TASK_FAILED = "task_failed"
    #: A stage of the experiment that did not run (it needs a stage that failed).
    SKIPPED = "skipped"
    #: The experiment as a whole: a stage failed on the truth plant
    #: (:class:`~workbench.studies.experiment.DesignFailed`).
    FAILED = "failed"


class RankingStatus(StrEnum):
    """Outcome of a candidate effect in the ranking of :mod:`workbench.ident.search.ranking`."""

    #: Refitted and scored.
    RANKED = "ranked"
    #: The data do not excite what the effect acts on (e.g. the carriage never moves).
    NOT_EXCITED = "not excited"
    #: The effect cannot be identified from the measured outputs (the effect says why).
    NOT_IDENTIFIABLE = "not identifiable"
    #: Its refit failed (the reason is kept).
    FAILED = "failed"


class LimitedBy(StrEnum):
    """What ends a certificate's range or decay-rate bisection (``limit["limited_by"]``)."""

    #: The LMI with the given cells.
    LMI = "lmi"
    #: The bound on cond(D P D): a larger one would certify more.
    KAPPA = "kappa"
    #: The design domain |alpha| < pi/2 is reached.
    DOMAIN = "domain"
    #: Nothing is certified even for the smallest range (P too ill-conditioned).
    CONDITIONING = "conditioning"


__all__ = ["CertificateStatus", "LimitedBy", "RankingStatus", "RunStatus", "StageStatus",
           "Verdict"]
