"""The design-review report: run every stage, typeset with Typst, write the PDF.

Each stage computes its results through the workbench's Python API and returns a
:class:`Section` (Typst source plus the numbers it quotes). A stage that fails in an
expected way (a :class:`~workbench.errors.WorkbenchError`, for example an infeasible
certificate) becomes a section that says so, and the title page lists it; any other
exception aborts the report with a clear error and leaves an earlier PDF untouched
(files are written atomically at the end).
"""

from __future__ import annotations

import datetime as _dt
import re
import resource
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from workbench import __version__
from workbench.certify import certify, check_certificate, paper_claim_check, plot_lyapunov
from workbench.certify.text import design_rate, stability_words
from workbench.design import formula
from workbench.design.derive import H_O_ENTRIES, model_formulas
from workbench.errors import OptionError, WorkbenchError
from workbench.files import atomic_write_bytes, save_figure
from workbench.ident import diagnose, load_measurement, plot_diagnosis
from workbench.ident.data.measurements import parse_columns
from workbench.model.params import Parameters
from workbench.provenance import git_commit
from workbench.studies import DEFAULT_DIMS, plot_all, plot_sweep, reproduce, sweep
from workbench.verify.audit import audit
from workbench.verify.plots import plot_conditioning, plot_pole_deviation
from workbench.verify.pointwise import verify
from workbench.report.typst_math import typst_math, typst_prose as tt
from workbench.robust import plot_delay_margins, robustness
from workbench.studies.experiment import ablation_table
from workbench.studies.sweep import missing_dimensions
from workbench.studies.results import COMPARED_MODES, AblationResult
from workbench.status import RunStatus, StageStatus, Verdict
from workbench.protocol import ResultProtocol

if TYPE_CHECKING:      # annotations only
    import sympy as sp


@dataclass
class Section:
    """One section of the report.

    Attributes
    ----------
    title : str
    body : str
        Typst markup.
    numbers : dict
        Numbers the section quotes (for the title page and the JSON).
    status : StageStatus
        ``OK`` or ``FAILED`` (expected failure, reported); a stage that does not apply
        (robustness without a truth plant) has no section.
    figures : list of str
        File names of the figures it includes.
    seconds : float
        Time the stage took [s].
    verdict : str
        The stage's finding in one or two plain sentences (the title page lists them).
    cpu_seconds : float
        Processor time the stage took, this process and its children (forked workers)
        [s]: on a loaded machine the measure of its cost that does not depend on the load.
    """

    title: str
    body: str
    numbers: dict[str, Any] = field(default_factory=dict)
    status: StageStatus = StageStatus.OK
    figures: list[str] = field(default_factory=list)
    seconds: float = 0.0
    verdict: str = ""
    cpu_seconds: float = 0.0


@dataclass
class ReportResult(ResultProtocol):
    """What :func:`build_report` wrote.

    Attributes
    ----------
    pdf : pathlib.Path
    sections : list of Section
    pages : int
    title_numbers : dict
    typst_source : str
    """

    pdf: Path
    sections: list[Section]
    pages: int
    title_numbers: dict[str, Any]
    typst_source: str
    runtime_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"pdf": str(self.pdf), "pages": self.pages,
                "sections": [{"title": s.title, "status": s.status, "figures": s.figures,
                              "seconds": round(s.seconds, 3),
                              "cpu_seconds": round(s.cpu_seconds, 3), "verdict": s.verdict}
                             for s in self.sections],
                "figures": [f for s in self.sections for f in s.figures],
                "title_numbers": self.title_numbers, "runtime_s": self.runtime_s}


class Context:
    """Shared state of one report run: parameters, seed, build folder, progress."""

    def __init__(self, params: Parameters, build: Path, seed: int, data: list[str],
                 progress: Callable[[str], None] | None, columns: str | None = None,
                 bars: bool = False):
        #: show the stages' own progress bars (tqdm, on stderr)
        self.bars = bool(bars)
        self.columns_text = columns
        self.columns = parse_columns(columns) if columns else None
        self.params = params
        self.build = build
        self.seed = seed
        self.data = data
        self.progress = progress or (lambda msg: None)
        self.results: dict[str, Any] = {}

    def figure(self, fig, name: str, width: float = 1.0) -> str:
        """Save a matplotlib figure as SVG into the build folder; return its file name.

        The figure is resized to ``width`` times the text column before saving (its
        aspect ratio kept), so that its lettering prints at the size it was drawn with
        when :func:`fig` includes it at that width.
        """
        w, h = fig.get_size_inches()
        # drawn a little larger than printed: lettering at ~87 % of its drawn size, the
        # size of a caption's text
        target = FIGURE_DRAW_SCALE * width * COLUMN_IN
        fig.set_size_inches(target, h * target / w)
        if fig.get_layout_engine() is None:
            # the layout was made for the old size: lay the axes out again for this one
            fig.set_layout_engine("constrained")
        path = self.build / f"{name}.svg"
        path.parent.mkdir(parents=True, exist_ok=True)
        return save_figure(fig, path).name


# --------------------------------------------------------------------- helpers
#: Width of the text column [in]: A4 (210 mm) less the 1.8 cm side margins of the page.
COLUMN_IN = (210.0 - 2 * 18.0) / 25.4
#: Figures are drawn this much wider than they print (their lettering shrinks to ~87 %).
FIGURE_DRAW_SCALE = 1.15


def fmt(v: float, digits: int = 4) -> str:
    """Number for the report text: plain, with ``e`` notation beyond 1e5 and below 1e-3.

    The text passes through :func:`~workbench.report.typst_math.typst_prose`, which
    typesets the ``e`` notation as a power of ten.
    """
    if v is None:
        return "n/a"
    v = float(v)
    if v == 0:
        return "0"
    if not np.isfinite(v):
        return "n/a"
    if abs(v) >= 1e5 or abs(v) < 1e-3:
        m, e = f"{v:.{digits - 1}e}".split("e")
        return f"{m}e{int(e)}"
    return f"{v:.{digits}g}"


