"""Command line: ``dmc plan``, ``dmc sweep``, ``dmc reproduce`` and ``dmc replay``
(see ../shared/contract.md).

Exit codes: 0 success (last stdout line is one JSON object), 2 bad input (names the option and
its allowed range), 3 no feasible plan (says which constraint and by how much).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
from pathlib import Path
from typing import NoReturn

from dmc.errors import DmcError, InfeasiblePlanError, InputError
from dmc.export import save_plan
from dmc.model import ChaserModel
from dmc.planner import CASES, LIMITS, PAPER_SCENARIO, plan
from dmc.planner.scenario import MAX_SPIN_DEG_S, check_spin

# option -> scenario field (for naming the option in messages)
_FIELD_OPTION = {
    "case": "--case",
    "target": "--target",
    "v_final": "--vfinal",
    "tau_max": "--tau-max",
    "t_f": "--tf",
    "n_samples": "--samples",
    "n_knots": "--knots",
    "q0_arm": "--q0-deg",
    "clearance": "--clearance",
    "target_spin": "--target-spin",
    "match_orientation": "--match-orientation",
    "scheduler": "--scheduler",
}


#: every number Python's ``repr`` writes, negative exponent notation included ("-1e-4"):
#: argparse's own pattern for "a negative number, not an option" misses exponents
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan|infinity)$", re.I)


def whole_number(text: str) -> int:
    """A whole number as a script may write it: "101", "101.0" (a float's ``repr``) or
    "1e2"; "50.5" is refused (argparse then names the option)."""
    try:
        return int(text)
    except ValueError:
        pass
    value = float(text)  # ValueError: not a number at all
    if not value.is_integer():
        raise ValueError(f"not a whole number: {text!r}")
    return int(value)


whole_number.__name__ = "whole number"  # how argparse names the type in "invalid ... value"


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:  # exit 2 with the option named, as argparse does
        self.print_usage(sys.stderr)
        print(f"dmc: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dmc", description="Reactionless approach trajectories (DMC).")
    sub = p.add_subparsers(dest="command", required=True)
    s = PAPER_SCENARIO
    pl = sub.add_parser("plan", help="plan one trajectory (defaults: the paper's scenario)")
    pl.add_argument("--case", default=s.case, help=f"one of {', '.join(CASES)} (default {s.case})")
    pl.add_argument(
        "--target",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        default=s.target,
        help=f"grasp point [m], inertial frame (default {list(s.target)})",
    )
    pl.add_argument(
        "--vfinal",
        nargs=3,
        type=float,
        metavar=("VX", "VY", "VZ"),
        default=s.v_final,
        help=f"final velocity [m/s] (default {list(s.v_final)})",
    )
    pl.add_argument(
        "--tau-max",
        type=float,
        default=s.tau_max,
        metavar="NM",
        help=f"wheel torque limit [N m] (default {s.tau_max})",
    )
    pl.add_argument(
        "--tf",
        type=float,
        default=s.t_f,
        metavar="SECONDS",
        help=f"manoeuvre duration [s] (default {s.t_f:g})",
    )
    pl.add_argument(
        "--samples",
        type=whole_number,
        default=s.n_samples,
        help=f"output samples from 0 to t_f (default {s.n_samples})",
    )
    pl.add_argument(
        "--knots",
        type=whole_number,
        default=s.n_knots,
        help=f"spline control points per rate profile (default {s.n_knots})",
    )
    pl.add_argument(
        "--q0-deg",
        nargs=7,
        type=float,
        metavar="Q",
        default=None,
        help="initial arm angles [deg] (default the paper's)",
    )
    pl.add_argument(
        "--clearance",
        type=float,
        default=s.clearance,
        metavar="METRES",
        help=f"least distance kept between bodies that may not touch [m] (default {s.clearance})",
    )
    pl.add_argument(
        "--target-spin",
        nargs=3,
        type=float,
        metavar=("WX", "WY", "WZ"),
        default=(0.0, 0.0, 0.0),
        help="the target's spin [deg/s], inertial frame, about its centre, |w| <= "
        f"{MAX_SPIN_DEG_S:g} (default 0 0 0); --target is then the grasp point at t_f and "
        "--vfinal the velocity relative to it",
    )
    pl.add_argument(
        "--match-orientation",
        action="store_true",
        help="at t_f align the gripper's approach axis with the grasp fixture and turn with "
        "the target",
    )
    pl.add_argument(
        "--ignore-collisions",
        action="store_true",
        help="plan as the paper does, blind to the bodies' shapes (clearance still reported)",
    )
    pl.add_argument(
        "--urdf",
        default=None,
        metavar="PATH",
        help="the chaser's robot description (default: the package's assets/chaser.urdf)",
    )
    pl.add_argument(
        "--out",
        default="plan.csv",
        metavar="PATH.csv",
        help="trajectory CSV to write; its JSON sidecar goes beside it",
    )
    urdf_help = "the chaser's robot description (default: the package's assets/chaser.urdf)"
    rp = sub.add_parser("reproduce", help="rerun the paper's section 5 and write an HTML report")
    rp.add_argument("--out", default="reproduce", metavar="DIR", help="output folder")
    rp.add_argument("--urdf", default=None, metavar="PATH", help=urdf_help)
    rp.add_argument(
        "--target",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        default=None,
        help="another grasp point [m] (default the paper's: another chaser may need its own)",
    )
    rp.add_argument(
        "--q0-deg",
        nargs=7,
        type=float,
        metavar="Q",
        default=None,
        help="other initial arm angles [deg] (default the paper's)",
    )
    sw = sub.add_parser("sweep", help="solve a grid of scenarios on a Dask cluster -> Parquet")
    sw.add_argument("spec", metavar="SPEC.json", help='{"base": {...}, "grid": {FIELD: [...]}}')
    sw.add_argument("--out", default="sweep.parquet", metavar="RESULTS.parquet")
    sw.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://host:port); default: a local cluster",
    )
    sw.add_argument(
        "--workers",
        type=whole_number,
        default=None,
        metavar="N",
        help="local worker processes (default: cores)",
    )
    sw.add_argument(
        "--batch", type=whole_number, default=None, metavar="ROWS", help="rows per task"
    )
    sw.add_argument("--html", default=None, metavar="MAP.html", help="also write the maps")
    sw.add_argument("--urdf", default=None, metavar="PATH", help=urdf_help)
    rr = sub.add_parser(
        "replay", help="write one self-contained HTML file that plays a plan (no server needed)"
    )
    rr.add_argument("csv", metavar="PLAN.csv", help="trajectory CSV (its JSON sidecar beside it)")
    rr.add_argument("--out", default="replay.html", metavar="REPLAY.html", help="page to write")
    rr.add_argument(
        "--urdf",
        default=None,
        metavar="PATH",
        help="the robot description to draw the plan on (default: the package's "
        "assets/chaser.urdf; a plan whose kinematics differ from it is refused)",
    )
    return p


def _q0_arm(q0_deg: list[float]) -> tuple[float, ...]:
    """--q0-deg [deg] -> the scenario's q0_arm [rad] (checked where the scenario is)."""
    return tuple(math.radians(v) for v in q0_deg)


def _check_vector(option: str, vals: list[float], key: str) -> None:
    """Refuse (naming the option) a vector option that is not finite or out of its range."""
    lo, hi = LIMITS[key]
    if not all(math.isfinite(v) for v in vals):
        raise InputError(option, f"must be finite numbers, got {vals}")
    if any(v < lo or v > hi for v in vals):
        raise InputError(option, f"{vals} is outside the allowed range [{lo}, {hi}] per axis")


def _scenario(a: argparse.Namespace):
    if a.case not in CASES:
        raise InputError("--case", f"{a.case!r} is not one of {list(CASES)}")
    _check_vector("--target", a.target, "target")
    _check_vector("--vfinal", a.vfinal, "v_final")
    for opt, val, key in (
        ("--tau-max", a.tau_max, "tau_max"),
        ("--tf", a.tf, "t_f"),
        ("--clearance", a.clearance, "clearance"),
    ):
        lo, hi = LIMITS[key]
        if not math.isfinite(val) or not lo <= val <= hi:
            raise InputError(opt, f"{val} is outside the allowed range [{lo}, {hi}]")
    kw = {
        "case": a.case,
        "target": tuple(a.target),
        "v_final": tuple(a.vfinal),
        "tau_max": a.tau_max,
        "t_f": a.tf,
        "n_samples": a.samples,
        "n_knots": a.knots,
        "clearance": a.clearance,
        "avoid_collisions": not a.ignore_collisions,
        "target_spin": _spin(a.target_spin),
        "match_orientation": a.match_orientation,
    }
    if a.q0_deg is not None:
        kw["q0_arm"] = _q0_arm(a.q0_deg)
    return PAPER_SCENARIO.with_(**kw)


def _model(urdf: str | None) -> ChaserModel:
    """The package's chaser, or the one ``--urdf`` names (a bad one exits 2 with the
    element and the reason)."""
    return ChaserModel.from_urdf() if urdf is None else ChaserModel.from_urdf(urdf)


def _writable(option: str, folder: Path) -> None:
    """Refuse (naming the option) an output folder that cannot be made or written in, before
    any work is done for it: its nearest existing folder must take a file (a temporary one,
    gone at once; nothing is created for a request that then finds no plan)."""
    here = folder
    while not here.exists() and here != here.parent:
        here = here.parent
    if not here.is_dir():
        raise InputError(option, f"cannot write in {str(folder)!r}: {str(here)!r} is a file")
    try:
        with tempfile.TemporaryFile(dir=here):
            pass
    except OSError as exc:
        raise InputError(
            option, f"cannot write in {str(folder)!r}: {exc.strerror or exc}"
        ) from None


def _spin(deg_s: list[float]) -> tuple[float, float, float]:
    """--target-spin [deg/s] -> rad/s, refused (naming the option) when out of range."""
    try:
        check_spin(tuple(math.radians(v) for v in deg_s))
    except InputError as e:
        raise InputError("--target-spin", str(e).split(": ", 1)[-1]) from None
    x, y, z = (math.radians(v) for v in deg_s)
    return (x, y, z)


def _cmd_plan(a: argparse.Namespace) -> int:
    model = _model(a.urdf)
    out = Path(a.out)
    if out.suffix != ".csv":
        raise InputError("--out", f"{a.out!r} must end in .csv")
    scenario = _scenario(a)
    _writable("--out", out.parent)
    result = plan(model, scenario)
    save_plan(out, result, model)
    m, r = result.metrics, result.report
    summary = {
        "case": scenario.case,
        "status": "solved",
        "solve_s": round(r.solve_s, 4),
        "iterations": r.iterations,
        "Sm": m.Sm,
        "Sm_deg": m.Sm_deg,
        "Sr": m.Sr,
        "path_length_m": m.path_length_m,
        "final_position_error_m": m.final_position_error_m,
        "final_velocity_error_mps": m.final_velocity_error_mps,
        "max_abs_tau_Nm": m.max_abs_tau_Nm,
        "max_base_attitude_deviation_rad": m.max_base_attitude_deviation_rad,
        "moving_joints": list(m.moving_joints),
        "min_clearance_m": m.min_clearance_m,
        "min_clearance_pair": list(m.min_clearance_pair),
        "min_clearance_t_s": m.min_clearance_t_s,
        "capture_rel_speed_mps": m.capture_rel_speed_mps,
        "capture_rel_angular_speed_radps": m.capture_rel_angular_speed_radps,
        "capture_axis_error_deg": m.capture_axis_error_deg,
        "csv": str(out),
        "json": str(out.with_suffix(".json")),
    }
    print(
        f"planned {scenario.case}: path {m.path_length_m:.4f} m, max |tau| "
        f"{m.max_abs_tau_Nm:.4f} N m, clearance {m.min_clearance_m:.3f} m "
        f"({' / '.join(m.min_clearance_pair)}), solved in {r.solve_s:.2f} s -> {out}"
    )
    print(json.dumps(summary))
    return 0


def _cmd_reproduce(a: argparse.Namespace) -> int:
    from dmc.report import N_PLANS, write_report

    model = _model(a.urdf)
    kw: dict = {}
    if a.target is not None:
        _check_vector("--target", a.target, "target")
        kw["target"] = tuple(a.target)
    if a.q0_deg is not None:
        kw["q0_arm"] = _q0_arm(a.q0_deg)
    scenario = PAPER_SCENARIO.with_(**kw)
    _writable("--out", Path(a.out))
    path, refused = write_report(a.out, model, scenario)
    for which, why in refused.items():
        print(f"dmc: no plan for {which}: {why}", file=sys.stderr)
    found = N_PLANS - len(refused)
    print(
        f"report: {path} ({found} of {N_PLANS} plans; the others' rows say why)"
        if refused
        else f"report: {path}"
    )
    print(json.dumps({"report": str(path), "plans": found, "no_plan": refused}))
    return 0


def _cmd_sweep(a: argparse.Namespace) -> int:
    from dmc.sweep import SweepSpec, run_sweep

    out = Path(a.out)
    if out.suffix != ".parquet":
        raise InputError("--out", f"{a.out!r} must end in .parquet")
    if a.workers is not None and a.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {a.workers}")
    if a.batch is not None and a.batch < 1:
        raise InputError("--batch", f"must be at least 1, got {a.batch}")
    spec = SweepSpec.from_file(a.spec)
    _model(a.urdf)  # refuse a bad description before starting a cluster
    _writable("--out", out.parent)
    summary = run_sweep(
        spec, out, scheduler=a.scheduler, workers=a.workers, batch=a.batch, urdf=a.urdf
    )
    result = {
        "rows": summary.rows,
        "solved": summary.solved,
        "infeasible": summary.infeasible,
        "errors": summary.errors,
        "ran": summary.ran,
        "wall_s": round(summary.wall_s, 3),
        "plans_per_s": round(summary.plans_per_s, 3),
        "workers": summary.workers,
        "parquet": str(out),
    }
    if a.html:
        from dmc.sweep.maps import write_maps

        result["html"] = str(write_maps(out, a.html))
    print(
        f"swept {summary.rows} rows ({summary.ran} solved now): {summary.solved} solved, "
        f"{summary.infeasible} infeasible, {summary.errors} errors -> {out}"
    )
    print(json.dumps(result))
    return 0


def _cmd_replay(a: argparse.Namespace) -> int:
    from dmc.export import other_robot
    from dmc.replay import write_replay
    from dmc.trajectory import sidecar_path

    out = Path(a.out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise InputError("--out", f"{a.out!r} must end in .html")
    model = _model(a.urdf)
    _writable("--out", out.parent)
    path = write_replay(a.csv, out, model)
    side = json.loads(sidecar_path(a.csv).read_text())  # read and checked by write_replay
    if (other := other_robot(model, side)) is not None:
        print(
            f"dmc: note: the plan is for {other}; drawn on {Path(model.urdf_path).name}, "
            "whose kinematics agree with the CSV (its shapes may differ)",
            file=sys.stderr,
        )
    size = path.stat().st_size
    print(f"replay: {path} ({size / 1e6:.1f} MB, self-contained)")
    print(json.dumps({"replay": str(path), "bytes": size}))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "plan":
            return _cmd_plan(args)
        if args.command == "replay":
            return _cmd_replay(args)
        if args.command == "sweep":
            return _cmd_sweep(args)
        return _cmd_reproduce(args)
    except InputError as exc:
        field = exc.field
        msg = str(exc)
        if field in _FIELD_OPTION:
            msg = f"{_FIELD_OPTION[field]}: {msg.split(': ', 1)[1]}"
        print(f"dmc: error: {msg}", file=sys.stderr)
        return 2
    except InfeasiblePlanError as exc:
        by = f", by {exc.violation:.4g}" if math.isfinite(exc.violation) else ""
        print(f"dmc: no feasible plan ({exc.constraint}{by}): {exc}", file=sys.stderr)
        return 3
    except DmcError as exc:
        print(f"dmc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output that became unwritable after the checks (disk full...)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"dmc: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
