"""``profile = "optimal"``: the best timing of the move's path over every time scaling (``trajax.timing``), for
``kind = "energy"`` (the least eq. 5.2 or bus energy of a motion that ends by tf) and ``kind = "time"`` (the least
travel time); and the same comparison beside every octic energy or time answer (``best_timing_report``).

The answer is the cone program's time scaling, sampled uniformly in time at ``[trajectory] samples`` and
evaluated by the direct evaluator (RNEA at every sample): the energy and ratios reported are the sampled
trajectory's; the program's own objective is reported beside them with their difference. The best octic of the
same path at the same duration (the exact search over index_m) is reported too, and how far above it lies.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

from trajax.app import timing_plots
from trajax.app.config import RunConfig
from trajax.app.errors import config_key
from trajax.app.modes.common import (Point, Timing, _checked, base_result, model_and_path, note, print_table,
                                     search_clock, write_answer)
from trajax.app.outputs import OutputDir
from trajax.exact import NoFeasibleTrajectory, exact_min_energy, exact_min_time
from trajax.evaluators.path_tables import PathEvaluator
from trajax.optimisers.trajectory_ga import route_tables
from trajax.timing import OptimalTiming, Trajectory, evaluate_trajectory, optimal_timing, trajectory_jerk

OCTIC_BITS = 16  # the best octic beside the optimum: index_m on 2^16 genomes, refined between neighbours
# The best timing beside an octic answer is sampled at at least this many times: its path acceleration jumps
# (a bang-bang start), and the trapezoid rule across a jump errs by half the jump in power times the step
# (~1e-3 of the energy at 4001 samples on the thesis routes, ~1 % at 201).
COMPARISON_SAMPLES = 4001


def objective_of(cfg: RunConfig) -> str:
    """The cone program's objective: "time", or the energy model of an energy run ("thesis", "electrical")."""
    return "time" if cfg.kind == "time" else cfg.objective.energy


def solve(cfg: RunConfig, robot, jpath, objective: str, duration: float | None) -> OptimalTiming:
    """``optimal_timing`` with the run's [optimal] settings; a library error names the [optimal] table."""
    spec = cfg.optimal
    with config_key("optimal"):
        return optimal_timing(robot, jpath, objective, duration, intervals=spec.intervals,
                              path_jerk_max=spec.path_jerk_max, scp_iterations=spec.scp_iterations,
                              joint_jerk_max=spec.joint_jerk_max)


def sampled(cfg: RunConfig, robot, jpath, scaling, samples: int | None = None):
    """The trajectory of ``jpath`` timed by ``scaling`` at ``samples`` (default: the run's) times, evaluated in
    full (numpy); NaN/Inf is an error."""
    res = evaluate_trajectory(robot, Trajectory(jpath, scaling), samples=samples or cfg.trajectory.samples)
    return _checked(jax.tree_util.tree_map(np.asarray, res))


def _program_json(a: OptimalTiming) -> dict:
    out = {"objective": a.objective, "feasible": a.feasible, "status": a.status, "intervals": a.intervals,
           "global_optimum": a.global_optimum, "cone_programs": a.iterations, "setup_s": a.setup_s,
           "solve_s": a.solve_s}
    if a.feasible:
        out.update({"value": a.value, "duration_s": a.duration})
        out["kkt"] = dict(a.kkt._asdict())
    if a.min_time is not None:
        out["min_time_s"] = a.min_time
    if a.lower_bound is not None:
        out["lower_bound"] = a.lower_bound
    return out


def _energy_of(point: Point, objective: str) -> float:
    return point.energy_electrical_J if objective == "electrical" else point.energy_J


def best_octic(cfg: RunConfig, robot, jpath, objective: str, duration: float | None):
    """The best octic of the same path: the least energy at ``duration`` or the least time (the exact search
    over index_m on the path evaluator). Returns (index_m, tf, value) or None when no octic is feasible."""
    ev = PathEvaluator(route_tables(robot, jpath), robot, cfg.trajectory.samples, "octic")
    try:
        if objective == "time":
            ex = exact_min_time(ev, bits=OCTIC_BITS)
            return ex.index_m, ex.tf, ex.value
        ex = exact_min_energy(ev, duration, bits=OCTIC_BITS, energy=objective)
        return ex.index_m, ex.tf, ex.value
    except NoFeasibleTrajectory:
        return None


