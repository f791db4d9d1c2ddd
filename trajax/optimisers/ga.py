"""Binary genetic algorithm over the scalar trajectory parameter ``index_m`` (pure JAX).

Thesis section 3.1.1: a binary GA with a 20-bit genome decoded onto the
interval ``[lo, hi] = [35/24, 35/16]``, selection by roulette ("Ruleta Rusa")
on rank-based scores, one-point crossover, and mutation of 0.25 % of all bits
(``0.0025 * 100 individuals * 20 bits = 5`` bit flips per generation).
Thesis section 5.3: the run stops when the first 96 trajectories (the 96 best
of the current generation) differ by less than a millionth (``tol = 1e-6``).

Design (evosax/optax style):

* hyperparameters live in the frozen, hashable :class:`GAConfig`, registered as a *static* pytree (no
  leaves): it travels inside the state as compile-time data, so ``ask`` and ``tell`` take no config and
  ``jax.jit(ask)`` / ``jax.jit(tell)`` need no static arguments;
* the state is the NamedTuple pytree :class:`GAState`;
* operators (:func:`decode`, :func:`rank_scores`, :func:`roulette`,
  :func:`crossover`, :func:`mutate`, :func:`apply_elitism`) are module-level
  pure functions;
* ask/tell: ``state = init(key, cfg)``; then repeatedly ``genomes = ask(state, key)``,
  evaluate ``decode(genomes, cfg)`` with any batched fitness, ``state = tell(state, genomes, fitness)``.
  The first ``ask`` returns the initial population (drawn in ``init``); ``tell`` is deterministic;
* :func:`run` is the same algorithm as one ``lax.while_loop`` (:func:`evolve`, which takes a fitness of the
  genomes, so that a genome of several genes runs the same loop); :func:`make_runner` returns a
  :class:`Runner` whose extra objective arguments (e.g. the travel time ``tf``) and ``max_generations``
  are traced, so new values do not recompile.

Key threading (explicit, no key in the state): ``init(key)`` draws the initial bits from ``key``;
``ask(state, key)`` splits ``key`` into ``(k_sel, k_cross, k_mut)`` for roulette, crossover cuts and
mutation (unused on the first ask); :func:`run` ``(key)`` does ``key, k_init = split(key)``,
``init(k_init)``, then each generation ``key, k_gen = split(key)``, ``ask(state, k_gen)``. A Python loop
written the same way reproduces ``run`` bit for bit, provided the decoding and the objective are compiled
together as inside ``run`` (an eager ``decode`` may round the last bit of index_m differently)::

    fitness = jax.jit(lambda genomes: objective_fn(ga.decode(genomes, cfg), *args))
    key, k_init = jax.random.split(key)
    state = ga.init(k_init, cfg)
    genomes = ga.ask(state, k_init)                     # the initial population; key unused
    state = ga.tell(state, genomes, fitness(genomes))
    while not (state.converged or state.generation >= cfg.max_generations):
        key, k_gen = jax.random.split(key)
        genomes = ga.ask(state, k_gen)
        state = ga.tell(state, genomes, fitness(genomes))

The user objective is batched: ``objective_fn(index_m: f[P], *args) ->
(objective f[P], violation f[P])``; ``violation <= 0`` means feasible.  Any
individual whose objective or violation is NaN/Inf is treated as the worst
possible one (objective and violation both mapped to ``+inf``) before ranking,
so NaN never reaches the best-ever record or the history.

Odd populations are supported: ``ceil(P/2)`` pairs are drawn and the second
child of the last pair is dropped when ``P`` is odd.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Callable, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = [
    "GAConfig",
    "GAState",
    "GAResult",
    "validate_ga_config",
    "decode",
    "sanitize",
    "rank_order",
    "rank_scores",
    "roulette",
    "crossover_at",
    "crossover",
    "crossover_cuts",
    "mutate",
    "apply_elitism",
    "init",
    "ask",
    "tell",
    "result",
    "evolve",
    "run",
    "Runner",
    "make_runner",
]

ObjectiveFn = Callable[..., Tuple[jax.Array, jax.Array]]


class GAConfig(NamedTuple):
    """GA hyperparameters (frozen and hashable: pass as a static argument).

    Defaults follow thesis 3.1.1 / 5.3.

    population:      P, number of individuals (>= 2; odd allowed, see module doc).
    bits:            B, genome length (2..30); thesis: 20.
    mutation_bits:   bits flipped per generation over all P*B bits;
                     thesis: round(0.0025 * 100 * 20) = 5.  Not rescaled
                     automatically when ``population``/``bits`` change.
    tol:             convergence spread of the ``converge_count`` best
                     objectives (thesis 5.3: one millionth).
    max_generations: G, generation cap; also the length of the history arrays.
    elitism:         e, the e best of the old generation replace the e worst
                     (evaluated) children; 0 = purely generational (thesis).
    converge_count:  how many best individuals must agree (thesis: 96);
                     clamped to ``population``.
    lo, hi:          decode range of ``index_m`` (thesis: 35/24 .. 35/16).
    """

    population: int = 100
    bits: int = 20
    mutation_bits: int = 5
    tol: float = 1e-6
    max_generations: int = 200
    elitism: int = 0
    converge_count: int = 96
    lo: float = 35.0 / 24.0
    hi: float = 35.0 / 16.0


# A static pytree: no leaves, the whole config is compile-time data (hashable), so a state holding it can
# be passed to jit-ed functions and carried through lax loops.
jax.tree_util.register_static(GAConfig)


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def validate_ga_config(cfg: GAConfig) -> GAConfig:
    """Check ``cfg``; raise ``ValueError("ga.<field>: <what is wrong>")``. Returns ``cfg``."""
    if not isinstance(cfg, GAConfig):
        raise ValueError(f"ga: expected a GAConfig, got {type(cfg).__name__}")
    for name in ("population", "bits", "mutation_bits", "max_generations",
                 "elitism", "converge_count"):
        if not _is_int(getattr(cfg, name)):
            raise ValueError(f"ga.{name}: must be an integer, got {getattr(cfg, name)!r}")
    for name in ("tol", "lo", "hi"):
        v = getattr(cfg, name)
        if not _is_real(v) or not math.isfinite(float(v)):
            raise ValueError(f"ga.{name}: must be a finite real number, got {v!r}")
    if cfg.population < 2:
        raise ValueError(f"ga.population: must be >= 2, got {cfg.population}")
    if not 2 <= cfg.bits <= 30:
        raise ValueError(f"ga.bits: must be in 2..30, got {cfg.bits}")
    if cfg.tol <= 0:
        raise ValueError(f"ga.tol: must be > 0, got {cfg.tol}")
    if cfg.max_generations < 1:
        raise ValueError(f"ga.max_generations: must be >= 1, got {cfg.max_generations}")
    n_bits = cfg.population * cfg.bits
    if not 0 <= cfg.mutation_bits <= n_bits:
        raise ValueError(
            f"ga.mutation_bits: must be in 0..population*bits={n_bits}, got {cfg.mutation_bits}")
    if not 0 <= cfg.elitism < cfg.population:
        raise ValueError(
            f"ga.elitism: must be in 0..population-1={cfg.population - 1}, got {cfg.elitism}")
    if cfg.converge_count < 1:
        raise ValueError(f"ga.converge_count: must be >= 1, got {cfg.converge_count}")
    if not cfg.lo < cfg.hi:
        raise ValueError(f"ga.lo: must be < ga.hi, got lo={cfg.lo}, hi={cfg.hi}")
    return cfg


class GAState(NamedTuple):
    """GA state pytree (P = population, B = bits, G = max_generations; float = float64 under x64).

    After :func:`init` the population is drawn but not evaluated (``evaluations == 0``; objective,
    violation, best and histories are +inf); the first :func:`tell` evaluates it (generation 0), every
    later tell counts one generation.
    """

    bits: jax.Array            # [P, B] uint8 in {0, 1}; current population (MSB first)
    objective: jax.Array       # [P] float; sanitised (non-finite -> +inf); +inf before the first tell
    violation: jax.Array       # [P] float; sanitised (non-finite -> +inf); <= 0 feasible
    best_bits: jax.Array       # [B] uint8; best-ever genome (zeros before the first tell)
    best_index_m: jax.Array    # () float; decode(best_bits)
    best_objective: jax.Array  # () float; objective of best-ever
    best_violation: jax.Array  # () float; violation of best-ever
    generation: jax.Array      # () int32; generations bred and told (0 after init and after the first tell)
    converged: jax.Array       # () bool; thesis 5.3 stopping rule met by current population
    history_best: jax.Array    # [G] float; [g] = best-ever objective after generation g+1;
                               #   entries >= generation hold the last written value (NaN-free)
    history_mean: jax.Array    # [G] float; [g] = mean of finite objectives of generation g+1
                               #   (+inf if none finite); same fill rule
    evaluations: jax.Array     # () int32; individuals told so far (P per tell); 0 = nothing evaluated yet
    config: GAConfig           # static (no leaves): the settings, so ask/tell need no config argument


class GAResult(NamedTuple):
    """Result of :func:`run`.  Only the first ``generations`` history entries are
    meaningful (the rest repeat the last value)."""

    best_index_m: jax.Array    # () float64
    best_objective: jax.Array  # () float64
    best_violation: jax.Array  # () float64
    feasible: jax.Array        # () bool; best_violation <= 0
    generations: jax.Array     # () int32; generations run (excluding init)
    evaluations: jax.Array     # () int32
    converged: jax.Array       # () bool; stopped by the thesis 5.3 rule
    history_best: jax.Array    # [G] float64
    history_mean: jax.Array    # [G] float64
    state: GAState             # final state


# --------------------------------------------------------------------------- operators

def _float_dtype():
    return jnp.result_type(float)  # float64 under x64


def decode(bits: jax.Array, cfg: GAConfig) -> jax.Array:
    """Genome(s) ``[..., B]`` (most significant bit first) -> ``index_m [...]``.

    ``k = sum_j b_j 2^(B-1-j)``, ``t = k / (2^B - 1)``,
    ``index_m = lo (1 - t) + hi t`` (so all-zeros gives ``lo`` and all-ones
    gives ``hi`` exactly; equals ``lo + k (hi - lo) / (2^B - 1)``).  Thesis 3.1.1.
    """
    B = bits.shape[-1]
    dt = _float_dtype()
    weights = 2.0 ** jnp.arange(B - 1, -1, -1, dtype=dt)
    k = jnp.sum(bits.astype(dt) * weights, axis=-1)
    t = k / (2.0 ** B - 1.0)
    return cfg.lo * (1.0 - t) + cfg.hi * t


def sanitize(objective: jax.Array, violation: jax.Array) -> Tuple[jax.Array, jax.Array]:
    """Map individuals with a non-finite objective or violation to (+inf, +inf), i.e. worst."""
    dt = _float_dtype()
    objective = jnp.asarray(objective, dt)
    violation = jnp.asarray(violation, dt)
    bad = ~(jnp.isfinite(objective) & jnp.isfinite(violation))
    return jnp.where(bad, jnp.inf, objective), jnp.where(bad, jnp.inf, violation)


def rank_order(objective: jax.Array, violation: jax.Array) -> jax.Array:
    """Indices ``[P]`` from best to worst (lexicographic key).

    Feasible (``violation <= 0``) first, by objective ascending; then infeasible
    by violation ascending; non-finite entries last.  Ties keep index order.
    """
    objective, violation = sanitize(objective, violation)
    feasible = violation <= 0
    group = jnp.where(feasible, 0, 1)
    value = jnp.where(feasible, objective, violation)
    return jnp.lexsort((value, group))  # last key is primary


def rank_scores(objective: jax.Array, violation: jax.Array) -> jax.Array:
    """Rank-based selection scores ``[P]`` (sum 1): rank r (0 = best) scores ``(P - r)``."""
    P = objective.shape[0]
    order = rank_order(objective, violation)
    rank = jnp.zeros((P,), jnp.int32).at[order].set(jnp.arange(P, dtype=jnp.int32))
    dt = _float_dtype()
    return (P - rank).astype(dt) / (P * (P + 1) / 2.0)


def roulette(key: jax.Array, scores: jax.Array, n: int) -> jax.Array:
    """Roulette ("Ruleta Rusa", thesis 3.1.1): ``n`` indices ``[n] int`` drawn with
    probability ∝ ``scores [P]`` (inverse CDF of one uniform draw; zero scores never drawn)."""
    cdf = jnp.cumsum(scores)
    u = jax.random.uniform(key, (n,), dtype=cdf.dtype) * cdf[-1]
    idx = jnp.searchsorted(cdf, u, side="right")  # first i with cdf[i] > u
    return jnp.minimum(idx, scores.shape[0] - 1).astype(jnp.int32)


def crossover_at(parent1: jax.Array, parent2: jax.Array, cut) -> Tuple[jax.Array, jax.Array]:
    """One-point crossover at ``cut`` on genomes ``[B]``:
    ``child1 = p1[:cut] ++ p2[cut:]``, ``child2 = p2[:cut] ++ p1[cut:]``."""
    mask = jnp.arange(parent1.shape[-1]) < cut
    return jnp.where(mask, parent1, parent2), jnp.where(mask, parent2, parent1)


def crossover_cuts(key: jax.Array, n: int, B: int) -> jax.Array:
    """``n`` one-point crossover cuts ``[n] int32``, uniform in ``1..B-1``."""
    u = jax.random.uniform(key, (n,), dtype=_float_dtype())
    return jnp.clip(1 + jnp.floor(u * (B - 1)).astype(jnp.int32), 1, B - 1)


def crossover(key: jax.Array, parent1: jax.Array, parent2: jax.Array) -> Tuple[jax.Array, jax.Array]:
    """One-point crossover (thesis 3.1.1) with the cut uniform in ``1..B-1``; genomes ``[B]``."""
    cut = crossover_cuts(key, 1, parent1.shape[-1])[0]
    return crossover_at(parent1, parent2, cut)


def mutate(key: jax.Array, bits: jax.Array, n_flip: int) -> jax.Array:
    """Flip exactly ``n_flip`` (static int) distinct bits chosen uniformly among all
    ``P*B`` bits of ``bits [P, B]`` (thesis 3.1.1: 0.25 % = 5 of 2000)."""
    if n_flip == 0:
        return bits
    flat = bits.reshape(-1)
    # the n_flip largest of P*B iid uniforms: a uniformly random n_flip-subset
    idx = largest_indices(jax.random.uniform(key, flat.shape, dtype=_float_dtype()), n_flip)
    flat = flat.at[idx].set((flat[idx] == 0).astype(flat.dtype))  # uint8 or bool
    return flat.reshape(bits.shape)


def largest_indices(x: jax.Array, k: int) -> jax.Array:
    """Indices ``[k] int32`` of the k (static) largest entries of ``x [n]`` (finite), largest first, ties to
    the lower index: ``lax.top_k(x, k)[1]``, by k passes of argmax. XLA's CPU top_k sorts the whole array:
    0.32 ms for the 2,000 bits of a thesis population against 0.02 ms here, most of a GA generation's own
    cost."""
    def take(i, carry):
        rest, idx = carry
        j = jnp.argmax(rest).astype(jnp.int32)  # the first of the largest
        return rest.at[j].set(-jnp.inf), idx.at[i].set(j)
    return lax.fori_loop(0, k, take, (x, jnp.zeros((k,), jnp.int32)))[1]


def apply_elitism(old_bits, old_objective, old_violation,
                  new_bits, new_objective, new_violation, n_elite: int):
    """The ``n_elite`` (static) best old individuals replace the ``n_elite`` worst new ones.

    Works on evaluated populations so no re-evaluation is needed.  Returns
    ``(bits [P,B], objective [P], violation [P])``.
    """
    if n_elite == 0:
        return new_bits, new_objective, new_violation
    P = new_bits.shape[0]
    elite = rank_order(old_objective, old_violation)[:n_elite]
    worst = rank_order(new_objective, new_violation)[P - n_elite:]
    return (new_bits.at[worst].set(old_bits[elite]),
            new_objective.at[worst].set(old_objective[elite]),
            new_violation.at[worst].set(old_violation[elite]))


# --------------------------------------------------------------------------- ask / tell

def _fitness(fitness, P: int):
    """(objective, violation) of any shape broadcastable to [P] -> sanitised float [P] each."""
    obj, viol = fitness
    obj = jnp.broadcast_to(jnp.asarray(obj, _float_dtype()), (P,))
    viol = jnp.broadcast_to(jnp.asarray(viol, _float_dtype()), (P,))
    return sanitize(obj, viol)


def _better(obj_a, viol_a, obj_b, viol_b):
    """True where a is strictly better than b (feasibility first, then objective;
    among infeasible, smaller violation)."""
    fa, fb = viol_a <= 0, viol_b <= 0
    return (fa & ~fb) | (fa & fb & (obj_a < obj_b)) | (~fa & ~fb & (viol_a < viol_b))


def _population_summary(bits, obj, viol, cfg: GAConfig):
    """(order, converged, mean of finite objectives) of a sanitised population."""
    order = rank_order(obj, viol)
    c = min(cfg.converge_count, cfg.population)
    top = order[:c]
    top_obj = obj[top]
    spread = jnp.max(top_obj) - jnp.min(top_obj)
    converged = jnp.all(viol[top] <= 0) & (spread < cfg.tol)
    finite = jnp.isfinite(obj)
    n_finite = jnp.sum(finite)
    mean = jnp.where(n_finite > 0,
                     jnp.sum(jnp.where(finite, obj, 0.0)) / jnp.maximum(n_finite, 1),
                     jnp.inf)
    return order, converged, mean


def init(key: jax.Array, params: GAConfig) -> GAState:
    """A new GA: the initial population ``[P, B]`` uniform random bits drawn from ``key``, NOT evaluated.

    params: the :class:`GAConfig` (validated here; it travels in the state as static data).
    The first :func:`ask` returns this population; the first :func:`tell` records its fitness.
    """
    cfg = validate_ga_config(params)
    return fresh_state(key, cfg, decode(jnp.zeros((cfg.bits,), jnp.uint8), cfg))


def fresh_state(key: jax.Array, cfg: GAConfig, best_index_m) -> GAState:
    """The state of :func:`init` for an already checked ``cfg``: ``[P, B]`` uniform random bits from ``key``,
    nothing evaluated, ``best_index_m`` as given. A genome of several genes (``trajax.cycle.ga``: B may exceed
    the 30 bits of one decoded index_m) starts here with ``best_index_m`` unused, and runs in :func:`evolve`."""
    P, B, G = cfg.population, cfg.bits, cfg.max_generations
    dt = _float_dtype()
    bits = jax.random.bernoulli(key, 0.5, (P, B)).astype(jnp.uint8)
    inf = jnp.asarray(jnp.inf, dt)
    return GAState(
        bits=bits, objective=jnp.full((P,), jnp.inf, dt), violation=jnp.full((P,), jnp.inf, dt),
        best_bits=jnp.zeros((B,), jnp.uint8), best_index_m=jnp.asarray(best_index_m, dt), best_objective=inf,
        best_violation=inf, generation=jnp.zeros((), jnp.int32), converged=jnp.zeros((), bool),
        history_best=jnp.full((G,), jnp.inf, dt), history_mean=jnp.full((G,), jnp.inf, dt),
        evaluations=jnp.zeros((), jnp.int32), config=cfg,
    )


def _breed(state: GAState, key: jax.Array) -> jax.Array:
    """Children ``[P, B]`` of an evaluated population: rank scores, roulette of ``ceil(P/2)`` pairs,
    one-point crossover per pair, mutation of ``mutation_bits`` bits (thesis 3.1.1).
    ``key`` -> ``(k_sel, k_cross, k_mut) = split(key, 3)``."""
    cfg = state.config
    P, B = cfg.population, cfg.bits
    k_sel, k_cross, k_mut = jax.random.split(key, 3)
    n_pairs = (P + 1) // 2
    scores = rank_scores(state.objective, state.violation)
    parents = roulette(k_sel, scores, 2 * n_pairs).reshape(n_pairs, 2)
    p1, p2 = state.bits[parents[:, 0]], state.bits[parents[:, 1]]
    cuts = crossover_cuts(k_cross, n_pairs, B)  # one cut per pair, as crossover() draws it
    c1, c2 = jax.vmap(crossover_at)(p1, p2, cuts)
    children = jnp.stack([c1, c2], axis=1).reshape(2 * n_pairs, B)[:P]
    return mutate(k_mut, children, cfg.mutation_bits)


def _tell_first(state: GAState, genomes, obj, viol) -> GAState:
    """Record the initial population's (sanitised) fitness: best, history, convergence; generation stays 0."""
    cfg = state.config
    order, converged, mean = _population_summary(genomes, obj, viol, cfg)
    b = order[0]
    dt = _float_dtype()
    G = cfg.max_generations
    return GAState(
        bits=genomes, objective=obj, violation=viol,
        best_bits=genomes[b], best_index_m=decode(genomes[b], cfg),
        best_objective=obj[b], best_violation=viol[b],
        generation=jnp.zeros((), jnp.int32), converged=converged,
        history_best=jnp.full((G,), obj[b], dt),
        history_mean=jnp.full((G,), mean, dt),
        evaluations=jnp.asarray(cfg.population, jnp.int32), config=cfg,
    )


