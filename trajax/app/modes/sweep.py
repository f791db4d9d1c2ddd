"""``kind = "sweep"``: energy, torque and speed ratios and feasibility over an (index_m, tf) grid.

Config::

    [sweep]
    index_m = { start = 1.458333333333333, stop = 2.1875, num = 200 }   # or step = 1e-3 instead of num
    tf = { start = 0.3, stop = 1.5, num = 60 }                         # s
    chunk = 65536          # optional: trajectories per compiled call (capped by memory and the grid, see below)
    part_timeout_s = 3600  # optional, --distributed: how long process 0 waits for the other parts

Files in ``out`` (no trajectory.csv, torques_speeds.png or animation.gif: a sweep has no single answer):
``sweep.npz`` (index_m [M], tf [T], energy_J, torque_ratio, torque_joint, speed_ratio,
speed_joint, feasible, ok [M, T], config, hash), ``energy_surface.png``, ``energy_curves.png``,
``ratio_map.png`` (r = max(torque, speed ratio)), ``result.json``. ``--resume`` on a finished sweep (its
``sweep.npz`` has this sweep's hash) reuses ``sweep.npz``; a rerun without ``--resume`` says how many saved
chunks it discards. While it runs, completed chunks are kept in ``out/.sweep_chunks/`` (with a
manifest holding the sweep's hash) so that ``--resume`` continues an interrupted sweep; they are removed once
``sweep.npz`` is written (atomically). The effective chunk is ``min(chunk, 2 GB / (samples * 1536 B),
grid points per process)`` for the direct evaluator (``trajax.app.sweep_store.effective_chunk``).

``--distributed``: see ``trajax.app.distributed`` (``python -m trajax.run CONFIG --distributed ...``).
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from pathlib import Path

import numpy as np

from trajax.app import plots
from trajax.app.config import RunConfig
from trajax.app.distributed import part_path, process_layout, wait_for_parts
from trajax.app.modes.common import (Timing, base_result, dtype_of, model_and_path, note, print_table,
                                     search_clock)
from trajax.app.outputs import OutputDir, device_description, write_npz
from trajax.app.progress import Progress, stage
from trajax.app.sweep_store import ChunkStore, effective_chunk, grid_hash, read_finished
from trajax.evaluators.population import make_population_evaluator, resolve_evaluator
from trajax.sweep import (RESULT_FIELDS, SWEEP_TOTALS, SweepResult, best_feasible, empty_result, process_range,
                          run_sweep)

PLOTS = ("energy_map.png", "energy_curves.png", "ratio_map.png", "energy_surface.png")


@dataclasses.dataclass(frozen=True)
class SweepRun:
    """A finished sweep (process 0, or the only process)."""

    cfg: RunConfig
    evaluator: str
    chunk: int  # effective trajectories per compiled call
    n_feasible: int
    n_not_ok: int
    best: dict | None
    computed: int  # points evaluated by this run (the rest came from saved chunks or a finished sweep.npz)
    reused: str | None  # "chunks", "sweep.npz" or None
    first_chunk_s: float | None
    processes: int
    timing: Timing
    writes_result = True

    def to_json(self) -> dict:
        spec = self.cfg.objective
        axis = lambda v: {"start": float(v[0]), "stop": float(v[-1]), "n": int(v.size)}
        n = spec.n_points
        s = self.timing.search_s
        return {**base_result(self.cfg), "objective": "sweep", "evaluator": self.evaluator,
                "grid": {"index_m": axis(spec.grid.index_m), "tf": axis(spec.grid.tf)}, "n_points": n,
                "chunk": {"config": spec.chunk, "effective": self.chunk, "chunks": -(-n // self.chunk)},
                "n_feasible": self.n_feasible, "n_not_ok": self.n_not_ok, "best_feasible": self.best,
                "first_chunk_s": self.first_chunk_s, "computed": self.computed,
                "loaded_from_chunks": n - self.computed if self.reused != "sweep.npz" else 0,
                "reused_sweep_npz": self.reused == "sweep.npz",
                "throughput_traj_per_s": self.computed / s if s > 0 else 0.0, "processes": self.processes,
                **self.timing.to_json()}


@dataclasses.dataclass(frozen=True)
class SweepPart:
    """A distributed sweep's worker (process id > 0): it hands its part to process 0 and writes no result."""

    process_id: int
    lo: int
    hi: int
    computed: int
    writes_result = False


def _finished(out: Path, digest: str):
    """The arrays of ``out/sweep.npz`` when it is this very sweep's (same hash) and whole, else None."""
    return read_finished(out / "sweep.npz", digest)


