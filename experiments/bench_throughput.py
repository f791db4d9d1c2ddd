"""Throughput of the trajectory evaluator: serial, vmap, sharded and a NumPy + Pinocchio peer (one machine).

    python experiments/bench_throughput.py [--out experiments/out] [--quick] [--record]

Built-in robot, thesis route 2 (it crosses the wrist singularity), N = 1001 samples per trajectory (51 with
--quick), random (index_m, tf) populations of sizes 1, 10, 100, 1000, 10000 (1 and 4 with --quick):

  serial   one jitted single-trajectory ``summarize`` per individual in a Python loop (block_until_ready each)
  vmap     one jitted call for the whole population on one device (``trajax.evaluators.direct.batch_summary``:
           a map over its trajectories; the column keeps the name of the vmap it once was)
  sharded  the same through ``trajax.evaluators.sharding.shard_batched`` over all local devices as the population
           evaluator shards it (``spmd=False``: each device's block by the one-device program; on a CPU the
           script asks XLA for one host device per core, ``--host-devices``; with one device it is the vmap call)
  path     the population evaluator the GA, sweeps and exhaustive search use by default: the route's
           path-dynamics tables (built once, timed separately) interpolated at every sample, sharded
  peer     NumPy closed-form IK + ``np.gradient`` rates + ``pin.rnea`` per sample (experiments/_pin_chain.py),
           float64 only (Pinocchio's Python bindings are double precision)

Compile time is excluded from the throughput (every shape is warmed up once) and reported separately as the
first call's time minus the steady time. Each number is the best of a few repetitions (the minimum is the
least disturbed by other processes on a shared machine). Serial and peer are timed on at most
``--serial-max`` / ``--peer-max`` individuals and their per-trajectory rate is extrapolated to the larger
populations (flagged ``extrapolated``); a batched call that would not have fitted in memory as a vmap is run
in equal sub-batches through one compiled function (flagged ``sub_batches``).

Four more sections (each can be switched off):

  kernels   the path evaluator's "gather" kernel against its default "auto" (sorted: the population sorted by
            index_m before it is split over the devices, the window kernel on each device's slice, results put
            back in order) on random populations of
            ``--kernel-populations`` (10,000 and 100,000), checked to agree (totals and ratios within
            SORTED_RTOL relative, the work relative to the energy, the rest equal; the largest relative
            difference printed), and "auto" with
            the energy alone among the integrals (``totals=("energy",)``, what a search of the energy asks for;
            the same bits for what it computes) (skipped by --quick)

  roofline  this machine's measured float64 FMA peak and table-read (gather) bandwidth (experiments/_roofline.py),
            measured before and after the throughput runs (the best of the two: other processes only slow a
            kernel down), and the path evaluator's achieved fraction of each (PATH_FMA_PER_SAMPLE,
            PATH_BYTES_PER_SAMPLE). At one sample the evaluator's rows lie in a band (s is linear in index_m),
            so its reads fall between the random and the sequential patterns
  mjx       MuJoCo MJX (``pip install .[bench]``) as a batched inverse-dynamics peer: the thesis robot from its
            URDF, ``jax.vmap(mjx.inverse)`` beside ``jax.vmap(trajax.dynamics.rnea)`` on the same states
            (q, qd, qdd of the same trajectories), after a check that the torques agree
            (experiments/_mjx_peer.py); without mujoco one line says so and only this section is skipped
  tables    ``build_tables`` compile and run times for the thesis robot's closed-form route 1 and for the
            UR5 on a Cartesian line with a turn through the numerical IK (the README's UR5 move, in the
            DH base frame of trajax/robots/ur5.toml); in a fresh process, before anything else compiles

Writes ``bench_throughput.json`` (machine, versions, settings, every timing, ratios, a stage breakdown, the
three sections) and ``bench_throughput.png`` into ``--out``; ``--record`` writes the record
docs/benchmarks/bench_throughput.json (experiments/_record.py), the performance page's source.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def parse_args(argv=None):
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("--out", default=str(HERE / "out"), help="output folder (default experiments/out/)")
    p.add_argument("--quick", action="store_true", help="smoke mode: populations 1 and 4, N = 51, float64")
    p.add_argument("--samples", type=int, help="samples per trajectory (default 1001; 51 with --quick)")
    p.add_argument("--populations", type=int, nargs="+", help="population sizes")
    p.add_argument("--precisions", nargs="+", choices=("float64", "float32"), help="default both (quick: f64)")
    p.add_argument("--serial-max", type=int, default=100, help="most individuals timed serially (and peer)")
    p.add_argument("--peer-max", type=int, default=100, help="most individuals timed with the peer")
    p.add_argument("--host-devices", type=int,
                   help="CPU only: XLA host devices for 'sharded' (default: cores; 1 with --quick)")
    p.add_argument("--min-time", type=float, help="repeat a timing until this many seconds (1; quick 0)")
    p.add_argument("--max-reps", type=int, help="at most this many repetitions (5; quick 2)")
    p.add_argument("--memory-fraction", type=float, default=0.4,
                   help="largest batched call: this fraction of MemAvailable")
    p.add_argument("--no-breakdown", action="store_true", help="skip the stage breakdown")
    p.add_argument("--no-roofline", action="store_true", help="skip the FMA peak / gather bandwidth section")
    p.add_argument("--no-mjx", action="store_true", help="skip the MuJoCo MJX peer")
    p.add_argument("--no-tables", action="store_true", help="skip the table build timings")
    p.add_argument("--no-kernels", action="store_true", help="skip the path-kernel comparison (skipped by --quick)")
    p.add_argument("--kernel-populations", type=int, nargs="+", default=[10000, 100000],
                   help="populations of the path-kernel comparison")
    p.add_argument("--mjx-populations", type=int, nargs="+",
                   help="trajectories whose N samples each are the MJX / RNEA states (default 1 10 100; quick 1)")
    p.add_argument("--mjx-chunk", type=int, default=10010, help="most states per vmapped MJX / RNEA call")
    sys.path.insert(0, str(HERE))
    from _record import add_record_flag
    add_record_flag(p)
    a = p.parse_args(argv)
    a.samples = a.samples or (51 if a.quick else 1001)
    a.populations = a.populations or ([1, 4] if a.quick else [1, 10, 100, 1000, 10000])
    a.precisions = a.precisions or (["float64"] if a.quick else ["float64", "float32"])
    a.mjx_populations = a.mjx_populations or ([1] if a.quick else [1, 10, 100])
    if a.quick:
        a.no_breakdown = True
        a.no_kernels = True
    a.min_time = (0.0 if a.quick else 1.0) if a.min_time is None else a.min_time
    a.max_reps = (2 if a.quick else 5) if a.max_reps is None else a.max_reps
    if a.host_devices is None:
        a.host_devices = 1 if a.quick else (os.cpu_count() or 1)
    return a


ARGS = parse_args() if __name__ == "__main__" else None
if ARGS is not None and ARGS.host_devices > 1 and "xla_force_host_platform_device_count" not in os.environ.get(
        "XLA_FLAGS", ""):
    # Must happen before jax is imported. Ignored by GPU/TPU backends.
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={ARGS.host_devices}").strip()

import functools  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
import _pin_chain as peer  # noqa: E402
from _machine import cpu_model  # noqa: E402
from _record import Record  # noqa: E402
import _roofline as roofline  # noqa: E402

from trajax.dynamics import rnea  # noqa: E402
from trajax.evaluators.common import time_samples  # noqa: E402
from trajax.evaluators.direct import batch_summary, summarize  # noqa: E402
from trajax.joint_path import closed_form_path  # noqa: E402
from trajax.app.outputs import device_description, write_json  # noqa: E402
from trajax.evaluators.sharding import shard_batched  # noqa: E402
from trajax.app.plots import plot_speedup  # noqa: E402
from trajax.evaluators.population import make_population_evaluator  # noqa: E402
from trajax.evaluators import path_tables  # noqa: E402
from trajax.parsers import builtin_robot  # noqa: E402
from trajax.route import thesis_route  # noqa: E402

import trajax  # noqa: E402

trajax.configure()  # float64 and the library's XLA options (trajax.precision)
# Compile times are only measured in a process that compiles: the persistent compilation cache is off here
# unless TRAJAX_CACHE_DIR is set explicitly (the test suite does, so that its smoke run reuses the programs the
# suite compiled); the JSON and the header say which.
CACHE = None
if os.environ.get("TRAJAX_CACHE_DIR", "").strip():
    from trajax.app.cache import enable_compilation_cache  # noqa: E402

    CACHE = enable_compilation_cache()
ROUTE = 2
BYTES_PER_SAMPLE_F64 = 1536  # measured intermediates of the direct evaluator (trajax/sweep.py)
N_JOINTS = 6
# Floating-point operations of the path evaluator (path_tables.path_summary) per sample of one trajectory,
# 6 joints, each a multiply, an add or a fused multiply-add, counted as one FMA-unit operation:
#   profile sigma, sigma', sigma'' = term0 + m term1                         3
#   s = L sigma; x = s (G - 1) / L; t = x - floor(x)                         3
#   Horner step of the cubic for 4 n = 24 functions, 3 FMA each            72
#   s_dot = (L / tf) sigma', s_ddot = (L / tf^2) sigma'', s_dot^2            3
#   tau = a s_ddot + b s_dot^2 + g: 2 FMA x 6                               12
#   qd = q' s_dot: 6
#   power sum_k |tau_k| |qd_k| and rate sum_k tau_k qd_k: 6 FMA each        12
#   energy += w power, work += w rate                                        2
#                                                                    total 113
# (abs and max, 30 per sample, are not counted). "About 100" per sample is this count rounded.
PATH_FMA_PER_SAMPLE = 3 + 3 + 3 * 4 * N_JOINTS + 3 + 2 * N_JOINTS + N_JOINTS + 2 * N_JOINTS + 2
# Bytes per sample of one trajectory: one gathered row of the cubic coefficients, 16 n float64 = 96 doubles.
PATH_BYTES_PER_SAMPLE = 16 * N_JOINTS * 8
summarize_jit = jax.jit(summarize, static_argnames=("samples", "profile"))


def machine() -> dict:
    cpu = cpu_model()
    import jaxlib
    import pinocchio

    return {"cpu": cpu, "cores": os.cpu_count(), "device": device_description(), "jax": jax.__version__,
            "jaxlib": jaxlib.__version__, "numpy": np.__version__, "pinocchio": pinocchio.__version__,
            "python": platform.python_version(), "load_average": list(os.getloadavg())}


def mem_available() -> float:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable"):
                return float(line.split()[1]) * 1024
    except OSError:
        pass
    return 8e9


def population(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    return rng.uniform(35 / 24, 35 / 16, n), rng.uniform(0.5, 1.5, n)


def timed(fn, min_time: float, max_reps: int):
    """(first call s, best steady s, reps): fn() must block until its result is ready."""
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    times = []
    while len(times) < max(1, max_reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if sum(times) >= min_time:
            break
    return first, min(times), len(times)


def entry(pop, timed_pop, steady, first, reps, samples, extrapolated=None, **extra):
    """One timing: ``timed_pop`` trajectories took ``steady`` s (best of ``reps``), the first call ``first`` s."""
    rate = timed_pop / steady
    return {"population": pop, "timed_population": timed_pop, "traj_per_s": rate, "samples_per_s": rate * samples,
            "wall_s": steady * pop / timed_pop, "compile_s": max(0.0, first - steady), "reps": reps,
            "extrapolated": timed_pop < pop if extrapolated is None else extrapolated, **extra}


def bench_precision(args, dtype_name: str, log) -> dict:
    dtype = jnp.float32 if dtype_name == "float32" else jnp.float64
    robot = builtin_robot("thesis").astype(dtype)
    route = closed_form_path(builtin_robot("thesis"), thesis_route(ROUTE)).astype(dtype)  # the joint path
    n = args.samples
    batched = functools.partial(batch_summary, robot, route, samples=n)
    sharded = shard_batched(batched, spmd=False)  # as make_population_evaluator shards the direct evaluator
    n_dev = len(jax.local_devices())
    per_traj_bytes = BYTES_PER_SAMPLE_F64 * n * np.dtype(dtype).itemsize / 8
    max_batch = max(n_dev, int(args.memory_fraction * mem_available() / per_traj_bytes) // n_dev * n_dev)
    out = {"serial": [], "vmap": [], "sharded": [], "path": [], "peer": []}
    # path: the population evaluator the GA, sweeps and exhaustive search use (path-dynamics tables,
    # built once per route; the build is timed separately)
    t0 = time.perf_counter()
    path_fn = make_population_evaluator(robot, route, samples=n, evaluator="path")
    out["path_tables_build_s"] = time.perf_counter() - t0

    # serial: one jitted single-trajectory call per individual
    k = min(max(args.populations), args.serial_max)
    m_np, tf_np = population(k)
    ms = [jnp.asarray(x, dtype) for x in m_np]
    tfs = [jnp.asarray(x, dtype) for x in tf_np]

    def serial_loop(count):
        for i in range(count):
            jax.block_until_ready(summarize_jit(robot, route, ms[i], tfs[i], samples=n))

    t0 = time.perf_counter()
    serial_loop(1)
    serial_compile = time.perf_counter() - t0
    serial_rate = {}
    for pop in args.populations:
        tp = min(pop, k)
        first, steady, reps = timed(lambda: serial_loop(tp), args.min_time, args.max_reps)
        out["serial"].append(entry(pop, tp, steady, first + serial_compile, reps, n))
        serial_compile = 0.0
        serial_rate[pop] = out["serial"][-1]["traj_per_s"]
        log(f"  {dtype_name} serial  P={pop:>6}: {out['serial'][-1]['traj_per_s']:10.1f} traj/s"
            + (" (extrapolated)" if tp != pop else ""))

    for name, fn in (("vmap", batched), ("sharded", sharded), ("path", path_fn)):
        for pop in args.populations:
            m_np, tf_np = population(pop)
            # the direct evaluator's memory cap (its per-sample intermediates); the path evaluator's own memory
            # is its tables and a few numbers per trajectory: the whole population in one call
            sub = pop if name == "path" else min(pop, max_batch)
            n_sub = math.ceil(pop / sub)
            m = jnp.asarray(np.resize(m_np, n_sub * sub), dtype).reshape(n_sub, sub)
            tf = jnp.asarray(np.resize(tf_np, n_sub * sub), dtype).reshape(n_sub, sub)

            def call():
                for j in range(n_sub):
                    jax.block_until_ready(fn(m[j], tf[j]))

            first, steady, reps = timed(call, args.min_time, args.max_reps)
            out[name].append(entry(pop, n_sub * sub, steady, first, reps, n, extrapolated=False,
                                   sub_batches=n_sub, devices=n_dev if name in ("sharded", "path") else 1))
            log(f"  {dtype_name} {name:<7} P={pop:>6}: {out[name][-1]['traj_per_s']:10.1f} traj/s "
                f"(compile {out[name][-1]['compile_s']:.1f} s" + (f", {n_sub} sub-batches" if n_sub > 1 else "")
                + ")")

    if dtype_name == "float64":
        model = peer.build_model(builtin_robot("thesis"))
        data = model.createData()
        chain = peer.chain_of(builtin_robot("thesis"))
        r64 = thesis_route(ROUTE)
        start, end, rot = (np.asarray(x) for x in (r64.start, r64.end, r64.rotation))
        kp = min(max(args.populations), args.peer_max)
        m_np, tf_np = population(kp)
        stage_times = []

        def peer_loop(count):
            for i in range(count):
                stage_times.append(peer.evaluate(model, data, chain, start, end, rot, m_np[i], tf_np[i], n).times)

        for pop in args.populations:
            tp = min(pop, kp)
            first, steady, reps = timed(lambda: peer_loop(tp), args.min_time, args.max_reps)
            out["peer"].append(entry(pop, tp, steady, first, reps, n))
            log(f"  {dtype_name} peer    P={pop:>6}: {out['peer'][-1]['traj_per_s']:10.1f} traj/s"
                + (" (extrapolated)" if tp != pop else ""))
        out["peer_stages_s_per_traj"] = {s: float(np.median([t[s] for t in stage_times])) for s in stage_times[0]}
        # agreement of the peer with trajax (finite differences vs exact rates)
        few = min(4, kp)  # the first (at most) 4 individuals
        ref = batch_summary(builtin_robot("thesis"), closed_form_path(builtin_robot("thesis"), r64),
                            jnp.asarray(m_np[:few]), jnp.asarray(tf_np[:few]), samples=n)
        got = [peer.evaluate(model, data, chain, start, end, rot, m_np[i], tf_np[i], n).energy for i in range(few)]
        out["peer_energy_rel_diff"] = float(np.max(np.abs(np.array(got) / np.asarray(ref.energy) - 1.0)))
    return out


# the UR5 move of the README (start, end and tool orientations given there in the URDF's base_link frame,
# which is the DH base turned by pi about z), in ur5.toml's DH base frame: x, y and the yaw turned by pi
UR5_ROUTE = dict(start=(-0.5337, -0.3104, 0.1228), end=(-0.40, -0.10, 0.30), rpy_deg=(180.0, 0.0, 100.0),
                 rpy_deg_end=(170.0, 15.0, 120.0))
UR5_SEED_DEG = (20.0, -60.0, 100.0, -130.0, -90.0, 10.0)


def _build_timing(robot, path, min_time: float, max_reps: int) -> dict:
    """``build_tables`` on its default grid, called exactly as ``make_population_evaluator`` calls it (no grid
    argument: a different call signature would compile again), so that the path evaluator reuses this compile.
    The first call traces, compiles and runs; compile_s = first call - best later run."""
    first, steady, reps = timed(lambda: jax.block_until_ready(path_tables.build_tables(robot, path)),
                                min_time, max_reps)
    tables = path_tables.build_tables(robot, path)
    return {"grid": path_tables.DEFAULT_GRID, "first_call_s": first, "compile_s": max(0.0, first - steady), "run_s": steady,
            "reps": reps, "reachable": bool(tables.reachable), "finite": bool(jnp.all(jnp.isfinite(tables.coeffs)))}


def tables_section(args, log) -> dict:
    """Table build times: thesis robot, closed-form route 1; UR5, numerical IK (skipped with --quick)."""
    from trajax.compiled import numerical_ik_path
    from trajax.route import make_route

    grid = path_tables.DEFAULT_GRID
    out = {"grid": grid}
    robot = builtin_robot("thesis")
    t0 = time.perf_counter()
    path = closed_form_path(robot, thesis_route(1))
    out["thesis_route1_closed_form"] = {"path_setup_s": time.perf_counter() - t0,
                                        **_build_timing(robot, path, args.min_time, args.max_reps)}
    if args.quick:
        out["ur5_numerical_ik"] = {"skipped": "--quick (its first compile alone takes longer than the smoke test)"}
    else:
        ur5 = builtin_robot("ur5")
        t0 = time.perf_counter()
        route = make_route(**UR5_ROUTE)
        path = numerical_ik_path(ur5, route, np.radians(UR5_SEED_DEG))  # start solve + continuation check
        out["ur5_numerical_ik"] = {"path_setup_s": time.perf_counter() - t0, "route": UR5_ROUTE,
                                   "length_m": float(route.length),
                                   **_build_timing(ur5, path, args.min_time, args.max_reps)}
    for name in ("thesis_route1_closed_form", "ur5_numerical_ik"):
        e = out[name]
        if "skipped" in e:
            log(f"  tables {name:<26} skipped: {e['skipped']}")
        else:
            log(f"  tables {name:<26} G={grid}: path set-up {e['path_setup_s']:6.2f} s, first call "
                f"{e['first_call_s']:6.2f} s = compile {e['compile_s']:6.2f} s + run {e['run_s']:.4f} s")
    return out


def measure_ceilings(args) -> dict:
    """One measurement of the FMA peak and the gather bandwidth (tiny sizes with --quick)."""
    if args.quick:
        fma = roofline.fma_peak(width=256, steps=20, shapes=((8, 8),), min_time=0.0, max_reps=1)
        gather = roofline.gather_bandwidth(tables=(65, 257), batch=64, samples=11, min_time=0.0, max_reps=1)
    else:
        fma = roofline.fma_peak(min_time=args.min_time, max_reps=args.max_reps)
        gather = roofline.gather_bandwidth(tables=sorted({1025, 4097, path_tables.DEFAULT_GRID}),
                                           min_time=args.min_time, max_reps=args.max_reps)
    return {"fma": fma, "gather": gather, "load_average": list(os.getloadavg())}


def best_ceilings(measurements) -> tuple[dict, dict]:
    """The least disturbed of several measurements (a shared machine only ever slows a kernel down):
    the largest FMA rate, and per table and pattern the largest bandwidth."""
    fma = max((m["fma"] for m in measurements), key=lambda f: f["fma_per_s"])
    gather = json.loads(json.dumps(measurements[0]["gather"]))
    for m in measurements[1:]:
        for nodes, table in m["gather"]["tables"].items():
            for pattern in ("random", "sequential"):
                if table[pattern]["bytes_per_s"] > gather["tables"][nodes][pattern]["bytes_per_s"]:
                    gather["tables"][nodes][pattern] = table[pattern]
    return fma, gather


def roofline_section(args, results, measurements, log, kernels=None) -> dict:
    """Measured FMA peak and gather bandwidth; the path evaluator's fraction of each (float64); with the
    kernel comparison, the sorted kernel's fraction of the FMA peak (it reads two rows per block, not a row
    per trajectory)."""
    grid = path_tables.DEFAULT_GRID
    fma, gather = best_ceilings(measurements)
    # the measured table nearest the evaluator's grid
    bw_nodes = min(gather["tables"], key=lambda k: abs(int(k) - grid))
    bw = gather["tables"][bw_nodes]
    log(f"  roofline FMA peak {fma['fma_per_s'] / 1e9:7.2f} G FMA/s ({fma['devices']} devices, float64, XLA's "
        f"{fma['best_shape']['emitter']} emitters)")
    for k, v in gather["tables"].items():
        log(f"  roofline gather G={k:>5} ({v['table_bytes'] / 2**20:5.2f} MiB): random "
            f"{v['random']['bytes_per_s'] / 1e9:6.2f} GB/s, sequential {v['sequential']['bytes_per_s'] / 1e9:6.2f} GB/s")
    path = []
    for e in results.get("float64", {}).get("path", []):
        sps = e["samples_per_s"]
        fma_rate, read_rate = sps * PATH_FMA_PER_SAMPLE, sps * PATH_BYTES_PER_SAMPLE
        path.append({"population": e["population"], "traj_per_s": e["traj_per_s"], "fma_per_s": fma_rate,
                     "read_bytes_per_s": read_rate, "fraction_of_fma_peak": fma_rate / fma["fma_per_s"],
                     "fraction_of_random_read": read_rate / bw["random"]["bytes_per_s"],
                     "fraction_of_sequential_read": read_rate / bw["sequential"]["bytes_per_s"]})
    sorted_rows = [{"population": r["population"], "traj_per_s": r["auto"]["traj_per_s"],
                    "fraction_of_fma_peak": r["auto"]["samples_per_s"] * PATH_FMA_PER_SAMPLE / fma["fma_per_s"]}
                   for r in (kernels or {}).get("rows", [])]
    return {"fma": fma, "gather": gather, "measurements": measurements, "path_fma_per_sample": PATH_FMA_PER_SAMPLE,
            "path_bytes_per_sample": PATH_BYTES_PER_SAMPLE, "path_grid": grid, "bandwidth_table_nodes": int(bw_nodes),
            "path_float64": path, "path_sorted_float64": sorted_rows}


def kernels_section(args, log) -> dict:
    """The path evaluator's kernels on the same random populations (float64, all local devices): "gather"
    (a table row per trajectory and sample) and "auto", the population evaluator's default ("sorted" for a
    population of at least SORTED_MIN: sorted by index_m before it is split over the devices, the window
    kernel's anchored step on each device's slice, results put back). Their values are checked to agree
    (SORTED_RTOL) before timing."""
    robot = builtin_robot("thesis")
    route = closed_form_path(robot, thesis_route(ROUTE))
    tables = path_tables.build_tables(robot, route)
    rows = []
    for pop in args.kernel_populations:
        m_np, tf_np = population(pop, seed=1)
        m, tf = jnp.asarray(m_np), jnp.asarray(tf_np)
        row = {"population": pop}
        outs = {}
        for kernel in ("gather", "auto"):
            fn = make_population_evaluator(robot, None, samples=args.samples, evaluator="path", tables=tables,
                                           kernel=kernel)
            outs[kernel] = jax.block_until_ready(fn(m, tf))
            first, steady, reps = timed(lambda: jax.block_until_ready(fn(m, tf)), args.min_time, args.max_reps)
            row[kernel] = entry(pop, pop, steady, first, reps, args.samples, extrapolated=False)
        row["max_rel_diff"], agree = 0.0, True
        energy = np.asarray(outs["gather"].energy)
        for field, a, b in zip(outs["gather"]._fields, outs["gather"], outs["auto"]):
            if a is None:
                continue
            a, b = np.asarray(a), np.asarray(b)
            if a.dtype.kind == "f":
                # the work against the energy (route 2 is closed: its work is ~1e-14 J of rounding)
                scale = np.abs(energy) if field == "work" else np.abs(a)
                rel = float(np.max(np.abs(b - a) / np.maximum(scale, np.finfo(a.dtype).tiny)))
                row["max_rel_diff"] = max(row["max_rel_diff"], rel)
                agree &= rel <= SORTED_RTOL
            else:
                agree &= bool(np.array_equal(a, b))
        if not agree:
            raise SystemExit(f"bench_throughput: the path kernels differ at population {pop} "
                             f"(largest relative difference {row['max_rel_diff']:.1e})")
        row["auto/gather"] = row["auto"]["traj_per_s"] / row["gather"]["traj_per_s"]
        # what a search of the energy asks for: the energy alone among the integrals (path_summary's totals)
        fn = make_population_evaluator(robot, None, samples=args.samples, evaluator="path", tables=tables,
                                       kernel="auto", totals=("energy",))
        some = jax.block_until_ready(fn(m, tf))
        if not all(np.array_equal(np.asarray(getattr(some, f)), np.asarray(getattr(outs["auto"], f)))
                   for f in some._fields if getattr(some, f) is not None):
            raise SystemExit(f"bench_throughput: the energy-alone summaries differ at population {pop}")
        first, steady, reps = timed(lambda: jax.block_until_ready(fn(m, tf)), args.min_time, args.max_reps)
        row["auto_energy"] = entry(pop, pop, steady, first, reps, args.samples, extrapolated=False)
        log(f"  path kernels P={pop:>7}: gather {row['gather']['traj_per_s']:10.1f} traj/s, auto (sorted) "
            f"{row['auto']['traj_per_s']:10.1f} traj/s, x{row['auto/gather']:.2f}, agree to "
            f"{row['max_rel_diff']:.1e}; auto with "
            f"the energy alone {row['auto_energy']['traj_per_s']:10.1f} traj/s (the same bits)")
        rows.append(row)
    return {"route": ROUTE, "devices": len(jax.local_devices()), "sorted_min": path_tables.SORTED_MIN,
            "rows": rows}


def trajectory_states(robot, route, m, tf, n):
    """q, qd, qdd [P, N, 6] of the trajectories (index_m [P], tf [P]) at N samples: the evaluators' states."""
    def one(a, b):
        _, s, sd, sdd = time_samples(route.length, a, b, n, "octic")
        p = route.sample(s)
        return p.q, p.dq * sd[:, None], p.dq * sdd[:, None] + p.ddq * (sd**2)[:, None]

    return jax.jit(jax.vmap(one))(m, tf)


