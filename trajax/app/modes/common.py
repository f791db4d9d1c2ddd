"""Pieces every mode shares: run options, precision, the answer's trajectory and files (CSV, plots,
animation), the answer point as reported, timings and the console table."""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from trajax.app import exports, plots
from trajax.app.config import RunConfig
from trajax.app.errors import ConfigError, config_key
from trajax.app.outputs import NonFiniteOutput, OutputDir, device_description
from trajax.app.progress import stage
from trajax.app.viewer import resample, stride_indices, world_poses, write_run_viewer
from trajax.compiled import (branch_of, check_route_reachable, numerical_ik_start, position_limit_violation,
                             trajectory_breakdown)
from trajax.cycle import path_end_configurations, wrapped
from trajax.errors import TrajaxError
from trajax.evaluators.common import Summary
from trajax.evaluators.direct import EvalResult, evaluate_jit, joint_states
from trajax.evaluators.path_tables import make_path_evaluator
from trajax.joint_path import closed_form_path, joint_line_path, joint_spline_path
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN

ANIMATION_FRAMES = 60
ANIMATION_NOTE = f"animation.gif: drawing up to {ANIMATION_FRAMES} frames (about 1-2 s; --no-animation skips it)"


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """The command line's choices that are not part of the config."""

    animation: bool = True  # draw animation.gif (--no-animation: False)
    viewer: bool = True  # write viewer.html (--no-viewer: False)
    resume: bool = False  # sweep: continue from saved chunks
    distributed: bool = False  # sweep: split over the processes of jax.distributed
    on_chunk: Callable | None = None  # sweep: called with each completed chunk's index (tests interrupt here)

    @classmethod
    def from_args(cls, args) -> "RunOptions":
        return cls(animation=not getattr(args, "no_animation", False), viewer=not getattr(args, "no_viewer", False),
                   resume=bool(getattr(args, "resume", False)),
                   distributed=bool(getattr(args, "distributed", False)), on_chunk=getattr(args, "on_chunk", None))


_SEARCH_STARTED: list[float] = []  # time.perf_counter() of the process's first search_clock()


def search_clock() -> float:
    """``time.perf_counter()`` where a mode's timed search starts (its ``search_s`` counts from here). The
    first of the process is kept (``search_started``): experiments/bench_warm_start.py reports the time
    before it."""
    now = time.perf_counter()
    if not _SEARCH_STARTED:
        _SEARCH_STARTED.append(now)
    return now


def search_started() -> float | None:
    """The ``time.perf_counter()`` of the process's first ``search_clock()`` (None: no search started)."""
    return _SEARCH_STARTED[0] if _SEARCH_STARTED else None


@dataclasses.dataclass(frozen=True)
class Timing:
    """Seconds of one run. ``wall_s`` (the whole run: config, compile, search, files, animation) is filled in by
    ``trajax.app.modes.run`` just before result.json is written."""

    search_s: float  # the timed search (or evaluation) itself, compile excluded where it is measured apart
    compile_s: float | None = None  # the search's compile (None: included in search_s / not measured)

    def to_json(self) -> dict:
        return {"search_s": self.search_s, **({} if self.compile_s is None else {"compile_s": self.compile_s})}


