"""Measured runs: loading, checking and the :class:`Measurement` record.

A run has a time axis ``t`` [s], the input ``u`` (commanded carriage velocity, m/s)
and the outputs ``x`` (carriage position, m) and ``alpha`` (pendulum angle from the
upright position, rad). Files are read, never written: every correction (unit
conversion, unwrapping, resampling on request) happens in memory and is recorded in
:attr:`Measurement.notes`.

Formats
-------
CSV with a header line
    Default columns ``t,u,x,alpha``; extra columns are allowed and ignored.
MATLAB ``.mat`` (v5, read by :func:`scipy.io.loadmat`)
    Variables and Simulink structs addressed by dotted paths, e.g.
    ``Theta1.time`` and ``Theta1.signals.values``.

Column map
    ``"t=Theta1.time,alpha=Theta1.signals.values,u=0,x=0"``: each signal is a column
    name (CSV), a dotted variable path (MAT) or a constant number; a ``:deg`` suffix
    converts degrees to radians. A map that names ``t`` and ``alpha`` but not ``u`` or
    ``x`` describes a free swing: the missing signals are zero (and noted).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Mapping, Sequence

import csv
import math
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from workbench.errors import DataError, InputTypeError, OptionError
from workbench.ident.data.noise import noise_level, noise_level_resampled
from workbench.ident.data.size import LOAD_BYTES_PER_SAMPLE, memory_budget

SIGNALS: tuple[str, ...] = ("t", "u", "x", "alpha")
UNITS = {"t": "s", "u": "m/s", "x": "m", "alpha": "rad"}
# relative spread of the sample interval accepted as uniform
UNIFORM_TOL = 1e-3
#: Smallest sample interval accepted [s]: below 10 us the record is either mislabelled
#: (time not in seconds) or far finer than the pendulum's dynamics.
MIN_DT = 1e-5
#: Largest sample interval accepted [s] (the top of ``--resample``): beyond it the time
#: column is not in seconds, and the derivative filters' arithmetic overflows.
MAX_DT = 10.0
#: A measured |u| above this [m/s] is no carriage velocity (wrong unit or column).
U_PLAUSIBLE = 100.0
#: Outputs whose noise level is read with the input's part of their differences taken
#: out (:func:`~workbench.ident.data.noise.noise_level` with ``u``): the carriage, which
#: follows the commanded velocity directly (``python analyses/noise_orders.py``: x at
#: 100-200 Hz read 1.00-3.29 times its noise without the command, 0.99-1.02 with it).
#: Not the angle: the command moves it only through the carriage's acceleration, its
#: differences read 0.96-1.08 without the command at 100-200 Hz, and in a balancing loop
#: the command is mostly the angle's noise fed back (fitting on it read 0.73 of the
#: angle's noise at 100 Hz).
INPUT_DRIVEN = ("x",)


def check_memory(n: int, source: str, span: float | None = None, what: str = "the run") -> None:
    """Refuse a run whose estimated memory to read and hold
    (``n * LOAD_BYTES_PER_SAMPLE``) exceeds the budget
    (:func:`workbench.ident.data.size.memory_budget`). A run that can be read but is too long
    for the diagnose loop is decimated or cut there (:mod:`workbench.ident.data.size`).

    Raises
    ------
    DataError
        Naming the number of samples, the estimate, the budget and the options that
        shrink the run (``--time-range``, ``--resample`` with a coarser step).
    """
    need, budget = n * LOAD_BYTES_PER_SAMPLE, memory_budget()
    if need <= budget:
        return
    keep = max(budget // LOAD_BYTES_PER_SAMPLE, 10)
    hint = (f"; use --time-range A:B to keep at most {keep} samples"
            + (f", or --resample DT with DT >= {span / (keep - 1):.3g} s" if span else "")
            + " (WORKBENCH_MEMORY_GB raises the budget)")
    raise DataError(f"{source}: {what} has {n} samples; reading it needs about "
                    f"{need / 2 ** 30:.3g} GB ({LOAD_BYTES_PER_SAMPLE} bytes per sample), "
                    f"more than the {budget / 2 ** 30:.3g} GB budget{hint}")


@dataclass
class Measurement:
    """One measured run on a uniform time grid.

    Attributes
    ----------
    time : numpy.ndarray, shape (N,)
        Sample times [s], strictly increasing, uniform.
    inputs : numpy.ndarray, shape (N, 1)
        Commanded carriage velocity ``u`` [m/s].
    outputs : numpy.ndarray, shape (N, 2)
        Measured ``alpha`` [rad] (from upright) and ``x`` [m], in the order of
        :attr:`output_names`.
    input_names, output_names : tuple of str
    units : dict of str to str
    source : str
        File (or ``"arrays"``) the run came from.
    notes : list of str
        Everything done to the data in memory, and facts such as "x not measured".
    measured : dict of str to bool
        Whether each signal came from the data (False: assumed zero).
    noise : dict of str to float
        Noise std per output known from before the samples were changed in memory
        [rad, m]: a resampled run's, estimated on the samples at their written instants
        and scaled by what the interpolation does to white noise
        (:func:`~workbench.ident.data.noise.interpolation_gain`), over the whole run as
        read. Empty: estimated from the samples (:meth:`noise_std`).
    written : dict of str to numpy.ndarray
        A resampled run's samples as the file held them, before the interpolation: ``t``
        [s], the input ``u`` and each measured output, shape (N_written,) each (empty
        otherwise). A window
        or the size guard's record keeps them, and :meth:`noise_std` estimates the noise
        of the part it holds from them.
    """

    time: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray
    input_names: tuple[str, ...] = ("u",)
    output_names: tuple[str, ...] = ("alpha", "x")
    units: dict[str, str] = field(default_factory=lambda: dict(UNITS))
    source: str = "arrays"
    notes: list[str] = field(default_factory=list)
    measured: dict[str, bool] = field(default_factory=lambda: {s: True for s in SIGNALS})
    noise: dict[str, float] = field(default_factory=dict)
    written: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    _noise_cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def noise_std(self, name: str) -> float:
        """The noise std of output ``name`` [its unit].

        A resampled run's (:attr:`written`): the noise of the written samples this
        record's samples were interpolated from, through the interpolation
        (:func:`~workbench.ident.data.noise.noise_level_resampled`; on the whole run as
        read that is :attr:`noise`, on a window or the part the size guard kept, the
        part's own). Else :attr:`noise` where known, else
        :func:`~workbench.ident.data.noise.noise_level` of its samples; for the outputs
        in :data:`INPUT_DRIVEN` with the inputs (the part of the differences they
        explain taken out)."""
        key = (name, self.n, float(self.time[0]), float(self.time[-1]))
        if key not in self._noise_cache:
            if name in self.written and "t" in self.written:
                v = noise_level_resampled(self.written["t"], self.written[name], self.time,
                                          self.written.get("u") if name in INPUT_DRIVEN
                                          else None)
            elif name in self.noise:
                v = float(self.noise[name])
            else:
                v = noise_level(self.outputs[:, self.output_names.index(name)],
                                self.inputs if name in INPUT_DRIVEN else None)
            self._noise_cache[key] = v
        return float(self._noise_cache[key])

    @property
    def n(self) -> int:
        """Number of samples N."""
        return int(self.time.size)

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float((self.time[-1] - self.time[0]) / (self.n - 1))

    @property
    def alpha(self) -> np.ndarray:
        return self.outputs[:, 0]

    @property
    def x(self) -> np.ndarray:
        return self.outputs[:, 1]

    @property
    def u(self) -> np.ndarray:
        return self.inputs[:, 0]

    def excited(self) -> dict[str, bool]:
        """Whether the carriage moves (``x``, ``u``) and the pendulum swings (``alpha``).

        A free swing (carriage at rest) excites only alpha; its x channel carries no
        information and is left out of fits.
        """
        def moves(v, tol):
            return bool(np.ptp(v) > tol)
        return {"alpha": moves(self.alpha, 1e-6),
                "x": self.measured["x"] and moves(self.x, 1e-6),
                "u": self.measured["u"] and moves(self.u, 1e-9)}

    def window(self, t0: float, t1: float) -> "Measurement":
        """The part with ``t0 <= t <= t1`` (a new record)."""
        if not t0 < t1:
            raise OptionError(f"time range {t0}:{t1} is empty; expected A < B")
        sel = (self.time >= t0) & (self.time <= t1)
        if sel.sum() < 10:
            raise DataError(f"time range {t0}:{t1} s holds {int(sel.sum())} samples; the run "
                            f"covers {self.time[0]:.6g}..{self.time[-1]:.6g} s")
        return Measurement(self.time[sel].copy(), self.inputs[sel].copy(),
                           self.outputs[sel].copy(), self.input_names, self.output_names,
                           dict(self.units), self.source,
                           self.notes + [f"time range {t0}:{t1} s selected"],
                           dict(self.measured), dict(self.noise), dict(self.written))

    def summary(self) -> dict:
        """Short description for reports and JSON."""
        return {"source": self.source, "samples": self.n, "dt": self.dt,
                "t_start": float(self.time[0]), "t_end": float(self.time[-1]),
                "excited": self.excited(), "measured": dict(self.measured),
                "notes": list(self.notes)}


def parse_columns(spec: str | dict | None) -> dict[str, str] | None:
    """Parse ``"t=time,alpha=Theta1.signals.values"`` into a dict.

    Raises
    ------
    OptionError
        Unknown signal name, a signal given twice or an entry without ``=``.
    """
    if spec is None:
        return None
    if isinstance(spec, dict):
        items = list(spec.items())
    elif isinstance(spec, str):
        items = []
        for part in spec.split(","):
            part = part.strip()
            if not part:
                continue
            if "=" not in part:
                raise OptionError(f"column map entry {part!r} has no '='; expected e.g. "
                                  f"'t=time,alpha=Theta1.signals.values'")
            k, v = part.split("=", 1)
            items.append((k.strip(), v.strip()))
    else:
        raise InputTypeError(f"columns must be a str or dict, got {type(spec).__name__}")
    out: dict[str, str] = {}
    for k, v in items:
        if k not in SIGNALS:
            raise OptionError(f"column map names signal {k!r}; expected one of {SIGNALS}")
        if k in out:
            raise OptionError(f"column map gives signal {k!r} twice ({out[k]!r}, {v!r})")
        out[k] = str(v)
    return out


def _constant(src: str) -> float | None:
    try:
        return float(src)
    except ValueError:
        return None


#: Memory of one parsed CSV field [bytes] (a short Python string and its list slot, before
#: the columns become arrays): :data:`LOAD_BYTES_PER_SAMPLE` over four columns.
LOAD_BYTES_PER_FIELD = LOAD_BYTES_PER_SAMPLE // 4
#: Memory per byte of the longest line while it is parsed [bytes]: a line of one-byte
#: fields becomes a list of one-character strings (8 bytes of list and 50 of string each,
#: per two bytes of text).
LOAD_BYTES_PER_LINE_BYTE = 32
#: Longest line of a CSV file [bytes]; a row of the workbench's files holds a few dozen
#: fields (the csv module refuses a single field above 128 kB).
MAX_LINE_BYTES = 16 * 2 ** 20


@dataclass(frozen=True)
class TextScan:
    """What one pass over a text file's bytes found, before it is parsed.

    Attributes
    ----------
    rows : int
        Lines below the first (the header); CR, LF and CR LF each end a line, as for the
        csv module.
    columns : int
        Fields of the header (its commas plus one).
    longest : int
        Longest line [bytes].
    need : float
        Estimated memory to parse the file [bytes]: ``rows * max(columns, 4) *``
        :data:`LOAD_BYTES_PER_FIELD` ``+ longest *`` :data:`LOAD_BYTES_PER_LINE_BYTE`.
    complete : bool
        False when the scan stopped early, the estimate having passed ``stop_at`` (the
        counts are then those of the part read).
    """

    rows: int
    columns: int
    longest: int
    need: float
    complete: bool = True


def _text_need(rows: int, columns: int, longest: int) -> float:
    return (rows * max(columns, 4) * LOAD_BYTES_PER_FIELD
            + longest * LOAD_BYTES_PER_LINE_BYTE)


def scan_text(path: str | os.PathLike, stop_at: float = math.inf,
              chunk: int = 2 ** 20) -> TextScan:
    """Count the lines, the header's fields and the longest line of a text file in one
    pass of bounded memory (``chunk`` bytes at a time), without parsing it.

    Parameters
    ----------
    path : path-like
    stop_at : float
        Stop as soon as the estimate exceeds this [bytes] (the memory budget): a file far
        beyond it is refused without being read to its end.
    chunk : int
        Bytes read at a time.

    Returns
    -------
    TextScan
    """
    ends = longest = run = 0       # line ends so far; longest line; the line in progress
    prev = b""                     # the last byte of the previous chunk
    head = bytearray()             # the header line (up to MAX_LINE_BYTES)
    header_done = False
    with open(path, "rb") as fh:
        while buf := fh.read(chunk):
            ends += (buf.count(b"\n") + buf.count(b"\r") - buf.count(b"\r\n")
                     - (prev == b"\r" and buf[:1] == b"\n"))
            a = np.frombuffer(buf, dtype=np.uint8)
            at = np.flatnonzero((a == 10) | (a == 13))
            if at.size:
                gaps = np.diff(at, prepend=-1) - 1
                longest = max(longest, run + int(gaps[0]), int(gaps.max()))
                run = len(buf) - 1 - int(at[-1])
            else:
                run += len(buf)
            longest = max(longest, run)
            if not header_done:
                head += buf[: int(at[0])] if at.size else buf
                header_done = bool(at.size) or len(head) > MAX_LINE_BYTES
            prev = buf[-1:]
            columns = bytes(head[:MAX_LINE_BYTES]).count(b",") + 1
            rows = max(ends - 1, 0) + (run > 0 and ends > 0)
            need = _text_need(rows, columns, longest)
            if need > stop_at or longest > MAX_LINE_BYTES:
                return TextScan(rows, columns, longest, need, complete=False)
    columns = bytes(head[:MAX_LINE_BYTES]).count(b",") + 1
    rows = max(ends - 1, 0) + (run > 0 and ends > 0)
    return TextScan(rows, columns, longest, _text_need(rows, columns, longest))


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, "rb") as fh:
        start = fh.read(4096)
    if b"\x00" in start:
        raise DataError(f"{path}: the file holds binary data (NUL bytes); expected a CSV text "
                        f"file with a header such as 't,u,x,alpha', or a MATLAB .mat file")
    budget = memory_budget()
    scan = scan_text(path, stop_at=budget)
    if scan.longest > MAX_LINE_BYTES:
        raise DataError(f"{path}: a line of {scan.longest} bytes or more; expected a CSV file "
                        f"whose lines have at most {MAX_LINE_BYTES} bytes (a few dozen fields)")
    if scan.need > budget:
        what = (f"{scan.rows} rows" if scan.complete else f"at least {scan.rows} rows "
                f"(counted until the estimate passed the budget)")
        raise DataError(f"{path}: {what} of {scan.columns} field(s), longest line "
                        f"{scan.longest} bytes; reading it needs about {scan.need / 2 ** 30:.3g} "
                        f"GiB ({LOAD_BYTES_PER_FIELD} bytes per field), more than the "
                        f"{budget / 2 ** 30:.3g} GiB budget; keep fewer rows or columns in the "
                        f"file (the whole file is read before --time-range applies), or raise "
                        f"the budget with WORKBENCH_MEMORY_GB")
    try:
        return _parse_csv(path)
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset "
                        f"{exc.start}); expected a CSV text file") from None
    except csv.Error as exc:
        raise DataError(f"{path}: not a readable CSV file: {exc}") from None


def _parse_csv(path: Path) -> dict[str, np.ndarray]:
    # utf-8-sig: a byte-order mark (spreadsheet export) is not part of the first name
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise DataError(f"{path}: the file is empty; expected a header line "
                            f"such as 't,u,x,alpha'") from None
        dup = sorted(h for h, k in Counter(header).items() if k > 1)   # linear in columns
        if dup:
            raise DataError(f"{path}: duplicated column(s) {dup[:10]} in the header of "
                            f"{len(header)} columns {header[:10]}{' ...' if len(header) > 10 else ''}")
        rows = []
        for i, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise DataError(f"{path}: line {i} has {len(row)} fields, the header "
                                f"{len(header)}")
            rows.append(row)
    if not rows:
        raise DataError(f"{path}: no data rows below the header")
    cols = {}
    for j, h in enumerate(header):
        try:
            cols[h] = np.array([float(r[j]) for r in rows])
        except ValueError:
            cols[h] = None  # non-numeric column: an error only if it is used
    return cols


# MATLAB v5 classes (the array flags' low byte) whose elements have a fixed size [bytes]
_MAT_ITEM = {6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8}
_MAT_CLASS = {1: "cell", 2: "struct", 3: "object", 4: "char", 5: "sparse", 6: "double",
              7: "single", 8: "int8", 9: "uint8", 10: "int16", 11: "uint16", 12: "int32",
              13: "uint32", 14: "int64", 15: "uint64"}


@dataclass(frozen=True)
class MatVariable:
    """One variable of a MATLAB v5 file, read from its header (:func:`scan_mat`).

    Attributes
    ----------
    name : str
    cls : str
        MATLAB class (``"double"``, ``"struct"``, ...).
    shape : tuple of int
    complex : bool
    stored : int
        Bytes the variable takes in the file (compressed or not).
    content : int or None
        Bytes of its content once decompressed (None: not counted, see :func:`scan_mat`).
    """

    name: str
    cls: str
    shape: tuple[int, ...]
    complex: bool
    stored: int
    content: int | None

    @property
    def elements(self) -> int:
        """Number of elements (the product of the shape)."""
        return math.prod(self.shape)

    def need(self) -> float:
        """Estimated peak memory to load it and convert it to float [bytes]: the
        decompressed bytes and the array, then its float copy; for a struct, cell or text,
        three times its content."""
        if self.cls in _FIXED:
            raw = self.elements * _MAT_ITEM[_MAT_CLASSES[self.cls]] * (2 if self.complex else 1)
            return 2.0 * raw + 8.0 * self.elements * (2 if self.complex else 1)
        return 3.0 * (self.content if self.content is not None else self.stored)


_MAT_CLASSES = {v: k for k, v in _MAT_CLASS.items()}
# the classes whose size the header gives (shape times element size)
_FIXED = {_MAT_CLASS[k] for k in _MAT_ITEM}


def _inflate(fh, nbytes: int, z) -> Iterator[bytes]:
    """The decompressed pieces (at most 64 kB each) of the next ``nbytes`` of ``fh``."""
    left = nbytes
    while left > 0 and not z.eof:
        data = fh.read(min(left, 65536))
        if not data:
            return
        left -= len(data)
        while data and not z.eof:
            try:
                piece = z.decompress(data, 65536)
            except zlib.error:
                return
            data = z.unconsumed_tail
            if piece:
                yield piece


def _mat_header(head: bytes, order: str) -> tuple[str, str, tuple[int, ...], bool] | None:
    """Class, shape and name from the first bytes of a miMATRIX element (tag included)."""
    def tag(pos):
        mdtype, nbytes = struct.unpack_from(order + "II", head, pos)
        if mdtype >> 16:                       # small data element: 4 bytes in the tag
            return mdtype & 0xFFFF, mdtype >> 16, pos + 4, pos + 8
        return mdtype, nbytes, pos + 8, pos + 8 + nbytes + (-nbytes % 8)

    try:
        mdtype, _, pos, _ = tag(0)
        if mdtype != 14:
            return None
        _, _, p, nxt = tag(pos)                # array flags
        flags = struct.unpack_from(order + "I", head, p)[0]
        _, nb, p, nxt = tag(nxt)               # dimensions
        shape = struct.unpack_from(order + f"{nb // 4}i", head, p)
        _, nb, p, nxt = tag(nxt)               # name
        name = head[p:p + nb].decode("latin-1")
    except (struct.error, UnicodeDecodeError):
        return None
    return name, _MAT_CLASS.get(flags & 0xFF, "unknown"), tuple(shape), bool(flags & 0x800)


def scan_mat(path: str | os.PathLike, count: Sequence[str] = (), stop_at: float = math.inf
             ) -> list[MatVariable]:
    """The variables of a MATLAB v5 file from their headers, without loading them.

    A compressed variable is decompressed only as far as its header (a few hundred
    bytes); the variables named in ``count`` whose size the header does not give (a
    struct, a cell, text) are decompressed to the end in bounded memory, counting bytes,
    and the counting stops once it passes ``stop_at``.

    Parameters
    ----------
    path : path-like
    count : sequence of str
        Variables whose decompressed content to count.
    stop_at : float
        Bytes above which counting stops (the memory budget).

    Returns
    -------
    list of MatVariable

    Raises
    ------
    DataError
        Not a MATLAB v5 file, or a damaged one.
    """
    out: list[MatVariable] = []
    with open(path, "rb") as fh:
        header = fh.read(128)
        if len(header) < 128 or header[126:128] not in (b"IM", b"MI"):
            raise DataError(f"{path}: not a MATLAB v5 .mat file (no v5 header)")
        order = "<" if header[126:128] == b"IM" else ">"
        while True:
            tag = fh.read(8)
            if len(tag) < 8:
                break
            mdtype, nbytes = struct.unpack(order + "II", tag)
            start = fh.tell()
            if mdtype == 15:                   # miCOMPRESSED: a zlib stream of nbytes
                z = zlib.decompressobj()
                chunks = _inflate(fh, nbytes, z)
                head = b""
                content = 0
                for piece in chunks:           # the header: the first few hundred bytes
                    head += piece[:4096 - len(head)]
                    content += len(piece)
                    if len(head) >= 256:
                        break
                info = _mat_header(head, order)
                counted = info is not None and info[0] in count and info[1] not in _FIXED
                if counted:                    # the rest, counted and dropped
                    for piece in chunks:
                        content += len(piece)
                        if content > stop_at:
                            break
                fh.seek(start + nbytes)
            else:
                head = tag + fh.read(min(nbytes, 4096))
                info = _mat_header(head, order)
                content, counted = nbytes, True
                fh.seek(start + nbytes + (-nbytes % 8))
            if info is None:
                raise DataError(f"{path}: damaged or unsupported MATLAB data element at byte "
                                f"{start - 8}; expected a MATLAB v5 matrix")
            name, cls, shape, cplx = info
            out.append(MatVariable(name, cls, shape, cplx, nbytes,
                                   content if counted else None))
    return out


def _read_mat(path: Path, names: Sequence[str] | None):
    """The variables ``names`` of a .mat file (None: only the list of names), after
    their sizes are checked against the memory budget from the file's headers."""
    import scipy.io as sio          # only for .mat files: half a second of imports

    try:
        major, _minor = sio.matlab.matfile_version(str(path))
    except (ValueError, OSError) as exc:
        raise DataError(f"{path}: cannot read as a MATLAB v5 file: {exc}") from None
    budget = memory_budget()
    if major == 0:                     # v4: uncompressed; loadmat reads every variable
        need = 3.0 * path.stat().st_size
        if names is None:
            return {k: None for k in (n for n, _s, _c in sio.whosmat(str(path)))}
    elif major == 1:
        found = scan_mat(path, count=names or (), stop_at=budget)
        if names is None:
            return {v.name: None for v in found}
        known = {v.name: v for v in found}
        used = [known[n] for n in dict.fromkeys(names) if n in known]
        longest = max((v.elements for v in used if v.cls in _FIXED), default=0)
        # the variables as loaded, and the run they become (as for a CSV file's rows)
        need = sum(v.need() for v in used) + longest * LOAD_BYTES_PER_SAMPLE
    else:
        raise DataError(f"{path}: a MATLAB v7.3 (HDF5) file; save it with -v7 (or -v6) to "
                        f"read it here")
    if need > budget:
        size = f" (the longest has {longest} samples)" if major == 1 and longest else ""
        raise DataError(f"{path}: loading the mapped variables{size} needs about "
                        f"{need / 2 ** 30:.3g} GiB (their decompressed content, its float copy "
                        f"and {LOAD_BYTES_PER_SAMPLE} bytes per sample of the run), more than "
                        f"the {budget / 2 ** 30:.3g} GiB budget; save only the "
                        f"signals of the run, or fewer samples, or raise the budget with "
                        f"WORKBENCH_MEMORY_GB")
    try:
        data = sio.loadmat(str(path), squeeze_me=True, struct_as_record=False,
                           variable_names=list(dict.fromkeys(names)))
    except (ValueError, NotImplementedError, OSError, zlib.error) as exc:
        raise DataError(f"{path}: cannot read as a MATLAB v5 file: {exc}") from None
    data["__variables__"] = list(known) if major == 1 else [n for n, _s, _c in
                                                           sio.whosmat(str(path))]
    return data


def _mat_get(data, dotted: str, path: Path) -> np.ndarray:
    parts = dotted.split(".")
    if parts[0] not in data:
        known = sorted(k for k in data.get("__variables__", data) if not k.startswith("__"))
        raise DataError(f"{path}: no variable {parts[0]!r} (for {dotted!r}); variables: {known}")
    obj = data[parts[0]]
    for k, part in enumerate(parts[1:], start=1):
        fields = getattr(obj, "_fieldnames", None)
        if fields is None or part not in fields:
            raise DataError(f"{path}: {'.'.join(parts[:k])} has no field {part!r} "
                            f"(fields: {fields})")
        obj = getattr(obj, part)
    if hasattr(obj, "_fieldnames"):
        raise DataError(f"{path}: {dotted!r} is a struct with fields {obj._fieldnames}, "
                        f"not a numeric array")
    raw = np.asarray(obj)
    if raw.dtype.kind == "c":
        imag = float(np.max(np.abs(raw.imag))) if raw.size else 0.0
        if imag > 0:
            raise DataError(f"{path}: {dotted!r} holds complex values (largest |imaginary "
                            f"part| {imag:.3g}); expected real samples")
        raw = raw.real
    if raw.dtype.kind not in "iufb":
        raise DataError(f"{path}: {dotted!r} holds {raw.dtype.name} data "
                        f"({'text' if raw.dtype.kind in 'US' else 'not numbers'}); expected a "
                        f"numeric array")
    return raw.astype(float)


def load_measurement(path: str | os.PathLike, columns: str | dict | None = None,
                     time_range: str | tuple[float, float] | None = None,
                     resample: float | None = None) -> Measurement:
    """Read a measured run from CSV or MATLAB ``.mat`` and check it.

    Parameters
    ----------
    path : path-like
        ``.csv`` (or any text file with a header) or ``.mat``.
    columns : str or dict, optional
        Column map (see the module docstring). Required for ``.mat`` files.
    time_range : str ``"A:B"`` or (float, float), optional
        Keep ``A <= t <= B`` [s].
    resample : float, optional
        Sample interval [s] of a uniform grid to interpolate onto (only when asked;
        a non-uniform time axis is an error otherwise).

    Returns
    -------
    Measurement

    Raises
    ------
    DataError
        Missing file or column, duplicated column, NaN/inf, time not strictly
        increasing, non-uniform sampling (with its spread), angles that look like
        degrees.
    """
    p = Path(path)
    if p.is_dir():
        raise DataError(f"measurement file {str(p)!r} is a folder; expected a CSV or .mat file")
    if not p.is_file():
        raise DataError(f"measurement file {str(p)!r} does not exist")
    cmap = parse_columns(columns)
    is_mat = p.suffix.lower() == ".mat"
    if is_mat:
        tops = None if cmap is None else [
            src.removesuffix(":deg").split(".")[0] for src in cmap.values()
            if _constant(src.removesuffix(":deg")) is None]
        data = _read_mat(p, tops)
        if cmap is None:
            known = sorted(k for k in data if not k.startswith("__"))
            raise DataError(f"{p}: a .mat file needs a column map such as "
                            f"--columns t=Theta1.time,alpha=Theta1.signals.values "
                            f"(variables in the file: {known})")

        def get(src):
            return _mat_get(data, src, p)
    else:
        cols = _read_csv(p)

        def get(src):
            if src not in cols:
                raise DataError(f"{p}: missing column {src!r}; columns in the file: "
                                f"{sorted(cols)}")
            if cols[src] is None:
                raise DataError(f"{p}: column {src!r} is not numeric")
            return cols[src]
    notes: list[str] = []
    measured = {}
    if cmap is None:
        missing = [s for s in SIGNALS if s not in cols]
        if missing:
            raise DataError(
                f"{p}: missing column(s) {missing}; the file has {sorted(cols)}. Expected "
                f"the header t,u,x,alpha (s, m/s, m, rad) or a column map; for a free "
                f"swing without carriage data pass --columns t=...,alpha=...,u=0,x=0")
        cmap = {s: s for s in SIGNALS}
    for req in ("t", "alpha"):
        if req not in cmap:
            raise DataError(f"{p}: the column map {cmap} lacks {req!r}")
    raw: dict[str, np.ndarray | float] = {}
    for s in SIGNALS:
        src = cmap.get(s)
        if src is None:
            raw[s] = 0.0
            measured[s] = False
            notes.append(f"{s} not in the data: taken as 0 (free swing, carriage at rest)")
            continue
        deg = src.endswith(":deg")
        src_ = src[:-4] if deg else src
        c = _constant(src_)
        if c is not None:
            if s in ("t", "alpha"):
                raise DataError(f"{p}: {s} cannot be a constant ({src!r})")
            raw[s] = c
            measured[s] = False
            notes.append(f"{s} = {c:g} (constant from the column map)")
            continue
        v = np.asarray(get(src_), dtype=float).reshape(-1)
        if deg and s == "alpha" and v.size and float(np.max(np.abs(v))) <= 2 * np.pi \
                and float(np.median(np.abs(v))) > 2.5:
            raise DataError(f"{p}: {src!r} asks for degrees, but the values look like radians "
                            f"(median |alpha| {float(np.median(np.abs(v))):.3g}, max "
                            f"{float(np.max(np.abs(v))):.3g}: about pi, a hanging pendulum "
                            f"in rad); drop the ':deg' suffix")
        if deg:
            v = np.deg2rad(v)
            notes.append(f"{s} converted from degrees ({src_})")
        raw[s] = v
        measured[s] = True
    t = raw["t"]
    n = t.size
    for s in SIGNALS:
        v = raw[s]
        if isinstance(v, float):
            raw[s] = np.full(n, v)
        elif v.size != n:
            raise DataError(f"{p}: {s} ({cmap[s]!r}) has {v.size} samples, t has {n}")
    meas = from_arrays(raw["t"], raw["u"], raw["x"], raw["alpha"], source=str(p),
                       notes=notes, measured=measured, resample=resample)
    if time_range is not None:
        t0, t1 = parse_time_range(time_range)
        meas = meas.window(t0, t1)
    return meas


def parse_time_range(spec: str | Sequence[float]) -> tuple[float, float]:
    """``"A:B"`` (either side may be empty) or a pair -> (A, B) [s]."""
    if isinstance(spec, str):
        if ":" not in spec:
            raise OptionError(f"time range {spec!r} must look like A:B (seconds)")
        a, b = spec.split(":", 1)
        try:
            return (float(a) if a.strip() else -math.inf, float(b) if b.strip() else math.inf)
        except ValueError:
            raise OptionError(f"time range {spec!r}: A and B must be numbers") from None
    try:
        a, b = spec
        return float(a), float(b)
    except (TypeError, ValueError):
        raise OptionError(f"time range {spec!r} must be 'A:B' or a pair of numbers") from None


def from_arrays(t: ArrayLike, u: ArrayLike, x: ArrayLike, alpha: ArrayLike,
                source: str = "arrays", notes: Sequence[str] | None = None,
                measured: Mapping[str, bool] | None = None,
                resample: float | None = None) -> Measurement:
    """Build a checked :class:`Measurement` from arrays (shape (N,) each).

    Raises
    ------
    DataError
        As :func:`load_measurement`.
    """
    arrs = {}
    for name, v in (("t", t), ("u", u), ("x", x), ("alpha", alpha)):
        raw = np.asarray(v)
        if raw.dtype.kind == "c":
            raise DataError(f"{source}: {name} holds complex values; expected real samples")
        if raw.dtype.kind not in "iufb":
            raise DataError(f"{source}: {name} holds {raw.dtype.name} data; expected numbers")
        arrs[name] = raw.astype(float).reshape(-1)
    n = arrs["t"].size
    check_memory(n, source)
    if n < 10:
        raise DataError(f"{source}: {n} samples; at least 10 are needed")
    for name, a in arrs.items():
        if a.size != n:
            raise DataError(f"{source}: {name} has {a.size} samples, t has {n}")
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DataError(f"{source}: {name} has {int(bad.sum())} NaN/inf value(s), the "
                            f"first at sample {i} (t = {arrs['t'][i] if name != 't' else 'n/a'})")
    notes = list(notes or [])
    t = arrs["t"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise DataError(f"{source}: time is not strictly increasing at sample {i + 1} "
                        f"(t = {float(t[i])!r} then {float(t[i + 1])!r})")
    if not np.all(np.isfinite(dt)):
        raise DataError(f"{source}: the time steps overflow (t runs from {float(t[0])!r} to "
                        f"{float(t[-1])!r}); expected times in seconds")
    med = float(np.median(dt))
    if med > MAX_DT:
        raise DataError(f"{source}: sample interval {med:.3g} s is above {MAX_DT:g} s; is t in "
                        f"seconds? (the pendulum swings about once a second)")
    spread = float((dt.max() - dt.min()) / med)
    if spread > UNIFORM_TOL:
        if resample is None:
            raise DataError(
                f"{source}: non-uniform sampling: the interval ranges from {dt.min():.6g} "
                f"to {dt.max():.6g} s (median {med:.6g} s, spread {100 * spread:.3g} % of it, "
                f"std {dt.std():.3g} s); pass resample=DT (--resample DT) to interpolate "
                f"onto a uniform grid")
    if resample is None and med < MIN_DT:
        raise DataError(f"{source}: sample interval {med:.3g} s is below {MIN_DT:g} s; is t in "
                        f"seconds? (the pendulum needs no more than 100 kHz; --resample DT "
                        f"interpolates onto a coarser grid)")
    noise: dict[str, float] = {}
    written: dict[str, np.ndarray] = {}
    if resample is not None:
        span = float(t[-1] - t[0])
        if (isinstance(resample, bool) or not isinstance(resample, (int, float))
                or not math.isfinite(resample) or resample <= 0):
            raise OptionError(f"resample = {resample!r}; expected a positive interval [s]")
        if resample < MIN_DT:
            raise OptionError(f"resample = {resample!r} s is below {MIN_DT:g} s; expected a "
                              f"sample interval of the pendulum's time scale (e.g. 1e-3)")
        n_new = int(span // resample) + 1
        if n_new < 10:
            raise OptionError(f"resample = {resample!r} s leaves {n_new} sample(s) of the "
                              f"{span:.6g} s run; at least 10 are needed (DT <= {span / 9:.3g} s)")
        check_memory(n_new, source, span, what=f"the run resampled at {resample:g} s")
        tn = np.arange(t[0], t[-1] + 0.5 * resample, resample)
        tn = tn[tn <= t[-1]]
        # the noise of the samples as written, carried through the interpolation: on the
        # new grid the interpolated noise is correlated, and differences read it low
        written = {"t": t.copy(), **{name: arrs[name].copy() for name in ("alpha", "x")
                                     if (measured or {}).get(name, True)}}
        outs = [name for name in written if name != "t"]
        # the command as written: the part of the carriage's motion it drives is taken
        # out of the carriage's noise (noise.noise_level_resampled)
        written["u"] = np.asarray(arrs["u"], float).copy()
        noise = {name: noise_level_resampled(t, written[name], tn,
                                             written["u"] if name in INPUT_DRIVEN else None)
                 for name in outs}
        for name in ("u", "x", "alpha"):
            arrs[name] = np.interp(tn, t, arrs[name])
        notes.append(f"resampled (linear interpolation) from median dt {med:.6g} s "
                     f"(spread {100 * spread:.3g} %) to dt {resample:g} s on request")
        t = tn
    al = arrs["alpha"]
    jumps = np.abs(np.diff(al))
    # wrapped angles (e.g. in [-pi, pi) while hanging) jump by ~2 pi: unwrap in memory
    if np.any(jumps > 1.5 * np.pi) and np.all(np.abs(al) <= np.pi + 1e-9):
        al = np.unwrap(al)
        if "alpha" in written:
            written["alpha"] = np.unwrap(written["alpha"])
        notes.append("alpha unwrapped in memory (the data wrap at +-pi)")
    amax = float(np.max(np.abs(al)))
    if amax > 4 * np.pi or (jumps.size and np.median(jumps) > 0.5):
        raise DataError(
            f"{source}: alpha looks like degrees (max |alpha| = {amax:.4g}, median step "
            f"{float(np.median(jumps)):.3g}); expected radians from the upright position. "
            f"Convert the file's column or map it with a ':deg' suffix, e.g. "
            f"--columns alpha=angle:deg")
    _sanity(source, t, arrs["u"], arrs["x"], al, measured)
    meas = Measurement(time=t, inputs=arrs["u"].reshape(-1, 1),
                       outputs=np.column_stack([al, arrs["x"]]), source=source, notes=notes,
                       measured=dict(measured or {s: True for s in SIGNALS}),
                       noise=noise, written=written)
    return meas


def _sanity(source, t, u, x, alpha, measured) -> None:
    """Refuse data whose verdict would be silently wrong (issue 12): implausible units,
    an input that is not logged, an angle measured from the wrong position."""
    measured = measured or {s: True for s in SIGNALS}
    umax = float(np.max(np.abs(u))) if u.size else 0.0
    if measured.get("u", True) and umax > U_PLAUSIBLE:
        raise DataError(f"{source}: |u| reaches {umax:.4g} m/s, beyond any carriage velocity "
                        f"(limit {U_PLAUSIBLE:g} m/s); expected the commanded velocity in m/s "
                        f"(wrong column or unit?)")
    x_moves = float(np.ptp(x)) if x.size else 0.0
    if (measured.get("u", True) and measured.get("x", True) and float(np.ptp(u)) == 0.0
            and float(u[0]) == 0.0 and x_moves > 1e-3):
        raise DataError(f"{source}: u is 0 throughout while x moves by {x_moves:.3g} m; the "
                        f"input is not logged in that column. Map the commanded velocity with "
                        f"--columns u=..., or leave u out of the map for a free swing")
    at_rest = not measured.get("x", True) or x_moves <= 1e-3
    span = float(t[-1] - t[0])
    if at_rest and span >= 2.0 and float(np.max(np.abs(alpha))) < 1.0:
        crossings = int(np.count_nonzero(np.diff(np.signbit(alpha - np.mean(alpha)))))
        if crossings >= 4:
            raise DataError(
                f"{source}: the carriage is at rest and alpha oscillates about "
                f"{float(np.mean(alpha)):.3g} rad (|alpha| < 1 rad, {crossings // 2} swings in "
                f"{span:.3g} s): a pendulum at rest swings about the hanging position, so the "
                f"angle looks measured from hanging. The workbench measures alpha from "
                f"upright (hanging = pi): add pi to the column")


__all__ = ["INPUT_DRIVEN", "LOAD_BYTES_PER_FIELD", "LOAD_BYTES_PER_LINE_BYTE", "MAX_DT", "MAX_LINE_BYTES",
           "MIN_DT", "MatVariable", "Measurement", "SIGNALS", "TextScan", "UNIFORM_TOL", "UNITS", "U_PLAUSIBLE",
           "check_memory", "from_arrays", "load_measurement", "parse_columns",
           "parse_time_range", "scan_mat", "scan_text"]