def table(header: list[str], rows: list[list[str]], widths: list[str] | None = None,
          size: str = "8pt") -> str:
    """Typst table; cells are escaped plain text unless they start with '$'."""
    cols = widths or ["auto"] * len(header)

    def cell(c):
        c = str(c)
        return f"[{c}]" if c.startswith("$") else f"[{tt(c)}]"

    head = ", ".join(f"[*{tt(h)}*]" for h in header)
    body = ",\n  ".join(", ".join(cell(c) for c in r) for r in rows)
    return (f"#text(size: {size})[#table(columns: ({', '.join(cols)}), align: left + top, "
            f"inset: 3pt, stroke: 0.4pt + gray,\n  {head},\n  {body})]\n")


def fig(name: str, width: float = 1.0, caption: str = "") -> str:
    """A floating figure (top or bottom of a page, so no page is left half empty).

    Parameters
    ----------
    name : str
        File name in the build folder (from :meth:`Context.figure`, saved for ``width``).
    width : float
        Fraction of the text column.
    caption : str
        Plain text: what the figure shows, then what to read from it.
    """
    if not caption:
        raise ValueError(f"figure {name!r} needs a caption that says what it shows")
    return (f'#figure(image("{name}", width: {100 * width:.0f}%), placement: auto, '
            f"caption: [{tt(caption)}])\n")


def eq(lhs: str, rhs_expr: sp.Basic) -> str:
    return f"$ {lhs} = {typst_math(rhs_expr)} $\n"


# ---------------------------------------------------------------------- stages
def stage_parameters(ctx: Context) -> Section:
    rows = [[r["name"], r["value"], r["unit"], r["source"], r["meaning"] +
             (f" (why: {r['rationale']})" if r["rationale"] else "")] for r in ctx.params.table()]
    body = ("Values in force for this review, with their units and where each comes from. "
            "The paper gives no numbers; defaults are chosen for a plausible laboratory rig.\n\n"
            + table(["parameter", "value", "unit", "source", "meaning"], rows,
                    ["auto", "auto", "auto", "auto", "1fr"], "7pt"))
    n_file = sum(not r[3].startswith("default") for r in rows)
    return Section("Parameters", body, {"n_parameters": len(rows)},
                   verdict=f"{len(rows)} values in force, {n_file} from the parameter file and "
                           f"{len(rows) - n_file} defaults, each with its unit and source.")


def stage_model(ctx: Context) -> Section:
    mf = model_formulas()
    lhs = ["dot(alpha)", "dot.double(alpha)", "dot(x)", "dot.double(x)"]
    out = ["The model (5), as declared in CasADi (printed from the symbolic expression):\n"]
    for l, r in zip(lhs, mf["rhs"]):
        out.append(eq(l, r))
    out.append("\nDerived by the program (coefficient comparison on the quasi-linear form (6); "
               "printed from the derivation, with $op(\"si\")(alpha) = sin(alpha) \\/ alpha$):\n")
    for i in range(4):
        out.append(eq(f'k_("R{i + 1}")', formula("k_R", (i, 0))))
    for i in range(4):
        out.append(eq(f'k_("V{i}")', formula("k_V", (i, 0))))
    for i in range(2):
        out.append(eq(f'k_("S{i}")', formula("k_S", (i, 0))))
    for name, idx in H_O_ENTRIES.items():
        out.append(eq(f'h_({name[1:]})', formula("H_O", idx)))
    out.append(eq('det Q_S', formula("det_Q_S", (0, 0))))
    out.append("\nEnergy (42), its derivative along (5) with the carriage acceleration $v$ "
               "(derived, the corrected (43)) and the swing-up law (the corrected (44)), "
               "saturated at $|v| <= v_max$, with $u = T_1 v + dot(x)$ (45):\n")
    out.append(eq("E", mf["E"]))
    out.append(eq("dot(E)", mf["E_dot"]))
    out.append(eq("v", mf["v"]))
    out.append("With $W = tilde(E)^2 \\/ 2$ and $tau_R = 0$ this law gives "
               "$dot(W) = -k_E/(m E_\"up\") (tilde(E) (partial dot(E))/(partial v))^2 <= 0$: "
               "the energy error never grows; saturation keeps the sign of $v$. By LaSalle's "
               "principle it tends to zero from every state except the hanging rest "
               "(there $partial dot(E) \\/ partial v = 0$ while $tilde(E) = -2 m g a$), "
               "so the simulated swing-up starts with a kick.\n")
    return Section("Model and derived formulas", "".join(out),
                   verdict="The model (5) printed from its CasADi declaration; the gains k_R, "
                           "k_V, k_S, the observer gain H_O and the swing-up law derived by the "
                           "program and printed from the derivation.")


def stage_audit(ctx: Context) -> Section:
    res = audit(ctx.params, seed=ctx.seed)
    ctx.results["audit"] = res
    c = res.counts()
    rows = [[e.id, e.status + (f" (si: {e.status_si_reading})" if e.status_si_reading else ""),
             e.checked, e.evidence, e.corrected] for e in res.ordered()]
    body = (tt(f"Each printed formula was evaluated at {res.n_samples} random angles and "
               f"parameter sets (seed {res.seed}) and checked against the derivation, its "
               "purpose and its units. ") + f"*{c[Verdict.FAILS]}* items fail and "
            f"*{c[Verdict.HOLDS]}* hold as printed; "
            + tt(f"{c['holds_si_reading']} of the failures hold when sin(alpha) is read as "
                 "si(alpha). Failures first.") + "\n\n"
            + table(["eq.", "status", "checked", "evidence", "corrected form"], rows,
                    ["auto", "auto", "1fr", "2fr", "1.3fr"], "6.5pt"))
    return Section("Audit of the paper's equations", body,
                   {"audit_fails": c[Verdict.FAILS], "audit_holds": c[Verdict.HOLDS],
                    "audit_holds_si_reading": c["holds_si_reading"]},
                   verdict=f"The audit finds {c[Verdict.FAILS]} printed items that fail and "
                           f"{c[Verdict.HOLDS]} that hold as printed ({c['holds_si_reading']} "
                           "of the failures hold when sin is read as si).")


