"""Exhaustive and exact optima over the octic shape index_m (thesis sections 5.3-5.4, the GA's problems solved
by enumeration).

* ``exhaustive_search``: every index_m of a grid at one tf through any population evaluator, in fixed-size
  chunks (``trajax.batching``: one compiled function, the last chunk padded), reporting progress through an
  optional callback.
* ``exact_min_time``: the minimum travel time. For each index_m the smallest feasible tf is closed-form
  (``trajax.evaluators.path_tables.tf_min``: tau = A(u) / tf^2 + g(s(u)) on the N samples), so the time-optimal shape
  is the minimum of tf_min over the GA's 2^bits genome grid
  index_m_k = lo + k (hi - lo) / (2^bits - 1), k = 0 .. 2^bits - 1,
  refined between the grid neighbours k - 1, k + 1 by repeated dense zooming (tf_min is a max of smooth
  functions, so its minimum is usually a kink, where golden-section and derivative methods are slow or fragile;
  a zoom by 1024 points per stage on a 2-spacing bracket reaches 1e-16 in four stages).
* ``exact_min_energy``: the minimum energy at a given tf over the same grid among feasible genomes, refined
  the same way.
* ``certificate``: the gaps of an answer (e.g. the GA's) to an exact optimum.

All of it runs on the path-dynamics tables (``trajax.evaluators.path_tables.PathEvaluator``), whose accuracy against the
direct evaluator is ~1e-13; the returned ``tf`` of a time optimum carries a relative margin ``TF_MARGIN`` above
tf_min so that it is feasible by the direct evaluator too (its max ratio is 1 within ~4 TF_MARGIN).
"""

from __future__ import annotations

import functools
import math
import time
from typing import Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from trajax.aot import persistent_jit
from trajax.batching import map_chunks
from trajax.evaluators.dense_grid import GRID_KERNELS, GridEnergy, GridRatio, grid_chunk, grid_energy, grid_tf_min
from trajax.evaluators.sharding import ShardedFunction, shard_batched
from trajax.evaluators.path_tables import PathEvaluator, path_summary, tables_robot
from trajax.objectives import ENERGY_MODELS, energy_total, energy_value
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.xla_options import ELEMENTAL, FUSION

GENOME_BITS = 20
# Trajectories per device and compiled call of the enumerations below: a device's working set per sample (the
# scan's carries and each step's tau and qd, ~30 numbers per trajectory) then stays in a core's L2 (2 MB on
# the CPUs this was tuned on), while a step's work still outweighs its fixed cost.
CHUNK_PER_DEVICE = 4096


def default_chunk() -> int:
    """Trajectories per compiled call: CHUNK_PER_DEVICE on each local device."""
    return CHUNK_PER_DEVICE * jax.local_device_count()


def _chunk_for(chunk: int | None, size: int) -> int:
    """The chunk a call uses: ``chunk`` (None: ``default_chunk()``), never more than the grid's ``size``."""
    return int(min(chunk or default_chunk(), size))


# tf of a time optimum = tf_min (1 + TF_MARGIN): the ratio falls by 2 (1 - g / tau_max) TF_MARGIN (torque) or
# TF_MARGIN (speed) below 1, far more than the tables' error (< 1e-12), and stays within 1e-9 of 1.
TF_MARGIN = 1e-10
_ZOOM_POINTS = 1025
_ZOOM_STAGES = 4


class NoFeasibleTrajectory(ValueError):
    """No point of the searched grid is feasible: an answer to report, not a fault."""


class ExhaustiveResult(NamedTuple):
    """Result of ``exhaustive_search`` over K grid points."""

    index_m: np.ndarray  # [K] the grid
    values: np.ndarray  # [K] energy J (target "energy") or max(torque, speed) ratio ("ratio"); NaN where not ok
    best_index: int  # position of the best feasible value (energy) / the smallest ratio; -1 if none
    best_index_m: float
    best_value: float
    feasible: np.ndarray  # [K] bool
    seconds: float  # wall time of the evaluation (the program compiled or loaded before it)
    rate: float  # trajectories per second


