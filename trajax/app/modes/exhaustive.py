"""``kind = "exhaustive"``: the thesis's validation search (section 6.1.1): every index_m from 35/24 to 35/16
with a fixed step (1e-6: 729,167 trajectories) at the config's tf, in batched chunks.

Files: exhaustive.npz, exhaustive.png, and of the best point trajectory.csv, torques_speeds.png and
animation.gif (about 1-2 s; ``--no-animation`` skips it).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from trajax.app import plots
from trajax.app.config import RunConfig
from trajax.app.modes.common import (Point, Timing, base_result, evaluate_answer, model_and_path, print_table,
                                     route_text, search_clock, write_answer)
from trajax.app.outputs import OutputDir, write_npz
from trajax.app.progress import Progress, stage
from trajax.evaluators.dense_grid import grid_chunk
from trajax.evaluators.population import make_grid_evaluator, make_population_evaluator, resolve_evaluator
from trajax.exact import EXHAUSTIVE_TOTALS, default_exhaustive_grid, exhaustive_search

UNITS = {"energy": "J", "ratio": ""}


@dataclasses.dataclass(frozen=True)
class ExhaustiveRun:
    cfg: RunConfig
    evaluator: str
    trajectories: int
    rate: float  # trajectories/s of the search
    not_ok: int
    feasible_count: int
    best_value: float | None
    answer: Point | None
    timing: Timing

    def to_json(self) -> dict:
        spec = self.cfg.objective
        d = {**base_result(self.cfg), "objective": spec.target, "evaluator": self.evaluator,
             "tf": self.cfg.trajectory.tf, "step": spec.step, "trajectories": self.trajectories,
             "trajectories_per_s": self.rate, "not_ok": self.not_ok, "feasible_count": self.feasible_count,
             **self.timing.to_json()}
        if self.answer is None:
            d.update({"index_m": None, "best_value": None, "feasible": False,
                      "note": "no feasible trajectory on the grid" if spec.target == "energy" else
                              "no trajectory without unreachable or non-finite samples"})
        else:
            d.update({"best_value": self.best_value, **self.answer.to_json()})
        return d


def run(cfg: RunConfig, files: OutputDir, opts) -> ExhaustiveRun:
    spec, traj = cfg.objective, cfg.trajectory
    robot, jpath = model_and_path(cfg)
    evaluator = resolve_evaluator(traj.evaluator, "exhaustive")
    t0 = time.perf_counter()  # the search "with compile": the tables, the chunk program, the evaluation
    stage(f"exhaustive: the {evaluator} evaluator's program (tables and compile) for the index_m grid")
    chunk = spec.chunk
    if evaluator == "path":  # the grid is dense and sorted: one polynomial per block of neighbours
        population_eval = make_grid_evaluator(robot, jpath, target=spec.target, samples=traj.samples,
                                              profile=traj.profile)
        chunk = chunk or grid_chunk(robot, traj.profile)
    else:
        population_eval = make_population_evaluator(robot, jpath, samples=traj.samples, profile=traj.profile,
                                                    evaluator=evaluator, kernel="window",  # the grid is sorted
                                                    totals=EXHAUSTIVE_TOTALS[spec.target])
    grid = default_exhaustive_grid(spec.step)
    bar = Progress(f"exhaustive ({spec.target}, tf = {traj.tf:g} s)", grid.size)
    def started():  # search_s, res.seconds and the bar's rate count from there
        bar.start()
        search_clock()

    res = exhaustive_search(population_eval, grid, traj.tf, chunk=chunk, target=spec.target, on_progress=bar,
                            on_start=started)
    bar.close()
    search_s = time.perf_counter() - t0
    ok = np.isfinite(res.values)
    answer_res = None if res.best_index < 0 else evaluate_answer(cfg, robot, jpath, res.best_index_m, traj.tf)
    answer = None if answer_res is None else Point.of(res.best_index_m, traj.tf, answer_res.summary)
    write_npz(files.path("exhaustive.npz"), index_m=res.index_m, values=res.values, feasible=res.feasible, ok=ok,
              target=np.array(spec.target), tf=np.array(traj.tf), config=np.array(cfg.source))
    if np.any(ok):
        plots.plot_exhaustive(files.path("exhaustive.png"), res.index_m[ok], res.values[ok], res.best_index_m,
                              res.best_value, ylabel="energy (J)" if spec.target == "energy" else "max ratio r",
                              title=f"{cfg.name}: exhaustive search over index_m at tf = {traj.tf:g} s\n"
                                    f"{route_text(cfg)}, {cfg.robot.name}")
    if answer_res is not None:
        answer = answer.with_breakdown(write_answer(
            files, cfg, robot, jpath, answer_res, title=f"{cfg.name}: exhaustive best index_m = "
            f"{res.best_index_m:.6f}", animation=opts.animation, viewer=opts.viewer,
            shape=res.best_index_m, tf=traj.tf))
    print(f"trajax exhaustive: {cfg.name} ({robot.name}), target {spec.target}, tf = {traj.tf:g} s, "
          f"{grid.size:,} trajectories of {traj.samples} samples ({evaluator} evaluator)")
    unit = f" {UNITS[spec.target]}" if UNITS[spec.target] else ""
    name = "energy" if spec.target == "energy" else "max ratio r"
    print_table([("best index_m", "none" if answer is None else f"{res.best_index_m:.6f}"),
                 (f"best {name}", "—" if answer is None else f"{res.best_value:.6f}{unit}"),
                 ("feasible", f"{int(np.sum(res.feasible)):,} of {grid.size:,}"),
                 ("search", f"{res.seconds:.2f} s ({res.rate:,.0f} trajectories/s); with compile "
                            f"{search_s:.2f} s")])
    return ExhaustiveRun(cfg, evaluator, int(grid.size), res.rate, int(np.sum(~ok)), int(np.sum(res.feasible)),
                         None if answer is None else res.best_value, answer, Timing(search_s=res.seconds,
                                                                                    compile_s=search_s - res.seconds))