def stage_verify(ctx: Context) -> Section:
    res = verify(ctx.params)
    ctx.results["verify"] = res
    rows = [[c.name, c.status, f"{c.worst:.3g}", f"{c.worst_alpha:+.6f}",
             "" if c.degraded_from is None else f"|alpha| >= {c.degraded_from:.6f}", c.what]
            for c in res.checks]
    al = res.alpha
    n1 = ctx.figure(plot_pole_deviation(res), "verify_poles", 0.8)
    n2 = ctx.figure(plot_conditioning(res), "verify_ctrb", 0.7)
    ctrb = next(c for c in res.checks if c.name == "controllability")
    edge = float(np.pi / 2 - np.max(np.abs(al)))
    pole_err = {c.name: c.worst for c in res.checks}
    body = (tt(f"python-control checks at {al.size} angles over |alpha| < pi/2"
               + (" (alpha = 0 included" if np.any(al == 0) else " (alpha = 0 not included")
               + f"; the closest points lie {fmt(edge, 2)} rad from the ends).") + "\n\n"
            + table(["check", "status", "worst", "at alpha", "exceeds tolerance", "what"], rows,
                    ["auto", "auto", "auto", "auto", "auto", "1fr"], "7pt")
            + "\n" + tt(f"The controllability matrix has rank {ctrb.extra['min_rank']} "
                         f"everywhere; its condition number grows from "
                         f"{fmt(ctrb.extra['cond_at_zero'])} at alpha = 0 to "
                         f"{fmt(ctrb.extra['max_cond'])} at the ends, where cos(alpha) -> 0. "
                         f"{ctrb.extra['paper_12']}.") + "\n\n"
            + fig(n1, caption="Pole placement over |alpha| < pi/2: relative deviation of the "
                  "closed-loop characteristic coefficients from the placed polynomials (s - s_R)^4 "
                  "and (s - s_O)^5, and of the eigenvalues from the placed poles. Read: the "
                  f"coefficients are exact to round-off (worst {fmt(pole_err.get('controller_poles'), 3)} "
                  f"for the controller, {fmt(pole_err.get('observer_poles'), 3)} for the observer); "
                  "the eigenvalues of a repeated pole move by about (eps ||A||)^(1/4) with any "
                  "eigensolver (dashed floor), so their deviation is no design error.")
            + fig(n2, caption="Conditioning over the angle: condition number of the "
                  "controllability matrix Q_S, |det Q_S| and the condition number of the "
                  "observability matrix. Read: both matrices keep full rank, but Q_S becomes "
                  "ill-conditioned towards |alpha| = pi/2, where cos(alpha) -> 0 makes the gains "
                  "k_R1 and k_R2 singular."))
    worst = max(c.worst for c in res.checks if c.name in ("controller_poles", "observer_poles"))
    n_fail = sum(c.status == Verdict.FAILS for c in res.checks)
    degraded = [c.name for c in res.checks if c.status not in (Verdict.FAILS, Verdict.HOLDS)]
    return Section("Pointwise verification", body,
                   {"verify_failing_checks": n_fail, "pole_coefficient_error_max": worst},
                   figures=[n1, n2],
                   verdict=f"{n_fail} failing checks at {al.size} angles"
                           + (f" ({', '.join(degraded)}: degrades towards |alpha| = pi/2)"
                              if degraded else "")
                           + "; largest relative error of the placed characteristic "
                             f"polynomials {fmt(worst, 3)}.")


def _number_typst(v: float) -> str:
    """A number as Typst math: 4 significant digits, powers of ten written out."""
    mant, _, exp = f"{v:.4g}".partition("e")
    return f"{mant} dot 10^({int(exp)})" if exp else mant


def _matrix_typst(P: np.ndarray) -> str:
    rows = "; ".join(", ".join(_number_typst(v) for v in row) for row in P)
    return f"$ P = mat({rows}) $\n"


def _rate_words(cert) -> str:
    """What a certificate proves about the decay, in the words of its statement."""
    return stability_words(cert.system, cert.decay_rate,
                           design_rate(cert.system, cert.params.design))


def stage_certificates(ctx: Context) -> Section:
    out, numbers, figs = [], {}, []
    failed = []
    for system in ("controller", "observer"):
        cert = certify(system, ctx.params, maximize=True)
        ctx.results[f"certificate_{system}"] = cert
        out.append(f"== {system.capitalize()} ({cert.matrix})\n")
        out.append(f"*Statement.* {tt(cert.statement)}\n\n")
        if not cert.ok:
            failed.append(system)
            continue
        chk = check_certificate(cert.to_dict())
        numbers[f"certified_alpha_max_{system}"] = cert.alpha_max
        numbers[f"decay_rate_{system}"] = cert.decay_rate
        numbers[f"recheck_{system}"] = bool(chk.ok)
        rows = [["range", f"|alpha| <= {cert.alpha_max:.4f} rad ({np.degrees(cert.alpha_max):.2f} deg)"],
                ["decay rate gamma + margin", f"{cert.decay_rate:.4g} 1/s: {_rate_words(cert)}"],
                ["method", f"{cert.method}: {cert.method_details.get('description', '')}"],
                ["cond P", f"{cert.cond_P:.4g}"],
                ["solver", f"{cert.solver.get('name')} ({cert.solver.get('status')}), "
                           f"{cert.solver.get('solves')} solves, problem "
                           f"{cert.solver.get('problem')}"],
                ["re-checked independently (no SDP solver)",
                 "yes: " + ("passed" if chk.ok else "REJECTED: " + "; ".join(chk.reasons))]]
        out.append(table(["item", "value"], rows, ["auto", "1fr"], "8pt"))
        out.append(_matrix_typst(np.asarray(cert.P)))
        name = ctx.figure(plot_lyapunov(cert), f"cert_{system}", 0.75)
        figs.append(name)
        out.append(fig(name, 0.75, caption=(
            f"The {system}'s Lyapunov inequality along the angle: largest eigenvalue of "
            f"A^T P + P A + 2 gamma P for the certificate's P (shaded: the certified range "
            f"|alpha| <= {cert.alpha_max:.4f} rad). Read: negative means V = x^T P x "
            "decreases at that angle; the curve must stay below zero over the whole shaded "
            "range, and where it crosses zero the certificate ends.")))
    # the claim is checked on the certified range; without one, on |alpha| <= 0.5 rad (said so)
    claim_range = numbers.get("certified_alpha_max_controller")
    note = "" if claim_range else " (no controller certificate: checked on |alpha| <= 0.5 rad)"
    ctrl = ctx.results.get("certificate_controller")
    # the certificate at hand answers "does some other P work" (no second SDP search)
    claim = paper_claim_check(ctx.params, claim_range or 0.5, "controller",
                              lmi=ctrl if claim_range and ctrl.gamma == 0 else None)
    out.append(f"\n*The paper's claim (18), {tt('P = I' + note)}:* "
               f"{tt(getattr(claim, 'statement', str(claim)))}\n")
    words = []
    for system in ("controller", "observer"):
        c = ctx.results.get(f"certificate_{system}")
        if c is not None and c.ok:
            words.append(f"{system}: certified on |alpha| <= {c.alpha_max:.4f} rad, "
                         f"{_rate_words(c)}")
        elif c is not None:
            words.append(f"{system}: no certificate ({c.status})")
    holds = getattr(claim, "identity_holds", None)
    if holds is not None:
        words.append("the paper's claim (18) with P = I "
                     + (Verdict.HOLDS if holds else Verdict.FAILS))
    sec = Section("Stability certificates", "".join(out), numbers, figures=figs,
                  verdict="; ".join(words) + ".")
    if failed:
        sec.status = StageStatus.FAILED
        sec.numbers["error"] = "no certificate for " + ", ".join(failed)
    return sec


