"""``kind = "energy"`` (minimum energy at a given tf, thesis section 5.3) and ``kind = "time"`` (minimum travel
time under the limits by GA + successive bisection, section 5.4), with ``method = "exact"`` (all 2^20 genomes),
``[polish]`` (gradient polishing of the GA's index_m) and ``certify`` (the GA's gaps to the exact optimum).

Both run the binary GA of ``trajax.optimisers.ga`` as one compiled ``lax.while_loop`` whose population
evaluation is one batched call; the bisection calls that same compiled program at each tf (tf is traced).

One answer is reported everywhere (console headline, result.json, trajectory.csv, torques_speeds.png, the
perturbation block, search_time.png's best feasible tf): the polished point when polishing found a feasible,
better one, else the GA's. The GA's point is reported beside it as ``ga_answer``.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from trajax.app import plots
from trajax.app.config import RunConfig
from trajax.app.modes.common import (Point, Timing, base_result, evaluate_answer, least_feasible_tf,
                                     least_tf_text, model_and_path, note, print_table, search_clock,
                                     write_answer)
from trajax.app.modes.optimal import best_timing_report
from trajax.app.outputs import OutputDir
from trajax.app.progress import Progress, stage
from trajax.evaluators.path_tables import PathEvaluator, tables_robot
from trajax.evaluators.population import make_population_evaluator, resolve_evaluator
from trajax.exact import (NoFeasibleTrajectory, TF_MARGIN, certificate, exact_min_energy, exact_min_time,
                          exhaustive_search, genome_grid)
from trajax.optimisers.bisection import to_bisection_result
from trajax.optimisers.polish import polish_energy, polish_time
from trajax.optimisers.trajectory_ga import compile_ga_bisection, ga_search, route_tables
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN

LEAST_VIOLATING_BITS = 14  # exact method, no feasible genome: the least-violating point on 2^14 genomes
PERTURBATION = 1e-3  # index_m and s steps of the perturbation block (thesis Tables 6.7, 6.8)


@dataclasses.dataclass(frozen=True)
class GARun:
    """One GA run: its length and convergence history (energy J or max ratio r per generation)."""

    generations: int
    evaluations: int
    converged: bool
    history_best: list
    history_mean: list

    @classmethod
    def of(cls, res, generations=None, evaluations=None) -> "GARun":
        """From a ``GAResult``, or from one call's ``GATrace`` of a compiled bisection with that call's
        generations and evaluations."""
        generations = int(res.generations if generations is None else generations)
        evaluations = int(res.evaluations if evaluations is None else evaluations)
        g = max(generations, 1)
        return cls(generations, evaluations, bool(res.converged),
                   np.asarray(res.history_best)[:g].tolist(), np.asarray(res.history_mean)[:g].tolist())


@dataclasses.dataclass(frozen=True)
class Polished:
    """[polish]: the GA's index_m refined by gradient steps; ``used`` when feasible and better."""

    steps: int
    index_m: float
    tf: float
    value: float  # energy J (energy) or tf s (time)
    ga_index_m: float
    ga_tf: float
    ga_value: float
    used: bool
    seconds: float

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["wall_s"] = d.pop("seconds")
        return d


