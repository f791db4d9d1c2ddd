"""Tests for the binary GA (trajax.optimisers.ga) and the tf bisection (trajax.optimisers.bisection).

Speed: XLA compiles of a GA run cost seconds on CPU, so every GA test uses one
objective family with traced parameters and only three compiled runners.
Compiles are counted publicly: ``family`` bumps ``TRACES`` each time it is traced.

Bit-identity: ``tests/data/ga_pins.json`` holds the results of the GA before the ask/tell
refactor (float.hex); ``run``, the runners and a Python loop of ask/tell must reproduce them.

Accuracy: the thesis GA (plain binary coding, linear-rank roulette, 5
flips/generation, stop when the 96 best agree) often stalls at a Hamming cliff
a few hundred grid steps (~1e-4) from an interior optimum, so interior
tolerances are sized to the stopping rule (objective spread 1e-6 -> |x - c| ~
1e-3) and grid-level precision is asserted for the best of several seeds.
"""
import importlib.util
import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.optimisers import ga
from trajax.optimisers.bisection import BisectionResult, bisect_min_time

CFG = ga.GAConfig()
GRID = (CFG.hi - CFG.lo) / (2**CFG.bits - 1)
SEEDS = range(8)
TRACES = [0]


def family(x, a, b, c, lb, nan_above):
    """objective a (x - c)^2 + b x (NaN where x > nan_above); violation lb - x."""
    TRACES[0] += 1  # Python side effect: runs once per trace
    obj = a * (x - c) ** 2 + b * x
    return jnp.where(x > nan_above, jnp.nan, obj), lb - x


def params(a=0.0, b=0.0, c=0.0, lb=0.0, nan_above=10.0):
    return a, b, c, lb, nan_above


QUAD = params(a=1.0, c=1.8)           # interior minimum at 1.8
LOW = params(b=1.0)                   # minimum at lo
HIGH = params(b=-1.0)                 # minimum at hi
CON = params(b=1.0, lb=1.7)           # minimum x subject to x >= 1.7

RUN = ga.make_runner(family, CFG)                                   # thesis defaults
RUN_ELITE = ga.make_runner(family, CFG._replace(elitism=1))
SMALL = ga.GAConfig(population=11, bits=12, mutation_bits=1, max_generations=30,
                    converge_count=10, elitism=1)                   # odd population
RUN_SMALL = ga.make_runner(family, SMALL)
MUTATE = jax.jit(ga.mutate, static_argnums=2)


def key(s):
    return jax.random.PRNGKey(s)


# ----------------------------------------------------------------- config

@pytest.mark.parametrize(
    "field, value",
    [("population", 1), ("bits", 1), ("bits", 31), ("tol", 0.0), ("max_generations", 0),
     ("mutation_bits", -1), ("mutation_bits", 2001), ("elitism", -1), ("elitism", 100),
     ("lo", 3.0), ("converge_count", 0), ("population", 10.0)],
)
def test_validate_names_field(field, value):
    with pytest.raises(ValueError, match=rf"^ga\.{field}:"):
        ga.validate_ga_config(CFG._replace(**{field: value}))


def test_default_config_is_thesis():
    assert ga.validate_ga_config(CFG) is CFG
    assert CFG.mutation_bits == round(0.0025 * CFG.population * CFG.bits) == 5
    hash(CFG)


# ----------------------------------------------------------------- operators

def test_decode_ends_and_middle():
    B = CFG.bits
    assert float(ga.decode(jnp.zeros(B, jnp.uint8), CFG)) == CFG.lo
    assert float(ga.decode(jnp.ones(B, jnp.uint8), CFG)) == CFG.hi
    mid = jnp.zeros(B, jnp.uint8).at[0].set(1)  # k = 2^(B-1)
    expect = CFG.lo + 2 ** (B - 1) * (CFG.hi - CFG.lo) / (2**B - 1)
    assert math.isclose(float(ga.decode(mid, CFG)), expect, rel_tol=0, abs_tol=1e-15)
    low = jnp.zeros(B, jnp.uint8).at[-1].set(1)  # k = 1: one grid step
    assert math.isclose(float(ga.decode(low, CFG)) - CFG.lo, GRID, rel_tol=1e-9)
    batch = jnp.stack([jnp.zeros(B, jnp.uint8), jnp.ones(B, jnp.uint8)])
    assert ga.decode(batch, CFG).shape == (2,)


