"""A plan that plays from one file: ``dmc replay PLAN.csv --out REPLAY.html``.

The file is self-contained (plotly.js, the meshes and the poses are inside; no server, no
network): the chaser's base, arm links and wheels, the target, the end-effector path, a play
button and a time slider, and the wheel-torque and joint-rate charts (``dmc.charts``, one
axes each) with a cursor that follows the slider.

Poses are computed here, once, by the library's forward kinematics from the CSV's columns
(base pose, arm and wheel angles) and stored per body and sample in a JSON block of the page
(``<script type="application/json" id="dmc-replay-data">``): the page only moves each body's
mesh (in its body frame) to the stored pose, p + R v. Meshes over ``MAX_FACES`` faces are
decimated (quadric decimation, trimesh + fast-simplification); bodies without a mesh are drawn
from their collision primitives.

Data layout (``replay_data``): ``t`` (N,) [s]; ``bodies``: name, colour, ``vertices`` (V, 3)
[m] body frame, ``faces`` (F, 3), ``R`` (N, 9) row-major rotation body -> inertial, ``p``
(N, 3) [m]; ``target`` likewise (its frame); ``ee_path`` (N, 3) [m]; ``charts``: plotly
figures with the cursor shape index.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go
import plotly.offline
import trimesh

from dmc.body_meshes import body_mesh
from dmc.charts import joint_rates, wheel_torques
from dmc.errors import InputError, TrajectoryFileError
from dmc.export import other_robot, scenario_from_sidecar
from dmc.files import atomic_write
from dmc.geometry import primitive_trimesh
from dmc.kinematics import link_poses
from dmc.model import ChaserModel
from dmc.planner.scenario import Scenario, check_scenario
from dmc.rotations import matrix_from_wxyz
from dmc.target import target_pose
from dmc.trajectory import Trajectory, read_trajectory, sidecar_path

MAX_FACES = 400  # per body mesh in the file
COLORS = {
    "base": "#c4a454",
    "link": "#b0bacc",
    "end_effector": "#ff8c28",
    "wheel": "#28bec8",
    "stripe": "#fafafa",
    "target": "#cdd2dc",
    "path": "#ffc400",
}
_DIGITS = 5  # [m], rotation entries: 10 µm in the file


def _concat(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    m = trimesh.util.concatenate(parts)
    assert isinstance(m, trimesh.Trimesh)
    return m


def _body_mesh(model: ChaserModel, b: int) -> trimesh.Trimesh | None:
    """The body's shape in its frame (``dmc.body_meshes``: its mesh, its collision primitives
    or a generated shape), decimated to at most MAX_FACES faces."""
    m = body_mesh(model, b)
    if m is not None and len(m.faces) > MAX_FACES:
        m = m.simplify_quadric_decimation(face_count=MAX_FACES)
    return m


def _wheel_stripe(model: ChaserModel, b: int) -> trimesh.Trimesh:
    axis = model.axis[b]
    radial = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    box = trimesh.creation.box((0.06, 0.06, 0.06))
    box.apply_translation(0.19 * radial / np.linalg.norm(radial))
    return box


def _r(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=float), _DIGITS).tolist()


def _mesh_entry(name: str, color: str, m: trimesh.Trimesh, R: np.ndarray, p: np.ndarray) -> dict:
    return {
        "name": name,
        "color": color,
        "vertices": _r(m.vertices),
        "faces": np.asarray(m.faces, dtype=int).tolist(),
        "R": _r(R.reshape(len(R), 9)),
        "p": _r(p),
    }


def _target_frames(traj: Trajectory, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 3), (N, 3): the target frame per sample (CSV columns; for files written before
    those columns existed, the scenario's fixed target pose)."""
    if traj.target_pos is not None and np.all(np.isfinite(traj.target_pos)):
        assert traj.target_wxyz is not None
        return matrix_from_wxyz(traj.target_wxyz), traj.target_pos
    R, p = target_pose(np.asarray(scenario.target, dtype=float))
    return np.broadcast_to(R, (traj.n, 3, 3)), np.broadcast_to(p, (traj.n, 3))