@dataclasses.dataclass(frozen=True)
class OptimiseRun:
    """The result of an energy or time run. ``answer`` is the reported point (None: none exists)."""

    cfg: RunConfig
    method: str  # "ga", "ga-bisection" or "exact"
    evaluator: str
    answer: Point | None
    answer_source: str  # "ga", "polish", "exact", "least-violating" or "none"
    timing: Timing
    ga_answer: Point | None = None  # the GA's own point (beside the polished answer)
    ga: GARun | None = None  # energy: the GA run; time: the GA run behind the answer (its convergence)
    ga_totals: dict | None = None  # time: generations, evaluations and GA runs over the whole bisection
    bisection: dict | None = None  # time: criterion, steps, doubled, history
    perturbation: dict | None = None  # time: ratios around the answer
    polish: Polished | None = None
    exact: dict | None = None
    certificate: dict | None = None
    note: str | None = None
    best_timing: dict | None = None  # the best timing of the same path (trajax.timing), beside the octic

    def to_json(self) -> dict:
        cfg, a = self.cfg, self.answer
        d = {**base_result(cfg), "objective": cfg.kind, "method": self.method, "evaluator": self.evaluator,
             "answer": self.answer_source}
        if a is not None:
            d.update(a.to_json())
            binding, joint = a.binding
            d.update({"binding": binding, "binding_joint": joint})
            if cfg.kind == "time":
                d["tf_min"] = a.tf
            if not a.feasible:
                d["violation"] = a.ratio - 1.0  # max ratio r - 1 > 0
        else:
            d.update({"index_m": None, "tf": None, "feasible": False})
        if self.ga_answer is not None:
            d["ga_answer"] = self.ga_answer.to_json()
            if cfg.kind == "time":
                d["ga_answer"]["tf_min"] = self.ga_answer.tf
        if cfg.ga is not None and self.method != "exact":
            d["seed"] = cfg.ga.seed
            d["ga"] = cfg.ga.to_json(cfg.kind)
        if cfg.kind == "time":
            spec = cfg.objective
            d["settings"] = {"tf_hi": spec.tf_hi, "tf_lo": spec.tf_lo, "tol_tf": spec.tol_tf, "tol_r": spec.tol_r,
                             "max_steps": spec.max_steps, "tf_max_cap": spec.tf_max_cap,
                             "generations": spec.generations}
        if self.ga is not None:
            if cfg.kind == "energy":
                d.update({"generations": self.ga.generations, "evaluations": self.ga.evaluations,
                          "converged": self.ga.converged, "history_best": self.ga.history_best,
                          "history_mean": self.ga.history_mean})
            else:
                d["convergence"] = {"tf": self.ga_answer.tf if self.ga_answer else None,
                                    **dataclasses.asdict(self.ga)}
        if self.ga_totals is not None:
            d.update(self.ga_totals)
        if self.bisection is not None:
            d.update(self.bisection)
        if self.perturbation is not None:
            d["perturbation"] = self.perturbation
        if self.polish is not None:
            d["polish"] = self.polish.to_json()
        if self.exact is not None:
            d["exact"] = self.exact
        if self.certificate is not None:
            d["certificate"] = self.certificate
        if self.note is not None:
            d["note"] = self.note
        if self.best_timing is not None:
            d["best_timing"] = self.best_timing
        d.update(self.timing.to_json())
        return d


def compile_search(cfg: RunConfig, robot, jpath, objective: str, evaluator: str):
    """The GA search for this run, compiled before the timed calls.

    Returns (call(key, tf, max_generations) -> GAResult, compile seconds). ``ga_search`` is a module-level
    jitted function, so the compiled program is shared by every run in the process with the same settings;
    the warm-up call runs zero generations (its time, the compile seconds, includes one population
    evaluation, a few milliseconds).
    """
    dtype = robot.mass.dtype
    static = dict(objective=objective, ga_cfg=cfg.ga.config, samples=cfg.trajectory.samples,
                  profile=cfg.trajectory.profile, evaluator=evaluator)

    def call(key, tf, max_generations):
        return ga_search(robot, jpath, key, jnp.asarray(tf, dtype), jnp.asarray(max_generations, jnp.int32),
                         **static)

    stage(f"compiling the GA search ({cfg.ga.config.population} trajectories per generation, {evaluator} "
          "evaluator; loaded from the cache when compiled before)")
    t0 = time.perf_counter()
    jax.block_until_ready(call(jax.random.PRNGKey(0), 1.0, 0))
    return call, time.perf_counter() - t0


def _path(cfg, robot, jpath):
    """The path evaluator on the tables the GA searched (built once per run: ``route_tables``)."""
    stage("path-dynamics tables of the route")
    return PathEvaluator(route_tables(robot, jpath), robot, cfg.trajectory.samples, cfg.trajectory.profile)


