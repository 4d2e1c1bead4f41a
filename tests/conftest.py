"""Shared fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from workbench.model.params import Parameters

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


os.environ.setdefault("MPLBACKEND", "Agg")
