"""Re-run the lists of bad and hostile inputs of issues 12 and 30 against the command line.

Every case runs ``python -m workbench ...`` in a subprocess, in a fresh temporary
folder, with its peak resident memory measured (``os.wait4``) and a time limit, and is
classified:

* ``clean``        the expected outcome: one error line and exit 2 for bad input, exit 1
                   with REJECTED for a tampered certificate, exit 0 where the input is fine,
                   exit 130 / 143 with one line and nothing left behind after a signal;
* ``traceback``    a traceback was printed, or the "internal error ... please report" path ran;
* ``overwritten``  a file the case must not touch (its inputs, earlier results) changed;
* ``accepted``     a tampered certificate checked VALID;
* ``over budget``  the peak resident memory passed the memory budget in force (at least
                   ``BASE_BYTES``, the interpreter and its libraries);
* ``killed``       still running at the time limit;
* ``left files``   a signal's run left a file or a staging folder behind;
* ``unexpected``   any other exit code (e.g. 0 for input that should be refused).

Usage::

    nice -n 10 python analyses/hostile_inputs.py [--quick | --skip-large-run] [--json FILE]
        [--study FILE]

``--quick`` skips the large files and the signal cases; ``--skip-large-run`` only the
1.15 M-row CSV, whose diagnose takes about half an hour of processor time. The script prints one line per
case and the counts; the exit code is 1 when any case is not clean. ``--study FILE`` also
writes the summary in the form ``analyses/commit_study.py`` puts into
``reports/studies/`` (``docs/hardening.md`` shows it).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


#: The seed of the random parts of the files (the noise of the runs that are fine).
SEED = 30
#: Time limit of one case [s]: the longest fine case (the 1.15 M-row CSV) takes minutes.
TIMEOUT = 1200.0


@dataclass
class Case:
    name: str
    argv: list[str]
    expect: str = "usage"                 # "usage" (2), "reject" (1 + REJECTED), "ok" (0)
    protect: list[str] = field(default_factory=list)   # files that must not change
    env: dict[str, str] = field(default_factory=dict)   # "" unsets the variable
    issue: int = 12                       # the issue that listed the case
    timeout: float = TIMEOUT              # [s]


def _csv(path: Path, t, u=None, x=None, alpha=None, header="t,u,x,alpha", prefix=b"") -> Path:
    cols = [t] + [c for c in (u, x, alpha) if c is not None]
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.9g")
    path.write_bytes(prefix + buf.getvalue().encode())
    return path


def make_files(d: Path, quick: bool, large_run: bool = True) -> dict[str, Path]:
    import scipy.io as sio

    from workbench.model.params import Parameters

    f: dict[str, Path] = {}
    t = np.arange(0, 3.0, 1e-3)
    u = 0.2 * np.sin(2 * t)
    x = np.cumsum(u) * 1e-3
    up = 0.02 * np.sin(5 * t)                               # near upright, carriage moving
    f["small"] = _csv(d / "small.csv", t, u, x, up)
    f["rig"] = Parameters.default().save(d / "rig.toml")
    f["other"] = Parameters.default().replace(a=0.4).save(d / "other.toml")
    (d / "huge_a.toml").write_text("[plant]\na = 1e300\n")
    f["huge_a"] = d / "huge_a.toml"
    f["binary_csv"] = d / "binary.csv"
    f["binary_csv"].write_bytes(bytes(range(256)) * 8)
    f["latin1_csv"] = d / "latin1.csv"
    f["latin1_csv"].write_bytes("t,u,x,alpha,bemerkung\n0,0,0,0,gr\xfc\xdfe\n".encode("latin-1"))
    f["binary_toml"] = d / "binary.toml"
    f["binary_toml"].write_bytes(b"\x00\x01\xff\xfe[plant]")
    f["latin1_toml"] = d / "latin1.toml"
    f["latin1_toml"].write_bytes("# Pendel f\xfcr Labor\n[plant]\na = 0.5\n".encode("latin-1"))
    tn = np.arange(2000)
    f["ns"] = _csv(d / "ns.csv", tn * 1e-9, 0 * tn, 0 * tn, 0.01 * np.sin(tn / 50))
    f["us"] = _csv(d / "us.csv", tn * 1e-6, 0 * tn, 0 * tn, 0.01 * np.sin(tn / 50))
    f["u1e6"] = _csv(d / "u1e6.csv", t, np.full_like(t, 1e6), x, up)
    hang = 0.3 * np.cos(4.43 * t) * np.exp(-0.05 * t)       # 0 = hanging, carriage at rest
    f["hanging"] = _csv(d / "hanging.csv", t, 0 * t, 0 * t, hang)
    f["u0_xmoves"] = _csv(d / "u0x.csv", t, 0 * t, 0.1 * np.sin(t), up)
    f["radians"] = _csv(d / "radians.csv", t, None, None, np.pi + hang, header="t,alpha")
    sio.savemat(d / "strings.mat", {"t": t, "name": "run 7", "alpha": up})
    f["strings_mat"] = d / "strings.mat"
    sio.savemat(d / "complex.mat", {"t": t, "alpha": up + 0.5j})
    f["complex_mat"] = d / "complex.mat"
    f["unc"] = d / "unc.toml"
    f["unc"].write_text("[uncertainty]\na = {normal = 0.01}\n")
    f["afile"] = d / "afile.txt"
    f["afile"].write_text("an ordinary file\n")
    (d / "folder").mkdir()
    f["folder"] = d / "folder"
    earlier = d / "earlier"
    earlier.mkdir()
    for n in ("compare.png", "comparison.txt", "pole_deviation.png"):
        (earlier / n).write_text("earlier result\n")
    f["earlier"] = earlier
    # issue 30: inputs whose cost is far above their size
    rng = np.random.default_rng(SEED)
    tb = np.arange(0, 6.0, 1e-3)                            # 6000 samples: held-out blocks
    ub = 0.2 * np.sin(2 * tb)
    f["bom"] = _csv(d / "bom.csv", tb, ub, np.cumsum(ub) * 1e-3,
                    0.02 * np.sin(5 * tb) + 1e-4 * rng.standard_normal(tb.size),
                    prefix=b"\xef\xbb\xbf")
    (d / "dotted.toml").write_text("[plant]\n" + ".".join(["k"] * 50_000) + " = 1\n")
    f["dotted"] = d / "dotted.toml"
    (d / "deep.toml").write_text("x = " + "[" * 20_000 + "]" * 20_000 + "\n")
    f["deep"] = d / "deep.toml"
    (d / "unc_huge.toml").write_text("[uncertainty]\na = {normal = 1e300}\n")
    f["unc_huge"] = d / "unc_huge.toml"
    f["bigdt"] = _csv(d / "bigdt.csv", t * 1e300, u, x, up)
    nan = up.copy()
    nan[up.size // 2] = np.nan
    f["nan"] = _csv(d / "nan.csv", t, u, x, nan)
    cols = [f"c{i}" for i in range(200_000)]
    (d / "wide.csv").write_text(",".join(["t", "u", "x", "alpha", *cols]) + "\n"
                                + ("0," * 200_003 + "0\n") * 3)
    f["wide"] = d / "wide.csv"
    fifo = d / "fifo"
    os.mkfifo(fifo)
    f["fifo"] = fifo
    try:                                  # a character device like /dev/null (root only)
        os.mknod(d / "null", 0o666 | 0o020000, os.makedev(1, 3))
        f["chardev"] = d / "null"
    except (PermissionError, AttributeError, OSError):
        pass
    if not quick:
        sio.savemat(d / "zeros.mat", {"t": t, "alpha": up, "z": np.zeros(50_000_000)},
                    do_compression=True)                    # 400 MB of zeros in 0.4 MB
        f["zeros_mat"] = d / "zeros.mat"
        with open(d / "longfirst.csv", "w") as fh:          # 70 kB header, 6 M short rows
            fh.write("t,u,x,alpha" + " " * 70_000 + "\n")
            for _ in range(60):
                fh.write("0,0,0,0\n" * 100_000)
        f["longfirst"] = d / "longfirst.csv"
        with open(d / "cr.csv", "w", newline="") as fh:   # CR-only line ends, 7 M rows
            fh.write("t,u,x,alpha\r")
            for _ in range(70):
                fh.write("0,0,0,0\r" * 100_000)
        f["cr"] = d / "cr.csv"
        tl = np.arange(0, 30, 1e-3)
        ul = 0.2 * np.sin(2 * tl)
        f["long"] = _csv(d / "long.csv", tl, ul, np.cumsum(ul) * 1e-3, 0.02 * np.sin(5 * tl))
    if not quick and large_run:   # the issue's 56 MB, 1.15 M-row CSV
        n = 1_150_000
        tb = np.arange(n) * 1e-3
        f["large"] = _csv(d / "large.csv", tb, 0.1 * np.sin(tb), 0.01 * np.cos(tb),
                          0.01 * np.sin(3 * tb))
    return f


def make_certificates(d: Path, files) -> dict[str, Path]:
    """A valid certificate (with a dual limit) and its tampered copies (fresh digests)."""
    from workbench.certify import certify
    from workbench.certify.check import canonical_digest

    cert = certify("controller", maximize=True)
    good = cert.to_dict()
    out = {"good": d / "good.json"}
    out["good"].write_text(json.dumps(good))

    def tamper(name, edit):
        c = copy.deepcopy(good)
        edit(c)
        c["digest"] = canonical_digest(c)
        out[name] = d / f"tampered_{len(out)}.json"
        out[name].write_text(json.dumps(c))

    tamper("statement", lambda c: c.__setitem__(
        "statement", c["statement"].replace(f"{c['alpha_max']:.4f}", "1.5000")))
    tamper("alpha_max_deg", lambda c: c.__setitem__("alpha_max_deg", 85.0))
    tamper("decay_rate", lambda c: c.__setitem__("decay_rate", 100.0))
    tamper("alpha_nonexistence", lambda c: c["limit"].__setitem__("alpha_nonexistence", 1.5))
    tamper("checks", lambda c: c["checks"].append({"name": "extra", "passed": False,
                                                  "detail": "failed"}))
    tamper("solver_status", lambda c: c["solver"].__setitem__("status", "infeasible"))
    tamper("cells", lambda c: c["method"].__setitem__("cells", 4096))
    tamper("margin", lambda c: c.__setitem__("margin", "x"))
    tamper("params_digest", lambda c: c.__setitem__("params_digest", "0" * 64))
    tamper("params_digest_deleted", lambda c: c.pop("params_digest"))
    tamper("P", lambda c: c["P"][0].__setitem__(0, c["P"][0][0] * 1.5))
    tamper("alpha_max", lambda c: c.__setitem__("alpha_max", 0.85))
    tamper("params", lambda c: c["params"]["design"].__setitem__("s_R", -3.0))
    tamper("extra_claim", lambda c: c.__setitem__("valid_for", "every rig"))

    # issue 30: words forged with the statement re-derived from them, as a forger would
    from workbench.certify.text import certified_statement, design_rate

    def restated(name, edit):
        def both(c):
            edit(c)
            c["statement"] = certified_statement(
                c["system"], c["matrix"], c["alpha_max"], c["gamma"], c["margin"],
                np.array(c["P"]), c["limit"],
                rate_of_design=design_rate(c["system"], c["params"]["design"]),
                solver_status=c["solver"]["status"])
        tamper(name, both)

    def domain(c):
        for k in ("alpha_nonexistence", "alpha_nonexistence_proof"):
            c["limit"].pop(k, None)
        c["limit"]["limited_by"] = "domain"
    restated("limited_by domain, dual proof removed", domain)
    restated("limited_by kappa, kappa 1e9", lambda c: (
        c["limit"].update(kappa=1e9, limited_by="kappa"), c["solver"].update(kappa=1e9)))
    restated("kappa 1e9 in limit only", lambda c: c["limit"].update(kappa=1e9))
    restated("kappa below cond(D P D)", lambda c: (
        c["limit"].update(kappa=10.0), c["solver"].update(kappa=10.0)))

    def text(name, edit):
        c = copy.deepcopy(good)
        c["digest"] = canonical_digest(c)
        t = json.dumps(c)
        bad = edit(t)
        assert bad != t, name
        out[name] = d / f"tampered_{len(out)}.json"
        out[name].write_text(bad)

    a = json.dumps(good["alpha_max"])
    text("duplicate alpha_max key", lambda t: t.replace('"alpha_max": ', '"alpha_max": 1.2, '
                                                        '"alpha_max": ', 1))
    text("duplicate statement key", lambda t: t.replace(
        '"statement": ', '"statement": "V is a Lyapunov function for |alpha| <= 1.5 rad", '
        '"statement": ', 1))
    big = "1" + "0" * 400
    text("alpha_max 10**400", lambda t: t.replace(f'"alpha_max": {a}', f'"alpha_max": {big}', 1))
    text("gamma 10**400", lambda t: t.replace('"gamma": 0.0', f'"gamma": {big}', 1))
    text("P 10**400", lambda t: t.replace('"P": [[', f'"P": [[{big}, ', 1))
    text("grid 10**400", lambda t: t.replace('"grid": [', f'"grid": [{big}, ', 1))
    c = copy.deepcopy(good)            # a 3 M-cell grid (the check would take GBs)
    c["method"]["grid"] = np.linspace(0, c["alpha_max"], 3_000_001).tolist()
    c["method"]["cells"] = 3_000_000
    c["digest"] = canonical_digest(c)
    out["3 M-cell grid"] = d / "tampered_grid_3M.json"
    out["3 M-cell grid"].write_text(json.dumps(c))
    c["method"]["grid"] = np.linspace(0, c["alpha_max"], 100_001).tolist()   # small file
    c["method"]["cells"] = 100_000
    c["digest"] = canonical_digest(c)
    out["100,000-cell grid"] = d / "tampered_grid_100k.json"
    out["100,000-cell grid"].write_text(json.dumps(c))
    return out


def make_uncertain_certificate(d: Path, files) -> Path:
    """A certificate of the rig with an [uncertainty] table (issue 30: could not be made)."""
    from workbench.certify import certify
    from workbench.model.params import Parameters

    cert = certify("observer", Parameters.load(files["unc"]), alpha_max=1.0, gamma=1.0,
                   prove_limit=False)
    return cert.write(d / "unc_cert.json")


#: The tampered certificates of issue 12 (issue 30's are listed with its cases).
ISSUE12_TAMPERED = ("statement", "alpha_max_deg", "decay_rate", "alpha_nonexistence", "checks",
                    "solver_status", "cells", "margin", "params_digest",
                    "params_digest_deleted", "P", "alpha_max", "params", "extra_claim")


def cases(f, certs, quick: bool, large_run: bool = True) -> list[Case]:
    s = {k: str(v) for k, v in f.items()}
    c = [
        # 1. certificate words
        *[Case(f"check-certificate: tampered {k}", ["check-certificate", str(p)], "reject")
          for k, p in certs.items() if k in ISSUE12_TAMPERED],
        Case("check-certificate: valid", ["check-certificate", str(certs["good"])], "ok"),
        Case("check-certificate --params same rig",
             ["check-certificate", str(certs["good"]), "--params", s["rig"]], "ok"),
        Case("check-certificate --params other rig",
             ["check-certificate", str(certs["good"]), "--params", s["other"]], "reject"),
        # 2. memory
        Case("diagnose --resample 1e-9", ["diagnose", s["small"], "--resample", "1e-9",
                                          "--no-progress"], protect=[s["small"]]),
        Case("diagnose --resample 10 (NaN to int)", ["diagnose", s["small"], "--resample", "10",
                                                     "--no-progress"]),
        Case("diagnose --resample nan", ["diagnose", s["small"], "--resample", "nan"]),
        Case("diagnose, memory budget 0.01 GB", ["diagnose", s["small"], "--no-progress"],
             env={"WORKBENCH_MEMORY_GB": "0.01"}),
        # 3. files overwritten
        Case("diagnose data.csv --json data.csv", ["diagnose", s["small"], "--json", s["small"]],
             protect=[s["small"]]),
        Case("gains --params rig --json rig", ["gains", "--alpha", "0.3", "--params", s["rig"],
                                               "--json", s["rig"]], protect=[s["rig"]]),
        Case("gains --params rig --json rig --force",
             ["gains", "--alpha", "0.3", "--params", s["rig"], "--json", s["rig"], "--force"],
             protect=[s["rig"]]),
        Case("reproduce --params rig --json rig", ["reproduce", "--params", s["rig"], "--json",
                                                   s["rig"]], protect=[s["rig"]]),
        Case("certify --json data.csv", ["certify", "--alpha-max", "0.5", "--json", s["small"]],
             protect=[s["small"]]),
        Case("certify --json data.csv --force", ["certify", "--alpha-max", "0.5", "--json",
                                                 s["small"], "--force"], protect=[s["small"]]),
        Case("params --write over --params", ["params", "--params", s["rig"], "--write", s["rig"],
                                              "--force"], protect=[s["rig"]]),
        Case("params --write existing file", ["params", "--write", s["other"]],
             protect=[s["other"]]),
        Case("diagnose --out with earlier figures", ["diagnose", s["small"], "--out", s["earlier"]],
             protect=[str(f["earlier"] / "compare.png")]),
        Case("reproduce --out with earlier results", ["reproduce", "--out", s["earlier"]],
             protect=[str(f["earlier"] / "comparison.txt")]),
        Case("verify --plots with earlier plots", ["verify", "--points", "11", "--plots",
                                                   s["earlier"]],
             protect=[str(f["earlier"] / "pole_deviation.png")]),
        Case("report --out existing file", ["report", "--out", s["afile"], "--json", s["rig"]],
             protect=[s["afile"], s["rig"]]),
        # 4. tracebacks
        Case("gains --json /proc/x.json", ["gains", "--alpha", "0.3", "--json", "/proc/x.json"]),
        Case("gains --json into a file", ["gains", "--alpha", "0.3", "--json",
                                          s["afile"] + "/x.json"], protect=[s["afile"]]),
        Case("gains --json a folder", ["gains", "--alpha", "0.3", "--json", s["folder"]]),
        Case("verify --plots an existing file", ["verify", "--points", "11", "--plots", s["afile"]],
             protect=[s["afile"]]),
        Case("diagnose --out an existing file", ["diagnose", s["small"], "--out", s["afile"]],
             protect=[s["afile"]]),
        Case("reproduce --out an existing file", ["reproduce", "--out", s["afile"]],
             protect=[s["afile"]]),
        Case("certify --out an existing file", ["certify", "--alpha-max", "0.3", "--out",
                                                s["afile"]], protect=[s["afile"]]),
        Case("sweep --out an existing file", ["sweep", "--out", s["afile"]], protect=[s["afile"]]),
        Case("report --out /proc/x.pdf", ["report", "--out", "/proc/x.pdf"]),
        Case("diagnose 1 ns sample interval", ["diagnose", s["ns"], "--no-progress"]),
        Case("diagnose 1 us sample interval", ["diagnose", s["us"], "--no-progress"]),
        Case("diagnose binary CSV", ["diagnose", s["binary_csv"]], protect=[s["binary_csv"]]),
        Case("diagnose latin-1 CSV", ["diagnose", s["latin1_csv"]]),
        Case("gains --params binary TOML", ["gains", "--alpha", "0", "--params", s["binary_toml"]]),
        Case("gains --params latin-1 TOML", ["gains", "--alpha", "0", "--params", s["latin1_toml"]]),
        Case("diagnose .mat with a string variable",
             ["diagnose", s["strings_mat"], "--columns", "t=t,alpha=name"]),
        Case("check-certificate a binary file", ["check-certificate", s["binary_csv"]], "reject"),
        # 5. silent wrong results
        Case("gains with a = 1e300", ["gains", "--alpha", "0.3", "--params", s["huge_a"]]),
        Case("diagnose u = 1e6 m/s", ["diagnose", s["u1e6"], "--no-progress"]),
        Case("diagnose hanging logged as 0", ["diagnose", s["hanging"], "--no-progress"]),
        Case("diagnose u = 0 while x moves", ["diagnose", s["u0_xmoves"], "--no-progress"]),
        Case("diagnose .mat complex values", ["diagnose", s["complex_mat"], "--columns",
                                              "t=t,alpha=alpha"]),
        Case("diagnose alpha:deg on radians", ["diagnose", s["radians"], "--columns",
                                               "t=t,alpha=alpha:deg"]),
        Case("verify --tol -1", ["verify", "--tol", "-1"]),
        Case("verify --tol 0", ["verify", "--tol", "0"]),
        # 6. misleading messages
        Case("diagnose a directory", ["diagnose", s["folder"]]),
        Case("diagnose --add X X", ["diagnose", s["small"], "--add", "joint_coulomb",
                                    "joint_coulomb"]),
        Case("gains --alpha -inf", ["gains", "--alpha", "-inf"]),
        Case("gains --alpha nan", ["gains", "--alpha", "nan"]),
        Case("diagnose --time-range -5:-1", ["diagnose", s["small"], "--time-range", "-5:-1"]),
        Case("verify --points 10**9", ["verify", "--points", "1000000000"]),
        Case("audit --samples 0", ["audit", "--samples", "0"]),
        Case("unknown option", ["gains", "--alpha", "0", "--zzz"]),
        # robustness and montecarlo (issue 11's commands under issue 12's rules)
        Case("montecarlo --runs 0", ["montecarlo", "--params", s["unc"], "--runs", "0"]),
        Case("montecarlo --runs -3", ["montecarlo", "--params", s["unc"], "--runs", "-3"]),
        Case("montecarlo --run out of range", ["montecarlo", "--params", s["unc"], "--runs", "3",
                                               "--run", "3"]),
        Case("montecarlo --run -1", ["montecarlo", "--params", s["unc"], "--run", "-1"]),
        Case("montecarlo --mode gp", ["montecarlo", "--params", s["unc"], "--mode", "gp"]),
        Case("montecarlo unreachable --scheduler",
             ["montecarlo", "--params", s["unc"], "--runs", "2", "--no-progress", "--scheduler",
              "tcp://127.0.0.1:9", "--out", str(f["folder"] / "mc")]),
        Case("montecarlo --json over --params", ["montecarlo", "--params", s["unc"], "--json",
                                                 s["unc"], "--force"], protect=[s["unc"]]),
        Case("montecarlo --out an existing file", ["montecarlo", "--params", s["unc"], "--out",
                                                   s["afile"]], protect=[s["afile"]]),
        Case("robustness --truth missing file", ["robustness", "--truth", s["folder"] + "/no.toml"]),
        Case("robustness --truth malformed TOML", ["robustness", "--truth", s["binary_toml"]]),
        Case("robustness --truth a folder", ["robustness", "--truth", s["folder"]]),
        Case("robustness --margins unknown", ["robustness", "--margins", "wind"]),
        Case("robustness --modes unknown", ["robustness", "--modes", "gp"]),
        Case("robustness --angles not numbers", ["robustness", "--angles", "0,x"]),
        Case("robustness --json over --truth", ["robustness", "--truth", s["rig"], "--json",
                                                s["rig"], "--force"], protect=[s["rig"]]),
        Case("robustness --out an existing file", ["robustness", "--out", s["afile"]],
             protect=[s["afile"]]),
        # fine inputs stay fine
        Case("diagnose BOM header (fine)", ["diagnose", s["bom"], "--no-progress", "--candidates",
                                            "angle_offset", "--max-steps", "1"], "ok",
             protect=[s["bom"]]),
        Case("gains --alpha -0.3 (fine)", ["gains", "--alpha", "-0.3"], "ok"),
    ]
    # issue 30 ----------------------------------------------------------------------
    I = 30
    c += [
        # 1. the memory budget for every input
        Case("TOML 50,000-part dotted key", ["gains", "--alpha", "0.3", "--params", s["dotted"]],
             issue=I),
        Case("TOML nested 20,000 deep", ["gains", "--alpha", "0.3", "--params", s["deep"]],
             issue=I),
        Case("diagnose --horizon 1e9", ["diagnose", s["small"], "--horizon", "1000000000",
                                        "--no-progress"], issue=I),
        Case("certify --cells 10000000", ["certify", "--cells", "10000000", "--no-pdf"],
             issue=I),
        Case("reproduce --n-train 1e9", ["reproduce", "--n-train", "1000000000"], issue=I),
        Case("verify --points 1000000", ["verify", "--points", "1000000"], issue=I),
        Case("CSV header of 200,000 columns", ["diagnose", s["wide"], "--no-progress"],
             protect=[s["wide"]], issue=I),
        *[Case(f"check-certificate: {k}", ["check-certificate", str(p)], "reject", issue=I)
          for k, p in certs.items() if "cell grid" in k],
        # 2. certificates whose words cannot be forged
        *[Case(f"check-certificate: {k}", ["check-certificate", str(p)], "reject", issue=I)
          for k, p in certs.items() if any(w in k for w in ("domain", "kappa", "duplicate",
                                                           "10**400"))],
        Case("certify a rig with [uncertainty] (fine)",
             ["certify", "--system", "observer", "--params", s["unc"], "--alpha-max", "1.0",
              "--gamma", "1.0", "--no-pdf", "--out", str(f["folder"] / "unc")], "ok",
             protect=[s["unc"]], issue=I),
        Case("check-certificate --params the [uncertainty] rig (fine)",
             ["check-certificate", s["unc_cert"], "--params", s["unc"]], "ok", issue=I),
        # 4. other edges
        Case("diagnose time steps of 1e300 s", ["diagnose", s["bigdt"], "--no-progress"],
             issue=I),
        Case("diagnose --memory-gb 1e300", ["diagnose", s["small"], "--memory-gb", "1e300"],
             issue=I),
        Case("WORKBENCH_MEMORY_GB=1e300", ["diagnose", s["small"], "--no-progress"],
             env={"WORKBENCH_MEMORY_GB": "1e300"}, issue=I),
        Case("audit --seed -1", ["audit", "--seed", "-1"], issue=I),
        Case("report --seed -1", ["report", "--seed", "-1"], issue=I),
        Case("gains --json FIFO --force", ["gains", "--alpha", "0.3", "--json", s["fifo"],
                                           "--force"], protect=[s["fifo"]], issue=I),
        *([Case("gains --json character device --force",
                ["gains", "--alpha", "0.3", "--json", s["chardev"], "--force"],
                protect=[s["chardev"]], issue=I)] if "chardev" in s else []),
        Case("--params ''", ["gains", "--alpha", "0.3", "--params", ""], issue=I),
        Case("sweep --dims ''", ["sweep", "--dims", ""], issue=I),
        Case("[uncertainty] a = {normal = 1e300}", ["montecarlo", "--params", s["unc_huge"],
                                                    "--runs", "2"], issue=I),
        Case("report --data with a NaN in the middle", ["report", "--data", s["nan"], "--out",
                                                        str(f["folder"] / "r.pdf")], issue=I),
        Case("WORKBENCH_TRACEBACK=0 (fine)", ["gains", "--alpha", "0.3"], "ok",
             env={"WORKBENCH_TRACEBACK": "0"}, issue=I),
    ]
    if not quick:
        c += [
            Case(".mat 400 MB of compressed zeros as alpha",
                 ["diagnose", s["zeros_mat"], "--columns", "t=t,alpha=z", "--no-progress"],
                 protect=[s["zeros_mat"]], issue=I),
            Case(".mat 400 MB of compressed zeros, unmapped (alpha from hanging)",
                 ["diagnose", s["zeros_mat"], "--columns", "t=t,alpha=alpha", "--no-progress"],
                 protect=[s["zeros_mat"]], issue=I),
            Case("CSV 70 kB first line + 6 M short rows", ["diagnose", s["longfirst"],
                                                           "--no-progress"], issue=I),
            Case("CSV CR-only line endings, 7 M rows", ["diagnose", s["cr"], "--no-progress"],
                 issue=I),
        ]
    if not quick and large_run:
        # fine: a 19-minute log at 1 kHz fits the 2 GiB budget (issue 9), so diagnose
        # runs it to the end (exit 0) within the budget
        c.append(Case("diagnose 1.15 M-row CSV (56 MB, fine)", ["diagnose", s["large"],
                                                               "--no-progress"], "ok",
                      protect=[s["large"]], env={"WORKBENCH_MEMORY_GB": ""},
                      timeout=3 * TIMEOUT))
    return c


def _limit(env: dict[str, str]) -> int:
    """The memory a case may use [bytes]: the budget in force for it, at least the base
    memory of the interpreter and its libraries (``BASE_BYTES``)."""
    from workbench.ident.data.size import BASE_BYTES
    from workbench.validate import memory_budget

    old = os.environ.get("WORKBENCH_MEMORY_GB")
    v = env.get("WORKBENCH_MEMORY_GB", old)
    try:
        if v:
            os.environ["WORKBENCH_MEMORY_GB"] = v
        else:
            os.environ.pop("WORKBENCH_MEMORY_GB", None)
        try:
            budget = memory_budget()
        except ValueError:                # a value the command refuses: the default applies
            os.environ.pop("WORKBENCH_MEMORY_GB", None)
            budget = memory_budget()
    finally:
        if old is None:
            os.environ.pop("WORKBENCH_MEMORY_GB", None)
        else:
            os.environ["WORKBENCH_MEMORY_GB"] = old
    return max(budget, BASE_BYTES)


def _rss(pid: int) -> int:
    """Resident memory of a running process [bytes] (0 when it cannot be read)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


