"""Pieces every mode shares: run options, precision, the answer's trajectory and files (CSV, plots,
animation), the answer point as reported, timings and the console table."""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from trajax.app import plots
from trajax.app.config import RunConfig
from trajax.app.errors import config_key
from trajax.app.outputs import NonFiniteOutput, OutputDir, device_description, trajectory_columns, write_csv
from trajax.evaluators.common import Summary
from trajax.evaluators.direct import EvalResult, evaluate_jit, joint_states
from trajax.joint_path import (closed_form_path, joint_line_path, numerical_ik_path,
                               position_limit_violation)
from trajax.kinematics import chain_points, check_route_reachable, fk

ANIMATION_FRAMES = 60
ANIMATION_NOTE = f"animation.gif: drawing {ANIMATION_FRAMES} frames (about 1-2 s; --no-animation skips it)"


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """The command line's choices that are not part of the config."""

    animation: bool = True  # draw animation.gif (--no-animation: False)
    resume: bool = False  # sweep: continue from saved chunks
    distributed: bool = False  # sweep: split over the processes of jax.distributed
    on_chunk: Callable | None = None  # sweep: called with each completed chunk's index (tests interrupt here)

    @classmethod
    def from_args(cls, args) -> "RunOptions":
        return cls(animation=not getattr(args, "no_animation", False), resume=bool(getattr(args, "resume", False)),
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


def joint_path_of(cfg: RunConfig, check: bool = True):
    """The move's joint path (float64) from the source that fits it: a joint-space line for
    ``kind = "joint"``; for a Cartesian line the closed-form IK on PUMA-class arms (reachability checked
    first), else the numerical IK from ``q_seed_deg`` (or the robot's zero), which reports where it cannot
    follow the route."""
    spec = cfg.route
    with config_key("route"):
        if spec.kind == "joint":
            return joint_line_path(cfg.robot, np.radians(spec.q_start_deg), np.radians(spec.q_end_deg))
        if cfg.robot.ik_family == "puma":
            if check:
                check_route_reachable(cfg.robot, spec.route)
            return closed_form_path(cfg.robot, spec.route, spec.branch)
        seed = None if spec.q_seed_deg is None else np.radians(spec.q_seed_deg)
        return numerical_ik_path(cfg.robot, spec.route, seed)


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
    """The full trajectory of an answer (direct evaluator); NaN/Inf here is an error, never an output."""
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
        "profile": cfg.trajectory.profile,
        "samples": cfg.trajectory.samples,
        "precision": cfg.trajectory.precision,
        "device": device_description(),
        "config": cfg.resolved(),
        **({"robot_warnings": list(cfg.robot_warnings)} if cfg.robot_warnings else {}),
    }


def note(message: str) -> None:
    """A progress line on stderr (next to the progress bars)."""
    print(message, file=sys.stderr, flush=True)


def energy_report(robot, res: EvalResult) -> dict:
    """The energy breakdown of one full trajectory (``trajax.drives.EnergyBreakdown``) as result.json reports
    it: J each, keys electrical, thesis, drawn, returned, regenerated, resistor, delta_pe, delta_ke,
    friction, copper."""
    from trajax.drives import trajectory_breakdown

    t = np.asarray(res.t)
    dt = float(t[-1] - t[0]) / (t.size - 1)
    b = trajectory_breakdown(robot, jnp.asarray(res.q), jnp.asarray(res.qd), jnp.asarray(res.tau), dt)
    report = {k: float(v) for k, v in b._asdict().items()}
    if not all(np.isfinite(v) for v in report.values()):
        raise NonFiniteOutput("result.json: non-finite energy breakdown")
    return report


def write_answer(files: OutputDir, cfg: RunConfig, robot, jpath, res: EvalResult, title: str = "",
                 animation: bool = True) -> dict:
    """trajectory.csv, torques_speeds.png, power.png and (unless ``animation`` is False) animation.gif of one
    trajectory. Returns its ``energy_report`` (result.json's ``energy_breakdown``)."""
    report = energy_report(robot, res)
    write_csv(files.path("trajectory.csv"), trajectory_columns(res))
    plots.plot_torques_speeds(files.path("torques_speeds.png"), res.t, res.tau, res.qd, np.asarray(robot.tau_max),
                              np.asarray(robot.qd_max), title=title, torque_label=torque_label(robot))
    plots.plot_power(files.path("power.png"), res.t, res.power, report, title=title)
    if animation:
        write_animation(files, robot, res.q, res.t, jpath, jpath, title)
    return report


def torque_label(robot) -> str:
    """The torque column's heading in torques_speeds.png: with drives the limits apply to tau_d."""
    return "drive torque τ_d" if robot.has_drives else "joint torque"


@jax.jit
def _arm_frames(robot, q):
    """The animation's chain points [F, K, 3] (m, world frame) and tool rotations [F, 3, 3] of q [F, n]: one
    compiled call (op by op, its first call in a process compiled hundreds of small programs)."""
    return jax.vmap(lambda qq: chain_points(robot, qq))(q), jax.vmap(lambda qq: fk(robot, qq).rotation)(q)


def write_animation(files: OutputDir, robot, q, t, first_path, last_path, title: str) -> None:
    """animation.gif: ANIMATION_FRAMES of the arm at q [N, n] (times t [N] s), the straight route drawn from
    ``first_path``'s start to ``last_path``'s end (one move: the same path), the tool frame's axes at each frame."""
    note(ANIMATION_NOTE)
    n = q.shape[0]
    idx = np.unique(np.linspace(0, n - 1, min(n, ANIMATION_FRAMES)).round().astype(int))
    pts, tool = (np.asarray(x) for x in _arm_frames(robot, jnp.asarray(np.asarray(q)[idx])))
    plots.animate_arm(files.path("animation.gif"), pts, np.asarray(first_path.tool_position(0.0)),
                      np.asarray(last_path.tool_position(last_path.length)), max_frames=ANIMATION_FRAMES,
                      title=title, t=np.asarray(t)[idx], tool_rotations=tool)


def print_table(rows: list[tuple[str, str]]) -> None:
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")
