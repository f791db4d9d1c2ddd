"""What the least-time cone program costs to set up: trajax's own sparse assembly for Clarabel against the same
program written in cvxpy (canonicalised for Clarabel), on thesis route 2 at K intervals.

Both build the program from the same path dynamics (``trajax.timing.path_dynamics``, built beforehand) and
both are solved by Clarabel; the optimal times must agree. trajax's set-up includes leaving out the limit rows
that cannot bind (the program it solves); the cvxpy program keeps every row. Prints the machine, the versions and best-of-``--repeats`` times.
Usage: python experiments/bench_timing_setup.py [--intervals 1000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import platform
import sys
import time
from pathlib import Path

import numpy as np

import trajax

trajax.configure()
sys.path.insert(0, str(Path(__file__).parent))
from _machine import cpu_model  # noqa: E402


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
    import cvxpy as cp

    from trajax.joint_path import closed_form_path
    from trajax.parsers import builtin_robot
    from trajax.route import thesis_route
    from trajax.timing import optimal as opt
    from trajax.timing import path_dynamics

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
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
    for name, fn in (("trajax (numpy + scipy.sparse)", ours), ("cvxpy", theirs)):
        fn()
        rows[name] = min((fn() for _ in range(args.repeats)), key=lambda r: r[0])
    versions = {k: importlib.metadata.version(k) for k in ("jax", "clarabel", "cvxpy", "numpy", "scipy")}
    print(f"{cpu_model()}, {platform.machine()}; python {platform.python_version()}, "
          + ", ".join(f"{k} {v}" for k, v in versions.items()))
    print(f"command: python {' '.join(sys.argv)}; thesis route 2, K = {K}")
    print("| assembly | set-up (s) | solve (s) | least time (s) |")
    print("|---|---|---|---|")
    for name, (setup, solve, value) in rows.items():
        print(f"| {name} | {setup:.3f} | {solve:.3f} | {value:.9f} |")
    (a, b) = (rows[k][2] for k in rows)
    print(f"least times agree to {abs(a - b) / a:.1e} relative")


if __name__ == "__main__":
    main()
