"""Population evaluators: one compiled call that maps shape [B], tf [B] to a ``Summary`` of [B] arrays.

Every optimiser, sweep and exhaustive search goes through ``make_population_evaluator`` so that the choice
of evaluator (``"direct"``: RNEA at every sample of the joint path; ``"path"``: the path-dynamics tables) and
the sharding over devices live in one place.
"""

from __future__ import annotations

import functools
from typing import Callable

import jax
import jax.numpy as jnp

from trajax.precision import require_float64
from trajax.batching import pad_rows
from trajax.errors import TrajaxError
from trajax.evaluators.common import DEFAULT_SAMPLES, TOTALS, Summary
from trajax.evaluators.dense_grid import GRID_KERNELS, GridEnergy, GridRatio
from trajax.evaluators.direct import batch_summary, vmapped_summary
from trajax.evaluators.path_tables import (SORTED_MIN, PathTables, build_tables, path_summary, sort_order,
                                          sorted_block)
from trajax.evaluators.sharding import ShardedFunction, shard_batched
from trajax.xla_options import ELEMENTAL, FUSION

PopulationEvaluator = Callable[..., Summary]
EVALUATORS = ("direct", "path")


def make_population_evaluator(robot, path, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic",
                              evaluator: str = "direct", tables: PathTables | None = None,
                              kernel: str = "auto", tile: int = 1, totals: tuple[str, ...] = TOTALS
                              ) -> PopulationEvaluator:
    """A function ``(shape [B], tf [B]) -> Summary [B]``, jitted, reusable for any B without side effects.

    path: a joint path (``trajax.joint_path``). evaluator: "direct" (``batch_summary``) or "path" (tables
    built here, once, and passed to the sharded call as operands, not constants; or ``tables``, the path's
    ``build_tables(robot, path)`` built by the caller, and then ``path`` is not used). kernel: the path
    evaluator's kernel (``path_summary``): "auto" (default: "sorted" for a population of at least SORTED_MIN
    trajectories, else "gather"; over several devices the population is sorted before it is split,
    ``_sorted_before_split``), "gather", "sorted", or "window" for sorted populations (sweeps
    and exhaustive searches); "gather" and "window" give the same values (the same arithmetic), "sorted"
    values within ~2e-13 relative of theirs (``path_summary``), each the same on any device count; tile:
    the gather kernel's samples per step (``tile_for`` of the whole population; ``path_summary``'s);
    totals (path evaluator): the integrals the caller reads, of TOTALS (``path_summary``: the others None and
    not computed); the direct evaluator computes every field whatever it says.
    """
    require_float64("make_population_evaluator")
    if evaluator == "direct":
        fn = functools.partial(batch_summary, robot, path, samples=samples, profile=profile)
        traced = functools.partial(vmapped_summary, samples=samples, profile=profile)
    elif evaluator == "path":
        tables = build_tables(robot, path) if tables is None else tables
        keywords = {"samples": samples, "profile": profile, "tile": tile, "totals": totals}
        fn = functools.partial(path_summary, tables, robot, kernel=kernel, **keywords)
        sharded = shard_batched(fn, compiler_options=FUSION)
        if kernel in ("auto", "sorted") and len(sharded.devices) > 1:
            return _sorted_before_split(sharded, kernel, functools.partial(
                path_summary, tables, robot, kernel="sorted", **keywords))
        return sharded
    else:
        raise TrajaxError(f"unknown evaluator {evaluator!r} (expected 'direct' or 'path')", field="evaluator")
    # the options of the single-device program (batch_summary's) for the sharded one too; each device runs
    # that program on its block (XLA's SPMD pipeline would compile the IK and RNEA otherwise: other last bits);
    # a caller's compiled loop (a GA) inlines the vmap instead, on one device
    return shard_batched(fn, compiler_options=ELEMENTAL, spmd=False, traced_fn=traced)


def _sorted_before_split(plain: ShardedFunction, kernel: str, sorted_fn) -> ShardedFunction:
    """The path evaluator's "sorted" kernel over several devices (and "auto" for a population of at least
    SORTED_MIN; smaller ones go to ``plain``, the gather kernel on each device's share): the population is
    sorted by its shapes before it is split, so that each device gets a slice of neighbours, devices times
    denser than a random share, and the results are put back in the caller's order. The sorted population is
    cut into the blocks one device would make (``sorted_block`` of the whole population, the last one padded
    by repeating the last trajectory) and split between blocks, so that every block, and so every trajectory's
    values (the anchored step's, ``path_tables._window_pass``), is the one device's bit for bit. A sorted
    share is denser than a random share, so its blocks are longer."""
    devices = len(plain.devices)
    presorted = functools.lru_cache(maxsize=None)(
        lambda block: shard_batched(functools.partial(sorted_fn, block=block), compiler_options=FUSION))

    def run(shape, tf):
        shape, tf = jnp.asarray(shape), jnp.asarray(tf)
        batch = int(shape.shape[0])
        if batch == 0 or (kernel == "auto" and batch < SORTED_MIN):
            return plain(shape, tf)
        block = sorted_block(batch)
        size = -(-batch // (devices * block)) * devices * block
        shape, tf, inverse = _sort_by_shape(shape, tf, size=size)
        return _take(presorted(block)(shape, tf), inverse)

    return ShardedFunction(plain.fn, plain.replicated, plain.devices, run, FUSION)


@functools.partial(jax.jit, static_argnames=("size",))
def _sort_by_shape(shape, tf, *, size: int):
    """(shape, tf) [B] sorted by shape (stable) and padded to [size] by repeating the last, and the inverse
    permutation [B]."""
    order, inverse = sort_order(shape)
    return pad_rows(shape[order], size), pad_rows(tf[order], size), inverse


@jax.jit
def _take(tree, index):
    """Every array of a pytree [size, ...] at rows ``index`` [B]."""
    return jax.tree_util.tree_map(lambda a: a[index], tree)


def make_grid_evaluator(robot, path, *, target: str = "energy", samples: int = DEFAULT_SAMPLES,
                        profile: str = "octic", tables: PathTables | None = None
                        ) -> Callable[..., GridEnergy | GridRatio]:
    """``(shape [B], tf [B]) -> GridEnergy [B]`` (target "energy": ``trajax.evaluators.dense_grid.grid_energy``,
    energy, feasible, ok) or ``GridRatio [B]`` (target "ratio": ``grid_ratio``, the max ratio, feasible, ok),
    fastest on a dense sorted grid at one tf (an exhaustive search), on the path's tables (built here, or
    ``tables``), split over the local devices like ``make_population_evaluator``'s."""
    if target not in GRID_KERNELS:
        raise ValueError(f"make_grid_evaluator: target must be 'energy' or 'ratio', got {target!r}")
    tables = build_tables(robot, path) if tables is None else tables
    fn = functools.partial(GRID_KERNELS[target], tables, robot, samples=samples, profile=profile)
    return shard_batched(fn, compiler_options=FUSION)


# Kinds whose population evaluation uses the path-dynamics tables when the config leaves the choice open.
PATH_DEFAULT_KINDS = ("energy", "time", "exhaustive", "sweep")


def resolve_evaluator(choice: str, kind: str) -> str:
    """The evaluator a run uses: the explicit choice ("direct" or "path"), else "path" for the population
    searches in PATH_DEFAULT_KINDS and "direct" for everything else."""
    if choice in EVALUATORS:
        return choice
    return "path" if kind in PATH_DEFAULT_KINDS else "direct"
