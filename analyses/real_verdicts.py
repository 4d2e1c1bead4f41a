"""The workbench's verdict on each real log against the independent reference analysis.

For each real free swing of ``analyses/real_reference.py`` this runs
``workbench diagnose LOG --params MODEL --auto --json J`` (a subprocess under
``nice -n 10``) twice: on the whole log, where the workbench has to find the free start
itself, and from the free start the reference detected (``--time-range``). It reads the
verdict from the JSON (``verdict.outcome`` and ``verdict.headline`` where the workbench
writes them, otherwise what ``verdict.reason``, ``missing``, ``findings``, ``added`` and
``unexplained`` say; the layout is read, not assumed), maps the effects named onto the
reference's (``joint_coulomb``/``joint_stribeck``: dry friction, ``joint_quadratic_drag``:
quadratic drag, ``plant.a``/``plant.g``/``rod_inertia``: a correction of the effective
length, ``joint_viscous.b``: the viscous value off, ``angle_offset``), and writes the
table: log, start, reference effects, workbench effects, agree?

"Agree" compares the three effects the reference decides (dry friction, quadratic drag,
a correction): the workbench names each one the reference finds and none it rejects
(an effect the reference calls contested counts either way). "Agree with the
alternatives" also lets an effect count either way that the workbench names as one
finding with what it found ("cannot be told apart from").

Run::

    nice -n 10 python analyses/real_verdicts.py [--reference reports/studies/real_reference.json]
        [--logs NAME ...] [--runs t0 start] [--out reports/studies/real_verdicts.json]
        [--reuse] [--force]

Each diagnose takes minutes; ``--reuse`` tabulates the diagnose JSON already written in
``reports/real_verdicts/`` (git-ignored; each beside a ``.run.json`` with its command,
return code, time and the commit of the code) and runs only those missing or made by
other workbench code. Every row
records the commit of the workbench that made its verdict.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
REFERENCE = ROOT / "reports" / "studies" / "real_reference.json"
OUT = ROOT / "reports" / "studies" / "real_verdicts.json"
WORK = ROOT / "reports" / "real_verdicts"
#: the logs: file under --data, column map for --columns, the authors' model
LOGS = {
    "rip_free_01": ("rotary-freeswing/rip_free_01.csv", "t=t,alpha=alpha",
                    "rotary-freeswing/authors-model.toml"),
    "rip_free_02": ("rotary-freeswing/rip_free_02.csv", "t=t,alpha=alpha",
                    "rotary-freeswing/authors-model.toml"),
    "multiarm_freeswing": ("multiarm-single-freeswing/SingleDataFreeSwing_1_Dt_0_0001.mat",
                           "t=Theta1.time,alpha=Theta1.signals.values",
                           "repo:workbench/data/multiarm_freeswing_authors.toml"),
}
#: a workbench name (effect or nominal value) -> the reference's effect
MAP = {"joint_coulomb": "dry_friction", "joint_stribeck": "dry_friction",
       "joint_quadratic_drag": "quadratic_drag", "plant.a": "a_correction",
       "plant.g": "a_correction", "rod_inertia": "a_correction",
       "joint_viscous.b": "viscous_off", "joint_viscous": "viscous_off",
       "angle_offset": "angle_offset"}
#: the effects "agree" is judged on
DECIDED = ("dry_friction", "quadratic_drag", "a_correction")


def _map(name: str) -> str:
    """A workbench name as the reference's effect (``other:NAME`` if it has none)."""
    return MAP.get(name, MAP.get(name.split(".")[0], f"other:{name}"))


def _names(v) -> list[str]:
    """Effect names from a list of strings or of dicts with ``name``/``effect``/
    ``candidate``."""
    out = []
    for x in v or []:
        if isinstance(x, str):
            out.append(x)
        elif isinstance(x, dict):
            n = x.get("name") or x.get("effect") or x.get("candidate")
            if n:
                out.append(str(n))
    return out


