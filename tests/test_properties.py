"""Property-based tests (hypothesis) of the hardening of issue 12.

Every loader, the parameter set, the gains, the certificate checker and the command line
either succeed or raise one of the workbench's own errors (exit 2): never another
exception, never a changed input file, never an accepted edit of what a certificate
vouches for. The default run uses few examples (seconds); ``-m slow`` runs many more.
"""

from __future__ import annotations

import copy
import io
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from workbench.errors import WorkbenchError  # noqa: E402

FAST = settings(max_examples=20, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
SLOW = settings(max_examples=300, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30))
json_leaf = st.one_of(st.none(), st.booleans(), st.floats(allow_nan=False, allow_infinity=False),
                      st.integers(-10**6, 10**6), st.text(max_size=12))
json_value = st.recursive(json_leaf, lambda c: st.one_of(st.lists(c, max_size=3),
                                                         st.dictionaries(st.text(max_size=5), c,
                                                                         max_size=3)),
                          max_leaves=6)


# ----------------------------------------------------------------- loaders
def _csv_text():
    cell = st.one_of(st.floats(allow_nan=True).map(repr), st.integers(-5, 5).map(str),
                     st.sampled_from(["", "nan", "inf", "1e400", "x", "\ufeff", "0x10", "1,5"]))
    header = st.lists(st.sampled_from(["t", "u", "x", "alpha", "\ufefft", "extra", "t"]),
                      min_size=0, max_size=5)
    return st.tuples(header, st.lists(st.lists(cell, max_size=5), max_size=30)).map(
        lambda hr: ",".join(hr[0]) + "\n" + "\n".join(",".join(r) for r in hr[1]))


def _load_csv_ok_or_clean(tmp_path, data: bytes):
    from workbench.ident.data.measurements import load_measurement

    p = tmp_path / "f.csv"
    p.write_bytes(data)
    try:
        m = load_measurement(p)
        assert np.all(np.isfinite(m.outputs)) and np.all(np.diff(m.time) > 0)
    except WorkbenchError:
        pass
    assert p.read_bytes() == data


@FAST
@given(text=_csv_text())
def test_csv_loader_text(tmp_path, text):
    _load_csv_ok_or_clean(tmp_path, text.encode("utf-8", "surrogatepass"))


@FAST
@given(data=st.binary(max_size=300))
def test_csv_loader_bytes(tmp_path, data):
    _load_csv_ok_or_clean(tmp_path, data)


def _mat_values():
    arr = st.integers(1, 40).flatmap(lambda n: st.one_of(
        st.just(np.arange(n) * 1e-3),
        st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=n, max_size=n).map(np.array),
        st.just(np.arange(n) * 1e-3 + 1j),
        st.just(np.full(n, 3.0, dtype=complex)),
        st.text(max_size=8),
        st.just(np.arange(n, dtype=np.int16)),
        st.just(np.zeros((n, 2)))))
    return st.dictionaries(st.sampled_from(["t", "a", "b", "s"]), arr, min_size=1, max_size=4)


@FAST
@given(variables=_mat_values(),
       cmap=st.sampled_from(["t=t,alpha=a", "t=t,alpha=b,u=s", "t=a,alpha=t", "t=t,alpha=a:deg",
                             "t=t.x,alpha=a", "alpha=a", "t=t,alpha=a,x=0"]))
def test_mat_loader(tmp_path, variables, cmap):
    import scipy.io as sio

    from workbench.ident.data.measurements import load_measurement

    p = tmp_path / "f.mat"
    sio.savemat(p, variables)
    before = p.read_bytes()
    try:
        load_measurement(p, columns=cmap)
    except WorkbenchError:
        pass
    assert p.read_bytes() == before


toml_values = st.one_of(numbers.map(lambda v: repr(v) if isinstance(v, int) else
                                    ("nan" if math.isnan(v) else "inf" if v == math.inf else
                                     "-inf" if v == -math.inf else repr(v))),
                        st.sampled_from(['"1"', "true", "[1]", "{a = 1}", "1979-05-27", "0x10"]))