def _with_cursor(fig: go.Figure) -> dict[str, Any]:
    """A library chart (one axes, readable on a slide) as plotly JSON, with a vertical time
    cursor as its last shape."""
    fig.add_shape(
        type="line", xref="x", yref="paper", x0=0, x1=0, y0=0, y1=1,
        line={"color": "#222", "width": 2, "dash": "dot"},
    )  # fmt: skip
    # the legend under the axes, not beside the title: on a 1024 px projector the two
    # share one line and overlap
    fig.update_layout(
        height=None, autosize=True, font={"size": 16}, title={"font": {"size": 20}},
        legend={"orientation": "h", "x": 0, "xanchor": "left", "y": -0.27, "yanchor": "top"},
        margin={"l": 60, "r": 15, "t": 40, "b": 50},
    )  # fmt: skip
    spec = json.loads(fig.to_json())
    return {"figure": spec, "cursor": len(spec["layout"]["shapes"]) - 1}


def replay_data(model: ChaserModel, traj: Trajectory, scenario: Scenario) -> dict[str, Any]:
    """Everything the page draws (see the module docstring for the layout)."""
    q = np.hstack([traj.q_arm, traj.q_rw])
    poses = link_poses(model, q, matrix_from_wxyz(traj.base_wxyz), traj.base_pos)
    bodies = []
    for b in range(model.nb):
        m = _body_mesh(model, b)
        if m is None:
            continue
        name = model.body_names[b]
        if b in model.wheel_bodies:
            m = _concat([m, _wheel_stripe(model, b)])  # a stripe, so that the spin shows
            color = COLORS["wheel"]
        else:
            color = COLORS.get(name, COLORS["link"])
        bodies.append(_mesh_entry(name, color, m, poses.R[:, b], poses.p[:, b]))
    tm = _concat([primitive_trimesh(p) for p in scenario.target_body.primitives])
    R_t, p_t = _target_frames(traj, scenario)
    plans = {scenario.case: traj}
    return {
        "format": "dmc-replay/1",
        "case": scenario.case,
        "t": _r(traj.t),
        "bodies": bodies,
        "target": _mesh_entry("target", COLORS["target"], tm, np.asarray(R_t), np.asarray(p_t)),
        "ee_path": _r(traj.ee_pos),
        "grasp": _r(np.asarray(scenario.target, dtype=float)),
        "charts": {
            "torque": _with_cursor(wheel_torques(plans, scenario, overlay=True)),
            "joint_rates": _with_cursor(joint_rates(plans, overlay=True)),
        },
    }


def _summary(side: dict[str, Any], scenario: Scenario) -> str:
    m = side.get("metrics", {}) if isinstance(side.get("metrics"), dict) else {}
    parts = [f"case {scenario.case}", f"t_f {scenario.t_f:g} s", f"τ_max {scenario.tau_max:g} N m"]
    for key, fmt in (
        ("path_length_m", "path {:.3f} m"),
        ("max_abs_tau_Nm", "max |τ| {:.3f} N m"),
        ("min_clearance_m", "least clearance {:.3f} m"),
    ):
        if isinstance(m.get(key), int | float):
            parts.append(fmt.format(m[key]))
    return " · ".join(parts)


def replay_html(model: ChaserModel, traj: Trajectory, side: dict[str, Any]) -> str:
    """The self-contained page for a trajectory and its sidecar."""
    scenario = check_scenario(scenario_from_sidecar(side), model)
    data = replay_data(model, traj, scenario)
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    title = f"dmc replay: {scenario.case}"
    return (
        _PAGE.replace("__TITLE__", html.escape(title))
        .replace("__SUMMARY__", html.escape(_summary(side, scenario)))
        .replace("__PLOTLY__", plotly.offline.get_plotlyjs())
        .replace("__DATA__", payload)
        .replace("__SCRIPT__", _SCRIPT)
    )