@dataclass
class Run:
    """One subprocess run of the command line."""

    rc: int | None
    out: str
    err: str
    seconds: float
    peak_rss: int                         # [bytes], from os.wait4
    killed: str = ""                      # "time" or "memory" when the run was stopped


# A small launcher between this script and the command: the peak memory the kernel reports
# for a child (``ru_maxrss``) starts at its parent's when it forks, and this script holds
# NumPy, SciPy and CasADi. The launcher (the bare interpreter, about 10 MiB) forks and execs
# the command with the signal dispositions a user's shell gives it (a background job
# ignores SIGINT, and the child would inherit that), writes its pid, waits for it, and
# writes its exit code and peak memory.
LAUNCHER = r"""
import os, signal, sys
status = sys.argv[1]
pid = os.fork()
if pid == 0:
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    os.execv(sys.executable, [sys.executable, "-m", "workbench", *sys.argv[2:]])
with open(status, "w") as fh:
    fh.write(f"{pid}\n")
for s in (signal.SIGINT, signal.SIGTERM):
    signal.signal(s, lambda n, f: os.kill(pid, n))
while True:
    try:
        _, st, ru = os.wait4(pid, 0)
        break
    except InterruptedError:
        continue
with open(status, "a") as fh:
    fh.write(f"{os.waitstatus_to_exitcode(st)} {ru.ru_maxrss}\n")
"""


