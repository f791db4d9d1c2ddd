"""GA + bisection for minimum time as one compiled program against the Python bisection, and the GA energy
run, on thesis routes 1-3 (thesis sections 3.1.1, 5.3, 5.4).

    python experiments/bench_ga_bisection.py [--routes 1 2 3] [--samples 1001] [--repeats 3] [--out DIR]
                                             [--host-devices N] [--record]

For each route (built-in robot, path evaluator, seed 0, the time mode's settings: tf_init = 1 s,
tf_lo = 0.2 s, tol_tf = 1e-3 s, tol_r = 1e-3, max_steps = 40, tf_max_cap = 60 s, 20 generations per step,
the GA's i-th call keyed by ``fold_in(key, i)``):

  python    ``bisect_min_time`` calling the jitted ``ga_search`` once per step (what the time mode runs today)
  compiled  ``trajax.optimisers.trajectory_ga.ga_bisect_min_time``: the bisection a ``lax.while_loop`` whose
            body is the GA's ``lax.while_loop``, one dispatch for the whole search
  energy    ``ga_search`` minimum energy at tf = 1 s (thesis settings, at most 200 generations)

The first call of each program in the process is timed as "first" (compile + run; routes 2 and 3 reuse
route 1's programs, the robot and path being traced); "wall" is the best of ``--repeats`` later calls.
The script checks that the compiled and the Python bisection give the same answer and history, bit for bit.
Writes ``bench_ga_bisection.json`` into ``--out``; ``--record`` writes the record
docs/benchmarks/bench_ga_bisection.json (experiments/_record.py), the performance page's source. Timings are of
this machine and its load at the time: not asserted anywhere.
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

import jax  # noqa: E402

from _record import Record, add_record_flag  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import trajax  # noqa: E402
from trajax.app.devices import configure_host_devices  # noqa: E402
from trajax.optimisers.bisection import bisect_min_time, to_bisection_result  # noqa: E402
from trajax.optimisers.ga import GAConfig  # noqa: E402
from trajax.optimisers.trajectory_ga import ga_bisect_min_time, ga_search  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)

TIME = dict(tf_lo=0.2, tol_tf=1e-3, tol_r=1e-3, max_steps=40, tf_max_cap=60.0)
GENERATIONS = 20


def timed(fn, repeats: int):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return out, first, best


def main(argv=None) -> int:
    record = Record("bench_ga_bisection")
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("--routes", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--samples", type=int, default=1001)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(HERE / "out"))
    p.add_argument("--host-devices", type=int, help="CPU host devices (default: one per usable core, as the "
                                                    "command line; the answers do not depend on it)")
    add_record_flag(p)
    args = p.parse_args(argv)
    configure_host_devices(args.host_devices)  # before the first JAX computation
    robot = trajax.builtin_robot()
    key = jax.random.PRNGKey(args.seed)
    time_cfg = GAConfig(max_generations=GENERATIONS)  # the time mode's [ga] default
    rows = []
    print(f"bench_ga_bisection: N = {args.samples}, {jax.devices()[0].platform} x{len(jax.devices())}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    for route_no in args.routes:
        path = trajax.closed_form_path(robot, trajax.thesis_route(route_no))

        def python_bisection():
            calls = [0]

            def ratio_ga(tf):
                res = ga_search(robot, path, jax.random.fold_in(key, calls[0]), jnp.asarray(tf),
                                jnp.asarray(GENERATIONS, jnp.int32), objective="ratio", ga_cfg=time_cfg,
                                samples=args.samples, profile="octic", evaluator="path")
                calls[0] += 1
                return float(res.best_index_m), float(res.best_objective)

            return bisect_min_time(ratio_ga, 1.0, **TIME)

        def compiled_bisection():
            return ga_bisect_min_time(robot, path, key, 1.0, generations=GENERATIONS, ga_cfg=time_cfg,
                                      samples=args.samples, evaluator="path", **TIME)

        def energy():
            return ga_search(robot, path, key, jnp.asarray(1.0), jnp.asarray(200, jnp.int32), objective="energy",
                             ga_cfg=GAConfig(), samples=args.samples, profile="octic", evaluator="path")

        py, py_first, py_wall = timed(python_bisection, args.repeats)
        co, co_first, co_wall = timed(compiled_bisection, args.repeats)
        en, en_first, en_wall = timed(energy, args.repeats)
        same = repr(to_bisection_result(co)) == repr(py)
        row = {"route": route_no,
               "python": {"tf": py.tf, "index_m": py.index_m, "ratio": py.ratio, "steps": py.steps,
                          "calls": len(py.history), "first_s": py_first, "wall_s": py_wall},
               "compiled": {"tf": float(co.tf), "index_m": float(co.index_m), "ratio": float(co.ratio),
                            "steps": int(co.steps), "calls": int(co.calls),
                            "generations": int(co.h_generations.sum()), "evaluations": int(co.h_evaluations.sum()),
                            "first_s": co_first, "compile_s": max(0.0, co_first - co_wall), "wall_s": co_wall},
               "identical": same,
               "energy": {"index_m": float(en.best_index_m), "energy_J": float(en.best_objective),
                          "generations": int(en.generations), "first_s": en_first,
                          "compile_s": max(0.0, en_first - en_wall), "wall_s": en_wall}}
        rows.append(row)
        print(f"  route {route_no}: tf_min {row['compiled']['tf']:.7f} s at index_m {row['compiled']['index_m']:.6f}"
              f" ({row['compiled']['calls']} GA calls, {row['compiled']['generations']} generations); "
              f"python {py_wall:.3f} s (first {py_first:.1f} s), compiled {co_wall:.3f} s "
              f"(first {co_first:.1f} s), identical: {same}; energy GA {en_wall:.3f} s (first {en_first:.1f} s, "
              f"{row['energy']['generations']} generations, E {row['energy']['energy_J']:.6f} J)")
    record.table("Minimum time: the compiled GA + bisection against the Python bisection",
                 ["route", "python / compiled time", "compiled (s)", "python (s)", "compiled, first call (s)",
                  "tf_min (s)", "GA calls", "generations", "same answer and history"],
                 [[r["route"], f"{r['python']['wall_s'] / r['compiled']['wall_s']:.2f}×", r["compiled"]["wall_s"],
                   r["python"]["wall_s"], r["compiled"]["first_s"], f"{r['compiled']['tf']:.7f}",
                   r["compiled"]["calls"], r["compiled"]["generations"],
                   "bit for bit" if r["identical"] else "NO"] for r in rows],
                 f"N = {args.samples}, GA population 100, {GENERATIONS} generations per bisection step, seed "
                 f"{args.seed}; best of {args.repeats} calls after the first (the first includes the compile; "
                 "routes 2 and 3 reuse route 1's programs).")
    record.table("Minimum energy at tf = 1 s: the GA",
                 ["route", "GA (s)", "first call (s)", "generations", "energy (J)"],
                 [[r["route"], r["energy"]["wall_s"], r["energy"]["first_s"], r["energy"]["generations"],
                   f"{r['energy']['energy_J']:.6f}"] for r in rows],
                 f"The thesis's GA settings (at most 200 generations); best of {args.repeats}.")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_ga_bisection.json").write_text(json.dumps(
        {"experiment": "bench_ga_bisection", "samples": args.samples, "seed": args.seed, "settings": TIME,
         "generations": GENERATIONS, "machine": {"platform": platform.platform(), "cores": os.cpu_count(),
                                                 "jax": jax.__version__, "load_1min": os.getloadavg()[0]},
         "rows": rows}, indent=1) + "\n")
    record.finish(args.record)
    return 0 if all(r["identical"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
