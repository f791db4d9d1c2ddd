"""The best timing of a path (trajax.timing, Clarabel cone programs) against TOPP-RA on the same joint path and
grid: the least time of both, their solve times side by side, and the least-energy timing's set-up and solve
time and the octic's gap to it.

Cases: thesis routes 1-3 (closed-form IK), the UR5 line of experiments/ur5_line_energy.toml (numerical IK)
and a 7-joint Panda joint move. The joint path is trajax's; TOPP-RA gets it as a cubic spline through the path
tables' 2 K + 1 nodes (``toppra.SplineInterpolator``), Pinocchio's RNEA for its torque constraint, and the
same K + 1 grid points. Each solve is timed ``--repeats`` times (best kept) after one warm-up, on the path
dynamics already built (their build, a compiled JAX program, is reported apart as ``tables_s``).

Prints one JSON line per case and the record's tables; ``--record`` writes the record
docs/benchmarks/bench_timing.json (experiments/_record.py), the performance page's source.
Usage: python experiments/bench_timing.py [--intervals 1000] [--repeats 3] [--cases route1 ...] [--record]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import trajax

trajax.configure()

sys.path.insert(0, str(Path(__file__).parent))
from _record import Record, add_record_flag  # noqa: E402

HERE = Path(__file__).parent


def _cases():
    from trajax.app.config import load_config
    from trajax.app.modes.common import joint_path_of
    from trajax.joint_path import closed_form_path, joint_line_path
    from trajax.parsers import builtin_robot
    from trajax.route import thesis_route

    thesis = builtin_robot("thesis")
    out = {f"route{n}": (thesis, lambda n=n: closed_form_path(thesis, thesis_route(n)), 1.0) for n in (1, 2, 3)}
    cfg = load_config(HERE / "ur5_line_energy.toml")
    out["ur5_line"] = (cfg.robot, lambda: joint_path_of(cfg), 1.0)
    panda = builtin_robot("panda")
    q0 = np.deg2rad([0, -30, 0, -120, 0, 90, 45])
    q1 = np.deg2rad([60, 10, -20, -80, 30, 120, 0])
    out["panda_joint"] = (panda, lambda: joint_line_path(panda, q0, q1), 2.0)
    return out


def toppra_time(robot, s_nodes, q_nodes, gridpoints: int):
    """TOPP-RA's least time: (duration s, set-up s, solve s)."""
    import pinocchio as pin
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from trajax.pinocchio_model import build_model

    t0 = time.perf_counter()
    model = build_model(robot)
    data = model.createData()
    offset = np.asarray(robot.theta_offset, float)
    inv_dyn = lambda q, qd, qdd: pin.rnea(model, data, np.asarray(q) + offset, np.asarray(qd), np.asarray(qdd))
    tau_max, qd_max = np.asarray(robot.tau_max), np.asarray(robot.qd_max)
    n = robot.n_joints
    torque = constraint.JointTorqueConstraint(inv_dyn, np.stack([-tau_max, tau_max], axis=1), np.zeros(n),
                                              discretization_scheme=constraint.DiscretizationType.Interpolation)
    speed = constraint.JointVelocityConstraint(np.stack([-qd_max, qd_max], axis=1))
    spline = toppra.SplineInterpolator(s_nodes, q_nodes)
    grid = np.linspace(0.0, float(s_nodes[-1]), gridpoints)
    instance = algo.TOPPRA([speed, torque], spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    t1 = time.perf_counter()
    traj = instance.compute_trajectory(0.0, 0.0)
    t2 = time.perf_counter()
    return float(traj.duration), t1 - t0, t2 - t1


def _best(fn, repeats: int):
    fn()  # warm-up
    runs = [fn() for _ in range(repeats)]
    return min(runs, key=lambda r: r[-1])


def main() -> None:
    record = Record("bench_timing", peers=("toppra", "clarabel", "pinocchio", "scipy"))
    from trajax.evaluators.path_tables import build_tables
    from trajax.exact import exact_min_energy, exact_min_time
    from trajax.evaluators.path_tables import PathEvaluator
    from trajax.timing import Trajectory, evaluate_trajectory, optimal_timing, path_dynamics

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--samples", type=int, default=1001, help="samples of the resampled check")
    parser.add_argument("--cases", nargs="+", default=None)
    add_record_flag(parser)
    args = parser.parse_args()
    K = args.intervals
    cases = _cases()
    rows = []
    for name in args.cases or list(cases):
        robot, make_path, duration = cases[name]
        path = make_path()
        t0 = time.perf_counter()
        pd = path_dynamics(robot, path, K)
        tables_s = time.perf_counter() - t0
        tables = build_tables(robot, path, grid=2 * K + 1)
        topp, topp_setup, topp_solve = _best(lambda: toppra_time(robot, np.asarray(tables.s),
                                                                 np.asarray(tables.q), K + 1), args.repeats)

        def ours(objective, T=None):
            t = time.perf_counter()
            a = optimal_timing(robot, path, objective, T, intervals=K, dynamics=pd)
            return a, a.setup_s, a.solve_s, time.perf_counter() - t

        fastest, setup, solve, wall = _best(lambda: ours("time"), args.repeats)
        energy, e_setup, e_solve, e_wall = _best(lambda: ours("thesis", duration), args.repeats)
        sampled = evaluate_trajectory(robot, Trajectory(path, energy.scaling), samples=args.samples).summary
        ev = PathEvaluator(build_tables(robot, path), robot, args.samples, "octic")
        octic_e = exact_min_energy(ev, duration, bits=16)
        octic_t = exact_min_time(ev, bits=16)
        row = dict(case=name, joints=robot.n_joints, intervals=K, tables_s=tables_s,
                   toppra_time_s=topp, toppra_setup_s=topp_setup, toppra_solve_s=topp_solve,
                   min_time_s=fastest.duration, time_rel_diff=fastest.duration / topp - 1.0,
                   time_setup_s=setup, time_solve_s=solve, time_wall_s=wall, solve_ratio=wall / (topp_setup + topp_solve),
                   energy_duration_s=duration, energy_J=energy.value, energy_sampled_J=float(sampled.energy),
                   energy_setup_s=e_setup, energy_solve_s=e_solve, energy_wall_s=e_wall,
                   octic_energy_J=octic_e.value, octic_energy_above=octic_e.value / energy.value - 1.0,
                   octic_min_time_s=octic_t.value, octic_time_above=octic_t.value / fastest.duration - 1.0,
                   kkt_max=max(max(fastest.kkt), max(energy.kkt)))
        rows.append(row)
        print(json.dumps(row), flush=True)
    note = (f"K = {K} intervals, the same joint path and grid for both; best of {args.repeats} after a "
            "warm-up; the path dynamics (a compiled JAX program) built beforehand and not counted.")
    record.table("Least time against TOPP-RA",
                 ["case", "trajax / TOPP-RA, set-up + solve time", "least time (s)", "TOPP-RA (s)",
                  "rel. diff", "trajax: set-up + solve (s)", "of it the solve (s)", "TOPP-RA: set-up + solve (s)"],
                 [[r["case"], f"{r['solve_ratio']:.1f}×", f"{r['min_time_s']:.6f}", f"{r['toppra_time_s']:.6f}",
                   f"{r['time_rel_diff']:+.1e}", r["time_wall_s"], r["time_solve_s"],
                   r["toppra_setup_s"] + r["toppra_solve_s"]]
                  for r in rows], note)
    record.table("Least energy at a given duration T, and the best octic profile against the best timing",
                 ["case", "T (s)", "least energy (J)", f"sampled at {args.samples} (J)", "set-up + solve (s)",
                  "octic energy (J)", "octic energy above", "octic least time (s)", "octic least time above"],
                 [[r["case"], r["energy_duration_s"], f"{r['energy_J']:.4f}", f"{r['energy_sampled_J']:.4f}",
                   r["energy_wall_s"], f"{r['octic_energy_J']:.4f}", f"{100 * r['octic_energy_above']:+.1f} %",
                   f"{r['octic_min_time_s']:.6f}", f"{100 * r['octic_time_above']:+.1f} %"] for r in rows],
                 "least energy: the program's value (Simpson's rule in s); sampled: the timing evaluated at "
                 f"{args.samples} samples in time. The octic columns: the best octic profile (trajax.exact on "
                 f"2^16 genomes, {args.samples} samples) at T and its least time, against the best timing's.")
    record.finish(args.record)


if __name__ == "__main__":
    main()
