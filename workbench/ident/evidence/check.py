"""A model against one measured run, without any ranking: what ``workbench compare``
prints and writes.

:func:`check_model` fits only the initial state (as MATLAB ``compare``), scores the fit
per output channel (fit percent and NRMSE, :mod:`workbench.ident.evidence.compare`), runs the
residual tests (:mod:`workbench.ident.evidence.residuals`) and says where the model fails: the
time windows where the residual leaves its noise band, the variables the binned
residual depends on, the equation error's jump at alpha_dot = 0 and slope. Nothing is
added or refitted; ``workbench diagnose`` does that.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from workbench.errors import InputTypeError
from workbench.files import format_table
from workbench.ident.evidence.compare import CompareResult, compare
from workbench.ident.data.measurements import Measurement
from workbench.ident.fitting.problem import FitProblem, Horizon
from workbench.ident.evidence.residuals import ResidualAnalysis, residual_analysis
from workbench.model.params import Parameters
from workbench.protocol import ResultProtocol
from workbench.parallel import one_blas_thread

UNIT = {"alpha": "rad", "x": "m"}
#: a binned residual "depends on" a variable when at least this fraction of its bins has
#: a 99 % band of the bin mean that excludes zero (the rule of the diagnose verdict)
BINNED_OFF_FRACTION = 0.3
#: time windows listed per channel
MAX_WINDOWS = 5
#: the part of the run after t0 that the estimated initial state's error dominates: this
#: many time constants of the velocity loop, T1 (x_dot settles as exp(-t / T1))
TRANSIENT_T1 = 5.0


@dataclass
class ModelCheck(ResultProtocol):
    """A model compared with a measured run, its residual tests and where it fails.

    Attributes
    ----------
    measurement : Measurement
    params : Parameters
        The model compared.
    comparison : CompareResult
        The fit per output on :attr:`CompareResult.horizon` (initial state estimated).
    residuals : ResidualAnalysis
        The residual tests.
    problem : FitProblem
    timing_s : float
        Wall time of :func:`check_model` [s].
    """

    measurement: Measurement
    params: Parameters
    comparison: CompareResult
    residuals: ResidualAnalysis
    problem: FitProblem = field(repr=False)
    timing_s: float = 0.0

    @property
    def channels(self) -> list[str]:
        """The compared (excited) outputs."""
        return list(self.residuals.channels)

    @property
    def transient_s(self) -> float:
        """Length of the initial-state transient [s]: :data:`TRANSIENT_T1` times T1 (no
        transient on a k-step-prediction horizon, whose windows restart throughout)."""
        if self.comparison.horizon.kind == "prediction":
            return 0.0
        return TRANSIENT_T1 * float(self.params.plant["T1"])

    def fit_table(self) -> str:
        """Per output: fit percent, NRMSE, residual RMS, noise level and their ratio."""
        rows = []
        c, ra = self.comparison, self.residuals
        for nm in c.output_names:
            if nm not in c.fit_percent:
                rows.append({"output": nm, "fit %": "not excited: not compared"})
                continue
            sm = ra.summary[nm]
            rows.append({"output": nm, "fit %": f"{c.fit_percent[nm]:.2f}",
                         "NRMSE": f"{c.nrmse[nm]:.4g}",
                         "residual RMS": f"{sm['rms']:.3g} {UNIT[nm]}",
                         "noise level": f"{sm['noise_std']:.3g} {UNIT[nm]}",
                         "RMS / noise": f"{sm['rms'] / max(sm['noise_std'], 1e-300):.3g}"})
        return format_table(rows, ["output", "fit %", "NRMSE", "residual RMS", "noise level",
                                   "RMS / noise"])

    def residual_table(self) -> str:
        """Per output: the whiteness test, the residual-input cross-correlation test and
        the time outside the noise band (99 % bands, as MATLAB ``resid``)."""
        rows = []
        ra = self.residuals
        for nm in self.channels:
            sm = ra.summary[nm]
            row = {"output": nm,
                   "autocorr lags outside": f"{100 * sm['autocorr_outside_fraction']:.0f} %",
                   "white": "yes" if sm["white"] else "no",
                   "outside noise band": f"{100 * sm['time_outside_noise_band_fraction']:.0f} "
                                         f"% of the time"}
            if "xcorr_peak" in sm:
                row["input xcorr peak"] = (
                    f"{sm['xcorr_peak']:+.3f} at lag {sm['xcorr_peak_lag']} "
                    f"({1e3 * sm['xcorr_peak_lag_s']:.0f} ms)"
                    + ("" if sm["xcorr_significant"] else ", inside the band"))
            else:
                row["input xcorr peak"] = "input not excited"
            rows.append(row)
        return (format_table(rows, ["output", "autocorr lags outside", "white",
                                    "input xcorr peak", "outside noise band"])
                + f"\n99 % band +-{ra.bound99:.3g} (2.58/sqrt(N)); lags 1..{ra.lags[-1]} "
                  f"samples; a residual is white when at most 5 % of its lags are outside")

    def failures(self) -> list[str]:
        """Where the model fails, in sentences: per output its RMS against the noise,
        the first windows outside the noise band, the variables its binned residual
        depends on; then the equation error's jump and slope."""
        ra = self.residuals
        out = []
        for nm in self.channels:
            sm = ra.summary[nm]
            ratio = sm["rms"] / max(sm["noise_std"], 1e-300)
            wins = ra.windows.get(nm, [])
            line = (f"{nm}: residual RMS {ratio:.3g} x its noise level; outside the noise "
                    f"band {100 * sm['time_outside_noise_band_fraction']:.0f} % of the run")
            if len(wins) == 1:
                line += f", over {wins[0][0]:.2f}..{wins[0][1]:.2f} s"
            elif wins:
                shown = wins[:MAX_WINDOWS]
                line += (f", in {len(wins)} windows"
                         + (f" (the first {len(shown)})" if len(wins) > len(shown) else "")
                         + ": " + ", ".join(f"{a:.2f}..{b:.2f} s" for a, b, *_ in shown))
            out.append(line)
            dep = []
            for var, per in ra.binned.items():
                b = per.get(nm) if isinstance(per, dict) else None
                if not b or not b.get("mean"):
                    continue
                off = float(np.mean([(lo > 0) or (hi < 0) for lo, hi in zip(b["lo"], b["hi"])]))
                if off >= BINNED_OFF_FRACTION:
                    dep.append((off, var))
            if dep:
                out.append(f"{nm}: the binned residual depends on " + ", ".join(
                    f"{v} ({100 * f:.0f} % of the bins off zero)"
                    for f, v in sorted(dep, reverse=True)))
            else:
                out.append(f"{nm}: the binned residual depends on none of "
                           f"{', '.join(ra.binned)} (fewer than "
                           f"{100 * BINNED_OFF_FRACTION:.0f} % of the bins off zero)")
        eq = ra.equation_error
        out.append(f"equation error (residual angular acceleration): jump "
                   f"{eq['jump']:.3g} rad/s^2 across alpha_dot = 0 (dry friction's "
                   f"signature), slope {eq['slope']:.3g} 1/s against alpha_dot (viscous "
                   f"friction's)")
        return out

    def initial_state(self) -> str:
        """The initial state the comparison used, in words."""
        c = self.comparison
        if c.horizon.kind == "prediction":
            return "each prediction window starts from its own estimated state"
        names = self.problem.model.state_names[:4]
        fitted = set(c.fit.names) if c.fit is not None else set()
        return ", ".join(f"{s} = {float(v):.6g}" + ("" if f"x0.{s}" in fitted else " (fixed)")
                         for s, v in zip(names, c.x0[:4])) + " (estimated)"

    def series(self) -> dict[str, np.ndarray]:
        """The measured, model and residual series: ``t``, ``u``, then per output
        ``<y>`` (measured), ``<y>_model`` (the model on the horizon compared) and
        ``<y>_residual`` (measured minus model) [s, m/s, rad, m]."""
        m, c = self.measurement, self.comparison
        out = {"t": m.time, "u": m.u}
        for i, nm in enumerate(c.output_names):
            out[nm] = c.outputs[:, i]
            out[f"{nm}_model"] = c.predicted[:, i]
            out[f"{nm}_residual"] = c.residuals[:, i]
        return out

    def text(self) -> str:
        """What ``workbench compare`` prints: the run, the model and the horizon, the
        initial state, the fit per output, the residual tests and where the model fails."""
        m, c = self.measurement, self.comparison
        s = m.summary()
        lines = [f"Measurement {s['source']}: {s['samples']} samples, dt {s['dt']:.6g} s, "
                 f"t = {s['t_start']:.6g}..{s['t_end']:.6g} s"]
        lines += [f"  note: {n}" for n in s["notes"] + c.notes]
        lines += [f"Model: effects {list(self.params.effects) or 'none'} "
                  f"({self.params.path or 'built-in set'})",
                  f"Horizon: {c.horizon.describe(m.dt)}"
                  + (f"; {c.horizon.reason}" if c.horizon.reason else ""),
                  f"Initial state: {self.initial_state()}",
                  "\nFit (MATLAB compare: fit = 100 (1 - ||y - yhat|| / ||y - mean(y)||) %; "
                  "NRMSE = ||y - yhat|| / ||y - mean(y)||, 0 is perfect):",
                  self.fit_table(),
                  "\nResidual tests:",
                  self.residual_table(),
                  "\nWhere the model fails:"]
        lines += [f"  {line}" for line in self.failures()]
        return "\n".join(lines)

    def plot(self, ax=None):
        """Measured against the model and the residuals, the initial-state transient
        shaded (the ``compare`` figure of :func:`workbench.ident.plots.plot_check`).

        Parameters
        ----------
        ax : array of 2 x (compared outputs) matplotlib Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from workbench.ident.plots import plot_compare

        m, c = self.measurement, self.comparison
        return plot_compare(m.time, m.outputs, {"model": (c.predicted, c.fit_percent)},
                            output_names=c.output_names,
                            title=f"{m.source}: {c.horizon.describe(m.dt)}", ax=ax,
                            transient_s=self.transient_s)

    def to_dict(self) -> dict:
        """The numbers printed, as plain types (the JSON of ``workbench compare``)."""
        c = self.comparison
        return {"measurement": self.measurement.summary(),
                "model": {"effects": list(self.params.effects), "path": self.params.path,
                          "digest": self.params.digest()},
                "comparison": c.summary(self.measurement.dt),
                "residuals": self.residuals.to_dict(),
                "failures": self.failures(),
                "timing_s": self.timing_s}


@one_blas_thread
def check_model(meas: Measurement, params: Parameters,
                horizon: Horizon | str | int | None = None) -> ModelCheck:
    """Compare ``params`` with ``meas``, run the residual tests and locate the misfit.

    Parameters
    ----------
    meas : Measurement
    params : Parameters
        The model (nominal values and ``[effects.*]``), taken as it is: only the initial
        state is estimated.
    horizon : None, "auto", "simulation", "prediction" or int k
        As :func:`~workbench.ident.evidence.compare.compare` (default: simulation unless the
        model's simulation of the run diverges).

    Returns
    -------
    ModelCheck

    Raises
    ------
    InputTypeError
        ``meas`` is not a Measurement or ``params`` not a Parameters.
    """
    t0 = time.perf_counter()
    if not isinstance(meas, Measurement):
        raise InputTypeError(f"meas = {type(meas).__name__}; expected a Measurement "
                             f"(workbench.ident.load_measurement or from_arrays)")
    if not isinstance(params, Parameters):
        raise InputTypeError(f"params = {type(params).__name__}; expected a Parameters")
    prob = FitProblem(meas, params, horizon=horizon)
    cmp = compare(meas, problem=prob)
    ra = residual_analysis(meas, problem=prob, fit=cmp.fit)
    return ModelCheck(measurement=meas, params=params, comparison=cmp, residuals=ra,
                      problem=prob, timing_s=time.perf_counter() - t0)


__all__ = ["BINNED_OFF_FRACTION", "MAX_WINDOWS", "ModelCheck", "TRANSIENT_T1", "check_model"]