def reduction_text(red: float | None) -> str:
    """The GP-vs-observer reduction of the max tracking error with its sign convention."""
    if red is None or not np.isfinite(red):
        return "n/a"
    return f"{red:+.1f} %"


#: The sign convention of every reduction in the report (JSON, tables, title page).
REDUCTION_SIGN = ("reduction of the maximum tracking error, GP against observer: "
                  "positive when the GP-based compensation has the smaller error")


def stage_simulation(ctx: Context) -> Section:
    res = reproduce(ctx.params, seed=ctx.seed, ablation_seeds=REPORT_ABLATION_SEEDS,
                    progress=lambda msg: ctx.progress(f"simulation: {msg}"))
    ctx.results["reproduce"] = res
    sm = res.summary
    plots = plot_all(res)
    mx, rms = sm.max_tracking_error, sm.rms_tracking_error
    rows = [[m, f"{1e3 * mx[m]:.3f}", f"{1e3 * rms[m]:.3f}"] for m in COMPARED_MODES]
    alt = sm.gp_alternative
    if alt is not None and alt.max_tracking_error is not None:
        rows.append(["gp (alternative kernel, reported beside the paper's)",
                     f"{1e3 * alt.max_tracking_error:.3f}",
                     f"{1e3 * alt.rms_tracking_error:.3f}" if alt.rms_tracking_error
                     is not None else "n/a"])
    su, gp = sm.swingup, sm.gp
    red = sm.reduction_percent
    body = [tt(f"The paper's experiment on the simulated rig (seed {ctx.seed}): energy-based "
               "swing-up from hanging rest, GP learned from that one run, then the same "
               "trajectory tracked with no compensation, with the observer's estimate and with "
               f"the GP's prediction. The swing-up hands over at {su.time_s:.3f} s with "
               f"max |x| = {su.max_abs_x:.3f} m on a rail of half-length "
               f"{su.rail_half_length:.3f} m. The GP ({gp.n_train} training points) has an RMS "
               f"error of {fmt(gp.rmse_vs_true)} rad/s^2 against the true friction curve.")
            + "\n\n",
            table(["compensation", "max |y - y_d| [mm]", "RMS [mm]"], rows,
                  ["1fr", "auto", "auto"], "8pt"),
            "\n" + tt(f"Reduction of the maximum tracking error, GP against observer "
                       f"(positive: the GP is better): {reduction_text(red)}; the paper reports "
                       f"about +{sm.paper_claim_percent:.0f} %. "
                       + ("The GP does not reproduce the paper's improvement for this "
                          "parameter set." if red is not None and red < 0 else ""))
            + "\n\n" if red is not None else
            "\n*No comparison:* " + tt("a tracking run did not finish (see the warnings "
                                        "below), so the GP-vs-observer reduction is not "
                                        "computed.") + "\n\n"]
    for w in sm.warnings[:5]:
        body.append(f"- {tt(w)}\n")
    body.append(ablation_body(sm.ablation))
    obs_m, gp_m = 1e3 * mx["observer"], 1e3 * mx["gp"]
    caps = {
        "fig3_swingup": (0.85, "Swing-up from hanging rest (paper Fig. 3): carriage position x, "
                         "pendulum angle alpha (grey lines: upright 2 pi k, dotted: hanging) "
                         "and the velocity command u. Read: the energy law pumps the swing "
                         f"until the hand-over to the tracking controller at t = {su.time_s:.3f} s "
                         f"(vertical dotted line); max |x| = {su.max_abs_x:.3f} m stays inside "
                         f"the rail ends (dashed, +-{su.rail_half_length:.3f} m)."),
        "fig4_gp": (0.85, "The friction term tau_R over the angular velocity (paper Fig. 4): "
                    "the true curve, the observer's estimates the GP learns from (orange: the "
                    "training points) and the GP mean with its 2-sigma band; below, a zoom on "
                    "the tracking range |alpha_dot| < 1 rad/s. Read: how closely the GP mean "
                    "follows the true curve where the tracking run needs it, in particular "
                    "the jump of the dry friction at alpha_dot = 0."),
        "fig5_disturbance": (0.85, "The disturbance during the swing-up (paper Fig. 5): true "
                             "tau_R, the observer's estimate and the GP's prediction at the "
                             "observer's velocity estimate. Read: the observer's estimate lags "
                             "the truth; the GP reproduces its shape without the lag only "
                             "where it was trained."),
        "fig5b_disturbance_tracking": (0.85, "The disturbance during the tracking run with GP "
                                       "compensation. Read: the gap between the true tau_R and "
                                       "the GP's prediction is what the GP-based compensation "
                                       "leaves to the controller."),
        "fig6_tracking": (0.85, "Desired and simulated output y(t) with GP compensation (paper "
                          "Fig. 6), and the pendulum angle and carriage position. Read: the "
                          "output follows the sideways trajectory; the angle stays small "
                          "(inside the certified range)."),
        "fig7_errors": (0.85, "Tracking errors y - y_d without compensation, with the "
                        "observer's and with the GP's compensation (paper Fig. 7; the legend "
                        "gives each run's max and RMS). Read: the largest excursion of each "
                        f"curve is the max tracking error of the table: observer {obs_m:.2f} mm, "
                        f"GP {gp_m:.2f} mm."),
    }
    names = []
    for key, figure in plots.items():
        width, cap = caps.get(key, (0.85, key))
        name = ctx.figure(figure, key, width)
        names.append(name)
        body.append(fig(name, width, cap))
    numbers = {"max_error_observer_mm": 1e3 * mx["observer"], "max_error_gp_mm": 1e3 * mx["gp"],
               "swingup_time_s": su.time_s}
    verdict = (f"Reduction of the max tracking error, GP against observer: "
               f"{reduction_text(red)} (observer {obs_m:.2f} mm, GP {gp_m:.2f} mm; the paper "
               f"reports about +{sm.paper_claim_percent:.0f} %).")
    ab = sm.ablation
    if ab is not None and ab.reduction_percent_best is not None:
        verdict += (f" Learned from the smoothed swing-up instead (pipeline {ab.best_pipeline}, "
                    f"the best that learns from the logged run): "
                    f"{reduction_text(ab.reduction_percent_best)}.")
    sec = Section("Simulation: GP-based vs observer-based compensation", "".join(body),
                  numbers, figures=names, verdict=verdict)
    if red is None:
        sec.status = StageStatus.FAILED
        sec.numbers["error"] = "; ".join(sm.warnings[:2]) or "a tracking run failed"
    else:
        sec.numbers["reduction_percent"] = red
    if sm.ablation is not None and sm.ablation.reduction_percent_best is not None:
        sec.numbers["reduction_percent_best"] = sm.ablation.reduction_percent_best
        sec.numbers["best_pipeline"] = sm.ablation.best_pipeline
    return sec