toml_keys = st.sampled_from(["plant.a", "plant.g", "plant.T1", "design.s_R", "design.sample_time",
                             "sim.noise_std_x", "plant.zzz", "effects.joint_viscous.b",
                             "effects.joint_coulomb.epsilon", "effects.nope.x"])


@FAST
@given(entries=st.lists(st.tuples(toml_keys, toml_values), max_size=4),
       junk=st.binary(max_size=8))
def test_toml_loader(tmp_path, entries, junk):
    from workbench.model.params import Parameters

    tables: dict[str, list[str]] = {}
    for key, val in entries:
        sec, name = key.rsplit(".", 1)
        tables.setdefault(sec, []).append(f"{name} = {val}")
    text = "\n".join(f"[{sec}]\n" + "\n".join(dict.fromkeys(lines)) for sec, lines in tables.items())
    for data in (text.encode(), text.encode() + junk):
        p = tmp_path / "rig.toml"
        p.write_bytes(data)
        try:
            prm = Parameters.load(p)
            assert all(math.isfinite(v) for v in prm.vector())
        except WorkbenchError:
            pass
        assert p.read_bytes() == data


# ----------------------------------------------------------------- Parameters and gains
@FAST
@given(key=st.sampled_from(["g", "a", "m", "T1", "s_R", "s_O", "k_E", "sample_time"]),
       value=st.one_of(st.floats(), st.integers(-10**400, 10**400), st.booleans(),
                       st.text(max_size=3)))
def test_parameters_and_gains_are_finite_or_refused(key, value):
    from workbench.design import gains
    from workbench.model.params import Parameters

    try:
        prm = Parameters.default().replace(**{key: value})
    except WorkbenchError:
        return
    try:
        g = gains([0.0, 0.7, -1.2], prm)
    except WorkbenchError:
        return
    for v in (g.k_R, g.k_V, g.k_S, g.H_O):
        assert np.all(np.isfinite(v))


angle_like = st.one_of(st.floats(), st.booleans(), st.complex_numbers(max_magnitude=2),
                       st.text(max_size=4), st.none(),
                       st.lists(st.one_of(st.floats(-1.6, 1.6), st.booleans(),
                                          st.complex_numbers(max_magnitude=1)), max_size=4),
                       st.lists(st.lists(st.floats(-1, 1), max_size=2), max_size=2))


@FAST
@given(alpha=angle_like)
def test_gains_accept_only_real_angles(alpha):
    from workbench.design import gains

    try:
        g = gains(alpha)
    except WorkbenchError:
        return
    assert np.all(np.isfinite(g.k_R)) and np.all(np.abs(g.alpha) < math.pi / 2)
    assert not isinstance(alpha, (bool, complex, str))


# ----------------------------------------------------------------- certificate checker
@pytest.fixture(scope="module")
def valid_certificate():
    from workbench.certify import certify

    cert = certify("observer", alpha_max=1.0, gamma=1.0, prove_limit=False)
    return cert.to_dict()


#: Paths (prefixes) whose edits VALID does not vouch for (check.NOT_VOUCHED), and numbers
#: the checker re-proves (an edited P that still passes is a proven P; a lower margin
#: claims less).
UNVOUCHED = (("solver",), ("limit", "limited_by"), ("limit", "bisection_bracket"),
             ("limit", "tolerance"), ("limit", "kappa"), ("timestamp",), ("workbench_version",))


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(obj, list) and obj and len(obj) < 100:
        for i, v in enumerate(obj):
            yield from _leaves(v, path + (i,))
    else:
        yield path


def _set(obj, path, value):
    for k in path[:-1]:
        obj = obj[k]
    obj[path[-1]] = value


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


