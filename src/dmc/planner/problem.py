"""The planning problem of eqs. (5)-(9), built (inspectable) before it is solved.

Decision variables are the control points of smooth rate profiles (``dmc.planner.profiles``):

* C1: arm joint rates φ̇_m(t) (7 profiles); φ_m(t) is their exact integral, wheels follow
  eq. (4). Under DMC the end effector is a function of φ_m alone, so nothing is integrated.
* C2 / C3: wheel rates φ̇_r(t) (3 profiles); the arm follows eq. (3) with the pseudoinverse
  (C2) or the QR basic solution (C3), integrated by RK4.
* C4: C2 plus the null-space rates ζ̇(t) (7 more profiles) of section 4.2.2.

Constraints: end-effector position (5) and velocity (6) at t_f as equalities; joint limits (7)
and wheel torques (8, computed by eq. 10 on the output samples) as inequalities. Objective: the
path length (9), Υ = ∫ |v_h| dt, with |v| smoothed as sqrt(|v|² + ε²) (ε = 1e-5 m/s) so that it
is differentiable where the arm is at rest.

Gradients are exact to machine precision: every output is an analytic function of the decision
variables, evaluated once with complex arguments x + i h e_k (complex step, h = 1e-30) for all k
at once; the compiled kernels accept complex numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dmc import _kernels
from dmc.dmc_maps import arm_rates_from_wheels, qr_pivots, wheel_rates_from_arm
from dmc.model import ChaserModel
from dmc.momentum import dmc_kinematics, kernel_constants
from dmc.planner.guess import check_reachable, smooth_step
from dmc.planner.profiles import RateBasis
from dmc.planner.scenario import Scenario, check_scenario
from dmc.rollout import dmc_trajectory
from dmc.trajectory import Trajectory

Array = NDArray
H_CS = 1e-30  # complex-step size
EPS_SPEED = 1e-5  # [m/s] smoothing of |v| in the path length
VEL_SCALE = 100.0  # eq. (6) residual is written in cm/s so SLSQP weighs it like mm
JOINT_MARGIN = 1e-4  # [rad] planned angles keep this far inside the limits
SCALE = {"arm": 0.01, "wheel": 10.0, "zeta": 0.01}  # typical rates [rad/s] of each profile
MAX_OPT_STEPS = 50  # RK4 steps the optimizer integrates eq. (3) with (C2-C4)


class Evaluation(NamedTuple):
    """Objective and constraints at one x (and their Jacobians when asked).

    Attributes:
        objective: Υ_ε [m].
        eq: (6,) eq. (5) residual [m] and eq. (6) residual [cm/s]; must be 0.
        ineq: (m,) torque (8) and joint-limit (7) margins; must be >= 0.
        d_objective, d_eq, d_ineq: gradients w.r.t. x ((nx,), (6, nx), (m, nx)) or None.
    """

    objective: float
    eq: Array
    ineq: Array
    d_objective: Array | None = None
    d_eq: Array | None = None
    d_ineq: Array | None = None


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
        q_reach: (7,) [rad] the inverse-kinematics configuration the guess heads to.
        r_g0: (3,) [m] the chaser's centre of mass, which DMC keeps fixed.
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
    _memo: dict = field(default_factory=dict, repr=False)  # last evaluations, by x
    _basis_memo: dict = field(default_factory=dict, repr=False)  # basis matrices, by grid

    def _basis_at(self, t: Array) -> tuple[Array, Array]:
        """(B(t), A(t)) of the rate basis at times t, computed once per grid."""
        key = t.tobytes()
        if key not in self._basis_memo:
            self._basis_memo[key] = (self.basis.values(t), self.basis.integrals(t))
        return self._basis_memo[key]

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
        return sum(w for _, w in self.profiles) * (self.basis.n_knots - 1)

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
        """Control points of one x, each (M, width)."""
        return [C[0] for C in self.control_points(np.asarray(x, dtype=float)[None, :])]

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
        x = np.asarray(x, dtype=float)
        key = (x.tobytes(), jacobian)
        if key in self._memo:
            return self._memo[key]
        if jacobian and self.case == "C1":
            ev = self._c1_with_jacobian(x)
        elif jacobian:
            X = x[None, :] + 1j * H_CS * np.eye(len(x))
            obj, eq, ineq = self._outputs(X)
            ev = Evaluation(
                float(obj[0].real),
                eq[0].real,
                ineq[0].real,
                obj.imag / H_CS,
                eq.imag.T / H_CS,
                ineq.imag.T / H_CS,
            )
        else:
            obj, eq, ineq = self._outputs(x[None, :])
            ev = Evaluation(float(obj[0]), eq[0], ineq[0])
        if len(self._memo) > 8:
            self._memo.clear()
        self._memo[key] = ev
        return ev

    def _outputs(self, X: Array) -> tuple[Array, Array, Array]:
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
        else:
            blocks = self.control_points(X)
            q = self._rollout(blocks, t)
            K = dmc_kinematics(model, q)
            _, dq = self._wheel_case_rates(K, self._basis_at(t)[0], blocks)
            u_out = np.einsum("nm,bmj->bnj", self._basis_at(self.t)[0], blocks[0])
            tau = model.wheel_spin_inertia * np.diff(u_out, axis=1) / s.dt
        v = np.einsum("bnij,bnj->bni", K.J_star, dq)
        speed = np.sqrt(np.sum(v * v, axis=-1) + EPS_SPEED**2)
        obj = np.trapezoid(speed, t, axis=-1)
        p_f = K.ee_position(self.r_g0)[:, -1]
        eq = np.concatenate(
            [p_f - np.asarray(s.target), (v[:, -1] - np.asarray(s.v_final)) * VEL_SCALE], axis=-1
        )
        B = X.shape[0]
        tau_n = tau.reshape(B, -1) / s.tau_max
        lo = model.q_lower[model.arm] + JOINT_MARGIN
        hi = model.q_upper[model.arm] - JOINT_MARGIN
        ineq = np.concatenate(
            [1.0 - tau_n, 1.0 + tau_n, (q - lo).reshape(B, -1), (hi - q).reshape(B, -1)], axis=-1
        )
        return obj, eq, ineq

    def _c1_with_jacobian(self, x: Array) -> Evaluation:
        """C1 exploits that every output at sample i depends on (φ_m(t_i), φ̇_m(t_i)) only:
        complex steps in the 7 angles per sample (7 N configurations instead of nx N), the
        linear dependence on the rates exactly, then the chain rule through the spline."""
        s, model = self.scenario, self.model
        (C,) = self.control_points(x[None, :])
        C = C[0]
        B_t, A_t = self._basis_at(self.t)
        dq = B_t @ C
        q = np.asarray(s.q0_arm) + A_t @ C
        Q = q[None] + 1j * H_CS * np.eye(7)[:, None, :]  # (7, N, 7)
        K = dmc_kinematics(model, Q)
        u_c = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq)  # (7, N, 3)
        v_c = np.einsum("knij,nj->kni", K.J_star, dq)
        u, v = u_c[0].real, v_c[0].real
        Du_q = np.moveaxis(u_c.imag / H_CS, 0, -1)  # (N, 3, 7)
        Dv_q = np.moveaxis(v_c.imag / H_CS, 0, -1)
        Ht_bm, J_star = K.Ht_bm[0].real, K.J_star[0].real
        Du_dq = -np.einsum("ij,njk->nik", np.linalg.inv(K.Ht_br[0, 0].real), Ht_bm)
        Dv_dq = J_star
        scale = SCALE["arm"]
        A1, B1 = A_t[:, 1:], B_t[:, 1:]

        def chain(Dq: Array, Ddq: Array) -> Array:  # (N, a, 7) -> (N, a, nx)
            J = np.einsum("iaj,im->iamj", Dq, A1) + np.einsum("iaj,im->iamj", Ddq, B1)
            return J.reshape(J.shape[0], J.shape[1], -1) * scale

        Ju, Jv = chain(Du_q, Du_dq), chain(Dv_q, Dv_dq)
        speed = np.sqrt(np.sum(v * v, axis=-1) + EPS_SPEED**2)
        w = np.full(len(self.t), s.dt)
        w[0] = w[-1] = s.dt / 2
        obj = float(np.sum(w * speed))
        d_obj = np.einsum("n,ni,nik->k", w / speed, v, Jv)
        pf_c = K.ee_position(self.r_g0)[:, -1]  # (7, 3)
        p_f = pf_c[0].real
        Dp = (pf_c.imag / H_CS).T  # (3, 7)
        Jp = np.einsum("aj,m->amj", Dp, A1[-1]).reshape(3, -1) * scale
        eq = np.concatenate(
            [p_f - np.asarray(s.target), (v[-1] - np.asarray(s.v_final)) * VEL_SCALE]
        )
        d_eq = np.vstack([Jp, Jv[-1] * VEL_SCALE])
        Isp = model.wheel_spin_inertia
        tau = Isp * np.diff(u, axis=0) / s.dt / s.tau_max
        Jtau = (Isp[None, :, None] * (Ju[1:] - Ju[:-1]) / s.dt / s.tau_max).reshape(-1, self.nx)
        lo = model.q_lower[model.arm] + JOINT_MARGIN
        hi = model.q_upper[model.arm] - JOINT_MARGIN
        Jq = (np.einsum("im,jk->ijmk", A1, np.eye(7)) * scale).reshape(-1, self.nx)
        ineq = np.concatenate(
            [1 - tau.ravel(), 1 + tau.ravel(), (q - lo).ravel(), (hi - q).ravel()]
        )
        d_ineq = np.vstack([-Jtau, Jtau, Jq, -Jq])
        return Evaluation(obj, eq, ineq, d_obj, d_eq, d_ineq)

    def _rollout(self, blocks: list[Array], t: Array) -> Array:
        """Arm angles (B, len(t), 7) from eq. (3) by RK4 on grid t, for B copies of the profiles."""
        stage_t = _stage_times(t)
        Bst = self._basis_at(stage_t)[0]
        U = np.ascontiguousarray(np.einsum("nm,bmj->bnj", Bst, blocks[0]))
        if self.case == "C4":
            Z = np.ascontiguousarray(np.einsum("nm,bmj->bnj", Bst, blocks[1]))
        else:
            Z = np.zeros((U.shape[0], 0, 0), dtype=U.dtype)
        mode = 1 if self.case == "C3" else 0
        piv = np.asarray(self.pivots if self.pivots is not None else (0, 1, 2), dtype=np.int64)
        q0 = np.asarray(self.scenario.q0_arm, dtype=U.dtype)
        return _kernels.rollout_wheels(
            q0, U, Z, np.diff(t), mode, piv, *kernel_constants(self.model)
        )

    # -- decoding ------------------------------------------------------------------------
    def trajectory(self, x: Array) -> Trajectory:
        """The state trajectory of x on the output samples (section 4.1's rollout)."""
        s, model = self.scenario, self.model
        blocks = self._blocks(x)
        B_t, A_t = self._basis_at(self.t)
        q0_rw = np.asarray(s.q0_rw, dtype=float)
        if self.case == "C1":
            dq = B_t @ blocks[0]
            q = np.asarray(s.q0_arm) + A_t @ blocks[0]
            K = dmc_kinematics(model, q)
            u = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq)
            q_rw = q0_rw + _cumtrapz(u, self.t)
            return dmc_trajectory(model, self.t, q, dq, q_rw, u)
        # the compiled RK4 of eq. (3) on the output grid (same steps as
        # dmc.rollout.rollout_wheel_rates, which the tests compare it with)
        q = self._rollout([C[None] for C in blocks], self.t)[0]
        u, dq = self._wheel_case_rates(dmc_kinematics(model, q), B_t, blocks)
        q_rw = q0_rw + A_t @ blocks[0]  # exact integral of the wheel-rate spline
        return dmc_trajectory(model, self.t, q, dq, q_rw, u)

    def rate_functions(self, x: Array) -> list:
        """The rate profiles of x as functions of time [s] -> (width,) [rad/s]."""
        return [_profile_fn(self.basis, C) for C in self._blocks(x)]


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
    model: ChaserModel, scenario: Scenario, warm_start: Array | None = None
) -> Problem:
    """Validate the scenario, check the target is reachable, and set up the problem.

    Args:
        warm_start: a previous solution's x for the same case and number of knots (else the
            common initial guess is used).
    Raises:
        InputError: a field of the scenario is invalid.
        InfeasiblePlanError: the target is out of reach (constraint "reach").
    """
    s = check_scenario(scenario, model)
    basis = RateBasis.make(s.t_f, s.n_knots)
    t = np.linspace(0.0, s.t_f, s.n_samples)
    q0 = np.asarray(s.q0_arm, dtype=float)
    pivots = None
    joints: tuple[int, ...] = tuple(range(7))
    if s.case == "C3":
        pivots = qr_pivots(dmc_kinematics(model, q0).Ht_bm)
        joints = pivots
    reach = check_reachable(model, q0, np.asarray(s.target), joints)
    if s.case == "C1":
        t_opt = t
    else:
        steps = min(s.n_samples - 1, MAX_OPT_STEPS)
        t_opt = np.linspace(0.0, s.t_f, steps + 1)
    r_g0 = dmc_kinematics(model, q0).r_g_rel
    prob = Problem(model, s, s.case, basis, t, t_opt, pivots, np.zeros(0), reach.q_arm, r_g0)
    if warm_start is not None and len(warm_start) == prob.nx and np.all(np.isfinite(warm_start)):
        prob.x0 = np.asarray(warm_start, dtype=float).copy()
    else:
        prob.x0 = _initial_guess(prob)
    return prob


def _initial_guess(prob: Problem) -> Array:
    """The smooth rest-to-rest joint path from φ_m(t_0) to the IK configuration, expressed in
    the case's variables: arm rates (C1), the wheel rates eq. (4) gives for it (C2, C3), and
    those plus ζ̇ = the path's own rates (C4, which then reproduces the path exactly)."""
    s = prob.scenario
    t = prob.t
    step, ds = smooth_step(t / s.t_f)
    delta = prob.q_reach - np.asarray(s.q0_arm)
    dq = np.outer(ds / s.t_f, delta)
    if prob.case == "C1":
        return prob.pack([prob.basis.fit(t, dq)])
    q = np.asarray(s.q0_arm) + np.outer(step, delta)
    K = dmc_kinematics(prob.model, q)
    u = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq)
    blocks = [prob.basis.fit(t, u)]
    if prob.case == "C4":
        blocks.append(prob.basis.fit(t, dq))
    return prob.pack(blocks)