class ExactResult(NamedTuple):
    """Exact optimum over index_m (kind "time": minimum tf; kind "energy": minimum energy at ``tf``)."""

    kind: str
    index_m: float  # refined optimum
    tf: float  # s; time: tf_min (1 + TF_MARGIN) (feasible), energy: the given tf
    value: float  # time: tf_min(index_m) s; energy: E J
    grid_index: int  # k of the best genome on the 2^bits grid
    grid_index_m: float
    grid_value: float
    tf_min: float  # s, tf_min at index_m (both kinds; inf where infeasible)
    energy: float  # J at (index_m, tf), eq. 5.2
    max_ratio: float  # max(torque, speed) ratio at (index_m, tf), path evaluator
    bits: int
    energy_electrical: float = float("nan")  # J at (index_m, tf), E_elec (trajax.drives)


class Certificate(NamedTuple):
    """Gaps of an answer (index_m, tf, value) to an exact optimum; positive = worse than the optimum."""

    index_m_gap: float  # index_m - exact index_m
    tf_gap: float  # s, tf - exact tf_min (time) or tf - given tf (energy)
    tf_rel_gap: float  # tf / exact tf_min - 1 (time); tf / exact tf - 1 (energy)
    value_gap: float  # value - exact value (time: s, energy: J); NaN when no value was given
    value_rel_gap: float


def genome_grid(bits: int = GENOME_BITS, lo: float = INDEX_M_MIN, hi: float = INDEX_M_MAX) -> np.ndarray:
    """The GA's decoded grid: index_m_k = lo + k (hi - lo) / (2^bits - 1), k = 0 .. 2^bits - 1 (float64)."""
    k = np.arange(2**bits, dtype=np.float64)
    return lo + k * ((hi - lo) / (2**bits - 1))


def default_exhaustive_grid(step: float = 1e-6, lo: float = INDEX_M_MIN, hi: float = INDEX_M_MAX) -> np.ndarray:
    """lo, lo + step, lo + 2 step, ... while <= hi (both ends inclusive when hi - lo is a multiple of step):
    729,167 points for the default step 1e-6."""
    n = int(math.floor((hi - lo) / step * (1.0 + 1e-12))) + 1
    return lo + step * np.arange(n, dtype=np.float64)


# The integrals ``exhaustive_search`` reads per target (``path_summary``'s totals for its evaluator): the
# energy, or none for the ratio (the peaks alone)
EXHAUSTIVE_TOTALS = {"energy": ("energy",), "ratio": ()}


