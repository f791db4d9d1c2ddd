"""Warm starts: where a run of ``python -m trajax.run`` spends its time before the search starts, on its first
run (a fresh cache folder) and its second (the same folder), for each config (the aim: a second run spends
at most 3 s before its search starts).

    python experiments/bench_warm_start.py [CONFIG.toml ...] [--repeats 3] [--jax-only] [--json FILE] [--record]

Default configs: experiments/route1_energy.toml and experiments/route1_time.toml, run with --no-animation.
Each run is a fresh process (this script with ``--child``, which runs the command line in-process with
timers around it) with ``TRAJAX_CACHE_DIR`` set to a fresh temporary folder for the first run and the same
folder for the second. ``--repeats`` repeats the pair (each with its own fresh folder) and the table shows
the medians. ``--jax-only`` adds the same pair with trajax's executable cache (``trajax.aot``) turned off,
JAX's persistent compilation cache alone: what the executable cache saves.

Phases (seconds, from the process's start):
  start        interpreter start, until this script's first line runs
  imports      jax, trajax and the command line's modules
  config       reading and checking the config (robot, route)
  setup        from the config to the search's start: the joint path, the position limits, the path tables,
               the search program ready (``search_clock()`` in trajax.app.modes.common marks the start)
  = before search   the target
  search       the mode's own ``search_s``
  after search answer evaluation, plots (``plots`` of it), result files
  exit         from the end of the run to the process's exit (the child ends as the command line does,
               ``trajax.run.leave``)
and, inside "before search": Python tracing, lowering to MLIR, XLA compiles or JAX-cache loads (JAX's
monitoring events), and the executable cache's loads and compiles (``trajax.aot``; its compiles include their
own tracing, lowering and XLA compile). A mode that does not mark its search's start (``search_clock``)
counts its whole run as setup (search and after search: "—").

The results of the first and second runs are compared byte for byte (trajectory.csv; result.json without
its timings). ``--record`` writes the record docs/benchmarks/bench_warm_start.json (experiments/_record.py),
the performance page's source. Timings are of this machine and its load at the time: not asserted anywhere.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

T0 = time.perf_counter()
T0_WALL = time.time()

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _record import Record, add_record_flag  # noqa: E402
ROOT = HERE.parent
DEFAULT_CONFIGS = [HERE / "route1_energy.toml", HERE / "route1_time.toml"]
TIMING_KEYS = ("wall_s", "search_s", "compile_s", "trajectories_per_s")  # result.json keys that are timings
EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace",
          "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
          "/jax/core/compile/backend_compile_duration": "xla"}
PHASES = ["start", "imports", "config", "setup", "before search", "  tracing", "  lowering",
          "  XLA compile / JAX-cache load", "  executable-cache loads", "  executable-cache compiles",
          "search", "after search", "  plots", "exit", "whole process"]


# ----------------------------------------------------------------------------------------------------------
# The child: one run of the command line, timed
# ----------------------------------------------------------------------------------------------------------

def child(config: str, out: str, jax_only: bool) -> None:
    import jax.monitoring

    events: list = []  # (end perf_counter, kind, seconds)
    jax.monitoring.register_event_duration_secs_listener(
        lambda name, secs, **kw: events.append((time.perf_counter(), EVENTS[name], secs)) if name in EVENTS else None)

    import trajax.app.cli as cli
    import trajax.app.config
    import trajax.app.modes
    import trajax.app.modes.evaluate  # noqa: F401  (the modes' imports count as imports, not as setup)
    import trajax.app.modes.exhaustive  # noqa: F401
    import trajax.app.modes.optimise  # noqa: F401
    import trajax.app.modes.sweep  # noqa: F401
    from trajax import aot
    from trajax.app import plots
    from trajax.app.modes import common

    t_imports = time.perf_counter()
    marks: dict = {}
    aot_events: list = []  # (end, "loaded" | "compiled", seconds)

    def timed(name, fn):
        def wrapper(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                marks.setdefault(name, []).append((t, time.perf_counter()))
        return wrapper

    trajax.app.config.load_config = timed("config", trajax.app.config.load_config)
    for name in dir(plots):
        if name.startswith(("plot_", "animate_")):
            setattr(plots, name, timed("plots", getattr(plots, name)))

    obtain = aot.PersistentJit._obtain

    def obtain_timed(self, *a, **k):
        before = dict(aot.stats)
        t = time.perf_counter()
        res = obtain(self, *a, **k)
        kind = "compiled" if aot.stats["compiled"] > before.get("compiled", 0) else "loaded"
        aot_events.append((time.perf_counter(), kind, time.perf_counter() - t))
        return res

    aot.PersistentJit._obtain = obtain_timed
    if jax_only:  # JAX's persistent cache alone: the command line turns the executable cache on, undo it
        import trajax.app.cache as app_cache

        enable = app_cache.enable_compilation_cache

        def jax_cache_only(*a, **k):
            folder = enable(*a, **k)
            aot.set_cache_dir(None)
            return folder

        cli.enable_compilation_cache = jax_cache_only

    rc = cli.main([config, "--no-animation", "--out", out])
    t_end = time.perf_counter()
    if rc != 0:  # the command line has said why on stderr: pass its status on, no timings to write
        sys.exit(rc)
    doc = json.loads((Path(out) / "result.json").read_text())
    config_end = marks["config"][0][1]
    started = common.search_started()
    marked = started is not None
    if not marked:  # a mode without search_clock(): the whole run counts as its setup
        started = t_end
    search_s = float(doc.get("search_s", 0.0))

    def inside(kinds, source, lo=T0, hi=started):
        return sum(s for t, k, s in source if k in kinds and lo <= t <= hi)

    report = {
        "rc": rc, "t0_wall": T0_WALL, "imports": t_imports - T0, "config": config_end - t_imports,
        "setup": started - config_end, "before_search_from_t0": started - T0,
        "tracing": inside({"trace"}, events), "lowering": inside({"lower"}, events),
        "xla": inside({"xla"}, events), "aot_load": inside({"loaded"}, aot_events),
        "aot_compile": inside({"compiled"}, aot_events), "search": search_s if marked else float("nan"),
        "after_search": t_end - (started + search_s) if marked else float("nan"),
        "plots": sum(b - a for a, b in marks.get("plots", [])),
        "run_end_wall": T0_WALL + (t_end - T0), "aot_stats": dict(aot.stats),
    }
    print("BENCH " + json.dumps(report), flush=True)


# ----------------------------------------------------------------------------------------------------------
# The parent: first and second runs in fresh processes
# ----------------------------------------------------------------------------------------------------------

def run_child(config: Path, out: Path, cache: Path, jax_only: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("TRAJAX_NO_CACHE", "JAX_COMPILATION_CACHE_DIR")}
    env.update(TRAJAX_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(config), "--out", str(out)]
    if jax_only:
        cmd.append("--jax-only")
    spawn = time.time()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
    done = time.time()
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("BENCH ")]
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"bench_warm_start: the run of {config.name} failed:\n{proc.stderr[-3000:]}")
    r = json.loads(lines[-1][len("BENCH "):])
    r["start"] = r["t0_wall"] - spawn
    r["before_search"] = r["start"] + r["before_search_from_t0"]
    r["exit"] = done - r["run_end_wall"]
    r["whole"] = done - spawn
    return r


def answer_files(out: Path) -> tuple[bytes, str]:
    doc = json.loads((out / "result.json").read_text())
    for k in TIMING_KEYS:
        doc.pop(k, None)
    if isinstance(doc.get("polish"), dict):
        doc["polish"].pop("wall_s", None)
    return (out / "trajectory.csv").read_bytes(), json.dumps(doc, sort_keys=True)


ROW_KEYS = {"start": "start", "imports": "imports", "config": "config", "setup": "setup",
            "before search": "before_search", "  tracing": "tracing", "  lowering": "lowering",
            "  XLA compile / JAX-cache load": "xla", "  executable-cache loads": "aot_load",
            "  executable-cache compiles": "aot_compile", "search": "search", "after search": "after_search",
            "  plots": "plots", "exit": "exit", "whole process": "whole"}


def main(argv=None) -> int:
    from trajax.app.cli import help_description
    p = argparse.ArgumentParser(description=help_description(__doc__))
    p.add_argument("configs", nargs="*", type=Path, default=DEFAULT_CONFIGS)
    p.add_argument("--repeats", type=int, default=3, help="first/second pairs per config (medians shown)")
    p.add_argument("--jax-only", action="store_true", help="also the pair with JAX's persistent cache alone")
    p.add_argument("--json", type=Path, help="write every run's numbers here")
    add_record_flag(p)
    p.add_argument("--child", help=argparse.SUPPRESS)
    p.add_argument("--out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        child(args.child, args.out, args.jax_only)
        from trajax.run import leave

        leave(0)  # as ``python -m trajax.run`` ends (its "exit" phase is the command line's)
    record = Record("bench_warm_start")

    variants = [False, True] if args.jax_only else [False]
    load_before = os.getloadavg()
    runs: dict = {}  # (config name, variant, "first" | "second") -> [report, ...]
    identical = True
    work = Path(tempfile.mkdtemp(prefix="trajax-bench-warm-"))
    try:
        for rep in range(args.repeats):
            for config in args.configs:
                for jax_only in variants:
                    cache = work / f"cache-{config.stem}-{int(jax_only)}-{rep}"
                    outs = []
                    for which in ("first", "second"):
                        out = work / f"out-{config.stem}-{int(jax_only)}-{rep}-{which}"
                        r = run_child(config, out, cache, jax_only)
                        runs.setdefault((config.stem, jax_only, which), []).append(r)
                        outs.append(answer_files(out))
                        print(f"  {config.stem:<16} {'jax cache only' if jax_only else 'default':<14} {which:<6} "
                              f"repeat {rep + 1}: before search {r['before_search']:6.2f} s, "
                              f"whole process {r['whole']:6.2f} s", file=sys.stderr, flush=True)
                    identical &= outs[0] == outs[1]
                    shutil.rmtree(cache, ignore_errors=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    load_after = os.getloadavg()

    columns = list(runs)
    heads = [f"{c} {'(JAX cache only) ' if j else ''}{w}" for c, j, w in columns]
    med = {c: {key: statistics.median(r[key] for r in runs[c]) for key in ROW_KEYS.values()} for c in columns}
    pairs = [(c, j) for c, j, w in columns if w == "first"]
    record.table("First run against second run, per config",
                 ["config", "before search: first / second", "whole process: first / second",
                  "before search, second (s)", "whole process, second (s)"],
                 [[f"{c}{' (JAX cache only)' if j else ''}",
                   f"{med[(c, j, 'first')]['before_search'] / med[(c, j, 'second')]['before_search']:.1f}×",
                   f"{med[(c, j, 'first')]['whole'] / med[(c, j, 'second')]['whole']:.1f}×",
                   med[(c, j, "second")]["before_search"], med[(c, j, "second")]["whole"]] for c, j in pairs],
                 "first: a fresh cache folder; second: the same folder again.")
    nan_dash = lambda v: "—" if v != v else f"{v:.2f}"
    record.table("Where the time goes, seconds (medians)",
                 ["phase", *heads],
                 [[f"**{row}**" if row == "before search" else row.replace("  ", "· "),
                   *(nan_dash(med[c][ROW_KEYS[row]]) for c in columns)] for row in PHASES],
                 f"Medians of {args.repeats} run(s) each; every run a fresh process of the command line with "
                 "--no-animation (its own host devices, one per core). The "
                 "executable cache's compiles include their own tracing, lowering and XLA compile. First and "
                 "second runs' answers (trajectory.csv, result.json without timings) byte for byte: "
                 + ("identical." if identical else "DIFFERENT."))
    record.finish(args.record)
    if args.json:
        args.json.write_text(json.dumps({"load_before": load_before, "load_after": load_after,
                                         "runs": {" ".join(map(str, k)): v for k, v in runs.items()}}, indent=1))
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
