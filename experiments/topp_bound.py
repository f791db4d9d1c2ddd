"""Time-optimal parameterisation (TOPP-RA) of each thesis route's joint path: a lower bound for the octic
minimum time.

The joint path q(s) is trajax's (closed-form IK, the direct evaluator's branch and theta_4 reference), taken
from the path-dynamics tables on their node grid and interpolated by ``toppra.SplineInterpolator`` over the
arc length s. Limits are the robot's: |tau_i| <= tau_max_i with Pinocchio's RNEA of the same chain
(``trajax.pinocchio_model``, an independent implementation of the inverse dynamics) and |qd_i| <= qd_max_i.
The octic answer is ``trajax.exact.exact_min_time`` (N = 1001 samples, all 2^20 genomes, refined).

Writes experiments/out/topp_route{n}.png (s_dot(s) of both), experiments/out/topp_bound.json and .md;
``--record`` writes the record docs/benchmarks/topp_bound.json (experiments/_record.py), the performance page's
source.
Usage: python experiments/topp_bound.py [--routes 1 2 3] [--gridpoints 2001] [--bits 20] [--record]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import trajax  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)

OUT = Path(__file__).parent / "out"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _record import Record, add_record_flag  # noqa: E402


def topp_route(robot, tables, gridpoints: int):
    """TOPP-RA on the tables' joint path. Returns (duration s, s grid [K], s_dot [K])."""
    import pinocchio as pin
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from trajax.pinocchio_model import build_model

    model = build_model(robot)
    data = model.createData()
    offset = np.asarray(robot.theta_offset, float)

    def inv_dyn(q, qd, qdd):
        return pin.rnea(model, data, np.asarray(q, float) + offset, np.asarray(qd, float), np.asarray(qdd, float))

    s_nodes = np.asarray(tables.s)
    q_nodes = np.asarray(tables.q)
    path = toppra.SplineInterpolator(s_nodes, q_nodes)
    tau_max = np.asarray(robot.tau_max, float)
    qd_max = np.asarray(robot.qd_max, float)
    torque = constraint.JointTorqueConstraint(inv_dyn, np.stack([-tau_max, tau_max], axis=1), np.zeros(6),
                                              discretization_scheme=constraint.DiscretizationType.Interpolation)
    speed = constraint.JointVelocityConstraint(np.stack([-qd_max, qd_max], axis=1))
    grid = np.linspace(0.0, float(s_nodes[-1]), gridpoints)
    instance = algo.TOPPRA([speed, torque], path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)
    traj = instance.compute_trajectory(0.0, 0.0)
    return float(traj.duration), grid, np.asarray(sd)


def main() -> None:
    record = Record("topp_bound", peers=("toppra", "pinocchio"))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trajax.exact import exact_min_time
    from trajax.evaluators.path_tables import make_path_evaluator
    from trajax.joint_path import closed_form_path
    from trajax.profiles import octic
    from trajax.parsers import builtin_robot
    from trajax.route import thesis_route

    from trajax.app.cli import help_description
    parser = argparse.ArgumentParser(description=help_description(__doc__))
    parser.add_argument("--routes", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--gridpoints", type=int, default=2001)
    parser.add_argument("--bits", type=int, default=20)
    parser.add_argument("--samples", type=int, default=1001)
    add_record_flag(parser)
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    robot = builtin_robot("thesis")
    rows = []
    for n in args.routes:
        route = thesis_route(n)
        evaluator = make_path_evaluator(robot, closed_form_path(robot, route), samples=args.samples)
        t0 = time.perf_counter()
        exact = exact_min_time(evaluator, bits=args.bits)
        t1 = time.perf_counter()
        tf_topp, s_grid, sd_topp = topp_route(robot, evaluator.tables, args.gridpoints)
        t2 = time.perf_counter()
        length = float(evaluator.tables.length)
        u = np.linspace(0.0, 1.0, 2001)
        prof = octic(u, exact.index_m)
        s_oct = length * np.asarray(prof.sigma)
        sd_oct = length * np.asarray(prof.dsigma) / exact.value
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(s_grid, sd_topp, label=f"TOPP-RA, tf = {tf_topp:.4f} s")
        ax.plot(s_oct, sd_oct, "--", label=f"octic m = {exact.index_m:.6f}, tf = {exact.value:.4f} s")
        ax.set_xlabel("s (m)")
        ax.set_ylabel("s_dot (m/s)")
        ax.set_title(f"Route {n}: time-optimal speed profiles")
        ax.legend()
        fig.tight_layout()
        fig.savefig(OUT / f"topp_route{n}.png", dpi=120)
        plt.close(fig)
        row = dict(route=n, index_m=exact.index_m, tf_octic=exact.value, tf_topp=tf_topp,
                   ratio=exact.value / tf_topp, gridpoints=args.gridpoints, samples=args.samples,
                   exact_seconds=t1 - t0, topp_seconds=t2 - t1)
        rows.append(row)
        print(json.dumps(row), flush=True)
    (OUT / "topp_bound.json").write_text(json.dumps(rows, indent=1))
    lines = ["| route | index_m* | tf octic (s) | tf TOPP-RA (s) | octic / TOPP |", "|---|---|---|---|---|"]
    lines += [f"| {r['route']} | {r['index_m']:.9f} | {r['tf_octic']:.6f} | {r['tf_topp']:.6f} | {r['ratio']:.4f} |"
              for r in rows]
    (OUT / "topp_bound.md").write_text("\n".join(lines) + "\n")
    record.table("The octic minimum time against TOPP-RA's time-optimal parameterisation of the same joint path",
                 ["route", "octic / TOPP-RA", "tf octic (s)", "tf TOPP-RA (s)", "index_m*", "octic search (s)",
                  "TOPP-RA (s)"],
                 [[r["route"], f"{r['ratio']:.4f}", f"{r['tf_octic']:.6f}", f"{r['tf_topp']:.6f}",
                   f"{r['index_m']:.9f}", r["exact_seconds"], r["topp_seconds"]] for r in rows],
                 f"The octic: trajax.exact.exact_min_time on 2^{args.bits} genomes, N = {args.samples}; TOPP-RA: "
                 f"{args.gridpoints} grid points, Pinocchio's RNEA. Times include each one's first call (compiles).")
    record.finish(args.record)


if __name__ == "__main__":
    main()
