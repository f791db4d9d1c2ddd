"""Dense-grid kernels against the window kernel: the chunk of an exhaustive search and of the exact optima.

    python experiments/bench_dense_grid.py [--routes 1 2 3] [--count 65536] [--samples 1001] [--repeats 5]
                                           [--record]

For each thesis route, on one chunk of ``--count`` sorted neighbours of the default exhaustive grid (step 1e-6)
at tf = 1 s, and of the 2^20 genome grid: ``grid_energy`` against ``path_summary(kernel="window",
totals=("energy",))``, ``grid_ratio`` against ``path_summary(kernel="window", totals=())`` and ``grid_tf_min``
against ``tf_min(kernel="window")``, both programs in one process on one device, timed in interleaved rounds
(best of ``--repeats`` each), with the agreement of their values (the energy to round-off; the ratio, feasible,
ok and tf_min bit for bit). Prints the ratios; nothing is asserted. ``--record`` writes the record
docs/benchmarks/bench_dense_grid.json (experiments/_record.py), the performance page's source.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from _record import Record, add_record_flag  # noqa: E402
import trajax  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)


def _best(fn, repeats: int) -> float:
    import jax

    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    record = Record("bench_dense_grid")
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("--routes", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--count", type=int, default=65536, help="trajectories per chunk (a device's share)")
    p.add_argument("--samples", type=int, default=1001)
    p.add_argument("--repeats", type=int, default=5)
    add_record_flag(p)
    args = p.parse_args(argv)

    import jax
    import jax.numpy as jnp

    import trajax
    from trajax.evaluators.dense_grid import grid_energy, grid_ratio, grid_tf_min
    from trajax.evaluators.path_tables import build_tables, path_summary, tf_min
    from trajax.exact import default_exhaustive_grid, genome_grid
    from trajax.xla_options import ELEMENTAL, FUSION

    print(f"bench_dense_grid: {jax.devices()[0].platform} (one device), float64, N = {args.samples}, "
          f"{args.count:,} trajectories")
    rows = []
    robot = trajax.builtin_robot()
    n = args.samples
    for route in args.routes:
        tables = build_tables(robot, trajax.closed_form_path(robot, trajax.thesis_route(route)))
        grid = default_exhaustive_grid()
        start = (grid.size - args.count) // 2
        m = jnp.asarray(grid[start:start + args.count])
        tf = jnp.full(args.count, 1.0)
        genomes = genome_grid()
        g_start = (genomes.size - args.count) // 2
        mg = jnp.asarray(genomes[g_start:g_start + args.count])
        pairs = {
            "energy": (jax.jit(lambda m, tf: grid_energy(tables, robot, m, tf, samples=n), compiler_options=FUSION),
                       jax.jit(lambda m, tf: path_summary(tables, robot, m, tf, samples=n, kernel="window",
                                                          totals=("energy",)), compiler_options=FUSION), (m, tf)),
            "ratio": (jax.jit(lambda m, tf: grid_ratio(tables, robot, m, tf, samples=n), compiler_options=FUSION),
                      jax.jit(lambda m, tf: path_summary(tables, robot, m, tf, samples=n, kernel="window",
                                                         totals=()), compiler_options=FUSION), (m, tf)),
            "tf_min": (jax.jit(lambda m: grid_tf_min(tables, robot, m, samples=n), compiler_options=ELEMENTAL),
                       jax.jit(lambda m: tf_min(tables, robot, m, samples=n, kernel="window"),
                               compiler_options=ELEMENTAL), (mg,)),
        }
        for name, (dense, window, inputs) in pairs.items():
            got, want = jax.block_until_ready(dense(*inputs)), jax.block_until_ready(window(*inputs))
            t_dense, t_window = float("inf"), float("inf")
            for _ in range(args.repeats):  # interleaved
                t_dense = min(t_dense, _best(lambda: dense(*inputs), 1))
                t_window = min(t_window, _best(lambda: window(*inputs), 1))
            if name == "energy":
                e, w = np.asarray(got.energy), np.asarray(want.energy)
                agree = (f"energy max rel diff {np.max(np.abs(e - w) / np.abs(w)):.1e}, feasible and ok "
                         f"{'equal' if np.array_equal(got.feasible, want.feasible) and np.array_equal(got.ok, want.ok) else 'DIFFER'}")
            elif name == "ratio":
                r = np.maximum(np.asarray(want.max_torque_ratio), np.asarray(want.max_speed_ratio))
                same = (np.array_equal(np.asarray(got.ratio), r) and np.array_equal(got.feasible, want.feasible)
                        and np.array_equal(got.ok, want.ok))
                agree = f"ratio, feasible and ok {'bit for bit' if same else 'DIFFER'}"
            else:
                agree = f"tf_min {'bit for bit' if np.array_equal(np.asarray(got), np.asarray(want)) else 'DIFFERS'}"
            print(f"  route {route} {name:7s} dense {1e3 * t_dense:8.1f} ms  window {1e3 * t_window:8.1f} ms  "
                  f"{t_window / t_dense:5.2f}x  ({args.count / t_dense:,.0f} trajectories/s; {agree})")
            rows.append([route, name, f"{t_window / t_dense:.2f}×", 1e3 * t_dense, 1e3 * t_window,
                         args.count / t_dense, agree])
    record.table("Dense-grid kernels against the window kernel",
                 ["route", "what", "window / dense time", "dense (ms)", "window (ms)", "dense (trajectories/s)",
                  "agreement"], rows,
                 f"One chunk of {args.count:,} sorted neighbours, N = {args.samples}, one device, best of "
                 f"{args.repeats} interleaved rounds. energy and ratio: the default exhaustive grid at tf = 1 s; "
                 "tf_min: the 2^20 genome grid.")
    record.finish(args.record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
