"""The result protocol: every result type has ``to_dict()``, ``text()`` and ``plot(ax=None)``.

A result type is a dataclass named in the ``__all__`` of a workbench module whose name
ends with one of :data:`RESULT_SUFFIXES`, or that has a ``to_dict()`` (a part of a result
with its own JSON form); ``tests/test_result_protocol.py`` finds them by that rule and
checks the three methods. :class:`ResultProtocol` gives the two that can
be said in general:

* ``text()``: the plain-text account a command prints; by default the entries of
  ``to_dict()``, one ``name: value`` line each (nested entries indented, long number
  lists shortened to their length and range);
* ``plot(ax=None)``: the figure of the result; by default a table of the scalar entries
  of ``to_dict()`` (a result with a natural figure draws it instead, from its package's
  ``plots`` module). It returns the figure and never chooses a backend or writes a file
  (:mod:`workbench.plotting`).

``to_dict()`` is each type's own: plain types, what its JSON file holds.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.files import to_jsonable
from workbench.plotting import axes_for

if TYPE_CHECKING:      # annotations only
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["RESULT_SUFFIXES", "ResultProtocol", "dict_text", "scalar_entries"]

#: The name endings of a result type (the dataclasses the public API returns).
RESULT_SUFFIXES = ("Result", "Summary", "Certificate", "Claim", "Map", "Check", "Analysis",
                   "Response")

#: Lists longer than this print as their length and range.
_SHORT_LIST = 8
#: Rows of the default summary figure.
_MAX_ROWS = 40


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, (bool, int, float, str, np.generic))


def _value(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else str(v)
    return str(v)


def dict_text(d: dict[str, Any], indent: int = 0) -> str:
    """``d`` as indented ``name: value`` lines.

    Parameters
    ----------
    d : dict
        Plain types (what ``to_dict()`` returns).
    indent : int
        Spaces before each line of the top level.

    Returns
    -------
    str
        One line per scalar entry; a nested dict under its name, indented by two; a list
        of more than 8 numbers as its length and range.

    Examples
    --------
    >>> print(dict_text({"ok": True, "fit": {"alpha": 98.25}, "x": list(range(20))}))
    ok: True
    fit:
      alpha: 98.25
    x: 20 values in [0, 19]
    """
    pad = " " * indent
    lines = []
    for k, v in to_jsonable(dict(d)).items():
        if isinstance(v, dict):
            lines.append(f"{pad}{k}:" + ("" if v else " {}"))
            if v:
                lines.append(dict_text(v, indent + 2))
        elif isinstance(v, list) and len(v) > _SHORT_LIST:
            nums = [x for x in np.asarray(v, dtype=object).reshape(-1)
                    if isinstance(x, (int, float)) and not isinstance(x, bool)]
            if nums and len(nums) == np.asarray(v, dtype=object).size:
                lines.append(f"{pad}{k}: {len(v)} values in [{_value(min(nums))}, "
                             f"{_value(max(nums))}]")
            else:
                lines.append(f"{pad}{k}: {len(v)} entries")
        elif isinstance(v, list):
            lines.append(f"{pad}{k}: [" + ", ".join(
                _value(x) if _scalar(x) else "..." for x in v) + "]")
        else:
            lines.append(f"{pad}{k}: {_value(v)}")
    return "\n".join(lines)


def scalar_entries(d: dict[str, Any], prefix: str = "") -> list[tuple[str, str]]:
    """The scalar entries of ``d`` and its nested dicts, as (dotted name, value text).

    Parameters
    ----------
    d : dict
    prefix : str
        Put before every name (with a dot).

    Returns
    -------
    list of (str, str)

    Examples
    --------
    >>> scalar_entries({"ok": True, "fit": {"alpha": 98.25}, "x": [1, 2]})
    [('ok', 'True'), ('fit.alpha', '98.25')]
    """
    out = []
    for k, v in to_jsonable(dict(d)).items():
        name = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out += scalar_entries(v, name)
        elif _scalar(v):
            out.append((name, _value(v)))
    return out


class ResultProtocol:
    """Mixin of the result protocol: ``text()`` and ``plot()`` from ``to_dict()``.

    A result type defines ``to_dict()`` and, where it has better words or a natural
    figure, its own ``text()`` and ``plot()``.
    """

    def text(self) -> str:
        """The result in plain text (the entries of :meth:`to_dict`)."""
        return dict_text(self.to_dict())

    def plot(self, ax: Axes | None = None) -> Figure:
        """A table of the scalar entries of :meth:`to_dict` (the first 40).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        rows = scalar_entries(self.to_dict())
        shown = rows[:_MAX_ROWS]
        fig, ax = axes_for(ax, 1, 1, figsize=(7.0, 0.8 + 0.24 * max(len(shown), 1)))
        ax.axis("off")
        if shown:
            table = ax.table(cellText=[[n, v[:60]] for n, v in shown],
                             colLabels=["entry", "value"], loc="upper center",
                             cellLoc="left", colLoc="left")
            table.auto_set_font_size(False)
            table.set_fontsize(8)
        more = f" (first {_MAX_ROWS} of {len(rows)} entries)" if len(rows) > len(shown) else ""
        ax.set_title(f"{type(self).__name__}{more}", fontsize=10)
        return fig