def start(argv: list[str], cwd: Path, env: dict[str, str]) -> tuple[subprocess.Popen, Path]:
    """Start ``python -m workbench ARGV`` through :data:`LAUNCHER`; its logs and status
    go to a temporary folder."""
    e = dict(os.environ)
    for k, v in env.items():
        if v:
            e[k] = v
        else:
            e.pop(k, None)
    logs = Path(tempfile.mkdtemp(prefix="hostile-log-"))
    p = subprocess.Popen([sys.executable, "-c", LAUNCHER, str(logs / "status"), *argv],
                         cwd=cwd, env=e, stdout=open(logs / "out", "w"),
                         stderr=open(logs / "err", "w"), stdin=subprocess.DEVNULL)
    RUNNING[p.pid] = logs
    return p, logs


#: The launchers running now (pid -> log folder): stopped with this script.
RUNNING: dict[int, Path] = {}


def _stop_all(signum, frame):
    """This script interrupted: stop the commands it started, then leave."""
    for logs in list(RUNNING.values()):
        pid = command_pid(logs, timeout=0.0)
        if pid:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    raise SystemExit(128 + signum)


def command_pid(logs: Path, timeout: float = 30.0) -> int | None:
    """The pid of the command the launcher started (None if it did not say in time)."""
    t0 = time.perf_counter()
    while True:
        with contextlib.suppress(OSError, ValueError, IndexError):
            return int((logs / "status").read_text().split()[0])
        if time.perf_counter() - t0 >= timeout:
            return None
        time.sleep(0.01)


