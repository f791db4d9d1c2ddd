"""Time the per-sample kernels the direct evaluator runs at every sample: ``rnea`` and ``fk`` vmapped over
N samples (jitted, best of repeats). Usage: python experiments/bench_rnea.py [--robot thesis] [--n 1001]."""
import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import trajax
from trajax.dynamics import rnea
from trajax.kinematics import fk
from trajax.parsers import load_robot

trajax.configure()  # float64 and the library's XLA options (trajax.precision)


def best_time(fn, args, repeats):
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="thesis")
    ap.add_argument("--n", type=int, default=1001)
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    robot = load_robot(args.robot)
    nj = robot.n_joints
    rng = np.random.default_rng(0)
    q, qd, qdd = (jnp.asarray(rng.uniform(-lim, lim, (args.n, nj))) for lim in (np.pi, 3.0, 10.0))
    # The robot as a traced argument (as the GA's compiled search passes it) and closed over (constants).
    f_rnea = jax.jit(lambda r, a, b, c: jax.vmap(lambda x, y, z: rnea(r, x, y, z))(a, b, c))
    f_rnea_const = jax.jit(jax.vmap(lambda a, b, c: rnea(robot, a, b, c)))
    f_fk = jax.jit(lambda r, a: jax.vmap(lambda x: fk(r, x))(a))
    t_r = best_time(f_rnea, (robot, q, qd, qdd), args.repeats)
    t_rc = best_time(f_rnea_const, (q, qd, qdd), args.repeats)
    t_f = best_time(f_fk, (robot, q), args.repeats)
    print(f"{robot.name}: rnea x{args.n}: {t_r * 1e6:.1f} us traced robot, {t_rc * 1e6:.1f} us constant robot; "
          f"fk x{args.n}: {t_f * 1e6:.1f} us")


if __name__ == "__main__":
    main()