def write_replay(csv_path: str | Path, out: str | Path, model: ChaserModel | None = None) -> Path:
    """Read ``PLAN.csv`` and its sidecar, write the replay page to ``out``; returns its path.
    The page draws ``model`` (default the package's chaser): the plan must be for it, or for
    a description with the same kinematics (:func:`check_plan_matches`).

    Raises:
        TrajectoryFileError: the CSV or its sidecar is missing or malformed, the sidecar's
            scenario is invalid (the field, value and range named), or the CSV is not the
            whole plan of that scenario on ``model``.
    """
    csv_path = Path(csv_path)
    traj, side = read_trajectory(csv_path)
    side_path = sidecar_path(csv_path)
    if not side_path.exists():
        raise TrajectoryFileError(
            f"{side_path}: missing sidecar (the JSON file `dmc plan` writes beside "
            "the CSV holds the scenario the replay needs)"
        )
    if not isinstance(side, dict) or "scenario" not in side:
        raise TrajectoryFileError(f"{side_path}: no 'scenario' object in the sidecar")
    model = model or ChaserModel.from_urdf()
    try:
        scenario = check_scenario(scenario_from_sidecar(side), model)
    except InputError as exc:
        raise TrajectoryFileError(f"{side_path}: invalid scenario: {exc}") from None
    check_plan_matches(model, traj, scenario, csv_path, other_robot(model, side))
    page = replay_html(model, traj, side)
    out = Path(out)
    atomic_write(out, page)
    return out


#: [m] the CSV's end-effector positions and the model's kinematics of its angles may differ by
#: this much (the CSV keeps every digit: a plan's own agree to 1e-15 m; a file rounded to 6
#: significant digits stays within 1e-5 m)
FK_TOL = 1e-4


