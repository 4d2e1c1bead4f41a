"""The words of the certificates: method descriptions and the statements of results.

Every sentence a certificate, a failed search or a paper-claim check says is written
here, from numbers only. :func:`certified_statement` is used twice: by
:func:`workbench.certify.certify` to write a certificate's statement and by
:func:`workbench.certify.check_certificate` to re-derive it from the file's values, so
a file whose words say more than its numbers is rejected. The descriptions
:data:`METHOD_TEXT` and :data:`SYMMETRY_TEXT` are compared word for word by the checker
in the same way.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike

from workbench.certify.family import DEFAULT_KAPPA
from workbench.errors import OptionError
from workbench.status import CertificateStatus, LimitedBy

#: How each method covers the continuum of alpha (the ``method.description`` of a file).
METHOD_TEXT = {
    "polytope": (
        "polytopic embedding: A(alpha) = A0 + sum_k theta_k(alpha) A_k exactly with "
        "theta_k = si^i cos^j; on each cell of [0, alpha_max] theta lies in a box bounded "
        "rigorously (monotone monomials take their end values, rounded outwards); the LMI "
        "is affine in theta, so holding at the box corners it holds on the box, hence for "
        "every alpha of the cell; A is even in alpha"),
    "grid-chord": (
        "dense grid plus proven variation bound: on each cell [l, u] A(alpha) = "
        "(1-s) A(l) + s A(u) - sum_k e_k A_k with chord errors |e_k| <= h^2/8 "
        "max|theta_k''| of known sign (the monomials are convex or concave with monotone "
        "|theta_k''|), so lambda_max(M(alpha)) <= max(lambda_max M(l), lambda_max M(u)) + "
        "sum_k ebar_k tau_k with tau_k = max(0, lambda_max(-(W_k^T P + P W_k))); A is "
        "even in alpha"),
}
#: Why [0, alpha_max] covers |alpha| <= alpha_max (the ``method.symmetry`` of a file).
SYMMETRY_TEXT = "A(-alpha) = A(alpha): A depends on alpha through si and cos only"


def _range(alpha_max: float) -> str:
    return f"|alpha| <= {alpha_max:.4f} rad ({math.degrees(alpha_max):.2f} deg)"


#: A proven decay rate "matters for the design" from this fraction of the rate of the
#: design's pole: |s_R| for the controller, |s_O| for the observer. Below it a
#: certificate proves stability with a bounded overshoot and says that it does not prove
#: a useful decay rate (the rate at the edge of the largest range tends to zero).
SIGNIFICANT_RATE_FRACTION = 0.01
#: The design pole whose rate sets the threshold, per system.
DESIGN_POLE = {"controller": "s_R", "observer": "s_O"}


def design_rate(system: str, design: Mapping[str, Any]) -> float:
    """|s_R| (controller) or |s_O| (observer) [1/s] from a parameter set's ``design`` table.

    Parameters
    ----------
    system : {"controller", "observer"}
    design : mapping
        ``Parameters.design``.

    Returns
    -------
    float
    """
    return abs(float(design[DESIGN_POLE[system]]))


def rate_threshold(system: str, rate_of_design: float) -> float:
    """The decay rate [1/s] from which a certificate calls the system exponentially stable.

    Parameters
    ----------
    system : {"controller", "observer"}
        The certified system (names the design pole, :data:`DESIGN_POLE`).
    rate_of_design : float
        |s_R| or |s_O| [1/s] (:func:`design_rate`).

    Returns
    -------
    float
        :data:`SIGNIFICANT_RATE_FRACTION` times ``rate_of_design`` [1/s].

    Examples
    --------
    >>> rate_threshold("controller", 6.0)
    0.06
    """
    if system not in DESIGN_POLE:
        raise OptionError(f"system = {system!r}: expected one of {sorted(DESIGN_POLE)}")
    return SIGNIFICANT_RATE_FRACTION * float(rate_of_design)


def stability_words(system: str, rate: float, rate_of_design: float) -> str:
    """What a proven decay rate shows, in words (the statement's and the checker's).

    Parameters
    ----------
    system : {"controller", "observer"}
    rate : float
        Proven decay rate gamma + margin [1/s].
    rate_of_design : float
        |s_R| or |s_O| [1/s] (:func:`design_rate`).

    Returns
    -------
    str
        ``"exponentially stable with decay rate ..."`` when the rate is at least
        :data:`SIGNIFICANT_RATE_FRACTION` of the design's, otherwise ``"stable with a
        bounded overshoot; the proven decay rate ... is below ..."``.

    Examples
    --------
    >>> stability_words("controller", 6.5e-05, 6.0)
    'stable with a bounded overshoot; the proven decay rate 6.5e-05 1/s is below 1 % of |s_R| = 6 1/s (0.06 1/s), so no decay rate that matters for the design is proven'
    """
    thr = rate_threshold(system, rate_of_design)
    pole = DESIGN_POLE[system]
    pct = f"{100 * SIGNIFICANT_RATE_FRACTION:g} %"
    if rate >= thr:
        return (f"exponentially stable with decay rate {rate:.4g} 1/s (at least {pct} of "
                f"|{pole}| = {rate_of_design:.4g} 1/s)")
    return (f"stable with a bounded overshoot; the proven decay rate {rate:.4g} 1/s is below "
            f"{pct} of |{pole}| = {rate_of_design:.4g} 1/s ({thr:.4g} 1/s), so no decay rate "
            "that matters for the design is proven")


def certified_statement(system: str, matrix: str, alpha_max: float, gamma: float, margin: float,
                        P: ArrayLike, limit: Mapping[str, Any], *, rate_of_design: float,
                        solver_status: str = "optimal") -> str:
    """The claim of a certified range in words, built only from the certificate's values.

    Used by :func:`workbench.certify.certify` to write the statement and by
    :func:`workbench.certify.check_certificate` to re-derive it, so a file whose words
    say more than its numbers is rejected.

    Parameters
    ----------
    system : {"controller", "observer"}
    matrix : str
        ``"A_R"`` or ``"A_Ocl"``.
    alpha_max : float
        Half-width of the certified range [rad].
    gamma : float
        Imposed decay rate [1/s].
    margin : float
        Verified extra decay rate [1/s].
    P : array_like, shape (n, n)
        The Lyapunov matrix (its condition number bounds the overshoot).
    limit : mapping
        What bounds the result (see :attr:`workbench.certify.Certificate.limit`).
    rate_of_design : float
        |s_R| (controller) or |s_O| (observer) [1/s]: "exponentially stable" is said only
        from :data:`SIGNIFICANT_RATE_FRACTION` of it (:func:`stability_words`).
    solver_status : str
        The SDP solver's status; anything but ``"optimal"`` is stated, with why the
        result does not rest on it.

    Returns
    -------
    str
    """
    a = alpha_max
    rng = _range(a)
    lam = np.linalg.eigvalsh(np.asarray(P, dtype=float))
    rate = gamma + margin
    over = math.sqrt(lam[-1] / lam[0])
    s = (f"V = x^T P x is a common quadratic Lyapunov function of the {system} "
         f"{matrix}(alpha) for {rng}: A^T P + P A <= -2 (gamma + margin) P = "
         f"-2 x {rate:.4g} P for every alpha in the range, so for arbitrary (also fast) "
         f"variation of alpha inside it ||x(t)|| <= {over:.4g} exp(-{rate:.4g} t) "
         f"||x(0)||: the {system} is {stability_words(system, rate, rate_of_design)}.")
    if solver_status != "optimal":
        s += (f" The SDP solver returned this P with status {solver_status} (it stopped at "
              "reduced accuracy); the result does not rest on the solver: P passed the "
              "solver-free check of the inequality over the whole range.")
    if limit.get("alpha_nonexistence"):
        s += (f" No common quadratic Lyapunov function exists for |alpha| <= "
              f"{limit['alpha_nonexistence']:.4f} rad (dual certificate).")
    elif limit.get("limited_by") == LimitedBy.DOMAIN:
        s += " The range is limited by the design domain |alpha| < pi/2, not by the LMI."
    kap = f"{limit.get('kappa', DEFAULT_KAPPA):.3g}"
    if limit.get("limited_by") == LimitedBy.KAPPA and "frozen_alpha_bound" in limit:
        s += (f" This is the largest decay rate with cond(D P D) <= kappa = {kap}; larger "
              f"rates (up to the frozen-alpha bound {limit['frozen_alpha_bound']:.4g} 1/s) "
              f"would need a worse-conditioned P.")
    elif limit.get("limited_by") == LimitedBy.KAPPA:
        s += (f" The range is limited by the bound cond(D P D) <= kappa = {kap}: a "
              f"worse-conditioned P may certify a little more.")
    if limit.get("gamma_nonexistence"):
        s += (f" No common P gives a decay rate above {limit['gamma_nonexistence']:.4g} 1/s "
              f"on this range (dual certificate).")
    return s


def failure_statement(status: CertificateStatus, alpha_max: float, gamma: float, margin: float,
                      limit: Mapping[str, Any], solver_status: str, t: float | None = None,
                      detail: str = "") -> str:
    """Why there is no certificate for a range, in words.

    Parameters
    ----------
    status : CertificateStatus
        Any status but ``CERTIFIED``.
    alpha_max : float
        Half-width of the range tried [rad].
    gamma : float
        Decay rate tried [1/s].
    margin : float
        Best margin found [1/s] (nan: none).
    limit : mapping
        What bounds the search (see :attr:`workbench.certify.Certificate.limit`).
    solver_status : str
        The SDP solver's status.
    t : float, optional
        The solver's normalised margin (an inaccurate solve claims t > 0).
    detail : str
        Why the independent check rejects the solver's P (inaccurate), or the solver's
        message (solver failure).

    Returns
    -------
    str
    """
    a = alpha_max
    rng = _range(a)
    margin_text = "n/a" if not math.isfinite(margin) else f"{margin:.4g} 1/s"
    gam = f" with decay rate {gamma:.4g} 1/s" if gamma > 0 else ""
    if status == CertificateStatus.INFEASIBLE:
        proof = limit.get("alpha_nonexistence")
        if proof is not None and proof <= a:
            return (f"no common quadratic Lyapunov function{gam} for {rng}: none exists "
                    f"(proven by a dual certificate on the range); best margin found "
                    f"{margin_text}.")
        s = (f"no common quadratic Lyapunov function{gam} for {rng} was found (best margin "
             f"found {margin_text}, searched with cond(D P D) <= "
             f"{limit.get('kappa', DEFAULT_KAPPA):.3g}); non-existence is not proven")
        if limit.get("limited_by") == LimitedBy.CONDITIONING:
            s += ("; even the smallest range fails: the frozen closed loop is so far from "
                  "normal (repeated eigenvalue) that any Lyapunov matrix is too ill-conditioned "
                  "for a numerical proof")
        elif proof is not None:
            s += f" (it is for |alpha| <= {proof:.4f} rad, dual certificate)"
        return s + "."
    if status == CertificateStatus.INACCURATE:
        return (f"inaccurate solve for {rng}: the solver (status {solver_status}) reported "
                f"a positive margin t = {t:.3g} but the independent check rejects its P: "
                f"{detail}. No certificate.")
    return (f"solver failure for {rng}: status {solver_status}"
            + (f" ({detail})" if detail else "") + ". No certificate.")


def paper_claim_statement(system: str, alpha_max: float, identity_holds: bool, max_eig: float,
                          worst_alpha: float, lmi_ok: bool, lmi_statement: str) -> str:
    """The verdict on the paper's claim P = I for (18) or (31), and on another P.

    Parameters
    ----------
    system : {"controller", "observer"}
    alpha_max : float
        Range of the claim [rad].
    identity_holds : bool
        P = I is proven on the whole range.
    max_eig : float
        Largest sampled eigenvalue of A + A^T [1/s].
    worst_alpha : float
        Where it occurs [rad].
    lmi_ok : bool
        Some other constant P is certified (gamma = 0).
    lmi_statement : str
        The statement of that search.

    Returns
    -------
    str
    """
    name = "(18) A_R + A_R^T < 0" if system == "controller" else "P_O = I in (31)"
    verdict = ("holds (proven on the whole range)" if identity_holds else
               f"fails: lambda_max(A + A^T) = {max_eig:.4g} > 0 at alpha = {worst_alpha:.4f} rad")
    other = ("a common P found by LMI: " + lmi_statement if lmi_ok
             else "no other constant P either: " + lmi_statement)
    return f"Paper claim {name} for |alpha| <= {alpha_max:.4f} rad {verdict}. {other}"


__all__ = ["DESIGN_POLE", "METHOD_TEXT", "SIGNIFICANT_RATE_FRACTION", "SYMMETRY_TEXT",
           "certified_statement", "design_rate", "failure_statement", "paper_claim_statement",
           "rate_threshold", "stability_words"]