def _exact(cfg, path, tf=None):
    """The exact optimum (ExactResult), or the library's reason (str) when no genome is feasible."""
    stage(f"exact: the objective on all 2^{cfg.ga.config.bits} genomes")
    bar = Progress(f"exact min {'energy' if cfg.kind == 'energy' else 'time'}")
    bits = cfg.ga.config.bits  # the GA's genome grid: [ga] bits (default 20)
    try:
        if cfg.kind == "energy":
            return exact_min_energy(path, tf, bits=bits, on_progress=bar, energy=_energy_model(cfg))
        return exact_min_time(path, bits=bits, on_progress=bar)
    except NoFeasibleTrajectory as exc:  # an answer, reported as such
        return str(exc)
    finally:
        bar.close()


def _exact_fields(ex) -> dict:
    return {"index_m": ex.index_m, "tf": ex.tf, "value": ex.value, "grid_index": ex.grid_index,
            "grid_index_m": ex.grid_index_m, "grid_value": ex.grid_value, "bits": ex.bits}


def _title(cfg, p: Point, what: str) -> str:
    return f"{cfg.name}: {what} index_m = {p.shape:.6f}, tf = {p.tf:.6f} s"


def run(cfg: RunConfig, files: OutputDir, opts) -> OptimiseRun:
    robot, jpath = model_and_path(cfg)
    evaluator = resolve_evaluator(cfg.trajectory.evaluator, cfg.kind)
    if cfg.objective.method == "exact":
        result = _run_exact(cfg, robot, jpath, evaluator)
    elif cfg.kind == "energy":
        result = _run_energy(cfg, robot, jpath, evaluator, files)
    else:
        result = _run_time(cfg, robot, jpath, evaluator, files)
    if result.answer is not None and result.answer.shape is not None:
        answer = evaluate_answer(cfg, robot, jpath, result.answer.shape, result.answer.tf)
        what = {"polish": "polished", "least-violating": "least-violating"}.get(result.answer_source, "")
        report = write_answer(files, cfg, robot, jpath, answer,
                              title=_title(cfg, result.answer, what).replace(":  ", ": "), animation=opts.animation,
                              viewer=opts.viewer, shape=result.answer.shape, tf=result.answer.tf)
        result = dataclasses.replace(result, answer=result.answer.with_breakdown(report),
                                     best_timing=best_timing_report(cfg, robot, jpath, result.answer))
    return result


def _energy_model(cfg) -> str:
    """What an energy run minimises: "thesis" (eq. 5.2) or "electrical" (E_elec); "thesis" for time runs."""
    return getattr(cfg.objective, "energy", "thesis") if cfg.kind == "energy" else "thesis"


def _polish(cfg, robot, jpath, path, ga: Point):
    """[polish] steps > 0 and a feasible GA answer: (Polished, the polished Point or None)."""
    steps = cfg.polish.steps
    if steps == 0 or not ga.feasible:
        return None, None
    samples, profile = cfg.trajectory.samples, cfg.trajectory.profile
    stage(f"polish: {steps} gradient steps from the GA's index_m")
    t0 = time.perf_counter()
    x0 = jnp.asarray(ga.shape, jnp.float64)
    limits = tables_robot(robot)  # robots of one joint count share the polish programs
    if cfg.kind == "energy":
        pol = polish_energy(path.tables, limits, x0, jnp.asarray(cfg.trajectory.tf, jnp.float64), samples=samples,
                            profile=profile, energy=_energy_model(cfg), steps=steps)
    else:
        pol = polish_time(path.tables, limits, x0, samples=samples, profile=profile, steps=steps)
    x = float(pol.x)
    new_tf = cfg.trajectory.tf if cfg.kind == "energy" else float(pol.value) * (1.0 + TF_MARGIN)
    point = Point.of(x, new_tf, evaluate_answer(cfg, robot, jpath, x, new_tf).summary)
    ga_value = ga.energy(_energy_model(cfg)) if cfg.kind == "energy" else ga.tf
    new_value = point.energy(_energy_model(cfg)) if cfg.kind == "energy" else new_tf
    better = point.feasible and new_value <= ga_value
    rec = Polished(steps, x, new_tf, new_value, ga.shape, ga.tf, ga_value, bool(better), time.perf_counter() - t0)
    return rec, point


