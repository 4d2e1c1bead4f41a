"""The notebooks in notebooks/ (jupytext percent scripts) execute and show their figures."""

from __future__ import annotations

from pathlib import Path

import jupytext
import pytest

from workbench.report.notebooks import count_images, execute_notebook

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
FREE_SWING = NB_DIR.parents[1] / "shared" / "data" / "multiarm-single-freeswing"

# figures each notebook draws (read off its cells): gains, pole deviation, conditioning,
# two Lyapunov plots, swing-up, GP, errors; ranking, history, two residual figures;
# compare, history; compare and residuals, history, before against after
FIGURES = {"design_review.py": 8, "hidden_effect.py": 4, "free_swing.py": 2, "loop.py": 4}


@pytest.mark.parametrize("name", sorted(FIGURES))
def test_notebook_executes_with_its_figures(name):
    if name == "free_swing.py" and not FREE_SWING.is_dir():
        pytest.skip(f"the real free swing is not present at {FREE_SWING}")
    nb = execute_notebook(NB_DIR / name, timeout=600)   # raises on a failing cell
    assert count_images(nb) == FIGURES[name]


def test_a_hidden_figure_is_counted_as_missing(tmp_path):
    # the pattern of finding 1: Agg forced inside the notebook hides the figure
    path = tmp_path / "hidden.py"
    jupytext.write(jupytext.reads(
        "# %%\nimport matplotlib\nmatplotlib.use('Agg')\nimport matplotlib.pyplot as plt\n"
        "plt.plot([0, 1])\nplt.show()\n\n# %%\nplt.figure(); plt.plot([1, 0]);\n",
        fmt="py:percent"), path, fmt="py:percent")
    assert count_images(execute_notebook(path, timeout=120)) == 0
