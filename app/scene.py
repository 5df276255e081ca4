"""The 3D scene of one browser tab: chaser (base, arm, wheels), target, paths and arrows.

Meshes are sent once; playback only moves poses (grouped in ``atomic()``). Link poses come
from the library's forward kinematics (``dmc.kinematics.link_poses``).
"""

from __future__ import annotations

import math
import threading

import numpy as np
import trimesh
import viser

from dmc import ChaserModel, Trajectory
from dmc.body_meshes import body_mesh
from dmc.geometry import primitive_trimesh
from dmc.kinematics import link_poses
from dmc.rotations import matrix_from_wxyz, wxyz_from_matrix
from dmc.target import DEFAULT_TARGET_BODY, TargetBody, target_pose

COLORS = {
    "base": (196, 164, 84),
    "link": (176, 186, 204),
    "end_effector": (255, 140, 40),
    "wheel": (40, 190, 200),
    "stripe": (250, 250, 250),
    "target": (205, 210, 220),
    "path": (255, 196, 0),
    "grasp_path": (150, 110, 255),  # where a spinning target's grasp point travels
    "ghost": (235, 90, 90),
    "v_des": (60, 200, 90),
    "v_got": (230, 60, 160),
    "C1": (31, 119, 180),
    "C2": (214, 39, 40),
    "C3": (44, 160, 44),
    "near": (255, 176, 0),  # inside the clearance margin
    "contact": (230, 30, 30),  # touching or through
}
V_SCALE = 100.0  # velocity arrows: 1 m/s drawn as 100 m


def _mesh(model: ChaserModel, b: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices, faces) of body b (``dmc.body_meshes``), or None if it has nothing to draw."""
    m = body_mesh(model, b)
    if m is None:
        return None
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.int32)


def target_mesh(body: TargetBody) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of the target drawn from its collision primitives (target frame)."""
    m = trimesh.util.concatenate([primitive_trimesh(p) for p in body.primitives])
    assert isinstance(m, trimesh.Trimesh)
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.int32)


