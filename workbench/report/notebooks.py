"""Execute the notebooks in ``notebooks/`` and render them with outputs to HTML."""

from __future__ import annotations

from pathlib import Path

from workbench.errors import OptionError
from workbench.files import atomic_write_text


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
    import jupytext
    from nbclient import NotebookClient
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
        nb = jupytext.read(p)
        NotebookClient(nb, timeout=timeout, kernel_name="python3",
                       resources={"metadata": {"path": str(p.parent.resolve())}}).execute()
        html, _ = HTMLExporter().from_notebook_node(nb)
        target = out / f"{p.stem}.html"
        atomic_write_text(target, html)
        written.append(target)
    return written