#: Seeds of the training-pipeline ablation in the report.
REPORT_ABLATION_SEEDS = 10


def ablation_body(ab: AblationResult | None) -> str:
    """The ablation table and its verdicts (``reproduce``'s ``summary.ablation``), or ""."""
    if ab is None:
        return ""
    rows = ablation_table(ab)
    cols = list(rows[0])
    text = [f"(medians and [25 %, 75 %] over {len(ab.seeds)} seeds; GP RMSE against the "
            "true friction over the training inputs). paper: simultaneous observer estimates, "
            "kernel (40); delay_aligned: pairs shifted by the observer's lag 3/|s_O|; "
            "smoothed: targets from a fixed-interval (RTS) smoother over the logged swing-up; "
            "smoothed+basis: plus the explicit viscous + smoothed-Coulomb basis fitted jointly "
            "with the GP (Rasmussen and Williams 2.7); smoothed+basis+blend: the same GP, its "
            "compensation blended toward the observer's estimate by the GP variance (kept as "
            "an option only: compare its row); greybox: the friction law (2) fitted to the "
            "whole logged swing-up as the GP's prior mean, kernel (40) on the residual with "
            "the smoother's variance of each target and the law's posterior in the "
            "predictive variance; greybox+blend: that GP blended toward the observer; "
            "true_curve: kernel (40) on the true friction (upper bound); oracle: the true "
            "tau_R. |z| < 0.3: the GP's RMSE at low speed (the dry-friction step); 2 sd "
            "cover: share of the training range where the GP's error is within twice its "
            "predicted std."]
    tg, smo = ab.targets, ab.smoother
    verdict = []
    if tg:
        verdict.append(
            f"Best learned pipeline {ab.best_pipeline}: reduction of the max tracking error "
            f"against observer-based compensation {tg.best_below_observer_percent:+.1f} % "
            f"(positive: the GP is better; target +40 %: "
            f"{'met' if tg.met_below_observer else 'NOT met'}), "
            f"{tg.best_above_oracle_percent:.1f} % above the oracle (target 25 %: "
            f"{'met' if tg.met_near_oracle else 'NOT met'}).")
    if smo:
        verdict.append(
            f"The smoother's tau_R has an RMS error of {fmt(smo.tau_rmse)} rad/s^2 and a "
            f"lag of {1e3 * smo.tau_lag_s:.1f} ms against the truth; the observer's "
            f"estimate {fmt(smo.observer_tau_rmse)} rad/s^2 and "
            f"{1e3 * smo.observer_tau_lag_s:.1f} ms (medians).")
    return (f"\n*{tt('What each ingredient of the learning does')}* {tt(text[0])}\n\n"
            + table(cols, [[r[c] for c in cols] for r in rows], None, "7pt")
            + f"\n{tt(' '.join(verdict))}\n\n")


def stage_sweep(ctx: Context) -> Section:
    dims = dict(DEFAULT_DIMS)
    skipped = []
    for d, eff in missing_dimensions(ctx.params, list(dims)).items():
        dims.pop(d)
        skipped.append(f"{d} (the model has no {eff} effect)")
    ctx.results["sweep_dims"] = list(dims)
    ctx.progress(f"sweep: {sum(len(v) for v in dims.values())} points over {len(dims)} "
                 "parameters")
    sw = sweep(ctx.params, seed=ctx.seed, n_seeds=1, dims=dims, progress=ctx.bars)
    srows = sw.summary_rows()
    cols = list(srows[0]) if srows else []
    reds = [float(r["GP vs obs [%]"]) for r in srows if r["GP vs obs [%]"] != "n/a"]
    helps = sum(v > 0 for v in reds)
    best = max(srows, key=lambda r: float(r["GP vs obs [%]"]) if r["GP vs obs [%]"] != "n/a"
               else -np.inf, default=None)
    n_err = ctx.figure(plot_sweep(sw, quantity="error"), "sweep_error")
    n_red = ctx.figure(plot_sweep(sw, quantity="reduction"), "sweep_reduction")
    failed = [r for r in srows if r["why not"]]
    body = (tt(f"{sw.n_runs} closed-loop runs, one seed per point, {sw.runtime_s:.1f} s: where "
               "the GP helps and where it does not. One parameter at a time is varied around "
               "the reviewed set. GP vs obs is the reduction of the max tracking error by the "
               "GP-based against the observer-based compensation (positive: the GP is better), "
               f"the same convention as the title page. The GP is better at {helps} of "
               f"{len(reds)} points")
            + (tt(f"; best at {best['dimension']} = {best['value']} "
                  f"({best['GP vs obs [%]']} %).") if best is not None and reds else tt("."))
            + (" " + tt(f"Not swept: {'; '.join(skipped)}.") if skipped else "")
            + (" " + tt("A point marked n/a has no completed run; 'why not' says what "
                        "happened.") if failed else "") + "\n\n"
            + table(cols, [[r[c] for c in cols] for r in srows], None, "7pt")
            + fig(n_err, 1.0, "Median max tracking error of each compensation against each "
                  "swept parameter (grey: none, blue: observer, red: GP), one parameter at a "
                  "time. Read: where the red curve lies below the blue one the GP-based "
                  "compensation helps; a missing point is a run that did not complete (see "
                  "the table).")
            + fig(n_red, 1.0, "Reduction of the max tracking error by the GP against the "
                  "observer, in per cent (positive: the GP is better; dashed: the paper's "
                  "+40 %). Read: the points above the zero line are where the GP helps, those "
                  "above the dashed line where it does as well as the paper reports."))
    return Section("Sweep: where the GP helps", body,
                   {"sweep_runs": sw.n_runs,
                    "sweep_best_reduction_percent": max(reds, default=None),
                    "sweep_points_gp_better": helps, "sweep_points": len(reds),
                    "sweep_best_point": None if best is None or not reds else
                    {"dimension": best["dimension"], "value": best["value"]}},
                   figures=[n_err, n_red],
                   verdict=f"The GP is better than the observer at {helps} of {len(reds)} "
                           "sweep points"
                           + (f"; best at {best['dimension']} = {best['value']} "
                              f"({best['GP vs obs [%]']} %)" if best is not None and reds else "")
                           + (f"; {len(failed)} point(s) without a completed run ("
                              + "; ".join(f"{r['dimension']} = {r['value']}: {r['why not']}"
                                          for r in failed[:3]) + ")" if failed else "") + ".")