def run(cfg: RunConfig, files: OutputDir, opts) -> SweepRun | SweepPart:
    spec, traj = cfg.objective, cfg.trajectory
    evaluator = resolve_evaluator(traj.evaluator, "sweep")
    if opts.distributed:
        n_proc, pid = process_layout()
    else:
        n_proc, pid = 1, 0
    robot, jpath = model_and_path(cfg)  # UnreachableError (exit 2) before any file
    dtype = dtype_of(cfg)
    n_points = spec.n_points
    chunk = effective_chunk(spec.chunk, n_points, traj.samples, evaluator, np.dtype(dtype).itemsize, n_proc)
    digest = grid_hash(cfg, spec, chunk, evaluator)
    ranges = {p: process_range(n_points, chunk, n_proc, p) for p in range(n_proc)}
    lo, hi = ranges[pid]
    out = files.out
    hidden = out / ".sweep_chunks"

    t0 = search_clock()
    done = _finished(out, digest) if opts.resume and n_proc == 1 else None
    reused = None
    first_chunk_s = None
    if done is not None:
        note(f"sweep: {out / 'sweep.npz'} is already complete for this config (--resume): reusing it, "
             "nothing to compute")
        flat, computed, reused = SweepResult(**done), 0, "sweep.npz"
    else:
        stage(f"sweep: the {evaluator} evaluator's program for chunks of {chunk:,} of {n_points:,} points")
        fn = make_population_evaluator(robot, jpath, samples=traj.samples, profile=traj.profile,
                                       evaluator=evaluator, kernel="window",  # chunks are sorted by index_m
                                       totals=SWEEP_TOTALS)
        store = ChunkStore(hidden, digest)
        discarded = store.start(range(lo // chunk, -(-hi // chunk)), resume=opts.resume,
                                info={"n_points": n_points, "chunk": chunk, "grid": list(spec.grid.shape)})
        if discarded:
            note(f"sweep: discarded {discarded} saved chunk(s) in {hidden} from an earlier run "
                 "(pass --resume to continue from them instead)")
        bar = Progress(f"sweep{f' p{pid}' if n_proc > 1 else ''}", hi - lo)

        def on_chunk(c, n_done, n_computed):
            bar(n_done, hi - lo, n_computed)
            if opts.on_chunk is not None:
                opts.on_chunk(c)

        part, stats = run_sweep(fn, spec.grid, chunk, dtype, lo=lo, hi=hi, load=store.load, save=store.save,
                                on_chunk=on_chunk)
        bar.close()
        computed = stats.computed
        first_chunk_s = None if np.isnan(stats.first_chunk_s) else stats.first_chunk_s
        if computed < hi - lo:
            reused = "chunks"
        if n_proc > 1:
            if pid != 0:
                write_npz(part_path(hidden, pid), hash=np.array(digest), lo=np.array(lo), hi=np.array(hi),
                          computed=np.array(computed), **part._asdict())
                print(f"trajax sweep: process {pid}/{n_proc} wrote flat points [{lo}, {hi}) into its part and "
                      "handed it to process 0 (which merges every part into sweep.npz)")
                return SweepPart(pid, lo, hi, computed)
            flat = empty_result(n_points)
            for k in RESULT_FIELDS:
                getattr(flat, k)[lo:hi] = getattr(part, k)
            others = {p: r for p, r in ranges.items() if p != 0}
            for p, arrays in wait_for_parts(hidden, digest, others, spec.part_timeout_s).items():
                p_lo, p_hi = ranges[p]
                computed += int(arrays["computed"])
                for k in RESULT_FIELDS:
                    getattr(flat, k)[p_lo:p_hi] = arrays[k]
        else:
            flat = part
    search_s = time.perf_counter() - t0

    shape = spec.grid.shape
    grids = {k: getattr(flat, k).reshape(shape) for k in RESULT_FIELDS}
    write_npz(files.path("sweep.npz"), index_m=spec.grid.index_m, tf=spec.grid.tf, **grids,
              config=np.array(cfg.source), hash=np.array(digest))
    m, t = spec.grid.index_m, spec.grid.tf
    # the energy as a filled-contour map with the r = 1 frontier, the infeasible side hatched, the optimum marked
    plots.plot_energy_map(files.path(PLOTS[0]), m, t, grids["energy_J"], grids["feasible"],
                          ratio=grids["torque_ratio"], speed_ratio=grids["speed_ratio"])
    plots.plot_energy_curves(files.path(PLOTS[1]), m, t, grids["energy_J"], n_curves=6, feasible=grids["feasible"])
    # r = max(torque ratio, speed ratio): its r = 1 contour is the minimum-time frontier
    plots.plot_ratio_map(files.path(PLOTS[2]), m, t, grids["torque_ratio"], speed_ratio=grids["speed_ratio"])
    plots.plot_energy_surface(files.path(PLOTS[3]), m, t, grids["energy_J"], grids["feasible"])  # the 3-D extra

    best = best_feasible(spec.grid, flat.energy_J, flat.feasible)
    result = SweepRun(cfg, evaluator, chunk, int(flat.feasible.sum()), int((~flat.ok).sum()), best, computed,
                      reused, first_chunk_s, n_proc, Timing(search_s=search_s))
    # the saved chunks (and parts) are in sweep.npz once it is committed; remove them then (they stay on failure)
    files.after_commit(lambda: shutil.rmtree(hidden, ignore_errors=True))

    print(f"trajax sweep: {cfg.name} ({robot.name}, {traj.samples} samples, {traj.precision}, {evaluator})")
    n_chunks = -(-n_points // chunk)
    source = {"sweep.npz": "reused the finished sweep.npz", "chunks": f"{n_points - computed} points from saved "
              "chunks"}.get(reused, "all points computed")
    rows = [("grid", f"{shape[0]} index_m x {shape[1]} tf = {n_points} points"),
            ("chunk", f"{chunk} (config {spec.chunk}), {n_chunks} chunks"),
            ("feasible", f"{result.n_feasible} of {n_points}")]
    if best is not None:
        rows.append(("best feasible", f"{best['energy_J']:.6f} J at index_m = {best['index_m']:.6f}, "
                                      f"tf = {best['tf']:.6f} s"))
    rows += [("sweep", f"{search_s:.2f} s (incl. compile; {source})"),
             ("throughput", f"{computed / search_s if search_s > 0 else 0.0:.4g} trajectories/s"),
             ("device", f"{device_description()}, {n_proc} process(es)")]
    print_table(rows)
    return result
