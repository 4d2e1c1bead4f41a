"""Time series written by the commands: a simulated run (``workbench simulate``) and the
measured, simulated and residual series of ``workbench compare``.

CSV: one header line with the column names, then one line per sample, every value the
shortest decimal text that reads back as the same double (Python's ``repr``), so a file
reloads bit for bit. MATLAB ``.mat`` (v5, :func:`scipy.io.savemat`): one column vector
per name. Both are written atomically (a temporary file renamed into place).
"""

from __future__ import annotations

import io
import os
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from workbench.errors import OptionError
from workbench.files import atomic_write_bytes, atomic_write_text
from workbench.ident.data.measurements import Measurement

#: suffixes :func:`write_series` writes
SERIES_SUFFIXES = (".csv", ".mat")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def write_series(path: str | os.PathLike, columns: Mapping[str, np.ndarray]) -> Path:
    """Write equally long columns to a CSV or ``.mat`` file (see the module docstring).

    Parameters
    ----------
    path : path-like
        Ends in ``.csv`` or ``.mat``. The caller applies the output-file rule
        (:func:`workbench.commands.tools.check_output_file`).
    columns : mapping of str to array_like, shape (N,) each
        Column names (letters, digits, ``_``; a letter first, as MATLAB needs) to values.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    OptionError
        Another suffix, a bad column name, or columns of different lengths.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in SERIES_SUFFIXES:
        raise OptionError(f"output file {str(p)!r}: expected a name ending in .csv or .mat")
    cols = {}
    for name, v in columns.items():
        if not _NAME.match(name):
            raise OptionError(f"column name {name!r}: expected letters, digits and '_', "
                              f"starting with a letter")
        cols[name] = np.asarray(v, dtype=float).reshape(-1)
    sizes = {a.size for a in cols.values()}
    if len(sizes) != 1:
        raise OptionError(f"columns of different lengths {sorted(sizes)}; expected one length")
    if suffix == ".mat":
        buf = io.BytesIO()
        import scipy.io as sio      # only for .mat files: half a second of imports

        sio.savemat(buf, {k: v.reshape(-1, 1) for k, v in cols.items()}, do_compression=True)
        atomic_write_bytes(p, buf.getvalue())
        return p
    rows = np.column_stack(list(cols.values())).tolist()
    text = ",".join(cols) + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows)
    atomic_write_text(p, text)
    return p


def measurement_columns(meas: Measurement) -> dict[str, np.ndarray]:
    """The columns of a run in the workbench's file layout ``t,u,x,alpha``.

    Parameters
    ----------
    meas : Measurement

    Returns
    -------
    dict of str to numpy.ndarray, shape (N,) each
        ``t`` [s], ``u`` [m/s], ``x`` [m], ``alpha`` [rad].
    """
    return {"t": meas.time, "u": meas.u, "x": meas.x, "alpha": meas.alpha}


__all__ = ["SERIES_SUFFIXES", "measurement_columns", "write_series"]