def _tell_next(state: GAState, children, obj, viol) -> GAState:
    """Generational replacement by the evaluated children (optional elitism), best-ever, history, the thesis
    5.3 convergence flag; generation + 1."""
    cfg = state.config
    bits, obj, viol = apply_elitism(state.bits, state.objective, state.violation,
                                    children, obj, viol, cfg.elitism)
    order, converged, mean = _population_summary(bits, obj, viol, cfg)

    b = order[0]
    improved = _better(obj[b], viol[b], state.best_objective, state.best_violation)
    best_bits = jnp.where(improved, bits[b], state.best_bits)
    best_obj = jnp.where(improved, obj[b], state.best_objective)
    best_viol = jnp.where(improved, viol[b], state.best_violation)

    g = state.generation
    tail = jnp.arange(cfg.max_generations) >= g
    return GAState(
        bits=bits, objective=obj, violation=viol,
        best_bits=best_bits, best_index_m=decode(best_bits, cfg),
        best_objective=best_obj, best_violation=best_viol,
        generation=g + 1, converged=converged,
        history_best=jnp.where(tail, best_obj, state.history_best),
        history_mean=jnp.where(tail, mean, state.history_mean),
        evaluations=state.evaluations + cfg.population, config=cfg,
    )


def ask(state: GAState, key: jax.Array) -> jax.Array:
    """The next population to evaluate, genomes ``[P, B]`` uint8 (decode them with :func:`decode`).

    Before the first :func:`tell` (``state.evaluations == 0``): the initial population drawn by :func:`init`
    (``key`` unused). Afterwards: the children of the current population (rank-based roulette, one-point
    crossover, mutation; thesis 3.1.1), with ``k_sel, k_cross, k_mut = jax.random.split(key, 3)``.
    Pure and jit-able (the branch is a ``lax.cond`` on the traced counter); the state is not changed.
    """
    return lax.cond(state.evaluations > 0, _breed, lambda s, k: s.bits, state, key)


