"""Calibration of ``workbench diagnose --auto``: false-discovery and detection rates.

Seeded truth runs of the four kinds of :mod:`workbench.studies.truth` (open-loop
hanging under a rich input; free swing from a large angle without carriage motion;
upright closed loop under the workbench's controller and observer, without and with
observer-based compensation), each with its sensors drawn at random per run
(encoder 1024..10000 counts per revolution, position resolution 1e-5 m, white noise,
sample rate from ``--rates``, ``--min-s``..``--max-s`` s, at most ``--max-samples``
samples).

False discovery: on a run whose model is the truth (the default rig: viscous and dry
joint friction), ``diagnose(auto=True)`` names anything as missing or claims a misfit
the library does not explain ("unexplained"). Detection: one
effect of the library hidden from the model (clear and subtle magnitudes of the effect's
class, :func:`workbench.studies.truth.magnitude_values`: its ``magnitudes``, or its
``kind_magnitudes`` where a kind needs its own: the balancing loop would not survive the
open-loop ones, a free swing's quadratic drag is far stronger than a hanging run's; every
effect the kind of run can excite, its ``excited_in``, see ``DETECT``), and the verdict's ``missing`` holds it (detected)
or something else (a wrong finding). Outside the library: one effect of
:data:`workbench.studies.outside.OUTSIDE` in the truth (on the kinds that excite it), and
the verdict says that something is missing the library does not name ("unexplained
said"; "other named" counts the runs where library effects were named beside it, always
with how much of the misfit remains). Wrong nominal value: the truth's ``a`` or ``T1``
is ``WRONG``'s factor times the model's, nothing else is off, and the verdict names
``plant.<key>``. Every row runs the default candidate set, the nominal values among them.
Rates with exact (Clopper-Pearson) 95 % intervals from :func:`scipy.stats.binomtest`, and the one-sided 95 % bound that the
targets are stated in (false discovery: upper bound at most 5 %; detection: rate at
least 95 %, the lower bound shown).

Detection is counted over the runs that excite the fault: the issue's target holds "on
each kind of run where the effect is excited". Whether a run does is measured per run by
an oracle (:func:`workbench.studies.truth.effect_trace`): the model handed to the loop is
fitted to the same run without noise and quantisation, and the fault is excited when what
the model cannot follow is at least ``EXCITED_RATIO`` times the sensors' RMS error in one
output. Runs below are counted apart ("excited" column), with the oracle's ratios, and
"found, all runs" gives the rate over every diagnosed run. ``--excited-runs N`` adds N
rounds per kind, hidden effect and magnitude and wrong nominal value (not the rows outside
the library, not the null rows; seeds continuing the ordinary rounds' pattern) in which the
oracle comes first, on the horizon the loop chooses for the measured run, and
``diagnose`` runs only where it finds the fault excited; the others are recorded as "not
excited" (never an error), counted in the "excited" column only. The ordinary rounds
diagnose every run, the oracle after. So the excited runs of the effects a kind seldom
excites grow without diagnosing runs that cannot show the fault. A finding that names the
fault as one finding with another candidate (the data cannot tell them apart) counts as
found.

Run: ``python analyses/ident_calibration.py [--runs 60] [--det-runs 5] [--excited-runs 0]
[--workers 2] [--seed 0] [--quick]``; writes ``reports/ident-calibration.json`` and
``reports/ident-calibration.md`` (the table printed at the end). ``--from-json FILE
--out OTHER`` makes the table again from an earlier study's runs without running any.
``--merge FIRST.json[=COMMIT] LATER.json ... --out OTHER`` assembles one study from
studies of the same plan (for example one cut by ``--budget-min`` and one that ran the
missing runs with ``--only``), nothing run: a later study's run replaces an earlier one of
the same seed; every run keeps the commit that made it, and the JSON's ``rechecked``
lists each replaced run's verdict before and after (the heading counts those that kept
it).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from scipy import stats

from workbench.studies.outside import OUTSIDE
from workbench.studies.truth import KINDS, detect_effects
from workbench.provenance import git_commit

# effects hidden in the detection runs, per kind: those the kind of run excites (each
# effect class's ``excited_in``, :func:`workbench.studies.truth.detect_effects`, in the
# library's order, which the seeds follow). position_offset is in none: a constant offset
# of x is indistinguishable from the estimated initial carriage position in every kind. A
# free swing moves no carriage, so no actuator or carriage effect; balancing moves the
# carriage but never reaches the velocity or acceleration limits of the default task.
DETECT = {kind: detect_effects(kind) for kind in KINDS}
#: a wrong nominal value (the truth's is this factor times the model's), per kind where
#: the run identifies it: the verdict must name ``plant.<key>``
WRONG = {
    "hanging": (("a", 1.15), ("T1", 1.4)),
    "freeswing": (("a", 1.15),),
    "upright_none": (("a", 1.15), ("T1", 1.4)),
    "upright_observer": (("a", 1.15), ("T1", 1.4)),
}
#: the range rows: null runs at these sample rates [Hz] and durations [s], simulated at full
#: rate (at most RANGE_MAX_SAMPLES samples, 60 s at 10 kHz) and brought within
#: ``--max-samples`` by the loop's size guard (decimation to >= 200 Hz, then a cut)
RANGE_RATES = (1000.0, 2000.0, 5000.0, 10000.0)
RANGE_S, RANGE_MAX_SAMPLES = (10.0, 300.0), 600_000
#: targets of the issue: false discovery at most 5 % (one-sided upper 95 % bound),
#: detection at least 95 %
FDR_BOUND, DETECTION_TARGET = 0.05, 0.95


def one(job: dict, n_jobs: int | None = None) -> dict:
    """Run ``diagnose(auto=True)`` on one seeded run and record the verdict (a job of an
    extra round, ``excited_only``: only where the oracle finds the fault excited, else
    the record's status is "not excited", with the oracle and no verdict). ``n_jobs``:
    the ranking's threads (1 in a pool of worker processes, which fill the cores)."""
    from workbench.errors import SolverError
    from workbench.ident.search.diagnose import diagnose
    from workbench.ident.fitting.problem import FitProblem, Horizon
    from workbench.studies.truth import effect_trace, truth_pair, truth_run

    t0 = time.perf_counter()
    rec = {k: v for k, v in job.items() if k != "opts"}
    o = job["opts"]
    if job.get("range"):
        # the sensors' whole range: 1-10 kHz, up to 5 min, simulated at full rate; the
        # loop's size guard brings the log within max_samples
        o = {**o, "rates": list(RANGE_RATES), "min_s": RANGE_S[0], "max_s": RANGE_S[1],
             "max_samples": RANGE_MAX_SAMPLES, "diagnose_samples": o["max_samples"]}
    faulty = bool(job["hidden"] or job.get("wrong") or job.get("outside"))
    run = dict(rates=o["rates"], min_s=o["min_s"], max_s=o["max_s"],
               max_samples=o["max_samples"], outside=job.get("outside"),
               wrong=tuple(job["wrong"]) if job.get("wrong") else None)
    clean = None
    try:
        if faulty:
            # the noise-free twin for the oracle, from the same simulation
            meas, clean, model, truth, s = truth_pair(job["kind"], job["seed"], job["hidden"],
                                                      job["magnitude"] or 0, **run)
        else:
            meas, model, truth, s = truth_run(job["kind"], job["seed"], None, 0, **run)
    except SolverError as exc:
        # the simulated rig lost the pendulum: there is no log to diagnose
        rec.update(status="no log", error=str(exc), missing=None)
    else:
        try:
            rec["sensors"] = s
            rec["samples"] = int(meas.n)
            if job.get("excited_only"):
                # an extra round: the oracle first, on the horizon the loop chooses (the
                # call of diagnose's _Loop, on the run as measured: these runs are within
                # the size guard's budget, so the loop gets them unchanged), and
                # diagnose only where the fault is excited
                hz = FitProblem(meas, model, horizon=None).horizon
                rec["oracle"] = effect_trace(clean, model, s, horizon=hz)
                if not rec["oracle"]["excited"]:
                    rec.update(status="not excited", missing=None, horizon=hz.kind,
                               time_s=time.perf_counter() - t0)
                    return rec
            # the default candidate set (library effects and nominal values) on every row
            d = diagnose(meas, model, auto=True, max_steps=o["max_steps"],
                         max_samples=o.get("diagnose_samples"), n_jobs=n_jobs)
            if job.get("range"):
                rec["size"] = {k: d.settings["size"][k] for k in
                               ("action", "factor", "samples_before", "samples_after",
                                "rate_after_hz")}
            rec.update(missing=list(d.verdict["missing"]), horizon=d.horizon["kind"],
                       findings=d.verdict["findings"],
                       unexplained=bool(d.verdict["unexplained"]),
                       reason=d.verdict["reason"], status="ok")
            if faulty and not job.get("excited_only"):
                # the oracle: is the fault visible at this run's sensor resolution?
                hz = Horizon(d.horizon["kind"], d.horizon["k"], "calibration")
                rec["oracle"] = effect_trace(clean, model, s, horizon=hz)
        except Exception as exc:  # noqa: BLE001 - a failed run is counted, never dropped
            rec.update(status="error", error=f"{type(exc).__name__}: {exc}", missing=None)
    rec["time_s"] = time.perf_counter() - t0
    return rec


def cp_interval(k: int, n: int) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided 95 % interval of a rate k / n."""
    if n == 0:
        return (float("nan"), float("nan"))
    ci = stats.binomtest(k, n).proportion_ci(0.95, method="exact")
    return (float(ci.low), float(ci.high))


def cp_bound(k: int, n: int, upper: bool) -> float:
    """Exact one-sided 95 % bound of a rate k / n: the upper bound (false discovery;
    0 in 60 gives 4.9 %) or the lower bound (detection)."""
    if n == 0:
        return float("nan")
    if upper:
        return 1.0 if k == n else float(stats.beta.ppf(0.95, k + 1, n - k))
    return 0.0 if k == 0 else float(stats.beta.ppf(0.05, k, n - k + 1))


def _excited(r: dict) -> bool:
    """Whether the oracle saw the run's fault above its sensors' resolution (runs of an
    earlier study without the oracle count as excited)."""
    return bool(r.get("oracle", {}).get("excited", True))


def _row(kind: str, truth: str, rate: str, rs: list[dict], hit, other=None) -> dict:
    """One table row over the runs ``rs``: ``hit(run)`` counts, ``other(run)`` flags a
    run where something else was named. False discovery: over the runs that made a
    verdict; detection and "unexplained said": over those whose fault the oracle saw
    (:func:`workbench.studies.truth.effect_trace`), the others counted apart.

    The "excited" count (``excited`` of ``judged``) is over every run the oracle judged:
    the diagnosed runs and those of the extra rounds (``--excited-runs``) it found not
    excited, which are never diagnosed. ``made`` (the runs diagnosed) is the base of
    "found, all runs"; "other named" and "unexpl. too" are over the excited diagnosed
    runs, as k / n."""
    ok = [r for r in rs if r["status"] == "ok"]
    fdr = rate == "false discovery"
    seen = ok if fdr else [r for r in ok if _excited(r)]
    # every run with the oracle's judgement (runs of an earlier study without the oracle
    # count as excited when diagnosed)
    judged = ok + [r for r in rs if r["status"] != "ok" and "oracle" in r]
    k = sum(bool(hit(r)) for r in seen)
    lo, hi = cp_interval(k, len(seen))
    b = cp_bound(k, len(seen), upper=fdr)
    row = {"kind": kind, "truth": truth, "runs": len(seen), "errors": _errors(rs),
           "no_log": _no_log(rs), "rate": rate, "count": k,
           "value": k / len(seen) if seen else float("nan"), "ci_low": lo, "ci_high": hi,
           "bound": b, "target_met": bool(seen) and (b <= FDR_BOUND if fdr else
                                                     k / len(seen) >= DETECTION_TARGET)}
    if "pooled" in truth:
        # pooled rows test the target on the one-sided lower bound
        row["target_met"] = bool(seen) and b >= DETECTION_TARGET
    if not fdr:
        ratios = [r["oracle"]["ratio"] for r in judged if "oracle" in r]
        n_exc = sum(_excited(r) for r in judged)
        row.update(judged=len(judged), excited=n_exc, not_excited=len(judged) - n_exc,
                   made=len(ok),
                   found_all=sum(bool(hit(r)) for r in ok),
                   oracle_ratio=[float(min(ratios)), float(max(ratios))] if ratios else [])
    if other is not None:
        row["other_named"] = sum(bool(other(r)) for r in seen)
    if rate == "detection":
        # found, and yet an unexplained misfit claimed beside it
        row["unexplained_too"] = sum(bool(hit(r)) and bool(r.get("unexplained"))
                                     for r in seen)
    drawn = ok + [r for r in rs if r["status"] == "not excited"]
    # the code that made the row's runs (more than one in a study assembled by --merge)
    row["commits"] = dict(Counter(r.get("commit", "unknown") for r in rs))
    row.update(samples=_range([r["samples"] for r in drawn]),
               rates_hz=sorted({r["sensors"]["rate_hz"] for r in drawn}))
    return row


def found(r: dict, name: str) -> bool:
    """The verdict names ``name``, alone or as one finding with what the data cannot
    tell it from."""
    return name in r["missing"] or any(
        name in f.get("cannot_be_told_apart_from", ()) for f in r.get("findings", ()))


def named_else(r: dict, name: str) -> bool:
    """Something other than ``name`` (and what it is one finding with) was named."""
    group = {name}
    for f in r.get("findings", ()):
        if f["name"] == name or name in f.get("cannot_be_told_apart_from", ()):
            group |= {f["name"], *f.get("cannot_be_told_apart_from", ())}
    return any(m not in group for m in r["missing"])


def summarise(records: list[dict]) -> list[dict]:
    rows = []
    for kind in KINDS:
        mine = [r for r in records if r["kind"] == kind]
        null = [r for r in mine if r["hidden"] is None and not r.get("outside")
                and not r.get("wrong") and not r.get("range")]
        if null:
            # a false discovery: a library effect named, or an unexplained misfit claimed
            rows.append(_row(kind, "model = truth", "false discovery", null,
                             lambda r: r["missing"] or r.get("unexplained")))
        wide = [r for r in mine if r.get("range")]
        if wide:
            rows.append(_row(kind, "model = truth, 1-10 kHz, 10 s-5 min (size guard)",
                             "false discovery", wide,
                             lambda r: r["missing"] or r.get("unexplained")))
        for eff in DETECT[kind]:
            for mag, name in ((0, "clear"), (1, "subtle")):
                rs = [r for r in mine if r["hidden"] == eff and r["magnitude"] == mag]
                if rs:
                    rows.append(_row(kind, f"{eff} ({name})", "detection", rs,
                                     lambda r, e=eff: found(r, e),
                                     lambda r, e=eff: named_else(r, e)))
        pooled = [r for r in mine if r["hidden"] in DETECT[kind]]
        if pooled:
            # every effect and magnitude together: the kind's detection rate with an
            # interval narrow enough to test the target
            rows.append(_row(kind, "every library effect (pooled)", "detection", pooled,
                             lambda r: found(r, r["hidden"]),
                             lambda r: named_else(r, r["hidden"])))
        for key, factor in WRONG[kind]:
            rs = [r for r in mine if r.get("wrong") == [key, factor]]
            if rs:
                pk = f"plant.{key}"
                rows.append(_row(kind, f"{pk} off by {100 * (factor - 1):+.0f} %",
                                 "detection", rs, lambda r, pk=pk: found(r, pk),
                                 lambda r, pk=pk: named_else(r, pk)))
        for name, (_, _, kinds) in OUTSIDE.items():
            rs = [r for r in mine if r.get("outside") == name]
            if kind in kinds and rs:
                rows.append(_row(kind, f"{name} (outside the library)", "unexplained said",
                                 rs, lambda r: r.get("unexplained"),
                                 lambda r: r["missing"]))
    return rows


def _errors(rs) -> int:
    return sum(r["status"] == "error" for r in rs)


def _no_log(rs) -> int:
    return sum(r["status"] == "no log" for r in rs)


def _range(v):
    return [int(min(v)), int(max(v))] if v else []


def table(rows: list[dict]) -> str:
    from workbench.files import format_table

    out = []
    for r in rows:
        fdr = r["rate"] == "false discovery"
        out.append({"kind": r["kind"], "truth": r["truth"], "rate": r["rate"],
                    "excited": "" if fdr else
                    f"{r.get('excited', r['runs'])} / {r.get('judged', r['made'])}",
                    "oracle x noise": "..".join(f"{v:.2g}" for v in r.get("oracle_ratio", [])),
                    "k / n": f"{r['count']} / {r['runs']}",
                    "rate %": f"{100 * r['value']:.1f}" if r["runs"] else "-",
                    "95 % CI %": f"{100 * r['ci_low']:.1f}..{100 * r['ci_high']:.1f}"
                    if r["runs"] else "-",
                    "bound %": (("<= " if fdr else ">= ") + f"{100 * r['bound']:.1f}")
                    if r["runs"] else "-",
                    "target": (("met" if r["target_met"] else "missed")
                               + ("" if fdr or "pooled" in r["truth"] else " (point)"))
                    if r["runs"] else
                    ("not excited" if r.get("judged", r.get("made")) else "-"),
                    "found, all runs": "" if fdr else f"{r['found_all']} / {r['made']}",
                    "other named": str(r.get("other_named", "")),
                    "unexpl. too": str(r.get("unexplained_too", "")),
                    "errors": str(r["errors"]),
                    "no log": str(r["no_log"]),
                    "samples": "..".join(map(str, r["samples"]))})
    return format_table(out, ["kind", "truth", "rate", "excited", "oracle x noise", "k / n",
                              "rate %", "95 % CI %", "bound %", "target", "found, all runs",
                              "other named", "unexpl. too", "errors", "no log", "samples"])


def _opts(args: argparse.Namespace) -> dict:
    """The settings every run of the study shares."""
    return {"rates": list(args.rates), "min_s": args.min_s, "max_s": args.max_s,
            "max_samples": args.max_samples, "max_steps": args.max_steps}


#: The settings that make a study's plan (its runs and their seeds); studies merged by
#: :func:`merge` must agree on all of them.
PLAN_KEYS = ("runs", "det_runs", "excited_runs", "kinds", "rates", "min_s", "max_s",
             "max_samples", "max_steps", "range_runs", "seed", "quick")


def _verdict(r: dict) -> dict:
    return {"commit": r.get("commit", "unknown"), "status": r["status"],
            "missing": sorted(r.get("missing") or []),
            "unexplained": bool(r.get("unexplained"))}


def merge(parts: list[tuple[dict, str, str | None]]) -> dict:
    """One study from studies of the same plan.

    Parameters
    ----------
    parts : list of (study, name, commit)
        Each study's JSON as a dict, a name for messages (its file) and the commit that
        made its runs when the study does not record one (None: its own, or "unknown").
        Later parts' runs replace earlier ones of the same seed.

    Returns
    -------
    dict
        The study: the first part's settings with ``merged_from`` (file, commit, runs
        given and kept per part), ``wall_s`` summed, ``planned_runs`` and ``cut_short``
        from the plan, every run with its ``commit``, and ``rechecked``: for every
        replaced run its kind, row label and verdict before and after (``same``: the
        status, the names missing and the unexplained flag agree).

    Raises
    ------
    ValueError
        Fewer than two parts; parts whose plan settings (:data:`PLAN_KEYS`) differ; a
        commit given for a study that records another; a run whose seed the plan does
        not hold.
    """
    if len(parts) < 2:
        raise ValueError(f"--merge got {len(parts)} study; expected two or more")
    ref, ref_name, _ = parts[0]
    kinds = ref["settings"]["kinds"]

    def norm(a, k):
        return extra_rounds(a.get(k, 0), kinds) if k == "excited_runs" else a.get(k)

    runs: dict[int, dict] = {}
    owner: dict[int, int] = {}  # seed -> the part whose run is kept (commits can repeat)
    rechecked, sources = [], []
    for i, (study, name, given) in enumerate(parts):
        a = study["settings"]
        for k in PLAN_KEYS:
            if norm(a, k) != norm(ref["settings"], k):
                raise ValueError(f"{name}: {k} = {norm(a, k)!r}, but {ref_name} has "
                                 f"{norm(ref['settings'], k)!r}; expected studies of one plan")
        own = a.get("commit")
        if given and own and given != own:
            raise ValueError(f"{name}=={given}: the study records commit {own}; expected "
                             f"no =COMMIT or ={own}")
        commit = own or given or "unknown"
        for r in study["runs"]:
            r = {**r, "commit": r.get("commit", commit)}
            if r["seed"] in runs:
                old = runs[r["seed"]]
                before, after = _verdict(old), _verdict(r)
                rechecked.append({"seed": r["seed"], "kind": r["kind"], "row": _what(r),
                                  "before": before, "after": after,
                                  "same": all(before[k] == after[k] for k in before
                                              if k != "commit")})
            runs[r["seed"]] = r
            owner[r["seed"]] = i
        sources.append({"file": name, "commit": commit, "runs": len(study["runs"]),
                        "command": a.get("command")})
    for i, src in enumerate(sources):
        src["kept"] = sum(o == i for o in owner.values())
    settings = {k: v for k, v in ref["settings"].items()
                if k not in ("only", "budget_min", "commit", "out", "force", "from_json",
                             "command")}
    settings["excited_runs"] = extra_rounds(settings.get("excited_runs", 0), kinds)
    planned = {j["seed"] for j in plan(argparse.Namespace(
        **{**settings, "only": None, "budget_min": None}))}
    stray = sorted(set(runs) - planned)
    if stray:
        raise ValueError(f"runs with seeds {stray[:5]} are not in the plan of {ref_name}'s "
                         f"settings; expected runs of one plan")
    settings["merged_from"] = sources
    return {"settings": settings, "wall_s": sum(p[0]["wall_s"] for p in parts),
            "cut_short": len(runs) < len(planned), "planned_runs": len(planned),
            "runs": sorted(runs.values(), key=lambda r: r["seed"]),
            "rechecked": rechecked}


def plan(args: argparse.Namespace) -> list[dict]:
    """The study's jobs in the order they are started.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`main` (``--quick`` already applied).

    Returns
    -------
    list of dict
        One job per run (``kind``, ``hidden``, ``magnitude``, ``seed``, ``opts`` and the
        row's marker: ``wrong``, ``outside``, ``range``, or ``excited_only`` for the extra
        rounds of ``--excited-runs``). Round-robin: kinds interleaved, the ordinary
        detection rounds spread over the null rounds, the extra rounds last, their runs
        interleaved across kinds, so a study cut short by ``--budget-min`` keeps every
        kind balanced.
    """
    opts = _opts(args)
    per = extra_rounds(getattr(args, "excited_runs", 0), args.kinds)
    extra = max(per.values(), default=0)
    null = []
    # det[i]: detection round i over every kind (round det_runs.. : the extra rounds)
    det = [[] for _ in range(args.det_runs + extra)]
    for ki, kind in enumerate(args.kinds):
        base = args.seed * 1_000_000 + ki * 100_000
        null.append([{"kind": kind, "hidden": None, "magnitude": None,
                      "seed": base + i, "opts": opts} for i in range(args.runs)])
        effs = DETECT[kind][:1] if args.quick else DETECT[kind]
        outs = [n for n, (_, _, kinds) in OUTSIDE.items() if kind in kinds]
        for i in range(args.det_runs + per[kind]):
            mark = {"excited_only": True} if i >= args.det_runs else {}
            grp = [{"kind": kind, "hidden": eff, "magnitude": mag,
                    "seed": base + 1000 * (ei + 1) + 100 * mag + i, "opts": opts, **mark}
                   for ei, eff in enumerate(effs) for mag in (0, 1)]
            if not args.quick:
                grp += [{"kind": kind, "hidden": None, "magnitude": None,
                         "wrong": [key, factor],
                         "seed": base + 60_000 + 1000 * (wi + 1) + i, "opts": opts, **mark}
                        for wi, (key, factor) in enumerate(WRONG[kind])]
            if not args.quick and i < args.det_runs:
                # outside the library: the ordinary rounds only
                grp += [{"kind": kind, "hidden": None, "magnitude": None, "outside": n,
                         "seed": base + 50_000 + 1000 * (oi + 1) + i, "opts": opts}
                        for oi, n in enumerate(outs)]
            det[i].append(grp)
        # the range runs spread evenly over the kind's null runs
        wide = [{"kind": kind, "hidden": None, "magnitude": None, "range": True,
                 "seed": base + 70_000 + i, "opts": opts}
                for i in range(args.range_runs)]
        for i, job in enumerate(wide):
            null[-1].insert(min(len(null[-1]), (i + 1) * (len(null[-1]) + 1)
                                // (len(wide) + 1) + i), job)
    # the ordinary rounds: each kind's runs one after the other, the kinds in turn
    det_rounds = [[j for grp in det[i] for j in grp] for i in range(args.det_runs)]
    jobs = []
    # the first detection round after a sixth of the null rounds: the false-discovery
    # rate, the primary target, is measured first
    at = {int(round((r + 1 / 6) * args.runs / max(args.det_runs, 1))): r
          for r in range(args.det_runs)}
    placed = set()
    for i in range(max([args.runs, 1] + [len(g) for g in null])):
        if i in at:
            jobs += det_rounds[at[i]]
            placed.add(at[i])
        jobs += [grp[i] for grp in null if i < len(grp)]
    # rounds that share a slot (few null runs, many detection rounds) come last
    for r in range(args.det_runs):
        if r not in placed:
            jobs += det_rounds[r]
    # the extra rounds after them, each with its runs interleaved across kinds
    for grps in det[args.det_runs:]:
        jobs += [g[j] for j in range(max(map(len, grps), default=0))
                 for g in grps if j < len(g)]
    return jobs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=60, help="null runs per kind")
    ap.add_argument("--det-runs", type=int, default=5,
                    help="runs per kind, hidden effect and magnitude")
    ap.add_argument("--excited-runs", nargs="+", default=["0"], metavar="N|KIND=N",
                    help="extra rounds per kind, hidden effect and magnitude and wrong "
                         "nominal value, each run diagnosed only where the oracle finds "
                         "the fault excited (the others recorded as not excited); N for "
                         "every kind or KIND=N per kind (kinds not named: 0)")
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    ap.add_argument("--rates", type=float, nargs="+", default=[200.0, 500.0, 1000.0],
                    help="sample rates drawn from [Hz]")
    ap.add_argument("--min-s", type=float, default=10.0, help="shortest run [s]")
    ap.add_argument("--max-s", type=float, default=30.0, help="longest run [s]")
    ap.add_argument("--max-samples", type=int, default=12000)
    ap.add_argument("--max-steps", type=int, default=2, help="diagnose --auto steps")
    ap.add_argument("--range-runs", type=int, default=0,
                    help="null runs per kind over the sensors' whole range (1-10 kHz, "
                         "10 s-5 min, brought within --max-samples by the size guard)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true",
                    help="1 null run per kind, 1 detection run of one effect per magnitude, 4 s runs, "
                         "no extra rounds")
    ap.add_argument("--budget-min", type=float, default=None,
                    help="stop starting runs after this many minutes (the table then "
                         "states the runs actually made)")
    ap.add_argument("--out", default="reports/ident-calibration")
    ap.add_argument("--only", type=int, nargs="+", metavar="SEED", default=None,
                    help="run only the planned runs with these seeds (the same runs as in "
                         "the whole study: to re-check runs of an earlier study on new code)")
    ap.add_argument("--force", action="store_true",
                    help="replace the study at --out (else an existing one is refused "
                         "before anything runs)")
    ap.add_argument("--merge", nargs="+", metavar="FILE[=COMMIT]", default=None,
                    help="assemble one study at --out from earlier studies of the same "
                         "plan (nothing is run): a later file's run replaces an earlier "
                         "one of the same seed, every run keeps its commit (=COMMIT names "
                         "it for a study that did not record one)")
    ap.add_argument("--from-json", metavar="FILE", default=None,
                    help="make the table again from the runs of an earlier study's JSON "
                         "(its settings; nothing is run)")
    args = ap.parse_args(argv)
    # the command as typed, recorded in the study (docs/gen_trust.py prints it)
    command = shlex.join(["python", "analyses/ident_calibration.py",
                          *(sys.argv[1:] if argv is None else argv)])
    for f in (Path(args.out).with_suffix(".json"), Path(args.out).with_suffix(".md")):
        # a study is an hour of computing: never replaced by accident, and refused before
        # the runs start rather than after
        if f.exists() and not args.force and not (
                args.from_json and f.resolve() == Path(args.from_json).resolve()):
            ap.error(f"--out {args.out}: {f} exists (an earlier study); expected another "
                     f"--out, or --force to replace it")
    if args.merge:
        if args.from_json or args.only:
            ap.error("--merge runs nothing; expected it without --from-json and --only")
        parts = []
        for item in args.merge:
            name, _, given = item.partition("=")
            path = Path(name)
            if path.resolve() == Path(args.out).with_suffix(".json").resolve():
                ap.error(f"--out {args.out} would overwrite the study {name}; expected "
                         f"another --out")
            try:
                parts.append((json.loads(path.read_text()), name, given or None))
            except (OSError, json.JSONDecodeError) as exc:
                ap.error(f"--merge {name}: {exc}; expected a study's JSON")
        try:
            study = merge(parts)
        except ValueError as exc:
            ap.error(str(exc))
        study = {"study": "ident_calibration", **study}
        study["settings"]["command"] = command
        return _write(Path(args.out), study)
    if args.from_json:
        if Path(args.out).with_suffix(".json").resolve() == Path(args.from_json).resolve():
            ap.error(f"--out {args.out} would overwrite the study {args.from_json}; "
                     f"expected another --out")
        study = json.loads(Path(args.from_json).read_text())
        study.pop("rows", None)
        return _write(Path(args.out), study)
    try:
        args.excited_runs = _parse_extra(args.excited_runs, args.kinds)
    except ValueError as exc:
        ap.error(str(exc))
    for nm in ("runs", "det_runs", "range_runs", "workers", "max_samples", "max_steps"):
        v = getattr(args, nm)
        if v < (1 if nm in ("workers", "max_samples", "max_steps") else 0):
            ap.error(f"--{nm.replace('_', '-')} = {v}; expected a positive integer")
    if args.quick:
        args.runs, args.det_runs, args.excited_runs = 1, 1, {}
        args.rates, args.min_s, args.max_s, args.max_samples = [500.0], 4.0, 4.0, 2000
    jobs = plan(args)
    seeds = [j["seed"] for j in jobs]
    if len(set(seeds)) < len(seeds):
        dup = sorted({x for x in seeds if seeds.count(x) > 1})
        ap.error(f"--runs {args.runs}, --det-runs {args.det_runs}, --excited-runs "
                 f"{args.excited_runs}, --range-runs {args.range_runs} give runs sharing "
                 f"the seeds {dup[:5]}; expected --det-runs + --excited-runs <= 100, "
                 f"--runs < 1000, --range-runs < 30000")
    if args.only:
        unknown = sorted(set(args.only) - set(seeds))
        if unknown:
            ap.error(f"--only {' '.join(map(str, unknown))}: not among the seeds these "
                     f"options plan; expected seeds of the study's runs (its JSON has them)")
        jobs = [j for j in jobs if j["seed"] in set(args.only)]
    # the code that makes the runs: every record carries it, so a study assembled from
    # several (--merge) says which code made which runs
    commit = git_commit(dirty=True)
    t0 = time.perf_counter()
    records = []
    budget = args.budget_min * 60 if args.budget_min else float("inf")
    print(f"{len(jobs)} runs on {args.workers} worker(s), seed {args.seed}"
          + (f", budget {args.budget_min:g} min" if args.budget_min else ""), flush=True)
    if args.workers == 1:
        for j in jobs:
            if time.perf_counter() - t0 > budget:
                break
            records.append(one(j))
            _progress(records[-1], len(records), len(jobs))
    else:
        with ProcessPoolExecutor(args.workers) as ex:
            futs = [ex.submit(one, j, 1) for j in jobs]
            cut = False
            for f in as_completed(futs):
                if f.cancelled():
                    continue
                records.append(f.result())
                _progress(records[-1], len(records), len(jobs))
                if not cut and time.perf_counter() - t0 > budget:
                    cut = True
                    for g in futs:
                        g.cancel()
    cut_short = len(records) < len(jobs)
    for r in records:
        r["commit"] = commit
    records.sort(key=lambda r: r["seed"])
    wall = time.perf_counter() - t0
    return _write(Path(args.out), {"study": "ident_calibration",
                                   "settings": {**vars(args), "opts": _opts(args),
                                                "commit": commit, "command": command},
                                   "wall_s": wall,
                                   "cut_short": cut_short, "planned_runs": len(jobs),
                                   "runs": records})


def extra_rounds(spec, kinds) -> dict[str, int]:
    """The extra rounds per kind from ``--excited-runs`` as stored in a study's settings:
    an int for every kind (older studies) or a dict of kind to rounds."""
    if isinstance(spec, dict):
        return {k: int(spec.get(k, 0)) for k in kinds}
    return {k: int(spec) for k in kinds}


def _parse_extra(items: list[str], kinds: list[str]) -> dict[str, int]:
    """``["8"]``, ``["hanging=1", "upright_none=8"]`` or ``["2", "hanging=0"]`` -> rounds
    per kind: a bare N for every kind not named, KIND=N for that kind."""
    default, named = 0, {}
    for it in items:
        kind, sep, n = it.rpartition("=")
        if sep and kind not in kinds:
            raise ValueError(f"--excited-runs {it!r}: kind {kind!r} is not among the "
                             f"study's kinds {kinds}")
        try:
            v = int(n)
        except ValueError:
            raise ValueError(f"--excited-runs {it!r}; expected N or KIND=N with an "
                             f"integer N >= 0") from None
        if v < 0:
            raise ValueError(f"--excited-runs {it!r}; expected N >= 0")
        if sep:
            named[kind] = v
        else:
            default = v
    return {k: named.get(k, default) for k in kinds}


def heading(study: dict) -> str:
    """The table's first line: what was run, from a study's settings."""
    a, runs = study["settings"], study["runs"]
    rr = ", ".join(f"{r:g}" for r in RANGE_RATES)
    wide = (f", {a['range_runs']} null runs per kind over {rr} Hz and {RANGE_S[0]:g}..{RANGE_S[1]:g} s (at most {RANGE_MAX_SAMPLES} samples "
            f"simulated, brought within {a['max_samples']} by the size guard)"
            if a.get("range_runs") else "")
    per = extra_rounds(a.get("excited_runs", 0), a.get("kinds", sorted({r["kind"] for r in runs})))
    extra = max(per.values(), default=0)
    split = ("" if len(set(per.values())) <= 1 else
             " (" + ", ".join(f"{k} {v}" for k, v in per.items()) + ")")
    more = (f", plus up to {extra} more round{'s' if extra > 1 else ''}{split} per hidden "
            f"effect and magnitude and wrong nominal value diagnosed only where the oracle "
            f"finds the fault excited (the excited column counts the runs it judged)"
            if extra else "")
    only = ("" if not a.get("only") else
            f"only the runs with seeds {', '.join(map(str, a['only']))} of a study that "
            if len(a["only"]) <= 10 else
            f"only {len(a['only'])} chosen runs (their seeds: the JSON) of a study that ")
    merged = a.get("merged_from")
    if merged:
        rc = study.get("rechecked", [])
        same = sum(x["same"] for x in rc)
        src = "; ".join(f"{m['kept']} runs from {Path(m['file']).name} (commit {m['commit']})"
                        for m in merged)
        only = (f"assembled by --merge: {src}; {len(rc)} runs of an earlier part made again "
                f"by a later one, {same} with the same verdict (the JSON's rechecked); of a "
                f"study that ")
    cut = ("" if not study["cut_short"] else
           f", {len(runs)} of {study['planned_runs']} planned runs made: the k / n column "
           f"gives them" if merged else
           f", cut short by --budget-min {a['budget_min']:g} after {len(runs)} of "
           f"{study['planned_runs']} runs: the k / n column gives the runs made")
    planned = (f"{only}planned {a['runs']} null runs per kind and {a['det_runs']} per hidden effect "
               f"and magnitude{more}{wide}{cut}")
    return (f"diagnose --auto calibration (seed {a['seed']}; {planned}; sample rates "
            f"{', '.join(f'{r:g}' for r in a['rates'])} Hz, {a['min_s']:g}..{a['max_s']:g} s, "
            f"at most {a['max_samples']} samples; {study['wall_s'] / 60:.1f} min on "
            f"{a['workers']} worker(s)" + (", the parts' sum" if merged else "")
            + (f"; commit {a['commit']}" if a.get("commit") else "")
            + ")")


def _write(out: Path, study: dict) -> int:
    from workbench.files import atomic_write_text, write_json

    rows = summarise(study["runs"])
    txt = table(rows)
    head = heading(study)
    print("\n" + head + "\n" + txt)
    write_json(out.with_suffix(".json"), {**study, "rows": rows})
    md = out.with_suffix(".md")
    atomic_write_text(md, head + "\n\n```\n" + txt + "\n```\n")
    print(f"wrote {out.with_suffix('.json')} and {md}")
    return 0


def _what(r: dict) -> str:
    """A run's row in words, for the progress lines and the recheck list."""
    return (f"outside {r['outside']}" if r.get("outside") else
            f"wrong {r['wrong'][0]} x{r['wrong'][1]:g}" if r.get("wrong") else
            "null (range)" if r.get("range") else
            "null" if r["hidden"] is None else f"{r['hidden']}[{r['magnitude']}]")


def _progress(r, i, n):
    what = _what(r)
    print(f"[{i}/{n}] {r['kind']:16s} {what:26s} seed {r['seed']}: "
          f"{r['status']} missing={r['missing']}"
          + (f" oracle x noise {r['oracle']['ratio']:.2g}" if r["status"] == "not excited"
             else "")
          + (" unexplained" if r.get("unexplained") else "") + f" ({r['time_s']:.0f} s)"
          + (f" {r.get('error', '')}" if r["status"] != "ok" else ""), flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
