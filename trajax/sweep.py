"""Grid sweeps over (index_m, tf): every pair of an index_m axis [M] and a tf axis [T] (thesis section 6.2's
energy surfaces and the torque-ratio map with its r = 1 minimum-time frontier).

Grid: flat index k in [0, M T) is the point (index_m[k // T], tf[k % T]); results are stored flat [M T] and
reshaped to [M, T] (index_m along axis 0). The points of a chunk are generated from its flat index range, so
the memory of a sweep is the result arrays plus one chunk's intermediates, whatever the grid size.

Chunks (``trajax.batching``): every chunk has the same length C (the last is padded by repeating its last
point and the padding is discarded), so the population evaluator compiles once and is reused for every chunk.
Saving and reloading chunks (resume) and splitting the grid over processes are the caller's: ``run_sweep``
takes ``load``/``save`` hooks and a flat range.

Units: index_m dimensionless in [35/24, 35/16], tf s, energy J, ratios dimensionless; joints 1-based.
"""

from __future__ import annotations

import math
import time
from typing import Callable, NamedTuple, Optional

import numpy as np

from trajax.batching import chunks

RESULT_FIELDS = ("energy_J", "torque_ratio", "torque_joint", "speed_ratio", "speed_joint", "feasible", "ok")
_RESULT_DTYPES = {"energy_J": np.float64, "torque_ratio": np.float64, "torque_joint": np.int8,
                  "speed_ratio": np.float64, "speed_joint": np.int8, "feasible": np.bool_, "ok": np.bool_}


class SweepGrid(NamedTuple):
    """The two axes of a sweep."""

    index_m: np.ndarray  # [M]
    tf: np.ndarray  # [T] s

    @property
    def n_points(self) -> int:
        return int(self.index_m.size * self.tf.size)

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.index_m.size), int(self.tf.size))


class SweepResult(NamedTuple):
    """Flat results over a flat index range [lo, hi) of the grid (length hi - lo)."""

    energy_J: np.ndarray  # float64 J
    torque_ratio: np.ndarray  # float64, max_{i,t} |tau_i| / tau_max_i
    torque_joint: np.ndarray  # int8, 1-based
    speed_ratio: np.ndarray  # float64, max_{i,t} |qd_i| / qd_max_i
    speed_joint: np.ndarray  # int8, 1-based
    feasible: np.ndarray  # bool
    ok: np.ndarray  # bool, reachable and finite


class SweepStats(NamedTuple):
    """What a sweep loop did (for result.json)."""

    computed: int  # trajectories evaluated (padding excluded)
    loaded: int  # trajectories taken from saved chunks
    wall_s: float  # the loop's wall time, first compile included
    first_chunk_s: float  # wall time of the first computed chunk (compile + run), NaN if none
    throughput: float  # computed / wall_s, trajectories/s
    chunks: int  # chunks in the range


def chunk_points(index_m: np.ndarray, tf: np.ndarray, lo: int, chunk: int, n_points: int, dtype):
    """The grid points of flat indices lo, lo + 1, ..., lo + chunk - 1: (index_m [chunk], tf [chunk], valid).

    Indices past the end of the grid repeat the last point (padding); valid = hi - lo of them are real.
    """
    k = np.minimum(np.arange(lo, lo + chunk, dtype=np.int64), n_points - 1)
    n_tf = tf.size
    return (index_m[k // n_tf].astype(dtype), tf[k % n_tf].astype(dtype), int(min(lo + chunk, n_points) - lo))


def empty_result(n: int) -> SweepResult:
    return SweepResult(*(np.zeros(n, _RESULT_DTYPES[f]) for f in RESULT_FIELDS))


# The integrals the sweep's columns read (``summary_to_numpy``): its evaluator computes no others
# (``path_summary``'s totals)
SWEEP_TOTALS = ("energy",)


def summary_to_numpy(summary, valid: int) -> dict:
    """The first ``valid`` entries of a Summary [chunk] as the sweep's result columns (numpy)."""
    s = {"energy_J": summary.energy, "torque_ratio": summary.max_torque_ratio,
         "torque_joint": summary.max_torque_joint, "speed_ratio": summary.max_speed_ratio,
         "speed_joint": summary.max_speed_joint, "feasible": summary.feasible, "ok": summary.ok}
    return {k: np.asarray(v)[:valid].astype(_RESULT_DTYPES[k]) for k, v in s.items()}


def run_sweep(evaluate: Callable, grid: SweepGrid, chunk: int, dtype, *, lo: int = 0, hi: Optional[int] = None,
              load: Optional[Callable[[int, int, int], Optional[dict]]] = None,
              save: Optional[Callable[[int, int, int, dict], None]] = None,
              on_chunk: Optional[Callable[[int, int, int], None]] = None) -> tuple[SweepResult, SweepStats]:
    """Evaluate the flat grid range [lo, hi) (lo a multiple of ``chunk``).

    evaluate: ``(index_m [chunk], tf [chunk]) -> Summary [chunk]`` (``make_population_evaluator``); called
    with the same shapes for every chunk, so it compiles once. load(c, c_lo, c_hi) -> saved values or None
    and save(c, c_lo, c_hi, values): the caller's chunk store (resume). on_chunk(c, done, computed): called
    after chunk c is complete (progress bars; tests use it to interrupt).
    Returns the flat results [hi - lo] and the loop's statistics.
    """
    n_points = grid.n_points
    hi = n_points if hi is None else hi
    out = empty_result(hi - lo)
    parts = list(chunks(n_points, chunk, lo, hi)) if hi > lo else []
    computed = loaded = 0
    first = math.nan
    t0 = time.perf_counter()
    for c in parts:
        values = load(c.index, c.lo, c.hi) if load is not None else None
        if values is None:
            m, tf, _ = chunk_points(grid.index_m, grid.tf, c.lo, chunk, n_points, dtype)
            t_chunk = time.perf_counter()
            values = summary_to_numpy(evaluate(m, tf), c.valid)  # np.asarray waits for the result
            if math.isnan(first):
                first = time.perf_counter() - t_chunk
            computed += c.valid
            if save is not None:
                save(c.index, c.lo, c.hi, values)
        else:
            loaded += c.valid
        for k, v in values.items():
            getattr(out, k)[c.lo - lo:c.hi - lo] = v
        if on_chunk is not None:
            on_chunk(c.index, c.hi - lo, computed)
    wall = time.perf_counter() - t0
    stats = SweepStats(computed, loaded, wall, first, computed / wall if wall > 0 else 0.0, len(parts))
    return out, stats


def process_range(n_points: int, chunk: int, n_processes: int, process_id: int) -> tuple[int, int]:
    """Process ``process_id``'s contiguous flat range [lo, hi): whole chunks, split as evenly as possible."""
    n_chunks = -(-n_points // chunk)
    first = (n_chunks * process_id) // n_processes
    last = (n_chunks * (process_id + 1)) // n_processes
    return min(first * chunk, n_points), min(last * chunk, n_points)


def best_feasible(grid: SweepGrid, energy: np.ndarray, feasible: np.ndarray) -> dict | None:
    """The feasible grid point of least energy, or None. energy, feasible: flat [M T]."""
    if not feasible.any():
        return None
    k = int(np.argmin(np.where(feasible, energy, np.inf)))
    n_tf = grid.tf.size
    return {"index_m": float(grid.index_m[k // n_tf]), "tf": float(grid.tf[k % n_tf]),
            "energy_J": float(energy[k]), "flat_index": k}