def _print_polish_and_certificate(kind: str, polished: Polished | None, cert: dict | None) -> None:
    """The polish's and the certificate's lines, under the run's header."""
    if polished is not None:
        word = "energy" if kind == "energy" else "tf"
        print(f"  polish ({polished.steps} gradient steps): index_m {polished.ga_index_m:.9f} -> "
              f"{polished.index_m:.9f}, {word} {polished.ga_value:.9f} -> {polished.value:.9f}"
              + (" (the answer)" if polished.used else " (kept the GA answer)"))
    if cert is not None and "exact" in cert:
        ex, gaps = cert["exact"], cert["ga_gaps"]
        print(f"  certificate: exact index_m {ex['index_m']:.9f}, value {ex['value']:.9f}; GA gaps: "
              f"index_m {gaps['index_m_gap']:+.3e}, tf {gaps['tf_gap']:+.3e} s, value {gaps['value_gap']:+.3e}")


def _certify(cfg, path, ga: Point):
    if not cfg.objective.certify:
        return None
    ex = _exact(cfg, path, cfg.trajectory.tf)
    if isinstance(ex, str):
        return {"note": ex}
    value = ga.energy(_energy_model(cfg)) if cfg.kind == "energy" else ga.tf
    cert = certificate(ex, ga.shape, ga.tf, value)
    return {"exact": _exact_fields(ex), "ga_gaps": dict(cert._asdict())}


def _answer(ga: Point, polished: Polished | None, point: Point | None) -> tuple[Point, str]:
    if polished is not None and polished.used:
        return point, "polish"
    return ga, "ga"


def _beside(label: str, answer: Point, ga: Point, fmt, value) -> str:
    """``answer's value (GA: ga's value)`` when they differ."""
    a, g = value(answer), value(ga)
    return fmt(a) + ("" if answer is ga else f"  ({label} {fmt(g)})")


def _run_energy(cfg, robot, jpath, evaluator, files) -> OptimiseRun:
    tf = cfg.trajectory.tf
    objective = "energy_electrical" if _energy_model(cfg) == "electrical" else "energy"
    call, compile_s = compile_search(cfg, robot, jpath, objective, evaluator)
    stage(f"GA search at tf = {tf:g} s: up to {cfg.ga.config.max_generations} generations (one compiled call)")
    t0 = search_clock()
    res = jax.block_until_ready(call(jax.random.PRNGKey(cfg.ga.seed), tf, cfg.ga.config.max_generations))
    search_s = time.perf_counter() - t0
    ga_run = GARun.of(res)
    ga = Point.of(float(res.best_index_m), tf, evaluate_answer(cfg, robot, jpath, float(res.best_index_m), tf).summary)
    plots.plot_convergence(files.path("convergence.png"), np.asarray(ga_run.history_best),
                           np.asarray(ga_run.history_mean), ylabel="energy (J)",
                           title=f"{cfg.name}: GA, minimum energy at tf = {tf:g} s")
    need_path = (cfg.polish.steps > 0 and ga.feasible) or cfg.objective.certify
    path = _path(cfg, robot, jpath) if need_path else None
    polished, ppoint = _polish(cfg, robot, jpath, path, ga) if path is not None else (None, None)
    answer, source = _answer(ga, polished, ppoint)
    cert = _certify(cfg, path, ga) if path is not None else None
    msg = None
    if not answer.feasible:
        least = least_feasible_tf(cfg, robot, jpath, path)
        msg = (f"INFEASIBLE: no feasible trajectory at tf = {tf:g} s "
               f"({least_tf_text(least, cfg.trajectory.shape_name)}); the answer is the least-violating one "
               f"(max ratio r = {answer.ratio:.4f})")
    print(f"trajax energy: {cfg.name} ({robot.name}), tf = {tf:g} s, {cfg.trajectory.samples} samples, "
          f"{evaluator} evaluator")
    _print_polish_and_certificate(cfg.kind, polished, cert)
    if msg:
        print(f"  {msg}")
    ga_label = "GA"
    print_table([
        ("method", "binary GA (thesis 3.1.1), one compiled while_loop, batched population"
                   + (" + gradient polish" if source == "polish" else "")),
        ("index_m", _beside(ga_label, answer, ga, lambda v: f"{v:.6f}", lambda p: p.shape)),
        ("energy", _beside(ga_label, answer, ga, lambda v: f"{v:.6f} J", lambda p: p.energy_J)
         + ("" if _energy_model(cfg) == "thesis" else "  (eq. 5.2)")),
        *([("electrical energy", _beside(ga_label, answer, ga, lambda v: f"{v:.6f} J",
                                         lambda p: p.energy_electrical_J)
            + ("  (minimised)" if _energy_model(cfg) == "electrical" else "  (at the drives' bus)"))]
          if robot.has_drives else []),
        ("max torque ratio", f"{answer.max_torque_ratio:.6f} (joint {answer.max_torque_joint})"),
        ("max speed ratio", f"{answer.max_speed_ratio:.6f} (joint {answer.max_speed_joint})"),
        ("feasible", str(answer.feasible)),
        ("generations", f"{ga_run.generations} ({'converged' if ga_run.converged else 'max_generations'})"),
        ("evaluations", str(ga_run.evaluations)),
        ("GA search", f"{search_s:.3f} s (+ {compile_s:.2f} s compile)"),
    ])
    return OptimiseRun(cfg, "ga", evaluator, answer, source, Timing(search_s, compile_s),
                       ga_answer=ga if source != "ga" else None, ga=ga_run, polish=polished, certificate=cert,
                       note=msg)


