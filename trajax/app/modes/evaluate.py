"""``kind = "evaluate"``: one trajectory at the config's (shape, tf), with all its files.

``[trajectory] evaluator``: "direct" (default: IK and RNEA at every sample) or "path" (the path-dynamics
tables: torques and rates interpolated from tables built once for the route).
"""

from __future__ import annotations

import dataclasses
import time

from trajax.app.config import RunConfig
from trajax.app.modes.common import (Point, Timing, base_result, evaluate_answer, evaluate_answer_path,
                                     least_feasible_tf, least_tf_text, model_and_path, position_limit_note,
                                     print_table, search_clock, write_answer)
from trajax.app.outputs import OutputDir
from trajax.evaluators.path_tables import make_path_evaluator


@dataclasses.dataclass(frozen=True)
class EvaluateRun:
    cfg: RunConfig
    evaluator: str
    point: Point
    timing: Timing
    position_limits: dict | None = None  # the first violation of the joints' position limits, if any
    least_tf: tuple | None = None  # infeasible: (least feasible tf s, its shape parameter) of this move

    def to_json(self) -> dict:
        shape_name = self.cfg.trajectory.shape_name
        extra = {} if self.position_limits is None else {"position_limits": self.position_limits,
                                                         "note": self.position_limits["note"]}
        if self.least_tf is not None:
            extra = {"least_feasible_tf": self.least_tf[0], "least_feasible_tf_shape": self.least_tf[1],
                     "note": f"infeasible at tf = {self.point.tf:g} s: "
                             f"{least_tf_text(self.least_tf, self.cfg.trajectory.shape_name)}"}
        return {**base_result(self.cfg), "objective": "evaluate", "evaluator": self.evaluator,
                **self.point.to_json(shape_name), **self.timing.to_json(), **extra}


def run(cfg: RunConfig, files: OutputDir, opts) -> EvaluateRun:
    traj = cfg.trajectory
    robot, jpath = model_and_path(cfg, limits="report")
    limits = position_limit_note(cfg.robot, jpath)  # evaluate mode still writes the trajectory
    evaluator = "path" if traj.evaluator == "path" else "direct"
    t0 = search_clock()
    if evaluator == "path":
        path_eval = make_path_evaluator(robot, jpath, samples=traj.samples, profile=traj.profile)
        res = evaluate_answer_path(cfg, robot, jpath, path_eval, traj.shape_value, traj.tf)
    else:
        res = evaluate_answer(cfg, robot, jpath, traj.shape_value, traj.tf)
    wall = time.perf_counter() - t0
    point = Point.of(traj.shape, traj.tf, res.summary)
    if limits is not None:
        point = dataclasses.replace(point, feasible=False)
    shape_txt = f"{traj.shape_name} = {traj.shape:g}, " if traj.shape_name else ""
    point = point.with_breakdown(write_answer(files, cfg, robot, jpath, res,
                                              title=f"{cfg.name}: {shape_txt}tf = {traj.tf:g} s",
                                              animation=opts.animation, viewer=opts.viewer,
                                              shape=traj.shape_value, tf=traj.tf))
    print(f"trajax evaluate: {cfg.name} ({robot.name}, {traj.profile} profile, {traj.samples} samples, "
          f"{evaluator} evaluator)")
    rows = [(traj.shape_name, f"{traj.shape:.6f}")] if traj.shape_name else []
    print_table(rows + [
        ("tf", f"{traj.tf:.6f} s"), ("energy", f"{point.energy_J:.6f} J"),
        *([("electrical energy", f"{point.energy_electrical_J:.6f} J (at the drives' bus)")]
          if robot.has_drives else []),
        ("max torque ratio", f"{point.max_torque_ratio:.6f} (joint {point.max_torque_joint})"),
        ("max speed ratio", f"{point.max_speed_ratio:.6f} (joint {point.max_speed_joint})"),
        ("feasible", str(point.feasible)), ("evaluation", f"{wall:.3f} s (incl. compile)"),
    ])
    least = None
    if limits is not None:
        print(f"  INFEASIBLE: {limits['note']}")
    elif not point.feasible and bool(res.summary.ok):  # a limit exceeded: too short a tf, or none works
        least = least_feasible_tf(cfg, robot, jpath, path_eval if evaluator == "path" else None)
        print(f"  INFEASIBLE at tf = {traj.tf:g} s: {least_tf_text(least, traj.shape_name)}")
    return EvaluateRun(cfg, evaluator, point, Timing(search_s=wall), limits, least)