rnea_states = jax.jit(jax.vmap(rnea, in_axes=(None, 0, 0, 0)))  # (robot, q [B, 6], qd, qdd) -> tau [B, 6]


# The sorted kernel's anchored step against the gather kernel (path_tables._window_pass: the cubic of a
# block's lowest interval continued over the next; measured at most 1.6e-13 on route 2, 4,097-node tables)
SORTED_RTOL = 1e-12
MJX_AGREEMENT_REL = 1e-9  # torques of the same rigid-body model: both float64, differences are rounding


def mjx_section(args, log) -> dict:
    """MuJoCo MJX's vmapped mjx.inverse beside trajax's vmapped RNEA on the same states (float64)."""
    if args.no_mjx:
        return {"available": False, "skipped": "--no-mjx"}
    t0 = time.perf_counter()
    try:
        import _mjx_peer as mj  # imports mujoco and mujoco.mjx
    except ImportError as exc:  # the bench extra is not installed
        log(f"  mjx: skipped, MuJoCo MJX is not importable ({exc}); pip install .[bench]")
        return {"available": False, "skipped": f"not importable: {exc}"}
    robot = builtin_robot("thesis")
    route = closed_form_path(robot, thesis_route(ROUTE))
    model = mj.mujoco_model(robot)
    import_s = time.perf_counter() - t0
    out = {"available": True, "import_s": import_s, "versions": mj.versions(), "model_check": mj.model_check(model, robot),
           "route": ROUTE, "samples": args.samples, "chunk": args.mjx_chunk}
    t0 = time.perf_counter()
    mjx_fn = mj.batched_inverse(model)
    out["put_model_s"] = time.perf_counter() - t0
    # agreement first, on the largest population's states
    m_np, tf_np = population(max(args.mjx_populations))
    q, qd, qdd = (x.reshape(-1, N_JOINTS) for x in trajectory_states(robot, route, jnp.asarray(m_np),
                                                                     jnp.asarray(tf_np), args.samples))
    k = min(len(q), args.mjx_chunk)
    t0 = time.perf_counter()
    got = np.asarray(mjx_fn(q[:k], qd[:k], qdd[:k]))
    t1 = time.perf_counter()
    want = np.asarray(rnea_states(robot, q[:k], qd[:k], qdd[:k]))
    out["first_call_s"] = {"mjx": t1 - t0, "trajax_rnea": time.perf_counter() - t1, "states": k}
    c_idx = np.linspace(0, k - 1, min(k, 200)).astype(int)
    c_got = mj.cpu_inverse(model, *(np.asarray(x[:k])[c_idx] for x in (q, qd, qdd)))
    scale = float(np.max(np.abs(want)))
    out["agreement"] = {"states": k, "max_abs_diff_Nm": float(np.max(np.abs(got - want))),
                        "max_rel_diff": float(np.max(np.abs(got - want)) / scale), "max_abs_torque_Nm": scale,
                        "mujoco_c_states": len(c_idx),
                        "mujoco_c_max_abs_diff_Nm": float(np.max(np.abs(c_got - want[c_idx]))),
                        "tolerance_rel": MJX_AGREEMENT_REL}
    out["agreement"]["agree"] = bool(out["agreement"]["max_rel_diff"] <= MJX_AGREEMENT_REL)
    if not out["agreement"]["agree"]:
        log(f"  mjx WARNING: torques differ from trajax's by {out['agreement']['max_rel_diff']:.1e} of max |tau| "
            f"(> {MJX_AGREEMENT_REL:g}): the timings below are not of the same dynamics")
    log(f"  mjx torques vs trajax rnea on {k} states: max |diff| {out['agreement']['max_abs_diff_Nm']:.2e} N m "
        f"(max |tau| {scale:.1f} N m); MuJoCo C: {out['agreement']['mujoco_c_max_abs_diff_Nm']:.2e} N m")
    timings = []
    for pop in args.mjx_populations:
        m_np, tf_np = population(pop)
        states = [x.reshape(-1, N_JOINTS) for x in trajectory_states(robot, route, jnp.asarray(m_np),
                                                                     jnp.asarray(tf_np), args.samples)]
        total = len(states[0])
        sub = min(total, args.mjx_chunk)
        n_sub = math.ceil(total / sub)
        chunks = [tuple(jnp.asarray(np.resize(np.asarray(x), (n_sub * sub, N_JOINTS)))[j * sub:(j + 1) * sub]
                        for x in states) for j in range(n_sub)]
        row = {"population": pop, "states": n_sub * sub, "sub_batches": n_sub}
        for name, fn in (("mjx", lambda c: mjx_fn(*c)), ("trajax_rnea", lambda c: rnea_states(robot, *c))):
            first, steady, reps = timed(lambda: [jax.block_until_ready(fn(c)) for c in chunks],
                                        args.min_time, args.max_reps)
            row[name] = {"states_per_s": n_sub * sub / steady, "traj_per_s": n_sub * sub / steady / args.samples,
                         "wall_s": steady, "compile_s": max(0.0, first - steady), "reps": reps}
        row["trajax_rnea/mjx"] = row["trajax_rnea"]["states_per_s"] / row["mjx"]["states_per_s"]
        timings.append(row)
        log(f"  mjx P={pop:>4} ({row['states']} states): mjx.inverse {row['mjx']['states_per_s']:11.0f} states/s, "
            f"trajax rnea {row['trajax_rnea']['states_per_s']:11.0f} states/s, ratio {row['trajax_rnea/mjx']:.1f}")
    out["timings"] = timings
    return out


