"""What the model error does to the controller: robustness margins and Monte Carlo.

Python API
----------
:func:`robustness` -> :class:`RobustnessResult` (truth against nominal plant, margins by
bisection in simulation and from the linearised loop); :mod:`workbench.robust.linear`
(python-control margins at frozen angles); :func:`plot_delay_margins`.
"""

from workbench.robust.plots import plot_delay_margins
from workbench.robust.robustness import MARGIN_SPECS, RobustnessResult, find_margin, robustness

__all__ = ["MARGIN_SPECS", "RobustnessResult", "find_margin", "plot_delay_margins", "robustness"]
