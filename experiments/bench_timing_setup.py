"""What the least-time cone program costs to set up: trajax's own sparse assembly for Clarabel against the same
program written in cvxpy (canonicalised for Clarabel), on thesis route 2 at K intervals.

Both build the program from the same path dynamics (``trajax.timing.path_dynamics``, built beforehand) and
both are solved by Clarabel; the optimal times must agree. trajax's set-up includes leaving out the limit rows
that cannot bind (the program it solves); the cvxpy program keeps every row. Prints the best-of-``--repeats``
times; ``--record`` writes the record docs/benchmarks/bench_timing_setup.json (experiments/_record.py), the
performance page's source.
Usage: python experiments/bench_timing_setup.py [--intervals 1000] [--repeats 3] [--record]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import trajax

trajax.configure()
sys.path.insert(0, str(Path(__file__).parent))
from _record import Record, add_record_flag  # noqa: E402


def cvxpy_program(robot, pd, K):
    import cvxpy as cp

    from trajax.timing import optimal as opt

    h = pd.length / K
    v = opt._Vars(slice(0, K + 1), None, None, None, None, None, None, K, robot.n_joints, h)
    tau_max = np.tile(np.asarray(robot.tau_max, float), K) * (1.0 - opt.LIMIT_MARGIN)
    alpha, beta, gamma = opt._limit_lines(pd, v, tau_max)
    b, c, d = cp.Variable(K + 1), cp.Variable(K + 1), cp.Variable(K)
    speed = pd.speed_bound * (1.0 - opt.LIMIT_MARGIN) ** 2
    cons = [b[0] == 0, b[K] == 0, c[0] == 0, c[K] == 0, cp.square(c) <= b,
            cp.inv_pos(c[:-1] + c[1:]) <= d, b <= speed[0::2], 0.5 * (b[:-1] + b[1:]) <= speed[1::2]]
    bk, bk1 = cp.reshape(b[:-1], (K, 1), order="F"), cp.reshape(b[1:], (K, 1), order="F")
    cons.append(cp.multiply(alpha, bk) + cp.multiply(beta, bk1) <= gamma)
    return cp.Problem(cp.Minimize(2.0 * h * cp.sum(d)), cons)


def main() -> None:
    record = Record("bench_timing_setup", peers=("clarabel", "cvxpy", "scipy"))
    import cvxpy as cp

    from trajax.joint_path import closed_form_path
    from trajax.parsers import builtin_robot
    from trajax.route import thesis_route
    from trajax.timing import optimal as opt
    from trajax.timing import path_dynamics

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    add_record_flag(parser)
    args = parser.parse_args()
    robot = builtin_robot("thesis")
    path = closed_form_path(robot, thesis_route(2))
    K = args.intervals
    pd = path_dynamics(robot, path, K)
    ones = np.ones(2 * K + 1)

    def ours():
        t0 = time.perf_counter()
        prog, _ = opt._program(robot, pd, "time", None, ones, sd_start=0.0, sd_end=0.0, path_jerk_max=None,
                               viscous=False)
        prog.matrices()
        t1 = time.perf_counter()
        sol, _ = prog.solve()
        return t1 - t0, time.perf_counter() - t1, sol.objective

    def theirs():
        t0 = time.perf_counter()
        prob = cvxpy_program(robot, pd, K)
        prob.get_problem_data(cp.CLARABEL)
        t1 = time.perf_counter()
        prob.solve(solver=cp.CLARABEL)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1, prob.value

    rows = {}
    for name, fn in (("trajax (numpy + scipy.sparse)", ours), ("cvxpy, canonicalised for Clarabel", theirs)):
        fn()
        rows[name] = min((fn() for _ in range(args.repeats)), key=lambda r: r[0])
    (a, b) = (rows[k][2] for k in rows)
    ours_setup, ours_solve, _ = rows["trajax (numpy + scipy.sparse)"]
    record.table(f"Setting the least-time program up: thesis route 2, K = {K}",
                 ["assembly", "set-up / trajax's set-up", "solve / trajax's solve", "set-up (s)", "solve (s)",
                  "least time (s)"],
                 [[name, f"{setup / ours_setup:.2f}×", f"{solve / ours_solve:.2f}×", setup, solve, f"{value:.9f}"]
                  for name, (setup, solve, value) in rows.items()],
                 f"Best of {args.repeats} after a warm-up. trajax's set-up leaves out the rows that cannot bind; "
                 f"the cvxpy program keeps every row. Both solved by Clarabel; the least times agree to "
                 f"{abs(a - b) / a:.1e} relative.")
    record.finish(args.record)


if __name__ == "__main__":
    main()
