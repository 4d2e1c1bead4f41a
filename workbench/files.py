"""File and text helpers every layer may use: atomic writes, JSON, plain-text tables, figures.

A leaf module: it imports nothing from the workbench (only the standard library and
numpy), so domain code can write results without importing the command-line layer.

>>> to_jsonable({"x": np.float64(1.5), "bad": float("nan"), "v": np.arange(2)})
{'x': 1.5, 'bad': None, 'v': [0, 1]}
>>> print(format_table([{"name": "s_R", "value": -6.0}], ["name", "value"]))
name  value
----  -----
s_R   -6.0
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import tempfile
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:      # annotations only
    from matplotlib.figure import Figure


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and an atomic rename.

    Parameters
    ----------
    path : str or path-like
        Target file; its folder is created.
    text : str
        Content.
    """
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    Parameters
    ----------
    path : str or path-like
        Target file; its folder is created.
    data : bytes
        Content.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual file mode
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def to_jsonable(obj: Any) -> Any:
    """Convert numpy types, non-finite floats (to None) and containers for JSON.

    Parameters
    ----------
    obj : object
        Nested dicts, lists, tuples, numpy arrays and scalars.

    Returns
    -------
    object
        The same structure with plain Python values.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def field_values(obj: Any) -> dict[str, Any]:
    """The fields of a dataclass instance by name, in declaration order (values not
    copied): the start of a result's ``to_dict()``.

    Parameters
    ----------
    obj : dataclass instance

    Returns
    -------
    dict
    """
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON, atomically.

    Parameters
    ----------
    path : str or Path
        Target file.
    data : object
        Anything :func:`to_jsonable` converts.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    p = Path(path)
    atomic_write_text(p, json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n")
    return p


def write_study(out: str | Path, text: str, data: Any) -> tuple[Path, Path]:
    """Write an analysis's table as ``OUT.md`` and its rows as ``OUT.json``, atomically.

    Parameters
    ----------
    out : str or Path
        The files' common stem (``reports/refit-check``); its folder is made.
    text : str
        The Markdown text (a newline is added if it lacks one).
    data : object
        Anything :func:`to_jsonable` converts.

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        The Markdown and the JSON file.
    """
    stem = Path(out)
    stem.parent.mkdir(parents=True, exist_ok=True)
    md, js = Path(f"{stem}.md"), Path(f"{stem}.json")
    write_json(js, data)
    atomic_write_text(md, text if text.endswith("\n") else text + "\n")
    return md, js


def format_table(rows: list[dict[str, Any]], columns: list[str],
                 widths: dict[str, int] | None = None) -> str:
    """Plain-text table with a header line; long cells are wrapped at ``widths``.

    Parameters
    ----------
    rows : list of dict
        One dict per row, keyed by column name (missing keys print empty).
    columns : list of str
        Column names, in order.
    widths : dict of str to int, optional
        Maximum width of a column (characters); wider cells wrap.

    Returns
    -------
    str
        The table, lines joined by newlines.
    """
    widths = widths or {}
    cells = [[str(r.get(c, "")) for c in columns] for r in rows]
    w = []
    for j, c in enumerate(columns):
        cap = widths.get(c, 10 ** 6)
        w.append(min(cap, max([len(c)] + [len(row[j]) for row in cells])))
    lines = ["  ".join(c.ljust(w[j]) for j, c in enumerate(columns)),
             "  ".join("-" * w[j] for j in range(len(columns)))]
    for row in cells:
        wrapped = [textwrap.wrap(x, w[j]) or [""] for j, x in enumerate(row)]
        for k in range(max(len(x) for x in wrapped)):
            lines.append("  ".join((wrapped[j][k] if k < len(wrapped[j]) else "").ljust(w[j])
                                   for j in range(len(columns))).rstrip())
    return "\n".join(lines)


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 130,
                bbox_inches: str | None = "tight", close: bool = True) -> Path:
    """Write a matplotlib figure atomically; the format follows the suffix (PNG default).

    The saving step the plot functions leave to their callers (CLI, report, scripts).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        From one of the ``plot_*`` functions.
    path : str or path-like
        Target file: ``.png`` for looking, ``.svg``/``.pdf`` (vector) for reports.
    dpi : int
        Resolution of raster formats [dots per inch].
    bbox_inches : str or None
        Passed to ``savefig`` (``"tight"`` trims the margins; None keeps the page size).
    close : bool
        Close the figure afterwards (frees pyplot's reference to it).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    p = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=p.suffix.lstrip(".").lower() or "png", dpi=dpi,
                bbox_inches=bbox_inches)
    atomic_write_bytes(p, buf.getvalue())
    if close:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return p


def save_figures(figures: dict, out_dir: str | os.PathLike, suffix: str = ".png",
                 dpi: int = 130) -> dict[str, Path]:
    """Write a dict of figures (e.g. from ``plot_all``) as ``<out_dir>/<key><suffix>``.

    Parameters
    ----------
    figures : dict of str to matplotlib.figure.Figure
        Figures by file stem.
    out_dir : str or path-like
        Folder (created).
    suffix : str
        ``".png"``, or ``".svg"``/``".pdf"`` for vector figures.
    dpi : int
        Resolution of raster formats [dots per inch].

    Returns
    -------
    dict of str to pathlib.Path
        The files written, by the same keys.
    """
    out = Path(out_dir)
    return {k: save_figure(f, out / f"{k}{suffix}", dpi=dpi) for k, f in figures.items()}


__all__ = ["atomic_write_bytes", "atomic_write_text", "field_values", "format_table",
           "save_figure", "save_figures", "to_jsonable", "write_json", "write_study"]
