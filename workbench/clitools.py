"""Small helpers shared by the command modules (argument types, output files)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from workbench.model.params import Parameters, atomic_write_text


def add_params_arg(p) -> None:
    p.add_argument("--params", metavar="FILE", default=None,
                   help="TOML parameter file (default: the built-in set)")


def load(args) -> Parameters:
    return Parameters.load(args.params) if getattr(args, "params", None) else Parameters.default()


def to_jsonable(obj: Any) -> Any:
    """Convert numpy types, non-finite floats (to None) and dataclasses for JSON."""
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


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON, atomically."""
    p = Path(path)
    atomic_write_text(p, json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n")
    return p


def format_table(rows: list[dict[str, Any]], columns: list[str], widths: dict[str, int] | None = None) -> str:
    """Plain-text table with a header line; long cells are wrapped at ``widths``."""
    import textwrap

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
