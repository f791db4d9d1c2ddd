"""Sweep throughput: a 200 x 60 index_m x tf grid on thesis route 1 (N = 1001) through the sweep's population
evaluator, against the same grid trajectory by trajectory (the aim: at least 5x).

    python experiments/bench_sweep.py [--index-m-num 200] [--tf-num 60] [--single 300] [--out DIR]
                                      [--host-devices N] [--record]

Three ways to the same numbers, in one process:

  window   what ``kind = "sweep"`` runs: ``trajax.sweep.run_sweep`` over chunks of the grid (one chunk of the
           whole grid here, as the sweep mode's default chunk allows), the path evaluator's sorted-population
           kernel (``path_summary(kernel="window")``, the energy alone among the integrals: ``SWEEP_TOTALS``),
           sharded over the host devices
  gather   the same loop with the gather kernel (``kernel="gather"``, what a GA population uses)
  single   the path evaluator one trajectory per call (``PathEvaluator`` on a () batch, jitted), in a Python
           loop over the first ``--single`` grid points, its rate extrapolated to the grid

Every rate excludes compilation (each program is called once before it is timed); the window and gather
results must be equal bit for bit and equal the single-trajectory ones to 1e-12 (the script checks and
exits 1 otherwise). Prints and writes ``bench_sweep.json`` into ``--out``; ``--record`` writes the record
docs/benchmarks/bench_sweep.json (experiments/_record.py), the performance page's source. Timings are of this
machine at the time of the run: never asserted anywhere.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from _record import Record, add_record_flag  # noqa: E402

from trajax.app.devices import configure_host_devices  # noqa: E402
import trajax  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)


def main(argv=None) -> int:
    record = Record("bench_sweep")
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("--index-m-num", type=int, default=200)
    p.add_argument("--tf-num", type=int, default=60)
    p.add_argument("--samples", type=int, default=1001)
    p.add_argument("--single", type=int, default=300, help="grid points timed one by one (extrapolated)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--host-devices", type=int, help="CPU host devices (default: one per usable core)")
    p.add_argument("--out", default=str(HERE / "out"))
    add_record_flag(p)
    args = p.parse_args(argv)
    configure_host_devices(args.host_devices)  # before the first JAX computation

    import jax
    import jax.numpy as jnp

    import trajax
    from trajax.evaluators.path_tables import PathEvaluator, build_tables
    from trajax.evaluators.population import make_population_evaluator
    from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
    from trajax.sweep import SWEEP_TOTALS, SweepGrid, run_sweep

    robot = trajax.builtin_robot()
    path = trajax.closed_form_path(robot, trajax.thesis_route(1))
    tables = build_tables(robot, path)
    grid = SweepGrid(np.linspace(INDEX_M_MIN, INDEX_M_MAX, args.index_m_num), np.linspace(0.3, 1.5, args.tf_num))
    n = grid.n_points
    devices = jax.local_devices()
    print(f"bench_sweep: route 1, {args.index_m_num} x {args.tf_num} = {n:,} trajectories, N = {args.samples}, "
          f"{devices[0].platform} x{len(devices)}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")

    def sweep_with(kernel):
        fn = make_population_evaluator(robot, None, samples=args.samples, evaluator="path", tables=tables,
                                       kernel=kernel, totals=SWEEP_TOTALS)
        run_sweep(fn, grid, n, jnp.float64)  # compile
        best, res = float("inf"), None
        for _ in range(args.repeats):
            res, stats = run_sweep(fn, grid, n, jnp.float64)
            best = min(best, stats.wall_s)
        return res, best

    window, t_window = sweep_with("window")
    gather, t_gather = sweep_with("gather")
    same = all(np.array_equal(getattr(window, f), getattr(gather, f)) for f in window._fields)

    ev = PathEvaluator(tables, robot, args.samples)
    one = jax.jit(lambda m, tf: ev(m, tf).energy)
    flat_m = np.repeat(grid.index_m, grid.tf.size)[:args.single]
    flat_tf = np.tile(grid.tf, grid.index_m.size)[:args.single]
    one(jnp.asarray(flat_m[0]), jnp.asarray(flat_tf[0])).block_until_ready()
    t0 = time.perf_counter()
    single = np.array([float(one(jnp.asarray(m), jnp.asarray(tf))) for m, tf in zip(flat_m, flat_tf)])
    t_single = (time.perf_counter() - t0) * n / args.single
    close = bool(np.allclose(single, window.energy_J[:args.single], rtol=1e-12, atol=0))

    rates = {"window": n / t_window, "gather": n / t_gather, "single": n / t_single}
    for name, rate in rates.items():
        print(f"  {name:<7} {rate:12,.0f} trajectories/s" + ("  (extrapolated from "
                                                             f"{args.single} trajectories)" if name == "single" else ""))
    print(f"  window / single {rates['window'] / rates['single']:.1f}x, window / gather "
          f"{rates['window'] / rates['gather']:.2f}x; window == gather bit for bit: {same}; single within 1e-12: "
          f"{close}")
    record.table(f"Sweep of route 1: {args.index_m_num} × {args.tf_num} = {n:,} trajectories",
                 ["evaluation", "rate / single's", "trajectories/s", "seconds for the grid"],
                 [[name, f"{rate / rates['single']:.1f}×", rate, n / rate] for name, rate in rates.items()],
                 f"N = {args.samples}, {devices[0].platform} × {len(devices)} devices; window and gather best "
                 f"of {args.repeats}; single extrapolated from {args.single} trajectories one per call. window == "
                 f"gather bit for bit: {'yes' if same else 'NO'}; single within 1e-12: {'yes' if close else 'NO'}.")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_sweep.json").write_text(json.dumps(
        {"experiment": "bench_sweep", "grid": [args.index_m_num, args.tf_num], "samples": args.samples,
         "rates_traj_per_s": rates, "seconds": {"window": t_window, "gather": t_gather, "single": t_single},
         "identical": same, "single_close": close,
         "machine": {"platform": platform.platform(), "processor": platform.processor(), "cores": os.cpu_count(),
                     "devices": f"{devices[0].platform} x{len(devices)}", "jax": jax.__version__,
                     "load_1min": os.getloadavg()[0]}}, indent=1) + "\n")
    record.finish(args.record)
    return 0 if same and close else 1


if __name__ == "__main__":
    raise SystemExit(main())