def _above(octic: float, best: float) -> float:
    return 100.0 * (octic / best - 1.0)


@dataclasses.dataclass(frozen=True)
class OptimalRun:
    """The result of a profile = "optimal" run."""

    cfg: RunConfig
    answer: Point | None  # the sampled trajectory's numbers (None: infeasible)
    program: dict  # the cone program's answer
    octic: dict | None  # the best octic of the path at the same duration (or its least time)
    timing: Timing
    note: str | None = None

    def to_json(self) -> dict:
        d = {**base_result(self.cfg), "objective": self.cfg.kind, "method": "cone program (Clarabel)",
             "energy_model": objective_of(self.cfg) if self.cfg.kind == "energy" else None}
        if self.answer is not None:
            d.update(self.answer.to_json(None))
            d["duration_s"] = self.answer.tf
            binding, joint = self.answer.binding
            d.update({"binding": binding, "binding_joint": joint})
            if self.cfg.kind == "time":
                d["tf_min"] = self.answer.tf
        else:
            d.update({"tf": None, "feasible": False})
        d["program"] = self.program
        if self.octic is not None:
            d["best_octic"] = self.octic
        if self.note is not None:
            d["note"] = self.note
        d.update(self.timing.to_json())
        return d


def run(cfg: RunConfig, files: OutputDir, opts) -> OptimalRun:
    robot, jpath = model_and_path(cfg)
    objective = objective_of(cfg)
    duration = cfg.trajectory.tf
    note(f"optimal timing: cone program on {cfg.optimal.intervals} intervals ({objective})")
    t0 = search_clock()
    answer = solve(cfg, robot, jpath, objective, duration)
    search_s = time.perf_counter() - t0
    program = _program_json(answer)
    what = "least time" if objective == "time" else ("least bus energy" if objective == "electrical" else
                                                       "least energy (eq. 5.2)")
    head = (f"trajax {cfg.kind}: {cfg.name} ({robot.name}), optimal timing, {what}"
            + ("" if duration is None else f", tf = {duration:g} s") + f", {cfg.trajectory.samples} samples")
    if not answer.feasible:
        msg = "INFEASIBLE: no timing of this path meets the limits"
        if answer.min_time is not None:
            msg = (f"INFEASIBLE: tf = {duration:g} s is below the least time of this path, "
                   f"{answer.min_time:.6f} s")
        print(head)
        print(f"  {msg}")
        return OptimalRun(cfg, None, program, None, Timing(search_s), msg)
    res = sampled(cfg, robot, jpath, answer.scaling)
    point = Point.of(None, answer.duration, res.summary)
    octic_best = best_octic(cfg, robot, jpath, objective, duration)
    octic = None
    sampled_value = answer.duration if objective == "time" else _energy_of(point, objective)
    if octic_best is not None:
        m, tf, value = octic_best
        octic = {"index_m": m, "tf": tf, "value": value, "above_best_percent": _above(value, sampled_value)}
    title = f"{cfg.name}: optimal timing, {what}, T = {answer.duration:.6f} s"
    report = write_answer(files, cfg, robot, jpath, res, title=title, animation=opts.animation, viewer=opts.viewer,
                          shape=None, tf=answer.duration, scaling=answer.scaling)
    point = point.with_breakdown(report)
    octic_scaling = None if octic_best is None else (octic_best[0], octic_best[1])
    timing_plots.plot_path_speed(files.path("path_speed.png"), answer.scaling, float(jpath.length), octic_scaling,
                                 title=title, unit="" if cfg.route.kind == "joint" else "m")
    if cfg.optimal.joint_jerk_max is not None:
        t = np.linspace(0.0, answer.duration, cfg.trajectory.samples)
        jerk = np.abs(trajectory_jerk(Trajectory(jpath, answer.scaling), t))
        ratio = jerk / np.asarray(cfg.optimal.joint_jerk_max)
        worst = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        program["max_jerk_ratio"] = float(ratio[worst])
        program["max_jerk_joint"] = int(worst[1]) + 1
    program["sampled_minus_program"] = sampled_value - answer.value
    program["sampled_minus_program_relative"] = (sampled_value - answer.value) / abs(answer.value)
    unit = "s" if objective == "time" else "J"
    print(head)
    rows = [("method", "cone program (Clarabel, interior point)"
                       + ("" if answer.global_optimum else ", sequential convex programming: a local optimum")),
            ("duration", f"{answer.duration:.6f} s" + ("" if duration is None else f" (tf = {duration:g} s)")),
            ("energy", f"{point.energy_J:.6f} J (eq. 5.2)"),
            ("electrical energy", f"{point.energy_electrical_J:.6f} J" + ("" if robot.has_drives else
                                                                          " (no drives: the rigid joints' bus)")),
            ("program value", f"{answer.value:.6f} {unit} (sampled - program: "
                              f"{program['sampled_minus_program_relative']:+.2e} relative)"),
            ("max torque ratio", f"{point.max_torque_ratio:.6f} (joint {point.max_torque_joint})"),
            ("max speed ratio", f"{point.max_speed_ratio:.6f} (joint {point.max_speed_joint})"),
            ("feasible", str(point.feasible)),
            ("solve", f"{answer.solve_s:.3f} s ({answer.iterations} cone program(s), set-up {answer.setup_s:.3f} s)")]
    if "max_jerk_ratio" in program:
        rows.append(("max jerk ratio", f"{program['max_jerk_ratio']:.6f} (joint {program['max_jerk_joint']}, "
                                       "the limits of [optimal] joint_jerk_max)"))
    if answer.lower_bound is not None:
        why = "without the jerk limits" if cfg.optimal.joint_jerk_max is not None else "convex relaxation"
        rows.append(("lower bound", f"{answer.lower_bound:.6f} {unit} ({why})"))
    if octic is not None:
        rows.append(("best octic", f"index_m {octic['index_m']:.6f}, {octic['value']:.6f} {unit}: "
                                   f"octic {octic['above_best_percent']:+.1f} % above the best timing of this path"
                                   + (" (the octic is not held to the jerk limits)"
                                      if cfg.optimal.joint_jerk_max is not None else "")))
    print_table(rows)
    return OptimalRun(cfg, point, program, octic, Timing(search_s))


