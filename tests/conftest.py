"""Shared fixtures: the model and the paper's three plans, solved once per test session."""

from __future__ import annotations

import queue
import time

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


def wait_until(cond, timeout: float = 60.0, what: str = "") -> None:
    """Poll ``cond()`` every 0.1 s until it is true, or fail naming ``what``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


class Inbox:
    """Collects a solver owner's messages (a callable for ``on_message``)."""

    def __init__(self) -> None:
        self.q: queue.Queue = queue.Queue()

    def __call__(self, msg) -> None:
        self.q.put(msg)

    def wait(self, kinds, timeout: float = 60.0):
        """The next message whose type is in ``kinds`` (others are skipped)."""
        end = time.monotonic() + timeout
        while True:
            msg = self.q.get(timeout=max(0.01, end - time.monotonic()))
            if msg["type"] in kinds:
                return msg
