"""The tables of docs/trust.md and docs/gp.md, generated from the committed studies in
reports/studies/.

Nothing on that page is typed by hand: every rate, interval and count comes from a study
JSON that records the command that made it, its seed and the commit of the code
(``analyses/commit_study.py`` puts a study there). The docs build calls :func:`render`
through ``docs/hooks.py`` for each marker ``<!-- studies: KIND -->`` of a page; run as a
script it prints the same Markdown, so the tables can be read without mkdocs::

    python docs/gen_trust.py [--home reports/studies] [--kind ident_calibration]

A kind may name one part of its study: ``<!-- studies: encoder_sweep-noise -->`` is the
noise table of the encoder study (:data:`MARKER_PARTS`).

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
                          "--out reports/foreign-corpus",
        "encoder_sweep": "nice -n 10 python analyses/encoder_sweep.py --seeds 10",
        "real_reference": "nice -n 10 python analyses/real_reference.py",
        "real_verdicts": "nice -n 10 python analyses/real_verdicts.py",
        "hostile_inputs": "nice -n 10 python analyses/hostile_inputs.py "
                          "--study reports/hostile_inputs.json",
        "heldout_short": "nice -n 10 python analyses/heldout_short.py"}
TITLES = {"ident_calibration": "calibration of `diagnose --auto`",
          "ident_confusion": "confusion matrix of the ranking",
          "foreign_corpus": "`diagnose` on logs as other tools write them",
          "encoder_sweep": "encoder study of the GP pipelines (docs/gp.md)",
          "real_reference": "independent reference analysis of the real logs",
          "real_verdicts": "the verdict on the real logs against the reference",
          "hostile_inputs": "run of the hostile inputs",
          "heldout_short": "held-out designs on 5 s free swings"}
#: the studies whose script writes its compact JSON into the home itself
SELF_HOMED = ("real_reference", "real_verdicts", "heldout_short")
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
#: the parts of a study a marker ``<!-- studies: KIND-PART -->`` can name
MARKER_PARTS = {"encoder_sweep": ("headline", "encoders", "noise", "resolution", "law")}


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


def _num(v, fmt: str = ".4g") -> str:
    return "-" if v is None else format(v, fmt)


def _yes(v) -> str:
    return "-" if v is None else ("yes" if v else "no")


#: the fitted numbers of the reference's models, in the table's order
REF_PARAMS = (("w2", "w2 [1/s^2]"), ("beta", "beta [1/s]"), ("mu", "mu [rad/s^2]"),
              ("eps", "eps [rad/s]"), ("gamma", "gamma [1/rad]"))


def _ref_models(res: dict) -> list[str]:
    out = ["| model | k | RMS [rad] | dBIC | held-out 1st->2nd | held-out 2nd->1st | "
           + " | ".join(h for _, h in REF_PARAMS) + " |",
           "| --- " * (6 + len(REF_PARAMS)) + "|"]
    for m in res["models"]:
        h = m.get("heldout") or {}
        name = f"**{m['model']}**" if m["model"] == res["chosen"] else m["model"]
        cells = [name, str(m["k"]), _num(m["rms"], ".3g"), _num(m["dbic"], ".1f"),
                 _num(h.get("first->second"), ".3g"), _num(h.get("second->first"), ".3g")]
        for key, _ in REF_PARAMS:
            v = m["params"].get(key)
            if v is None:
                cells.append("-")
            elif key == "eps":
                cells.append(_num(v[0], ".3g"))
            else:
                cells.append(f"{v[0]:.4g} ({v[3]:.4g}..{v[4]:.4g})")
        out.append("| " + " | ".join(cells) + " |")
    return out


def _ref_verdict(v: dict) -> str:
    ev = v["evidence"]
    parts = []
    for k, val in v["effects"].items():
        e = ev.get(k, {})
        extra = ""
        if e.get("contested"):
            votes = [f"{w} {_yes(e[key])}" for key, w in
                     (("bic", "BIC"), ("heldout", "held-out"), ("energy", "energy"),
                      ("ci_excludes_authors", "interval")) if key in e]
            extra = f" (contested: {', '.join(votes)})"
        parts.append(f"{k.replace('_', ' ')}: **{_yes(val)}**{extra}")
    out = "; ".join(parts)
    m = ev.get("model")
    if m:
        ps = ", ".join(f"{k} {x:.4g}" for k, x in m["params"].items()
                       if k not in ("th0", "om0"))
        out += f". The model of the effects found: {m['name']} (RMS {m['rms']:.3g} rad; {ps})"
    return out


def _control_truth(r: dict) -> dict:
    """The effects present in a synthetic control, from its truth and the model given."""
    tr, au = r["truth"], r["authors"]
    return {"dry_friction": tr["mu"] > 0, "quadratic_drag": tr["gamma"] > 0,
            "a_correction": abs(tr["w2"] - au["w2"]) > 1e-9 * tr["w2"],
            "viscous_off": abs(tr["beta"] - au["beta"]) > 1e-9 * tr["beta"],
            "angle_offset": abs(tr["c"] - 3.141592653589793) > 1e-12}


def _eps_range(prof: dict, key: str) -> str:
    (lo, hi), (ulo, uhi) = prof[key], prof[key + "_unbounded"]
    return f"{'below ' if ulo else ''}{lo:.3g}..{hi:.3g}{' and above' if uhi else ''}"


def real_reference(name: str, study: dict) -> str:
    """The reference analysis: per log its start, the models, the energy test, the
    verdict."""
    out = [f"### Study `{name}`", "", provenance(name, study), ""]
    for r in study["logs"]:
        st, fs = r["start"], r["from_start"]
        au = r["authors"]
        out += [f"#### `{r['name']}`", "",
                f"{r['samples']} samples every {r['dt']:.3g} s, t = {r['t_range'][0]:g}.."
                f"{r['t_range'][1]:g} s ("
                + ("the fits use every sample" if r["decimate"] == 1 else
                   f"the fits use every {r['decimate']}th sample")
                + (f", up to {r['rest_keep']:g} s of the rest" if r["end"].get("rest_angle")
                   else "") + "); "
                f"authors' model w2 = {au['w2']:.4g} 1/s^2 (a = {au['a']:.5g} m), beta = "
                f"{au['beta']:.4g} 1/s. Motion onset {st['motion_onset']:.3f} s, free start "
                f"**{st['free_start']:.3f} s** (backward prediction within "
                f"{st['tolerance']:.2g} rad), end of the motion {r['end']['t_end_motion']:g} s"
                + (f" (then at rest at {r['end']['rest_angle']:.6g} rad for "
                   f"{r['end']['rest_s']:.1f} s)" if r["end"].get("rest_angle") else "")
                + (f"; truth {r['truth']}" if r.get("truth") else "") + ".", "",
                f"Fitted from the free start ({fs['t_fit'][0]:g}..{fs['t_fit'][1]:g} s, "
                f"halves split at {fs['split_at']:.3g} s); chosen by BIC in bold; "
                f"intervals: 95 %, widened for the residuals' lag-1 autocorrelation:", ""]
        out += _ref_models(fs)
        prof = fs.get("eps_profile")
        if prof:
            out += ["", f"Profile likelihood of eps ({prof['model']}): optimum "
                    f"{prof['eps']:.3g} rad/s; 95 % interval {_eps_range(prof, 'ci95')} "
                    f"rad/s, {_eps_range(prof, 'ci95_ar1')} rad/s with the effective "
                    f"number of samples "
                    f"(\"below\"/\"above\": the interval reaches the end of the grid "
                    f"{prof['grid'][0]:.3g}..{prof['grid'][-1]:.3g})."]
        en = fs["energy"]
        if "p_levels" in en:
            c, p, ph = en["coef_levels"], en["p_levels"], en["p_half_cycle"]
            out += ["", f"Energy decay over {en['half_cycles']} half cycles (amplitude "
                    f"{en['amplitude_first_last'][0]:.3g} -> {en['amplitude_first_last'][1]:.3g}"
                    f" rad): beta {c['beta']:.3g}, mu {c['mu']:.3g}, gamma {c['gamma']:.3g}; "
                    f"F-test p (turning-point energies / per half cycle): viscous "
                    f"{p['viscous']:.2g} / {ph['viscous']:.2g}, Coulomb {p['coulomb']:.2g} / "
                    f"{ph['coulomb']:.2g}, quadratic {p['quadratic']:.2g} / "
                    f"{ph['quadratic']:.2g}"]
        out += ["", f"Reference verdict: {_ref_verdict(r['verdict'])}."]
        if r.get("truth"):
            truth = _control_truth(r)
            right = [k for k, v in truth.items() if r["verdict"]["effects"].get(k) == v]
            wrong = [k for k in truth if k not in right]
            out += ["", f"The control's truth: "
                    + ", ".join(f"{k.replace('_', ' ')} {_yes(v)}" for k, v in truth.items())
                    + f"; the reference is right on {len(right)} of {len(truth)}"
                    + (f", wrong on {', '.join(w.replace('_', ' ') for w in wrong)}"
                       if wrong else "") + "."]
        if r.get("from_t0"):
            r0 = r["from_t0"]
            ch = next(m for m in r0["models"] if m["model"] == r0["chosen"])
            out += ["", f"Fitted from the first sample instead: chosen {r0['chosen']}, RMS "
                    f"{ch['rms']:.3g} rad; verdict {_ref_verdict(r['verdict_from_t0'])}."]
        out.append("")
    return "\n".join(out)


def real_verdicts(name: str, study: dict) -> str:
    """The workbench's verdict on each real log beside the reference's."""
    out = [f"### Study `{name}`", "", provenance(name, study), "",
           f"Agree: {study['agree']} of {study['total']} runs (on "
           f"{', '.join(study['settings']['decided'])}); counting what a finding cannot be "
           f"told apart from either way: {study.get('agree_with_alternatives', '-')} of "
           f"{study['total']}.", "",
           "| log | data | reference finds | workbench outcome | workbench names | "
           "cannot be told apart from | ran on [s] | agree |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in study["rows"]:
        ref = [k for k, v in r["reference"].items() if v] or ["nothing"]
        con = r.get("reference_contested") or []
        refs = ", ".join(k + (" (contested)" if k in con else "") for k in ref)
        named = ", ".join(f"`{n}`" for n in r.get("named", [])) or "nothing"
        alts = ", ".join(f"`{n}`" for n in r.get("alternatives") or []) or "-"
        data = ("whole log" if r["run"] == "t0" else "from the free start") + \
            f" ({r['time_range']} s)"
        ran = r.get("ran_on") or [None, None]
        ran = "-" if ran[0] is None else f"{ran[0]:g}..{ran[1]:g}"
        out.append(f"| `{r['log']}` | {data} | {refs} | {r['outcome']}: "
                   f"{r['headline'].replace('|', '/')} | {named} | {alts} | {ran} | "
                   f"{'yes' if r['agree'] else 'no: ' + '; '.join(r['differences'])} |")
    return "\n".join(out) + "\n"


def hostile(name: str, study: dict) -> str:
    """One run of ``analyses/hostile_inputs.py``: its counts, the memory and time it
    measured, and every case (issue, outcome, exit code, peak memory, time, message)."""
    st = study.get("settings", {})
    cases = study["cases"]
    out = [f"### Study `{name}`", "", provenance(name, study), ""]
    out += ["| outcome | cases |", "| --- | --- |"]
    out += [f"| {k} | {v} |" for k, v in study["counts"].items()]
    out += [f"| all | {len(cases)} |", ""]
    peak = max(cases, key=lambda c: c["peak_rss_mib"])
    slow = max(cases, key=lambda c: c["seconds"])
    out += [f"Memory budget in force: {st.get('budget_mib')} MiB (a case that sets "
            f"`WORKBENCH_MEMORY_GB` lower may still use the {st.get('base_mib')} MiB base of "
            f"the interpreter and its libraries). Largest peak resident memory: "
            f"{peak['peak_rss_mib']:.0f} MiB ({peak['case']}). Longest case: "
            f"{slow['seconds']:.0f} s ({slow['case']}); time limit {st.get('timeout_s'):.0f} s.",
            "", "| issue | case | outcome | exit | peak MiB | s | last line |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for c in cases:
        msg = c["message"].replace("|", "\\|").replace("`", "'")[:160]
        out.append(f"| {c['issue']} | {c['case'].replace('|', '/')} | {c['result']} | "
                   f"{c['exit']} | {c['peak_rss_mib']:.0f} | {c['seconds']:.1f} | {msg} |")
    out.append("")
    out += [f"Reclassified after the run: {c['case']}: {c['reclassified']}." for c in cases
            if c.get("reclassified")]
    out.append("")
    return "\n".join(out)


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


# ---- the encoder study (docs/gp.md) --------------------------------------------------

#: the pipelines the encoder tables show (the study holds every one)
SHOWN = ("paper", "smoothed", "smoothed+basis", "greybox", "greybox+blend")


def _mm(v) -> str:
    return "-" if v is None else f"{1e3 * v:.2f}"


def _verdict_cell(p: dict, pl: str) -> str:
    v = p["verdicts"].get(pl)
    e = p["rows"].get(pl)
    if not v or not e or v[0] is None:
        return "-"
    return f"{_mm(e[0])} ({-v[0]:+.0f} % / {v[1]:+.0f} %)" + (" **meets**" if v[2] else "")


def _q(p: dict) -> str:
    """The quantisation step of a point [rad], as text."""
    q = p["sensors"].get("quant_alpha")
    return f"{q:.3g} rad" if q else "none"


def _points(study: dict, dimension: str) -> list[dict]:
    return [p for p in study["points"] if p["dimension"] == dimension]


def _named(study: dict, name: str) -> dict | None:
    return next((p for p in study["points"] if p["name"] == name), None)


def _sweep_head(name: str, study: dict) -> str:
    c = study["settings"]["claim"]
    return (f"Medians over seeds {study['seed']}..{study['seed'] + len(study['settings']['seeds']) - 1} "
            f"of `reports/studies/{name}.json` ({_code(study['command'])}, code "
            f"{_commits(study)}): max tracking error [mm], in brackets its change against "
            f"the observer / against the oracle; **meets**: at least "
            f"{c['below_observer_percent']:g} % below the observer and within "
            f"{c['near_oracle_percent']:g} % of the oracle.")


def _sweep_rows(pts: list[tuple[str, dict]], label: str) -> str:
    head = [label, "observer", "oracle", "best"] + [f"`{pl}`" for pl in SHOWN]
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for lab, p in pts:
        r = p["rows"]
        out.append("| " + " | ".join(
            [lab, _mm(r["observer"][0]), _mm(r["oracle"][0]), f"`{p['best_pipeline']}`"]
            + [_verdict_cell(p, pl) for pl in SHOWN]) + " |")
    return "\n".join(out)


def _headline_line(what: str, p: dict) -> str:
    best = p["best_pipeline"]
    v = p["verdicts"][best]
    return (f"- {what}: best pipeline `{best}`, {_mm(p['rows'][best][0])} mm, "
            f"{abs(v[0]):.0f} % {'below' if v[0] >= 0 else 'above'} the observer-based "
            f"compensation ({_mm(p['rows']['observer'][0])} mm) and {abs(v[1]):.0f} % "
            f"{'above' if v[1] >= 0 else 'below'} the oracle ({_mm(p['rows']['oracle'][0])} "
            f"mm): the claim is {'met' if v[2] else 'not met'}")


def encoder_sweep(name: str, study: dict, part: str | None = None) -> str:
    """The encoder study: ``headline`` (the ideal and the realistic sensors),
    ``encoders`` and ``noise`` (the tables), ``resolution`` (from which encoder each
    pipeline meets the claim), ``law`` (the fitted friction law); all of them for None."""
    st = study["settings"]
    real = _named(study, f"counts={st['realistic_counts']}")
    ideal = _named(study, "ideal")
    blocks = {}
    n = len(st["seeds"])
    blocks["headline"] = "\n".join(
        [f"Medians over {n} seeds (`reports/studies/{name}.json`, "
         f"{_code(study['command'])}, code {_commits(study)}):", "",
         _headline_line("ideal sensors", ideal),
         _headline_line(f"realistic sensors (`--realistic-sensors`: {_q(real)} encoder, "
                        f"{real['sensors']['noise_std_alpha']:g} noise)", real)])
    enc = sorted(_points(study, "encoder_counts"), key=lambda p: p["value"])
    blocks["encoders"] = _sweep_head(name, study) + "\n\n" + _sweep_rows(
        [("ideal (no quantisation)", ideal)]
        + [(f"{p['value']} ({_q(p)})" + (" realistic" if p is real else ""), p)
           for p in enc], "encoder counts per revolution (step)")
    noi = _points(study, "noise_std") + [real]
    noi.sort(key=lambda p: p["sensors"]["noise_std_alpha"])
    blocks["noise"] = _sweep_head(name, study) + "\n\n" + _sweep_rows(
        [(f"{p['sensors']['noise_std_alpha']:g}" + (" realistic" if p is real else ""), p)
         for p in noi], f"noise std [rad, m] ({_q(real)} encoder)")
    fr = study["from_resolution"]
    blocks["resolution"] = "\n".join(
        f"- `{pl}`: " + (f"from {c} counts per revolution" if c else
                         "at none of the encoders of the study")
        for pl, c in fr.items())
    law = ["| encoder | theta_v [1/s] | theta_c [rad/s^2] | eps [rad/s] | "
           "tau_R rmse, \\|alpha_dot\\| < 0.3 rad/s [rad/s^2] | 2 sd cover |",
           "|" + " --- |" * 6]
    for lab, p in [("ideal", ideal)] + [(f"{p['value']}", p) for p in enc]:
        lf = p.get("law_fit")
        if lf:
            law.append(f"| {lab} | {lf['viscous']:.4f} | {lf['coulomb']:.4f} | "
                       f"{lf['epsilon']:g} | {lf['tau_rmse_slow']:.4f} | "
                       f"{lf['tau_coverage_2sigma']:.2f} |")
    tl = (ideal.get("law_fit") or {}).get("true_law")
    if tl:
        law.append(f"| truth | {tl['viscous']:.4f} | {tl['coulomb']:.4f} | "
                   f"{tl['epsilon']:g} | | |")
    blocks["law"] = "\n".join(law)
    if part is not None:
        return blocks[part] + "\n"
    return "\n\n".join([f"### Study `{name}`", provenance(name, study)]
                        + [blocks[k] for k in MARKER_PARTS["encoder_sweep"]]) + "\n"


def heldout_short(name: str, study: dict) -> str:
    """The held-out designs on short free swings (``analyses/heldout_short.py``)."""
    words = {"null": "false confirmations (a drag the truth does not have)",
             "power": "detections (a hidden subtle dry friction)"}
    lines = [provenance(name, study), "",
             f"{study['duration_s']:g} s free swings at 1 kHz, held-out test at p < "
             f"{study['alpha']:g}.", "",
             "| case | design | confirmed | rate | 95 % interval |", "|---|---|---|---|---|"]
    for case, rows in study["summary"].items():
        for design, v in rows.items():
            lines.append(f"| {words.get(case, case)} | {design} | {v['k']} of {v['n']} | "
                         f"{_pct(v['rate'])} | {_pct(v['ci95'][0])}..{_pct(v['ci95'][1])} |")
    return "\n".join(lines) + "\n"


def render(kind: str, home: Path = HOME) -> str:
    """The Markdown for a marker ``<!-- studies: KIND -->``: every committed study of that
    kind, or ``index`` (a list of all of them); ``KIND-PART`` one part of it
    (:data:`MARKER_PARTS`).

    Raises
    ------
    ValueError
        An unknown kind or part, or a study file that cannot be read.
    """
    studies = load(home)
    if kind == "index":
        return index(studies)
    base, _, part = kind.partition("-")
    if base not in MAKE or (part and part not in MARKER_PARTS.get(base, ())):
        raise ValueError(f"<!-- studies: {kind} -->: expected one of "
                         f"{sorted(MAKE) + ['index']}"
                         + "".join(f" or {k}-PART with PART one of {list(v)}"
                                   for k, v in MARKER_PARTS.items()))
    mine = [(n, s) for n, s in studies if s["study"] == base]
    if not mine:
        home_it = (f"it writes `reports/studies/{base}.json` itself" if base in SELF_HOMED
                   else "then put it here with `python analyses/commit_study.py` and its "
                        "JSON")
        return (f"!!! note \"No {TITLES[base]} is committed yet\"\n"
                f"    Make one with `{MAKE[base]}`; {home_it}.\n")
    if base == "encoder_sweep":
        return "\n".join(encoder_sweep(n, s, part or None) for n, s in mine)
    fn = {"ident_calibration": calibration, "ident_confusion": confusion,
          "foreign_corpus": corpus, "real_reference": real_reference,
          "real_verdicts": real_verdicts, "hostile_inputs": hostile,
          "heldout_short": heldout_short}[base]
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