def best_timing_report(cfg: RunConfig, robot, jpath, answer: Point) -> dict | None:
    """Beside an octic energy or time answer: the best timing of the same path at the same duration (energy)
    and the least time, how far the octic lies above them, and one printed line. None where the run does not
    ask for it ([objective] best_timing = false) or the octic answer is infeasible."""
    if not getattr(cfg.objective, "best_timing", False) or not answer.feasible or cfg.optimal is None:
        return None
    objective = objective_of(cfg)
    out = {}
    fastest = solve(cfg, robot, jpath, "time", None)
    if fastest.feasible:
        out["min_time_s"] = fastest.duration
        if cfg.kind == "time":
            out["octic_time_above_percent"] = _above(answer.tf, fastest.duration)
    if cfg.kind == "energy":
        best = solve(cfg, robot, jpath, objective, answer.tf)
        if best.feasible:
            samples = max(cfg.trajectory.samples, COMPARISON_SAMPLES)
            p = Point.of(None, best.duration, sampled(cfg, robot, jpath, best.scaling, samples).summary)
            value = _energy_of(p, objective)
            out.update({"energy_model": objective, "duration_s": best.duration, "energy_J": value,
                        "samples": samples, "program_value": best.value, "global_optimum": best.global_optimum,
                        "octic_above_percent": _above(_energy_of(answer, objective), value)})
            print(f"  best timing: {value:.6f} J at T = {best.duration:.6f} s (least time "
                  f"{out.get('min_time_s', float('nan')):.6f} s): octic {out['octic_above_percent']:+.1f} % above "
                  "the best timing of this path")
    elif fastest.feasible:
        print(f"  best timing: least time {fastest.duration:.6f} s: octic {out['octic_time_above_percent']:+.1f} % "
              "above the best timing of this path")
    out["intervals"] = cfg.optimal.intervals
    return out
