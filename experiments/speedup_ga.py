"""The speed-up column of the thesis's Tables 6.3–6.6: the GA minimum-energy run of route 1 with serial
against batched evaluation of the population (thesis sections 3.1.1, 5.3, 6.4).

    python experiments/speedup_ga.py [--tf 1.0 ...] [--samples 1001] [--out experiments/out] [--record]

serial   the same GA (``trajax.optimisers.ga.init`` / ``ask`` / ``tell`` in a Python loop, eager) evaluating each
         individual with one jitted single-trajectory ``summarize`` call (``block_until_ready`` each), as a
         MATLAB-style implementation would
batched  ``trajax.optimisers.trajectory_ga.ga_search``: the whole GA one compiled ``lax.while_loop``, each
         generation's population one batched (sharded) call

Both use the thesis's GA settings (100 individuals, 20 bits, 5 flips, stop when the 96 best agree to 1e-6,
at most 200 generations) and the same seed; compile time is excluded (one warm-up run each) and reported.
The serial and batched evaluators are compiled separately and agree to rounding only, so the two GAs may
take different paths after a near tie; both answers are reported. Writes ``speedup_ga.json`` into ``--out``;
``--record`` writes the record docs/benchmarks/speedup_ga.json (experiments/_record.py), the performance page's
source.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from trajax.evaluators.direct import Summary, summarize  # noqa: E402
from trajax.joint_path import closed_form_path  # noqa: E402
from trajax.objectives import energy_terms  # noqa: E402
from trajax.optimisers import ga  # noqa: E402
from trajax.optimisers.trajectory_ga import ga_search  # noqa: E402
from trajax.app.outputs import device_description, write_json  # noqa: E402
from trajax.parsers import builtin_robot  # noqa: E402
from trajax.route import thesis_route  # noqa: E402
import trajax  # noqa: E402
from _record import Record, add_record_flag  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)

summarize_jit = jax.jit(summarize, static_argnames=("samples", "profile"))


def serial_objective(robot, route, samples: int, timer: list):
    """GA objective evaluating one individual per jitted call; adds the evaluation seconds to timer[0]."""
    def fn(index_m, tf):
        t0 = time.perf_counter()
        rows = [jax.block_until_ready(summarize_jit(robot, route, m, tf, samples=samples)) for m in index_m]
        timer[0] += time.perf_counter() - t0
        return energy_terms(Summary(*(jnp.stack(f) for f in zip(*rows))))
    return fn


def run_serial(robot, route, key, tf, cfg: ga.GAConfig, samples: int):
    timer = [0.0]
    fn = serial_objective(robot, route, samples, timer)
    t0 = time.perf_counter()
    key, k_init = jax.random.split(key)  # the key threading of ga.run
    state = ga.init(k_init, cfg)
    genomes = ga.ask(state, k_init)
    state = ga.tell(state, genomes, fn(ga.decode(genomes, cfg), tf))
    while not bool(state.converged) and int(state.generation) < cfg.max_generations:
        key, k_gen = jax.random.split(key)
        genomes = ga.ask(state, k_gen)
        state = ga.tell(state, genomes, fn(ga.decode(genomes, cfg), tf))
    return state, time.perf_counter() - t0, timer[0]


def main(argv=None) -> int:
    record = Record("speedup_ga")
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("--tf", type=float, nargs="+", default=[1.0], help="travel times (s)")
    p.add_argument("--samples", type=int, default=1001)
    p.add_argument("--route", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-generations", type=int, default=200)
    p.add_argument("--out", default=str(HERE / "out"))
    add_record_flag(p)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    robot = builtin_robot("thesis")
    route = closed_form_path(robot, thesis_route(args.route))  # the joint path
    cfg = ga.validate_ga_config(ga.GAConfig(max_generations=args.max_generations))
    key = jax.random.PRNGKey(args.seed)
    search = lambda tf: ga_search(robot, route, key, jnp.asarray(tf), jnp.asarray(cfg.max_generations, jnp.int32),
                                  objective="energy", ga_cfg=cfg, samples=args.samples, profile="octic",
                                  evaluator="direct")
    rows = []
    print(f"speedup_ga: route {args.route}, N = {args.samples}, {device_description()}")
    for tf in args.tf:
        t0 = time.perf_counter()
        jax.block_until_ready(search(tf))
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = jax.block_until_ready(search(tf))
        batched_s = time.perf_counter() - t0
        # warm-up of the serial path: the per-trajectory compile and the eager GA operators' compiles
        run_serial(robot, route, key, jnp.asarray(tf), cfg._replace(max_generations=1), args.samples)
        state, serial_s, serial_eval_s = run_serial(robot, route, key, jnp.asarray(tf), cfg, args.samples)
        row = {"tf": tf,
               "batched": {"wall_s": batched_s, "compile_s": max(0.0, first - batched_s),
                           "generations": int(res.generations), "evaluations": int(res.evaluations),
                           "best_index_m": float(res.best_index_m), "best_energy_J": float(res.best_objective),
                           "feasible": bool(res.feasible)},
               "serial": {"wall_s": serial_s, "evaluation_s": serial_eval_s,
                          "generations": int(state.generation), "evaluations": int(state.evaluations),
                          "best_index_m": float(state.best_index_m), "best_energy_J": float(state.best_objective),
                          "feasible": bool(state.best_violation <= 0)},
               "speedup": serial_s / batched_s,
               "speedup_per_evaluation": (serial_s / int(state.evaluations)) / (batched_s / int(res.evaluations))}
        rows.append(row)
        print(f"  tf = {tf:g} s: serial {serial_s:8.2f} s ({row['serial']['generations']} generations, "
              f"evaluation {serial_eval_s:.2f} s), batched {batched_s:8.3f} s ({row['batched']['generations']} "
              f"generations, compile {row['batched']['compile_s']:.1f} s): speed-up {row['speedup']:.1f}x; "
              f"E* = {row['serial']['best_energy_J']:.6f} / {row['batched']['best_energy_J']:.6f} J at index_m = "
              f"{row['serial']['best_index_m']:.6f} / {row['batched']['best_index_m']:.6f}")
    write_json(out / "speedup_ga.json", {"experiment": "speedup_ga", "route": args.route, "samples": args.samples,
                                         "ga": cfg._asdict(), "seed": args.seed, "device": device_description(),
                                         "rows": rows})
    print(f"wrote {out / 'speedup_ga.json'}")
    record.table(f"The GA minimum-energy run of route {args.route}: serial against batched evaluation",
                 ["tf (s)", "speed-up (serial / batched time)", "per evaluation", "serial (s)", "of it evaluating (s)",
                  "batched (s)",
                  "batched compile (s)", "generations serial / batched", "energy serial / batched (J)"],
                 [[r["tf"], f"{r['speedup']:.1f}×", f"{r['speedup_per_evaluation']:.1f}×", r["serial"]["wall_s"],
                   r["serial"]["evaluation_s"], r["batched"]["wall_s"], r["batched"]["compile_s"],
                   f"{r['serial']['generations']} / {r['batched']['generations']}",
                   f"{r['serial']['best_energy_J']:.6f} / {r['batched']['best_energy_J']:.6f}"] for r in rows],
                 f"N = {args.samples}, direct evaluator; the thesis's GA settings, seed {args.seed}. serial: the GA "
                 "in a Python loop, one jitted trajectory per call; batched: the whole GA one compiled program. "
                 "Compile times excluded from both (one warm-up run each).")
    record.finish(args.record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