def finish(p: subprocess.Popen, logs: Path, t0: float, limit: int,
           timeout: float = TIMEOUT) -> Run:
    """Wait for ``p`` (polling the command's memory; stopped above ``limit`` + 1 GiB, to
    spare the shared machine, or after ``timeout`` s) and collect the command's exit code
    and peak memory."""
    killed = ""
    pid = command_pid(logs)
    while p.poll() is None:
        if not killed and time.perf_counter() - t0 > timeout:
            killed = "time"
        elif not killed and pid and _rss(pid) > limit + 2 ** 30:
            killed = "memory"
        if killed and pid:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)
    RUNNING.pop(p.pid, None)
    words = (logs / "status").read_text().split() if (logs / "status").exists() else []
    rc, peak = (int(words[1]), int(words[2]) * 1024) if len(words) >= 3 else (p.returncode, 0)
    out, err = (logs / "out").read_text(errors="replace"), (logs / "err").read_text(
        errors="replace")
    for x in logs.iterdir():
        x.unlink()
    logs.rmdir()
    return Run(rc, out, err, time.perf_counter() - t0, peak, killed)


def run_case(case: Case, cwd: Path) -> tuple[str, Run]:
    before = {p: Path(p).read_bytes() for p in case.protect if Path(p).is_file()}
    kinds = {p: os.lstat(p).st_mode for p in case.protect if os.path.lexists(p)}
    limit = _limit(case.env)
    t0 = time.perf_counter()
    p, logs = start(case.argv, cwd, case.env)
    r = finish(p, logs, t0, limit, timeout=case.timeout)
    e, rc = r.err, r.rc
    if r.killed == "time":
        return "killed", r
    if r.killed == "memory" or r.peak_rss > limit:
        return "over budget", r
    if "internal error" in e or "Traceback" in e:
        return "traceback", r
    if any(Path(p).read_bytes() != b for p, b in before.items()) or any(
            not os.path.lexists(p) or os.lstat(p).st_mode != m for p, m in kinds.items()):
        return "overwritten", r
    if case.expect == "reject":
        if rc == 0:
            return "accepted", r
        ok = rc == 1 and "REJECTED" in r.out or rc == 2
        return ("clean" if ok else "unexpected"), r
    want = {"usage": 2, "ok": 0}[case.expect]
    if rc == want and (want == 0 or e.strip().count("\n") == 0 or "usage:" in e):
        return "clean", r
    return "unexpected", r


