"""A config with ``[[moves]]``: a work cycle of rest-to-rest moves (``trajax.cycle``), for every kind that
runs cycles.

* ``evaluate``: each move at its own (index_m, tf).
* ``time``: the minimum cycle time, sum_k min over index_m of tf_min_k plus the dwells, by the thesis's GA +
  bisection per move (default) or ``method = "exact"`` (closed-form tf_min over all 2^20 genomes per move).
* ``energy``: the least energy at ``[trajectory] cycle_time`` T (motion time): ``method = "exact"`` (tables
  E_k*(t) and a min-plus convolution, then the polish keeping sum t_k = T) or the GA over the cycle
  genome (default); the optimality (KKT) condition is reported, and the energy saved against an equal split
  of T at the middle of the index_m range. T below the minimum cycle time: ``feasible: false``.
* ``sweep``: the E*(T) curve from the minimum cycle time to ``[sweep] cycle_time_max`` (cycle_energy.png).

Files: result.json (totals and a per-move table); for evaluate / time / energy: trajectory.csv (the whole
cycle: a ``move`` column, continuous time with the dwells as rests), torques_speeds.png (move boundaries
marked), animation.gif; for sweep: cycle_energy.png. Under the thesis's objective (eq. 5.2) a dwell costs no
energy; under the drive model (a robot with drives) it costs the copper loss of holding the end configuration
against gravity (``trajax.cycle.holding``), reported per move and in the electrical totals; the CSV's dwell
row carries the holding torque and bus power.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from trajax import cycle as C
from trajax.app import exports, plots
from trajax.app.errors import ConfigError, config_key
from trajax.app.modes.common import (InfeasibleMove, Point, dtype_of, evaluate_answer, position_limit_note,
                                     print_table, search_clock, torque_label, write_animation)
from trajax.app.modes.optimal import COMPARISON_SAMPLES, sampled
from trajax.app.outputs import device_description
from trajax.app.progress import stage
from trajax.app.viewer import cycle_segments, write_run_viewer
from trajax.errors import TrajaxError
from trajax.compiled import check_route_reachable, numerical_ik_path
from trajax.joint_path import closed_form_path, joint_line_path, joint_spline_path
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.route import Branch, make_route, rotation_log, rpy_to_matrix
from trajax.timing import optimal_cycle
from trajax.waypoints import make_waypoint_route

INDEX_M_MID = 0.5 * (INDEX_M_MIN + INDEX_M_MAX)


def build_paths(cfg):
    """The moves' joint paths (float64), each continued from the previous end; a gap or a jump is a
    ConfigError naming the move."""
    robot = cfg.robot
    stage(f"cycle: the joint paths of {len(cfg.moves)} moves (IK along each line, continued from the last)")
    paths, prev_q = [], None
    for mv in cfg.moves:
        with config_key(mv.label):
            if mv.kind in ("waypoints", "joint_waypoints"):
                path = _waypoint_move(robot, mv, prev_q)
            elif mv.kind == "joint":
                q0 = None if mv.q_start_deg is None else np.radians(mv.q_start_deg)
                if prev_q is not None and q0 is not None:
                    gap = float(np.max(np.abs(C.wrapped(q0 - prev_q))))
                    if gap > C.MEET_Q_TOL:
                        raise ConfigError(f"{mv.label}.q_start_deg: a jump of {np.degrees(gap):.6g} deg from where "
                                          f"move {mv.number - 1} ends (leave it out to start there)")
                path = joint_line_path(robot, prev_q if q0 is None else q0, np.radians(mv.q_end_deg))
            elif prev_q is None:
                route = make_route(mv.start, mv.end, mv.rpy_deg, mv.rpy_deg_end)
                if robot.ik_family == "puma":
                    check_route_reachable(robot, route)
                    path = closed_form_path(robot, route, mv.branch or Branch())
                else:
                    seed = None if mv.q_seed_deg is None else np.radians(mv.q_seed_deg)
                    path = numerical_ik_path(robot, route, seed)
            else:
                pos, rot = C.pose_of(robot, prev_q)
                if mv.start is not None:
                    gap = float(np.linalg.norm(np.subtract(mv.start, pos)))
                    if gap > C.MEET_POSE_TOL:
                        raise ConfigError(f"{mv.label}.start: a gap of {gap:.6g} m from where move {mv.number - 1} "
                                          "ends (leave it out to start there)")
                rotation = rot if mv.rpy_deg is None else rpy_to_matrix(mv.rpy_deg)
                if mv.rpy_deg is not None:
                    turn = float(np.linalg.norm(rotation_log(rot.T @ rotation)))
                    if turn > C.MEET_POSE_TOL:
                        raise ConfigError(f"{mv.label}.rpy_deg: the tool turns by {np.degrees(turn):.6g} deg from "
                                          f"where move {mv.number - 1} ends (leave it out to start there)")
                rot_end = None if mv.rpy_deg_end is None else rpy_to_matrix(mv.rpy_deg_end)
                route = C.line_from(pos, rot, mv.end, rot_end)
                path = C.continue_line(robot, route, prev_q, mv.branch)
        paths.append(path)
        _, prev_q = C.path_end_configurations(path)
    try:
        meetings = C.check_meeting(robot, paths, [m.label for m in cfg.moves])
    except TrajaxError as exc:
        raise ConfigError(f"{exc.field}: {exc}") from None
    for mv, path in zip(cfg.moves, paths):
        lim = position_limit_note(robot, path)
        if lim is not None:  # one rule with a single move: an infeasible answer (exit 0), not a bad input
            raise InfeasibleMove({**lim, "move": mv.number, "note": f"{mv.label}: {lim['note']}"})
    return paths, meetings


def _waypoint_move(robot, mv, prev_q):
    """The joint path of a waypoint move: the first move's from its own points, a later one's from the previous
    end (its pose, or its configuration, prepended to the move's points) and continued from its configuration."""
    if mv.kind == "joint_waypoints":
        q = np.radians(mv.q_deg)
        return joint_spline_path(robot, q if prev_q is None else np.vstack([prev_q, q]))
    pts = np.asarray(mv.points)
    rots = None if mv.rpy_points is None else [rpy_to_matrix(r) for r in mv.rpy_points]
    if prev_q is not None:
        pos, rot = C.pose_of(robot, prev_q)
        pts = np.vstack([pos, pts])
        rots = [rot] * len(pts) if rots is None else [rot, *rots]
    rots = np.array(rots)
    same = all(np.max(np.abs(r - rots[0])) < 1e-15 for r in rots)
    route = make_waypoint_route(pts, np.array(mv.blend_radius), rots[0] if same else rots)
    if prev_q is not None:
        return C.continue_line(robot, route, prev_q, mv.branch)
    if robot.ik_family == "puma":
        check_route_reachable(robot, route)
        return closed_form_path(robot, route, mv.branch or Branch())
    return numerical_ik_path(robot, route, None if mv.q_seed_deg is None else np.radians(mv.q_seed_deg))


def _point(ev, m, t) -> Point:
    return Point.of(m, t, ev(jnp.asarray([m]), jnp.asarray([t])), 0)


def holdings(robot, paths) -> list:
    """The drives holding each move's end configuration (``trajax.cycle.holding``): its dwell's torque, current
    and bus power."""
    return [C.holding(robot, C.path_end_configurations(p)[1]) for p in paths]


def _dwell_fields(cfg, hold) -> list[dict]:
    """Per move: the dwell's energy under each objective (the thesis's charges 0), and with drives its holding
    torque, current and bus power."""
    out = []
    for mv, h in zip(cfg.moves, hold):
        d = {"dwell_energy_thesis_J": 0.0}
        if cfg.robot.has_drives:
            d.update({"dwell_energy_electrical_J": h.power * mv.dwell_s, "dwell_holding_torque_Nm": h.torque.tolist(),
                      "dwell_holding_current_A": h.current.tolist(), "dwell_bus_power_W": h.power})
        out.append(d)
    return out


def move_rows(cfg, points, hold, extra=None) -> list[dict]:
    rows = []
    for k, (mv, p, dw) in enumerate(zip(cfg.moves, points, _dwell_fields(cfg, hold))):
        binding, joint = p.binding
        rows.append({"move": mv.number, **p.to_json(), "binding": binding, "binding_joint": joint,
                     "dwell_s": mv.dwell_s, **dw, **({} if extra is None else extra[k])})
    return rows


ENERGY_OBJECTIVES = {
    "energy_J": "the thesis's objective (eq. 5.2): sum over the moves of int sum_i |tau_i| |qd_i| dt (the drive "
                "torques where the robot has drives); a dwell costs 0 under it",
    "energy_electrical_J": "electrical energy at the drives' DC bus (trajax.drives: copper loss, friction, "
                           "regeneration) over the moves, plus each dwell's copper loss of holding against gravity",
}


def energy_totals(cfg, points, hold) -> dict:
    """The cycle's energy under each objective (J), with the objectives named: the thesis's (the moves only;
    dwells are free under it) and, for a robot with drives, the electrical energy of the moves plus the dwells'
    holding energy."""
    out = {"energy_J": float(sum(p.energy_J for p in points))}
    if cfg.robot.has_drives:
        motion = float(sum(p.energy_electrical_J for p in points))
        dwell = float(sum(h.power * mv.dwell_s for h, mv in zip(hold, cfg.moves)))
        out.update({"energy_electrical_J": motion + dwell, "motion_energy_electrical_J": motion,
                    "dwell_energy_electrical_J": dwell})
    out["energy_objectives"] = {k: v for k, v in ENERGY_OBJECTIVES.items() if k in out}
    return out


def write_cycle_answer(files, cfg, robot, paths, index_m, tf, title, animation, hold, viewer=True, *,
                       results=None, scalings=None) -> list:
    """trajectory.csv (and the ``[output]`` formats and rate, ``trajax.app.exports.cycle_rows``: each move by
    the direct evaluator, each dwell as rows holding the end configuration with ``hold``'s torque and bus
    power), torques_speeds.png, animation.gif and viewer.html of the whole cycle. Returns the moves' EvalResults."""
    if results is None:  # the octic moves at (index_m, tf); given: the moves' own trajectories (``scalings``)
        results = [evaluate_answer(cfg, robot, p, float(m), float(t)) for p, m, t in zip(paths, index_m, tf)]
    out = cfg.output
    stage("writing " + ", ".join(exports.FILES[f] for f in out.formats) + ", torques_speeds.png")
    dwells = [mv.dwell_s for mv in cfg.moves]
    if out.rate_hz is not None:
        stage(f"{exports.FILES['csv']}: the direct evaluator every 1/{out.rate_hz:g} s over the cycle")
    rows = exports.cycle_rows(robot, paths, index_m, tf, dwells, results, hold, rate_hz=out.rate_hz,
                              profile=cfg.trajectory.profile, scalings=scalings)
    exports.write_trajectory(files, robot, rows, out.formats)
    spans, t0 = [], 0.0  # (move number, start, end of motion, end of dwell) s
    for mv, t in zip(cfg.moves, tf):
        spans.append((mv.number, t0, t0 + float(t), t0 + float(t) + mv.dwell_s))
        t0 += float(t) + mv.dwell_s
    fig = plots.build_torques_speeds(rows.t, rows.tau, rows.qd, np.asarray(robot.tau_max), np.asarray(robot.qd_max),
                                     title=title, torque_label=torque_label(robot))
    plots.mark_cycle(fig, spans)
    plots.save_figure(fig, files.path("torques_speeds.png"))
    if animation:
        write_animation(files, robot, rows.q, rows.t, title)
    if viewer:
        write_run_viewer(files, cfg, robot, rows.t, rows.q, paths, title, cycle_segments(cfg.moves, results))
    return results


@dataclasses.dataclass(frozen=True)
class CycleRun:
    doc: dict
    writes_result = True

    def to_json(self) -> dict:
        return self.doc


def _head(cfg, meetings) -> dict:
    return {"kind": cfg.kind, "cycle": True, "robot": cfg.robot.name, "robot_model": cfg.robot_model,
            "moves": [m.to_json() for m in cfg.moves], "n_moves": len(cfg.moves),
            "profile": cfg.trajectory.profile, "samples": cfg.trajectory.samples,
            "precision": cfg.trajectory.precision, "device": device_description(), "config": cfg.resolved(),
            "meetings": [m._asdict() for m in meetings],
            "dwell_time_s": float(sum(m.dwell_s for m in cfg.moves)),
            "note": "rest-to-rest moves (no blending through the waypoints); dwells cost no energy under the "
                    "thesis's objective (eq. 5.2)" + ("; under the drive model a dwell costs the copper loss of "
                                                      "holding against gravity (dwell_energy_electrical_J)"
                                                      if cfg.robot.has_drives else ""),
            **({"robot_warnings": list(cfg.robot_warnings)} if cfg.robot_warnings else {})}


def run(cfg, files, opts):
    if dtype_of(cfg) != jnp.float64:
        raise ConfigError("trajectory.precision: a cycle runs in float64")
    paths, meetings = build_paths(cfg)
    robot = cfg.robot
    traj = cfg.trajectory
    if traj.profile == "optimal":  # every move's best timing at once: one cone program, no octic tables
        t_start = search_clock()
        doc = _optimal(cfg, files, opts, robot, paths, [m.dwell_s for m in cfg.moves], holdings(robot, paths))
        doc["search_s"] = time.perf_counter() - t_start
        return CycleRun({**_head(cfg, meetings), **doc})
    # evaluate needs no tables (the direct evaluator per move)
    if cfg.kind != "evaluate":
        stage(f"cycle: path-dynamics tables of {len(paths)} moves")
    cycle = None if cfg.kind == "evaluate" else C.make_cycle_evaluator(robot, paths, samples=traj.samples)
    dwells = [m.dwell_s for m in cfg.moves]
    hold = holdings(robot, paths)
    head = _head(cfg, meetings)
    fn = {"evaluate": _evaluate, "time": _time, "energy": _energy, "sweep": _sweep}[cfg.kind]
    what = {"evaluate": "evaluating each move", "sweep": "the least energy against the cycle time",
            "time": f"the minimum cycle time ({getattr(cfg.objective, 'method', cfg.cycle.method)})",
            "energy": f"the least energy at motion time {traj.cycle_time} s ({cfg.cycle.method})"}[cfg.kind]
    stage(f"cycle: {what}")
    t_start = search_clock()  # the moves' paths and tables are set-up; the searches (and their compiles) follow
    doc = fn(cfg, files, opts, robot, paths, cycle, dwells, hold)
    doc["search_s"] = time.perf_counter() - t_start
    return CycleRun({**head, **doc})


def _totals(cfg, points, dwells, hold) -> dict:
    motion = float(sum(p.tf for p in points))
    return {"motion_time_s": motion, "cycle_time_s": motion + float(sum(dwells)),
            **energy_totals(cfg, points, hold), "feasible": all(p.feasible for p in points)}


def _electrical_rows(tot) -> list:
    """The printed lines of the electrical totals (a robot with drives)."""
    if "energy_electrical_J" not in tot:
        return []
    return [("electrical energy", f"{tot['energy_electrical_J']:.6f} J (moves {tot['motion_energy_electrical_J']:.6f} "
                                  f"J + dwells holding against gravity {tot['dwell_energy_electrical_J']:.6f} J; "
                                  "dwells cost 0 under eq. 5.2)")]


def _evaluate(cfg, files, opts, robot, paths, cycle, dwells, hold) -> dict:
    m = [mv.index_m for mv in cfg.moves]
    t = [mv.tf for mv in cfg.moves]
    results = write_cycle_answer(files, cfg, robot, paths, m, t, f"{cfg.name}: cycle of {len(paths)} moves",
                                 opts.animation, hold, viewer=opts.viewer)
    points = [Point.of(mk, tk, r.summary) for mk, tk, r in zip(m, t, results)]
    tot = _totals(cfg, points, dwells, hold)
    print(f"trajax evaluate: {cfg.name} ({robot.name}), a cycle of {len(paths)} moves, direct evaluator")
    _print_moves(points, dwells)
    print_table([("cycle time", f"{tot['cycle_time_s']:.6f} s (motion {tot['motion_time_s']:.6f} s)"),
                 ("energy", f"{tot['energy_J']:.6f} J"), *_electrical_rows(tot), ("feasible", str(tot["feasible"]))])
    return {"objective": "evaluate", "evaluator": "direct", **tot, "per_move": move_rows(cfg, points, hold)}


def _print_moves(points, dwells) -> None:
    rows = []
    for k, (p, d) in enumerate(zip(points, dwells), start=1):
        b, j = p.binding
        shape = "optimal timing" if p.shape is None else f"index_m {p.shape:.6f}"
        rows.append((f"move {k}", f"{shape}, tf {p.tf:.6f} s, E {p.energy_J:.6f} J, r {p.ratio:.6f} "
                                  f"({b}, joint {j})" + (f", dwell {d:g} s" if d else "")))
    print_table(rows)


def _min_time(cfg, robot, paths, cycle, dwells, method):
    spec = cfg.objective
    if method == "exact":
        return C.min_cycle_time_exact(cycle, dwells)
    return C.min_cycle_time_ga(robot, paths, dwells, jax.random.PRNGKey(cfg.ga.seed), cycle=cycle,
                               tf_init=spec.tf_hi, tf_lo=spec.tf_lo, tol_tf=spec.tol_tf, tol_r=spec.tol_r,
                               max_steps=spec.max_steps, tf_max_cap=spec.tf_max_cap, generations=spec.generations,
                               ga_cfg=cfg.ga.config, samples=cfg.trajectory.samples)


def _time(cfg, files, opts, robot, paths, cycle, dwells, hold) -> dict:
    ct = _min_time(cfg, robot, paths, cycle, dwells, cfg.objective.method)
    m = [mt.index_m for mt in ct.moves]
    t = [mt.tf for mt in ct.moves]
    results = write_cycle_answer(files, cfg, robot, paths, m, t,
                                 f"{cfg.name}: minimum cycle time {ct.cycle_time:.4f} s", opts.animation, hold,
                                 viewer=opts.viewer)
    points = [Point.of(mk, tk, r.summary) for mk, tk, r in zip(m, t, results)]
    tot = _totals(cfg, points, dwells, hold)
    print(f"trajax time: {cfg.name} ({robot.name}), a cycle of {len(paths)} moves, {ct.method}")
    _print_moves(points, dwells)
    print_table([("min cycle time", f"{ct.cycle_time:.6f} s (motion {ct.motion_time:.6f} s + dwells "
                                    f"{ct.dwell_time:g} s)"), *_electrical_rows(tot), ("feasible", str(ct.feasible))])
    best = cycle_best_timing(cfg, robot, paths, "time", None, ct.motion_time) if ct.feasible else None
    return {"objective": "time", "method": ct.method, "feasible": ct.feasible,
            "min_cycle_time_s": ct.cycle_time, "min_motion_time_s": ct.motion_time,
            **{k: v for k, v in tot.items() if k not in ("feasible",)},
            "per_move": move_rows(cfg, points, hold), **({"best_timing": best} if best else {})}


def _optimal(cfg, files, opts, robot, paths, dwells, hold) -> dict:
    """profile = "optimal" over [[moves]]: the best timing of every move at once (``optimal_cycle``: the least
    motion time, or the least energy of motions that end by the cycle's motion time, the split the program's),
    each move's trajectory sampled and evaluated by the direct evaluator, and the cycle's files."""
    objective = "time" if cfg.kind == "time" else "thesis"
    motion = cfg.trajectory.cycle_time
    stage(f"cycle: the best timing of its {len(paths)} moves (cone program, {cfg.optimal.intervals} intervals)")
    with config_key("optimal"):
        best = optimal_cycle(robot, paths, objective, motion, intervals=cfg.optimal.intervals,
                             scp_iterations=cfg.optimal.scp_iterations)
    what = "least motion time" if objective == "time" else f"least energy at motion time {motion:g} s"
    print(f"trajax {cfg.kind}: {cfg.name} ({robot.name}), a cycle of {len(paths)} moves, optimal timing, {what}")
    doc = {"objective": cfg.kind, "method": "cone program (Clarabel)", "feasible": bool(best.feasible),
           "program": {"value": best.value if best.feasible else None, "status": best.status,
                       "intervals": best.intervals, "setup_s": best.setup_s, "solve_s": best.solve_s,
                       "global_optimum": best.global_optimum, "lower_bound": best.lower_bound,
                       "cone_programs": best.iterations,
                       **({"kkt": dict(best.kkt._asdict())} if best.kkt is not None else {})}}
    if not best.feasible:
        msg = ("INFEASIBLE: no timing of these moves meets the limits" if best.min_time is None else
               f"INFEASIBLE: the motion time {motion:g} s is below the least motion time of these moves, "
               f"{best.min_time:.6f} s")
        print(f"  {msg}")
        return {**doc, "note": msg, "min_motion_time_s": best.min_time}
    results = [sampled(cfg, robot, p, sc) for p, sc in zip(paths, best.scalings)]
    write_cycle_answer(files, cfg, robot, paths, [None] * len(paths), best.durations,
                       f"{cfg.name}: optimal timing, {what}", opts.animation, hold, viewer=opts.viewer,
                       results=results, scalings=best.scalings)
    points = [Point.of(None, d, r.summary) for d, r in zip(best.durations, results)]
    tot = energy_totals(cfg, points, hold)
    _print_moves(points, dwells)
    print_table([("motion time", f"{best.motion_time:.6f} s (+ dwells {sum(dwells):g} s)"),
                 ("energy", f"{tot['energy_J']:.6f} J (program {best.value:.6f} "
                            f"{'s' if objective == 'time' else 'J'})"), *_electrical_rows(tot),
                 ("feasible", str(all(p.feasible for p in points)))])
    return {**doc, **tot, "motion_time_s": best.motion_time, "cycle_time_s": best.motion_time + float(sum(dwells)),
            "feasible": all(p.feasible for p in points), "per_move": move_rows(cfg, points, hold)}


def cycle_best_timing(cfg, robot, paths, objective: str, motion_time, octic_value: float) -> dict | None:
    """Beside an octic cycle answer: the best timing of the same moves over every time scaling
    (``trajax.timing.optimal_cycle``: the least motion time, or the least energy of motions that end by the
    motion time, the split between the moves its own), how far above it the octic lies, and one printed line.
    None where the run does not ask for it (``[objective] best_timing = false``)."""
    if cfg.optimal is None:
        return None
    stage(f"cycle: the best timing of its {len(paths)} moves (cone program, {cfg.optimal.intervals} intervals)")
    with config_key("optimal"):
        best = optimal_cycle(robot, paths, objective, motion_time, intervals=cfg.optimal.intervals,
                             scp_iterations=cfg.optimal.scp_iterations)
    if not best.feasible:
        return {"feasible": False, "min_motion_time_s": best.min_time}
    value = best.value
    if objective != "time":  # the moves' trajectories sampled and evaluated, as beside a single move
        samples = max(cfg.trajectory.samples, COMPARISON_SAMPLES)
        value = float(sum(sampled(cfg, robot, p, sc, samples).summary.energy for p, sc in zip(paths, best.scalings)))
    above = 100.0 * (octic_value / value - 1.0)
    unit = "s" if objective == "time" else "J"
    what = "least motion time" if objective == "time" else "least energy"
    print(f"  best timing: {what} {value:.6f} {unit} (the moves {', '.join(f'{d:.4f}' for d in best.durations)}"
          f" s): octic {above:+.1f} % above the best timing of these paths"
          + ("" if best.global_optimum else " (sequential convex programming: a local optimum)"))
    return {"objective": objective, "value": value, "program_value": best.value, "durations_s": best.durations,
            "motion_time_s": best.motion_time, "octic_above_percent": above, "intervals": best.intervals,
            "global_optimum": best.global_optimum, "lower_bound": best.lower_bound,
            "kkt": dict(best.kkt._asdict())}


def equal_split_reference(cycle, total) -> dict:
    """The cycle at the equal time split t_k = T / K with index_m at the middle of its range."""
    k = cycle.n_moves
    s = C.evaluate_split(cycle, np.full(k, INDEX_M_MID), np.full(k, total / k))
    return {"index_m": INDEX_M_MID, "tf_s": total / k, "energy_J": s.total, "feasible": s.feasible,
            "per_move_energy_J": s.energy.tolist(), "per_move_ratio": s.ratio.tolist()}


def _energy(cfg, files, opts, robot, paths, cycle, dwells, hold) -> dict:
    spec = cfg.cycle
    total = cfg.trajectory.cycle_time
    # the floors: each move's minimum time, exact on 2^min(bits, 16) genomes of the GA's grid, refined
    ct = C.min_cycle_time_exact(cycle, dwells, bits=min(cfg.ga.config.bits, 16))
    grid_m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, spec.index_m_num)
    if spec.method == "exact":
        res = C.exact_cycle_energy(cycle, total, ct, t_steps=spec.t_steps, index_m_grid=grid_m,
                                   polish_steps=cfg.polish.steps)
    else:
        g = cfg.ga.config
        gcfg = C.cycle_ga_config(cycle.n_moves, population=g.population, max_generations=g.max_generations,
                                 tol=g.tol, converge_count=g.converge_count, elitism=g.elitism,
                                 mutation_rate=g.mutation_bits / (g.population * g.bits))
        res = C.ga_cycle_energy(cycle, total, ct.moves, jax.random.PRNGKey(cfg.ga.seed), gcfg)
    doc = {"objective": "energy", "method": spec.method, "cycle_time_s": total + float(sum(dwells)),
           "motion_time_s": total, "min_motion_time_s": ct.motion_time,
           "min_cycle_time_s": ct.cycle_time, "feasible": bool(res.feasible)}
    print(f"trajax energy: {cfg.name} ({robot.name}), a cycle of {len(paths)} moves, motion time {total:g} s, "
          f"{spec.method}")
    if not res.feasible:
        msg = (f"INFEASIBLE: the motion time {total:g} s is below the minimum {ct.motion_time:.6f} s "
               f"(minimum cycle time {ct.cycle_time:.6f} s with the dwells)")
        print(f"  {msg}")
        return {**doc, "note": msg}
    split = res.split
    results = write_cycle_answer(files, cfg, robot, paths, split.index_m, split.tf,
                                 f"{cfg.name}: least energy at motion time {total:g} s", opts.animation, hold,
                                 viewer=opts.viewer)
    points = [Point.of(mk, tk, r.summary) for mk, tk, r in zip(split.index_m, split.tf, results)]
    ref = equal_split_reference(cycle, total)
    mg = res.marginals
    fin = lambda v: float(v) if np.isfinite(v) else None
    extra = [{"dE_dt_J_per_s": fin(mg.dE_dt[k]), "dE_dt_minus_J_per_s": fin(mg.dE_dt_minus[k]),
              "dE_dt_plus_J_per_s": fin(mg.dE_dt_plus[k]), "interior": bool(mg.interior[k]),
              "at_bound": bool(mg.at_bound[k]), "limits_active": bool(mg.limited[k]), "kinked": bool(mg.kinked[k])}
             for k in range(len(points))]
    tot = energy_totals(cfg, points, hold)
    doc.update({**tot, "per_move": move_rows(cfg, points, hold, extra),
                "optimality": mg.to_json(),
                "equal_split_mid_index_m": ref,
                "energy_saved_J": ref["energy_J"] - split.total,
                "energy_saved_relative": (ref["energy_J"] - split.total) / ref["energy_J"]})
    if res.grid_split is not None:
        doc["grid_optimum_J"] = res.grid_split.total
    if res.ga is not None:
        doc["ga"] = {"generations": int(res.ga.generations), "evaluations": int(res.ga.evaluations),
                     "converged": bool(res.ga.converged)}
    _print_moves(points, dwells)
    print_table([("energy", f"{doc['energy_J']:.6f} J"), *_electrical_rows(tot),
                 ("equal split", f"{ref['energy_J']:.6f} J at index_m {INDEX_M_MID:.6f} "
                                 f"({'feasible' if ref['feasible'] else 'infeasible'}): saved "
                                 f"{100 * doc['energy_saved_relative']:.2f} %"),
                 ("marginals dE*/dt", marginal_text(mg)),
                 ("min cycle time", f"{ct.cycle_time:.6f} s")])
    best = cycle_best_timing(cfg, robot, paths, "thesis", total, doc["energy_J"])
    if best is not None:
        doc["best_timing"] = best
    return doc


