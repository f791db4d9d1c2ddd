"""Grid sweep over (index_m, tf): every pair of an index_m axis [M] and a tf axis [T] (thesis section 6.2's
energy surfaces and the torque-ratio map with its r = 1 minimum-time frontier).

Grid: flat index k in [0, M T) is the point (index_m[k // T], tf[k % T]); results are stored flat [M T] and
reshaped to [M, T] (index_m along axis 0). The points of a chunk are generated from its flat index range, so
the memory of a sweep is the result arrays plus one chunk's intermediates, whatever the grid size.

Chunks: every chunk has the same length C (the last is padded by repeating its last point and the padding
is discarded), so the population evaluator compiles once and is reused for every chunk. Chunk c covers the
flat range [c C, min((c + 1) C, M T)). Completed chunks may be saved as ``chunk_<c>.npz`` files in a chunk
folder together with a manifest holding a hash of everything that determines the numbers (robot, route,
branch, profile, samples, precision, evaluator, grid, C); a resume loads the chunks whose hash matches and
computes the rest.

Units: index_m dimensionless in [35/24, 35/16], tf s, energy J, ratios dimensionless; joints 1-based.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

from trajax.config import RunConfig, Table
from trajax.errors import ConfigError
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN

DEFAULT_CHUNK = 65536
MAX_POINTS = 10**9  # a bigger grid needs --force
INDEX_M_SLACK = 1e-12
# Direct evaluator: about samples * 6 joints * 8 bytes * 32 live [N, 6]-sized arrays per trajectory (IK, its
# two forward-mode derivatives, rates, RNEA intermediates, torques): measured 1.5 kB per sample in float64
# (route 1, 1001 samples, 2081 trajectories: 3.5 GB peak RSS). The effective chunk is capped so that one
# chunk's intermediates stay under DIRECT_MEMORY_BYTES.
DIRECT_BYTES_PER_SAMPLE = 6 * 8 * 32
DIRECT_MEMORY_BYTES = 2 * 10**9
RESULT_FIELDS = ("energy_J", "torque_ratio", "torque_joint", "speed_ratio", "speed_joint", "feasible", "ok")
_RESULT_DTYPES = {"energy_J": np.float64, "torque_ratio": np.float64, "torque_joint": np.int8,
                  "speed_ratio": np.float64, "speed_joint": np.int8, "feasible": np.bool_, "ok": np.bool_}


class Axis(NamedTuple):
    """One grid axis as written in the config: n points from start to stop (inclusive)."""

    start: float
    stop: float
    n: int  # number of points (>= 1)
    step: float | None  # the config's step, None when given by num

    def values(self) -> np.ndarray:
        """[n] float64. num: linspace(start, stop, n); step: start + step * arange(n) (stop kept if on it)."""
        if self.step is None:
            return np.linspace(self.start, self.stop, self.n)
        return self.start + self.step * np.arange(self.n)


class SweepSpec(NamedTuple):
    """A validated [sweep] table."""

    index_m: np.ndarray  # [M]
    tf: np.ndarray  # [T] s
    chunk: int  # the config's chunk (trajectories per compiled call) before the memory cap
    part_timeout_s: float  # distributed: how long process 0 waits for the other parts after its own

    @property
    def n_points(self) -> int:
        return int(self.index_m.size * self.tf.size)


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


def _axis(table: Table, name: str) -> Axis:
    """Parse {start, stop, num | step}; errors name sweep.<name>.<key>."""
    t = table.table(name)
    if not t.data:
        raise ConfigError(f"sweep.{name}: missing (required: {{ start = ..., stop = ..., num = ... }})")
    start = t.number("start")
    stop = t.number("stop")
    has_num, has_step = t.has("num"), t.has("step")
    if has_num == has_step:
        raise ConfigError(f"sweep.{name}: give exactly one of num or step")
    if stop < start:
        raise ConfigError(f"sweep.{name}.stop: must be >= start (inverted range {start} > {stop})")
    if has_num:
        num = t.number("num", integer=True)
        if num < 1:
            raise ConfigError(f"sweep.{name}.num: must be >= 1, got {num}")
        if num > 1 and stop == start:
            raise ConfigError(f"sweep.{name}: empty range (start == stop = {start}) with num = {num}; "
                              "use num = 1 for a single value")
        step = None
    else:
        step = t.number("step", gt=0.0)
        if stop == start:
            raise ConfigError(f"sweep.{name}: empty range (start == stop = {start}); use num = 1 for a single "
                              "value")
        span = (stop - start) / step
        if span > 1e15:
            raise ConfigError(f"sweep.{name}.step: {step} gives more than 10^15 points")
        num = int(math.floor(span * (1.0 + 1e-12))) + 1  # stop counts when it is on the step grid
    t.finish()
    return Axis(start, stop, num, step)


def parse_sweep(table_data, force: bool = False) -> SweepSpec:
    """Validate the raw [sweep] table (``RunConfig.tables["sweep"]``). Raises ConfigError naming the key."""
    if table_data is None:
        raise ConfigError("sweep: missing table (required for kind = \"sweep\")")
    table = Table(table_data, "sweep")
    m_axis = _axis(table, "index_m")
    t_axis = _axis(table, "tf")
    chunk = table.number("chunk", DEFAULT_CHUNK, integer=True)
    if chunk < 1:
        raise ConfigError(f"sweep.chunk: must be >= 1, got {chunk}")
    part_timeout = table.number("part_timeout_s", 3600.0, gt=0.0)
    table.finish()
    for key, v in (("start", m_axis.start), ("stop", m_axis.stop)):
        if not INDEX_M_MIN - INDEX_M_SLACK <= v <= INDEX_M_MAX + INDEX_M_SLACK:
            raise ConfigError(f"sweep.index_m.{key}: must lie in [35/24, 35/16] = [{INDEX_M_MIN:.12f}, "
                              f"{INDEX_M_MAX:.12f}], got {v}")
    if t_axis.start <= 0.0:
        raise ConfigError(f"sweep.tf.start: must be > 0 s, got {t_axis.start}")
    n_points = m_axis.n * t_axis.n
    if n_points > MAX_POINTS and not force:
        raise ConfigError(f"sweep: the grid has {m_axis.n} x {t_axis.n} = {n_points:.3g} points, over 10^9; "
                          "check sweep.index_m / sweep.tf or pass --force")
    index_m = np.clip(m_axis.values(), INDEX_M_MIN, INDEX_M_MAX)  # the slack never leaves the valid range
    return SweepSpec(index_m, t_axis.values(), chunk, part_timeout)


def effective_chunk(chunk: int, n_points: int, samples: int, evaluator: str, itemsize: int = 8,
                    n_processes: int = 1) -> int:
    """Trajectories per compiled call: ``chunk``, capped by memory and by the grid.

    For the direct evaluator one trajectory holds about samples * 6 * itemsize * 32 bytes of intermediates
    (samples * 1536 B in float64: ~1.5 MB at 1001 samples), so the chunk is capped to keep one call under
    ``DIRECT_MEMORY_BYTES`` = 2 GB (1300 trajectories at 1001 samples in float64, 2601 in float32). It is never larger than one
    process's share of the grid, ceil(n_points / n_processes), so that a small grid is not padded to 65536.
    """
    c = int(chunk)
    if evaluator == "direct":
        per_traj = samples * DIRECT_BYTES_PER_SAMPLE * itemsize // 8
        c = min(c, max(1, DIRECT_MEMORY_BYTES // per_traj))
    return max(1, min(c, -(-n_points // max(1, n_processes))))


def chunk_points(index_m: np.ndarray, tf: np.ndarray, lo: int, chunk: int, n_points: int, dtype):
    """The grid points of flat indices lo, lo + 1, ..., lo + chunk - 1: (index_m [chunk], tf [chunk], valid).

    Indices past the end of the grid repeat the last point (padding); valid = hi - lo of them are real.
    """
    k = np.minimum(np.arange(lo, lo + chunk, dtype=np.int64), n_points - 1)
    n_tf = tf.size
    return (index_m[k // n_tf].astype(dtype), tf[k % n_tf].astype(dtype), int(min(lo + chunk, n_points) - lo))


def empty_result(n: int) -> SweepResult:
    return SweepResult(*(np.zeros(n, _RESULT_DTYPES[f]) for f in RESULT_FIELDS))


def _summary_to_numpy(summary, valid: int) -> dict:
    s = {"energy_J": summary.energy, "torque_ratio": summary.max_torque_ratio,
         "torque_joint": summary.max_torque_joint, "speed_ratio": summary.max_speed_ratio,
         "speed_joint": summary.max_speed_joint, "feasible": summary.feasible, "ok": summary.ok}
    return {k: np.asarray(v)[:valid].astype(_RESULT_DTYPES[k]) for k, v in s.items()}


def grid_hash(cfg: RunConfig, spec: SweepSpec, chunk: int, evaluator: str) -> str:
    """sha256 of everything that fixes the sweep's numbers (not the config's comments or layout)."""
    h = hashlib.sha256()
    meta = {"robot": [cfg.robot.name, cfg.robot.n_joints, cfg.robot.ik_family], "branch": list(cfg.branch),
            "profile": cfg.profile, "samples": cfg.samples, "precision": cfg.precision, "evaluator": evaluator,
            "chunk": chunk, "grid": [spec.index_m.size, spec.tf.size]}
    h.update(json.dumps(meta, sort_keys=True).encode())
    import jax  # only for the pytree leaves

    for leaf in jax.tree_util.tree_leaves((cfg.robot, cfg.route)):
        h.update(np.ascontiguousarray(np.asarray(leaf, np.float64)).tobytes())
    h.update(np.ascontiguousarray(spec.index_m).tobytes())
    h.update(np.ascontiguousarray(spec.tf).tobytes())
    return h.hexdigest()


class ChunkStore:
    """Saved chunks of one sweep: ``<folder>/chunk_<c>.npz`` (c zero-padded to 6 digits) + ``manifest.json``.

    Every chunk file carries the hash and its flat range, and is written atomically, so a chunk file is either
    whole and right or ignored.
    """

    def __init__(self, folder: Path, digest: str):
        self.folder = Path(folder)
        self.digest = digest

    def path(self, c: int) -> Path:
        return self.folder / f"chunk_{c:06d}.npz"

    def check_manifest(self) -> None:
        """Refuse a resume of a different sweep (ConfigError)."""
        manifest = self.folder / "manifest.json"
        if manifest.is_file():
            try:
                old = json.loads(manifest.read_text()).get("hash")
            except (OSError, ValueError):
                old = None
            if old != self.digest:
                raise ConfigError(f"--resume: the saved chunks in {self.folder} belong to a different sweep "
                                  "(config, grid, precision or chunk changed); rerun without --resume")

    def start(self, chunks: range, resume: bool, info: dict) -> None:
        from trajax.outputs import write_json

        self.folder.mkdir(parents=True, exist_ok=True)
        if resume:
            self.check_manifest()
        else:
            for c in chunks:
                self.path(c).unlink(missing_ok=True)
        write_json(self.folder / "manifest.json", {"hash": self.digest, **info})

    def load(self, c: int, lo: int, hi: int) -> dict | None:
        p = self.path(c)
        if not p.is_file():
            return None
        try:
            with np.load(p) as z:
                if str(z["hash"]) != self.digest or int(z["lo"]) != lo or int(z["hi"]) != hi:
                    return None
                return {k: z[k] for k in RESULT_FIELDS}
        except (OSError, ValueError, KeyError):
            return None  # a damaged file is recomputed

    def save(self, c: int, lo: int, hi: int, values: dict) -> None:
        from trajax.outputs import write_npz

        write_npz(self.path(c), hash=np.array(self.digest), lo=np.array(lo), hi=np.array(hi), **values)

    def remove(self, chunks: range) -> None:
        for c in chunks:
            self.path(c).unlink(missing_ok=True)


class Progress:
    """A plain-text progress bar on stderr: ``\\r[#####.....]  45%  12345 traj/s``."""

    def __init__(self, total: int, prefix: str = "", stream=None, width: int = 30, every_s: float = 0.2):
        self.total = max(1, total)
        self.prefix = prefix
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.every_s = every_s
        self.t0 = time.perf_counter()
        self.last = -1e9

    def update(self, done: int, computed: int, final: bool = False) -> None:
        now = time.perf_counter()
        if not final and now - self.last < self.every_s:
            return
        self.last = now
        frac = min(1.0, done / self.total)
        fill = int(round(frac * self.width))
        rate = computed / max(now - self.t0, 1e-9)
        self.stream.write(f"\r{self.prefix}[{'#' * fill}{'.' * (self.width - fill)}] {100 * frac:3.0f}% "
                          f"{rate:,.0f} traj/s" + ("\n" if final else ""))
        self.stream.flush()


def run_sweep(evaluate: Callable, spec: SweepSpec, chunk: int, dtype, *, lo: int = 0, hi: int | None = None,
              store: ChunkStore | None = None, on_chunk: Callable[[int], None] | None = None,
              progress: bool = True, prefix: str = "") -> tuple[SweepResult, SweepStats]:
    """Evaluate the flat grid range [lo, hi) (a multiple of ``chunk`` apart from the grid's end).

    evaluate: ``(index_m [chunk], tf [chunk]) -> Summary [chunk]`` (``make_population_evaluator``); called
    with the same shapes for every chunk, so it compiles once. store: save each chunk as it completes and take
    already-saved chunks (resume). on_chunk(c): called after chunk c is complete (tests use it to interrupt).
    Returns the flat results [hi - lo] and the loop's statistics.
    """
    n_points = spec.n_points
    hi = n_points if hi is None else hi
    if lo % chunk:
        raise ValueError(f"range start {lo} is not a multiple of the chunk {chunk}")
    out = empty_result(hi - lo)
    chunks = range(lo // chunk, -(-hi // chunk)) if hi > lo else range(0)
    bar = Progress(hi - lo, prefix) if progress else None
    computed = loaded = 0
    first = math.nan
    t0 = time.perf_counter()
    for c in chunks:
        c_lo, c_hi = c * chunk, min((c + 1) * chunk, hi)
        values = store.load(c, c_lo, c_hi) if store is not None else None
        if values is None:
            m, tf, valid = chunk_points(spec.index_m, spec.tf, c_lo, chunk, n_points, dtype)
            valid = c_hi - c_lo
            t_chunk = time.perf_counter()
            values = _summary_to_numpy(evaluate(m, tf), valid)  # np.asarray waits for the result
            if math.isnan(first):
                first = time.perf_counter() - t_chunk
            computed += valid
            if store is not None:
                store.save(c, c_lo, c_hi, values)
        else:
            loaded += c_hi - c_lo
        for k, v in values.items():
            getattr(out, k)[c_lo - lo:c_hi - lo] = v
        if bar is not None:
            bar.update(c_hi - lo, computed)
        if on_chunk is not None:
            on_chunk(c)
    wall = time.perf_counter() - t0
    if bar is not None:
        bar.update(hi - lo, computed, final=True)
    stats = SweepStats(computed, loaded, wall, first, computed / wall if wall > 0 else 0.0, len(chunks))
    return out, stats


def process_range(n_points: int, chunk: int, n_processes: int, process_id: int) -> tuple[int, int]:
    """Process ``process_id``'s contiguous flat range [lo, hi): whole chunks, split as evenly as possible."""
    n_chunks = -(-n_points // chunk)
    first = (n_chunks * process_id) // n_processes
    last = (n_chunks * (process_id + 1)) // n_processes
    return min(first * chunk, n_points), min(last * chunk, n_points)


def best_feasible(spec: SweepSpec, energy: np.ndarray, feasible: np.ndarray) -> dict | None:
    """The feasible grid point of least energy, or None. energy, feasible: flat [M T]."""
    if not feasible.any():
        return None
    k = int(np.argmin(np.where(feasible, energy, np.inf)))
    n_tf = spec.tf.size
    return {"index_m": float(spec.index_m[k // n_tf]), "tf": float(spec.tf[k % n_tf]),
            "energy_J": float(energy[k]), "flat_index": k}