def _last(r: Run) -> str:
    """The line that says why: a rejected certificate's first reason, else the last line."""
    if "REJECTED" in r.out:
        reasons = [x.strip()[2:] for x in r.out.splitlines() if x.strip().startswith("- ")]
        if reasons:
            return reasons[0]
    return (r.err.strip().splitlines() or r.out.strip().splitlines() or [""])[-1]


def signal_case(argv: list[str], folder: Path, delay: float, signum: int,
                after: str | None = None) -> tuple[str, Run]:
    """``signum`` to a command ``delay`` s after it starts (or, with ``after``, as soon as a
    file matching that pattern appears in ``folder``, at most ``delay`` s), in the empty
    ``folder`` it writes into: exit 128 + signum, one line, no traceback, and nothing left
    in the folder (no file, no staging folder), whatever it had written."""
    folder.mkdir()
    limit = _limit({})
    t0 = time.perf_counter()
    p, logs = start(argv, folder, {})
    pid = command_pid(logs)               # the delay counts from the command's fork
    t1 = time.perf_counter()
    while time.perf_counter() - t1 < delay and p.poll() is None:
        if after and any(folder.glob(after)):
            break
        time.sleep(0.05 if after else min(0.05, delay))
    with contextlib.suppress(ProcessLookupError, TypeError):
        os.kill(pid, signum)
    r = finish(p, logs, t0, limit, timeout=delay + 120)
    left = sorted(str(x.relative_to(folder)) for x in folder.rglob("*"))
    lines = [x for x in r.err.strip().splitlines() if x.strip()]
    if r.killed == "time":
        return "killed", r
    if "Traceback" in r.err or "internal error" in r.err:
        return "traceback", r
    if r.rc == 0:
        r.err += "\nthe command finished before the signal"
        return "unexpected", r
    if left:
        r.err += f"\nleft {left[:5]}"
        return "left files", r
    if r.rc == 128 + signum and len(lines) == 1:
        return "clean", r
    return "unexpected", r