def _run_time(cfg, robot, jpath, evaluator, files) -> OptimiseRun:
    """GA + bisection as one compiled program (``compile_ga_bisection``: no Python dispatch per GA call or
    generation; the same answers and history as the Python ``bisect_min_time`` loop, tests/test_optimise.py)."""
    spec = cfg.objective
    key = jax.random.PRNGKey(cfg.ga.seed)
    stage(f"compiling the GA + bisection ({cfg.ga.config.population} trajectories per generation, up to "
          f"{spec.max_steps} bisection steps; loaded from the cache when compiled before)")
    run_search, compile_s = compile_ga_bisection(
        robot, jpath, key, spec.tf_hi, tf_lo=spec.tf_lo, tol_tf=spec.tol_tf, tol_r=spec.tol_r,
        max_steps=spec.max_steps, tf_max_cap=spec.tf_max_cap, generations=spec.generations,
        ga_cfg=cfg.ga.config, samples=cfg.trajectory.samples, profile=cfg.trajectory.profile, evaluator=evaluator)
    stage(f"GA + bisection on tf in [{spec.tf_lo:g}, {spec.tf_hi:g}] s: up to {spec.max_steps} steps of up to "
          f"{spec.generations} generations (one compiled call)")
    t0 = search_clock()
    compiled = jax.block_until_ready(run_search())
    search_s = time.perf_counter() - t0
    bis = to_bisection_result(compiled)
    calls = int(compiled.calls)
    # the GA run behind the answer: the last call at the answer's tf that returned its index_m
    behind = next((i for i in reversed(range(calls)) if bis.history[i].tf == bis.tf
                   and bis.history[i].index_m == bis.index_m), calls - 1)
    trace = jax.tree_util.tree_map(lambda a: a[behind], compiled.h_trace)
    ga_run = GARun.of(trace, compiled.h_generations[behind], compiled.h_evaluations[behind])
    ga = Point.of(bis.index_m, bis.tf, evaluate_answer(cfg, robot, jpath, bis.index_m, bis.tf).summary)
    ga_feasible = bool(bis.feasible and ga.feasible)
    if ga.feasible != ga_feasible:
        ga = dataclasses.replace(ga, feasible=ga_feasible)
    need_path = (cfg.polish.steps > 0 and ga.feasible) or spec.certify
    path = _path(cfg, robot, jpath) if need_path else None
    polished, ppoint = _polish(cfg, robot, jpath, path, ga) if path is not None else (None, None)
    answer, source = _answer(ga, polished, ppoint)
    cert = _certify(cfg, path, ga) if path is not None else None

    # the perturbation block (thesis Tables 6.7, 6.8) around the answer, on the search's evaluator
    stage("the perturbation block around the answer")
    population_eval = make_population_evaluator(robot, jpath, samples=cfg.trajectory.samples,
                                                profile=cfg.trajectory.profile, evaluator=evaluator)
    d = PERTURBATION
    pairs = [(min(answer.shape + d, INDEX_M_MAX), answer.tf), (max(answer.shape - d, INDEX_M_MIN), answer.tf),
             (answer.shape, answer.tf + d), (answer.shape, answer.tf - d)]
    s = population_eval(jnp.asarray([p[0] for p in pairs]), jnp.asarray([p[1] for p in pairs]))
    perturb = {}
    for i, (name, (m, t)) in enumerate(zip(("index_m_plus", "index_m_minus", "tf_plus", "tf_minus"), pairs)):
        if m == answer.shape and t == answer.tf:  # index_m at a bound of its range: no step that way
            side = "upper" if name == "index_m_plus" else "lower"
            perturb[name] = {"note": f"the answer's index_m is at the {side} bound of its range"}
        else:
            perturb[name] = Point.of(m, t, s, i).to_json()

    history = [dict(step._asdict()) for step in bis.history]
    steps = [{"tf": h["tf"], "ratio": h["r"], "feasible": h["feasible"], "tf_lo": h["tf_lo"], "tf_hi": h["tf_hi"],
              "phase": h["phase"]} for h in history]
    # the polished answer is starred beside the steps (not a step), so that its best feasible tf is the answer
    plots.plot_search_time(files.path("search_time.png"), steps,
                           {"tf": answer.tf, "ratio": answer.ratio} if source == "polish" else None)
    plots.plot_convergence(files.path("convergence.png"), np.asarray(ga_run.history_best),
                           np.asarray(ga_run.history_mean), ylabel="max ratio r",
                           title=f"{cfg.name}: GA at tf = {bis.tf:.6f} s (the run behind the GA answer)")
    msg = None
    if bis.doubled:
        msg = f"the initial tf was infeasible and was doubled {bis.doubled} time(s)"
    if not bis.feasible:
        msg = f"INFEASIBLE: no feasible travel time up to tf_max_cap = {spec.tf_max_cap} s"
    totals = {"generations": int(np.sum(np.asarray(compiled.h_generations)[:calls])),
              "evaluations": int(np.sum(np.asarray(compiled.h_evaluations)[:calls])), "ga_runs": calls}
    bisection = {"ga_bisection_ratio": bis.ratio, "criterion": bis.criterion, "doubled": bis.doubled,
                 "bisection_steps": bis.steps, "bisection": history}

    print(f"trajax time: {cfg.name} ({robot.name}), {cfg.trajectory.samples} samples, {evaluator} evaluator, "
          f"bracket [{spec.tf_lo:g}, {spec.tf_hi:g}] s")
    _print_polish_and_certificate(cfg.kind, polished, cert)
    if not answer.feasible:
        print(f"  {msg}")
    binding, joint = answer.binding
    label = "GA + bisection"
    rows = [("method", "GA + successive bisection (thesis 5.4)" + (" + gradient polish" if source == "polish" else "")),
            ("index_m", _beside(label, answer, ga, lambda v: f"{v:.6f}", lambda p: p.shape)),
            ("tf_min", _beside(label, answer, ga, lambda v: f"{v:.6f} s", lambda p: p.tf)),
            ("max ratio r", f"{answer.ratio:.6f} ({binding}, joint {joint})"),
            ("energy", f"{answer.energy_J:.6f} J"), ("feasible", str(answer.feasible)),
            ("stopped by", f"{bis.criterion} after {bis.steps} bisection steps (GA calls: the initial tf"
                           + (f", {bis.doubled} doubling(s)" if bis.doubled else "") + f" and the {bis.steps} steps)"),
            ("GA runs", f"{calls} ({totals['generations']} generations, {totals['evaluations']} evaluations)"),
            ("GA search", f"{search_s:.3f} s (+ {compile_s:.2f} s compile)"),
            ("perturbed answer", "max ratio r at")]
    for name, p in perturb.items():
        rows.append((f"  {name}", p["note"] if "note" in p else
                     f"index_m {p['index_m']:.6f}, tf {p['tf']:.6f} s: r = {p['ratio']:.6f}"))
    print_table(rows)
    return OptimiseRun(cfg, "ga-bisection", evaluator, answer, source, Timing(search_s, compile_s),
                       ga_answer=ga if source != "ga" else None, ga=ga_run, ga_totals=totals, bisection=bisection,
                       perturbation=perturb, polish=polished, certificate=cert, note=msg)