def breakdown(args, log) -> dict:
    """ms per trajectory of trajax's stages at P = min(100, largest population), float64."""
    robot = builtin_robot("thesis")
    route = closed_form_path(robot, thesis_route(ROUTE))
    n = args.samples
    pop = min(100, max(args.populations))
    m_np, tf_np = population(pop)
    m, tf = jnp.asarray(m_np), jnp.asarray(tf_np)
    def path_samples(a, b):
        _, s, sd, sdd = time_samples(route.length, a, b, n, "octic")
        return route.sample(s), sd, sdd

    paths = jax.jit(jax.vmap(path_samples))
    p, sd, sdd = paths(m, tf)
    qd = p.dq * sd[..., None]
    qdd = p.dq * sdd[..., None] + p.ddq * (sd**2)[..., None]
    torques = jax.jit(jax.vmap(jax.vmap(lambda a, b, c: rnea(robot, a, b, c))))
    stages = {
        "ik_and_derivatives (path_samples)": lambda: jax.block_until_ready(paths(m, tf)),
        "rnea": lambda: jax.block_until_ready(torques(p.q, qd, qdd)),
        "whole batch_summary": lambda: jax.block_until_ready(batch_summary(robot, route, m, tf, samples=n)),
    }
    res = {}
    for name, fn in stages.items():
        _, steady, _ = timed(fn, args.min_time, args.max_reps)
        res[name] = 1e3 * steady / pop
        log(f"  breakdown {name:<36} {res[name]:8.3f} ms/traj")
    res["population"] = pop
    return res