@dataclasses.dataclass(frozen=True)
class Point:
    """One trajectory's numbers as reported: shape parameter, tf and its summary. ``ratio`` is
    r = max(max_torque_ratio, max_speed_ratio) (r <= 1 feasible)."""

    shape: float | None
    tf: float
    energy_J: float
    work_J: float
    max_torque_ratio: float
    max_torque_joint: int
    max_speed_ratio: float
    max_speed_joint: int
    feasible: bool
    energy_electrical_J: float = float("nan")  # E_elec at the drives' bus (trajax.drives)
    energy_breakdown: dict | None = None  # J, ``energy_report`` of the full trajectory (answers only)

    @classmethod
    def of(cls, shape, tf: float, s: Summary, i: int | None = None) -> "Point":
        pick = (lambda a: np.asarray(a)) if i is None else (lambda a: np.asarray(a)[i])
        elec = float("nan") if s.energy_electrical is None else float(pick(s.energy_electrical))
        return cls(None if shape is None else float(shape), float(tf), float(pick(s.energy)), float(pick(s.work)),
                   float(pick(s.max_torque_ratio)), int(pick(s.max_torque_joint)), float(pick(s.max_speed_ratio)),
                   int(pick(s.max_speed_joint)), bool(pick(s.feasible)), elec)

    def energy(self, model: str = "thesis") -> float:
        """The energy of ``[objective] energy``: "thesis" (eq. 5.2) or "electrical" (E_elec), J."""
        return self.energy_electrical_J if model == "electrical" else self.energy_J

    def with_breakdown(self, report: dict | None) -> "Point":
        return dataclasses.replace(self, energy_breakdown=report)

    @property
    def ratio(self) -> float:
        return max(self.max_torque_ratio, self.max_speed_ratio)

    @property
    def binding(self) -> tuple[str, int]:
        """("torque" | "speed", 1-based joint) of the larger ratio."""
        if self.max_torque_ratio >= self.max_speed_ratio:
            return "torque", self.max_torque_joint
        return "speed", self.max_speed_joint

    def to_json(self, shape_name: str | None = "index_m") -> dict:
        d = dataclasses.asdict(self)
        shape = d.pop("shape")
        if d["energy_breakdown"] is None:
            d.pop("energy_breakdown")
        head = {shape_name: shape} if shape_name else {}
        return {**head, **d, "ratio": self.ratio}


def dtype_of(cfg: RunConfig):
    return jnp.float32 if cfg.trajectory.precision == "float32" else jnp.float64


# The multi-start IK of a run's route (``trajax.compiled.StartSearch``), by id of the RouteSpec (kept with it),
# for result.json's "ik_start".
_IK_STARTS: dict = {}


def ik_start_report(spec) -> dict | None:
    """result.json's "ik_start" of a route whose start the multi-start IK found (None: no search ran)."""
    hit = _IK_STARTS.get(id(spec))
    return None if hit is None or hit[0] is not spec else hit[1]


def joint_path_of(cfg: RunConfig, check: bool = True):
    """The move's joint path (float64) from the source that fits it: a joint-space line for
    ``kind = "joint"``, the joint spline for ``kind = "joint_waypoints"``; for a Cartesian route (a line or
    waypoints) the closed-form IK on PUMA-class arms (reachability checked first), else the numerical IK from
    ``start_q_deg``, ``q_seed_deg`` or, with neither, the multi-start search (reported in result.json), which
    says where it cannot follow the route. With ``end_q_deg`` the path must arrive in that configuration."""
    spec = cfg.route
    stage("joint path: " + ("a joint-space line" if spec.kind == "joint" else
                            "a joint-space spline" if spec.kind == "joint_waypoints" else
                            "the closed-form IK along the route" if cfg.robot.ik_family == "puma" else
                            "the numerical IK along the route (Newton continuation)"))
    with config_key("route"):
        if spec.kind == "joint":
            return joint_line_path(cfg.robot, np.radians(spec.q_start_deg), np.radians(spec.q_end_deg))
        if spec.kind == "joint_waypoints":
            return joint_spline_path(cfg.robot, np.radians(spec.q_deg))
        start_q = None if spec.start_q_deg is None else np.radians(spec.start_q_deg)
        try:
            if cfg.robot.ik_family == "puma":
                if check:
                    check_route_reachable(cfg.robot, spec.route)
                branch = spec.branch if start_q is None else branch_of(cfg.robot, spec.route, start_q)
                path = closed_form_path(cfg.robot, spec.route, branch)
            else:
                seed = None if spec.q_seed_deg is None else np.radians(spec.q_seed_deg)
                found = numerical_ik_start(cfg.robot, spec.route, seed, q_start=start_q)
                path = found.path
                if found.search is not None:
                    _IK_STARTS.clear()
                    _IK_STARTS[id(spec)] = (spec, found.search.to_json())
        except TrajaxError as exc:  # the library's own field names (q_start, q_seed) as the config's keys
            exc.field = {"q_start": "start_q_deg", "q_seed": "q_seed_deg"}.get(exc.field, exc.field)
            msg = str(exc).replace("q_seed = ", "q_seed_deg = ").replace("q_start = ", "start_q_deg = ")
            raise type(exc)(msg, field=exc.field) from None
        if spec.end_q_deg is not None:
            gap = wrapped(path_end_configurations(path)[1] - np.radians(spec.end_q_deg))
            j = int(np.argmax(np.abs(gap)))
            if abs(gap[j]) > 1e-6:
                raise ConfigError(f"route.end_q_deg: the joint path arrives in another configuration (joint {j + 1} "
                                  f"{np.degrees(gap[j]):+.3f} deg from it); give the end as a point instead")
        return path