def tell(state: GAState, genomes: jax.Array, fitness: Tuple[jax.Array, jax.Array]) -> GAState:
    """Record the fitness of ``genomes [P, B]`` (the last :func:`ask`'s answer) and return the new state.

    fitness: ``(objective [P], violation [P])``, ``violation <= 0`` feasible; non-finite entries are mapped
    to the worst (+inf, +inf). The first tell records the initial population (generation 0); every later
    one replaces the population by the children (with ``elitism`` best parents kept), updates the best-ever
    individual, the histories and the thesis 5.3 convergence flag, and counts one generation.
    Deterministic (no key); jit-able.
    """
    obj, viol = _fitness(fitness, state.config.population)
    return lax.cond(state.evaluations > 0, _tell_next, _tell_first, state, genomes, obj, viol)


def result(state: GAState) -> GAResult:
    """The :class:`GAResult` view of a state."""
    return GAResult(
        best_index_m=state.best_index_m,
        best_objective=state.best_objective,
        best_violation=state.best_violation,
        feasible=state.best_violation <= 0,
        generations=state.generation,
        evaluations=state.evaluations,
        converged=state.converged,
        history_best=state.history_best,
        history_mean=state.history_mean,
        state=state,
    )


# --------------------------------------------------------------------------- the compiled runner

