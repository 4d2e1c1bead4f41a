"""The tables of docs/trust.md, generated from the committed studies in reports/studies/.

Nothing on that page is typed by hand: every rate, interval and count comes from a study
JSON that records the command that made it, its seed and the commit of the code
(``analyses/commit_study.py`` puts a study there). The docs build calls :func:`render`
through ``docs/hooks.py`` for each marker ``<!-- studies: KIND -->`` of a page; run as a
script it prints the same Markdown, so the tables can be read without mkdocs::

    python docs/gen_trust.py [--home reports/studies] [--kind ident_calibration]

Only the standard library is used: the page builds without importing the workbench.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HOME = ROOT / "reports" / "studies"

#: the kinds of run of the calibration, in words
KIND_NAMES = {"hanging": "Hanging pendulum, open loop (carriage under a rich input)",
              "freeswing": "Free swing (carriage at rest)",
              "upright_none": "Balancing, no disturbance compensation",
              "upright_observer": "Balancing, observer-based compensation"}
#: the studies this page knows, and how to make one
MAKE = {"ident_calibration": "nice -n 10 python analyses/ident_calibration.py --workers 2 "
                             "--out reports/ident-calibration",
        "ident_confusion": "nice -n 10 python analyses/ident_confusion.py "
                           "--out reports/ident_confusion.json",
        "foreign_corpus": "nice -n 10 python analyses/foreign_corpus.py "
                          "--out reports/foreign-corpus"}
TITLES = {"ident_calibration": "calibration of `diagnose --auto`",
          "ident_confusion": "confusion matrix of the ranking",
          "foreign_corpus": "`diagnose` on logs as other tools write them"}
#: the corpus's parts in words
PARTS = {"tuning": "Tuning part (the cases the code may be tuned on)",
         "held_out": "Held-out part (never used for tuning)"}
#: the failure lists of a corpus study in words
FAILURES = {"internal_error": "internal error", "no_log": "no log (the simulated rig lost the pendulum or cannot simulate the fault)",
            "runner_error": "the corpus script failed",
            "refused": "refused as input", "noise_outside_10pct": "noise level off by > 10 %",
            "false_discovery": "false discovery", "unexplained_on_null":
            "unexplained misfit claimed on a null case", "not_detected": "fault not found",
            "print_json_disagree": "printed verdict and JSON disagree"}


def load(home: Path = HOME) -> list[tuple[str, dict]]:
    """Every study in ``home`` as (file name without ``.json``, its JSON), by name.

    Raises
    ------
    ValueError
        A file that is not valid JSON, or records no ``study`` kind.
    """
    out = []
    for p in sorted(Path(home).glob("*.json")):
        try:
            s = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p}: {exc}; expected a study's JSON") from None
        if s.get("study") not in MAKE:
            raise ValueError(f"{p}: study kind {s.get('study')!r}; expected one of "
                             f"{sorted(MAKE)} (analyses/commit_study.py writes them)")
        out.append((p.stem, s))
    return out


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f} %"


def _code(s: str) -> str:
    return "`" + s.replace("`", "'") + "`"


def _commits(study: dict) -> str:
    c = study.get("commits")
    runs = study.get("runs") or []
    if not c and runs and isinstance(runs[0], dict):    # a script's JSON, not compacted
        c = {}
        for r in runs:
            k = r.get("commit") or "not recorded"
            c[k] = c.get(k, 0) + 1
    if not c:
        c = {study.get("settings", {}).get("commit", "not recorded"): None}
    return ", ".join(f"{_code(k)}" + (f" ({n} runs)" if n is not None and len(c) > 1 else "")
                     for k, n in c.items())


def provenance(name: str, study: dict) -> str:
    """Where a study came from: its file, command(s), seed, commit(s), time."""
    st = study.get("settings", {})
    lines = [f"- file: `reports/studies/{name}.json`",
             f"- command: {_code(study.get('command') or st.get('command') or 'not recorded')}"]
    for part in st.get("merged_from") or []:
        lines.append(f"    - part {_code(Path(part['file']).name)}: "
                     f"{_code(part.get('command') or 'command not recorded')}, commit "
                     f"{_code(str(part.get('commit')))}, {part.get('kept')} of its "
                     f"{part.get('runs')} runs kept")
    lines.append(f"- seed: {study.get('seed', st.get('seed'))}; code: {_commits(study)}")
    if study.get("wall_s") is not None:
        lines.append(f"- computing time: {study['wall_s'] / 60:.1f} min"
                     + (" (the parts' sum)" if st.get("merged_from") else ""))
    if study.get("planned_runs") is not None:
        made = len(study.get("runs", []))
        lines.append(f"- runs: {made} of {study['planned_runs']} planned"
                     + (" (cut short: the k / n columns count the runs made)"
                        if study.get("cut_short") else ""))
    rc = study.get("rechecked")
    if isinstance(rc, list):   # the script's own JSON, not compacted
        rc = {"count": len(rc), "same": sum(bool(x["same"]) for x in rc),
              "changed": [x for x in rc if not x["same"]]}
    if rc and rc.get("count"):
        lines.append(f"- made again by a later part: {rc['count']} runs, {rc['same']} with "
                     f"the same verdict")
        for x in rc.get("changed", []):
            b, a = x["before"], x["after"]
            lines.append(f"    - seed {x['seed']} ({x['kind']}, {x['row']}): "
                         f"{', '.join(b['missing']) or 'nothing'}"
                         f"{' + unexplained' if b.get('unexplained') else ''} "
                         f"({b['commit']}) -> {', '.join(a['missing']) or 'nothing'}"
                         f"{' + unexplained' if a.get('unexplained') else ''} "
                         f"({a['commit']})")
    return "\n".join(lines)


def _cal_row(r: dict) -> str:
    fdr = r["rate"] == "false discovery"
    n = r["runs"]
    target = ("met" if r["target_met"] else "missed") if n else (
        "not excited" if r.get("judged", r.get("made")) else "-")
    if n and not fdr and "pooled" not in r["truth"]:
        target += " (point)"
    cells = [r["truth"], r["rate"],
             "" if fdr else f"{r.get('excited', n)} of {r.get('judged', r.get('made', n))}",
             f"{r['count']} of {n}", _pct(r["value"]) if n else "-",
             f"{_pct(r['ci_low'])[:-2]}-{_pct(r['ci_high'])}" if n else "-",
             (("<= " if fdr else ">= ") + _pct(r["bound"])) if n else "-", target,
             "" if fdr else f"{r.get('found_all', '')} of {r.get('made', '')}",
             str(r.get("other_named", "")), str(r.get("unexplained_too", "")),
             str(r.get("no_log", "")), str(r.get("errors", "")),
             "..".join(map(str, r.get("samples", [])))]
    return "| " + " | ".join(cells) + " |"


def calibration(name: str, study: dict) -> str:
    """One calibration study: its provenance and a table per kind of run."""
    out = [f"### Study `{name}`", "", provenance(name, study), ""]
    kinds = list(dict.fromkeys(r["kind"] for r in study["rows"]))
    for kind in kinds:
        out += [f"**{KIND_NAMES.get(kind, kind)}** (`{kind}`)", "",
                "| truth | rate | excited | k / n | rate | 95 % CI | one-sided bound | "
                "target | found, all runs | other named | unexpl. too | no log | errors | "
                "samples |",
                "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | "
                "--- | --- |"]
        out += [_cal_row(r) for r in study["rows"] if r["kind"] == kind]
        out.append("")
    return "\n".join(out)


def confusion(name: str, study: dict) -> str:
    """One confusion study: provenance, hidden effect -> ranked first, noise-only runs."""
    out = [f"### Study `{name}`", "", provenance(name, study), ""]
    st = study.get("settings", {})
    out += [f"Hanging runs of {st.get('duration', '?')} s sampled every {st.get('dt', '?')} s "
            f"under a multisine; the model lacks the hidden effect.", "",
            "| hidden effect | magnitude | seed | ranked first | one finding with | found |",
            "| --- | --- | --- | --- | --- | --- |"]
    for r in study["records"]:
        out.append(f"| `{r['hidden']}` | {r['magnitude']} | {r['seed']} | "
                   f"`{r['ranked_first']}` | {', '.join(r.get('collinear_with', [])) or '-'} | "
                   f"{'yes' if r['correct'] else 'no'} |")
    lo, hi = study["false_discovery_ci95"]
    fd = study["noise_only"]
    k = sum(bool(f["significant"]) for f in fd)
    out += ["", f"Right answer: {study['correct']} of {study['total']} (for an effect no "
            f"data can reveal, such as `position_offset`, \"nothing\" is the right answer).",
            "", f"Noise-only runs (the model is the truth) with a significant candidate: "
            f"{k} of {len(fd)} (95 % CI {_pct(lo)[:-2]}-{_pct(hi)}).", ""]
    return "\n".join(out)


def _corpus_cells(r: dict) -> list[str]:
    b = r.get("fd_bound")
    lo_hi = r.get("noise_ratio") or []
    return [str(r["cases"]), str(r["internal_errors"]), str(r["refused"]),
            f"{r['fd']} of {r['null']}", "-" if b is None else f"<= {_pct(b)}",
            str(r["unexplained_null"]), f"{r['detected']} of {r['faulty']}",
            "-" if r.get("excited") is None else f"{r['detected_excited']} of {r['excited']}",
            str(r["wrong_named"]),
            f"{r['noise_within']} of {r['channels']}",
            "..".join(f"{x:.3g}" for x in lo_hi) or "-", str(r["disagree"])]


_CORPUS_HEAD = ("| errors | refused | false discoveries | one-sided bound | unexplained on "
                "null | detected | detected, excited | wrong named | noise within 10 % | "
                "noise ratio | print vs JSON disagree |")


def corpus(name: str, study: dict) -> str:
    """One corpus study: provenance, per part a table per kind and one per variant, and
    the failing cases by id."""
    out = [f"### Study `{name}`", "", provenance(name, study)]
    if study.get("cpu_s") is not None:
        out.append(f"- diagnose CPU time: {study['cpu_s'] / 60:.1f} min")
    out.append("")
    summ = study["summary"]
    for part, rows in summ["parts"].items():
        out += [f"**{PARTS.get(part, part)}**", "",
                "| kind | cases " + _CORPUS_HEAD,
                "| --- " * 14 + "|"]
        out += ["| " + " | ".join([r["kind"], *_corpus_cells(r)]) + " |" for r in rows]
        out += ["", "By variant (every kind together):", "",
                "| variant | value | cases " + _CORPUS_HEAD, "| --- " * 15 + "|"]
        out += ["| " + " | ".join([r["variant"], str(r["value"]), *_corpus_cells(r)]) + " |"
                for r in summ["variants"][part]]
        out.append("")
    out += ["The failing cases (ids of the study's JSON):", ""]
    errors = study.get("errors") or {}
    for k, ids in summ["failures"].items():
        out.append(f"- {FAILURES.get(k, k)}: {', '.join(f'`{i}`' for i in ids) or 'none'}")
        if k in ("internal_error", "refused", "no_log"):
            out += [f"    - `{i}`: {_code(errors[i])}" for i in ids if errors.get(i)]
    return "\n".join(out) + "\n"


def index(studies: list[tuple[str, dict]]) -> str:
    """Every committed study, one line each."""
    if not studies:
        return "No study is committed yet.\n"
    out = ["| file | study | command | seed | code |", "| --- | --- | --- | --- | --- |"]
    for name, s in studies:
        out.append(f"| `reports/studies/{name}.json` | {TITLES[s['study']]} | "
                   f"{_code(s.get('command') or 'not recorded')} | {s.get('seed')} | "
                   f"{_commits(s)} |")
    return "\n".join(out) + "\n"


def render(kind: str, home: Path = HOME) -> str:
    """The Markdown for a marker ``<!-- studies: KIND -->``: every committed study of that
    kind, or ``index`` (a list of all of them).

    Raises
    ------
    ValueError
        An unknown kind, or a study file that cannot be read.
    """
    studies = load(home)
    if kind == "index":
        return index(studies)
    if kind not in MAKE:
        raise ValueError(f"<!-- studies: {kind} -->: expected one of "
                         f"{sorted(MAKE) + ['index']}")
    mine = [(n, s) for n, s in studies if s["study"] == kind]
    if not mine:
        return (f"!!! note \"No {TITLES[kind]} is committed yet\"\n"
                f"    Make one with `{MAKE[kind]}`, then put it here with "
                f"`python analyses/commit_study.py` and its JSON.\n")
    fn = {"ident_calibration": calibration, "ident_confusion": confusion,
          "foreign_corpus": corpus}[kind]
    return "\n".join(fn(n, s) for n, s in mine)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--home", default=str(HOME), help="folder of the study JSON files")
    ap.add_argument("--kind", choices=[*MAKE, "index"], default=None,
                    help="one kind of study (default: the index and every kind)")
    args = ap.parse_args(argv)
    try:
        for k in [args.kind] if args.kind else ["index", *MAKE]:
            print(render(k, Path(args.home)))
    except ValueError as exc:
        ap.error(str(exc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