def concurrent_case(cwd: Path) -> tuple[str, Run]:
    """Two ``verify --json same.json`` at once, without --force: one writes, the other
    refuses (exit 2); the file is the whole JSON of one of them."""
    limit = _limit({})
    argv = ["verify", "--points", "101", "--json", "same.json"]
    t0 = time.perf_counter()
    runs = [start(argv, cwd, {}) for _ in range(2)]
    done = [finish(p, logs, t0, limit) for p, logs in runs]
    r = max(done, key=lambda x: x.peak_rss)
    r = Run(None, "", "; ".join(_last(x) for x in done), r.seconds, r.peak_rss,
            next((x.killed for x in done if x.killed), ""))
    codes = sorted(x.rc for x in done)
    r.rc = codes[-1]
    try:
        json.loads((cwd / "same.json").read_text())
        whole = True
    except (OSError, ValueError):
        whole = False
    if r.killed:
        return "killed", r
    if codes == [0, 2] and whole:
        return "clean", r
    return "unexpected", r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="skip the large files and the signal cases")
    ap.add_argument("--skip-large-run", action="store_true",
                    help="skip only the 1.15 M-row CSV (its diagnose takes about half an "
                         "hour of processor time); the signal cases run")
    ap.add_argument("--json", metavar="FILE", default=None, help="write the results as JSON")
    ap.add_argument("--study", metavar="FILE", default=None,
                    help="write the summary for reports/studies/ (analyses/commit_study.py)")
    a = ap.parse_args(argv)
    results = []
    t_start = time.perf_counter()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop_all)

    def record(name, kind, r, issue):
        results.append({"case": name, "issue": issue, "result": kind, "exit": r.rc,
                        "seconds": round(r.seconds, 2),
                        "peak_rss_mib": round(r.peak_rss / 2 ** 20, 1),
                        "message": _last(r)[:300]})
        print(f"{kind:11s} exit {r.rc!s:4s} {r.peak_rss / 2 ** 20:7.0f} MiB {r.seconds:6.1f} s "
              f"{name}: {_last(r)[:150]}", flush=True)

    with tempfile.TemporaryDirectory(prefix="hostile-") as tmp:
        d = Path(tmp)
        f = make_files(d, a.quick, not a.skip_large_run)
        certs = make_certificates(d, f)
        f["unc_cert"] = make_uncertain_certificate(d, f)
        for case in cases(f, certs, a.quick, not a.skip_large_run):
            kind, r = run_case(case, d)
            record(case.name, kind, r, case.issue)
        conc = d / "concurrent"
        conc.mkdir()
        kind, r = concurrent_case(conc)
        record("two verify --json same.json at once", kind, r, 30)
        if not a.quick:
            long = str(f["long"])
            for name, argv, delay, signum, issue, *after in (
                    # the 10-seed ablation keeps it running well past the signal
                    ("Ctrl-C during reproduce", ["reproduce", "--ablation-seeds", "10", "--out",
                                                 "o"], 6.0, signal.SIGINT, 12),
                    ("Ctrl-C during diagnose --auto", ["diagnose", long, "--auto",
                                                       "--no-progress", "--out", "o"], 8.0,
                     signal.SIGINT, 12),
                    ("Ctrl-C while importing (1.5 s)", ["diagnose", long, "--json",
                                                        "out.json"], 1.5, signal.SIGINT, 30),
                    ("SIGTERM while importing (1 s)", ["diagnose", long, "--json",
                                                       "out.json"], 1.0, signal.SIGTERM, 30),
                    ("Ctrl-C 12 s into diagnose --auto --json --out",
                     ["diagnose", long, "--auto", "--no-progress", "--json", "out.json",
                      "--out", "o"], 12.0, signal.SIGINT, 30),
                    ("SIGTERM 10 s into diagnose --auto --json --out",
                     ["diagnose", long, "--auto", "--no-progress", "--json", "out.json",
                      "--out", "o"], 10.0, signal.SIGTERM, 30),
                    ("Ctrl-C 3 s into diagnose --json", ["diagnose", long, "--no-progress",
                                                         "--json", "out.json"], 3.0,
                     signal.SIGINT, 30),
                    ("Ctrl-C during certify --system both (after the controller's files)",
                     ["certify", "--system", "both", "--json", "c.json", "--out", "o"], 300.0,
                     signal.SIGINT, 30, "o/controller_*.pdf"),
                    ("SIGTERM during reproduce --out", ["reproduce", "--ablation-seeds", "10",
                                                        "--out", "o"], 6.0, signal.SIGTERM,
                     30)):
                folder = d / f"signal{len(results)}"
                kind, r = signal_case(argv, folder, delay, signum, *after)
                record(name, kind, r, issue)
    kinds = ("clean", "traceback", "overwritten", "accepted", "over budget", "killed",
             "left files", "unexpected")
    counts = {k: sum(r["result"] == k for r in results) for k in kinds}
    print(f"\n{len(results)} cases: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    peak = max(results, key=lambda r: r["peak_rss_mib"])
    print(f"largest peak resident memory: {peak['peak_rss_mib']:.0f} MiB ({peak['case']}); "
          f"budget {_limit({}) / 2 ** 20:.0f} MiB")
    summary = {"counts": counts, "cases": results}
    if a.json:
        Path(a.json).write_text(json.dumps(summary, indent=2) + "\n")
    if a.study:
        Path(a.study).write_text(json.dumps(study_record(summary, a, time.perf_counter()
                                                         - t_start), indent=1) + "\n")
    return 0 if counts["clean"] == len(results) else 1


def _commit() -> str:
    """The short commit of the code, or "unknown" when the work tree is not clean."""
    root = Path(__file__).resolve().parents[1]
    try:
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, check=True).stdout
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                             capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha if not dirty.strip() else "unknown"


def study_record(summary: dict, args, wall_s: float) -> dict:
    """The summary in the layout of ``reports/studies/`` (kind ``hostile_inputs``)."""
    import platform

    from workbench.ident.data.size import BASE_BYTES
    from workbench.validate import memory_budget

    command = "python analyses/hostile_inputs.py" + (" --quick" if args.quick else "") + (
        " --skip-large-run" if args.skip_large_run else "")
    commit = _commit()
    return {"study": "hostile_inputs", "command": command, "seed": SEED,
            "settings": {"command": command, "seed": SEED, "commit": commit,
                         "quick": bool(args.quick),
                         "skip_large_run": bool(args.skip_large_run), "timeout_s": TIMEOUT,
                         "budget_mib": round(memory_budget() / 2 ** 20),
                         "base_mib": round(BASE_BYTES / 2 ** 20),
                         "python": platform.python_version()},
            "wall_s": round(wall_s, 1), "counts": summary["counts"],
            "cases": summary["cases"]}


if __name__ == "__main__":
    sys.exit(main())