def mjx_note(mjx_res) -> str:
    """Why the MJX section is absent, where it is."""
    if mjx_res.get("available"):
        return ""
    import importlib.util

    installed = importlib.util.find_spec("mujoco") is not None
    return (f"The MuJoCo MJX peer is off ({mjx_res['skipped']})"
            + ("." if installed else "; mujoco is not installed on this machine."))


def record_tables(record, args, results, ratios, kernels, roof, mjx_res, tables, bd) -> None:
    """The record's tables: the ratios first (the claims), then the rates they come from, then each section."""
    pops = args.populations
    for prec, res in results.items():
        peer_res = results.get("float64", {}).get("peer") or []
        has_peer = bool(peer_res)
        record.table(f"Ratios of throughput, {prec}: each method against serial and against the Pinocchio peer",
                     ["population", "path / serial", "sharded / serial", "vmap / serial",
                      *(["path / peer", "serial / peer"] if has_peer else [])],
                     [[pop, *(f"{ratios[prec][str(pop)][k]:.2f}×" for k in ("path/serial", "sharded/serial",
                                                                               "vmap/serial")),
                       *((f"{ratios[prec][str(pop)]['path/peer']:.1f}×", f"{ratios[prec][str(pop)]['serial/peer']:.2f}×")
                         if has_peer else ())] for pop in pops],
                     "Ratios of the trajectories/s below, measured in the same run.")
        cell = lambda e: f"{e['traj_per_s']:,.0f}{'*' if e['extrapolated'] else ''}"
        record.table(f"Trajectories/s, {prec}",
                     ["population", "serial (jit per trajectory)", "vmap (direct, one device)",
                      f"sharded (direct, host devices: {args.host_devices})", "path evaluator (sharded, default kernel)",
                      *(["NumPy + Pinocchio peer"] if has_peer else [])],
                     [[pop, cell(res["serial"][i]), cell(res["vmap"][i]), cell(res["sharded"][i]), cell(res["path"][i]),
                       *([cell(peer_res[i])] if has_peer else [])] for i, pop in enumerate(pops)],
                     f"Route {ROUTE}, N = {args.samples} samples per trajectory, random (index_m, tf) populations; "
                     f"best of at most {args.max_reps} repetitions; * extrapolated from the first {args.serial_max} "
                     f"(serial) or {args.peer_max} (peer) trajectories, timed. Path tables built once in {res['path_tables_build_s']:.1f} s (not counted). "
                     + mjx_note(mjx_res))
    if kernels:
        record.table("Path-evaluator kernels on random populations: sorted (the default) against gather",
                     ["population", "sorted / gather", "gather (trajectories/s)", "sorted (trajectories/s)",
                      "sorted, the energy alone (trajectories/s)", "largest relative difference"],
                     [[r["population"], f"{r['auto/gather']:.2f}×", r["gather"]["traj_per_s"], r["auto"]["traj_per_s"],
                       r["auto_energy"]["traj_per_s"], f"{r['max_rel_diff']:.1e}"] for r in kernels["rows"]],
                     f"Route {kernels['route']}, {kernels['devices']} devices; the sorted kernel is the default from "
                     f"{kernels['sorted_min']:,} trajectories.")
    if roof:
        nodes = str(roof["bandwidth_table_nodes"])
        bw = roof["gather"]["tables"][nodes]
        rows = [[e["population"], "gather", e["traj_per_s"], e["fma_per_s"] / 1e9,
                 f"{100 * e['fraction_of_fma_peak']:.1f} %", e["read_bytes_per_s"] / 1e9,
                 f"{100 * e['fraction_of_random_read']:.1f} %"] for e in roof["path_float64"]]
        rows += [[e["population"], "sorted", e["traj_per_s"], None, f"{100 * e['fraction_of_fma_peak']:.1f} %", None,
                  None] for e in roof["path_sorted_float64"]]
        record.table("The path evaluator against this machine's measured ceilings (float64)",
                     ["population", "kernel", "trajectories/s", "G FMA/s", "of the FMA peak", "GB/s of table rows",
                      "of the random gather rate"], rows,
                     f"{roof['path_fma_per_sample']} FMA and {roof['path_bytes_per_sample']} bytes per sample. "
                     f"Measured FMA peak {roof['fma']['fma_per_s'] / 1e9:.1f} G FMA/s ({roof['fma']['devices']} "
                     f"devices, XLA's {roof['fma']['best_shape']['emitter']} emitters); gather of table rows from "
                     f"the {nodes}-node table {bw['random']['bytes_per_s'] / 1e9:.1f} GB/s random, "
                     f"{bw['sequential']['bytes_per_s'] / 1e9:.1f} GB/s sequential (best of the measurements before "
                     "and after the throughput runs).")
    if mjx_res.get("timings"):
        record.table(f"MuJoCo MJX {mjx_res['versions'].get('mujoco_mjx', '?')} against trajax's RNEA, states/s",
                     ["trajectories", "states", "trajax / MJX", "MJX", "trajax RNEA"],
                     [[r["population"], r["states"], f"{r['trajax_rnea/mjx']:.1f}×", r["mjx"]["states_per_s"],
                       r["trajax_rnea"]["states_per_s"]] for r in mjx_res["timings"]],
                     f"Torques agree to {mjx_res['agreement']['max_abs_diff_Nm']:.1e} N m.")
    if tables:
        record.table(f"Table builds (build_tables, G = {tables['grid']:,} nodes), first call in a fresh process",
                     ["path", "path set-up (s)", "first call (s)", "of it the compile (s)", "run (s)"],
                     [[name, e["path_setup_s"], e["first_call_s"], e["compile_s"], e["run_s"]]
                      for name, e in tables.items() if isinstance(e, dict) and "skipped" not in e and "run_s" in e],
                     "thesis route 1 by the closed-form IK; the UR5 line through the numerical IK (its set-up: the "
                     "start solve and the continuation check).")
    if bd:
        record.table(f"Stages of the direct evaluator, ms per trajectory (population {bd['population']}, float64)",
                     ["stage", "ms per trajectory"],
                     [[k, v] for k, v in bd.items() if k != "population"], "One device.")


