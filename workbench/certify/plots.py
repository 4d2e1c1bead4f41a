"""Plots of certificates and range maps. Computing is elsewhere.

Every function returns the figure it drew (python-control's convention, see
:mod:`workbench.plotting`); none chooses a backend or writes a file. Save with
:func:`workbench.files.save_figure` (the certificate page with ``bbox_inches=None`` to
keep the A4 page).
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING
from collections.abc import Sequence

import numpy as np

from workbench.errors import OptionError
from workbench.plotting import axes_for
from workbench.status import LimitedBy, Verdict

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from workbench.certify.proofs import LyapunovCheck
    from workbench.certify.results import Certificate, PaperClaim, RangeMap


def plot_certificate(cert: Certificate) -> Figure:
    """One A4 page of a certificate.

    Statement, range, gamma, margin, method, checks, the matrix P, and the largest
    eigenvalue of A(alpha)^T P + P A(alpha) + 2 gamma P against alpha with the
    certified range shaded.

    Parameters
    ----------
    cert : Certificate
        From :func:`workbench.certify.certify` (``status == CertificateStatus.CERTIFIED``).

    Returns
    -------
    matplotlib.figure.Figure
        The page (8.27 x 11.69 in); save it with ``bbox_inches=None`` to keep the page.

    Raises
    ------
    OptionError
        The certificate is not proven (nothing to plot).
    """
    import matplotlib.pyplot as plt

    if not cert.ok or cert.P is None:
        raise OptionError(f"no certificate to plot: status {cert.status!r}")
    fig = plt.figure(figsize=(8.27, 11.69))           # A4 portrait
    fig.text(0.07, 0.965, f"Stability certificate: {cert.system} ({cert.matrix}(alpha))",
             fontsize=14, weight="bold", va="top")
    lines = textwrap.wrap(cert.statement, 100)
    prm = cert.params
    lines += [""]
    lines += textwrap.wrap(
        f"Range |alpha| <= {cert.alpha_max:.6f} rad ({math.degrees(cert.alpha_max):.3f} deg);"
        f"  gamma = {cert.gamma:.6g} 1/s;  margin = {cert.margin:.4g} 1/s;"
        f"  proven decay rate {cert.gamma + cert.margin:.6g} 1/s;  cond(P) = {cert.cond_P:.4g}", 100)
    lines += textwrap.wrap(
        f"Parameters: s_R = {prm.design['s_R']:g}, s_O = {prm.design['s_O']:g} 1/s, "
        f"a = {prm.plant['a']:g} m, T1 = {prm.plant['T1']:g} s, g = {prm.plant['g']:g} m/s^2 "
        f"(sha256 {prm.digest(uncertainty=False)[:12]})", 100)
    lines += textwrap.wrap(
        f"Solver: {cert.solver.get('name')} via {cert.solver.get('interface')}, status "
        f"{cert.solver.get('status')}, kappa = {cert.solver.get('kappa'):.3g}; "
        f"workbench {cert.workbench_version}, {cert.timestamp}", 100)
    lines += [""]
    lines += textwrap.wrap(f"Method ({cert.method}, {cert.method_details.get('cells')} cells): "
                           + cert.method_details.get("description", ""), 100)
    lines += ["", "Independent checks (no SDP solver):"]
    for c in cert.checks:
        lines += textwrap.wrap(f"[{'x' if c['passed'] else ' '}] {c['name']}: {c['detail']}", 100,
                               subsequent_indent="    ")
    fig.text(0.07, 0.935, "\n".join(lines), fontsize=7.2, va="top", family="monospace")
    # P as a table
    states = list(cert.states)
    rows = [[f"{v: .5g}" for v in r] for r in cert.P]
    ax_t = fig.add_axes([0.17, 0.45, 0.76, 0.13])
    ax_t.axis("off")
    ax_t.set_title("P (normalised to lambda_min(P) = 1; states " + ", ".join(states)
                   + " in SI units)", fontsize=8.5, loc="left")
    tab = ax_t.table(cellText=rows, rowLabels=states, colLabels=states, loc="center",
                     cellLoc="right")
    tab.auto_set_font_size(False)
    tab.set_fontsize(7.5)
    inside = np.abs(cert.alpha) <= cert.alpha_max
    ax = fig.add_axes([0.14, 0.235, 0.80, 0.17])
    ax.axvspan(-cert.alpha_max, cert.alpha_max, color="tab:green", alpha=0.12,
               label="certified range")
    ax.plot(cert.alpha, cert.max_eig, color="tab:blue",
            label=r"$\lambda_{max}(A^T P + P A + 2\gamma P)$")
    ax.axhline(0.0, color="k", lw=0.8)
    lo = float(np.min(cert.max_eig[inside])) if inside.any() else -1.0
    ax.set_ylim(1.15 * lo, -0.6 * lo)     # linear; the curve leaves upwards outside the range
    ax.set_ylabel("largest eigenvalue\n[units of P / s]", fontsize=8)
    ax.tick_params(labelbottom=False)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", fontsize=7, framealpha=0.9)
    ax.set_title("Lyapunov inequality along alpha (must stay < 0 in the shaded range)", fontsize=9)
    ax2 = fig.add_axes([0.14, 0.05, 0.80, 0.17], sharex=ax)
    ax2.axvspan(-cert.alpha_max, cert.alpha_max, color="tab:green", alpha=0.12)
    ax2.plot(cert.alpha, cert.local_rate, color="tab:purple", zorder=3,
             label="local decay rate of V: largest r with $A^T P + P A \\leq -2 r P$")
    ax2.axhline(cert.gamma + cert.margin, color="tab:red", ls="--", lw=0.8, zorder=2,
                label=f"proven decay rate {cert.gamma + cert.margin:.4g} 1/s")
    ax2.axhline(0.0, color="k", lw=0.8)
    r_in = cert.local_rate[inside] if inside.any() else np.array([1.0])
    ax2.set_ylim(-0.25 * float(np.max(r_in)), 1.45 * float(np.max(r_in)))
    ax2.set_xlabel(r"$\alpha$ [rad]")
    ax2.set_ylabel("[1/s]", fontsize=8)
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="upper center", fontsize=7, framealpha=0.9, ncol=2)
    return fig


def plot_lyapunov(cert: Certificate, ax: Axes | None = None) -> Figure:
    """Largest eigenvalue of A(alpha)^T P + P A(alpha) + 2 gamma P against alpha.

    Symmetric log scale, so the small negative values inside the certified range (shaded)
    stay visible.

    Parameters
    ----------
    cert : Certificate
        From :func:`workbench.certify.certify` (``status == CertificateStatus.CERTIFIED``).
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    OptionError
        The certificate is not proven (nothing to plot).
    """
    if not cert.ok or cert.P is None:
        raise OptionError(f"no certificate to plot: status {cert.status!r}")
    fig, ax = axes_for(ax, figsize=(7, 2.8))
    ax.plot(cert.alpha, cert.max_eig)
    ax.axhline(0, color="k", lw=0.6)
    ax.axvspan(-cert.alpha_max, cert.alpha_max, color="tab:green", alpha=0.12,
               label="certified range")
    ax.set_xlabel("alpha [rad]")
    ax.set_ylabel("max eig(A^T P + P A + 2 gamma P)")
    # linear within a tenth of the typical value inside the range: the decades above it
    # show the growth outside the range without a tick for every decade near zero
    inside = np.abs(cert.max_eig[np.abs(cert.alpha) <= cert.alpha_max])
    lin = 0.1 * float(np.median(inside)) if inside.size else 0.0
    ax.set_yscale("symlog", linthresh=lin if np.isfinite(lin) and lin > 0 else 1e-6)
    from matplotlib.ticker import SymmetricalLogLocator

    ax.yaxis.set_major_locator(SymmetricalLogLocator(linthresh=ax.yaxis.get_transform()
                                                     .linthresh, base=100))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{cert.system}: Lyapunov inequality along alpha", fontsize=9)
    return fig


def plot_cell_bounds(check: LyapunovCheck, ax: Axes | None = None) -> Figure:
    """The checker's bound of the Lyapunov inequality per cell (below 0: proven there).

    Parameters
    ----------
    check : LyapunovCheck
        From :func:`workbench.certify.proofs.verify_lyapunov` (or
        :attr:`CheckResult.lyapunov <workbench.certify.check.CheckResult>`).
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    b = np.asarray(check.cell_bounds, dtype=float).reshape(-1)
    fig, ax = axes_for(ax, figsize=(7, 2.8))
    ax.bar(np.arange(b.size), b, width=0.9,
           color=["tab:green" if v < 0 else "tab:red" for v in b])
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("cell of [0, alpha_max]")
    ax.set_ylabel("bound (scaled)")
    ax.grid(True, alpha=0.3)
    verdict = "proven" if check.ok else "not proven"
    ax.set_title(f"Lyapunov inequality per cell: {verdict}, margin {check.margin:.3g} 1/s",
                 fontsize=9)
    return fig


