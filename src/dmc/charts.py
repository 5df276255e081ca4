"""Plotly figures of planned trajectories (the paper's figs. 3-18 and the DMC picture).

Pure functions: (model, {label: trajectory}, scenario) -> ``plotly.graph_objects.Figure``.
The dashboard shows one plan, the report overlays C1, C2 and C3; both call these.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from dmc.capture import target_motion
from dmc.collision import clearance_by, collision_model, trajectory_distances
from dmc.metrics import base_attitude_deviation
from dmc.model import ChaserModel
from dmc.momentum import dmc_kinematics
from dmc.planner.scenario import Scenario
from dmc.rollout import without_wheels
from dmc.rotations import matrix_from_wxyz, rotation_angle
from dmc.trajectory import Trajectory

COLORS = {"C1": "#1f77b4", "C2": "#d62728", "C3": "#2ca02c", "C4": "#9467bd"}
_AXES = ("x", "y", "z")
Plans = Mapping[str, Trajectory]


def _color(label: str, i: int) -> str:
    return COLORS.get(label, ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"][i % 5])


def _layout(fig: go.Figure, title: str, height: int) -> go.Figure:
    fig.update_layout(
        title={"text": title, "x": 0.01, "font": {"size": 14}},
        height=height,
        margin={"l": 55, "r": 15, "t": 45, "b": 35},
        legend={"orientation": "h", "y": 1.02, "x": 1, "xanchor": "right", "yanchor": "bottom"},
        template="plotly_white",
    )
    return fig


_LINE_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#17becf")
_DASHES = ("solid", "dash", "dot", "dashdot")


def _per_axis(
    plans: Plans,
    title: str,
    values: Callable[[Trajectory], np.ndarray],
    unit: str,
    targets=None,
    band=None,
    names=_AXES,
    height=520,
    overlay: bool = False,
) -> go.Figure:
    """One subplot per column of ``values(trajectory)`` (N, len(names)), plans overlaid; with
    ``overlay`` every column on the same axes (one colour per column, one dash per plan):
    the layout for a slide or a projector."""
    if overlay:
        return _overlaid(plans, title, values, unit, targets, band, names)
    n = len(names)
    fig = make_subplots(
        rows=n, cols=1, shared_xaxes=True, vertical_spacing=0.04 if n <= 3 else 0.015
    )
    for i, (label, tr) in enumerate(plans.items()):
        data = values(tr)
        for k in range(n):
            fig.add_trace(
                go.Scatter(
                    x=tr.t,
                    y=data[:, k],
                    name=label,
                    legendgroup=label,
                    showlegend=k == 0,
                    line={"color": _color(label, i), "width": 2},
                ),
                row=k + 1,
                col=1,
            )
    for k in range(n):
        if targets is not None:
            t_f = max(tr.t[-1] for tr in plans.values())
            fig.add_trace(
                go.Scatter(
                    x=[t_f],
                    y=[targets[k]],
                    mode="markers",
                    name="required at t_f",
                    legendgroup="target",
                    showlegend=k == 0,
                    marker={"symbol": "x", "size": 11, "color": "black"},
                ),
                row=k + 1,
                col=1,
            )
        if band is not None:
            for sgn in (-1, 1):
                fig.add_hline(
                    y=sgn * band, line={"dash": "dash", "color": "#888"}, row=k + 1, col=1
                )
        fig.update_yaxes(title_text=f"{names[k]} [{unit}]", row=k + 1, col=1)
    fig.update_xaxes(title_text="t [s]", row=n, col=1)
    return _layout(fig, title, height)


def _overlaid(plans: Plans, title, values, unit, targets, band, names) -> go.Figure:
    fig = go.Figure()
    several = len(plans) > 1
    for i, (label, tr) in enumerate(plans.items()):
        data = values(tr)
        for k, name in enumerate(names):
            fig.add_trace(
                go.Scatter(
                    x=tr.t,
                    y=data[:, k],
                    name=f"{label} {name}" if several else name,
                    line={"color": _LINE_COLORS[k % 7], "width": 3, "dash": _DASHES[i % 4]},
                )
            )
    if targets is not None:
        t_f = max(tr.t[-1] for tr in plans.values())
        fig.add_trace(
            go.Scatter(
                x=[t_f] * len(names),
                y=list(targets),
                mode="markers",
                name="required at t_f",
                marker={"symbol": "x", "size": 13, "color": "black"},
            )
        )
    if band is not None:
        for sgn in (-1, 1):
            fig.add_hline(y=sgn * band, line={"dash": "dash", "color": "#888"})
    fig.update_yaxes(title_text=unit)
    fig.update_xaxes(title_text="t [s]")
    return _layout(fig, title, 420)


def end_effector_position(plans: Plans, scenario: Scenario, overlay: bool = False) -> go.Figure:
    """Figs. 3-5: r_h(t) per axis, with the target marked at t_f (``overlay``: one axes)."""
    return _per_axis(
        plans,
        "End-effector position r_h (figs. 3-5)",
        lambda tr: tr.ee_pos,
        "m",
        targets=scenario.target,
        overlay=overlay,
    )


def end_effector_velocity(plans: Plans, scenario: Scenario, overlay: bool = False) -> go.Figure:
    """Figs. 6-8: v_h(t) per axis, with the required final velocity marked (a spinning
    target's grasp-point velocity plus v_final; ``overlay``: one axes)."""
    return _per_axis(
        plans,
        "End-effector velocity v_h (figs. 6-8)",
        lambda tr: tr.ee_vel,
        "m/s",
        targets=target_motion(scenario).capture_velocity(scenario.v_final),
        overlay=overlay,
    )


def wheel_torques(plans: Plans, scenario: Scenario, overlay: bool = False) -> go.Figure:
    """Figs. 9-11: τ_r(t) of eq. (10) per wheel, with the ±τ_max band (``overlay``: one
    axes)."""
    return _per_axis(
        plans,
        "Reaction-wheel torques τ_r (figs. 9-11)",
        lambda tr: tr.tau_rw,
        "N m",
        band=scenario.tau_max,
        names=("wheel x", "wheel y", "wheel z"),
        overlay=overlay,
    )


def joint_rates(plans: Plans, overlay: bool = False) -> go.Figure:
    """Figs. 12-18: φ̇_m1 ... φ̇_m7 [deg/s] (``overlay``: one axes)."""
    return _per_axis(
        plans,
        "Arm joint rates φ̇_m (figs. 12-18)",
        lambda tr: np.degrees(tr.dq_arm),
        "deg/s",
        names=tuple(f"φ̇{k}" for k in range(1, 8)),
        height=900,
        overlay=overlay,
    )


def base_attitude(model: ChaserModel, plans: Plans, ghosts: Plans | None = None) -> go.Figure:
    """Base attitude deviation with DMC (≈ 0) and for the same arm path with idle wheels.

    Args:
        ghosts: the plans' :func:`dmc.rollout.without_wheels` trajectories, if already
            computed (by label); computed here otherwise.
    """
    fig = go.Figure()
    for i, (label, tr) in enumerate(plans.items()):
        c = _color(label, i)
        dev = base_attitude_deviation(model, tr)
        fig.add_trace(
            go.Scatter(
                x=tr.t, y=np.degrees(dev), name=f"{label} with DMC", line={"color": c, "width": 2}
            )
        )
        ghost = ghosts[label] if ghosts and label in ghosts else without_wheels(model, tr)
        ang = rotation_angle(matrix_from_wxyz(ghost.base_wxyz))
        fig.add_trace(
            go.Scatter(
                x=tr.t,
                y=np.degrees(ang),
                name=f"{label} wheels idle",
                line={"color": c, "width": 2, "dash": "dot"},
            )
        )
    fig.update_xaxes(title_text="t [s]")
    fig.update_yaxes(title_text="base rotation [deg]")
    return _layout(fig, "Base attitude deviation: DMC vs. the same arm path without wheels", 340)


def momentum_split(model: ChaserModel, plans: Plans) -> go.Figure:
    """Angular momentum held by the arm (H̃_bm φ̇_m) and by the wheels (H̃_br φ̇_r): under DMC
    they are equal and opposite, so the base holds none."""
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.04)
    for i, (label, tr) in enumerate(plans.items()):
        K = dmc_kinematics(model, tr.q_arm)
        L_arm = np.einsum("nij,nj->ni", K.Ht_bm, tr.dq_arm)
        L_rw = np.einsum("nij,nj->ni", K.Ht_br, tr.dq_rw)
        c = _color(label, i)
        for k in range(3):
            fig.add_trace(
                go.Scatter(
                    x=tr.t,
                    y=L_arm[:, k],
                    name=f"{label} arm",
                    legendgroup=f"{label}a",
                    showlegend=k == 0,
                    line={"color": c, "width": 2},
                ),
                row=k + 1,
                col=1,
            )
            fig.add_trace(
                go.Scatter(
                    x=tr.t,
                    y=L_rw[:, k],
                    name=f"{label} wheels",
                    legendgroup=f"{label}w",
                    showlegend=k == 0,
                    line={"color": c, "width": 2, "dash": "dash"},
                ),
                row=k + 1,
                col=1,
            )
            fig.update_yaxes(title_text=f"L{_AXES[k]} [N m s]", row=k + 1, col=1)
    fig.update_xaxes(title_text="t [s]", row=3, col=1)
    return _layout(fig, "Angular momentum: arm vs. wheels (the DMC balance)", 480)


