"""Which constraint rows the optimizer sees: the clearance items (sample, pair) and the
joint-limit and speed rows that come near along a motion (the rest are far and are checked
after the solve, which adds any that came near and solves again)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dmc.collision import items_near, sphere_distances

if TYPE_CHECKING:
    from dmc.planner.problem import Problem

Array = NDArray
#: [m] a (sample, pair) joins the clearance constraints when it comes this close (beyond the
#: clearance) along the starting motion (``Problem.screen_m``); the solve adds any that come
#: close later.
SCREEN_M = 0.06
SCREEN_SAMPLES = 3
LIMIT_SCREEN_RAD = 0.35  # [rad] joint-limit rows are constrained within this of the limit
RATE_SCREEN = 1 / 3  # speed rows are constrained above this fraction of the limit


def limit_thresholds(prob: Problem, n_rows: int) -> Array:
    """(rows,) per base inequality row: a row is constrained while its margin is below this
    (torque rows always; joint limits within LIMIT_SCREEN_RAD; speeds over a third of the
    limit; C3's basic-solution determinants always)."""
    n_tau = 2 * 3 * (len(prob.t) - 1)
    n_q = 2 * 7 * len(prob.t_opt)
    n_det = len(prob.t_opt) - 1 if prob.pivots is not None else 0  # C3's, always constrained
    thr = np.full(n_rows, np.inf)
    thr[n_tau : n_tau + n_q] = LIMIT_SCREEN_RAD
    thr[n_tau + n_q : n_rows - n_det] = 1.0 - RATE_SCREEN
    return thr


def screen_limits(prob: Problem, limits: Array, keep: Array | None = None) -> Array:
    """The base rows to constrain, given every margin at some x (and rows to keep)."""
    rows = limits < limit_thresholds(prob, len(limits))
    return rows if keep is None else rows | keep


def screen_items(prob: Problem, x: Array, keep: Array | None = None) -> Array:
    """(sample, chain pair) items to constrain: those within clearance + ``prob.screen_m``
    (SCREEN_M unless the problem was built with another) along the motion of x on the
    optimizer grid, widened by SCREEN_SAMPLES samples either side (the motion changes while
    it is optimized), t = 0 excepted; joined with ``keep``. A sphere stands out of the
    capsule it covers by at most CHAIN_INFLATION, so its distance is below the threshold only
    where the capsule's exact one is below it + CHAIN_INFLATION: the cheaper exact model
    picks the items worth a sphere distance (``dmc.collision.items_near``, one compiled pass:
    1.4-2.4x faster than the numpy steps it replaced, the same items)."""
    return _joined(prob, _near(prob, prob.q_opt(x)), keep)


def items_run_into(prob: Problem, x: Array) -> Array | None:
    """The items to constrain when the motion of x runs into a pair the problem does not
    constrain: :func:`screen_items` along it, joined with ``prob.active_items``, if the sphere
    chains are short of the clearance (plus ``prob.clearance_pad``) at one of the items that
    adds; None when they are not (the items it adds are only near)."""
    q, held = prob.q_opt(x), prob.active_items
    new = _near(prob, q, held)
    if not len(new):
        return None
    R_t, p_t = prob.target_poses(prob.t_opt)
    D, _ = sphere_distances(prob.chains, prob.model, q, new, R_t, p_t, prob.r_g0, gradient=False)
    short = float(D.min()) < prob.scenario.clearance + prob.clearance_pad
    return _joined(prob, new, held) if short else None


def _near(prob: Problem, q: Array, taken: Array | None = None) -> Array:
    """The screen's items along arm angles q (N, 7) on the optimizer grid, less ``taken``."""
    R_t, p_t = prob.target_poses(prob.t_opt)
    thr = prob.scenario.clearance + prob.screen_m
    return items_near(
        prob.chains, prob.collision, prob.model, q, R_t, p_t, prob.r_g0, thr, SCREEN_SAMPLES,
        taken,
    )  # fmt: skip


def _joined(prob: Problem, items: Array, keep: Array | None) -> Array:
    """``items`` and ``keep`` (if given) (I, 2) (sample, chain pair), sorted and without
    repeats, as contiguous int64 (a mask over the samples and pairs: np.unique(axis=0) of
    ~7,000 rows took 3-4 ms)."""
    if keep is None or not len(keep):
        return np.ascontiguousarray(items, dtype=np.int64)
    mask = np.zeros((len(prob.t_opt), prob.chains.n_pairs), dtype=bool)
    mask[items[:, 0], items[:, 1]] = True
    mask[keep[:, 0], keep[:, 1]] = True
    return np.ascontiguousarray(np.argwhere(mask), dtype=np.int64)
