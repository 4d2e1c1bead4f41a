"""Stability certificates: common quadratic Lyapunov functions for (18) and (30).

For the controller's closed loop A_R(alpha) = A - b k_R^T and the observer's error
dynamics A_Ocl(alpha), over which range |alpha| <= alpha_max one constant P > 0 proves
stability for arbitrary (also fast) variation of alpha, with which decay rate (called
exponential stability only from 1 % of the design pole's rate,
:func:`workbench.certify.text.stability_words`), and where no common P exists. Certificates are JSON files that
:func:`check_certificate` (``workbench check-certificate``) re-checks without an SDP
solver.

Python API
----------
:func:`certify` -> :class:`Certificate`; :func:`check_certificate` -> :class:`CheckResult`;
:func:`paper_claim_check` -> :class:`PaperClaim`; :func:`range_map` -> :class:`RangeMap`;
:func:`plot_certificate`, :func:`plot_lyapunov`, :func:`plot_range_map` (plotting only;
each returns a figure).

Modules: :mod:`~workbench.certify.family` (affine families and the proofs between grid
points), :mod:`~workbench.certify.text` (the words of certificates and statements),
:mod:`~workbench.certify.lmi_kinds` (the LMI interface: a kind of LMI with its program,
proof, statement, file fields and checker, and the immutable mapping the checker
dispatches on), :mod:`~workbench.certify.proofs` (the solver-free mathematics),
:mod:`~workbench.certify.check` (the certificate checker), :mod:`~workbench.certify.lmi`
(the SDPs), :mod:`~workbench.certify.engine` (solve, check and bisect),
:mod:`~workbench.certify.results` (the result dataclasses),
:mod:`~workbench.certify.certificate` (the entry points), :mod:`~workbench.certify.plots`,
:mod:`~workbench.commands.certify`. Statuses are the :class:`~workbench.status.CertificateStatus`
and :class:`~workbench.status.LimitedBy` enums.
"""

from workbench.certify.certificate import certify, check_alpha_max, paper_claim_check, range_map
from workbench.certify.check import CheckResult, check_certificate
from workbench.certify.proofs import verify_lyapunov
from workbench.certify.family import SYSTEMS, make_family, system_family
from workbench.certify.plots import plot_certificate, plot_lyapunov, plot_range_map
from workbench.certify.results import Certificate, PaperClaim, RangeMap


__all__ = ["Certificate", "CheckResult", "PaperClaim", "RangeMap", "SYSTEMS", "certify",
           "check_alpha_max", "check_certificate", "make_family", "paper_claim_check",
           "plot_certificate", "plot_lyapunov", "plot_range_map", "range_map", "system_family",
           "verify_lyapunov"]