def test_crossover_at_known_cut():
    p1 = jnp.array([1, 1, 1, 1, 1, 1], jnp.uint8)
    p2 = jnp.array([0, 0, 0, 0, 0, 0], jnp.uint8)
    c1, c2 = ga.crossover_at(p1, p2, 2)
    np.testing.assert_array_equal(c1, [1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(c2, [0, 0, 1, 1, 1, 1])


def test_crossover_random_cut_range():
    B = 8
    p1, p2 = jnp.zeros(B, jnp.uint8), jnp.ones(B, jnp.uint8)
    keys = jax.random.split(key(0), 2000)
    c1, c2 = jax.vmap(ga.crossover, in_axes=(0, None, None))(keys, p1, p2)
    cuts = np.asarray(B - c1.sum(axis=1))  # child1 = zeros[:c] ++ ones[c:]
    assert cuts.min() == 1 and cuts.max() == B - 1
    assert set(np.unique(cuts)) == set(range(1, B))
    np.testing.assert_array_equal(np.asarray(c1) + np.asarray(c2), 1)


def test_mutate_flips_exactly_n():
    bits = jax.random.bernoulli(key(1), 0.5, (100, 20)).astype(jnp.uint8)
    for n in (0, 1, 5, 37):
        for s in range(5):
            out = MUTATE(key(s), bits, n)
            assert out.dtype == bits.dtype and out.shape == bits.shape
            assert int(jnp.sum(out != bits)) == n
    assert int(jnp.sum(MUTATE(key(0), bits, 2000) != bits)) == 2000


def test_largest_indices_are_top_k():
    """The mutation's choice of bits: lax.top_k's indices (largest first, ties to the lower index)."""
    top = jax.jit(lambda x: jax.lax.top_k(x, 5)[1])
    mine = jax.jit(lambda x: ga.largest_indices(x, 5))
    for s in range(20):
        x = jax.random.uniform(key(s), (2000,), dtype=jnp.float64)
        np.testing.assert_array_equal(mine(x), top(x))
    ties = jnp.asarray([0.5, 0.9, 0.9, 0.1, 0.9, 0.5, 0.2], jnp.float64)
    np.testing.assert_array_equal(mine(ties), [1, 2, 4, 0, 5])
    np.testing.assert_array_equal(mine(ties), top(ties))


def test_roulette_frequencies():
    scores = ga.rank_scores(jnp.array([3.0, 1.0, 4.0, 2.0, 0.0]), jnp.zeros(5))
    n = 200_000
    idx = ga.roulette(key(3), scores, n)
    freq = np.bincount(np.asarray(idx), minlength=5) / n
    np.testing.assert_allclose(freq, np.asarray(scores), atol=0.005)


def test_rank_scores_order():
    obj = jnp.array([5.0, 1.0, 2.0, 0.0, jnp.nan, -1.0])
    viol = jnp.array([0.0, 0.0, 0.5, 0.1, 0.0, jnp.inf])
    # feasible: 1 (1.0), 0 (5.0); infeasible by violation: 3 (0.1), 2 (0.5); non-finite: 4, 5
    order = np.asarray(ga.rank_order(obj, viol))
    np.testing.assert_array_equal(order[:4], [1, 0, 3, 2])
    assert set(order[4:]) == {4, 5}
    scores = np.asarray(ga.rank_scores(obj, viol))
    P = 6
    assert math.isclose(scores.sum(), 1.0)
    np.testing.assert_allclose(scores[order], (P - np.arange(P)) / (P * (P + 1) / 2))
    # NaN objective of a feasible individual is worst among feasible/finite ones
    s2 = np.asarray(ga.rank_scores(jnp.array([1.0, jnp.nan, 2.0]), jnp.zeros(3)))
    assert s2[1] == s2.min() and s2[0] == s2.max()


def test_elitism_keeps_best():
    old_bits = jnp.arange(4, dtype=jnp.uint8)[:, None] * jnp.ones((1, 3), jnp.uint8)
    new_bits = old_bits + 10
    b, o, v = ga.apply_elitism(old_bits, jnp.array([3.0, 0.0, 2.0, 1.0]), jnp.zeros(4),
                               new_bits, jnp.array([5.0, 6.0, 7.0, 4.0]), jnp.zeros(4), 2)
    np.testing.assert_array_equal(o, [5.0, 0.0, 1.0, 4.0])  # worst new (7, 6) replaced by best old (0, 1)
    np.testing.assert_array_equal(b[:, 0], [10, 1, 3, 13])


# ----------------------------------------------------------------- GA runs

def test_interior_minimum():
    errs = []
    for s in SEEDS:
        res = RUN(key(s), *QUAD)
        assert bool(res.converged) and bool(res.feasible)
        assert 0 < int(res.generations) < CFG.max_generations
        assert int(res.evaluations) == CFG.population * (int(res.generations) + 1)
        errs.append(abs(float(res.best_index_m) - 1.8))
        hb = np.asarray(res.history_best)
        assert np.all(np.isfinite(hb)) and np.all(np.diff(hb) <= 0)  # best-ever is monotone
        assert hb[-1] == float(res.best_objective)
        assert np.all(np.isfinite(res.history_mean))
    assert max(errs) <= 1e-3            # resolution implied by the thesis stopping rule
    assert min(errs) <= 5 * GRID        # the search does reach the grid optimum


def test_minimum_at_range_ends():
    # lo = all zeros and hi = all ones have no Hamming cliff; the stopping rule
    # can still fire on a clone population one bit off (seen: 32 steps), so
    # require grid-exact ends for most seeds and near-exact for all.
    exact = 0
    for s in SEEDS:
        for run, p, end in ((RUN, LOW, CFG.lo), (RUN_ELITE, LOW, CFG.lo), (RUN_ELITE, HIGH, CFG.hi)):
            err = abs(float(run(key(s), *p).best_index_m) - end)
            assert err <= 64 * GRID
            exact += err <= GRID * (1 + 1e-9)
    assert exact >= 3 * len(SEEDS) - 2
    assert float(RUN_ELITE(key(0), *LOW).best_index_m) == CFG.lo  # exactly, not just close


def test_constrained():
    xs = []
    for s in SEEDS:
        res = RUN(key(s), *CON)
        assert bool(res.feasible) and float(res.best_violation) <= 0
        xs.append(float(res.best_index_m))
    assert min(xs) >= 1.7 and max(xs) <= 1.72
    assert min(xs) - 1.7 <= 1e-3


def test_determinism_and_seeds():
    a, b = RUN_ELITE(key(5), *LOW), RUN_ELITE(key(5), *LOW)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(x, y)
    c = RUN_ELITE(key(6), *LOW)
    assert not np.array_equal(a.history_mean, c.history_mean)
    assert float(a.best_index_m) == float(c.best_index_m) == CFG.lo


def test_no_retrace_for_new_args_and_max_generations():
    RUN(key(0), *QUAD)
    n = TRACES[0]
    r1 = RUN(key(0), *params(a=1.0, c=1.9))
    r2 = RUN(key(0), *params(a=1.0, c=1.6), max_generations=3)
    assert TRACES[0] == n  # one trace (hence one compile) serves new objective values and generation caps
    again = ga.make_runner(family, CFG)  # same function and config: the same compiled program
    again(key(1), *QUAD)
    assert TRACES[0] == n and again == RUN and again.config is CFG
    assert abs(float(r1.best_index_m) - 1.9) <= 1e-3
    assert int(r2.generations) == 3 and int(r2.evaluations) == 4 * CFG.population


def test_non_finite_objective_is_worst_and_never_leaks():
    res = RUN(key(0), *params(a=1.0, c=1.9, nan_above=2.0))  # NaN for x > 2
    assert bool(res.feasible) and abs(float(res.best_index_m) - 1.9) <= 1e-3
    assert np.all(np.isfinite(res.history_best)) and np.all(np.isfinite(res.history_mean))
    bad = RUN_SMALL(key(0), *params(b=1.0, nan_above=0.0))  # NaN everywhere
    assert not bool(bad.feasible) and not bool(bad.converged)
    assert int(bad.generations) == SMALL.max_generations
    assert not np.any(np.isnan(bad.history_best)) and not np.any(np.isnan(bad.history_mean))
    assert not math.isnan(float(bad.best_objective))


def test_odd_population_and_elitism_monotone():
    # same key + growing generation budget == stepping one generation at a time
    prev = np.inf
    for g in range(0, 12):
        st = RUN_SMALL(key(2), *LOW, max_generations=g).state
        assert st.bits.shape == (11, 12) and st.bits.dtype == jnp.uint8
        assert st.history_best.shape == (SMALL.max_generations,)
        gen = int(st.generation)
        assert gen == g or (gen < g and bool(st.converged))
        assert int(st.evaluations) == 11 * (gen + 1)
        cur = float(jnp.min(st.objective))
        assert cur <= prev  # the elite survives
        prev = cur


def test_run_is_jittable_with_static_fn_and_cfg():
    run = jax.jit(ga.run, static_argnums=(1, 2))
    a = run(key(3), family, SMALL, 5, LOW)
    b = RUN_SMALL(key(3), *LOW, max_generations=5)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(x, y)


# ----------------------------------------------------------------- ask / tell and pinned results

_spec = importlib.util.spec_from_file_location("ga_pins", Path(__file__).parent / "data" / "ga_pins.py")
PINS_MODULE = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(PINS_MODULE)
PINS = json.loads(PINS_MODULE.PINS.read_text())


@pytest.mark.parametrize("name", sorted(PINS_MODULE.FAMILY_CASES))
def test_runner_reproduces_pinned_results(name):
    assert PINS_MODULE.outcome(PINS_MODULE.run_family_case(name)) == PINS[name]


@pytest.mark.parametrize("name", sorted(PINS_MODULE.TRAJECTORY_CASES))
def test_trajectory_search_reproduces_pinned_results(name):
    assert PINS_MODULE.outcome(PINS_MODULE.run_trajectory_case(name)) == PINS[name]


ASK = jax.jit(ga.ask)
TELL = jax.jit(ga.tell)


def _ask_tell_loop(seed, cfg, fitness, max_generations):
    """The GA driven from Python with run's key threading (see the ga module docstring)."""
    k = key(seed)
    k, k_init = jax.random.split(k)
    state = ga.init(k_init, cfg)
    genomes = ASK(state, k_init)
    state = TELL(state, genomes, fitness(genomes))
    while not bool(state.converged) and int(state.generation) < max_generations:
        k, k_gen = jax.random.split(k)
        genomes = ASK(state, k_gen)
        state = TELL(state, genomes, fitness(genomes))
    return state


@pytest.mark.parametrize("name", ["quad_seed0", "small_low_seed2_g7"])
def test_ask_tell_loop_reproduces_run(name):
    overrides, p, seed, mg = PINS_MODULE.FAMILY_CASES[name]
    cfg = CFG._replace(**overrides)
    # decode and objective compiled together, as inside run (eager decoding rounds differently)
    fitness = jax.jit(lambda g: PINS_MODULE.family(ga.decode(g, cfg), *p))
    state = _ask_tell_loop(seed, cfg, fitness, cfg.max_generations if mg is None else mg)
    assert PINS_MODULE.outcome(ga.result(state)) == PINS[name]


def test_evolve_over_several_genes_is_the_ask_tell_loop():
    """``evolve`` takes a fitness of the genomes, so a genome of several genes past ``decode``'s 30 bits (the
    cycle's GA: 2K - 1 genes of 20 bits, ``trajax.cycle.ga``) runs the loop of ``run``: here two genes, and
    the same state as ask / tell driven from Python with run's key threading."""
    cfg = SMALL._replace(bits=40, mutation_bits=2)

    def fitness(genomes):  # two 20-bit genes k; exact in float64 (no rounding for the compiler to move)
        k = jnp.sum(genomes.reshape(-1, 2, 20) * 2.0 ** jnp.arange(19, -1, -1), axis=-1)
        return jnp.abs(k[:, 0] - 3e5) + jnp.abs(k[:, 1] - 7e5), 2e5 - k[:, 0]

    k, k_init = jax.random.split(key(5))
    got = jax.jit(lambda a, b: ga.evolve(ga.fresh_state(a, cfg, jnp.inf), b, fitness))(k_init, k)
    state, fit = ga.fresh_state(k_init, cfg, jnp.inf), jax.jit(fitness)
    genomes = ASK(state, k_init)
    state = TELL(state, genomes, fit(genomes))
    while not bool(state.converged) and int(state.generation) < cfg.max_generations:
        k, k_gen = jax.random.split(k)
        genomes = ASK(state, k_gen)
        state = TELL(state, genomes, fit(genomes))
    assert int(got.generation) >= 1 and float(got.best_violation) <= 0
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(state)):
        np.testing.assert_array_equal(a, b)


def test_init_does_not_evaluate_and_ask_is_pure():
    state = ga.init(key(4), SMALL)
    assert int(state.evaluations) == 0 and int(state.generation) == 0 and not bool(state.converged)
    assert np.all(np.isinf(state.objective)) and np.isinf(float(state.best_objective))
    first = ASK(state, key(99))
    np.testing.assert_array_equal(first, state.bits)            # the initial population; key unused
    np.testing.assert_array_equal(ASK(state, key(0)), first)
    told = TELL(state, first, (jnp.arange(11.0), jnp.zeros(11)))
    assert int(told.evaluations) == 11 and int(told.generation) == 0
    assert float(told.best_objective) == 0.0 and float(told.history_best[-1]) == 0.0
    children = ASK(told, key(1))
    assert children.shape == (11, 12) and children.dtype == jnp.uint8
    np.testing.assert_array_equal(ASK(told, key(1)), children)  # same key, same children
    assert not np.array_equal(ASK(told, key(2)), children)
    nxt = TELL(told, children, (jnp.full(11, 5.0), jnp.zeros(11)))
    assert int(nxt.generation) == 1 and int(nxt.evaluations) == 22
    assert float(nxt.best_objective) == 0.0  # best-ever kept; elitism 1 keeps the parent's best
    assert float(jnp.min(nxt.objective)) == 0.0


def test_ask_tell_under_scan():
    """The state is a pytree with the config as static data: ask/tell run inside lax.scan from init."""
    cfg = SMALL._replace(converge_count=11, tol=1e-300)  # never converges: all 8 generations count

    def fitness(g):
        x = ga.decode(g, cfg)
        return (x - 1.9) ** 2, jnp.zeros_like(x)

    def body(state, k):
        genomes = ga.ask(state, k)
        return ga.tell(state, genomes, fitness(genomes)), state.best_objective

    state, best = jax.jit(lambda s, ks: jax.lax.scan(body, s, ks))(ga.init(key(0), cfg), jax.random.split(key(1), 9))
    assert int(state.generation) == 8 and int(state.evaluations) == 9 * 11
    assert np.all(np.diff(np.asarray(best)[1:]) <= 0)
    assert float(state.best_objective) == float(state.history_best[-1])


def test_ask_tell_with_numpy_fitness_finds_exhaustive_optimum():
    """Any batched fitness: a NumPy function (not traceable) drives the GA from Python. Oracle: the
    exhaustive minimum over all 2^12 genomes of the same grid."""
    cfg = ga.GAConfig(population=40, bits=12, mutation_bits=2, max_generations=60, converge_count=30,
                      elitism=1, tol=1e-9)

    def fitness_np(x):
        x = np.asarray(x)
        return np.abs(np.sin(7.0 * x)) + 0.1 * x, np.zeros_like(x)  # minima at multiples of pi/7

    grid = np.asarray(ga.decode(jnp.asarray(((np.arange(2**12)[:, None] >> np.arange(11, -1, -1)) & 1),
                                            jnp.uint8), cfg))
    oracle = np.min(fitness_np(grid)[0])
    best = []
    for seed in range(4):
        k = key(seed)
        k, k_init = jax.random.split(k)
        state = ga.init(k_init, cfg)
        genomes = ASK(state, k_init)
        while True:
            state = TELL(state, genomes, fitness_np(ga.decode(genomes, cfg)))
            if bool(state.converged) or int(state.generation) >= cfg.max_generations:
                break
            k, k_gen = jax.random.split(k)
            genomes = ASK(state, k_gen)
        value = float(state.best_objective)
        assert value >= oracle  # the GA searches the same grid: it can never beat its exhaustive minimum
        best.append(value)
    assert min(best) == oracle  # and it reaches it


# ----------------------------------------------------------------- bisection

def synthetic(tf):
    return 1.7, (0.5 / tf) ** 2  # exact minimum time tf* = 0.5


def test_bisection_converges():
    res = bisect_min_time(synthetic, 1.0, tf_lo=0.2)
    assert isinstance(res, BisectionResult)
    assert res.feasible and res.criterion == "converged" and res.doubled == 0
    assert 0.5 <= res.tf <= 0.5 + 1e-3
    assert 0 <= 1 - res.ratio <= 1e-3 and res.index_m == 1.7
    assert res.steps == sum(h.phase == "bisect" for h in res.history)
    assert all(h.tf_lo < h.tf_hi for h in res.history)


def test_bisection_doubles_when_initial_infeasible():
    res = bisect_min_time(synthetic, 0.3, tf_lo=0.2)
    assert res.doubled == 1 and res.history[1].phase == "double" and res.history[1].tf == 0.6
    assert res.feasible and 0.5 <= res.tf <= 0.501
    res = bisect_min_time(lambda tf: (1.7, (5.0 / tf) ** 2), 0.3, tf_lo=0.2)
    assert res.doubled == 5 and res.feasible and 5.0 <= res.tf <= 5.0 + 1e-3 + 1e-2


def test_bisection_never_feasible():
    res = bisect_min_time(lambda tf: (1.7, 2.0), 1.0, tf_max_cap=10.0)
    assert not res.feasible and res.criterion == "infeasible up to tf_max_cap"
    assert res.history[-1].tf == 10.0 and res.doubled == 4
    nan = bisect_min_time(lambda tf: (1.7, float("nan")), 1.0, tf_max_cap=4.0)
    assert not nan.feasible


def test_bisection_max_steps_and_errors():
    res = bisect_min_time(synthetic, 1.0, tf_lo=0.2, max_steps=3)
    assert res.criterion == "max_steps" and res.steps == 3 and res.feasible
    with pytest.raises(ValueError, match=r"^objective\.tf_lo:"):
        bisect_min_time(synthetic, 1.0, tf_lo=1.0)
    with pytest.raises(ValueError, match=r"^objective\.tf_lo:"):
        bisect_min_time(synthetic, 0.5, tf_lo=0.7)


def test_bisection_with_ga():
    # r(x, tf) = (x / 1.7) (0.5 / tf)^2 is minimised over x at lo, so tf* = 0.5 sqrt(lo / 1.7).
    calls = []

    def ratio_ga(tf):
        calls.append(tf)
        r = RUN_ELITE(key(len(calls)), *params(b=(0.5 / tf) ** 2 / 1.7, lb=-1.0))
        return r.best_index_m, r.best_objective

    RUN_ELITE(key(0), *params(b=1.0, lb=-1.0))  # compiled (a no-op when earlier tests compiled it)
    n = TRACES[0]
    res = bisect_min_time(ratio_ga, 0.3, tf_lo=0.1)
    assert TRACES[0] == n  # RUN_ELITE already compiled: no retrace for new tf
    assert res.feasible and res.criterion == "converged" and res.doubled == 1
    assert 1 - res.ratio <= 1e-3
    tf_star = 0.5 * math.sqrt(CFG.lo / 1.7)
    assert tf_star <= res.tf <= tf_star * (1 + 2e-3)
    assert len(calls) == len(res.history)


# ----------------------------------------------------------------- compiled bisection (one while_loop)

from trajax.optimisers.bisection import (RatioGA, bisection_loop, max_doublings,  # noqa: E402
                                         to_bisection_result)

_RATIO_CASES = {  # name -> (traceable r(tf), tf_init, keyword settings)
    "converges": (lambda tf: (0.5 / tf) ** 2, 1.0, dict(tf_lo=0.2)),
    "doubles_once": (lambda tf: (0.5 / tf) ** 2, 0.3, dict(tf_lo=0.2)),
    "doubles_five_times": (lambda tf: (5.0 / tf) ** 2, 0.3, dict(tf_lo=0.2)),
    "never_feasible": (lambda tf: 2.0 + 0.0 * tf, 1.0, dict(tf_max_cap=10.0)),
    "nan": (lambda tf: jnp.nan * tf, 1.0, dict(tf_max_cap=4.0)),
    "max_steps_3": (lambda tf: (0.5 / tf) ** 2, 1.0, dict(tf_lo=0.2, max_steps=3)),
    "max_steps_0": (lambda tf: (0.5 / tf) ** 2, 1.0, dict(tf_lo=0.2, max_steps=0)),
    "loose_r": (lambda tf: (0.5 / tf) ** 2, 1.0, dict(tf_lo=0.2, tol_r=0.5, tol_tf=0.05)),
}


@pytest.mark.parametrize("name", sorted(_RATIO_CASES))
def test_compiled_bisection_equals_python_bisection(name):
    r_of, tf_init, kw = _RATIO_CASES[name]
    full = dict(tf_lo=0.2, tol_tf=1e-3, tol_r=1e-3, max_steps=40, tf_max_cap=60.0) | kw
    keys_seen = []

    def python_ratio(tf):
        return 1.7, float(r_of(jnp.asarray(tf)))

    expected = bisect_min_time(python_ratio, tf_init, **full)

    def ratio_ga(k, tf):  # the key is what the i-th GA call would get: record its data to compare
        keys_seen.append(k)
        return RatioGA(jnp.asarray(1.7), r_of(tf), jnp.asarray(3, jnp.int32), jnp.asarray(7, jnp.int32))

    steps, cap = full.pop("max_steps"), full["tf_max_cap"]
    loop = jax.jit(lambda k, t: bisection_loop(ratio_ga, k, t, max_steps=steps,
                                               max_doublings=max_doublings(tf_init, cap), **full))
    res = loop(key(0), tf_init)
    # every number of the answer and of the history (repr: exact for floats, and NaN equals NaN)
    assert repr(to_bisection_result(res)) == repr(expected)
    n = int(res.calls)
    assert n == len(expected.history)
    np.testing.assert_array_equal(res.h_generations[:n], 3)
    np.testing.assert_array_equal(res.h_evaluations[:n], 7)
    assert np.all(np.asarray(res.h_phase)[n:] == -1)


def test_compiled_bisection_keys_are_fold_in_of_call_number():
    seen = []

    def ratio_ga(k, tf):  # index_m is drawn from the key: the history tells which key each call got
        return RatioGA(jax.random.uniform(k), (0.5 / tf) ** 2, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))

    def python_ratio(tf):
        u = jax.random.uniform(jax.random.fold_in(key(3), len(seen)))
        seen.append(tf)
        return float(u), (0.5 / tf) ** 2

    expected = bisect_min_time(python_ratio, 0.3, tf_lo=0.1)
    res = jax.jit(lambda k: bisection_loop(ratio_ga, k, 0.3, tf_lo=0.1, tol_tf=1e-3, tol_r=1e-3,
                                           tf_max_cap=60.0, max_steps=40, max_doublings=8))(key(3))
    assert repr(to_bisection_result(res)) == repr(expected)