def _edit_is_harmless(orig, path, new) -> bool:
    if any(path[:len(u)] == u for u in UNVOUCHED):
        return True
    if len(path) == 3 and path[0] == "checks" and path[2] == "detail":
        return True
    if path == ("margin",) and isinstance(new, (int, float)) and new <= _get(orig, path):
        return True     # claims less than was proven
    if path[0] == "P" or path[:2] in (("limit", "alpha_nonexistence_proof"),
                                       ("limit", "gamma_nonexistence_proof")):
        return True     # the checker proved the edited P / dual certificate itself
    if path in (("limit", "alpha_nonexistence"), ("limit", "gamma_nonexistence")) and \
            isinstance(new, (int, float)) and new >= _get(orig, path):
        return True     # a larger non-existence bound claims less, and the proof covers it
    return False


def _check_random_edit(cert, data):
    from workbench.certify import check_certificate
    from workbench.certify.check import canonical_digest

    paths = [p for p in _leaves(cert) if p and p != ("digest",)]
    path = data.draw(st.sampled_from(paths))
    old = _get(cert, path)
    kind = data.draw(st.sampled_from(["json", "nudge", "delete"]))
    d = copy.deepcopy(cert)
    if kind == "delete":
        parent = _get(d, path[:-1])
        if isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent.pop(path[-1])
        new = None
    elif kind == "nudge" and isinstance(old, (int, float)) and not isinstance(old, bool):
        new = old * data.draw(st.sampled_from([1 + 1e-9, 1 - 1e-9, 1.01, 0.5, 2.0, -1.0])) + \
            data.draw(st.sampled_from([0.0, 1e-12, 1.0]))
        _set(d, path, new)
    else:
        new = data.draw(json_value)
        _set(d, path, new)
    if d == cert:
        return
    d["digest"] = canonical_digest(d)
    res = check_certificate(d)
    if res.ok and kind != "delete":
        assert _edit_is_harmless(cert, path, new), (path, old, new)
    elif res.ok:
        assert any(path[:len(u)] == u for u in UNVOUCHED) or path[-1] == "detail", path


@FAST
@given(data=st.data())
def test_random_certificate_edits(valid_certificate, data):
    _check_random_edit(valid_certificate, data)


@pytest.mark.slow
@SLOW
@given(data=st.data())
def test_random_certificate_edits_many(valid_certificate, data):
    _check_random_edit(valid_certificate, data)


# ----------------------------------------------------------------- command line
TOKENS = {
    "params": [["--params", "{rig}"], ["--params", "{csv}"], ["--params", "{dir}"],
               ["--write", "{new}"], ["--write", "{rig}"], ["--write", "{csv}"],
               ["--write", "/proc/x.toml"], ["--force"], ["--zzz"]],
    "gains": [["--alpha", "{num}"], ["--alpha", "{num}"], ["--params", "{rig}"],
              ["--json", "{new}"], ["--json", "{rig}"], ["--json", "{csv}"], ["--json", "{dir}"],
              ["--json", "/proc/x.json"], ["--formulas"], ["--force"], ["--alpha"]],
    "verify": [["--points", "{int}"], ["--tol", "{num}"], ["--json", "{rig}"],
               ["--json", "{new}"], ["--plots", "{csv}"], ["--params", "{bad}"]],
    "check-certificate": [["{cert}"], ["{csv}"], ["{dir}"], ["{bad}"], ["--params", "{rig}"],
                          ["--params", "{other}"]],
    "diagnose": [["{csv}"], ["{bad}"], ["{dir}"], ["--resample", "{num}"],
                 ["--time-range", "{range}"], ["--json", "{csv}"], ["--columns", "{cols}"],
                 ["--add", "joint_coulomb", "joint_coulomb"], ["--out", "{csv}"],
                 ["--horizon", "{num}"], ["--max-steps", "0"]],
}


def _cli_values(draw_num, draw_int, draw_range, draw_cols, paths):
    return {"num": draw_num, "int": draw_int, "range": draw_range, "cols": draw_cols, **paths}