def exhaustive_search(evaluator, index_m_grid=None, tf: float = 1.0, chunk: int | None = None,
                      target: str = "energy", on_progress: Optional[Callable[[int, int], None]] = None,
                      on_start: Optional[Callable[[], object]] = None) -> ExhaustiveResult:
    """Evaluate every index_m of ``index_m_grid`` [K] at travel time ``tf`` with a population evaluator
    ``(index_m [B], tf [B]) -> Summary`` (e.g. ``make_population_evaluator(..., evaluator="path")``; for target
    "energy", which reads the energy, feasible and ok alone, and for "ratio", also ``make_grid_evaluator``'s
    for that target, with ``chunk=grid_chunk(robot)``).

    target "energy": values = energy, best = the smallest among feasible trajectories;
    target "ratio": values = max(torque ratio, speed ratio), best = the smallest among ``ok`` ones.
    Default grid: ``default_exhaustive_grid()`` (35/24 to 35/16 step 1e-6, 729,167 trajectories).
    chunk: trajectories per call (None: ``default_chunk()``); the values do not depend on it.
    on_progress(done, total): called after each chunk (the application draws its progress bar with it).
    on_start(): called once, when the evaluation starts (its program compiled or loaded): where ``seconds``
    counts from (the application marks its search's start with it).
    """
    if target not in ("energy", "ratio"):
        raise ValueError(f"exhaustive_search: target must be 'energy' or 'ratio', got {target!r}")
    grid = default_exhaustive_grid() if index_m_grid is None else np.asarray(index_m_grid, np.float64)
    if grid.ndim != 1 or grid.size == 0:
        raise ValueError("exhaustive_search: index_m_grid must be a non-empty 1-D array")
    chunk = _chunk_for(chunk, grid.size)
    tf_chunk = jnp.full(chunk, tf, jnp.float64)

    # the evaluator's own program options (a population evaluator's: the elemental emitters for the direct
    # evaluator, the default ones for the path evaluator's window kernel; trajax.xla_options), else those
    options = getattr(evaluator, "compiler_options", None)

    @functools.partial(jax.jit, compiler_options=(FUSION if options is None else options) or None)
    def values_of(index_m, tf_values):
        s = evaluator(index_m, tf_values)
        if isinstance(s, GridRatio if target == "energy" else GridEnergy):
            raise ValueError(f"exhaustive_search: target {target!r} needs make_grid_evaluator(..., "
                             f"target={target!r}), got a {type(s).__name__} evaluator")
        if target == "energy":
            value = s.energy
        else:
            value = s.ratio if isinstance(s, GridRatio) else jnp.maximum(s.max_torque_ratio, s.max_speed_ratio)
        return jnp.where(s.ok, value, jnp.nan), s.feasible, s.ok

    # Compiled (or, on a later run, loaded from the caches) before the clock starts: ``seconds`` and ``rate``
    # are the evaluation's alone, on a first run as on a second.
    # (map_chunks passes jnp.asarray of the grid's rows: its dtype canonicalised, float32 without x64)
    dtype = jax.dtypes.canonicalize_dtype(grid.dtype)
    stored = _stored_chunk_program(evaluator, target)
    if stored is None:
        compiled = values_of.lower(jax.ShapeDtypeStruct((chunk,), dtype), tf_chunk).compile()
        run = lambda x: compiled(x, tf_chunk)
    else:
        program, replicated, static = stored
        program.precompile(*replicated, jnp.zeros(chunk, dtype), tf_chunk, **static)
        run = lambda x: program(*replicated, x, tf_chunk, **static)
    if on_start is not None:
        on_start()
    start = time.perf_counter()
    values, feasible, ok = map_chunks(run, (grid,), chunk, on_progress)
    seconds = time.perf_counter() - start
    pick = feasible if target == "energy" else ok
    if np.any(pick):
        best = int(np.argmin(np.where(pick, values, np.inf)))
        best_m, best_v = float(grid[best]), float(values[best])
    else:
        best, best_m, best_v = -1, float("nan"), float("nan")
    return ExhaustiveResult(grid, values, best, best_m, best_v, feasible, seconds, grid.size / seconds)


@persistent_jit(static_argnames=("target", "samples", "profile"), compiler_options=FUSION)
def _grid_chunk_values(tables, robot, index_m, tf, *, target, samples, profile):
    """``exhaustive_search``'s chunk program for ``make_grid_evaluator``'s evaluators: the same values as its
    generic one, in trajax's executable cache, so that a second run loads it without tracing it again."""
    fn = functools.partial(GRID_KERNELS[target], samples=samples, profile=profile)
    s = shard_batched(fn, tables, robot)(index_m, tf)
    return jnp.where(s.ok, s.energy if target == "energy" else s.ratio, jnp.nan), s.feasible, s.ok


def _stored_chunk_program(evaluator, target: str):
    """(program, replicated arguments, static keywords) of a stored chunk program for this evaluator and
    target, or None: a ``make_grid_evaluator`` evaluator of that target over the local devices."""
    fn = getattr(evaluator, "fn", None)
    if (not isinstance(evaluator, ShardedFunction) or getattr(fn, "func", None) is not GRID_KERNELS.get(target)
            or tuple(evaluator.devices) != tuple(jax.local_devices()) or set(fn.keywords) != {"samples", "profile"}):
        return None
    return _grid_chunk_values, evaluator.replicated, {"target": target, **fn.keywords}


