"""Which encoder the GP needs: the training-pipeline ablation over encoder resolution and noise.

For the ideal sensors of the default parameter set, then for encoders of 1024 .. 65,536
counts per revolution (quantisation step 2 pi / counts; 40,000 is the realistic
10,000-line encoder of ``--realistic-sensors``) with its 1e-5 white noise, and for white
noise of 0 .. 1e-4 on both measurements with the realistic encoder, runs
:func:`workbench.studies.experiment.ablation` over seeds 0 .. N-1 (the swing-up, every
training pipeline, the oracle, the observer). Per point and pipeline: the median max
tracking error, its reduction against the observer, its excess over the oracle and
whether it meets the paper's claim as issue 31 states it (at least 40 % below the
observer and within 25 % of the oracle, medians); per encoder dimension the coarsest
resolution from which a pipeline meets it at that and every finer one.

Run: ``python analyses/encoder_sweep.py [--seeds N] [--force]`` writes
``reports/analyses/encoder_sweep/encoder_sweep.json``; ``python analyses/commit_study.py
reports/analyses/encoder_sweep/encoder_sweep.json --name encoder_sweep`` puts it into
``reports/studies/``, from which the docs build generates the tables of ``docs/gp.md``
and the headline of ``docs/findings.md`` (``docs/gen_trust.py``).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from workbench.files import write_json
from workbench.model.params import Parameters
from workbench.provenance import git_commit
from workbench.studies.experiment import PIPELINES, REALISTIC_SENSORS, ablation
from workbench.studies.sweep import encoder_step

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "reports" / "analyses" / "encoder_sweep" / "encoder_sweep.json"
COUNTS = (1024, 2048, 4096, 8192, 16384, 40000, 65536)
NOISE = (0.0, 1e-6, 1e-5, 3e-5, 1e-4)
REALISTIC_COUNTS = 40000
#: The claim of issue 31 (medians): at least this far below the observer, within this
#: much of the oracle [%].
BELOW_OBSERVER, NEAR_ORACLE = 40.0, 25.0
#: Pipelines printed as the study goes (the JSON holds every one).
SHOWN = ("paper", "smoothed", "smoothed+basis", "greybox", "greybox+blend")


def points() -> list[dict]:
    """The study's points: name, dimension, value and the sensor settings."""
    out = [{"name": "ideal", "dimension": "ideal", "value": None, "sensors": {}}]
    noise = REALISTIC_SENSORS["noise_std_alpha"]
    for c in COUNTS:
        # the realistic encoder is exactly --realistic-sensors (its step as the option
        # defines it), so that point is `workbench reproduce --realistic-sensors`'s ablation
        q = REALISTIC_SENSORS["quant_alpha"] if c == REALISTIC_COUNTS else encoder_step(c)
        out.append({"name": f"counts={c}", "dimension": "encoder_counts", "value": c,
                    "sensors": {"quant_alpha": q, "noise_std_alpha": noise,
                                "noise_std_x": noise}})
    for s in NOISE:
        if s == noise:          # the realistic point, already run as counts=40000
            continue
        out.append({"name": f"noise={s:g}", "dimension": "noise_std", "value": s,
                    "sensors": {"quant_alpha": REALISTIC_SENSORS["quant_alpha"],
                                "noise_std_alpha": s, "noise_std_x": s}})
    return out


def verdicts(table: dict) -> dict:
    """Per pipeline: median max error [m], % below observer, % above oracle, claim met."""
    obs = table["observer"]["max_tracking_error"]
    orc = table["oracle"]["max_tracking_error"]
    out = {}
    for pl in PIPELINES:
        e = table[pl]["max_tracking_error"]
        if e is None or not obs or not orc:
            out[pl] = {"max_tracking_error": e, "below_observer_percent": None,
                       "above_oracle_percent": None, "meets_claim": False}
            continue
        below, above = 100 * (obs - e) / obs, 100 * (e - orc) / orc
        out[pl] = {"max_tracking_error": e, "below_observer_percent": below,
                   "above_oracle_percent": above,
                   "meets_claim": bool(below >= BELOW_OBSERVER and above <= NEAR_ORACLE)}
    return out