GROUP_NAMES = {
    "base": "arm vs. chaser body",
    "self": "arm vs. arm",
    "target": "arm vs. target",
}


def clearance(model: ChaserModel, plans: Plans, scenario: Scenario) -> go.Figure:
    """Least distance between bodies that may not touch, over time, per group of pairs, with
    the clearance kept (dashed) and contact (0)."""
    fig = go.Figure()
    dashes = {"base": "solid", "self": "dot", "target": "dash"}
    for i, (label, tr) in enumerate(plans.items()):
        cm = collision_model(model, scenario.target_body)
        groups = clearance_by(cm, trajectory_distances(model, scenario, tr.q_arm))
        for g, d in groups.items():
            fig.add_trace(
                go.Scatter(
                    x=tr.t,
                    y=d,
                    name=f"{label} {GROUP_NAMES[g]}" if len(plans) > 1 else GROUP_NAMES[g],
                    line={"color": _color(label, i), "width": 2, "dash": dashes[g]},
                )
            )
    t_f = max(tr.t[-1] for tr in plans.values())
    if scenario.avoid_collisions:
        fig.add_trace(
            go.Scatter(
                x=[0, t_f],
                y=[scenario.clearance] * 2,
                name=f"clearance {scenario.clearance:g} m",
                mode="lines",
                line={"color": "#ff7f0e", "width": 1.5, "dash": "dash"},
            )
        )
    fig.add_hline(y=0.0, line={"color": "#b22222", "width": 1})
    fig.update_xaxes(title_text="t [s]")
    fig.update_yaxes(title_text="least distance [m]")
    return _layout(fig, "Clearance: least distance between bodies that may not touch", 360)