# --------------------------------------------------------------------------------------------------------
# Exact optima on the genome grid
# --------------------------------------------------------------------------------------------------------

# The objectives of the enumerations, per element; their compiled programs split a chunk over the local
# devices (``shard_batched``: the same values bit for bit on one device or several).
def _time_values(tables, robot, index_m, *, samples, profile):
    # the genome grid and the zoom's points are dense and sorted: tf_min's values bit for bit, by candidate samples
    return grid_tf_min(tables, robot, index_m, samples=samples, profile=profile)


def _energy_values(tables, robot, index_m, tf, *, samples, profile, energy):
    if energy == "thesis":  # the genome grid and the zoom's points are dense and sorted, at one tf
        s = grid_energy(tables, robot, index_m, tf, samples=samples, profile=profile)
        return jnp.where(s.feasible, s.energy, jnp.inf)
    s = path_summary(tables, robot, index_m, tf, samples=samples, profile=profile,
                     kernel="window",  # the genome grid and the zoom's points are sorted
                     totals=(energy_total(energy),))
    return jnp.where(s.feasible, energy_value(s, energy), jnp.inf)


@persistent_jit(static_argnames=("samples", "profile"), compiler_options=ELEMENTAL)
def _time_objective(tables, robot, index_m, *, samples, profile):
    fn = functools.partial(_time_values, samples=samples, profile=profile)
    return (shard_batched(fn, tables, robot)(index_m),)


@persistent_jit(static_argnames=("samples", "profile", "energy"), compiler_options=FUSION)
def _energy_objective(tables, robot, index_m, tf, *, samples, profile, energy="thesis"):
    fn = functools.partial(_energy_values, samples=samples, profile=profile, energy=energy)
    return (shard_batched(fn, tables, robot)(index_m, jnp.full(index_m.shape, tf)),)


def _zoom(objective, centre: float, half_width: float, lo: float, hi: float) -> tuple[float, float]:
    """Minimise a batched objective on [centre - half_width, centre + half_width] (clipped to [lo, hi]) by
    ``_ZOOM_STAGES`` rounds of ``_ZOOM_POINTS`` evenly spaced points, each round shrinking the bracket to the
    best point's neighbours. Returns (x, value)."""
    best_x = centre
    best_v = float(np.asarray(objective(jnp.asarray([centre] * _ZOOM_POINTS))[0])[0])
    a, b = max(lo, centre - half_width), min(hi, centre + half_width)
    for _ in range(_ZOOM_STAGES):
        xs = np.linspace(a, b, _ZOOM_POINTS)
        vals = np.asarray(objective(jnp.asarray(xs))[0])
        i = int(np.argmin(vals))
        if vals[i] < best_v or (vals[i] == best_v and abs(xs[i] - centre) < abs(best_x - centre)):
            best_x, best_v = float(xs[i]), float(vals[i])
        step = (b - a) / (_ZOOM_POINTS - 1)
        a, b = max(lo, best_x - step), min(hi, best_x + step)
    return best_x, best_v


def _grid_minimum(objective, grid: np.ndarray, chunk: int, on_progress):
    (values,) = map_chunks(objective, (grid,), _chunk_for(chunk, grid.size), on_progress)  # no padding beyond K
    finite = np.isfinite(values)
    if not np.any(finite):
        return -1, values
    return int(np.argmin(np.where(finite, values, np.inf))), values


def _finish(kind, evaluator: PathEvaluator, index_m, tf, value, k, grid, grid_values, bits) -> ExactResult:
    s = evaluator(jnp.asarray([index_m]), jnp.asarray([tf]))
    t_min = float(np.asarray(evaluator.tf_min(jnp.asarray([index_m])))[0])
    ratio = max(float(s.max_torque_ratio[0]), float(s.max_speed_ratio[0]))
    return ExactResult(kind, float(index_m), float(tf), float(value), k, float(grid[k]), float(grid_values[k]),
                       t_min, float(s.energy[0]), ratio, bits, float(s.energy_electrical[0]))