def run(n_seeds: int, command: str) -> dict:
    """The study: :func:`points` each through the ablation over seeds 0 .. n_seeds - 1.

    Parameters
    ----------
    n_seeds : int
    command : str
        The command as typed (recorded).

    Returns
    -------
    dict
        ``study`` ("encoder_sweep"), ``command``, ``seed`` (the first), ``seeds``,
        ``settings``, ``claim``, ``commit``, ``points`` (per point its sensors, the
        ablation's table, spread and per-seed maximum errors, the verdicts, the law fit),
        ``from_resolution``, ``wall_s``.
    """
    base = Parameters.default()
    res = {"study": "encoder_sweep", "command": command, "seed": 0,
           "seeds": list(range(n_seeds)),
           "settings": {"n_train": 300, "n_restarts": 0, "trajectory": "paper_trajectory",
                        "realistic_sensors": dict(REALISTIC_SENSORS),
                        "realistic_counts": REALISTIC_COUNTS},
           "claim": {"below_observer_percent": BELOW_OBSERVER,
                     "near_oracle_percent": NEAR_ORACLE},
           "commit": git_commit(dirty=True), "points": []}
    t0 = time.perf_counter()
    for pt in points():
        prm = base.replace(**pt["sensors"]) if pt["sensors"] else base
        t1 = time.perf_counter()
        ab = ablation(prm, seeds=range(n_seeds))
        d = ab.to_dict()
        per_seed = {row: [[v["seed"], v["max_tracking_error"]] for v in vals]
                    for row, vals in d["ablation_per_seed"].items()}
        res["points"].append({**pt, "table": d["ablation"], "spread": d["ablation_spread"],
                              "per_seed_max_error": per_seed,
                              "verdicts": verdicts(d["ablation"]),
                              "best_pipeline": d["best_pipeline"], "failed": d["failed"],
                              "law_fit": {k: v for k, v in (d["law_fit"] or {}).items()
                                          if k != "per_seed"},
                              "runtime_s": time.perf_counter() - t1})
        v = res["points"][-1]["verdicts"]
        print(f"{pt['name']}: " + ", ".join(
            f"{pl} {1e3 * v[pl]['max_tracking_error']:.2f} mm"
            + (" *" if v[pl]["meets_claim"] else "")
            for pl in SHOWN if v[pl]["max_tracking_error"] is not None)
            + f" ({time.perf_counter() - t1:.0f} s)", flush=True)
    res["wall_s"] = time.perf_counter() - t0
    res["from_resolution"] = from_resolution(res)
    return res


def from_resolution(res: dict) -> dict:
    """Per pipeline the coarsest encoder (counts) from which it meets the claim at that
    and every finer encoder of the study, or None."""
    enc = sorted((p for p in res["points"] if p["dimension"] == "encoder_counts"),
                 key=lambda p: -p["value"])          # finest first
    out = {}
    for pl in PIPELINES:
        ok = None
        for p in enc:
            if not p["verdicts"][pl]["meets_claim"]:
                break
            ok = p["value"]
        out[pl] = ok
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 per point (default 10)")
    ap.add_argument("--force", action="store_true", help="replace an existing study JSON")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error(f"--seeds {args.seeds}: expected a positive number of seeds")
    if OUT.exists() and not args.force:
        ap.error(f"{OUT} exists (a measurement); --force replaces it")
    command = shlex.join(["python", "analyses/encoder_sweep.py", *(argv if argv is not None
                                                                    else sys.argv[1:])])
    res = run(args.seeds, command)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    print(f"wrote {write_json(OUT, res)} in {res['wall_s']:.0f} s")
    for pl, c in res["from_resolution"].items():
        print(f"{pl}: meets the claim from {c} counts" if c else f"{pl}: meets it nowhere")
    print(f"put it into reports/studies/ (the docs' tables): python analyses/commit_study.py "
          f"{OUT.relative_to(ROOT)} --name encoder_sweep")
    return 0


if __name__ == "__main__":
    sys.exit(main())