def check_plan_matches(
    model: ChaserModel,
    traj: Trajectory,
    scenario: Scenario,
    csv_path: Path,
    planned_for: str | None = None,
) -> None:
    """Refuse a CSV that is not the whole plan of its sidecar's scenario on ``model``: its
    samples must run from 0 to t_f, as many as the scenario asks for, and its end-effector
    positions must be the model's kinematics of its joint angles (within FK_TOL; the message
    names ``planned_for``, the description the sidecar names, if it is another)."""
    n, t_end = len(traj.t), float(traj.t[-1])
    if n != scenario.n_samples or not np.isclose(t_end, scenario.t_f, rtol=1e-9, atol=1e-9):
        raise TrajectoryFileError(
            f"{csv_path}: {n} samples from 0 to {t_end:g} s, but its sidecar's scenario has "
            f"{scenario.n_samples} to t_f = {scenario.t_f:g} s (a truncated or another file?)"
        )
    q = np.hstack([traj.q_arm, traj.q_rw])
    poses = link_poses(model, q, matrix_from_wxyz(traj.base_wxyz), traj.base_pos)
    ee = poses.p[:, model.body_names.index("end_effector")]
    off = np.linalg.norm(ee - traj.ee_pos, axis=1)
    k = int(np.argmax(off))
    if off[k] > FK_TOL:
        which = planned_for or "another robot description"
        raise TrajectoryFileError(
            f"{csv_path}: at t = {traj.t[k]:g} s its end effector is {off[k]:.3g} m from where "
            f"{Path(model.urdf_path).name} puts it for the same angles: the plan is for "
            f"{which} (pass it with --urdf)"
        )


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__</title>
<style>
 html, body { margin: 0; height: 100%; font: 18px system-ui, sans-serif; color: #1d2330; }
 header { padding: 8px 16px; background: #1d2330; color: #f4f6fa; }
 header h1 { margin: 0; font-size: 22px; } header p { margin: 2px 0 0; font-size: 16px; }
 main { display: grid; grid-template-columns: 3fr 2fr; height: calc(100% - 118px); }
 #view3d { min-height: 300px; }
 #charts { display: grid; grid-template-rows: 1fr 1fr; min-height: 0; overflow: auto; }
 #controls { display: flex; gap: 12px; align-items: center; padding: 8px 16px;
   border-top: 1px solid #d8dce4; height: 42px; }
 #controls button { font-size: 18px; padding: 4px 16px; }
 #slider { flex: 1; } #time { min-width: 9em; font-variant-numeric: tabular-nums; }
</style></head>
<body>
<header><h1>__TITLE__</h1><p>__SUMMARY__</p></header>
<main><div id="view3d"></div><div id="charts"><div id="torque"></div>
<div id="joint_rates"></div></div></main>
<div id="controls"><button id="play" type="button">Play</button>
<input id="slider" type="range" min="0" value="0" step="1" aria-label="time">
<span id="time">t = 0.0 s</span></div>
<script type="application/json" id="dmc-replay-data">__DATA__</script>
<script>__PLOTLY__</script>
<script>__SCRIPT__</script>
</body></html>
"""

_SCRIPT = r"""
(function () {
  const D = JSON.parse(document.getElementById("dmc-replay-data").textContent);
  const N = D.t.length, all = D.bodies.concat([D.target]);
  function world(b, k) {  // body mesh at sample k: p + R v
    const R = b.R[k], p = b.p[k], x = [], y = [], z = [];
    for (const v of b.vertices) {
      x.push(R[0] * v[0] + R[1] * v[1] + R[2] * v[2] + p[0]);
      y.push(R[3] * v[0] + R[4] * v[1] + R[5] * v[2] + p[1]);
      z.push(R[6] * v[0] + R[7] * v[1] + R[8] * v[2] + p[2]);
    }
    return [x, y, z];
  }
  const traces = all.map(function (b) {
    const w = world(b, 0);
    return {type: "mesh3d", name: b.name, x: w[0], y: w[1], z: w[2],
      i: b.faces.map(f => f[0]), j: b.faces.map(f => f[1]), k: b.faces.map(f => f[2]),
      color: b.color, opacity: b.name === "base" ? 0.35 : 1.0, flatshading: true,
      hoverinfo: "name", lighting: {ambient: 0.75, diffuse: 0.7}};
  });
  const path = D.ee_path;
  traces.push({type: "scatter3d", mode: "lines", name: "end-effector path",
    x: path.map(r => r[0]), y: path.map(r => r[1]), z: path.map(r => r[2]),
    line: {color: "#ffc400", width: 6}, hoverinfo: "name"});
  traces.push({type: "scatter3d", mode: "markers", name: "grasp point",
    x: [D.grasp[0]], y: [D.grasp[1]], z: [D.grasp[2]],
    marker: {size: 6, color: "#2ca02c"}, hoverinfo: "name"});
  const scene = document.getElementById("view3d");
  Plotly.newPlot(scene, traces, {
    margin: {l: 0, r: 0, t: 0, b: 0}, showlegend: false, uirevision: "keep",
    scene: {aspectmode: "data", camera: {eye: {x: 1.25, y: 1.25, z: 0.75}},
      xaxis: {title: "x [m]"}, yaxis: {title: "y [m]"}, zaxis: {title: "z [m]"}},
    font: {size: 16}}, {displaylogo: false, responsive: true});
  const charts = {};
  for (const key of Object.keys(D.charts)) {
    const c = D.charts[key], el = document.getElementById(key);
    c.figure.layout.font = {size: 16};
    Plotly.newPlot(el, c.figure.data, c.figure.layout, {displaylogo: false, responsive: true});
    charts[key] = {el: el, cursor: c.cursor};
  }
  const slider = document.getElementById("slider"), label = document.getElementById("time");
  const button = document.getElementById("play");
  slider.max = String(N - 1);
  const meshIdx = all.map((_, i) => i);
  function show(k) {
    const xs = [], ys = [], zs = [];
    for (const b of all) { const w = world(b, k); xs.push(w[0]); ys.push(w[1]); zs.push(w[2]); }
    Plotly.restyle(scene, {x: xs, y: ys, z: zs}, meshIdx);
    const t = D.t[k];
    for (const key of Object.keys(charts)) {
      const c = charts[key], u = {};
      u["shapes[" + c.cursor + "].x0"] = t; u["shapes[" + c.cursor + "].x1"] = t;
      Plotly.relayout(c.el, u);
    }
    label.textContent = "t = " + t.toFixed(1) + " s";
    document.body.dataset.sample = String(k);
  }
  slider.addEventListener("input", () => show(Number(slider.value)));
  let timer = null;
  function stop() { clearInterval(timer); timer = null; button.textContent = "Play"; }
  button.addEventListener("click", function () {
    if (timer) { stop(); return; }
    if (Number(slider.value) >= N - 1) slider.value = "0";
    button.textContent = "Pause";
    const step = Math.max(1, Math.round(N / 200));
    timer = setInterval(function () {
      const k = Math.min(N - 1, Number(slider.value) + step);
      slider.value = String(k); show(k);
      if (k >= N - 1) stop();
    }, 50);
  });
  document.body.dataset.ready = "1";
})();
"""