@pytest.fixture()
def cli_files(tmp_path, valid_certificate):
    from workbench.model.params import Parameters

    rig = Parameters.default().save(tmp_path / "rig.toml")
    other = Parameters.default().replace(a=0.4).save(tmp_path / "other.toml")
    csv = tmp_path / "run.csv"
    csv.write_bytes(b"\xef\xbb\xbft,alpha\n" + b"".join(
        b"%.4f,%.6f\n" % (60 + 1e-3 * i, 3.0 + 0.1 * math.sin(i / 50)) for i in range(40)))
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\x00\xff\xfe" * 20)
    cert = tmp_path / "cert.json"
    cert.write_text(json.dumps(valid_certificate))
    return {"rig": str(rig), "other": str(other), "csv": str(csv), "bad": str(bad),
            "cert": str(cert), "dir": str(tmp_path), "new": str(tmp_path / "out" / "new.json")}


def _snapshot(files, argv=()):
    """Files that must not change: all, or with --force the measurements and the inputs."""
    inputs = {a for i, a in enumerate(argv) if i and argv[i - 1] == "--params"} | \
        {a for a in argv[1:2]}
    keep = {k: v for k, v in files.items() if k != "new" and Path(v).is_file()
            and ("--force" not in argv or k in ("csv", "bad") or v in inputs)}
    return {k: Path(v).read_bytes() for k, v in keep.items()}


def _run_random_cli(cli_files, data, capsys):
    from workbench.commands import main

    cmd = data.draw(st.sampled_from(sorted(TOKENS)))
    groups = data.draw(st.lists(st.sampled_from(TOKENS[cmd]), max_size=4))
    values = {
        "num": data.draw(st.sampled_from(["0.3", "-0.2", "-inf", "nan", "1e300", "-1", "0",
                                          "1.5707963267948966", "x", "1e-9", "10", "5"])),
        "int": data.draw(st.sampled_from(["3", "11", "0", "-5", "100000000", "x"])),
        "range": data.draw(st.sampled_from(["-5:-1", "60:60.01", "1:0", "a:b", ":", "60:"])),
        "cols": data.draw(st.sampled_from(["t=t,alpha=alpha", "t=t,alpha=alpha:deg", "q=1",
                                           "t=t", "t=t,alpha=zz", "t=t,alpha=alpha,u=1e6"])),
        **cli_files}
    argv = [cmd] + [tok.format(**values) for g in groups for tok in g]
    if cmd == "verify" and not any(a.startswith("--points") for a in argv):
        argv += ["--points", "11"]
    if cmd == "diagnose":
        argv += ["--no-progress", "--candidates", "joint_coulomb", "--max-steps", "1"]
    before = _snapshot(cli_files, argv)
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exc:          # argparse usage errors
        rc = exc.code
    out = capsys.readouterr()
    assert "Traceback" not in out.err and "internal error" not in out.err, (argv, out.err)
    assert rc in (0, 1, 2), (argv, rc)
    if rc == 1:   # a negative result, printed as such
        assert "REJECTED" in out.out or "fails" in out.out, (argv, out.out, out.err)
    if rc == 2 and out.err.strip():
        assert out.err.strip().count("\n") <= 1 or "usage:" in out.err, (argv, out.err)
    assert _snapshot(cli_files, argv) == before, argv


@FAST
@given(data=st.data())
def test_random_command_lines(cli_files, data, capsys):
    _run_random_cli(cli_files, data, capsys)


@pytest.mark.slow
@SLOW
@given(data=st.data())
def test_random_command_lines_many(cli_files, data, capsys):
    _run_random_cli(cli_files, data, capsys)


@pytest.fixture(scope="module")
def maximal_certificate():
    from workbench.certify import certify

    cert = certify("controller", maximize=True)       # with the dual limit and its proof
    assert cert.ok and cert.limit.get("alpha_nonexistence_proof")
    return cert.to_dict()


@pytest.mark.slow
@SLOW
@given(data=st.data())
def test_random_edits_of_a_certificate_with_a_dual_limit(maximal_certificate, data):
    _check_random_edit(maximal_certificate, data)
