"""Parameter set: defaults, TOML round trip, validation, provenance."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import OutputExistsError, ParameterError
from workbench.model.params import FIELDS, PARAM_NAMES, Parameters


def test_defaults_valid_and_documented(params):
    for f in FIELDS:
        assert f.unit and f.meaning and f.rationale, f.key
        assert params.source[f"{f.section}.{f.key}"] == "default"
    assert set(params.effects) == {"joint_viscous", "joint_coulomb"}
    assert params.vector().shape == (len(PARAM_NAMES),)


def test_toml_round_trip(tmp_path, params):
    p = params.replace(a=0.42, s_R=-4.5)
    path = p.save(tmp_path / "rig.toml")
    q = Parameters.load(path)
    np.testing.assert_allclose(q.vector(), p.vector(), rtol=0, atol=0)
    assert q.effects == p.effects
    assert q.source["plant.a"].startswith("file ")


def test_save_refuses_overwrite(tmp_path, params):
    path = params.save(tmp_path / "rig.toml")
    with pytest.raises(OutputExistsError, match="refusing to overwrite"):
        params.save(path)


def test_missing_keys_take_defaults(tmp_path):
    f = tmp_path / "partial.toml"
    f.write_text("[plant]\na = 0.3\n")
    p = Parameters.load(f)
    assert p.plant["a"] == 0.3 and p.source["plant.a"] == f"file {f}"
    assert p.plant["m"] == Parameters.default().plant["m"] and p.source["plant.m"] == "default"
    assert set(p.effects) == {"joint_viscous", "joint_coulomb"}  # no [effects.*]: defaults


def test_effects_table_defines_effects_completely(tmp_path):
    f = tmp_path / "visc.toml"
    f.write_text("[effects.joint_viscous]\nb = 0.01\n")
    p = Parameters.load(f)
    assert list(p.effects) == ["joint_viscous"]
    assert p.effects["joint_viscous"]["b"] == 0.01


@pytest.mark.parametrize("text, match", [
    ("[plant]\na = -0.5\n", r"plant\.a = -0\.5 .*must be positive"),
    ("[plant]\nm = 0\n", r"plant\.m = 0\.0 .*must be positive"),
    ("[plant]\nT1 = -1\n", r"plant\.T1 = -1\.0"),
    ("[design]\ns_R = 0.0\n", r"design\.s_R = 0\.0 .*must be negative"),
    ("[design]\ns_O = 3\n", r"design\.s_O = 3\.0 .*must be negative"),
    ("[plant]\nlength = 1\n", r"unknown key plant\.length = 1"),
    ("[plnt]\na = 1\n", r"unknown section \[plnt\]"),
    ("[plant]\na = \"long\"\n", r"plant\.a = 'long' has type str; expected a number"),
    ("[plant]\na = true\n", r"plant\.a = True has type bool"),
    ("[effects.joint_magic]\nk = 1\n", r"unknown effect 'joint_magic'"),
    ("[effects.joint_coulomb]\nm_R0 = -1\n", r"effects\.joint_coulomb\.m_R0 = -1\.0"),
    ("[effects.joint_coulomb]\nmR0 = 1\n", r"unknown key effects\.joint_coulomb\.mR0"),
    ("[plant\na = 1\n", r"not valid TOML"),
])
def test_bad_files_give_one_clear_error(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match=match):
        Parameters.load(f)


def test_missing_file():
    with pytest.raises(ParameterError, match="does not exist"):
        Parameters.load("/nonexistent/rig.toml")


def test_replace_unknown_and_invalid(params):
    with pytest.raises(ParameterError, match="unknown parameter 'rod'"):
        params.replace(rod=1.0)
    with pytest.raises(ParameterError, match="must be negative"):
        params.replace(s_R=1.0)
