"""File and text helpers every layer may use: atomic writes, JSON, plain-text tables, figures.

A leaf module: it imports nothing from the workbench but the errors (and the standard
library and numpy), so domain code can write results without importing the command-line layer.

>>> to_jsonable({"x": np.float64(1.5), "bad": float("nan"), "v": np.arange(2)})
{'x': 1.5, 'bad': None, 'v': [0, 1]}
>>> print(format_table([{"name": "s_R", "value": -6.0}], ["name", "value"]))
name  value
----  -----
s_R   -6.0
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import shutil
import signal
import stat
import tempfile
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator

import numpy as np

from workbench.errors import OutputExistsError

if TYPE_CHECKING:      # annotations only
    from matplotlib.figure import Figure


def atomic_write_text(path: str | os.PathLike, text: str, exclusive: bool = False) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file and an atomic rename.

    Parameters
    ----------
    path : str or path-like
        Target file; its folder is created.
    text : str
        Content.
    exclusive : bool
        Never replace an existing file (see :func:`atomic_write_bytes`).
    """
    atomic_write_bytes(path, text.encode("utf-8"), exclusive=exclusive)


def atomic_write_bytes(path: str | os.PathLike, data: bytes, exclusive: bool = False) -> None:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    The file appears whole or not at all. Only a regular file is ever replaced (a FIFO,
    a device, a symbolic link or a folder at ``path`` is refused). Inside a command
    (:func:`outputs`) the file is created exclusively: one that exists is replaced only
    with ``--force`` (or when this run wrote it), so two runs cannot both write it, and
    it is removed again (a replaced file restored) when the command does not finish.

    Parameters
    ----------
    path : str or path-like
        Target file; its folder is created.
    data : bytes
        Content.
    exclusive : bool
        Never replace an existing file, even outside a command or with ``--force``.

    Raises
    ------
    OutputExistsError
        ``path`` is not a regular file, or exists and may not be replaced.
    """
    p = Path(path)
    make_dirs(p.parent)
    with deferred_signals():     # the temporary file is known before a signal can land
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
        _track_temp(tmp)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual file mode
        place_file(tmp, p, exclusive=exclusive)
    finally:
        with deferred_signals():
            if os.path.lexists(tmp):
                os.unlink(tmp)
            _untrack_temp(tmp)


# ----------------------------------------------------------------- one command's outputs
class _Journal:
    """What one command run has written (:func:`outputs`), to undo it when it stops."""

    def __init__(self, force: bool):
        self.force = force
        self.created: list[tuple[Path, tuple[int, int]]] = []   # files this run made
        self.replaced: list[tuple[Path, Path]] = []             # (file, backup of the old)
        self.temps: set[str] = set()                            # temporary files in flight
        self.dirs: list[Path] = []                              # folders this run made
        self.trees: list[Path] = []                             # staging folders

    def made(self, p: Path) -> bool:
        try:
            st = os.lstat(p)
        except OSError:
            return False
        return any(q == p and (st.st_dev, st.st_ino) == ident for q, ident in self.created)


_JOURNAL: _Journal | None = None
_SIGNALS = {"depth": 0, "pending": None}


class Interrupted(BaseException):
    """A signal stopped the command (SIGINT: :class:`KeyboardInterrupt` is raised instead).

    Attributes
    ----------
    signum : int
    """

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def raise_for_signal(signum: int) -> None:
    """Raise what signal ``signum`` means: KeyboardInterrupt for SIGINT, else Interrupted.

    Parameters
    ----------
    signum : int
        The signal number.
    """
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Interrupted(signum)


def signal_deferred(signum: int) -> bool:
    """Called by the command line's signal handler: True when the signal is held back
    (inside :func:`deferred_signals`; it is raised when the block ends).

    Parameters
    ----------
    signum : int
        The signal number.

    Returns
    -------
    bool
    """
    if _SIGNALS["depth"] > 0:
        if _SIGNALS["pending"] is None:
            _SIGNALS["pending"] = signum
        return True
    return False


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold back SIGINT/SIGTERM (as the command line's handler asks) inside the block: the
    bookkeeping of outputs is never cut in half. A signal that arrived is raised at the end."""
    _SIGNALS["depth"] += 1
    try:
        yield
    finally:
        _SIGNALS["depth"] -= 1
        if _SIGNALS["depth"] == 0 and _SIGNALS["pending"] is not None:
            signum, _SIGNALS["pending"] = _SIGNALS["pending"], None
            raise_for_signal(signum)