def stage_data(ctx: Context) -> Section:
    body, numbers, names, verdicts = [], {}, [], []
    for k, path in enumerate(ctx.data):
        ctx.progress(f"data {path}")
        meas = load_measurement(path, columns=ctx.columns)
        res = diagnose(meas, ctx.params, auto=True, progress=ctx.bars)
        js = res.to_dict()
        sub = ctx.build / f"data{k}"
        sub.mkdir()
        plots = plot_diagnosis(res)
        fi, ff = js["initial"]["fit_percent"], js["final"]["fit_percent"]
        out_names = ", ".join(f"{n}: {fi[n]:.2f} % -> {ff.get(n, float('nan')):.2f} %"
                              for n in fi if fi[n] is not None)
        body.append(f"== Run {k + 1}: {tt(Path(path).name)}\n")
        body.append(tt(f"File {path}. Horizon: {js.get('horizon', {}).get('description', '')}. "
                       f"Fit before -> after: {out_names}. {js['initial'].get('note', '')}")
                    + "\n\n")
        rk = [[r["effect"], f"{r['score']:.1f}" if r.get("score") is not None else "",
               f"{r['delta_fit_percent']:+.2f}" if r.get("delta_fit_percent") is not None else "",
               r.get("explanation", "")] for r in js["ranking"][:8]]
        body.append(tt("Ranking of the candidate effects (model as given; BIC change, negative "
                       "is better):") + "\n\n"
                    + table(["effect", "score", "delta fit %", "evidence"], rk,
                            ["auto", "auto", "auto", "1fr"], "7pt"))
        it = [[str(r.get("step", i)), ", ".join(r["added"]) if isinstance(r["added"], list)
               else str(r["added"] or (f"{r['candidate']} (rejected)" if r.get("candidate")
                                       else "(model as given)")),
               ", ".join(f"{n} {v:.2f} %" for n, v in r["fit_percent"].items() if v is not None)]
              for i, r in enumerate(js["iterations"])]
        body.append("\n" + tt("The error falling step by step:") + "\n\n"
                    + table(["step", "added", "fit"], it, ["auto", "auto", "1fr"], "8pt"))
        v = js["verdict"]
        body.append(f"\n*Verdict:* {tt(v['reason'])}\n\n")
        missing = ", ".join(v.get("missing") or []) or "none"
        caps = {
            "compare": (0.85, f"Measured and simulated outputs of {Path(path).name} with the "
                        "model as given and with the final model, and the residuals below "
                        "each output. Read: the final model's fit ("
                        + ", ".join(f"{n} {ff[n]:.1f} %" for n in ff if ff[n] is not None)
                        + ") against the model as given ("
                        + ", ".join(f"{n} {fi[n]:.1f} %" for n in fi if fi[n] is not None)
                        + "); a residual that keeps a shape is an effect the model lacks."),
            "residuals_initial": (0.85, "Residual tests of the model as given: autocorrelation "
                                  "and cross-correlation with the input (grey: the 99 % band "
                                  "of white noise) and the residuals binned over alpha_dot. "
                                  "Read: correlation outside the band means the model misses "
                                  "a dynamic effect; a step at alpha_dot = 0 points to dry "
                                  "friction."),
            "residuals_final": (0.85, "The same residual tests for the final model. Read: "
                                "what is left outside the grey band is what the final model "
                                "still misses."),
            "ranking": (0.7, "Candidate physical effects ranked by the change of the "
                        "information criterion when each is added to the model as given "
                        "(red: significant, below -10). Read: the longest red bar is the "
                        f"effect the data ask for first; missing effects found: {missing}."),
            "history": (0.7, "The fit at each step of the loop that adds the effects one at a "
                        "time and refits. Read: how much each added effect lowers the error; "
                        "the loop stops when no candidate improves the held-out error."),
        }
        for key, figure in plots.items():
            width, cap = caps.get(key, (0.85, f"Diagnosis figure {key.replace('_', ' ')}."))
            rel = ctx.figure(figure, f"data{k}/{key}", width)
            rel = f"data{k}/{rel}"
            names.append(rel)
            body.append(fig(rel, width, cap))
        body.append("Final parameter file:\n```toml\n" + res.params_final.to_toml(comments=False)
                    + "\n```\n")
        numbers[f"data{k + 1}_fit_initial"] = fi
        numbers[f"data{k + 1}_fit_final"] = ff
        numbers[f"data{k + 1}_missing"] = v.get("missing")
        numbers[f"data{k + 1}_file"] = Path(path).name
        numbers[f"data{k + 1}_verdict"] = v.get("reason", "")
        ctx.results["truth"] = res.params_final      # the found model: the robustness truth
        fits = ", ".join(f"{n} {fi[n]:.1f} % -> {ff[n]:.1f} %" for n in fi
                         if fi[n] is not None and ff.get(n) is not None)
        verdicts.append(f"{Path(path).name}: missing effect(s) found and added: {missing}; "
                        f"fit {fits}"
                        + ("; something the effect library does not name remains"
                           if v.get("unexplained") else "") + ".")
    return Section("Model versus measurements", "".join(body), numbers, figures=names,
                   verdict=" ".join(verdicts))