def evolve(state: GAState, key: jax.Array, fitness: Callable, max_generations=None) -> GAState:
    """The GA's loop from the state of :func:`init` (nothing evaluated yet): the initial population told,
    then ask / evaluate / tell in one ``lax.while_loop`` until the thesis 5.3 rule holds (the
    ``converge_count`` best agree to ``tol``) or after ``max_generations`` generations.

    fitness: ``genomes [P, B] uint8 -> (objective [P], violation [P])``, batched; the decoding is the
    caller's, so a genome of several genes (``trajax.cycle.ga``) runs the same loop as :func:`run`.
    max_generations: None -> ``state.config.max_generations``; else an int or a traced int (not clamped here).
    Keys: per generation ``key, k_gen = split(key)`` and ``ask(state, k_gen)``. The first-tell branch is
    resolved statically (the initial evaluation is before the loop), so the compiled program holds one breed
    and one replacement. jit-able with ``fitness`` static.
    """
    cfg = state.config
    limit = cfg.max_generations if max_generations is None else max_generations

    def evaluate(genomes):
        return _fitness(fitness(genomes), cfg.population)

    state = _tell_first(state, state.bits, *evaluate(state.bits))

    def cond(carry):
        s, _ = carry
        return (~s.converged) & (s.generation < limit)

    def body(carry):
        s, k = carry
        k, k_gen = jax.random.split(k)
        children = _breed(s, k_gen)
        return _tell_next(s, children, *evaluate(children)), k

    state, _ = lax.while_loop(cond, body, (state, key))
    return state