def _track_temp(tmp: str) -> None:
    if _JOURNAL is not None:
        _JOURNAL.temps.add(tmp)


def _untrack_temp(tmp: str) -> None:
    if _JOURNAL is not None:
        _JOURNAL.temps.discard(tmp)


def make_dirs(folder: str | os.PathLike) -> None:
    """``mkdir -p``; inside a command the folders made are removed again (when empty) if it
    does not finish.

    Parameters
    ----------
    folder : str or path-like
    """
    folder = Path(folder)
    missing = []
    q = folder
    while not q.exists() and q != q.parent:
        missing.append(q)
        q = q.parent
    for d in reversed(missing):
        with deferred_signals():
            try:
                d.mkdir()
            except FileExistsError:
                continue
            if _JOURNAL is not None:
                _JOURNAL.dirs.append(d)


def track_tree(folder: str | os.PathLike) -> None:
    """A staging folder of this command: removed with everything in it when the command
    ends (finished or not).

    Parameters
    ----------
    folder : str or path-like
    """
    if _JOURNAL is not None:
        _JOURNAL.trees.append(Path(folder))


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISLNK, "a symbolic link"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def check_replaceable(path: str | os.PathLike, what: str = "output") -> None:
    """Refuse ``path`` when something other than a regular file is there.

    Parameters
    ----------
    path : str or path-like
    what : str
        What the file is, for the message (``--json``).

    Raises
    ------
    OutputExistsError
        A FIFO, a device, a socket, a symbolic link or a folder is at ``path``.
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(st.st_mode):
        raise OutputExistsError(f"{what} {str(path)!r} is {_kind(st.st_mode)}, not a regular "
                                f"file; refusing to replace it (even with --force)")


def place_file(src: str | os.PathLike, dst: str | os.PathLike, exclusive: bool = False) -> None:
    """Move the finished file ``src`` to ``dst`` by the output rule (see
    :func:`atomic_write_bytes`); ``src`` is gone afterwards.

    Parameters
    ----------
    src : str or path-like
        A finished file in the same file system (a temporary or staged file).
    dst : str or path-like
        Where it goes.
    exclusive : bool
        Never replace an existing ``dst``.

    Raises
    ------
    OutputExistsError
        ``dst`` is not a regular file, or exists and may not be replaced.
    """
    src, dst = Path(src), Path(dst)
    j = _JOURNAL
    with deferred_signals():
        check_replaceable(dst)
        exists = os.path.lexists(dst)
        if exists and (exclusive or (j is not None and not j.force and not j.made(dst))):
            raise OutputExistsError(
                f"output {str(dst)!r} exists (written by another run while this one ran?); "
                f"refusing to overwrite it (use --force to replace it, or choose another name)")
        if not exists and (exclusive or j is not None):
            try:
                os.link(src, dst)          # exclusive: fails if dst appeared meanwhile
            except FileExistsError:
                raise OutputExistsError(
                    f"output {str(dst)!r} was created by another run while this one ran; "
                    f"refusing to overwrite it (use --force, or choose another name)") from None
            except OSError:                # no hard links here: claim the name exclusively
                os.close(os.open(dst, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
                os.replace(src, dst)
            else:
                os.unlink(src)
        elif exists and j is not None and not j.made(dst):
            bak = Path(tempfile.mkstemp(dir=dst.parent, prefix=f".{dst.name}.", suffix=".old")[1])
            os.replace(dst, bak)       # --force: the old file kept until the command ends
            j.replaced.append((dst, bak))
            os.replace(src, dst)
        else:
            os.replace(src, dst)
        if j is not None:
            st = os.lstat(dst)
            j.created = [(q, i) for q, i in j.created if q != dst]
            j.created.append((dst, (st.st_dev, st.st_ino)))


def _undo(j: _Journal) -> list[str]:
    """Remove what ``j`` made, restore what it replaced; the paths that could not be."""
    left = []
    for tmp in list(j.temps):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    for p, _ in reversed(j.created):
        if j.made(p):
            try:
                os.unlink(p)
            except OSError:
                left.append(str(p))
    for p, bak in reversed(j.replaced):
        try:
            os.replace(bak, p)
        except OSError:
            left.append(str(p))
    for t in j.trees:
        shutil.rmtree(t, ignore_errors=True)
        if t.exists():
            left.append(str(t))
    for d in reversed(j.dirs):
        with contextlib.suppress(OSError):
            d.rmdir()
    return left


@dataclass
class OutputsOutcome:
    """What :func:`outputs` did at the end of a command.

    Attributes
    ----------
    removed : list of str
        Files the command had written and that were removed (it did not finish).
    restored : list of str
        Files it had replaced (``--force``) and that were put back.
    left : list of str
        Files that could not be removed or restored.
    """

    removed: list[str] = dataclasses.field(default_factory=list)
    restored: list[str] = dataclasses.field(default_factory=list)
    left: list[str] = dataclasses.field(default_factory=list)

    def text(self) -> str:
        """What was undone, as the end of a sentence ("" when nothing was)."""
        if self.left:
            return f"could not remove or restore {len(self.left)} file(s): {self.left[:3]}"
        parts = []
        if self.removed:
            parts.append(f"removed the {len(self.removed)} file(s) it had written "
                         f"({', '.join(Path(f).name for f in self.removed[:3])}"
                         f"{', ...' if len(self.removed) > 3 else ''})")
        if self.restored:
            parts.append(f"restored the {len(self.restored)} file(s) it had replaced")
        return " and ".join(parts)


@contextlib.contextmanager
def outputs(force: bool = False) -> Iterator[OutputsOutcome]:
    """The outputs of one command: kept when the block finishes, undone when it raises.

    Inside the block every file written through this module is created exclusively
    (replaced only with ``force``, or when written earlier in the same block), only
    regular files are replaced, and a replaced file is kept aside until the end. When
    the block raises (an error, Ctrl-C, SIGTERM), the files it wrote are removed, the
    replaced ones restored, its staging folders and the folders it made removed; the
    outcome says what (``removed``, ``left``).

    Parameters
    ----------
    force : bool
        ``--force``: existing regular files may be replaced.
    """
    global _JOURNAL
    outer, j, outcome = _JOURNAL, _Journal(bool(force)), OutputsOutcome()
    _JOURNAL = j
    try:
        yield outcome
    except BaseException:
        with deferred_signals():
            _JOURNAL = outer
            olds = {p for p, _ in j.replaced}
            outcome.restored = sorted(str(p) for p in olds)
            outcome.removed = [str(p) for p, _ in j.created if j.made(p) and p not in olds
                               and not any(p.is_relative_to(t) for t in j.trees)]
            outcome.left = _undo(j)
        raise
    else:
        with deferred_signals():
            _JOURNAL = outer
            for _, bak in j.replaced:
                with contextlib.suppress(OSError):
                    os.unlink(bak)
            for t in j.trees:
                shutil.rmtree(t, ignore_errors=True)
    finally:
        _JOURNAL = outer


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
    make_dirs(stem.parent)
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


__all__ = ["Interrupted", "OutputsOutcome", "atomic_write_bytes", "atomic_write_text",
           "check_replaceable", "deferred_signals", "field_values", "format_table", "make_dirs",
           "outputs", "place_file", "raise_for_signal", "save_figure", "save_figures",
           "signal_deferred", "to_jsonable", "track_tree", "write_json", "write_study"]