def read_verdict(d: dict) -> dict:
    """The verdict of a ``diagnose --json`` report, whatever its layout.

    Returns
    -------
    dict
        ``outcome`` ("found", "unexplained" or "nothing_missing"), ``headline``,
        ``named`` (the workbench's names, as it wrote them), ``effects`` (mapped onto
        the reference's names; an unmapped name as ``other:NAME``), ``alternatives``
        (the reference's names of what a finding cannot be told apart from, and
        ``alternatives_named`` as written), ``proposed``,
        ``unexplained``, ``start`` (what the report says about a start that is not
        free, if anything), ``t_range`` [s] of the data the loop ran on.

    Raises
    ------
    ValueError
        A JSON without a ``verdict`` object.
    """
    v = d.get("verdict")
    if not isinstance(v, dict):
        raise ValueError(f"no 'verdict' object in the report (keys {sorted(d)}); expected "
                         f"the JSON of workbench diagnose --json")
    named = _names(v.get("missing"))
    for k in ("findings", "added"):
        named += [n for n in _names(v.get(k)) if n not in named]
    unexpl = bool(v.get("unexplained"))
    outcome = v.get("outcome")
    if not outcome:
        outcome = "found" if named else ("unexplained" if unexpl else "nothing_missing")
    headline = v.get("headline") or str(v.get("reason", "")).split(";")[0]
    effects = sorted({_map(n) for n in named})
    # what a finding "cannot be told apart from" on these data
    alts = []
    for f in v.get("findings") or []:
        if isinstance(f, dict):
            alts += [a for a in f.get("cannot_be_told_apart_from") or [] if a not in alts]
    alternatives = sorted({_map(n) for n in alts} - set(effects))
    start = {}
    for src in (d, v, d.get("measurement") or {}):
        for k, val in src.items():
            if any(w in k for w in ("free_start", "not_free", "release", "start_", "trim")) \
                    and k not in ("t_start",):
                start[k] = val
    meas = d.get("measurement") or {}
    return {"outcome": outcome, "headline": headline, "named": named, "effects": effects,
            "alternatives": alternatives, "alternatives_named": alts,
            "proposed": _names(v.get("proposed")), "unexplained": unexpl, "start": start,
            "t_range": [meas.get("t_start"), meas.get("t_end")]}


def agree(reference: dict, contested: set, effects: list[str]) -> tuple[bool, list[str]]:
    """Whether the workbench's effects agree with the reference on :data:`DECIDED`, and
    the differences in words."""
    diffs = []
    for e in DECIDED:
        ref, wb = bool(reference.get(e)), e in effects
        if ref != wb and e not in contested:
            diffs.append(f"{e}: reference {'yes' if ref else 'no'}, workbench "
                         f"{'yes' if wb else 'no'}")
    return not diffs, diffs


def _workbench() -> list[str]:
    exe = Path(sys.executable).parent / "workbench"
    if exe.is_file():
        return [str(exe)]
    found = shutil.which("workbench")
    if not found:
        raise SystemExit("real_verdicts: no 'workbench' command beside this Python or on "
                         "PATH; expected the workbench installed (pip install -e .)")
    return [found]


def _git(*args) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _same_code(commit: str | None) -> bool:
    """Whether the workbench package (and its build file) at ``commit`` is the one checked
    out now."""
    if not commit:
        return False
    try:
        return subprocess.run(["git", "diff", "--quiet", commit, "HEAD", "--", "workbench",
                               "pyproject.toml"], cwd=ROOT, capture_output=True).returncode == 0
    except OSError:
        return False


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def dumps(study: dict) -> str:
    """JSON text, one line per top-level key and per row."""
    parts = []
    for k, v in study.items():
        if k == "rows":
            body = ",\n".join("  " + json.dumps(r, allow_nan=False) for r in v)
            parts.append(f' "rows": [\n{body}\n ]')
        else:
            parts.append(f" {json.dumps(k)}: {json.dumps(v, allow_nan=False)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def run_diagnose(log: Path, columns: str, params: Path, out_json: Path,
                 time_range: str | None, timeout: float) -> dict:
    """One ``workbench diagnose --auto`` under ``nice -n 10``; returns the command, its
    return code, wall time and the last lines of its output."""
    cmd = ["nice", "-n", "10", *_workbench(), "diagnose", str(log), "--columns", columns,
           "--params", str(params), "--auto", "--json", str(out_json), "--no-progress",
           "--jobs", "1", "--force"]
    if time_range:
        cmd += ["--time-range", time_range]
    t0 = time.perf_counter()
    sha = _git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        rc, text = p.returncode, p.stdout + p.stderr
    except subprocess.TimeoutExpired as exc:
        rc, text = None, f"timed out after {timeout:g} s: {exc}"
    info = {"command": "workbench " + " ".join(cmd[4:]), "returncode": rc,
            "wall_s": time.perf_counter() - t0, "tail": text.strip().splitlines()[-3:],
            "commit": sha, "dirty": dirty, "time_range": time_range}
    write_atomic(_sidecar(out_json), json.dumps(info, indent=1) + "\n")
    return info