def main(args) -> int:
    record = Record("bench_throughput", peers=("pinocchio", "mujoco", "mujoco_mjx"))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = lambda s: print(s, flush=True)
    t_start = time.perf_counter()
    info = machine()
    log(f"bench_throughput: route {ROUTE}, N = {args.samples}, populations {args.populations}, "
        f"{info['device']}, {info['cpu']} ({info['cores']} cores), load {info['load_average'][0]:.1f}"
        + ("" if CACHE is None else f"; compilation cache {CACHE} (first-call times may be cache loads)"))
    # first: the table builds' compile times are only honest in a process that has compiled nothing yet
    tables = None if args.no_tables else tables_section(args, log)
    # the ceilings before and after the throughput runs (once with --quick); the best of them is used
    ceilings = [] if args.no_roofline or args.quick else [measure_ceilings(args)]
    results = {p: bench_precision(args, p, log) for p in args.precisions}
    kernels = None if args.no_kernels else kernels_section(args, log)
    mjx_res = mjx_section(args, log)
    if not args.no_roofline:
        ceilings.append(measure_ceilings(args))
    roof = roofline_section(args, results, ceilings, log, kernels) if ceilings else None
    ratios = {}
    for prec, res in results.items():
        peer_res = results.get("float64", {}).get("peer") or []
        r = {}
        for i, pop in enumerate(args.populations):
            s = res["serial"][i]["traj_per_s"]
            row = {"vmap/serial": res["vmap"][i]["traj_per_s"] / s,
                   "sharded/serial": res["sharded"][i]["traj_per_s"] / s,
                   "path/serial": res["path"][i]["traj_per_s"] / s}
            if peer_res:
                pr = peer_res[i]["traj_per_s"]
                row.update({"serial/peer": s / pr, "vmap/peer": res["vmap"][i]["traj_per_s"] / pr,
                            "sharded/peer": res["sharded"][i]["traj_per_s"] / pr,
                            "path/peer": res["path"][i]["traj_per_s"] / pr})
            r[str(pop)] = row
        ratios[prec] = r
    bd = None if args.no_breakdown else breakdown(args, log)
    info["load_average_end"] = list(os.getloadavg())

    # table
    log("")
    log("trajectories/s (* = extrapolated from a timed subset) and ratios")
    log(f"{'prec':<8}{'P':>6} {'serial':>10} {'vmap':>10} {'sharded':>10} {'path':>10} {'peer':>10}  {'vmap/ser':>8} "
        f"{'shrd/ser':>8} {'path/ser':>8} {'vmap/peer':>9} {'path/peer':>9}")
    for prec, res in results.items():
        peer_res = results.get("float64", {}).get("peer") or []
        for i, pop in enumerate(args.populations):
            cell = lambda e: f"{e['traj_per_s']:9.1f}{'*' if e['extrapolated'] else ' '}"
            pr = cell(peer_res[i]) if peer_res else f"{'-':>10}"
            rr = ratios[prec][str(pop)]
            log(f"{prec:<8}{pop:>6} {cell(res['serial'][i])} {cell(res['vmap'][i])} {cell(res['sharded'][i])} "
                f"{cell(res['path'][i])} {pr}"
                f"  {rr['vmap/serial']:8.2f} {rr['sharded/serial']:8.2f} {rr['path/serial']:8.2f} "
                f"{rr.get('vmap/peer', float('nan')):9.2f} {rr.get('path/peer', float('nan')):9.2f}")

    if roof:
        log("")
        log(f"path evaluator (float64, G = {roof['path_grid']}) against this machine: "
            f"{roof['path_fma_per_sample']} FMA and {roof['path_bytes_per_sample']} B per sample; FMA peak "
            f"{roof['fma']['fma_per_s'] / 1e9:.1f} G/s, gather G={roof['bandwidth_table_nodes']} random "
            f"{roof['gather']['tables'][str(roof['bandwidth_table_nodes'])]['random']['bytes_per_s'] / 1e9:.2f} GB/s, "
            f"sequential {roof['gather']['tables'][str(roof['bandwidth_table_nodes'])]['sequential']['bytes_per_s'] / 1e9:.2f} GB/s")
        log(f"{'P':>6} {'traj/s':>10} {'G FMA/s':>8} {'of peak':>8} {'GB/s':>7} {'of rand':>8} {'of seq':>8}")
        for e in roof["path_float64"]:
            log(f"{e['population']:>6} {e['traj_per_s']:10.1f} {e['fma_per_s'] / 1e9:8.2f} "
                f"{100 * e['fraction_of_fma_peak']:7.2f}% {e['read_bytes_per_s'] / 1e9:7.2f} "
                f"{100 * e['fraction_of_random_read']:7.2f}% {100 * e['fraction_of_sequential_read']:7.2f}%")
        for e in roof["path_sorted_float64"]:
            log(f"{e['population']:>6} {e['traj_per_s']:10.1f} {'':>8} {100 * e['fraction_of_fma_peak']:7.2f}%  "
                "(the population evaluator's default kernel, sorted)")
    if mjx_res.get("timings"):
        log("")
        log(f"MuJoCo MJX {mjx_res['versions'].get('mujoco_mjx', '?')} vs trajax rnea (float64, states/s)")
        for row in mjx_res["timings"]:
            log(f"{row['population']:>6} {row['states']:>8} states {row['mjx']['states_per_s']:12.0f} "
                f"{row['trajax_rnea']['states_per_s']:12.0f}  trajax/mjx {row['trajax_rnea/mjx']:7.1f}")

    at100 = ratios.get("float64", {}).get("100")
    targets = None
    if at100:
        targets = {"vmap_over_serial_at_100": at100["vmap/serial"], "target_vmap_over_serial": 20.0,
                   "path_over_serial_at_100": at100["path/serial"],
                   "batched_over_peer_at_100": max(at100.get("vmap/peer", 0), at100.get("sharded/peer", 0),
                                                   at100.get("path/peer", 0)),
                   "target_batched_over_peer": 1.0, "aim_batched_over_peer": 3.0}
        targets["met"] = bool(targets["vmap_over_serial_at_100"] >= 20 and targets["batched_over_peer_at_100"] >= 1)
    doc = {"benchmark": "bench_throughput", "route": ROUTE, "samples": args.samples,
           "populations": args.populations, "quick": args.quick, "machine": info,
           "compilation_cache": None if CACHE is None else str(CACHE),
           "settings": {"serial_max": args.serial_max, "peer_max": args.peer_max, "host_devices": args.host_devices,
                        "local_devices": len(jax.local_devices()), "min_time_s": args.min_time,
                        "max_reps": args.max_reps, "statistic": "best of reps"},
           "results": results, "ratios": ratios, "breakdown_ms_per_traj": bd, "targets": targets,
           "roofline": roof, "mjx": mjx_res, "table_build": tables, "path_kernels": kernels,
           "wall_s": time.perf_counter() - t_start}
    write_json(out_dir / "bench_throughput.json", json.loads(json.dumps(doc, default=float)))
    series = {}
    for prec, res in results.items():
        short = "f64" if prec == "float64" else "f32"
        for name in ("serial", "vmap", "sharded", "path"):
            series[f"{name} {short}"] = [e["traj_per_s"] for e in res[name]]
    if results.get("float64", {}).get("peer"):
        series["pinocchio f64"] = [e["traj_per_s"] for e in results["float64"]["peer"]]
    plot_speedup(out_dir / "bench_throughput.png", args.populations, series, ylabel="trajectories / s")
    log(f"\nwrote {out_dir / 'bench_throughput.json'} and {out_dir / 'bench_throughput.png'} "
        f"in {time.perf_counter() - t_start:.0f} s")
    record_tables(record, args, results, ratios, kernels, roof, mjx_res, tables, bd)
    record.finish(args.record)
    return 0


if __name__ == "__main__":
    sys.exit(main(ARGS))
