"""Re-run issue 12's list of bad and hostile inputs against the command line and count.

Every case runs ``workbench.cli.main`` (in this process; Ctrl-C and one whole-program run
in a subprocess) in a fresh temporary folder and is classified:

* ``clean``        the expected outcome: one error line and exit 2 for bad input, exit 1
                   with REJECTED for a tampered certificate, exit 0 where the input is fine;
* ``traceback``    an exception escaped, or the "internal error ... please report" path ran;
* ``overwritten``  a file the case must not touch (its inputs, earlier results) changed;
* ``accepted``     a tampered certificate checked VALID;
* ``unexpected``   any other exit code (e.g. 0 for input that should be refused).

Usage::

    python analyses/hostile_inputs.py [--quick] [--json FILE]

``--quick`` skips the 1.15 M-row CSV and the subprocess cases. The script prints one line
per case and the counts; the exit code is 1 when any case is not clean.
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


@dataclass
class Case:
    name: str
    argv: list[str]
    expect: str = "usage"                 # "usage" (2), "reject" (1 + REJECTED), "ok" (0)
    protect: list[str] = field(default_factory=list)   # files that must not change
    env: dict[str, str] = field(default_factory=dict)


def _csv(path: Path, t, u=None, x=None, alpha=None, header="t,u,x,alpha", prefix=b"") -> Path:
    cols = [t] + [c for c in (u, x, alpha) if c is not None]
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(cols), delimiter=",", header=header, comments="", fmt="%.9g")
    path.write_bytes(prefix + buf.getvalue().encode())
    return path


def make_files(d: Path, quick: bool) -> dict[str, Path]:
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
    f["bom"] = _csv(d / "bom.csv", t, u, x, up, prefix=b"\xef\xbb\xbf")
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
    if not quick:   # the 56 MB, 1.15 M-row CSV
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
        out[name] = d / f"tampered_{name}.json"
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
    return out


def cases(f, certs, quick: bool) -> list[Case]:
    s = {k: str(v) for k, v in f.items()}
    c = [
        # 1. certificate words
        *[Case(f"check-certificate: tampered {k}", ["check-certificate", str(p)], "reject")
          for k, p in certs.items() if k != "good"],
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
    if not quick:
        c.append(Case("diagnose 1.15 M-row CSV (56 MB)", ["diagnose", s["large"],
                                                         "--no-progress"],
                      protect=[s["large"]], env={"WORKBENCH_MEMORY_GB": ""}))
    return c


def run_case(case: Case, cwd: Path) -> tuple[str, int | None, str]:
    from workbench.cli import main

    before = {p: Path(p).read_bytes() for p in case.protect if Path(p).is_file()}
    old_env = {k: os.environ.get(k) for k in case.env}
    for k, v in case.env.items():
        if v:
            os.environ[k] = v
        else:
            os.environ.pop(k, None)
    out, err = io.StringIO(), io.StringIO()
    escaped = None
    prev = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(case.argv)
            except SystemExit as exc:         # argparse usage errors
                rc = exc.code
            except BaseException as exc:      # noqa: BLE001 - that is what is counted
                rc, escaped = None, exc
    finally:
        os.chdir(prev)
        for k, v in old_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    e = err.getvalue()
    last = (e.strip().splitlines() or out.getvalue().strip().splitlines() or [""])[-1]
    if escaped is not None or "internal error" in e or "Traceback" in e:
        return "traceback", rc, repr(escaped) if escaped else last
    if any(Path(p).read_bytes() != b for p, b in before.items()):
        return "overwritten", rc, last
    if case.expect == "reject":
        if rc == 0:
            return "accepted", rc, last
        ok = rc == 1 and "REJECTED" in out.getvalue() or rc == 2
        return ("clean" if ok else "unexpected"), rc, last
    want = {"usage": 2, "ok": 0}[case.expect]
    if rc == want and (want == 0 or e.strip().count("\n") == 0 or "usage:" in e):
        return "clean", rc, last
    return "unexpected", rc, last


def ctrl_c_case(argv: list[str], out: Path, cwd: Path, delay: float) -> tuple[str, int | None, str]:
    """SIGINT to a running command after ``delay`` s: exit 130, one line, nothing in ``out``."""
    # a shell that starts this script in the background ignores SIGINT, and the child would
    # inherit that: give the command the disposition it has when a user runs it
    p = subprocess.Popen([sys.executable, "-m", "workbench.cli", *argv],
                         cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    try:
        so, se = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        return "unexpected", None, "did not stop within 60 s of Ctrl-C"
    left = [x.name for x in out.rglob("*")] if out.exists() else []
    if "Traceback" in se:
        return "traceback", p.returncode, se.strip().splitlines()[-1]
    if p.returncode == 130 and not left:
        return "clean", 130, se.strip().splitlines()[-1] if se.strip() else ""
    return "unexpected", p.returncode, f"left {left}; {se.strip()[-200:]}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="skip the 1.15 M-row CSV and the subprocess (Ctrl-C) case")
    ap.add_argument("--json", metavar="FILE", default=None, help="write the results as JSON")
    a = ap.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory(prefix="hostile-") as tmp:
        d = Path(tmp)
        f = make_files(d, a.quick)
        certs = make_certificates(d, f)
        for case in cases(f, certs, a.quick):
            t0 = time.perf_counter()
            kind, rc, msg = run_case(case, d)
            results.append({"case": case.name, "result": kind, "exit": rc, "message": msg,
                            "seconds": round(time.perf_counter() - t0, 2)})
            print(f"{kind:11s} exit {rc!s:4s} {case.name}: {msg[:150]}", flush=True)
        if not a.quick:
            t = np.arange(0, 30, 1e-3)
            u = 0.2 * np.sin(2 * t)
            long = _csv(d / "long.csv", t, u, np.cumsum(u) * 1e-3, 0.02 * np.sin(5 * t))
            for name, argv, out, delay in (
                    # the 10-seed ablation keeps it running well past the signal (about 20 s)
                    ("reproduce", ["reproduce", "--ablation-seeds", "10", "--out",
                                   str(d / "int1")], d / "int1", 6.0),
                    ("diagnose --auto", ["diagnose", str(long), "--auto", "--no-progress",
                                         "--out", str(d / "int2")], d / "int2", 8.0)):
                kind, rc, msg = ctrl_c_case(argv, out, d, delay)
                results.append({"case": f"Ctrl-C during {name}", "result": kind, "exit": rc,
                                "message": msg})
                print(f"{kind:11s} exit {rc!s:4s} Ctrl-C during {name}: {msg[:150]}")
    counts = {k: sum(r["result"] == k for r in results)
              for k in ("clean", "traceback", "overwritten", "accepted", "unexpected")}
    print(f"\n{len(results)} cases: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if a.json:
        Path(a.json).write_text(json.dumps({"counts": counts, "cases": results}, indent=2) + "\n")
    return 0 if counts["clean"] == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