def _sidecar(out_json: Path) -> Path:
    """Where the record of a diagnose run (command, return code, time, commit) is kept."""
    return out_json.with_name(out_json.stem + ".run.json")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", default=str(REFERENCE),
                    help="the reference study (analyses/real_reference.py's JSON)")
    ap.add_argument("--logs", nargs="+", default=None, metavar="NAME",
                    help=f"the logs (default: those of the reference among {list(LOGS)})")
    ap.add_argument("--runs", nargs="+", default=["t0", "start"], choices=["t0", "start"],
                    help="t0: the whole log; start: from the reference's free start")
    ap.add_argument("--data", default=str(DATA), help="folder of the real logs")
    ap.add_argument("--work", default=str(WORK),
                    help="folder of the diagnose JSON reports (git-ignored)")
    ap.add_argument("--reuse", action="store_true",
                    help="tabulate the diagnose reports already in --work (made for the same "
                         "time range on a clean checkout of the same workbench code), run the "
                         "others")
    ap.add_argument("--timeout", type=float, default=5400.0,
                    help="seconds one diagnose may take")
    ap.add_argument("--out", default=str(OUT), help="the table's study JSON")
    ap.add_argument("--force", action="store_true", help="replace --out if it exists")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.force:
        ap.error(f"{out} exists; expected --force to replace it, or another --out")
    if args.timeout <= 0:
        ap.error(f"--timeout {args.timeout:g}; expected seconds > 0")
    try:
        ref = json.loads(Path(args.reference).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        ap.error(f"--reference {args.reference!r}: {exc}; expected the JSON of "
                 f"analyses/real_reference.py")
    if ref.get("study") != "real_reference":
        ap.error(f"--reference {args.reference!r} is a {ref.get('study')!r} study; expected "
                 f"real_reference")
    refs = {r["name"]: r for r in ref.get("logs", []) if r["name"] in LOGS}
    names = args.logs or list(refs)
    for n in names:
        if n not in refs:
            ap.error(f"--logs {n!r}: not in the reference study (it has {list(refs)})")
    data = Path(args.data)
    if not data.is_dir():
        ap.error(f"--data {str(data)!r} is not a folder; expected ../shared/data")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    t_all = time.perf_counter()
    for name in names:
        f, cols, prm = LOGS[name]
        prm = ROOT / prm[5:] if prm.startswith("repo:") else data / prm
        r = refs[name]
        fs = float(r["start"]["free_start"])
        t_first, t_last = r["t_range"]
        for run in args.runs:
            rng = None if run == "t0" else f"{fs:.3f}:{t_last:g}"
            if run == "start" and fs <= t_first:
                continue        # the free start is the first sample: the same run as t0
            j = work / f"{name}.{run}.json"
            info = None
            if args.reuse:
                try:
                    info = json.loads(_sidecar(j).read_text())
                except (OSError, json.JSONDecodeError):
                    info = None
                if info is not None and (info.get("time_range") != rng or info.get("dirty")
                                         or not _same_code(info.get("commit"))):
                    info = None         # another start or other code: run it again
            if info is None:
                print(f"{name} ({run}{', ' + rng if rng else ''}): diagnose ...", flush=True)
                info = run_diagnose(data / f, cols, prm, j, rng, args.timeout)
            row = {"log": name, "run": run, "time_range": rng or f"{t_first:g}:{t_last:g}",
                   "reference": r["verdict"]["effects"],
                   "reference_contested": sorted(k for k, e in r["verdict"]["evidence"].items()
                                                 if e.get("contested")),
                   **{k: info.get(k) for k in ("command", "returncode", "wall_s", "commit",
                                                "dirty")}}
            try:
                wb = read_verdict(json.loads(j.read_text()))
            except (OSError, json.JSONDecodeError, ValueError) as exc:
                row.update(outcome="error", headline=f"{exc}", named=[], effects=[],
                           agree=False, differences=["no verdict"], tail=info.get("tail"))
                rows.append(row)
                print(f"  no verdict: {exc}; {' | '.join(info.get('tail') or [])}", flush=True)
                continue
            ok, diffs = agree(row["reference"], set(row["reference_contested"]),
                              wb["effects"])
            ok_alt, _ = agree(row["reference"], set(row["reference_contested"]) |
                              set(wb["alternatives"]), wb["effects"])
            row.update(outcome=wb["outcome"], headline=wb["headline"], named=wb["named"],
                       effects=wb["effects"], alternatives=wb["alternatives_named"],
                       agree_with_alternatives=ok_alt, proposed=wb["proposed"],
                       unexplained=wb["unexplained"], start_report=wb["start"],
                       ran_on=wb["t_range"], agree=ok, differences=diffs)
            rows.append(row)
            print(f"  {wb['outcome']}: {wb['headline']} -> workbench {wb['effects']}, "
                  f"reference {[k for k, v in row['reference'].items() if v]}: "
                  f"{'agree' if ok else 'disagree: ' + '; '.join(diffs)}", flush=True)
    command = "python analyses/real_verdicts.py" + (
        "" if (argv if argv is not None else sys.argv[1:]) == [] else " " + " ".join(
            argv if argv is not None else sys.argv[1:]))
    study = {"study": "real_verdicts", "command": command,
             "seed": "none (diagnose draws no random numbers)",
             "commits": dict(Counter(r["commit"] for r in rows)),
             "settings": {"reference": str(args.reference),
                          "reference_commits": ref.get("commits"), "decided": list(DECIDED),
                          "map": MAP, "reused": args.reuse},
             "wall_s": time.perf_counter() - t_all, "rows": rows,
             "agree": sum(bool(r["agree"]) for r in rows),
             "agree_with_alternatives": sum(bool(r.get("agree_with_alternatives"))
                                            for r in rows), "total": len(rows)}
    write_atomic(out, dumps(study))
    dirty = any(r.get("dirty") for r in rows)
    print(f"wrote {out}: {study['agree']} of {study['total']} agree (workbench at "
          f"{study['commits']}{'; uncommitted changes' if dirty else ''})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
