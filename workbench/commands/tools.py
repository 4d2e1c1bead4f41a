"""Small helpers shared by the command modules (argument types, output files).

The file helpers live in :mod:`workbench.files`; they are re-exported here so existing
imports keep working.

The output-file rule of every command (README, "Output files"):

* a command never writes over one of its inputs (``--params``, data files, the
  certificate it checks), not even with ``--force``;
* an output never replaces a measurement file (``.csv``, ``.mat``), not even with
  ``--force``;
* an output file that already exists is refused unless ``--force``; this holds for
  files named on the command line (``--json``, ``--write``, ``report --out``) and for
  the fixed-name files a command writes into its ``--out`` folder;
* files into a folder are written to a hidden staging folder next to them and moved
  into place only when the whole command succeeded (an interrupted or failed run
  leaves the folder as it was);
* only regular files are replaced (never a FIFO, a device, a link or a folder), and a
  file is created exclusively: two runs cannot both write it (the second is refused
  unless ``--force``); a command that does not finish (an error, Ctrl-C, SIGTERM) removes
  the files it wrote and restores those it replaced (:func:`workbench.files.outputs`);
* names the command picks itself (certificates, ``model-<k>.toml``) are always new.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

from workbench.files import (
    check_replaceable, deferred_signals, format_table, make_dirs, place_file, to_jsonable,
    track_tree, write_json,
)
from workbench.model.params import Parameters
from workbench.errors import OptionError, OutputExistsError


def add_params_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", metavar="FILE", default=None,
                   help="TOML parameter file (default: the built-in set)")


#: Files that are measurements: never written over.
MEASUREMENT_SUFFIXES = (".csv", ".mat")


def add_force_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true",
                   help="replace output files that exist (inputs are never replaced)")


def input_paths(args: argparse.Namespace) -> list[Path]:
    """The files a command reads (``--params``, ``--truth``, ``data``/``--data``, a checked
    ``file``)."""
    out = []
    for name in ("params", "truth", "data", "file"):
        v = getattr(args, name, None)
        for x in (v if isinstance(v, (list, tuple)) else [v]):
            if x:
                out.append(Path(x))
    return out


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_output_file(path: str | os.PathLike, args: argparse.Namespace,
                      what: str = "output") -> Path:
    """Apply the output-file rule to ``path`` before anything is computed.

    Raises
    ------
    OutputExistsError
        ``path`` is one of the command's inputs or a measurement file, or exists and
        ``--force`` was not given.
    OptionError
        ``path`` is a folder or lies in a folder that is a file.
    """
    p = Path(path)
    for inp in input_paths(args):
        if _same(p, inp):
            raise OutputExistsError(f"{what} {str(p)!r} is an input of this command; refusing to "
                              f"write over it (choose another file name)")
    if p.is_dir():
        raise OptionError(f"{what} {str(p)!r} is a folder; expected a file name")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OptionError(f"{what} {str(p)!r}: {str(parent)!r} is a file, not a folder")
            _probe_writable(parent, p, what)
            break
    check_replaceable(p, what)
    if p.is_file() and p.suffix.lower() in MEASUREMENT_SUFFIXES:
        raise OutputExistsError(f"{what} {str(p)!r} is a measurement file; refusing to write over it "
                          f"(even with --force)")
    if p.exists() and not getattr(args, "force", False):
        raise OutputExistsError(f"{what} {str(p)!r} exists; refusing to overwrite it (use --force "
                          f"to replace it, or choose another name)")
    return p


def check_output_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """An output folder: must not be a file (nor lie in one)."""
    p = Path(path)
    for q in (p, *p.parents):
        if q.exists():
            if not q.is_dir():
                raise OptionError(f"{what} {str(p)!r}: {str(q)!r} is a file, not a folder")
            _probe_writable(q, p, what)
            break
    return p


def _probe_writable(folder: Path, target: Path, what: str) -> None:
    """Fail before the computation when nothing can be written in ``folder``."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".workbench-probe-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise OptionError(f"{what} {str(target)!r}: cannot write in {str(folder)!r} "
                          f"({exc.strerror or exc})") from None


def check_outputs_free(out: str | os.PathLike, names: Iterable[str],
                       args: argparse.Namespace) -> None:
    """Refuse early when fixed-name results ``names`` already exist in ``out``."""
    for name in names:
        check_output_file(Path(out) / name, args, "output")


class Staging:
    """Files for ``out`` are written into ``self.path`` and moved into ``out`` at the end."""

    def __init__(self, out: Path, path: Path):
        self.out, self.path = out, path

    def final(self, p) -> Path:
        """Where the staged file ``p`` ends up."""
        p = Path(p)
        try:
            return self.out / p.relative_to(self.path)
        except ValueError:
            return p


@contextlib.contextmanager
def staged(out: str | os.PathLike, args: argparse.Namespace,
           what: str = "--out") -> Iterator[Staging]:
    """Write into a staging folder; on success move every file into ``out`` by the rule.

    Nothing is moved when one target is an input or exists without ``--force`` (the
    error names them); on any error, or Ctrl-C, the staging folder is removed.
    """
    out = check_output_dir(out, what)
    make_dirs(out)
    with deferred_signals():      # known to the command's journal before a signal can land
        tmp = Path(tempfile.mkdtemp(prefix=".workbench-staging-", dir=out))
        track_tree(tmp)
    try:
        st = Staging(out, tmp)
        yield st
        files = sorted(f for f in tmp.rglob("*") if f.is_file())
        targets = [st.final(f) for f in files]
        inputs = input_paths(args)
        clash = [str(t) for t in targets if any(_same(t, i) for i in inputs)]
        if clash:
            raise OptionError(f"the results would write over input(s) {clash}; nothing "
                              f"written (choose another --out folder)")
        clash = [str(t) for t in targets if t.is_file()
                 and t.suffix.lower() in MEASUREMENT_SUFFIXES]
        if clash:
            raise OptionError(f"the results would write over measurement file(s) {clash}; "
                              f"nothing written (choose another --out folder)")
        exist = [str(t) for t in targets if t.exists()]
        if exist and not getattr(args, "force", False):
            raise OptionError(f"{len(exist)} output file(s) exist in {str(out)!r} (e.g. "
                              f"{exist[0]!r}); nothing written (use --force to replace them, "
                              f"or choose another --out folder)")
        for t in targets:
            check_replaceable(t)
        for f, t in zip(files, targets):
            make_dirs(t.parent)
            place_file(f, t)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def load(args: argparse.Namespace) -> Parameters:
    return Parameters.load(args.params) if getattr(args, "params", None) else Parameters.default()


__all__ = ["add_params_arg", "format_table", "load", "to_jsonable", "write_json"]