def exact_min_time(evaluator: PathEvaluator, *, bits: int = GENOME_BITS, lo: float = INDEX_M_MIN,
                   hi: float = INDEX_M_MAX, chunk: int | None = None,
                   on_progress: Optional[Callable[[int, int], None]] = None) -> ExactResult:
    """The minimum travel time over index_m: tf_min on all 2^bits genomes, then refined between the best
    genome's neighbours. ``value`` is tf_min at the optimum; ``tf`` = value (1 + TF_MARGIN) is feasible."""
    tables, robot = evaluator.tables, tables_robot(evaluator.robot)
    objective = functools.partial(_time_objective, tables, robot, samples=evaluator.samples,
                                  profile=evaluator.profile)
    grid = genome_grid(bits, lo, hi)
    k, values = _grid_minimum(objective, grid, chunk or grid_chunk(robot, evaluator.profile), on_progress)
    if k < 0:
        raise NoFeasibleTrajectory("no index_m on the grid admits a finite travel time")
    spacing = (hi - lo) / (2**bits - 1)
    x, v = _zoom(objective, float(grid[k]), spacing, lo, hi)
    return _finish("time", evaluator, x, v * (1.0 + TF_MARGIN), v, k, grid, values, bits)


def exact_min_energy(evaluator: PathEvaluator, tf: float, *, bits: int = GENOME_BITS, lo: float = INDEX_M_MIN,
                     hi: float = INDEX_M_MAX, chunk: int | None = None,
                     on_progress: Optional[Callable[[int, int], None]] = None,
                     energy: str = "thesis") -> ExactResult:
    """The minimum energy at travel time ``tf`` over feasible index_m: all 2^bits genomes, then refined between
    the best genome's neighbours (infeasible points count as +inf). ``energy``: "thesis" (eq. 5.2) or
    "electrical" (E_elec, ``trajax.drives``); ``value`` is that energy."""
    tables, robot = evaluator.tables, tables_robot(evaluator.robot)
    if energy not in ENERGY_MODELS:
        raise ValueError(f"exact_min_energy: energy must be one of {ENERGY_MODELS}, got {energy!r}")
    objective = functools.partial(_energy_objective, tables, robot, tf=jnp.asarray(tf, jnp.float64),
                                  samples=evaluator.samples, profile=evaluator.profile, energy=energy)
    grid = genome_grid(bits, lo, hi)
    if chunk is None and energy == "thesis":
        chunk = grid_chunk(robot, evaluator.profile)
    k, values = _grid_minimum(objective, grid, chunk, on_progress)
    if k < 0:
        raise NoFeasibleTrajectory(f"no index_m on the grid is feasible at tf = {tf} s")
    spacing = (hi - lo) / (2**bits - 1)
    x, v = _zoom(objective, float(grid[k]), spacing, lo, hi)
    return _finish("energy", evaluator, x, tf, v, k, grid, values, bits)


def certificate(exact: ExactResult, index_m: float, tf: float, value: Optional[float] = None) -> Certificate:
    """Gaps of an answer (index_m, tf[, value]) to ``exact``. For a time optimum the reference tf is the exact
    tf_min (``exact.value``) and ``value`` defaults to ``tf``; for an energy optimum pass the answer's energy."""
    ref_tf = exact.value if exact.kind == "time" else exact.tf
    if value is None and exact.kind == "time":
        value = tf
    value_gap = float("nan") if value is None else float(value) - exact.value
    return Certificate(float(index_m) - exact.index_m, float(tf) - ref_tf, float(tf) / ref_tf - 1.0, value_gap,
                       value_gap / exact.value if value is not None else float("nan"))