def _run_exact(cfg, robot, jpath, evaluator) -> OptimiseRun:
    """method = "exact": the objective on all 2^bits genomes of the GA's grid (its whole search space), the best
    refined between its grid neighbours. No feasible genome: the least-violating point (smallest max ratio r on
    a 2^14-point genome grid at tf; for time, at tf_max_cap) is the answer, with ``"feasible": false``."""
    t0 = search_clock()
    path = _path(cfg, robot, jpath)
    ex = _exact(cfg, path, cfg.trajectory.tf)
    if not isinstance(ex, str):
        point = Point.of(ex.index_m, ex.tf, evaluate_answer(cfg, robot, jpath, ex.index_m, ex.tf).summary)
        search_s = time.perf_counter() - t0
        print(f"trajax {cfg.kind} (exact over 2^{ex.bits} genomes): {cfg.name}")
        print_table([("index_m", f"{ex.index_m:.9f}"),
                     ("tf" if cfg.kind == "energy" else "tf_min", f"{ex.tf:.9f} s"),
                     ("energy", f"{point.energy_J:.9f} J"),
                     *([("electrical energy", f"{point.energy_electrical_J:.9f} J (at the drives' bus)")]
                       if robot.has_drives else []),
                     ("max torque ratio", f"{point.max_torque_ratio:.9f} (joint {point.max_torque_joint})"),
                     ("max speed ratio", f"{point.max_speed_ratio:.9f} (joint {point.max_speed_joint})"),
                     ("feasible", str(point.feasible)), ("exact search", f"{search_s:.2f} s (incl. compile)")])
        return OptimiseRun(cfg, "exact", "path", point, "exact", Timing(search_s), exact=_exact_fields(ex))
    # no feasible genome: an answer too
    tf = cfg.trajectory.tf if cfg.kind == "energy" else cfg.objective.tf_max_cap
    grid = genome_grid(LEAST_VIOLATING_BITS)
    note("exact: no feasible genome; looking for the least-violating one "
         f"({grid.size:,} genomes at tf = {tf:g} s)")
    scan = exhaustive_search(path, grid, tf, target="ratio")
    search_s = time.perf_counter() - t0
    point = None
    if scan.best_index >= 0:
        point = Point.of(scan.best_index_m, tf,
                         evaluate_answer(cfg, robot, jpath, scan.best_index_m, tf).summary)
        msg = (f"INFEASIBLE: {ex}; the answer is the least-violating trajectory on {grid.size:,} genomes at "
               f"tf = {tf:g} s (max ratio r = {point.ratio:.6f}, violation {point.ratio - 1.0:.6f})")
        if cfg.kind == "energy":
            msg += f"; {least_tf_text(least_feasible_tf(cfg, robot, jpath, path), cfg.trajectory.shape_name)}"
    else:
        msg = f"INFEASIBLE: {ex}; no trajectory without unreachable or non-finite samples"
    print(f"trajax {cfg.kind} (exact): {cfg.name}")
    print(f"  {msg}")
    rows = [("feasible", "False"), ("exact search", f"{search_s:.2f} s (incl. compile)")]
    if point is not None:
        rows[:0] = [("least-violating index_m", f"{point.shape:.9f}"), ("tf", f"{tf:.9f} s"),
                    ("max ratio r", f"{point.ratio:.9f}")]
    print_table(rows)
    extra = {"violation": None if point is None else point.ratio - 1.0, "least_violating_genomes": int(grid.size)}
    return OptimiseRun(cfg, "exact", "path", point, "least-violating" if point else "none", Timing(search_s),
                       exact=extra, note=msg)