class InfeasibleMove(Exception):
    """The move's joint path leaves the position limits: an answer (infeasible for every index_m, tf)."""

    def __init__(self, limits: dict):
        super().__init__(limits["note"])
        self.limits = limits


def model_and_path(cfg: RunConfig, check: bool = True, *, limits: str = "raise"):
    """The robot and the move's joint path in the run's precision. The path is checked against the joint
    position limits first: ``limits = "raise"`` (the searches) raises InfeasibleMove, which the run turns
    into an infeasible answer without searching; "report" (evaluate mode) leaves it to the caller."""
    jpath = joint_path_of(cfg, check)
    if limits == "raise":
        violation = position_limit_note(cfg.robot, jpath)
        if violation is not None:
            raise InfeasibleMove(violation)
    dtype = dtype_of(cfg)
    return cfg.robot.astype(dtype), jpath.astype(dtype)


def position_limit_note(robot, jpath) -> dict | None:
    """The first place where the joint path leaves the robot's position limits, as result.json reports it
    (None inside). The path does not depend on the timing: such a move is infeasible for every index_m, tf."""
    v = position_limit_violation(robot, jpath)
    if v is None:
        return None
    return {"joint": v.joint, "s": v.s, "fraction_of_path": v.fraction, "q_deg": float(np.degrees(v.q)),
            "limit_deg": float(np.degrees(v.bound)),
            "note": f"joint {v.joint} leaves its position limit {np.degrees(v.bound):.3f} deg at "
                    f"{100 * v.fraction:.1f} % of the path (q = {np.degrees(v.q):.3f} deg): infeasible for "
                    "every index_m and tf"}


def evaluate_answer(cfg: RunConfig, robot, jpath, shape: float, tf: float) -> EvalResult:
    """The full trajectory of an answer (direct evaluator) at the profile's shape parameter ``shape`` and tf s;
    NaN/Inf here is an error, never an output."""
    name = cfg.trajectory.shape_name
    stage(f"evaluating the trajectory at {f'{name} {shape:.6g}, ' if name else ''}tf {tf:.6g} s (direct evaluator, "
          f"{cfg.trajectory.samples} samples; compiled on first use)")
    res = evaluate_jit(robot, jpath, jnp.asarray(shape, robot.mass.dtype), jnp.asarray(tf, robot.mass.dtype),
                       samples=cfg.trajectory.samples, profile=cfg.trajectory.profile)
    return _checked(jax.tree_util.tree_map(np.asarray, res))


def evaluate_answer_path(cfg: RunConfig, robot, jpath, path_eval, shape: float, tf: float) -> EvalResult:
    """The full trajectory from the path-dynamics tables: t, qd and tau from the tables (``trajectory``), the
    summary from the same tables; q and qdd from the joint path at the same s (q' s'' + q'' s'^2)."""
    dtype = robot.mass.dtype
    tr = jax.tree_util.tree_map(np.asarray, path_eval.trajectory(jnp.asarray(shape, dtype), jnp.asarray(tf, dtype)))
    summary = jax.tree_util.tree_map(lambda a: np.asarray(a)[0],
                                     path_eval(jnp.asarray([shape], dtype), jnp.asarray([tf], dtype)))
    st = jax.tree_util.tree_map(np.asarray, joint_states(jpath, jnp.asarray(shape, dtype), jnp.asarray(tf, dtype),
                                                         samples=cfg.trajectory.samples,
                                                         profile=cfg.trajectory.profile))
    res = EvalResult(tr.t, tr.s, st.position, st.q, tr.qd, st.qdd, tr.tau, summary, tr.power)
    return _checked(res)


def _checked(res: EvalResult) -> EvalResult:
    if not bool(res.summary.ok):
        raise NonFiniteOutput("the trajectory has non-finite values or unreachable samples")
    return res


