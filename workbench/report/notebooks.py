"""Execute the notebooks in ``notebooks/`` and render them with outputs to HTML."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from workbench.errors import OptionError
from workbench.files import atomic_write_text

if TYPE_CHECKING:      # annotations only
    from nbformat import NotebookNode

# the kernel draws inline whatever backend the calling process uses (the CLI and the
# tests use Agg): a notebook's figures must end up in its outputs
INLINE_BACKEND = "module://matplotlib_inline.backend_inline"


def execute_notebook(path: str | Path, timeout: int = 900) -> NotebookNode:
    """Execute one jupytext percent script in a fresh kernel, figures drawn inline.

    Parameters
    ----------
    path : str or Path
        The ``*.py`` notebook; it runs with its own folder as working directory.
    timeout : int
        Seconds per cell.

    Returns
    -------
    nbformat.NotebookNode
        The notebook with its outputs.

    Raises
    ------
    nbclient.exceptions.CellExecutionError
        A cell raised (the traceback is in the message).
    """
    import jupytext
    from nbclient import NotebookClient

    p = Path(path)
    nb = jupytext.read(p)
    env = dict(os.environ, MPLBACKEND=INLINE_BACKEND)
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(p.parent.resolve())}}).execute(env=env)
    return nb


def count_images(nb: NotebookNode) -> int:
    """Number of image outputs (PNG, SVG or JPEG) in an executed notebook.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        From :func:`execute_notebook`.

    Returns
    -------
    int
    """
    kinds = ("image/png", "image/svg+xml", "image/jpeg")
    return sum(any(k in o.get("data", {}) for k in kinds)
               for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))


def render_notebooks(src: str | Path = "notebooks", out: str | Path = "reports/notebooks",
                     names: list[str] | None = None, timeout: int = 900) -> list[Path]:
    """Execute each jupytext percent script in ``src`` and write ``<name>.html`` to ``out``.

    Parameters
    ----------
    src : path
        Folder of ``*.py`` notebooks (jupytext percent format).
    out : path
        Folder for the HTML files (created).
    names : list of str, optional
        Only these notebooks (file names); default all.
    timeout : int
        Seconds per cell.

    Returns
    -------
    list of pathlib.Path
        The HTML files written.

    Raises
    ------
    OptionError
        ``src`` has no notebooks or a requested one is missing.
    """
    from nbconvert import HTMLExporter

    src, out = Path(src), Path(out)
    paths = sorted(src.glob("*.py")) if names is None else [src / n for n in names]
    if not paths:
        raise OptionError(f"no notebooks (*.py, jupytext percent) in {str(src)!r}")
    for p in paths:
        if not p.is_file():
            raise OptionError(f"notebook {str(p)!r} does not exist")
    written = []
    for p in paths:
        html, _ = HTMLExporter().from_notebook_node(execute_notebook(p, timeout))
        target = out / f"{p.stem}.html"
        atomic_write_text(target, html)
        written.append(target)
    return written


__all__ = ["count_images", "execute_notebook", "render_notebooks"]
