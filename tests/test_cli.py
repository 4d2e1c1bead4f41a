"""Command line: params, gains, verify, audit."""

from __future__ import annotations

import json

import pytest

from workbench.commands import main
from workbench.design import H_O_COLUMNS
from workbench.model.params import Parameters
from workbench.model.symbolic import MEASURED_STATES, OBSERVER_STATES, STATE_NAMES


def test_params_prints_and_writes(tmp_path, capsys):
    out = tmp_path / "rig.toml"
    assert main(["params", "--write", str(out)]) == 0
    text = capsys.readouterr().out
    assert "plant.a" in text and "default" in text and "rationale" in text
    assert main(["params", "--params", str(out)]) == 0
    assert "0 of" in capsys.readouterr().out
    assert main(["params", "--write", str(out)]) == 2        # refuses to overwrite
    assert "refusing to overwrite" in capsys.readouterr().err


def test_gains_json_layout(tmp_path):
    f = tmp_path / "g.json"
    assert main(["gains", "--alpha", "0.25", "--json", str(f)]) == 0
    d = json.loads(f.read_text())
    n = len(STATE_NAMES)
    assert len(d["k_R"]) == n and len(d["k_V"]) == n and len(d["k_S"]) == 2
    assert len(d["H_O"]) == len(OBSERVER_STATES)
    assert all(len(r) == len(MEASURED_STATES) for r in d["H_O"])
    assert d["H_O_columns"] == list(H_O_COLUMNS)
    assert d["params"]["plant"]["a"] == Parameters.default().plant["a"]


@pytest.mark.parametrize("alpha", ["1.5707963267948966", "2.0", "-1.58"])
def test_gains_out_of_range(alpha, capsys):
    assert main(["gains", f"--alpha={alpha}"]) == 2
    err = capsys.readouterr().err
    assert "outside the design domain" in err and "Traceback" not in err


def test_bad_params_file(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[design]\ns_R = 2.0\n")
    assert main(["gains", "--alpha", "0", "--params", str(f)]) == 2
    assert "design.s_R = 2.0" in capsys.readouterr().err


def test_verify_and_audit_commands(tmp_path):
    vj, aj = tmp_path / "v.json", tmp_path / "a.json"
    assert main(["verify", "--points", "101", "--json", str(vj), "--plots", str(tmp_path / "p")]) == 0
    v = json.loads(vj.read_text())
    assert {c["name"] for c in v["checks"]} >= {"controller_poles", "controllability",
                                                 "observer_poles", "feedforward", "compensation"}
    assert (tmp_path / "p" / "pole_deviation.pdf").exists()
    assert main(["audit", "--samples", "50", "--json", str(aj)]) == 0
    a = json.loads(aj.read_text())
    ids = {e["id"]: e for e in a["equations"]}
    assert ids["16.kR4"]["status"] == "fails"
    assert set(ids["44"]) >= {"id", "status", "evidence", "max_abs_error"}


def test_the_command_table_is_what_the_modules_register():
    import argparse
    import importlib

    from workbench.commands import COMMANDS, COMMAND_MODULES, build_parser

    for mod in COMMAND_MODULES:
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(mod).register(sub)
        got = {a.dest: a.help for a in sub._choices_actions}
        assert got == {k: h for k, (m, h) in COMMANDS.items() if m == mod}, mod
    # the full parser and the one of a single command list the same commands and help
    for argv in (None, ["params"], ["--help"]):
        sub = next(a for a in build_parser(argv)._actions
                   if isinstance(a, argparse._SubParsersAction))
        assert [(a.dest, a.help) for a in sub._choices_actions] == \
            [(k, h) for k, (_, h) in COMMANDS.items()], argv


def test_help_and_version_import_no_heavy_package():
    import subprocess
    import sys

    heavy = ("casadi", "scipy", "matplotlib", "control", "cvxpy", "sympy")
    code = ("import sys\nfrom workbench.commands import main\n"
            "for a in (['--help'], ['--version']):\n"
            "    try:\n        main(a)\n    except SystemExit:\n        pass\n"
            f"print(sorted(m for m in {heavy!r} if m in sys.modules))\n"
            "main(['params'])\n"   # its own module only
            "print(sorted(m for m in ('workbench.ident', 'workbench.sim', 'workbench.certify')"
            " if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert "usage: workbench" in out.stdout and "diagnose" in out.stdout
    lines = out.stdout.strip().splitlines()
    assert lines[-1] == "[]" and "[]" in lines[:-1], lines[-1]
