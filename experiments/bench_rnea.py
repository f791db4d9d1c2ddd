"""Time the per-sample kernels the direct evaluator runs at every sample: ``rnea`` and ``fk`` vmapped over
N samples (jitted, best of repeats). ``--record`` writes the record docs/benchmarks/bench_rnea.json
(experiments/_record.py), the performance page's source.
Usage: python experiments/bench_rnea.py [--robot thesis] [--n 1001] [--repeats 200] [--record]"""
import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import trajax
from trajax.dynamics import rnea
from trajax.kinematics import fk
from trajax.parsers import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _record import Record, add_record_flag  # noqa: E402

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
    record = Record("bench_rnea")
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", default="thesis")
    ap.add_argument("--n", type=int, default=1001)
    ap.add_argument("--repeats", type=int, default=200)
    add_record_flag(ap)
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
    record.table(f"Per-sample kernels of the direct evaluator: {robot.name}, {args.n} samples in one call",
                 ["kernel", "time / traced-robot RNEA's", "µs per call", "ns per sample"],
                 [[name, f"{t / t_r:.2f}×", t * 1e6, t * 1e9 / args.n]
                  for name, t in (("rnea, robot traced (as the GA's compiled search passes it)", t_r),
                                  ("rnea, robot a constant", t_rc), ("fk, robot traced", t_f))],
                 f"jit of a vmap over the samples; best of {args.repeats} after a warm-up; random q, qd, qdd.")
    record.finish(args.record)


if __name__ == "__main__":
    main()
