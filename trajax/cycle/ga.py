"""The thesis's binary GA (thesis section 3.1.1) over a whole cycle: the least energy at a given motion time.

The genome holds K index_m genes and K - 1 time-fraction genes (20 bits each): ``split_of_genes`` maps them to
(index_m [K], tf [K]) with sum_k tf_k = T and tf_k >= each move's floor, so every split of T is reached; one
batched evaluation of the whole population x K moves (``trajax.cycle.stacked.cycle_summary``) per generation.

Units: s, J.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from trajax.cycle.min_time import MoveTime
from trajax.cycle.split import CycleEnergy, evaluate_split, marginals
from trajax.cycle.stacked import CycleEvaluator, cycle_summary
from trajax.optimisers import ga
from trajax.optimisers.ga import GAConfig
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN


GENE_BITS = 20


def decode_genes(bits, n_genes: int):
    """Genomes [..., G * 20] -> [..., G] in [0, 1] (each gene as ``trajax.optimisers.ga.decode`` on [0, 1])."""
    b = bits.reshape(bits.shape[:-1] + (n_genes, GENE_BITS)).astype(jnp.float64)
    w = 2.0 ** jnp.arange(GENE_BITS - 1, -1, -1, dtype=jnp.float64)
    return jnp.sum(b * w, axis=-1) / (2.0**GENE_BITS - 1.0)


def split_of_genes(u, floors, total, lo, hi):
    """Genes u [..., 2K - 1] -> (index_m [..., K], tf [..., K]): m_k = lo + (hi - lo) u_k; the slack
    T - sum_k floor_k shared by stick breaking of the K - 1 time-fraction genes (fraction_1 = u_K,
    fraction_k = u_{K+k-1} prod_{j<k} (1 - u_{K+j-1}), the last move the rest), tf_k = floor_k + slack
    fraction_k; every split of T with tf_k >= floor_k is reached."""
    k_moves = floors.shape[-1]
    m = lo + (hi - lo) * u[..., :k_moves]
    g = u[..., k_moves:]
    rest = jnp.cumprod(1.0 - g, axis=-1)
    lead = jnp.concatenate([jnp.ones_like(g[..., :1]), rest[..., :-1]], axis=-1)
    frac = jnp.concatenate([g * lead, rest[..., -1:]], axis=-1)
    return m, floors + (total - jnp.sum(floors)) * frac


class CycleGAResult(NamedTuple):
    index_m: jax.Array  # [K]
    tf: jax.Array  # [K]
    energy: jax.Array  # () J
    violation: jax.Array  # () max_k r_k - 1
    generations: jax.Array
    evaluations: jax.Array
    converged: jax.Array
    history_best: jax.Array  # [G]


@functools.partial(jax.jit, static_argnames=("cfg", "samples", "profile"))
def _ga_cycle(stacked, robot, key, floors, total, *, cfg, samples, profile):
    """The whole GA run as one compiled program: ``trajax.optimisers.ga.evolve`` (the loop of ``ga.run``, with
    its key threading) over the cycle's genome, floors [K] s, total () s -> CycleGAResult."""
    k_moves = floors.shape[0]
    n_genes = 2 * k_moves - 1
    lo, hi = INDEX_M_MIN, INDEX_M_MAX

    def fitness(genomes):
        m, t = split_of_genes(decode_genes(genomes, n_genes), floors, total, lo, hi)
        s = cycle_summary(stacked, robot, m, t, samples=samples, profile=profile)  # [P, K]: one batched call
        r = jnp.maximum(s.max_torque_ratio, s.max_speed_ratio)
        ok = jnp.all(s.ok, axis=1)
        return (jnp.where(ok, jnp.sum(s.energy, axis=1), jnp.inf),
                jnp.where(ok, jnp.max(r, axis=1) - 1.0, jnp.inf))

    key, k_init = jax.random.split(key)  # the key threading of ga.run
    state = ga.evolve(init_state(k_init, cfg), key, fitness)
    m, t = split_of_genes(decode_genes(state.best_bits, n_genes), floors, total, lo, hi)
    return CycleGAResult(m, t, state.best_objective, state.best_violation, state.generation, state.evaluations,
                         state.converged, state.history_best)


def init_state(key, cfg):
    """``trajax.optimisers.ga.init`` for a genome of several 20-bit genes (cfg.bits = G * 20 may exceed the
    scalar GA's 30-bit limit: the state's ``best_index_m`` is then meaningless and unused)."""
    return ga.fresh_state(key, cfg, jnp.inf)


# Elites a cycle's GA keeps by default. The thesis's GA (no elites) loses the best of a 60-bit genome to
# crossover and mutation: on route 1 + a line (1.4 x the minimum motion time, N = 51) seed 0 stops 1.4e-4
# above the exact split, seed 1 2.8e-6; with 2 elites 5.9e-10 and 7.0e-8.
CYCLE_ELITES = 2


def cycle_ga_config(n_moves: int, population: int = 100, max_generations: int = 300, tol: float = 1e-6,
                    converge_count: int = 96, elitism: int = CYCLE_ELITES, mutation_rate: float = 0.0025):
    """The thesis's GA settings for a genome of 2K - 1 genes of 20 bits (0.25 % of the bits mutated), with
    ``CYCLE_ELITES`` elites."""
    bits = GENE_BITS * (2 * n_moves - 1)
    return GAConfig(population=population, bits=bits, mutation_bits=int(round(mutation_rate * population * bits)),
                    tol=tol, max_generations=max_generations, elitism=elitism,
                    converge_count=min(converge_count, population), lo=0.0, hi=1.0)


def ga_cycle_energy(cycle: CycleEvaluator, total: float, floors, key, cfg=None) -> CycleEnergy:
    """Minimum cycle energy at motion time T by the binary GA over (m_1 .. m_K, K - 1 time fractions).

    floors: the moves' minimum-time answers (K MoveTime, e.g. ``CycleTime.moves``) or K lower bounds on tf
    (s); T below their sum is an answer, feasible False. cfg: ``cycle_ga_config(K, ...)`` (default)."""
    moves = list(floors) if all(isinstance(f, MoveTime) for f in floors) else None
    floors = np.asarray([f.tf for f in moves] if moves else floors, float)
    if total < floors.sum():
        return CycleEnergy("ga", False, float(total), float(floors.sum()), None, None, None)
    cfg = cycle_ga_config(cycle.n_moves) if cfg is None else cfg
    res = _ga_cycle(cycle.stacked, cycle.robot, key, jnp.asarray(floors), jnp.asarray(total, jnp.float64), cfg=cfg,
                    samples=cycle.samples, profile=cycle.profile)
    split = evaluate_split(cycle, np.asarray(res.index_m), np.asarray(res.tf))
    return CycleEnergy("ga", split.feasible, float(total), float(floors.sum()), split, None,
                       marginals(cycle, split, moves), res)
