"""The stacked evaluator: a cycle's K moves evaluated together, one batched call for a population of cycles.

``CycleEvaluator`` holds the moves' path-dynamics tables (``trajax.evaluators.path_tables``) stacked along a
leading axis [K, ...]; one batched call evaluates a population x K moves (``path_summary`` vmapped over the
moves). Each move k runs its own time profile from rest to rest (thesis eq. 2.28 per move), so the moves'
summaries are those of K single-move evaluations.

Units: s, J; index_m dimensionless (thesis eq. 2.28's shape parameter).
"""

from __future__ import annotations

import functools
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp

from trajax.evaluators.common import DEFAULT_SAMPLES, Summary
from trajax.evaluators.path_tables import DEFAULT_GRID, PathEvaluator, PathTables, build_tables, path_summary


def stack_tables(tables: Sequence[PathTables]) -> PathTables:
    """K tables (same grid, same joint count) as one PathTables with a leading [K] axis on every leaf."""
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *tables)


@functools.partial(jax.jit, static_argnames=("samples", "profile"))
def cycle_summary(stacked: PathTables, robot, index_m, tf, *, samples: int = DEFAULT_SAMPLES,
                  profile: str = "octic") -> Summary:
    """Summaries of a population of cycles: index_m [P, K], tf [P, K] -> Summary of [P, K] arrays (one batched
    call: ``path_summary`` vmapped over the K moves' stacked tables)."""
    fn = lambda tab, m, t: path_summary(tab, robot, m, t, samples=samples, profile=profile)
    s = jax.vmap(fn, in_axes=(0, 1, 1))(stacked, index_m, tf)
    return jax.tree_util.tree_map(lambda a: jnp.moveaxis(a, 0, 1), s)


class CycleEvaluator(NamedTuple):
    """The moves' path evaluators and their tables stacked [K, ...]."""

    robot: object
    moves: tuple  # K PathEvaluator
    stacked: PathTables
    samples: int
    profile: str

    @property
    def n_moves(self) -> int:
        return len(self.moves)

    def __call__(self, index_m, tf) -> Summary:
        """index_m [P, K], tf [P, K] -> Summary [P, K]."""
        dtype = self.stacked.coeffs.dtype
        return cycle_summary(self.stacked, self.robot, jnp.asarray(index_m, dtype), jnp.asarray(tf, dtype),
                             samples=self.samples, profile=self.profile)


def make_cycle_evaluator(robot, paths: Sequence, *, samples: int = DEFAULT_SAMPLES, profile: str = "octic",
                         grid: int = DEFAULT_GRID) -> CycleEvaluator:
    """Build every move's tables once (one compiled ``build_tables`` for all of them)."""
    tables = [build_tables(robot, p, grid=grid) for p in paths]
    moves = tuple(PathEvaluator(t, robot, samples, profile) for t in tables)
    return CycleEvaluator(robot, moves, stack_tables(tables), samples, profile)
