"""Put a study's results into the committed home of study results, ``reports/studies/``.

A study script (``ident_calibration.py``, ``ident_confusion.py``, ``foreign_corpus.py``,
``encoder_sweep.py``) writes its whole JSON under ``reports/``, which git ignores. This
script keeps what the documentation's tables need, compactly (the settings, the summary
rows, and per run or corpus case its seed, row, verdict and commit, one line each; for
the encoder study per sensor setting its medians, quartiles, per-seed errors and
verdicts, one line each) and writes ``reports/studies/NAME.json``, which git keeps.
``docs/gen_trust.py`` makes the tables of ``docs/trust.md`` and ``docs/gp.md`` from
these files.

Every committed study records the command that made it, its seed and the commit of the
code (per run, and per part of a study assembled by ``--merge``). A study older than that
record needs them given: ``--command '...'`` and ``--commit SHA``.

Run: ``python analyses/commit_study.py reports/ident-calibration.json [--name NAME]
[--command '...'] [--commit SHA] [--force]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HOME = ROOT / "reports" / "studies"

#: the fields kept of each run of a calibration study, in this order
RUN_COLUMNS = ("seed", "kind", "row", "status", "missing", "unexplained", "commit")
#: the fields kept of each case of the foreign-log corpus (``analyses/foreign_corpus.py``)
CASE_COLUMNS = ("id", "seed", "group", "kind", "fault", "held_out", "writer", "decimals",
                "layout", "time_mode", "rate_hz", "duration_s", "release_s", "resampled",
                "status", "exit", "internal_error", "outcome", "missing", "unexplained",
                "agree", "false_discovery", "detected", "excited", "noise_ratio_alpha",
                "noise_ratio_x", "cpu_s", "commit")


def _case_row(r: dict) -> list:
    """A corpus case's compact row (:data:`CASE_COLUMNS`)."""
    v = r.get("verdict") or {}
    nr = r.get("noise_ratio") or {}
    flat = {**r, "outcome": v.get("outcome"), "missing": sorted(r.get("missing") or []),
            "unexplained": bool(r.get("unexplained")),
            "excited": (r.get("oracle") or {}).get("excited"),
            "noise_ratio_alpha": nr.get("alpha"), "noise_ratio_x": nr.get("x")}
    for k in ("duration_s", "release_s", "cpu_s", "noise_ratio_alpha", "noise_ratio_x"):
        if isinstance(flat.get(k), float):
            flat[k] = round(flat[k], 4)
    return [flat.get(c) for c in CASE_COLUMNS]


def kind_of(study: dict) -> str:
    """``"ident_calibration"`` or ``"ident_confusion"``, from the record or the shape."""
    if study.get("study"):
        return study["study"]
    if "rows" in study and "runs" in study:
        return "ident_calibration"
    if "records" in study and "noise_only" in study:
        return "ident_confusion"
    raise ValueError("not a study this script knows: expected the JSON of "
                     "analyses/ident_calibration.py (keys settings, runs, rows), of "
                     "analyses/ident_confusion.py (keys settings, records, noise_only), "
                     "of analyses/foreign_corpus.py (study foreign_corpus) or of "
                     "analyses/encoder_sweep.py (study encoder_sweep)")


#: per row of an encoder-study point: the median max tracking error [m], its 25 % and
#: 75 % quantiles, the seeds it is over, the median RMS error [m] and the GP's median
#: error against the true friction at |alpha_dot| < 0.3 rad/s [rad/s^2]
SWEEP_ROW = ("max", "q25", "q75", "n", "rms", "gp_rmse_slow")


def _sweep_point(p: dict) -> dict:
    """One point of an encoder study, compact (already compact: as it is)."""
    if "rows" in p:
        return p
    rows = {}
    for row, t in p["table"].items():
        sp = (p.get("spread") or {}).get(row) or {}
        q = (sp.get("max_tracking_error") or {}).get("q25_q75") or [None, None]
        n = (sp.get("max_tracking_error") or {}).get("n", 0)
        rows[row] = [t.get("max_tracking_error"), q[0], q[1], n,
                     t.get("rms_tracking_error"), t.get("gp_rmse_slow_vs_true")]
    lf = p.get("law_fit") or {}
    return {"name": p["name"], "dimension": p["dimension"], "value": p["value"],
            "sensors": p["sensors"], "best_pipeline": p["best_pipeline"],
            "rows": rows,
            "per_seed_max_error": {row: [e for _, e in sorted(v)]
                                   for row, v in p.get("per_seed_max_error", {}).items()},
            "verdicts": {pl: [v["below_observer_percent"], v["above_oracle_percent"],
                              v["meets_claim"]] for pl, v in p["verdicts"].items()},
            "law_fit": {k: lf.get(k) for k in ("viscous", "coulomb", "epsilon", "q_r",
                                               "tau_rmse_slow", "tau_coverage_2sigma",
                                               "true_law")} if lf else None,
            "failed": len(p.get("failed") or []), "runtime_s": p.get("runtime_s")}


