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
