"""Shared fixtures: the model and the paper's three plans, solved once per test session."""

from __future__ import annotations

import queue
import time

import numpy as np
import pytest

from dmc import PAPER_SCENARIO, ChaserModel, plan


def pytest_sessionstart(session) -> None:
    """Compile the kernels (or load them from Numba's cache) before any test: the solver
    processes the tests start then load them in a second instead of compiling them each."""
    from dmc.warmup import warm_up

    warm_up()


@pytest.fixture(scope="session")
def model() -> ChaserModel:
    return ChaserModel.from_urdf()


@pytest.fixture(scope="session")
def paper_plans(model):
    """C1, C2, C3 (and C4) on the paper's scenario."""
    return {c: plan(model, PAPER_SCENARIO.with_(case=c)) for c in ("C1", "C2", "C3", "C4")}


#: the package's chaser and the three generated ones of ``dmc.chaser_variants``
ROBOTS = ("package", "corner_mount", "short_arm_tilted", "long_arm")


@pytest.fixture(scope="session")
def variant_models(tmp_path_factory) -> dict[str, ChaserModel]:
    """Every robot of ROBOTS, by name (the generated descriptions written to a temp folder)."""
    from dmc.chaser_variants import VARIANTS, write_variants

    paths = write_variants(tmp_path_factory.mktemp("variants"))
    out = {"package": ChaserModel.from_urdf()}
    for v, path in zip(VARIANTS, paths, strict=True):
        out[v.name] = ChaserModel.from_urdf(path)
    assert tuple(out) == ROBOTS
    return out


@pytest.fixture(scope="session")
def robot_plans(variant_models) -> dict[str, dict]:
    """Per robot: C1 and C4 (the cases every geometry solves) on its paper's-like scenario
    (the paper's for the package's chaser; a grasp point 0.7 m from its start otherwise)."""
    from dmc.chaser_variants import VARIANTS, variant_scenario

    q0 = {v.name: v.q0_deg for v in VARIANTS}
    out = {}
    for name, m in variant_models.items():
        s = PAPER_SCENARIO if name == "package" else variant_scenario(m, q0[name])
        out[name] = {c: plan(m, s.with_(case=c)) for c in ("C1", "C4")}
    return out


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


def random_arm(rng: np.random.Generator, model, n: int | None = None) -> np.ndarray:
    """Random arm angles inside the limits, (n, 7) or (7,)."""
    lo, hi = model.q_lower[model.arm], model.q_upper[model.arm]
    shape = (7,) if n is None else (n, 7)
    return rng.uniform(lo, hi, size=shape)


def end_effector_at_t_f(model, traj) -> np.ndarray:
    """(3,) [m] where a plan's end effector is at t_f, from its joint angles alone: with no
    momentum the centre of mass stays where it started, which places the (level) base."""
    from dmc.kinematics import center_of_mass, end_effector_position, link_poses

    ends = np.hstack([traj.q_arm, traj.q_rw])[[0, -1]]  # (2, n) joint angles at t_0 and t_f
    com = center_of_mass(model, link_poses(model, ends))
    return end_effector_position(model, ends[1], None, com[0] - com[1])


def within_joint_limits(model, q_arm: np.ndarray, tol: float = 1e-6) -> bool:
    """Whether arm angles q_arm (N, 7) [rad] keep the description's joint limits, less tol."""
    lo, hi = model.q_lower[model.arm], model.q_upper[model.arm]
    return bool(np.all(q_arm >= lo - tol) and np.all(q_arm <= hi + tol))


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