def run(key: jax.Array, objective_fn: ObjectiveFn, cfg: GAConfig,
        max_generations=None, args: tuple = ()) -> GAResult:
    """Whole GA run: :func:`init`, then ask / evaluate / tell in one ``lax.while_loop`` (:func:`evolve`) until
    the thesis 5.3 rule holds (the ``converge_count`` best agree to ``tol``) or after ``max_generations``
    generations.

    objective_fn: ``(index_m [P], *args) -> (objective [P], violation [P])``, batched.
    max_generations: None -> ``cfg.max_generations``; may be a traced int, clamped to
    ``[0, cfg.max_generations]`` (the history length).
    Keys: ``key, k_init = split(key)``; ``init(k_init, cfg)``; then per generation
    ``key, k_gen = split(key)`` and ``ask(state, k_gen)``. The same keys in a Python loop of
    :func:`ask` / :func:`tell` give the same bits. jit-able with ``objective_fn`` and ``cfg`` static;
    ``args`` are traced.
    """
    validate_ga_config(cfg)
    if max_generations is None:
        limit = jnp.asarray(cfg.max_generations, jnp.int32)
    else:
        limit = jnp.clip(jnp.asarray(max_generations, jnp.int32), 0, cfg.max_generations)
    args = tuple(args)
    key, k_init = jax.random.split(key)
    state = evolve(init(k_init, cfg), key, lambda genomes: objective_fn(decode(genomes, cfg), *args), limit)
    return result(state)


_run_jit = jax.jit(run, static_argnums=(1, 2))


@dataclasses.dataclass(frozen=True)
class Runner:
    """A compiled GA for one objective and configuration:
    ``runner(key, *objective_args, max_generations=None) -> GAResult``.

    The objective arguments (e.g. the travel time ``tf``) and ``max_generations`` are traced, so new
    values do not recompile (new shapes or dtypes do). Runners of the same ``objective_fn`` object and
    config share one compiled program (a module-level ``jax.jit`` of :func:`run`).
    """

    objective_fn: ObjectiveFn
    config: GAConfig

    def __call__(self, key, *objective_args, max_generations: Optional[int] = None) -> GAResult:
        mg = self.config.max_generations if max_generations is None else max_generations
        return _run_jit(key, self.objective_fn, self.config, jnp.asarray(mg, jnp.int32),
                        tuple(objective_args))


def make_runner(objective_fn: ObjectiveFn, cfg: GAConfig) -> Runner:
    """The :class:`Runner` of ``objective_fn`` with settings ``cfg`` (validated here)."""
    return Runner(objective_fn, validate_ga_config(cfg))