def plot_paper_claim(claim: PaperClaim, ax: Axes | None = None) -> Figure:
    """lambda_max(A(alpha) + A(alpha)^T) against alpha: the paper's P = I claim holds
    where the curve stays below 0.

    Parameters
    ----------
    claim : PaperClaim
        From :func:`workbench.certify.paper_claim_check`.
    ax : matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = axes_for(ax, figsize=(7, 2.8))
    ax.plot(claim.alpha, claim.eig_curve, color="tab:blue", lw=1.2)
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(claim.worst_alpha, color="tab:red", lw=0.8, ls=":",
               label=f"largest {claim.max_eig:.4g} at |alpha| = {abs(claim.worst_alpha):.4f} rad")
    ax.set_xlabel("alpha [rad]")
    ax.set_ylabel("max eig(A + A^T) [1/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    holds = Verdict.HOLDS if claim.identity_holds else Verdict.FAILS
    ax.set_title(f"{claim.system}: the paper's claim with P = I {holds} on "
                 f"|alpha| <= {claim.alpha_max:.4f} rad", fontsize=9)
    return fig


def _value_ticks(ax, x) -> None:
    from matplotlib.ticker import NullFormatter

    ax.set_xticks(list(x))
    ax.set_xticklabels([f"{v:g}" for v in x], fontsize=7)
    ax.xaxis.set_minor_formatter(NullFormatter())


def plot_range_map(maps: Sequence[RangeMap],
                   ax: np.ndarray | Sequence[Axes] | None = None) -> Figure:
    """Certified alpha_max (and decay rate) against s_R / s_O.

    Parameters
    ----------
    maps : sequence of RangeMap
        From :func:`workbench.certify.range_map`, one panel column each.
    ax : 2 x len(maps) array of matplotlib Axes, optional
        Where to draw; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    maps = list(maps)
    fig, axes = axes_for(ax, 2, len(maps), figsize=(5.2 * len(maps), 7.2), squeeze=False)
    for j, m in enumerate(maps):
        x = -m.values
        ax = axes[0, j]
        ax.plot(x, m.alpha_max, "o-", color="tab:green", label="certified (common P)")
        if np.any(np.isfinite(m.alpha_nonexistence)):
            ax.plot(x, m.alpha_nonexistence, "s--", color="tab:red",
                    label="no common P exists beyond (dual proof)")
        ax.axhline(math.pi / 2, color="k", lw=0.8, ls=":", label="design domain pi/2")
        for xi, yi, why in zip(x, m.alpha_max, m.limited_by):
            if why in (LimitedBy.KAPPA, LimitedBy.CONDITIONING):
                ok = np.isfinite(yi)
                ax.annotate(f"limited by {why}" + ("" if ok else " (none certified)"),
                            (xi, yi if ok else 0.08), textcoords="offset points",
                            xytext=(4, -12 if ok else 0), fontsize=7, color="tab:green",
                            ha="right")
        ax.set_ylim(0.0, 1.7)
        ax.set_xscale("log")
        ax.set_xlabel(f"-{m.parameter} [1/s]")
        ax.set_ylabel(r"$\alpha_{max}$ [rad]")
        ax.set_title(f"{m.system}: largest certified range", fontsize=10)
        _value_ticks(ax, x)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="lower left")
        ax = axes[1, j]
        ax.plot(x, m.gamma, "o-", color="tab:blue", label="certified decay rate")
        ax.plot(x, x, ":", color="gray", label=f"|{m.parameter}| (frozen-alpha bound)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"-{m.parameter} [1/s]")
        ax.set_ylabel(r"$\gamma_{max}$ [1/s]")
        ax.set_title(f"{m.system}: largest decay rate on |alpha| <= {m.gamma_fraction:g} "
                     r"$\alpha_{max}$", fontsize=10)
        _value_ticks(ax, x)
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


__all__ = ["plot_cell_bounds", "plot_certificate", "plot_lyapunov", "plot_paper_claim",
           "plot_range_map"]
