"""Shared fixtures and the test run's environment."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from workbench.model.params import Parameters

# the compile and derivation caches of this run live in a temporary folder, never in the
# user's ~/.cache; set before any test (and any CLI subprocess, which inherits it) runs
_CACHE = tempfile.mkdtemp(prefix="workbench-test-cache-")
os.environ["WORKBENCH_CACHE"] = _CACHE
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_unconfigure(config):
    shutil.rmtree(_CACHE, ignore_errors=True)


SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture
def params() -> Parameters:
    """The built-in default parameter set."""
    return Parameters.default()


@pytest.fixture
def rng() -> np.random.Generator:
    """Seeded random generator (seed 12345) for reproducible random tests."""
    return np.random.default_rng(12345)


def random_params(rng: np.random.Generator) -> Parameters:
    """A plausible random rig: lengths, masses, time constants and eigenvalues varied."""
    return Parameters.default().replace(
        g=float(rng.uniform(9.7, 9.9)), a=float(rng.uniform(0.1, 1.5)),
        m=float(rng.uniform(0.05, 2.0)), T1=float(rng.uniform(0.01, 0.3)),
        s_R=float(-rng.uniform(1.0, 15.0)), s_O=float(-rng.uniform(5.0, 80.0)))


@pytest.fixture
def shared_dir() -> Path:
    """The read-only ../shared folder; tests using it skip when it is absent."""
    if not SHARED.is_dir():
        pytest.skip(f"../shared not present at {SHARED}")
    return SHARED


#: the start of a diagnose headline per verdict outcome
HEADS = {"found": ("found ", "proposed "),
         "unexplained": ("something is missing that the library does not name",),
         "nothing_missing": ("nothing significant is missing",)}


def verdict_consistent(v: dict) -> None:
    """The rules the printed headline and the JSON keep together."""
    assert v["outcome"] in HEADS
    assert v["headline"].startswith(HEADS[v["outcome"]]), v["headline"]
    assert v["reason"].startswith(v["headline"])
    assert v["significant"] == bool(v["missing"]) == (v["outcome"] == "found")
    if v["outcome"] == "nothing_missing":
        assert not v["unexplained"]
    if v["unexplained"]:
        assert "nothing significant is missing" not in v["reason"], v["reason"]
        assert "library does not name" in v["headline"]
    else:
        assert "library does not name" not in v["headline"]
    for f in v["findings"]:
        assert f["name"] in v["missing"]
    for c in v["closest"]:
        assert c["name"] not in v["missing"]