def _row_label(r: dict) -> str:
    """A calibration run's row in words (as ``ident_calibration._what``)."""
    if r.get("outside"):
        return f"outside {r['outside']}"
    if r.get("wrong"):
        return f"wrong {r['wrong'][0]} x{r['wrong'][1]:g}"
    if r.get("range"):
        return "null (range)"
    if r.get("hidden") is None:
        return "null"
    return f"{r['hidden']}[{['clear', 'subtle'][r['magnitude']]}]"


def compact(study: dict, source: str, command: str | None = None,
            commit: str | None = None) -> dict:
    """The compact form of a study's JSON.

    Parameters
    ----------
    study : dict
        The JSON a study script wrote (or a compact study, which is returned as it is
        apart from ``command`` and ``commit`` when given).
    source : str
        Where it was read from (recorded).
    command, commit : str, optional
        The command and the code's commit, for a study that does not record them.

    Returns
    -------
    dict
        ``study`` (its kind), ``source``, ``command``, ``seed``, ``commits`` (runs per
        commit), ``settings`` and the kind's results (an encoder study:
        ``points``, one per sensor setting, each row as :data:`SWEEP_ROW`).

    Raises
    ------
    ValueError
        Not a known study; no command or no commit recorded nor given; a command or a
        commit given that contradicts the one recorded.
    """
    kind = kind_of(study)
    settings = dict(study.get("settings", {}))
    rec_cmd = study.get("command") or settings.get("command")
    if command and rec_cmd and command != rec_cmd:
        raise ValueError(f"--command {command!r}, but the study records {rec_cmd!r}; "
                         f"expected no --command")
    command = rec_cmd or command
    if not command:
        raise ValueError("the study does not record the command that made it; expected "
                         "--command '...'")
    seed = settings.get("seed")
    out = {"study": kind, "source": source, "command": command,
           "seed": study.get("seed") if seed is None else seed}
    if kind == "ident_calibration":
        runs = study["runs"]
        if runs and isinstance(runs[0], list):       # already compact
            cols = study.get("run_columns", list(RUN_COLUMNS))
            runs = [dict(zip(cols, r)) for r in runs]
        else:
            runs = [{"seed": r["seed"], "kind": r["kind"], "row": _row_label(r),
                     "status": r["status"], "missing": sorted(r.get("missing") or []),
                     "unexplained": bool(r.get("unexplained")),
                     "commit": r.get("commit") or settings.get("commit")} for r in runs]
        missing_commit = [r["seed"] for r in runs if not r["commit"]
                          or r["commit"] == "unknown"]
        if missing_commit and not commit:
            raise ValueError(f"{len(missing_commit)} runs (seeds {missing_commit[:5]}...) do "
                             f"not record their commit; expected --commit SHA")
        for r in runs:
            if not r["commit"] or r["commit"] == "unknown":
                r["commit"] = commit
        rc = study.get("rechecked", [])
        if isinstance(rc, list):
            rc = {"count": len(rc), "same": sum(bool(x["same"]) for x in rc),
                  "changed": [{"seed": x["seed"], "kind": x["kind"], "row": x["row"],
                               "before": x["before"], "after": x["after"]}
                              for x in rc if not x["same"]]}
        out.update(commits=dict(Counter(r["commit"] for r in runs)), settings=settings,
                   wall_s=study.get("wall_s"), cut_short=study.get("cut_short"),
                   planned_runs=study.get("planned_runs"), rechecked=rc,
                   rows=study["rows"], run_columns=list(RUN_COLUMNS),
                   runs=[[r[c] for c in RUN_COLUMNS] for r in runs])
    elif kind == "ident_confusion":
        rec_commit = study.get("commits") or settings.get("commit")
        if not rec_commit and not commit:
            raise ValueError("the study does not record its commit; expected --commit SHA")
        n = len(study["records"]) + len(study["noise_only"])
        out.update(commits=rec_commit if isinstance(rec_commit, dict)
                   else {rec_commit or commit: n},
                   settings=settings, wall_s=study.get("wall_s"),
                   records=study["records"], noise_only=study["noise_only"],
                   correct=study["correct"], total=study["total"],
                   false_discovery_rate=study["false_discovery_rate"],
                   false_discovery_ci95=study["false_discovery_ci95"])
    elif kind == "foreign_corpus":
        cases = study.get("cases")
        if cases is None:                              # already compact
            cols = study.get("run_columns", list(CASE_COLUMNS))
            rows = study["runs"]
            commits = [dict(zip(cols, r)).get("commit") for r in rows]
        else:
            rows = [_case_row({**r, "commit": r.get("commit") or settings.get("commit")})
                    for r in cases]
            commits = [r[CASE_COLUMNS.index("commit")] for r in rows]
        if any(not c or c == "unknown" for c in commits):
            raise ValueError("cases without their commit; expected a study of "
                             "analyses/foreign_corpus.py, which records it")
        # the failing cases' messages (internal errors, refusals), for the docs
        errors = study.get("errors")
        if errors is None:
            errors = {r["id"]: (r.get("error") or "")[-300:] for r in cases
                      if r.get("internal_error")
                      or r.get("status") in ("refused", "no log", "runner error")}
        out.update(commits=dict(Counter(commits)), settings=settings,
                   wall_s=study.get("wall_s"), cpu_s=study.get("cpu_s"),
                   planned_runs=study.get("planned_cases", study.get("planned_runs")),
                   summary=study["summary"], errors=errors,
                   run_columns=list(CASE_COLUMNS), runs=rows)
    elif kind == "encoder_sweep":
        c = study.get("commit") or commit
        if not c or c == "unknown" or "dirty" in c:
            raise ValueError(f"the study records commit {c!r}: made from code no commit "
                             f"holds; expected a study run on a clean checkout")
        pts = [_sweep_point(p) for p in study["points"]]
        seeds = study.get("seeds") or study["settings"]["seeds"]
        out.update(commits=study.get("commits") or {c: len(pts) * len(seeds)},
                   settings={**settings, "seeds": seeds,
                             "claim": study.get("claim") or settings.get("claim"),
                             "realistic_counts": settings.get("realistic_counts", 40000)},
                   wall_s=study.get("wall_s"),
                   from_resolution=study["from_resolution"], point_columns=list(SWEEP_ROW),
                   points=pts)
    elif kind == "hostile_inputs":
        rec_commit = settings.get("commit")
        if (not rec_commit or rec_commit == "unknown") and not commit:
            raise ValueError("the run does not record a clean checkout's commit; run it "
                             "from a clean work tree, or give --commit SHA")
        rec_commit = commit if not rec_commit or rec_commit == "unknown" else rec_commit
        settings["commit"] = rec_commit
        out.update(commits={rec_commit: len(study["cases"])}, settings=settings,
                   wall_s=study.get("wall_s"), counts=study["counts"], cases=study["cases"])
    else:
        raise ValueError(f"study kind {kind!r} has no compact form; expected "
                         f"ident_calibration, ident_confusion, foreign_corpus, "
                         f"encoder_sweep or hostile_inputs")
    return out