def marginal_text(mg) -> str:
    """The optimality condition in one line: each move's marginal dE_k*/dt_k (J/s), both one-sided values at
    a kink, "at bound" for t_k = tmin_k; the multiplier and the condition's spread."""
    parts = []
    for k in range(len(mg.dE_dt)):
        if mg.at_bound[k]:
            parts.append(f"{mg.dE_dt_plus[k]:.6g} (at bound)")
        elif mg.kinked[k]:
            parts.append(f"[{mg.dE_dt_minus[k]:.6g}, {mg.dE_dt_plus[k]:.6g}] (kink)")
        else:
            parts.append(f"{mg.dE_dt[k]:.6g}")
    return (", ".join(parts) + f" J/s; multiplier {mg.common:.9g} J/s, spread {mg.spread:.1e} (smooth moves "
            f"{mg.smooth_spread:.1e}): {'holds' if mg.holds else 'does NOT hold'} at {C.MARGINAL_RTOL:g}")


def _sweep(cfg, files, opts, robot, paths, cycle, dwells, hold) -> dict:
    spec = cfg.cycle
    ct = C.min_cycle_time_exact(cycle, dwells, bits=16)
    grid_m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, spec.index_m_num)
    curve = C.energy_curve(cycle, spec.cycle_time_max, spec.t_steps, grid_m)
    ok = np.isfinite(curve.energy)
    dwell = float(sum(dwells))
    plots.plot_cycle_energy(files.path("cycle_energy.png"), curve.motion_time[ok] + dwell, curve.energy[ok],
                            ct.cycle_time, title=f"{cfg.name}: least energy against the cycle time")
    print(f"trajax sweep: {cfg.name} ({robot.name}), a cycle of {len(paths)} moves: E*(T) on {spec.t_steps} steps")
    print_table([("min cycle time", f"{ct.cycle_time:.6f} s"),
                 ("points", f"{int(ok.sum())} feasible cycle times up to {spec.cycle_time_max + dwell:g} s")])
    held = {}
    if robot.has_drives:  # the dwells' holding energy: a constant of the waypoints, outside the curve's objective
        held = {"dwell_energy_electrical_J": float(sum(h.power * d for h, d in zip(hold, dwells)))}
    return {"objective": "sweep", "min_cycle_time_s": ct.cycle_time, "min_motion_time_s": ct.motion_time,
            "curve": {"cycle_time_s": (curve.motion_time[ok] + dwell).tolist(), "energy_J": curve.energy[ok].tolist(),
                      "t_step_s": curve.tables.h, "index_m_num": int(grid_m.size),
                      "energy_objective": ENERGY_OBJECTIVES["energy_J"]}, **held}