def base_result(cfg: RunConfig) -> dict:
    """The head of every result.json: what was run, on what, and every setting needed to rerun it."""
    return {
        "kind": cfg.kind,
        "robot": cfg.robot.name,
        "robot_model": cfg.robot_model,
        **({"route": cfg.route.to_json()} if cfg.route is not None else {"moves": len(cfg.moves)}),
        **({"ik_start": ik_start_report(cfg.route)}
           if cfg.route is not None and ik_start_report(cfg.route) is not None else {}),
        "profile": cfg.trajectory.profile,
        "samples": cfg.trajectory.samples,
        "precision": cfg.trajectory.precision,
        "device": device_description(),
        "config": cfg.resolved(),
        **({"robot_warnings": list(cfg.robot_warnings)} if cfg.robot_warnings else {}),
        **({} if cfg.robot.has_drives else {"energy_electrical_note": NO_DRIVES_NOTE}),
    }


NO_DRIVES_NOTE = ("the robot has no drive model: energy_electrical_J is the positive mechanical work "
                  "int max(tau . qd, 0) dt (no losses, nothing regenerated), not an electrical energy")


def note(message: str) -> None:
    """A line on stderr that every run shows (next to the progress bars and stages)."""
    print(message, file=sys.stderr, flush=True)


def energy_report(robot, res: EvalResult) -> dict:
    """The energy breakdown of one full trajectory (``trajax.drives.EnergyBreakdown``) as result.json reports
    it: J each, keys electrical, thesis, drawn, returned, regenerated, resistor, delta_pe, delta_ke,
    friction, copper."""
    t = np.asarray(res.t)
    dt = float(t[-1] - t[0]) / (t.size - 1)
    b = trajectory_breakdown(robot, jnp.asarray(res.q), jnp.asarray(res.qd), jnp.asarray(res.tau), dt)
    report = {k: float(v) for k, v in b._asdict().items()}
    if not all(np.isfinite(v) for v in report.values()):
        raise NonFiniteOutput("result.json: non-finite energy breakdown")
    return report


def write_answer(files: OutputDir, cfg: RunConfig, robot, jpath, res: EvalResult, title: str = "",
                 animation: bool = True, viewer: bool = True, *, shape: float | None, tf: float,
                 scaling=None) -> dict:
    """trajectory.csv (and the ``[output] formats``, at ``[output] rate_hz``: ``trajax.app.exports``),
    torques_speeds.png, power.png and (unless ``animation`` / ``viewer`` is False) animation.gif and
    viewer.html of the trajectory ``res`` at (shape, tf) (or of the time scaling ``scaling``, duration tf).
    Returns its ``energy_report`` (result.json's
    ``energy_breakdown``)."""
    title = infeasible_title(title, res.summary)
    stage("writing " + ", ".join(exports.FILES[f] for f in cfg.output.formats) + ", torques_speeds.png, power.png")
    report = energy_report(robot, res)
    out = cfg.output
    if out.rate_hz is not None:
        stage(f"{exports.FILES['csv']}: the direct evaluator every 1/{out.rate_hz:g} s")
    rows = exports.move_rows(robot, jpath, shape, tf, res, rate_hz=out.rate_hz, profile=cfg.trajectory.profile,
                             scaling=scaling)
    exports.write_trajectory(files, robot, rows, out.formats)
    plots.plot_torques_speeds(files.path("torques_speeds.png"), res.t, res.tau, res.qd, np.asarray(robot.tau_max),
                              np.asarray(robot.qd_max), title=title, torque_label=torque_label(robot))
    plots.plot_power(files.path("power.png"), res.t, res.power, report, title=title, drives=robot.has_drives)
    if animation:
        write_animation(files, robot, res.q, res.t, title)
    if viewer:
        write_run_viewer(files, cfg, robot, res.t, res.q, [jpath], title)
    return report


LEAST_TF_GRID = 257  # index_m values the least feasible tf is taken over (the octic profile's shape range)


