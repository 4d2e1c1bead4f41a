"""The plotting convention: plot_x(result, ax=None) returns the figure it drew in, draws into
the axes it is given, chooses no backend and writes no file."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib
import matplotlib.pyplot as plt
import pytest

from workbench.errors import InputTypeError, OptionError
from workbench.files import save_figure, save_figures
from workbench.ident.plots import plot_ranking
from workbench.plotting import axes_for
from workbench.verify.plots import plot_conditioning, plot_pole_deviation, plot_verification
from workbench.verify.pointwise import default_grid, verify


@pytest.fixture(scope="module")
def verify_result():
    return verify(None, default_grid(41))


def _ranking():
    c = [SimpleNamespace(effect="joint_coulomb", score=-120.0, significant=True),
         SimpleNamespace(effect="input_delay", score=3.0, significant=False)]
    return SimpleNamespace(candidates=c)


def test_axes_for_new_and_given():
    fig, ax = axes_for(None, 2, 1)
    assert ax.shape == (2,)
    fig2, ax2 = axes_for(ax, 2, 1)
    assert fig2 is fig and list(ax2) == list(ax)
    with pytest.raises(OptionError, match="ax holds 2 axes; this plot needs 4"):
        axes_for(ax, 2, 2)
    with pytest.raises(InputTypeError, match="'sweep.png' .* is not a matplotlib Axes.*save_figure"):
        axes_for("sweep.png")                     # the old plot_x(result, path) call
    assert axes_for(ax[0])[1] is ax[0]
    plt.close(fig)


def test_plot_draws_into_the_given_axes(verify_result, tmp_path):
    fig, (a, b, c) = plt.subplots(1, 3)
    assert plot_pole_deviation(verify_result, ax=a) is fig
    assert plot_conditioning(verify_result, ax=b) is fig
    assert plot_ranking(_ranking(), ax=c) is fig
    assert all(x.has_data() for x in (a, b, c))
    assert list(tmp_path.iterdir()) == []                   # plotting wrote nothing
    assert save_figure(fig, tmp_path / "three.png").read_bytes()[:4] == b"\x89PNG"
    assert not plt.fignum_exists(fig.number)                 # saving closed it


def test_plots_choose_no_backend(verify_result, tmp_path):
    before = matplotlib.get_backend()
    figs = plot_verification(verify_result)
    assert matplotlib.get_backend() == before
    paths = save_figures(figs, tmp_path, suffix=".svg")
    assert sorted(p.name for p in paths.values()) == ["controllability.svg", "pole_deviation.svg"]


def _delay_summary():
    from workbench.robust.results import LinearMargins, MarginsCompared, RobustnessSummary

    tab = LinearMargins(alpha=[0.0, 0.3], value=[0.0128, 0.0125], min=0.0125)
    sf = LinearMargins(alpha=[0.0, 0.3], value=[0.05, 0.049], min=0.049)
    dm = MarginsCompared({"none": 0.0138}, sf, {"none": tab})
    return RobustnessSummary(
        nominal_digest="", truth_digest="", truth_differs=False, truth_effects={},
        swingup={}, tracking={}, margins={}, delay_margin_s=dm,
        lag_margin_T2_s=MarginsCompared({"none": None}, sf, {"none": tab}),
        sample_time_s=1e-3, error_factor=2.0, seed=0)


def _montecarlo_result():
    from workbench.robust.montecarlo import MonteCarloResult
    from workbench.robust.results import Distribution, MonteCarloSummary, Rate

    runs = [{"run": i, "max_tracking_error": 1e-3 * (1 + i), "handover_time_s": 2.0 + 0.1 * i}
            for i in range(5)] + [{"run": 5, "max_tracking_error": None, "handover_time_s": None}]
    e = Distribution.of(r["max_tracking_error"] for r in runs)
    sm = MonteCarloSummary(
        runs=6, runs_completed=6, seed=0, mode="observer", seeding="", uncertainty={},
        params_digest="", uncertainty_drawn={}, tracking_success=Rate.of(5, 6),
        max_tracking_error=e, rms_tracking_error=e, worst=[], failed_tasks={}, where="",
        task_retries={}, n_workers=None, chunk=6, runtime_s=1.0, runs_per_s=6.0,
        swingup_success=Rate(successes=5, n=6, rate=5 / 6, ci=[0.36, 0.99], ci_level=0.95),
        handover_time_s=Distribution.of(r["handover_time_s"] for r in runs))
    return MonteCarloResult(summary=sm, runs=runs)


def test_robustness_plots_follow_the_convention(tmp_path):
    from workbench.robust.plots import plot_delay_margins, plot_montecarlo

    before = matplotlib.get_backend()
    fig, (a, b, c) = plt.subplots(1, 3)
    pars = (fig.subplotpars.left, fig.subplotpars.wspace)
    assert plot_delay_margins(_delay_summary(), ax=a) is fig
    assert plot_montecarlo(_montecarlo_result(), ax=[b, c]) is fig
    assert all(x.has_data() for x in (a, b, c))
    assert "5 of 6 tracking runs completed" in b.get_title()
    assert "swing-up success 83.3 %" in c.get_title()
    # the caller's figure keeps its layout (no tight_layout on it)
    assert (fig.subplotpars.left, fig.subplotpars.wspace) == pars
    plt.close(fig)
    one = plot_montecarlo(_montecarlo_result())
    assert len(one.axes) == 2 and plot_delay_margins(_delay_summary()).axes[0].has_data()
    fig2, ax = plt.subplots()
    assert plot_montecarlo(_montecarlo_result(), ax=ax) is fig2     # the error histogram only
    with pytest.raises(OptionError, match="ax holds 3 axes"):
        plot_montecarlo(_montecarlo_result(), ax=[ax, ax, ax])
    assert matplotlib.get_backend() == before
    assert list(tmp_path.iterdir()) == []
    plt.close("all")
