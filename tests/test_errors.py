"""One exception per meaning, and the shared input checks of workbench.validate."""

import argparse
import math
import re

import numpy as np
import pytest

from workbench.commands.tools import check_output_file
from workbench.errors import (
    DomainError, InputTypeError, OptionError, OutputExistsError, ParameterError,
    SimulationError, WorkbenchError)
from workbench.model.params import Parameters
from workbench.validate import (
    check_count, check_finite, check_params, check_seed, check_type, is_integer, is_real,
    is_sequence)


# ----------------------------------------------------------------- the hierarchy
def test_output_exists_is_an_option_error_and_a_workbench_error():
    assert issubclass(OutputExistsError, OptionError)
    assert issubclass(OutputExistsError, WorkbenchError)
    assert issubclass(OutputExistsError, ValueError)
    assert not issubclass(OutputExistsError, ParameterError)


def test_simulation_error_is_a_domain_error():
    from workbench.studies.experiment import DesignFailed

    assert issubclass(SimulationError, DomainError)
    assert issubclass(SimulationError, WorkbenchError)
    assert issubclass(DesignFailed, SimulationError)


# ----------------------------------------------------------------- refused overwrites
def test_parameter_file_overwrite_raises_output_exists(tmp_path, params):
    path = params.save(tmp_path / "rig.toml")
    with pytest.raises(OutputExistsError, match=r"rig\.toml' exists; refusing to overwrite"):
        params.save(path)


def test_output_file_rule_raises_output_exists(tmp_path):
    out = tmp_path / "out.json"
    out.write_text("earlier")
    args = argparse.Namespace(force=False)
    with pytest.raises(OutputExistsError, match=r"out\.json' exists; refusing to overwrite"):
        check_output_file(out, args)
    assert out.read_text() == "earlier"
    meas = tmp_path / "run.csv"
    meas.write_text("t,y\n")
    with pytest.raises(OutputExistsError, match="is a measurement file; refusing"):
        check_output_file(meas, argparse.Namespace(force=True))
    assert check_output_file(out, argparse.Namespace(force=True)) == out


def test_diverging_swingup_raises_simulation_error():
    from workbench.studies.experiment import reproduce

    # a 20 ms dead time the design does not tolerate: the swing-up leaves the rail
    prm = Parameters.default()
    prm.set_effect("input_delay", {"d": 0.02})
    with pytest.raises(SimulationError, match="swing-up") as exc:
        reproduce(prm, n_train=50, ablation_seeds=0, check_integration=False,
                  alt_kernel=None)
    assert exc.value.summary.failed_stage == "swingup"
    assert exc.value.summary.to_dict()["stages"]["gp"] == {
        "status": "skipped", "reason": "skipped: no training data (the swing-up diverged)"}


# ----------------------------------------------------------------- workbench.validate
@pytest.mark.parametrize("bad", [True, False, 1.0, "3", None, np.float64(2.0)])
def test_check_count_refuses_non_integers_naming_the_value(bad):
    with pytest.raises(OptionError, match=re.escape(f"runs = {bad!r} must be an integer >= 1")):
        check_count(bad, "runs")


@pytest.mark.parametrize("bad, lo", [(0, 1), (-3, 1), (-1, 0), (2, 3)])
def test_check_count_refuses_small_counts(bad, lo):
    with pytest.raises(OptionError, match=f"n = {bad} must be an integer >= {lo}"):
        check_count(bad, "n", lo=lo)


def test_check_count_returns_a_python_int():
    v = check_count(np.int64(5), "chunk")
    assert v == 5 and type(v) is int
    assert check_count(0, "ablation_seeds", lo=0) == 0


@pytest.mark.parametrize("bad", [True, 1.5, "0"])
def test_check_seed_refuses_non_integers(bad):
    with pytest.raises(InputTypeError,
                       match=re.escape(f"seed must be a non-negative integer, got {bad!r}")):
        check_seed(bad)


@pytest.mark.parametrize("bad", [-1, 2 ** 63])
def test_check_seed_refuses_out_of_range(bad):
    with pytest.raises(OptionError, match=rf"seed = {bad} must lie in \[0, 2\*\*63\)"):
        check_seed(bad)


@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan, np.float64(np.inf)])
def test_check_finite_refuses_non_finite_values(bad):
    with pytest.raises(DomainError, match=re.escape(f"T2 = {bad!r} is not finite")):
        check_finite(bad, "T2")


@pytest.mark.parametrize("bad", [True, "1.0", None, [1.0]])
def test_check_finite_refuses_non_numbers(bad):
    with pytest.raises(InputTypeError, match=f"T2 = .* must be a real number, got "
                                             f"{type(bad).__name__}"):
        check_finite(bad, "T2")


def test_predicates_refuse_bools():
    assert is_integer(3) and is_integer(np.int32(3)) and not is_integer(True)
    assert not is_integer(3.0)
    assert is_real(3) and is_real(2.5) and is_real(np.float32(1)) and not is_real(False)
    assert not is_real("1")
    assert check_finite(np.int64(2), "x") == 2.0


def test_check_params(params):
    assert check_params(params, Parameters) is params
    assert check_params(None, Parameters).digest() == Parameters.default().digest()
    with pytest.raises(InputTypeError, match="params must be a workbench Parameters set, got dict"):
        check_params({"a": 1}, Parameters)


def test_check_type_names_what_was_expected_and_received():
    from workbench.sim import track

    assert check_type(3, int, "n must be an int") == 3
    with pytest.raises(InputTypeError, match=r"^n must be an int, got str$"):
        check_type("3", int, "n must be an int")
    with pytest.raises(InputTypeError, match="trajectory must be a Trajectory, got list"):
        track(trajectory=[0.0, 1.0])


@pytest.mark.parametrize("value, expected", [([1], True), ((1,), True), (range(2), True),
                                             (np.arange(2), True), ("ab", False),
                                             (b"ab", False), (3, False), (None, False)])
def test_is_sequence(value, expected):
    assert is_sequence(value) is expected
