"""Shared fixtures: the model and the paper's three plans, solved once per test session."""

from __future__ import annotations

import numpy as np
import pytest

from dmc import PAPER_SCENARIO, ChaserModel, plan


@pytest.fixture(scope="session")
def model() -> ChaserModel:
    return ChaserModel.from_urdf()


@pytest.fixture(scope="session")
def paper_plans(model):
    """C1, C2, C3 (and C4) on the paper's scenario."""
    return {c: plan(model, PAPER_SCENARIO.with_(case=c)) for c in ("C1", "C2", "C3", "C4")}


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


def random_arm(rng: np.random.Generator, model, n: int | None = None) -> np.ndarray:
    """Random arm angles inside the limits, (n, 7) or (7,)."""
    lo, hi = model.q_lower[model.arm], model.q_upper[model.arm]
    shape = (7,) if n is None else (n, 7)
    return rng.uniform(lo, hi, size=shape)