def _interp(traj: Trajectory, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q (10,), base position (3,), base rotation (3, 3)) at time t by linear interpolation
    between samples (attitude: nearest sample; it is constant under DMC)."""
    t = float(np.clip(t, 0.0, traj.t[-1]))
    i = min(int(t / traj.dt), traj.n - 2)
    a = (t - traj.t[i]) / traj.dt
    q = np.concatenate(
        [
            traj.q_arm[i] * (1 - a) + traj.q_arm[i + 1] * a,
            traj.q_rw[i] * (1 - a) + traj.q_rw[i + 1] * a,
        ]
    )
    p = traj.base_pos[i] * (1 - a) + traj.base_pos[i + 1] * a
    j = i if a < 0.5 else i + 1
    return q, p, matrix_from_wxyz(traj.base_wxyz[j])


def _target_at(traj: Trajectory, t: float) -> tuple[tuple, tuple] | None:
    """(position, wxyz) of the target frame at time t from the plan's samples (linear and
    spherical-linear interpolation), or None when the plan has no target columns."""
    if traj.target_pos is None or traj.target_wxyz is None:
        return None
    t = float(np.clip(t, 0.0, traj.t[-1]))
    i = min(int(t / traj.dt), traj.n - 2)
    a = (t - traj.t[i]) / traj.dt
    p = traj.target_pos[i] * (1 - a) + traj.target_pos[i + 1] * a
    q0, q1 = traj.target_wxyz[i], traj.target_wxyz[i + 1]
    if float(q0 @ q1) < 0.0:
        q1 = -q1
    q = q0 * (1 - a) + q1 * a  # nlerp: the samples are at most a few degrees apart
    q = q / np.linalg.norm(q)
    return tuple(float(x) for x in p), tuple(float(x) for x in q)


class ChaserScene:
    """Scene nodes of one tab. All methods are safe to call from any thread."""

    def __init__(self, client: viser.ClientHandle, model: ChaserModel) -> None:
        self.client = client
        self.model = model
        # a frame (its poses and tints) is drawn by one thread at a time: the playback loop,
        # a scrub and a new plan's first frame (the result thread) each draw one, and the tint
        # cache (``_tint``) must stay what the links show: two frames interleaved could leave
        # it naming a colour the link no longer has, which later frames would not repaint
        self._frame_lock = threading.RLock()
        sc = client.scene
        sc.set_up_direction("+z")
        shapes = {b: _mesh(model, b) for b in range(model.nb)}
        self._bodies = [b for b, m in shapes.items() if m is not None]
        self._nodes: dict[int, viser.SceneNodeHandle] = {}
        self._ghost: dict[int, viser.SceneNodeHandle] = {}
        for b in self._bodies:
            name = model.body_names[b]
            v, f = shapes[b]  # type: ignore[misc]
            kind = "wheel" if name.startswith("rw") else name if name in COLORS else "link"
            opacity = 0.33 if name == "base" else None
            self._nodes[b] = sc.add_mesh_simple(
                f"/chaser/{name}",
                v,
                f,
                color=COLORS[kind],
                opacity=opacity,
                side="double" if name == "base" else "front",
            )
            if kind == "wheel":
                axis = model.axis[b]
                radial = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0, 0])
                sc.add_box(
                    f"/chaser/{name}/stripe",
                    COLORS["stripe"],
                    (0.06, 0.06, 0.06),
                    position=tuple(0.19 * radial / np.linalg.norm(radial)),
                )
            if name != "base" and not name.startswith("rw"):
                self._ghost[b] = sc.add_mesh_simple(
                    f"/ghost/{name}", v, f, color=COLORS["ghost"], opacity=0.5, visible=False
                )
        bv, bf = shapes[0]  # type: ignore[misc]
        self._ghost[0] = sc.add_mesh_simple(
            "/ghost/base", bv, bf, color=COLORS["ghost"], wireframe=True, visible=False
        )
        self.base_axes = sc.add_frame("/chaser/base/axes", axes_length=1.9, axes_radius=0.025)
        tv, tf = target_mesh(DEFAULT_TARGET_BODY)
        self.target = sc.add_mesh_simple("/target", tv, tf, color=COLORS["target"])
        self._target_body = DEFAULT_TARGET_BODY
        self._body_clearance: dict[str, np.ndarray] = {}
        self._margin = 0.05
        self._tint: dict[int, str] = {}
        self.target_label = sc.add_label("/target/label", "grasp point", position=(0, 0, 0.25))
        self.gizmo = sc.add_transform_controls(
            "/target_gizmo", scale=0.7, disable_rotations=True, depth_test=False
        )
        self.path: viser.SceneNodeHandle | None = None
        self.grasp_path: viser.SceneNodeHandle | None = None
        self.ghost_path: viser.SceneNodeHandle | None = None
        self.arrows: viser.SceneNodeHandle | None = None
        self.compare_paths: dict[str, viser.SceneNodeHandle] = {}
        self.v_label = sc.add_label("/arrows/label", "", font_screen_scale=0.8)
        self.ghost_label = sc.add_label("/ghost/label", "", position=(0, 0, 1.9), visible=False)
        self.traj: Trajectory | None = None
        self.ghost_traj: Trajectory | None = None
        self.show_ghost = False

    def remove(self) -> None:
        """Take every node of this scene out of the tab (before drawing another chaser)."""
        handles = [  # children (wheel stripes, base axes, the grasp label) go with these
            *self._nodes.values(), *self._ghost.values(), self.target, self.gizmo,
            self.v_label, self.ghost_label, self.path, self.ghost_path, self.grasp_path,
            self.arrows, *self.compare_paths.values(),
        ]  # fmt: skip
        with self.client.atomic():
            for h in handles:
                if h is not None:
                    h.remove()
        self.traj = None

    # -- scenario-level geometry ---------------------------------------------------------
    def set_target(self, target: np.ndarray, move_gizmo: bool = True) -> None:
        R, p = target_pose(np.asarray(target, dtype=float))
        with self.client.atomic():
            self.target.position = tuple(p)
            self.target.wxyz = tuple(wxyz_from_matrix(R))
            if move_gizmo:
                self.gizmo.position = tuple(target)

    def set_target_body(self, body: TargetBody) -> None:
        """Draw the target from the primitives the planner avoids (re-sent only on change)."""
        if body == self._target_body:
            return
        self._target_body = body
        tv, tf = target_mesh(body)
        pos, wxyz = self.target.position, self.target.wxyz
        self.target.remove()
        self.target = self.client.scene.add_mesh_simple(
            "/target", tv, tf, color=COLORS["target"], position=pos, wxyz=wxyz
        )

    def set_plan(
        self,
        traj: Trajectory,
        ghost: Trajectory | None,
        v_final: np.ndarray,
        body_clearance: dict[str, list[float]] | None = None,
        margin: float = 0.05,
        t: float = 0.0,
    ) -> None:
        """Show a new plan: its end-effector path, the velocity arrows, and its frame at t [s].

        Args:
            body_clearance: least distance [m] of each body at each sample; links are tinted
                amber inside ``margin`` [m] and red on contact during playback.
        """
        with self._frame_lock:  # a frame drawn meanwhile sees the old plan or the new one
            self.traj, self.ghost_traj = traj, ghost
            self._body_clearance = {k: np.asarray(v) for k, v in (body_clearance or {}).items()}
            self._margin = margin
            self._ghost_miss = (
                0.0 if ghost is None else float(np.linalg.norm(ghost.ee_pos[-1] - traj.ee_pos[-1]))
            )
        sc = self.client.scene
        pts = traj.ee_pos
        tip = pts[-1]
        v_des = V_SCALE * np.asarray(v_final)
        g = traj.grasp_pos
        moving = g is not None and bool(np.abs(g - g[-1]).max() > 1e-6)
        with self.client.atomic():
            if self.grasp_path is not None:
                self.grasp_path.remove()
                self.grasp_path = None
            if moving:  # a spinning target: where its grasp point travels until capture
                assert g is not None
                self.grasp_path = sc.add_line_segments(
                    "/paths/grasp",
                    np.stack([g[:-1], g[1:]], axis=1),
                    COLORS["grasp_path"],
                    thickness=3.0,
                    thickness_units="screen",
                )
            self.path = sc.add_line_segments(
                "/paths/plan",
                np.stack([pts[:-1], pts[1:]], axis=1),
                COLORS["path"],
                thickness=4.0,
                thickness_units="screen",
            )
            if ghost is not None:
                g = ghost.ee_pos
                self.ghost_path = sc.add_line_segments(
                    "/paths/ghost",
                    np.stack([g[:-1], g[1:]], axis=1),
                    COLORS["ghost"],
                    thickness=3.0,
                    thickness_units="screen",
                    visible=self.show_ghost,
                )
            self.arrows = sc.add_arrows(
                "/arrows/v",
                np.array([[tip, tip + v_des], [tip, tip + V_SCALE * traj.ee_vel[-1]]]),
                np.array([COLORS["v_des"], COLORS["v_got"]], dtype=np.uint8),
                shaft_radius=0.012,
                head_radius=0.035,
                head_length=0.08,
            )
            self.v_label.position = tuple(tip + v_des + [0, 0, 0.08])
            self.v_label.text = "v(t_f) ×100: green requested, pink planned"
        self.show_frame(t)

    def set_ghost_visible(self, on: bool) -> None:
        self.show_ghost = on
        with self.client.atomic():
            for h in self._ghost.values():
                h.visible = on
            self.ghost_label.visible = on
            if self.ghost_path is not None:
                self.ghost_path.visible = on
        if self.traj is not None:
            self.show_frame(self._t)

    def set_compare_paths(self, paths: dict[str, np.ndarray] | None) -> None:
        with self.client.atomic():
            for h in self.compare_paths.values():
                h.remove()
            self.compare_paths = {}
            for case, pts in (paths or {}).items():
                self.compare_paths[case] = self.client.scene.add_line_segments(
                    f"/paths/compare_{case}",
                    np.stack([pts[:-1], pts[1:]], axis=1),
                    COLORS[case],
                    thickness=0.015,
                )

    def set_clean(self, clean: bool) -> None:
        """Presentation mode: hide the editing aids."""
        with self.client.atomic():
            self.gizmo.visible = not clean
            self.v_label.visible = not clean
            self.target_label.visible = not clean

    # -- playback ------------------------------------------------------------------------
    _t = 0.0
    _ghost_miss = 0.0

    def show_start(self, q_arm, q_rw=(0.0, 0.0, 0.0)) -> None:
        """Put the chaser at rest in a start configuration, arm angles q_arm (7,) and wheel
        angles q_rw (3,) [rad], its base at the inertial frame's origin (the frame is the
        base's at t_0): what the scene shows before any plan."""
        with self._frame_lock:
            poses = link_poses(self.model, np.concatenate([q_arm, q_rw]))
            wxyz = wxyz_from_matrix(poses.R)
            with self.client.atomic():
                _place(self._nodes, poses.p, wxyz)

    def show_frame(self, t: float) -> None:
        """Move every body to its planned pose at time t [s] (and the ghost if shown)."""
        with self._frame_lock:
            if self.traj is None:
                return
            self._t = t
            q, p, R = _interp(self.traj, t)
            poses = link_poses(self.model, q, R, p)
            ghost = None
            if self.show_ghost and self.ghost_traj is not None:
                gq, gp, gR = _interp(self.ghost_traj, t)
                ghost = link_poses(self.model, gq, gR, gp)
            wxyz = wxyz_from_matrix(poses.R)
            k = round(float(np.clip(t, 0.0, self.traj.t[-1])) / self.traj.dt)
            target = _target_at(self.traj, t)
            with self.client.atomic():
                if target is not None:  # the target turns during playback (a spinning one)
                    self.target.position, self.target.wxyz = target
                _place(self._nodes, poses.p, wxyz)
                for b, h in self._nodes.items():
                    self._set_tint(b, h, k)
                if ghost is not None:
                    gw = wxyz_from_matrix(ghost.R)
                    _place(self._ghost, ghost.p, gw)
                    angle = math.degrees(2 * math.acos(min(1.0, abs(float(gw[0][0])))))
                    self.ghost_label.text = (
                        f"without wheels: base turned {angle:.2f}°, grasp missed by "
                        f"{self._ghost_miss * 100:.1f} cm"
                    )

    def tint(self, name: str, k: int) -> str:
        """ "contact", "near" or "" for body ``name`` at sample k (the playback's tint)."""
        d = self._body_clearance.get(name)
        if d is None or not len(d):
            return ""
        v = float(d[min(k, len(d) - 1)])
        return "contact" if v <= 0.0 else "near" if v < self._margin - 5e-4 else ""

    def _set_tint(self, b: int, h: viser.SceneNodeHandle, k: int) -> None:
        name = self.model.body_names[b]
        tint = self.tint(name, k)
        if self._tint.get(b, "") == tint:
            return
        self._tint[b] = tint
        kind = "wheel" if name.startswith("rw") else name if name in COLORS else "link"
        h.color = COLORS[tint] if tint else COLORS[kind]  # type: ignore[attr-defined]

    def body_position(self, name: str) -> np.ndarray:
        """Current world position of a body's scene node (for tests)."""
        return np.asarray(self._nodes[self.model.body(name)].position)


def _place(handles: dict, p, wxyz) -> None:
    """Put each body's scene node at its pose: positions p (n_bodies, 3) [m] and orientations
    wxyz (n_bodies, 4), indexed by the handles' body indices."""
    for b, h in handles.items():
        h.position = tuple(p[b])
        h.wxyz = tuple(wxyz[b])