def dumps(study: dict) -> str:
    """JSON text, one line per row and per run (small diffs, readable); a non-finite
    number is written as null, as the study scripts write it."""
    from workbench.files import to_jsonable

    study = to_jsonable(study)
    parts = []
    for k, v in study.items():
        if k in ("rows", "runs", "records", "noise_only", "points", "cases") \
                and isinstance(v, list):
            body = ",\n".join("  " + json.dumps(x, separators=(", ", ": "), allow_nan=False)
                              for x in v)
            parts.append(f" {json.dumps(k)}: [\n{body}\n ]")
        else:
            parts.append(f" {json.dumps(k)}: {json.dumps(v, allow_nan=False)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", help="a study's JSON, as its script wrote it")
    ap.add_argument("--name", default=None,
                    help="file name in reports/studies/ (default: the JSON's own name)")
    ap.add_argument("--command", default=None,
                    help="the command that made the study, if it does not record it")
    ap.add_argument("--commit", default=None,
                    help="the commit of the code that made it, if it does not record it")
    ap.add_argument("--home", default=str(HOME), help=argparse.SUPPRESS)
    ap.add_argument("--force", action="store_true",
                    help="replace a committed study of that name")
    args = ap.parse_args(argv)
    src = Path(args.study)
    try:
        study = json.loads(src.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        ap.error(f"{src}: {exc}; expected a study's JSON")
    name = (args.name or src.stem).removesuffix(".json")
    if not name or "/" in name or name.startswith("."):
        ap.error(f"--name {args.name!r}; expected a plain file name")
    out = Path(args.home) / f"{name}.json"
    if out.exists() and not args.force:
        ap.error(f"{out} exists (a committed study); expected another --name, or --force "
                 f"to replace it")
    try:
        rel = str(src.resolve().relative_to(ROOT))
    except ValueError:
        rel = str(src)
    try:
        data = compact(study, rel, args.command, args.commit)
    except (ValueError, KeyError) as exc:
        ap.error(f"{src}: {exc}")
    from workbench.files import atomic_write_text

    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, dumps(data))
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB): {data['study']}, command "
          f"{data['command']!r}, commits {data['commits']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