def capture(plans: Plans, scenario: Scenario, overlay: bool = False) -> go.Figure:
    """Gripper and handle over time: their distance |r_h - r_grasp| [m] and relative speed
    |v_h - v_grasp| [m/s] (the grasp point turns with a spinning target; ``dmc.capture``);
    ``overlay``: the distance only, on one axes."""
    motion = target_motion(scenario)
    rows = 1 if overlay else 2
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.08)
    for i, (label, tr) in enumerate(plans.items()):
        g_pos, g_vel = (
            (tr.grasp_pos, tr.grasp_vel)
            if tr.grasp_pos is not None and tr.grasp_vel is not None
            else motion.grasp(tr.t)
        )
        name = f"{label} " if len(plans) > 1 else ""
        color = _color(label, i)
        fig.add_trace(
            go.Scatter(
                x=tr.t,
                y=np.linalg.norm(tr.ee_pos - g_pos, axis=1),
                name=f"{name}distance gripper-handle",
                line={"color": color, "width": 2},
            ),
            row=1,
            col=1,
        )
        if not overlay:
            fig.add_trace(
                go.Scatter(
                    x=tr.t,
                    y=np.linalg.norm(tr.ee_vel - g_vel, axis=1),
                    name=f"{name}relative speed",
                    line={"color": color, "width": 2, "dash": "dot"},
                ),
                row=2,
                col=1,
            )
    fig.update_yaxes(title_text="distance [m]", row=1, col=1)
    if not overlay:
        fig.update_yaxes(title_text="rel. speed [m/s]", row=2, col=1)
    fig.update_xaxes(title_text="t [s]", row=rows, col=1)
    spin = np.degrees(np.linalg.norm(motion.spin))
    what = f"target spinning at {spin:.3g} deg/s" if spin > 0 else "target still"
    return _layout(fig, f"Capture: gripper and handle ({what})", 420)


def all_figures(
    model: ChaserModel, plans: Plans, scenario: Scenario, ghosts: Plans | None = None
) -> dict[str, go.Figure]:
    """Every figure, keyed by a short name (``ghosts``: see :func:`base_attitude`)."""
    return {
        "position": end_effector_position(plans, scenario),
        "velocity": end_effector_velocity(plans, scenario),
        "torque": wheel_torques(plans, scenario),
        "joint_rates": joint_rates(plans),
        "attitude": base_attitude(model, plans, ghosts),
        "momentum": momentum_split(model, plans),
        "clearance": clearance(model, plans, scenario),
        "capture": capture(plans, scenario),
    }