def _truth_pair(ctx: Context):
    """(nominal, truth) when a truth model differs from the nominal one, else None.

    The truth is the model found from ``--data``; without data, a set with effects beyond
    the joint torques (dead time, lag, limits, sensors) is the truth and the same set
    without those effects the nominal plant.
    """
    if "truth" in ctx.results:
        t = ctx.results["truth"]
        return (ctx.params, t) if t.digest() != ctx.params.digest() else None
    extra = [n for n in ctx.params.effects
             if ctx.params.library.get(n).entry != "joint_torque"]
    if not extra:
        return None
    nom = ctx.params
    for n in extra:
        nom = nom.without_effect(n)
    return nom, ctx.params


def stage_robustness(ctx: Context) -> Section:
    """The design on the truth plant against the nominal one, and the margins."""
    nom, tru = _truth_pair(ctx)
    sm = robustness(nom, tru, seed=ctx.seed, progress=ctx.bars).summary
    fname = ctx.figure(plot_delay_margins(sm), "delay_margins", 0.8)
    rows = [[k, RunStatus.OK if v.success else v.status,
             "-" if v.handover_time_s is None else fmt(v.handover_time_s),
             fmt(v.max_abs_x)] for k, v in sm.swingup.items()]
    rows += [[f"{k}, tracking {m}", v.status, "", fmt(1e3 * v.max_tracking_error)]
             for k, by in sm.tracking.items() for m, v in by.items()]
    mrows = [[k, m, "-" if v.tolerated is None else
              ("> " if v.bounded else "") + f"{fmt(v.tolerated)} {v.unit or ''}",
              "" if v.truth_value is None else
              f"{fmt(v.truth_value)} ({'inside' if v.truth_inside else 'outside'})"]
             for k, by in sm.margins.items() for m, v in by.items()]
    eff = ", ".join(f"{n} ({', '.join(f'{k} = {fmt(x)}' for k, x in vals.items())})"
                    for n, vals in sm.truth_effects.items())
    body = (tt(f"The controller and observer are designed from the nominal model; the "
               f"simulated rig is the truth plant with the effects {eff}. Reproduce with")
            + " `workbench robustness --params NOMINAL --truth TRUTH`.\n\n"
            + table(["plant / run", "status", "hand-over [s]", "max |x| [m] / max |e| [mm]"],
                    rows, None, "8pt")
            + "\n" + tt("Margins, one quantity at a time on the nominal plant (bisection in "
                         "simulation: no divergence and the max tracking error at most "
                         "doubled):") + "\n\n"
            + table(["quantity", "compensation", "tolerated", "truth"], mrows, None, "8pt")
            + "".join(f"\n{tt(a)}\n" for a in sm.agreement)
            + fig(fname, 0.8, "Delay margin over the frozen angle: the dead time the "
                  "linearised loop tolerates (state feedback, and observer-based per "
                  "compensation; log scale) and, dashed, the margin found by bisection in the "
                  "nonlinear 12-s tracking simulation. Read: the simulated margin should lie "
                  "near the smallest linearised one; a dead time of the truth plant beyond it "
                  "destabilises the loop."))
    dm = sm.delay_margin_s.simulated
    tr = sm.swingup["truth"]
    track = "; ".join(f"tracking {m} {v.status}" + (f" (max |e| {1e3 * v.max_tracking_error:.2f} mm)"
                                                    if v.max_tracking_error is not None else "")
                      for m, v in sm.tracking.get("truth", {}).items())
    return Section("Robustness to the truth model", body,
                   {"delay_margin_simulated_s": dm,
                    "truth_swingup_success": tr.success},
                   figures=[fname],
                   verdict=f"On the truth plant ({eff}) the swing-up "
                           + ("succeeds" if tr.success else f"FAILS ({tr.status})")
                           + (f"; {track}" if track else "")
                           + "; simulated delay margins " + ", ".join(
                               f"{m} {1e3 * v:.2f} ms" for m, v in dm.items() if v is not None)
                           + ".")


def stage_reproduction(ctx: Context, argv_hint: str) -> Section:
    prm = ctx.params.path or "(built-in defaults)"
    pa = f" --params {ctx.params.path}" if ctx.params.path else ""
    sweep_dims = ctx.results.get("sweep_dims")
    cmds = [
        argv_hint,
        f"workbench params{pa}",
        f"workbench audit{pa} --seed {ctx.seed} --json audit.json",
        f"workbench verify{pa} --json verify.json --plots verify/",
        f"workbench certify{pa} --system both --maximize --out certificates/",
        f"workbench reproduce{pa} --seed {ctx.seed} --out reproduce/",
        f"workbench sweep{pa} --seed {ctx.seed} --seeds 1"
        + (f" --dims {','.join(sweep_dims)}" if sweep_dims else ""),
        *[f"workbench diagnose {d}{pa} --auto" + (f" --columns {ctx.columns_text}" if
          ctx.columns_text else "") for d in ctx.data],
        "python benchmarks/bench_gains.py",
    ]
    body = (f"Parameter file: {tt(prm)}. Every figure and number in this report was computed by "
            "the run that wrote it. To regenerate them:\n\n"
            + "".join(f"```sh\n{c.strip()}\n```\n" for c in cmds))
    return Section("Reproduction", body)


DEFAULT_STAGES: list[tuple[str, Callable[[Context], Section]]] = [
    ("parameters", stage_parameters),
    ("model", stage_model),
    ("audit", stage_audit),
    ("verify", stage_verify),
    ("certificates", stage_certificates),
    ("simulation", stage_simulation),
    ("sweep", stage_sweep),
]


