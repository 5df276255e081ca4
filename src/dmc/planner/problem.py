"""The planning problem of eqs. (5)-(9), built (inspectable) before it is solved.

Decision variables are the control points of smooth rate profiles (``dmc.planner.profiles``):

* C1: arm joint rates φ̇_m(t) (7 profiles); φ_m(t) is their exact integral, wheels follow
  eq. (4). Under DMC the end effector is a function of φ_m alone, so nothing is integrated.
* C2 / C3: wheel rates φ̇_r(t) (3 profiles); the arm follows eq. (3) with the pseudoinverse
  (C2) or the QR basic solution (C3), integrated by RK4.
* C4: C2 plus the null-space rates ζ̇(t) (7 more profiles) of section 4.2.2.

Constraints: end-effector position (5) and velocity (6) at t_f as equalities; joint limits (7)
and wheel torques (8, computed by eq. 10 on the output samples) as inequalities; beyond the
paper, what a flight rule checks: the clearance between bodies (``dmc.collision``) at every
optimizer sample, and the joint and wheel speed limits of the URDF (``<limit velocity>``).
Rates that are spline profiles themselves are bounded through their control points (a B-spline
lies in the convex hull of its control points, so |c| <= limit bounds the whole profile);
rates that follow from eq. (3) or (4) are constrained at the samples. Objective: the
path length (9), Υ = ∫ |v_h| dt, with |v| smoothed as sqrt(|v|² + ε²) (ε = 1e-5 m/s) so that it
is differentiable where the arm is at rest.

Gradients are exact to machine precision: every output is an analytic function of the decision
variables. Derivatives in the arm angles of the DMC kinematics and of eq. (3) are analytic
(``dmc._derivative_kernels``: the geometry of the serial chain, then the chain rule); the few
remaining outputs (clearances, orientation at capture) use complex steps x + i h e_k
(h = 1e-30), which the compiled kernels accept.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dmc import _derivative_kernels, _helper_thread, _kernels
from dmc.capture import (
    TargetMotion,
    ee_axis_and_rate,
    perpendicular_basis,
    target_motion,
)
from dmc.collision import (
    CHAIN_INFLATION,
    CollisionModel,
    collision_model,
    signed_distances,
    sphere_distances,
)
from dmc.dmc_maps import (
    arm_rates_from_wheels,
    basic_determinant,
    qr_pivots,
    wheel_rates_from_arm,
)
from dmc.errors import InfeasiblePlanError
from dmc.kinematics import link_poses
from dmc.model import ChaserModel
from dmc.momentum import DmcKinematics, dmc_kinematics, kernel_constants
from dmc.planner.guess import check_reachable
from dmc.planner.profiles import RateBasis
from dmc.planner.refusals import check_grasp_point, check_start_clearance
from dmc.planner.scenario import Scenario, check_scenario
from dmc.planner.screening import SCREEN_M, screen_items, screen_limits
from dmc.planner.starts import (
    SIDE_MARGIN,
    check_clear_grasp,
    check_reach_side,
    clear_reach,
    corridor_path,
    flyable_path,
    initial_guess,
)
from dmc.rollout import dmc_trajectory
from dmc.rotations import wxyz_from_matrix
from dmc.trajectory import Trajectory

Array = NDArray
H_CS = 1e-30  # complex-step size
EPS_SPEED = 1e-5  # [m/s] smoothing of |v| in the path length
VEL_SCALE = 100.0  # eq. (6) residual is written in cm/s so SLSQP weighs it like mm
ANG_SCALE = 100.0  # ω_h(t_f) = ω_t residual, [10 mrad/s], as the velocity's
#: the optimizer counts a final-rate row (eq. (6) in cm/s, ω_h(t_f) in 10 mrad/s) converged at
#: this many of its units times ftol: 1e-3 cm/s, 1e-5 m/s, a tenth of eq. (6)'s tolerance, as
#: ftol (1e-4 m) is of eq. (5)'s. At 1 unit (1e-6 m/s) C2's warm re-solves hovered for
#: dozens of iterations with the final velocity 1e-5 m/s off while the path shortened by
#: less than ftol per iteration (corner_mount, a 2 cm move: 73 iterations, of which 50
#: shortened the path by 3 mm in all)
RATE_ROW_UNIT = 10.0
JOINT_MARGIN = 1e-4  # [rad] planned angles keep this far inside the limits
CLEARANCE_PAD = 1e-3  # [m] Problem.clearance_pad's start: added to the clearance at the samples
#: torque and speed limits are planned at this fraction of their value, so that SLSQP's
#: constraint tolerance (of the order of its ftol) cannot put a plan over the real limit
INNER = 1.0 - 2e-4
SCALE = {"arm": 0.01, "wheel": 10.0, "zeta": 0.01}  # typical rates [rad/s] of each profile
MAX_OPT_STEPS = 200  # RK4 steps the optimizer integrates eq. (3) with (C2-C4)
#: the decoded motion (the exported trajectory and the dense clearance check) is sampled, and
#: for C2-C4 integrated by RK4, with at least this many steps per optimizer step: converged
#: (on the four chasers' own C2 and C4 plans and the package's C3, within 3e-8 rad of an
#: integration 4x finer; the optimizer's own grid is 3e-4 rad off on the paper's C2). The
#: dense clearance check is made at these steps: 5 would halve the decoding (9 ms of a
#: 90 ms warm C2 re-solve on corner_mount), but let a dip between check points go 4x deeper.
DENSE = 10
MEMO_SIZE = 9  # evaluations (and decoded motions) a problem keeps, the newest


class RK4Grid(NamedTuple):
    """The constants of RK4 on a grid t (N + 1,) [s] (:meth:`Problem._rk4_grid`).

    Attributes:
        h: (N,) [s] the steps.
        B_stage: (4N, M) the rate basis at the RK4 stage times; B_stage_free: (4N, M - 1)
            its free columns (contiguous).
        B_node: (N + 1, M) the basis at the nodes t; B_node_free: (N + 1, M - 1) its free
            columns (contiguous).
        weights: (N + 1,) [s] the trapezoid rule's weights on t.
    """

    h: Array
    B_stage: Array
    B_stage_free: Array
    B_node: Array
    B_node_free: Array
    weights: Array


class Evaluation(NamedTuple):
    """Objective and constraints at one x (and their Jacobians when asked).

    Attributes:
        objective: Υ_ε [m].
        eq: (6,) eq. (5) residual [m] and eq. (6) residual [cm/s]; must be 0.
        ineq: (m,) torque (8) and joint-limit (7) margins; must be >= 0.
        d_objective, d_eq, d_ineq: gradients w.r.t. x ((nx,), (6, nx), (m, nx)) or None.
        limits: every torque, joint-limit and speed margin, also those screened out of ineq.
    """

    objective: float
    eq: Array
    ineq: Array
    d_objective: Array | None = None
    d_eq: Array | None = None
    d_ineq: Array | None = None
    limits: Array | None = None


@dataclass(eq=False)
class Problem:
    """One instance of eqs. (5)-(9) for a scenario; see the module docstring.

    Attributes:
        model, scenario: what is planned.
        case: "C1" ... "C4".
        basis: the spline basis of every rate profile.
        t: (N,) [s] output sample times (uniform, 0 .. t_f).
        t_opt: (N_opt + 1,) [s] the optimizer's RK4 grid (C2-C4; equals t for C1).
        pivots: the three joints of the basic solution (C3), else None.
        x0: (nx,) initial guess (scaled control points).
        guess: the start x0 came from: "straight" (the smooth joint path to ``q_reach``),
            "flyable" (the C1 plan's joint path), "corridor" (along a spinning target's
            handle axis) or "given" (a warm start or a caller's x0).
        q_reach: (7,) [rad] the inverse-kinematics configuration the guess heads to.
        r_g0: (3,) [m] the chaser's centre of mass, which DMC keeps fixed.
        collision: the pairs that must keep the clearance and their exact shapes (the checks).
        chains: the same with the arm's capsules as sphere chains (the optimizer's
            constraints; see ``dmc.collision``).
        target_R, target_p: (3, 3), (3,) [m] the target frame in the inertial frame at t_f.
        motion: the target's motion (``dmc.capture``; still unless the scenario spins it).
        active_items: (I, 2) the (optimizer sample, chain pair) combinations constrained (the
            rest were screened out as far away; the solve adds any that come close).
        clearance_pad: [m] added to the clearance at the samples, so that the motion between
            samples keeps it too (raised by the solve if the dense check finds a dip; lowered
            by CHAIN_INFLATION when only the exact shapes keep the clearance at the grasp
            point: ``tight_reach``).
        tight_reach: whether the reaching configuration keeps the clearance on the exact
            shapes only, not on the sphere chains (``dmc.planner.starts.clear_reach``).
        q_clearest: None, or (7,) [rad] where the search found no reaching configuration
            that keeps the clearance (``dmc.planner.starts.clear_reach``; ``q_reach`` is then
            the plain inverse kinematics): the clearest one it found, of which ``plan``'s "no
            plan" answer says how near its bodies come (``dmc.planner.starts.blocked_reach``).
        frozen: C1 only: arm joints held still (their rate profiles are bounded to 0).
        limit_rows: which joint-limit and speed rows SLSQP sees (None: all); the others are
            far from their limits along the motion (``screen_limits``) and checked after.
        screen_m: [m] a (sample, pair) is constrained when it comes this close beyond the
            clearance along the motion screened (``dmc.planner.screening``).
        eq_bias: added to the equality rows SLSQP sees (C2-C4; None: nothing): the converged
            motion's final-state rows minus the optimizer grid's, at the last solution (a
            defect correction: ``solve`` sets it when only the final state misses in the
            converged motion, see :meth:`converged_eq`).
    """

    model: ChaserModel
    scenario: Scenario
    case: str
    basis: RateBasis
    t: Array
    t_opt: Array
    pivots: tuple[int, int, int] | None
    x0: Array
    q_reach: Array
    r_g0: Array
    collision: CollisionModel
    chains: CollisionModel
    target_R: Array
    target_p: Array
    motion: TargetMotion
    active_items: Array = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    clearance_pad: float = CLEARANCE_PAD
    tight_reach: bool = False
    q_clearest: Array | None = None
    frozen: tuple[int, ...] = ()
    limit_rows: Array | None = None
    eq_bias: Array | None = None
    screen_m: float = SCREEN_M
    guess: str = "straight"
    _memo: dict = field(default_factory=dict, repr=False)  # last evaluations, by x
    _basis_memo: dict = field(default_factory=dict, repr=False)  # constants and poses, by grid

    @property
    def v_capture(self) -> Array:
        """(3,) [m/s] the end-effector velocity eq. (6) asks for at t_f: the grasp point's
        velocity plus ``v_final`` (exactly ``v_final`` for a still target)."""
        key = ("v_capture", tuple(self.scenario.v_final))
        if key not in self._basis_memo:
            self._basis_memo[key] = self.motion.capture_velocity(self.scenario.v_final)
        return self._basis_memo[key]

    @property
    def arm_limits(self) -> tuple[Array, Array, Array]:
        """(lower, upper) [rad] (7,) the joint limits the rows keep (JOINT_MARGIN inside the
        URDF's), and the arm rates' limit [rad/s] (7,) they keep (INNER of the URDF's)."""
        key = ("arm limits",)
        if key not in self._basis_memo:
            m = self.model
            limits = (
                m.q_lower[m.arm] + JOINT_MARGIN,
                m.q_upper[m.arm] - JOINT_MARGIN,
                m.dq_max[m.arm] * INNER,
            )
            for a in limits:
                a.flags.writeable = False
            self._basis_memo[key] = limits
        return self._basis_memo[key]

    def target_poses(self, t: ArrayLike) -> tuple[Array, Array]:
        """(R (N, 3, 3), p (N, 3) [m]) of the target frame at times t (N,) [s] (cached)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        key = ("poses", t.tobytes())
        if key not in self._basis_memo:
            self._basis_memo[key] = self.motion.poses(t)
        return self._basis_memo[key]

    def capture_rows(
        self, q_f: Array, dq_f: Array, Dq: Array | None = None, Ddq: Array | None = None
    ) -> tuple[Array, Array | None]:
        """Orientation at capture (``match_orientation``): the gripper's approach axis a at t_f
        against the fixture's, as its components b1·a, b2·a across it (must be 0), and
        (ω_h(t_f) - ω_t) [10 mrad/s] (must be 0). q_f, dq_f: (..., 7) final arm angles and
        rates; with their derivatives Dq, Ddq (7, nx) by x also the (5, nx) Jacobian."""
        b1, b2 = perpendicular_basis(self.motion.desired_axis)
        Bm = np.vstack([b1, b2])
        spin = self.motion.spin
        if Dq is None or Ddq is None:
            a, w = ee_axis_and_rate(self.model, q_f, dq_f)
            rows = np.concatenate([a @ Bm.T, (w - spin) * ANG_SCALE], axis=-1)
            return rows, None
        Qc = q_f[None] + 1j * H_CS * np.eye(7)  # (7, 7)
        a_c, w_c = ee_axis_and_rate(self.model, Qc, np.broadcast_to(dq_f, (7, 7)))
        a, w = a_c[0].real, w_c[0].real
        Da_q, Dw_q = (a_c.imag / H_CS).T, (w_c.imag / H_CS).T  # (3, 7)
        Jw = ee_axis_and_rate(self.model, np.broadcast_to(q_f, (7, 7)), np.eye(7))[1].T
        Da, Dw = Da_q @ Dq, Dw_q @ Dq + Jw @ Ddq
        rows = np.concatenate([Bm @ a, (w - spin) * ANG_SCALE])
        return rows, np.vstack([Bm @ Da, Dw * ANG_SCALE])

    def _basis_at(self, t: Array) -> tuple[Array, Array]:
        """(B(t), A(t)) of the rate basis at times t (``RateBasis.design``: once per grid). The
        problem's own grids (``t``, ``t_opt``) are looked up by identity, without hashing them:
        every evaluation asks for them."""
        if t is self.t or t is self.t_opt:
            return self._for_grid("basis", t, self.basis.design)
        return self.basis.design(t)

    def _rk4_grid(self, t: Array) -> RK4Grid:
        """The constants of RK4 on grid t (N + 1,) [s] (kept for the grid object: the hot paths
        ask for the optimizer's and output grids at every evaluation)."""

        def make(t: Array) -> RK4Grid:
            h = np.diff(t)
            B_st = self._basis_at(_stage_times(t))[0]
            B_t = self._basis_at(t)[0]
            wts = np.concatenate([[0.0], h]) / 2 + np.concatenate([h, [0.0]]) / 2
            grid = RK4Grid(
                h, B_st, np.ascontiguousarray(B_st[:, 1:]), B_t,
                np.ascontiguousarray(B_t[:, 1:]), wts,
            )  # fmt: skip
            for a in grid:
                a.flags.writeable = False  # shared by every evaluation of the problem
            return grid

        return self._for_grid("rk4 grid", t, make)

    def _for_grid(self, name: str, t: Array, make):
        """``make(t)``, kept for the grid object t itself (looked up by identity, without
        hashing t: the hot paths ask for the problem's grids at every evaluation)."""
        key = (name, id(t))
        hit = self._basis_memo.get(key)
        if hit is None or hit[0] is not t:  # (a new array may reuse a freed one's id)
            hit = (t, make(t))
            self._basis_memo[key] = hit
        return hit[1]

    # -- layout of x ---------------------------------------------------------------------
    @property
    def profiles(self) -> tuple[tuple[str, int], ...]:
        """(kind, width) of each block of profiles in x."""
        if self.case == "C1":
            return (("arm", 7),)
        if self.case == "C4":
            return (("wheel", 3), ("zeta", 7))
        return (("wheel", 3),)

    @property
    def inverse(self) -> str:
        """The generalized inverse of eq. (3): "basic" for C3, else "pinv"."""
        return "basic" if self.case == "C3" else "pinv"

    @property
    def nx(self) -> int:
        """Length of the full x (every control point of every profile)."""
        return sum(w for _, w in self.profiles) * (self.basis.n_knots - 1)

    @property
    def free(self) -> Array | None:
        """Indices of the full x that the optimizer varies (None: all). A C1 problem with
        frozen joints leaves their control points out (at 0), so SLSQP works on the moving
        joints' only."""
        if not self.frozen:
            return None
        M1 = self.basis.n_knots - 1
        return np.array([m * 7 + j for m in range(M1) for j in range(7) if j not in self.frozen])

    def full(self, x: Array) -> Array:
        """The full x (nx,) of an optimizer's x (its free entries; the rest are 0)."""
        x = np.asarray(x, dtype=float)
        free = self.free
        if free is None or len(x) == self.nx:
            return x
        out = np.zeros(self.nx)
        out[free] = x
        return out

    def control_points(self, X: Array) -> list[Array]:
        """Scaled x (B, nx) -> control points per block, each (B, M, width) [rad/s]."""
        B, M = X.shape[0], self.basis.n_knots
        out, i = [], 0
        for kind, w in self.profiles:
            n = (M - 1) * w
            C = X[:, i : i + n].reshape(B, M - 1, w) * SCALE[kind]
            out.append(np.concatenate([np.zeros((B, 1, w), dtype=C.dtype), C], axis=1))
            i += n
        return out

    def _blocks(self, x: Array) -> list[Array]:
        """Control points of one x (full, or the optimizer's free entries), each (M, width)."""
        return [C[0] for C in self.control_points(self.full(x)[None, :])]

    def _wheel_case_rates(self, K, B_t: Array, blocks: list[Array]) -> tuple[Array, Array]:
        """(φ̇_r, φ̇_m) at the times of basis matrix B_t for C2-C4: the wheel-rate profile and
        eq. (3) at the arm configurations of K (leading batch dimensions allowed)."""
        u = np.einsum("nm,...mj->...nj", B_t, blocks[0])
        z = np.einsum("nm,...mj->...nj", B_t, blocks[1]) if self.case == "C4" else None
        return u, arm_rates_from_wheels(K.Ht_bm, K.Ht_br, u, self.inverse, z, self.pivots)

    def pack(self, controls: list[Array]) -> Array:
        """Inverse of :meth:`control_points` for one x: list of (M, width) -> (nx,)."""
        return np.concatenate(
            [
                C[1:].ravel() / SCALE[kind]
                for C, (kind, _) in zip(controls, self.profiles, strict=True)
            ]
        )

    # -- evaluation ----------------------------------------------------------------------
    def evaluate(self, x: Array, jacobian: bool = False) -> Evaluation:
        """Objective and constraints at x; with ``jacobian`` also their exact derivatives."""
        x_var = np.asarray(x, dtype=float)
        key = (x_var.tobytes(), jacobian)
        if key in self._memo:
            return self._memo[key]
        if (key[0], True) in self._memo:  # the values are those of the derivatives' evaluation
            return self._memo[(key[0], True)]
        x = self.full(x_var)
        dqdx = None
        if jacobian and self.case == "C1":
            ev = self._c1_with_jacobian(x)
            q = self.q_opt(x)
        elif jacobian:
            ev, q, dqdx = self._wheel_with_jacobian(x)
        else:
            obj, eq, ineq, qr = self._outputs(x[None, :])
            ev = Evaluation(float(obj[0]), eq[0], ineq[0])
            q = qr[0]
        ev = ev._replace(limits=ev.ineq)
        if self.eq_bias is not None:
            ev = ev._replace(eq=ev.eq + self.eq_bias)
        keep = self.limit_rows
        c_val, c_jac = self.clearance_rows(q, jacobian, dqdx)
        ineq = ev.ineq if keep is None else ev.ineq[keep]
        if len(c_val):
            ineq = np.concatenate([ineq, c_val])
        ev = ev._replace(ineq=ineq, d_ineq=_kept_rows(ev.d_ineq, keep, c_jac))
        free = self.free
        if free is not None and len(x_var) == len(free) and ev.d_objective is not None:
            assert ev.d_eq is not None and ev.d_ineq is not None
            ev = ev._replace(
                d_objective=ev.d_objective[free],
                d_eq=ev.d_eq[:, free],
                d_ineq=ev.d_ineq[:, free],
            )
        self._remember(key, ev)
        return ev

    def _remember(self, key: tuple, value) -> None:
        """Keep ``value`` under ``key``, forgetting the oldest entries beyond MEMO_SIZE."""
        while len(self._memo) >= MEMO_SIZE:
            del self._memo[next(iter(self._memo))]
        self._memo[key] = value

    def reset(self) -> None:
        """Forget cached evaluations (after the constraint set or margin changed)."""
        self._memo.clear()

    @property
    def reach_blocked(self) -> bool:
        """Whether the search found no reaching configuration that keeps the clearance."""
        return self.q_clearest is not None

    def keep_clear_on_exact_shapes(self) -> None:
        """Its reaching configuration keeps the clearance on the exact shapes only: lower the
        spheres' margin by CHAIN_INFLATION (the dense check on the exact shapes decides) and
        say so (``tight_reach``)."""
        self.clearance_pad -= CHAIN_INFLATION
        self.tight_reach = True
        self.reset()

    def same_reach(self) -> dict:
        """``build_problem`` arguments for another problem of the same request that heads to
        this one's reaching configuration (found once: its search can take ~1 s)."""
        return dict(reach_hint=self.q_reach, tight_reach=self.tight_reach)

    @property
    def substeps(self) -> int:
        """Steps of the decoded motion per output interval: at least DENSE per optimizer step."""
        n_out, n_opt = len(self.t) - 1, len(self.t_opt) - 1
        return max(1, -(-DENSE * n_opt // n_out))

    def fine_motion(self, x: Array) -> tuple[Array, Array]:
        """The decoded motion of x: times (M,) [s] (``substeps`` per output interval, so the
        output samples are every ``substeps``-th) and arm angles (M, 7) [rad], the exact
        integral of the rate splines (C1) or eq. (3) integrated by RK4 on that grid (C2-C4:
        converged, unlike the optimizer's coarser grid, which the solve checks against it).
        The last one is kept."""
        x = np.asarray(x, dtype=float)
        key = ("fine", x.tobytes())
        if key not in self._memo:
            n = (len(self.t) - 1) * self.substeps + 1
            t = np.linspace(0.0, self.scenario.t_f, n)
            if self.case == "C1":
                self._remember(key, (t, self.q_opt(x, t)))
            else:  # the rollout's own kinematics at its nodes are kept with it
                q, K, dq, _ = self._rollout([C[None] for C in self._blocks(x)], t)
                self._remember(("fine K", key[1]), DmcKinematics(*(a[0] for a in K)))
                self._remember(("fine dq", key[1]), dq[0])
                self._remember(key, (t, q[0]))
        return self._memo[key]

    def _fine_kinematics(self, x: Array):
        """``dmc_kinematics`` along :meth:`fine_motion` (kept with it)."""
        key = ("fine K", np.asarray(x, dtype=float).tobytes())
        if key not in self._memo:
            q = self.fine_motion(x)[1]  # C2-C4: keeps its rollout's kinematics
            if key not in self._memo:  # C1, or forgotten since
                self._remember(key, dmc_kinematics(self.model, q))
        return self._memo[key]

    def fine_arm_rates(self, x: Array) -> Array:
        """φ̇_m (M, 7) [rad/s] along :meth:`fine_motion` (eq. (3) at its angles; C1: the
        rate splines): the speed limits must hold between the output samples too (eq. (3)
        grows fast near a configuration where H̃_bm, or C3's pivot columns, is singular)."""
        t = self.fine_motion(x)[0]
        blocks = self._blocks(x)
        if self.case == "C1":
            return self._basis_at(t)[0] @ blocks[0]
        key = ("fine dq", np.asarray(x, dtype=float).tobytes())
        if key not in self._memo:  # forgotten since the rollout: eq. (3) at its angles
            B_t = self._basis_at(t)[0]
            self._remember(key, self._wheel_case_rates(self._fine_kinematics(x), B_t, blocks)[1])
        return self._memo[key]

    def basic_det_ratio(self, Ht_bm: Array) -> Array:
        """C3: det of the basic solution's 3x3 matrix (the three moving joints' columns of
        H̃_bm (..., 3, 7)) divided by its value at t_0 (...,). Eq. (3) divides by it: a motion
        cannot pass where it changes sign (the joint rates grow without bound on the way; a
        discrete integration steps over it)."""
        assert self.pivots is not None, "only C3 has a basic solution"
        key = "det0"
        if key not in self._basis_memo:
            q0 = np.asarray(self.scenario.q0_arm, dtype=float)
            K0 = dmc_kinematics(self.model, q0)
            self._basis_memo[key] = float(basic_determinant(K0.Ht_bm, self.pivots))
        return basic_determinant(Ht_bm, self.pivots) / self._basis_memo[key]

    def pivot_determinants(self, x: Array) -> tuple[Array, Array]:
        """C3: times (M,) [s] of :meth:`fine_motion` and :meth:`basic_det_ratio` there."""
        return self.fine_motion(x)[0], self.basic_det_ratio(self._fine_kinematics(x).Ht_bm)

    def converged_eq(self, x: Array) -> Array:
        """The equality rows (eqs. (5), (6), and the capture orientation's) of the converged
        motion (:meth:`fine_motion`) of x, in the units of :class:`Evaluation`'s ``eq``: what
        the optimizer's rows (on its coarser grid, without ``eq_bias``) approximate."""
        s = self.scenario
        K = self._fine_kinematics(x)
        q_f, dq_f = self.fine_motion(x)[1][-1], self.fine_arm_rates(x)[-1]
        p_f = K.ee_position(self.r_g0)[-1]
        v_f = K.J_star[-1] @ dq_f
        eq = np.concatenate([p_f - np.asarray(s.target), (v_f - self.v_capture) * VEL_SCALE])
        if s.match_orientation:
            eq = np.concatenate([eq, self.capture_rows(q_f, dq_f)[0]])
        return eq

    def model_error(self, x: Array) -> float:
        """[rad] the largest difference of the optimizer's arm angles (its RK4 grid) from the
        converged ones of :meth:`fine_motion` (0 for C1, whose angles are exact)."""
        if self.case == "C1":
            return 0.0
        t, q = self.fine_motion(x)
        q_opt = self.q_opt(x)
        fine_at_opt = np.column_stack([np.interp(self.t_opt, t, q[:, j]) for j in range(7)])
        return float(np.abs(q_opt - fine_at_opt).max())

    # -- flight rules beyond the paper ---------------------------------------------------
    def q_opt(self, x: Array, t: Array | None = None) -> Array:
        """Arm angles (len(t), 7) [rad] of one x on grid t (default the optimizer grid)."""
        t = self.t_opt if t is None else t
        blocks = self._blocks(x)
        if self.case == "C1":
            return np.asarray(self.scenario.q0_arm) + self._basis_at(t)[1] @ blocks[0]
        if t is self.t_opt:
            return self._opt_rollout(self.full(x)[None, :], [C[None] for C in blocks])[0][0]
        return self._rollout([C[None] for C in blocks], t)[0][0]

    def distances(
        self, q: Array, t: ArrayLike, pairs: Array | None = None, chains: bool = False
    ) -> Array:
        """Signed distances (N, P) [m] at arm angles q (N, 7) at times t (N,) [s] (the target
        where it then is; see ``dmc.collision``), of the exact shapes or (``chains``) of the
        optimizer's sphere chains."""
        cm = self.chains if chains else self.collision
        q = np.atleast_2d(q)
        R_t, p_t = self.target_poses(t)
        return signed_distances(cm, self.model, q, R_t, p_t, self.r_g0, pairs)

    def chain_distances(self, q: Array, t: ArrayLike, pairs: Array | None = None) -> Array:
        """:meth:`distances` of the optimizer's sphere chains."""
        return self.distances(q, t, pairs, chains=True)

    def clearance_rows(
        self, q: Array, jacobian: bool = False, dqdx: Array | None = None
    ) -> tuple[Array, Array | None]:
        """Clearance margins d - (clearance + pad) of the active items (sample, chain pair),
        and with ``jacobian`` their (I, nx) Jacobian: exact distance gradients by the arm
        angles, then the chain rule through the samples' derivative, ``dqdx`` (N, 7, nx) of
        C2-C4's rollout, or C1's own: φ_m(t_n) = φ_m(t_0) + Σ_m A_nm c_m is linear in the
        control points, so a row is the outer product A_n ⊗ ∂d/∂φ_m."""
        items = self.active_items
        if len(items) == 0:
            return np.zeros(0), np.zeros((0, self.nx)) if jacobian else None
        margin = self.scenario.clearance + self.clearance_pad
        R_t, p_t = self.target_poses(self.t_opt)
        D, G = sphere_distances(self.chains, self.model, q, items, R_t, p_t, self.r_g0, jacobian)
        if G is None:
            return D - margin, None
        n = np.ascontiguousarray(items[:, 0])
        if self.case == "C1":  # row i: A1[n_i] ⊗ ∂d/∂φ_m, x = (m, j)
            A1 = np.ascontiguousarray(self._basis_at(self.t_opt)[1][:, 1:])
            return D - margin, _derivative_kernels.c1_sample_rows(G, A1, n, SCALE["arm"])
        assert dqdx is not None
        return D - margin, _derivative_kernels.sample_chain_rule(G, dqdx, n)

    @property
    def wheel_speed_rows(self) -> bool:
        """Whether C1 needs wheel-speed constraints: the torque limit (8) already bounds the
        wheels, which start at rest, to |φ̇_r| <= τ_max t_f / I_spin at every sample."""
        m, s = self.model, self.scenario
        return bool(np.any(s.tau_max * s.t_f / m.wheel_spin_inertia > m.dq_max[m.wheels]))

    def row_units(self, n_eq: int, n_ineq: int) -> Array:
        """(n_eq + n_ineq,) the unit each row's violation is measured in when the optimizer
        tests convergence (``run_sqp``'s ``row_units``): RATE_ROW_UNIT for the final-rate rows
        (eq. (6), and ω_h(t_f) when matching the orientation), 1 for the others."""
        units = np.ones(n_eq + n_ineq)
        units[3:6] = RATE_ROW_UNIT
        if self.scenario.match_orientation:
            units[n_eq - 3 : n_eq] = RATE_ROW_UNIT
        return units

    def bounds(self) -> list[tuple[float | None, float | None]]:
        """Bounds on the optimizer's x: the speed limits of the rates that are spline profiles
        (C1's arm rates, C2-C4's wheel rates) on their control points (convex hull
        property)."""
        m = self.model
        limit = {"arm": m.dq_max[m.arm], "wheel": m.dq_max[m.wheels], "zeta": None}
        out: list[tuple[float | None, float | None]] = []
        for kind, w in self.profiles:
            lim = limit[kind]
            for _ in range(self.basis.n_knots - 1):
                for j in range(w):
                    if kind == "arm" and j in self.frozen:
                        out.append((0.0, 0.0))
                    elif lim is None or not np.isfinite(lim[j]):
                        out.append((None, None))
                    else:
                        b = float(lim[j]) * INNER / SCALE[kind]
                        out.append((-b, b))
        free = self.free
        return out if free is None else [out[k] for k in free]

    def _outputs(self, X: Array) -> tuple[Array, Array, Array, Array]:
        s, model = self.scenario, self.model
        t = self.t_opt
        if self.case == "C1":
            (C,) = self.control_points(X)
            B_t, A_t = self._basis_at(t)
            dq = np.einsum("nm,bmj->bnj", B_t, C)
            q = np.asarray(s.q0_arm) + np.einsum("nm,bmj->bnj", A_t, C)
            K = dmc_kinematics(model, q)
            u = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq)
            tau = model.wheel_spin_inertia * np.diff(u, axis=1) / s.dt
            rate = (
                u[:, 1:] / (model.dq_max[model.wheels] * INNER)
                if self.wheel_speed_rows
                else u[:, :0]
            )
        else:
            blocks = self.control_points(X)
            q, K, dq, _ = self._opt_rollout(X, blocks)
            u_out = np.einsum("nm,bmj->bnj", self._basis_at(self.t)[0], blocks[0])
            tau = model.wheel_spin_inertia * np.diff(u_out, axis=1) / s.dt
            rate = dq[:, 1:] / self.arm_limits[2]
        v = np.einsum("bnij,bnj->bni", K.J_star, dq)
        speed = np.sqrt(np.sum(v * v, axis=-1) + EPS_SPEED**2)
        obj = np.trapezoid(speed, t, axis=-1)
        p_f = K.ee_position(self.r_g0)[:, -1]
        eq = np.concatenate(
            [p_f - np.asarray(s.target), (v[:, -1] - self.v_capture) * VEL_SCALE], axis=-1
        )
        if s.match_orientation:
            eq = np.concatenate([eq, self.capture_rows(q[:, -1], dq[:, -1])[0]], axis=-1)
        B = X.shape[0]
        tau_n = tau.reshape(B, -1) / (s.tau_max * INNER)
        lo, hi, _ = self.arm_limits
        rate = rate.reshape(B, -1)
        parts = [
            1.0 - tau_n,
            1.0 + tau_n,
            (q - lo).reshape(B, -1),
            (hi - q).reshape(B, -1),
            1.0 - rate,
            1.0 + rate,
        ]
        if self.pivots is not None:  # C3: clear of the basic solution's singularities
            parts.append(self.basic_det_ratio(K.Ht_bm[:, 1:]) - SIDE_MARGIN)
        return obj, eq, np.concatenate(parts, axis=-1), q

    def _c1_with_jacobian(self, x: Array) -> Evaluation:
        """C1 exploits that every output at sample i depends on (φ_m(t_i), φ̇_m(t_i)) only:
        exact derivatives in the 7 angles per sample (``kinematics_jac_batch``), the linear
        dependence on the rates, then the chain rule through the spline
        (``c1_chain_rule``)."""
        s, model = self.scenario, self.model
        (C,) = self.control_points(x[None, :])
        C = C[0]
        B_t, A_t = self._basis_at(self.t)
        dq = B_t @ C
        q = np.asarray(s.q0_arm) + A_t @ C
        consts = kernel_constants(model)
        Ht_bm, J_star, dHt, dJs, rel, drel = _derivative_kernels.kinematics_jac_batch(
            np.ascontiguousarray(q), *consts[1:]
        )
        w = np.full(len(self.t), s.dt)
        w[0] = w[-1] = s.dt / 2
        scale = SCALE["arm"]
        A1, B1 = A_t[:, 1:], B_t[:, 1:]
        # eq. (4)'s wheel rates, v, the path length and their derivatives by x
        u, v, Ju, obj, d_obj, Jv_last = _derivative_kernels.c1_chain_rule(
            Ht_bm, J_star, dHt, dJs, dq, np.linalg.inv(consts[0]), np.ascontiguousarray(A1),
            np.ascontiguousarray(B1), w, EPS_SPEED, scale,
        )  # fmt: skip
        p_f = rel[-1] + self.r_g0  # eq. (5): the centre of mass stays at r_g0
        Dp = drel[-1]  # (3, 7)
        Jp = np.einsum("aj,m->amj", Dp, A1[-1]).reshape(3, -1) * scale
        eq = np.concatenate([p_f - np.asarray(s.target), (v[-1] - self.v_capture) * VEL_SCALE])
        d_eq = np.vstack([Jp, Jv_last * VEL_SCALE])
        if s.match_orientation:
            Dq_f = self._c1_angle_jacobian()[-7:]  # the last sample's angle rows
            Ddq_f = np.einsum("m,jk->jmk", B1[-1], np.eye(7)).reshape(7, -1) * scale
            rows, jac = self.capture_rows(q[-1], dq[-1], Dq_f, Ddq_f)
            assert jac is not None
            eq, d_eq = np.concatenate([eq, rows]), np.vstack([d_eq, jac])
        Isp = model.wheel_spin_inertia
        tau_lim = s.tau_max * INNER
        tau = Isp * np.diff(u, axis=0) / s.dt / tau_lim
        Jtau = (Isp[None, :, None] * (Ju[1:] - Ju[:-1]) / s.dt / tau_lim).reshape(-1, self.nx)
        lo, hi, _ = self.arm_limits
        Jq = self._c1_angle_jacobian()  # constant: the angles are linear in x
        ineq = [1 - tau.ravel(), 1 + tau.ravel(), (q - lo).ravel(), (hi - q).ravel()]
        d_ineq = [(Jtau, -1.0), (Jtau, 1.0), (Jq, 1.0), (Jq, -1.0)]
        if self.wheel_speed_rows:
            u_max = model.dq_max[model.wheels] * INNER
            rate = (u[1:] / u_max).ravel()
            Jrate = (Ju[1:] / u_max[None, :, None]).reshape(-1, self.nx)
            ineq += [1 - rate, 1 + rate]
            d_ineq += [(Jrate, -1.0), (Jrate, 1.0)]
        return Evaluation(obj, eq, np.concatenate(ineq), d_obj, d_eq, _signed_rows(d_ineq))

    def _c1_angle_jacobian(self) -> Array:
        """(N 7, nx) C1's derivative of the angles at the samples by x: A1 ⊗ E scaled,
        constant (the angles are linear in the control points), computed once."""
        key = ("c1 angles", self.nx, self.t.tobytes())
        if key not in self._basis_memo:
            A1 = self._basis_at(self.t)[1][:, 1:]
            J = np.einsum("im,jk->ijmk", A1, np.eye(7)) * SCALE["arm"]
            self._basis_memo[key] = J.reshape(-1, self.nx)
        return self._basis_memo[key]

    def _wheel_with_jacobian(self, x: Array) -> tuple[Evaluation, Array, Array]:
        """C2-C4 with exact derivatives: the RK4 rollout carries its forward sensitivities
        S = dφ_m/dx (:meth:`_rollout_sens`); every output at sample i is a function
        of (φ_m(t_i), x), differentiated in the 7 angles per sample analytically (the node
        derivatives :meth:`_rollout_sens` returns, as C1's ``kinematics_jac_batch``) and in x
        directly (the rates are linear in x), then the chain rule.
        The values are those of :meth:`_outputs`. Returns the evaluation, φ_m (N, 7) and S
        (N, 7, nx) on the optimizer grid."""
        s, model = self.scenario, self.model
        t = self.t_opt
        blocks = self._blocks(x)
        # the angles, their sensitivities, and the kinematics with their angle derivatives
        # at the nodes (the samples)
        q, S, Ht_bm, J_star, dHt, dJs, rel, drel = self._rollout_sens(x, blocks)
        grid = self._rk4_grid(t)
        B_t = grid.B_node
        u = B_t @ blocks[0]
        z = B_t @ blocks[1] if self.case == "C4" else None
        consts = kernel_constants(model)
        mode, piv = self._kernel_mode()
        dq, Ddq_q, A, Pn = _derivative_kernels.rates_jac_batch(
            Ht_bm,
            dHt,
            consts[0],
            np.ascontiguousarray(u),
            np.ascontiguousarray(z) if z is not None else np.zeros((0, 7)),
            mode,
            piv,
        )
        Ddq, v, obj, d_obj, Dv_last = _derivative_kernels.wheel_chain_rule(
            J_star, dJs, dq, Ddq_q, A, Pn, grid.B_node_free, S, grid.weights, EPS_SPEED,
            SCALE["wheel"], SCALE["zeta"], self.case == "C4",
        )  # fmt: skip
        p_f = rel[-1] + self.r_g0  # eq. (5): the centre of mass stays at r_g0
        eq = np.concatenate([p_f - np.asarray(s.target), (v[-1] - self.v_capture) * VEL_SCALE])
        d_eq = np.vstack([drel[-1] @ S[-1], Dv_last * VEL_SCALE])
        if s.match_orientation:
            rows, jac = self.capture_rows(q[-1], dq[-1], S[-1], Ddq[-1])
            assert jac is not None
            eq, d_eq = np.concatenate([eq, rows]), np.vstack([d_eq, jac])
        # torques (8) on the output samples: linear in the wheel-rate control points
        B_out = self._basis_at(self.t)[0][:, 1:]
        tau_lim = s.tau_max * INNER
        Isp = model.wheel_spin_inertia
        u_out = B_out @ blocks[0][1:]
        tau = (Isp * np.diff(u_out, axis=0) / s.dt / tau_lim).ravel()
        Jtau = self._torque_jacobian()  # constant: the torques are linear in x
        lo, hi, r_lim = self.arm_limits
        rate = (dq[1:] / r_lim).ravel()
        Jrate = (Ddq[1:] / r_lim[None, :, None]).reshape(-1, self.nx)
        Jq = S.reshape(-1, self.nx)
        ineq = np.concatenate(
            [1 - tau, 1 + tau, (q - lo).ravel(), (hi - q).ravel(), 1 - rate, 1 + rate]
        )
        d_ineq = _signed_rows(
            [(Jtau, -1.0), (Jtau, 1.0), (Jq, 1.0), (Jq, -1.0), (Jrate, -1.0), (Jrate, 1.0)]
        )
        if self.pivots is not None:  # C3: clear of the basic solution's singularities
            cols = list(self.pivots)
            ratio = self.basic_det_ratio(Ht_bm[1:])
            # d ratio / d φ_j = ratio tr(S⁻¹ dS/dφ_j), S = H̃_bm[:, pivots]
            dS = dHt[1:][:, :, cols, :]  # (N-1, 3, 3, 7)
            inv = np.linalg.inv(Ht_bm[1:][:, :, cols])
            dratio = ratio[:, None] * np.einsum("nij,njik->nk", inv, dS)
            ineq = np.concatenate([ineq, ratio - SIDE_MARGIN])
            d_ineq = np.vstack([d_ineq, np.einsum("nk,nkx->nx", dratio, S[1:])])
        return Evaluation(obj, eq, ineq, d_obj, d_eq, d_ineq), q, S

    def _torque_jacobian(self) -> Array:
        """((N_out - 1) 3, nx) the derivative of the scaled torque rows τ_r / (τ_max INNER)
        on the output samples by x: constant (the torques are linear in the wheel rates'
        control points), computed once."""
        s, M1 = self.scenario, self.basis.n_knots - 1
        key = ("torque", s.tau_max, s.dt, self.nx, self.t.tobytes())
        if key not in self._basis_memo:
            B_out = self._basis_at(self.t)[0][:, 1:]
            dB = np.diff(B_out, axis=0) / s.dt / (s.tau_max * INNER) * SCALE["wheel"]
            J = np.zeros((len(self.t) - 1, 3, self.nx))
            J[:, :, : 3 * M1] = np.einsum(
                "nm,j,jk->njmk", dB, self.model.wheel_spin_inertia, np.eye(3)
            ).reshape(len(self.t) - 1, 3, -1)
            self._basis_memo[key] = J.reshape(-1, self.nx)
        return self._basis_memo[key]

    def _rollout_sens(self, x: Array, blocks: list[Array]) -> tuple[Array, ...]:
        """φ_m (len(t), 7) from eq. (3) by RK4 on the optimizer grid t at the (full) x with
        control points ``blocks``, its sensitivity (len(t), 7, nx), and at the nodes H̃_bm, J*
        (len(t), 3, 7), their angle derivatives (len(t), 3, 7, 7), r_h - r_g rel. (len(t), 3)
        and its derivative (len(t), 3, 7).

        The rollout's angles are :meth:`_opt_rollout`'s (usually kept from the line search
        that accepted x); eq. (3) is differentiated at its RK4 stages
        (``_derivative_kernels.stage_jacobians``, the stages shared with the helper thread)
        and the sensitivities are then carried through the steps (``stage_sensitivities``).
        """
        t = self.t_opt
        q, _, _, Ys = self._opt_rollout(x[None, :], [C[None] for C in blocks])
        Ys = Ys[0]
        grid = self._rk4_grid(t)
        Bst = grid.B_stage
        U = np.ascontiguousarray(Bst @ blocks[0])
        has_z = self.case == "C4"
        Z = np.ascontiguousarray(Bst @ blocks[1]) if has_z else np.zeros((0, 7))
        mode, piv = self._kernel_mode()
        consts = kernel_constants(self.model)
        n_st, n = U.shape[0], len(t)
        Fq, Nz = np.zeros((n_st, 7, 7)), np.zeros((n_st, 7, 7))
        Au = np.zeros((n_st, 7, 3))
        # at the nodes: H̃_bm, J*, their angle derivatives, r_h - r_g rel. and its derivative
        node: tuple[Array, ...] = (
            np.zeros((n, 3, 7)), np.zeros((n, 3, 7)), np.zeros((n, 3, 7, 7)),
            np.zeros((n, 3, 7, 7)), np.zeros((n, 3)), np.zeros((n, 3, 7)),
        )  # fmt: skip

        def rows(lo: int, hi: int) -> None:
            _derivative_kernels.stage_jacobians(  # type: ignore[call-arg]  # numba's stub
                Ys, U, Z, lo, hi, mode, piv, *consts, Fq, Au, Nz, *node
            )

        _helper_thread.split("stage derivatives", len(Ys), rows)
        S = _derivative_kernels.stage_sensitivities(
            Fq, Au, Nz, grid.B_stage_free, SCALE["wheel"], SCALE["zeta"], grid.h, has_z,
        )  # fmt: skip
        return (q[0], S, *node)

    def _kernel_mode(self) -> tuple[int, Array]:
        """(mode, pivots) of eq. (3) in the compiled kernels: 0 pseudoinverse, 1 basic."""
        mode = 1 if self.case == "C3" else 0
        piv = np.asarray(self.pivots if self.pivots is not None else (0, 1, 2), dtype=np.int64)
        return mode, piv

    def _rollout(self, blocks: list[Array], t: Array) -> tuple[Array, DmcKinematics, Array, Array]:
        """Arm angles (B, len(t), 7) from eq. (3) by RK4 on grid t, for B copies of the
        profiles, ``dmc_kinematics`` there (each RK4 step evaluates it at its node), the
        arm rates φ̇_m there (B, len(t), 7), eq. (3) at the nodes, and the angles at every
        RK4 stage (B, 4 len(t) - 3, 7) (``_kernels.rollout_wheels``)."""
        grid = self._rk4_grid(t)
        Bst = grid.B_stage
        U = np.ascontiguousarray(np.einsum("nm,bmj->bnj", Bst, blocks[0]))
        if self.case == "C4":
            Z = np.ascontiguousarray(np.einsum("nm,bmj->bnj", Bst, blocks[1]))
        else:
            Z = np.zeros((U.shape[0], 0, 0), dtype=U.dtype)
        mode, piv = self._kernel_mode()
        q0 = np.asarray(self.scenario.q0_arm, dtype=U.dtype)
        consts = kernel_constants(self.model)
        Q, Ht_bm, J_star, p_ee, r_g, dQ, Ys = _kernels.rollout_wheels(
            q0, U, Z, grid.h, mode, piv, *consts
        )
        Ht_br = np.broadcast_to(consts[0], (*Q.shape[:-1], 3, 3))
        return Q, DmcKinematics(Ht_bm, Ht_br, J_star, p_ee, r_g), dQ, Ys

    def _opt_rollout(
        self, X: Array, blocks: list[Array]
    ) -> tuple[Array, DmcKinematics, Array, Array]:
        """:meth:`_rollout` on the optimizer grid of X (B, nx) (full) with control points
        ``blocks``; for one x it is kept, so that the screening of a start and its
        evaluation (or a line search's trial and its values) share one rollout."""
        if X.shape[0] != 1:
            return self._rollout(blocks, self.t_opt)
        key = ("opt", X[0].tobytes())
        if key not in self._memo:
            self._remember(key, self._rollout(blocks, self.t_opt))
        return self._memo[key]

    # -- decoding ------------------------------------------------------------------------
    def trajectory(self, x: Array, min_clearance: Array | None = None) -> Trajectory:
        """The state trajectory of x on the output samples (section 4.1's rollout), with the
        target pose, grasp point, end-effector attitude and least clearance at each sample
        (``min_clearance`` (N,) [m] if already known: the dense check's at its anchors, which
        are these samples)."""
        s, model = self.scenario, self.model
        if min_clearance is not None and len(min_clearance) != len(self.t):
            raise ValueError(f"min_clearance has {len(min_clearance)} values, not {len(self.t)}")
        blocks = self._blocks(x)
        B_t, A_t = self._basis_at(self.t)
        q0_rw = np.asarray(s.q0_rw, dtype=float)
        if self.case == "C1":
            dq = B_t @ blocks[0]
            q = np.asarray(s.q0_arm) + A_t @ blocks[0]
            K = dmc_kinematics(model, q)
            u = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq)
            q_rw = q0_rw + _cumtrapz(u, self.t)
        else:
            # the compiled RK4 of eq. (3) with ``substeps`` steps per output interval (the
            # same steps as dmc.rollout.rollout_wheel_rates on that grid, which the tests
            # compare it with), at the output samples
            q = self.fine_motion(x)[1][:: self.substeps]
            u = B_t @ blocks[0]
            dq = self.fine_arm_rates(x)[:: self.substeps]
            q_rw = q0_rw + A_t @ blocks[0]  # exact integral of the wheel-rate spline
        traj = dmc_trajectory(model, self.t, q, dq, q_rw, u)
        R_ee = link_poses(model, np.hstack([traj.q_arm, traj.q_rw])).R[:, model.ee_body]
        R_t, p_t = self.target_poses(self.t)
        g_pos, g_vel = self.motion.grasp(self.t)
        return replace(
            traj,
            target_pos=p_t,
            target_wxyz=wxyz_from_matrix(R_t),
            grasp_pos=g_pos,
            grasp_vel=g_vel,
            ee_wxyz=wxyz_from_matrix(R_ee),
            min_clearance=self.distances(traj.q_arm, self.t).min(axis=1)
            if min_clearance is None
            else np.asarray(min_clearance, dtype=float),
        )

    def rate_functions(self, x: Array) -> list:
        """The rate profiles of x as functions of time [s] -> (width,) [rad/s]."""
        return [_profile_fn(self.basis, C) for C in self._blocks(x)]


def _signed_rows(blocks: list[tuple[Array, float]]) -> Array:
    """np.vstack of the blocks (each (r_i, nx), times its sign ±1), written into one array
    (no negated copies)."""
    out = np.empty((sum(len(b) for b, _ in blocks), blocks[0][0].shape[1]))
    i = 0
    for b, sign in blocks:
        if sign < 0:
            np.negative(b, out=out[i : i + len(b)])
        else:
            out[i : i + len(b)] = b
        i += len(b)
    return out


def _kept_rows(d_limits: Array | None, keep: Array | None, d_clear: Array | None) -> Array | None:
    """The inequality rows' Jacobian: the limit rows ``d_limits`` (L, nx) (only those
    ``keep`` selects, a mask (L,) or indices, if given), then the clearance rows ``d_clear``
    (C, nx), in one array (each row copied once: the Jacobian has thousands of rows)."""
    if d_limits is None:
        return None
    extra = 0 if d_clear is None else len(d_clear)
    if keep is None and not extra:
        return d_limits
    if keep is not None and keep.dtype == bool:
        keep = np.flatnonzero(keep)
    n_lim = len(d_limits) if keep is None else len(keep)
    out = np.empty((n_lim + extra, d_limits.shape[1]))
    if keep is None:
        out[:n_lim] = d_limits
    else:
        np.take(d_limits, keep, axis=0, out=out[:n_lim])
    if extra:
        out[n_lim:] = d_clear
    return out


def _cumtrapz(f: Array, t: Array) -> Array:
    out = np.zeros_like(f)
    out[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t)[:, None], axis=0)
    return out


def _stage_times(t: Array) -> Array:
    h = np.diff(t)
    mid = t[:-1] + h / 2
    return np.stack([t[:-1], mid, mid, t[1:]], axis=1).ravel()


def _profile_fn(basis: RateBasis, C: Array):
    def f(tk: float) -> Array:
        return (basis.values(np.array([tk])) @ C)[0]

    return f


def build_problem(
    model: ChaserModel,
    scenario: Scenario,
    warm_start: Array | None = None,
    frozen: tuple[int, ...] = (),
    reach_hint: Array | None = None,
    start: str = "auto",
    opt_steps: int | None = None,
    screen_m: float = SCREEN_M,
    tight_reach: bool = False,
) -> Problem:
    """Validate the scenario, check the target is reachable, and set up the problem.

    Args:
        warm_start: a previous solution's x for the same case and number of knots (else the
            common initial guess is used).
        frozen: C1 only: arm joints (0-based) held at their initial angles.
        reach_hint: (7,) [rad] a clear reaching configuration already found for this request
            (the guess then heads there instead of searching for one).
        start: the initial guess when there is no warm start: "auto" (the case's own: the
            corridor for a spinning target, the flyable C1 path for C3 and C4, else the
            straight joint path), "straight" (the smooth joint path to the reaching
            configuration) or "flyable" (the joint path of the C1 plan; C1 itself: straight).
        opt_steps: C2-C4: RK4 steps of the optimizer's grid (default: one per output
            interval, at most MAX_OPT_STEPS; the solve asks for more when they were too few).
        screen_m: [m] the clearance is constrained for the (sample, pair) items that come
            within this of it along the start's motion (``Problem.screen_m``).
        tight_reach: with ``reach_hint``: the hint keeps the clearance on the exact shapes
            only (``Problem.tight_reach`` of the problem it came from), so this one does too.
    Raises:
        InputError: a field of the scenario is invalid.
        InfeasiblePlanError: the target is out of reach (constraint "reach"), or the grasp point
            lies in or too near the chaser's body, or the start already breaks the clearance
            (constraint "collision").
    """
    s = check_scenario(scenario, model)
    if s.avoid_collisions:
        check_grasp_point(model, s)
    basis = RateBasis.make(s.t_f, s.n_knots)
    t = np.linspace(0.0, s.t_f, s.n_samples)
    q0 = np.asarray(s.q0_arm, dtype=float)
    pivots = None
    joints: tuple[int, ...] = tuple(range(7))
    if s.case == "C3":
        pivots = qr_pivots(dmc_kinematics(model, q0).Ht_bm)
        joints = pivots
    elif frozen:
        joints = tuple(j for j in range(7) if j not in frozen)
    motion = target_motion(s)
    axis = motion.desired_axis if s.match_orientation else None
    if s.match_orientation and len(joints) < 5:
        moving = [j + 1 for j in joints]
        raise InfeasiblePlanError(
            "orientation",
            float("nan"),  # refused before solving: no plan to measure
            f"{s.case} moves only joints {moving}: {len(joints)} joint(s) place the grasp point "
            f"(3 conditions) and cannot also align the gripper's approach axis (2 more); "
            f"use C1, C2 or C4 to match the orientation",
        )
    v_cap = motion.capture_velocity(s.v_final)
    twist = np.concatenate([v_cap, motion.spin])
    if s.match_orientation and s.case == "C2" and np.any(twist != 0.0):
        raise InfeasiblePlanError(
            "orientation",
            float("nan"),
            "C2's arm rates are the pseudoinverse's, one for each wheel-rate vector: at t_f they "
            "span only 3 of the 6 dimensions of the gripper's motion, so C2 cannot give the "
            f"end effector both the velocity {np.round(v_cap, 5).tolist()} m/s and the turn "
            f"rate {np.round(motion.spin, 5).tolist()} rad/s of the handle with its axis "
            "aligned (11 conditions at t_f on 10 unknowns); use C1 or C4 (whose null-space "
            "term frees the arm rates), or C2 without matching the orientation",
        )
    reach = check_reachable(model, q0, np.asarray(s.target), joints, axis)
    if s.case == "C1":
        t_opt = t
    else:
        steps = opt_steps or min(s.n_samples - 1, MAX_OPT_STEPS)
        t_opt = np.linspace(0.0, s.t_f, steps + 1)
    r_g0 = dmc_kinematics(model, q0).r_g_rel
    cm = collision_model(model, s.target_body)
    chains = collision_model(model, s.target_body, chains=True)
    prob = Problem(
        model, s, s.case, basis, t, t_opt, pivots, np.zeros(0), reach.q_arm, r_g0, cm, chains,
        motion.R_f, motion.p_f, motion, screen_m=float(screen_m),
    )  # fmt: skip
    prob.frozen = tuple(frozen) if s.case == "C1" else ()
    warm = (
        warm_start is not None
        and len(warm_start) in (prob.nx, len(prob.free) if prob.free is not None else -1)
        and bool(np.all(np.isfinite(warm_start)))
    )
    if s.avoid_collisions:
        check_start_clearance(prob)
        if reach_hint is not None:
            prob.q_reach = np.asarray(reach_hint, dtype=float)
            if tight_reach:
                prob.keep_clear_on_exact_shapes()
        elif not warm:
            clear_reach(prob)
    if prob.pivots is not None and not warm and reach_hint is None:
        check_reach_side(prob)  # C3: a configuration it can get to without a singularity
        check_clear_grasp(prob)  # C3: ... that keeps the clearance at t_f
    if warm:
        prob.x0 = np.asarray(warm_start, dtype=float).copy()
        prob.guess = "given"
    else:
        path, guess = None, "straight"
        if start == "flyable" and s.case != "C1":
            path, guess = flyable_path(prob), "flyable"
        elif start != "auto":
            pass
        elif s.case in ("C1", "C4") and prob.motion.spinning:
            # C4 follows any joint path: no C1 solve needed
            path, guess = corridor_path(prob), "corridor"
        elif prob.motion.spinning or (s.avoid_collisions and s.case in ("C3", "C4")):
            path, guess = flyable_path(prob), "flyable"
        prob.x0 = initial_guess(prob, path)
        prob.guess = guess if path is not None else "straight"  # C1 found no plan: straight
    if prob.free is not None and len(prob.x0) == prob.nx:
        prob.x0 = prob.x0[prob.free]  # the frozen joints' control points stay 0
    if s.avoid_collisions:
        prob.active_items = screen_items(prob, prob.x0)
    limits = prob.evaluate(prob.x0).limits
    assert limits is not None
    prob.limit_rows = screen_limits(prob, limits)
    prob.reset()
    return prob