def least_feasible_tf(cfg: RunConfig, robot, jpath, path_eval=None) -> tuple[float, float | None] | None:
    """The least travel time meeting every limit on this move (s, rounded up to 0.1 ms) and the shape
    parameter it is met at: the octic profile's minimum of ``tf_min`` over LEAST_TF_GRID values of index_m
    (the path-dynamics tables, ``trajax.evaluators.path_tables.tf_min``), another profile's at its own
    shape. None where no tf meets them (gravity alone exceeds a torque limit)."""
    traj = cfg.trajectory
    stage("the least feasible tf of this move (path-dynamics tables)")
    if path_eval is None:
        path_eval = make_path_evaluator(robot, jpath, samples=traj.samples, profile=traj.profile)
    dtype = robot.mass.dtype
    grid = (np.linspace(INDEX_M_MIN, INDEX_M_MAX, LEAST_TF_GRID) if traj.profile == "octic"
            else np.array([traj.shape_value]))
    tf = np.asarray(path_eval.tf_min(jnp.asarray(grid, dtype)), dtype=float)
    if not np.isfinite(tf).any():
        return None
    i = int(np.nanargmin(np.where(np.isfinite(tf), tf, np.inf)))
    return math.ceil(float(tf[i]) * 1e4) / 1e4, (float(grid[i]) if traj.shape_name else None)


def least_tf_text(least, shape_name: str | None) -> str:
    """The sentence that says it (``least_feasible_tf``'s result; shape_name: the profile's,
    ``TrajectorySpec.shape_name``)."""
    if least is None:
        return "no tf meets the limits on this move (gravity alone exceeds a torque limit)"
    tf, shape = least
    at = "" if shape is None else f" ({shape_name} {shape:.4f})"
    return f"the least feasible tf on this move is {tf:.4f} s{at}"


def route_text(cfg: RunConfig) -> str:
    """The move in a few words for figure titles: "line (0.4, 0, 0.5) -> (0.15, 0, 0.5) m" or "joint move
    (q_start -> q_end deg)"."""
    r = cfg.route
    fmt = lambda v: "(" + ", ".join(f"{x:g}" for x in v) + ")"
    if r.kind == "joint":
        return f"joint move {fmt(r.q_start_deg)} -> {fmt(r.q_end_deg)} deg"
    return f"line {fmt(r.start)} -> {fmt(r.end)} m"


def infeasible_title(title: str, summary) -> str:
    """``title`` with INFEASIBLE and the max ratio r when the trajectory exceeds a limit (or is not solved)."""
    if bool(np.asarray(summary.feasible)):
        return title
    r = max(float(np.asarray(summary.max_torque_ratio)), float(np.asarray(summary.max_speed_ratio)))
    return f"{title}: INFEASIBLE (max ratio r = {r:.4f} > 1)" if np.isfinite(r) else f"{title}: INFEASIBLE"


def torque_label(robot) -> str:
    """The torque column's heading in torques_speeds.png: with drives the limits apply to tau_d."""
    return "drive torque τ_d" if robot.has_drives else "joint torque"


def write_animation(files: OutputDir, robot, q, t, title: str = "") -> None:
    """animation.gif: the arm at q [N, n] (times t [N] s) at up to ANIMATION_FRAMES frames evenly in time
    (``plots.gif_frame_times``: real time where the GIF allows, the speed printed on it), the tool's whole
    path (the one its samples trace: a joint move's is no straight line) thin under its trace so far, and the
    tool frame's axes at each frame."""
    note(ANIMATION_NOTE)
    t, q = np.asarray(t, float), np.asarray(q, float)
    times, delay, speed = plots.gif_frame_times(t, max_frames=ANIMATION_FRAMES)
    shown = resample(t, q, times)
    # the frames and the tool's path (every sample, up to 120 of them) in one call of the viewer's program
    poses = world_poses(robot, np.concatenate([shown, q[stride_indices(len(t), 120)]]))
    tool_xyz = np.asarray(robot.tool_xyz, float)
    tips = np.einsum("fij,j->fi", poses[:, -1, :, :3], tool_xyz) + poses[:, -1, :, 3]
    f = len(times)
    pts = np.concatenate([poses[:f, :, :, 3], tips[:f, None]], axis=1)  # base, frames {1}..{n}, tool
    rotations = poses[:f, -1, :, :3] @ np.asarray(robot.tool_rot, float)
    plots.animate_arm(files.path("animation.gif"), pts, tips[f:], fps=1.0 / delay, max_frames=ANIMATION_FRAMES,
                      title=title, t=times, tool_rotations=rotations, speed=speed)


def print_table(rows: list[tuple[str, str]]) -> None:
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