def _verdicts(sections: list[Section], numbers: dict[str, Any]) -> list[list[str]]:
    """The title page's table: one row per stage (title, status, verdict in words)."""
    rows = []
    for s in sections:
        if s.title == "Reproduction":
            continue
        if s.status == StageStatus.FAILED:
            rows.append([s.title, "FAILED", s.numbers.get("error", "") or s.verdict])
        else:
            rows.append([s.title, "ok", s.verdict])
    return rows


def _title_page(ctx: Context, sections: list[Section], numbers: dict[str, Any]) -> str:
    prm = ctx.params
    failed = [s for s in sections if s.status == StageStatus.FAILED]
    verdict = _verdicts(sections, numbers)
    head = ""
    if failed:
        head = ("*" + tt("FAILED STAGES: " + "; ".join(
            f"{s.title} ({s.numbers.get('error', '')})" for s in failed) + ".") + "*\n\n")
    rows = [["rig", prm.path or "built-in default parameter set"],
            ["parameter set sha256", prm.digest()[:32]],
            ["workbench version", __version__], ["git commit", git_commit()],
            ["date", numbers["date"]], ["seed", str(ctx.seed)]]
    return ("#align(center)[#text(size: 18pt, weight: \"bold\")[Design review: inverted pendulum "
            "on a velocity-controlled carriage]\n\n#text(size: 11pt)[Extended linearisation, "
            "state and disturbance observer, GP-based disturbance compensation (Aschemann & "
            "Tarín)]]\n#v(1em)\n"
            + table(["item", "value"], rows, ["auto", "1fr"], "9pt")
            + "#v(1em)\n*Verdict of every stage.* " + tt(
                "Reductions of the maximum tracking error are GP against observer, positive "
                "when the GP is better, throughout this report.") + "\n\n" + head
            + table(["stage", "status", "verdict"], verdict, ["auto", "auto", "1fr"], "8pt")
            + "\n#pagebreak()\n")


def build_report(params: Parameters | None = None, out: str | Path = "reports/design-review.pdf",
                 data: list[str] | None = None, seed: int = 1,
                 stages: list[tuple[str, Callable[[Context], Section]]] | None = None,
                 progress: Callable[[str], None] | None = None,
                 argv_hint: str = "workbench report", columns: str | None = None,
                 bars: bool = False) -> ReportResult:
    """Run the stages and write the PDF atomically.

    Parameters
    ----------
    params : Parameters, optional
        Rig to review (default set when omitted).
    out : path
        PDF to write (its folder is created).
    data : list of str, optional
        Measurement files for the model-versus-measurement pages.
    seed : int
        Seed of every random step (reported on the title page).
    stages : list of (name, callable), optional
        Stage functions; default :data:`DEFAULT_STAGES`.
    progress : callable, optional
        Called with a short message as each stage starts, and within the long stages as
        each step starts (``"simulation: ablation seed 3 of 10"``).
    bars : bool
        Also show the progress bars of the sweep, the diagnosis and the robustness
        margins (tqdm, on stderr).
    argv_hint : str
        The command line that reproduces the report (printed in its last section).
    columns : str, optional
        Column map of the ``data`` files (as ``workbench diagnose --columns``).

    Returns
    -------
    ReportResult

    Raises
    ------
    OptionError
        ``out`` does not end in ``.pdf``.
    WorkbenchError
        Typst failed to compile the document.
    """
    out = Path(out)
    if out.suffix.lower() != ".pdf":
        raise OptionError(f"report output {str(out)!r} must end in .pdf")
    prm = Parameters.default() if params is None else params
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="wb-report-") as tmp:
        build = Path(tmp)
        ctx = Context(prm, build, seed, list(data or []), progress, columns, bars)
        chosen = list(stages if stages is not None else DEFAULT_STAGES)
        if ctx.data and stages is None:
            chosen.append(("data", stage_data))
        if stages is None:
            chosen.append(("robustness", stage_robustness))   # skipped without a truth
        sections: list[Section] = []
        for name, fn in chosen:
            if fn is stage_robustness and _truth_pair(ctx) is None:
                continue
            ctx.progress(name)
            ts, cs = time.perf_counter(), cpu_time()
            try:
                sec = fn(ctx)
            except WorkbenchError as exc:
                sec = Section(name.capitalize(), f"*This stage failed:* {tt(str(exc))}\n",
                              {"error": str(exc)}, status=StageStatus.FAILED)
            sec.seconds = time.perf_counter() - ts
            sec.cpu_seconds = cpu_time() - cs
            sections.append(sec)
        sections.append(stage_reproduction(ctx, argv_hint))
        numbers: dict[str, Any] = {}
        for s in sections:
            numbers.update({k: v for k, v in s.numbers.items() if k != "error"})
        numbers["date"] = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        numbers["seed"] = seed
        src = ["#set page(paper: \"a4\", margin: (x: 1.8cm, y: 2cm), numbering: \"1\")\n"
               "#set text(size: 10pt)\n#set heading(numbering: \"1.\")\n"
               "#set par(justify: true)\n"
               "#show figure: set block(breakable: false)\n",
               _title_page(ctx, sections, numbers),
               "#outline(depth: 1)\n#pagebreak()\n"]
        for s in sections:
            # the floating figures of a section are placed before the next one begins
            src.append(f"#place.flush()\n= {tt(s.title)}\n{s.body}\n")
        source = "".join(src)
        (build / "report.typ").write_text(source)
        ctx.progress("typesetting")
        pdf = _compile(build / "report.typ", build)
    atomic_write_bytes(out, pdf)
    pages = count_pages(pdf)
    return ReportResult(pdf=out, sections=sections, pages=pages, title_numbers=numbers,
                        typst_source=source, runtime_s=time.perf_counter() - t0)


def _compile(path: Path, root: Path) -> bytes:
    import typst

    try:
        return typst.compile(str(path), root=str(root))
    except Exception as exc:  # typst raises its own error types
        raise WorkbenchError(f"Typst could not typeset the report: {exc}") from None


def cpu_time() -> float:
    """Processor time of this process and its waited-for children (user + system) [s]."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def count_pages(pdf: bytes) -> int:
    """Number of pages of a PDF (counts the /Type /Page objects, not /Pages or /PageLabel)."""

    return len(re.findall(rb"/Type\s*/Page(?![A-Za-z])", pdf))


__all__ = ["Context", "ReportResult", "Section", "build_report", "DEFAULT_STAGES"]


