"""The thesis's optimisers on the built-in robot: GA minimum energy against an exhaustive grid, GA +
bisection minimum time against its definition, determinism, devices, on the path evaluator the searches use by
default (the command line: test_cli_optimise.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.evaluators import batch_summary
from trajax.joint_path import closed_form_path
from trajax.objectives import max_ratio
from trajax.optimisers.bisection import bisect_min_time
from trajax.optimisers.ga import GAConfig
from trajax.optimisers.trajectory_ga import ga_search
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.parsers import builtin_robot
from trajax.route import thesis_route

ROBOT = builtin_robot()
N = 101  # reduced sample count: the tests check the method, not the discretisation
GA = GAConfig()  # the thesis's settings: 100 individuals, 20 bits, 5 mutated bits, tol 1e-6


def search(objective, route, tf, seed=0, generations=200):
    return ga_search(ROBOT, closed_form_path(ROBOT, route), jax.random.PRNGKey(seed), jnp.asarray(tf), jnp.asarray(generations, jnp.int32),
                     objective=objective, ga_cfg=GA, samples=N, profile="octic", evaluator="path")


def grid_minimum(direct_summary, route, tf):
    """Exhaustive minimum of the feasible energy by the direct evaluator: a 729-point grid, then a 2001-point
    grid around its best (padded batches of the conftest's one shape)."""
    path = closed_form_path(ROBOT, route)

    def energies(m):
        s = direct_summary(ROBOT, path, m, tf, samples=N)
        return np.where(s.feasible, s.energy, np.inf)
    coarse = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 729)
    i = int(np.argmin(energies(coarse)))
    fine = np.linspace(coarse[max(i - 2, 0)], coarse[min(i + 2, 728)], 2001)
    e = energies(fine)
    return float(fine[np.argmin(e)]), float(np.min(e))


@pytest.mark.parametrize("route_no, tf", [(3, 1.0), (1, 1.0)])
def test_ga_energy_matches_exhaustive_grid(direct_summary, route_no, tf):
    route = thesis_route(route_no)
    res = search("energy", route, tf)
    m_grid, e_grid = grid_minimum(direct_summary, route, tf)
    assert bool(res.feasible)
    assert float(res.best_objective) == pytest.approx(e_grid, rel=1e-6)
    assert float(res.best_objective) >= e_grid * (1 - 1e-9)  # the grid is denser than the GA's answer


def test_ga_is_deterministic_for_a_seed():
    route = thesis_route(3)
    a, b = search("energy", route, 1.0, seed=7), search("energy", route, 1.0, seed=7)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_compiled_ga_bisection_equals_python_bisection():
    """GA + bisection as one compiled program gives the Python bisection's answer and history bit for bit
    (the same GA calls with the time mode's keys fold_in(key, i)); the answer is feasible and tf - 1 ms is not."""
    from trajax.optimisers.bisection import to_bisection_result
    from trajax.optimisers.trajectory_ga import ga_bisect_min_time

    path = closed_form_path(ROBOT, thesis_route(1))
    key = jax.random.PRNGKey(0)
    calls = [0]

    def ratio_ga(tf):
        res = ga_search(ROBOT, path, jax.random.fold_in(key, calls[0]), jnp.asarray(tf), jnp.asarray(20, jnp.int32),
                        objective="ratio", ga_cfg=GA, samples=N, profile="octic", evaluator="path")
        calls[0] += 1
        return float(res.best_index_m), float(res.best_objective)

    expected = bisect_min_time(ratio_ga, 1.0)
    got = ga_bisect_min_time(ROBOT, path, key, 1.0, generations=20, ga_cfg=GA, samples=N, evaluator="path")
    assert repr(to_bisection_result(got)) == repr(expected)
    assert expected.feasible and expected.criterion == "converged"
    n = int(got.calls)
    assert n == len(expected.history) and np.all(np.asarray(got.h_generations[:n]) <= 20)
    s = batch_summary(ROBOT, path, jnp.full(2, expected.index_m), jnp.array([expected.tf, expected.tf - 1e-3]),
                      samples=N)
    r = np.asarray(max_ratio(s))
    assert r[0] <= 1.0 + 1e-9 and r[1] > 1.0  # 1e-9: the direct evaluator checks the path evaluator's answer (~1e-13 apart)


EXACT_BITS = 12  # the exact optimum refined between neighbours: the continuous minimum, below any genome grid's
EXACT_CHUNK = 1025  # the refinement's batch: one compiled shape
_PATH_VS_DIRECT_RATIO = 1e-9  # the path evaluator's ratios agree with the direct one's to ~3e-13


@pytest.fixture(scope="module")
def exact_times(path_evaluator):
    from trajax.exact import exact_min_time

    return {n: exact_min_time(path_evaluator(n, N), bits=EXACT_BITS, chunk=EXACT_CHUNK) for n in (1, 2, 3)}


@pytest.mark.parametrize("route_no", [1, 2, 3])
def test_ga_bisection_minimum_time(exact_times, direct_summary, route_no):
    """Issue 5's certificate: the thesis's GA + bisection (on the path evaluator) converges to a tf within
    0.002 s of the exact minimum travel time, never below it (the exact one is the refined, continuous
    minimum: a lower bound on any grid's); by the direct evaluator that tf is feasible for the GA's index_m
    with the binding ratio within tol_r = 1e-3 of 1, and tf - 1 ms is not."""
    route = thesis_route(route_no)
    path = closed_form_path(ROBOT, route)
    calls = []

    def ratio_ga(tf):
        res = ga_search(ROBOT, path, jax.random.PRNGKey(len(calls)), jnp.asarray(tf), jnp.asarray(20, jnp.int32),
                        objective="ratio", ga_cfg=GA, samples=N, profile="octic", evaluator="path")
        calls.append(tf)
        return float(res.best_index_m), float(res.best_objective)

    bis = bisect_min_time(ratio_ga, 1.0)
    exact = exact_times[route_no]
    assert bis.feasible and bis.criterion == "converged"
    assert exact.value <= bis.tf <= exact.value + 2e-3
    s = direct_summary(ROBOT, path, np.full(2, bis.index_m), np.array([bis.tf, bis.tf - 1e-3]), samples=N)
    r = np.asarray(max_ratio(s))
    assert r[0] <= 1.0 + _PATH_VS_DIRECT_RATIO and 1.0 - r[0] <= 1e-3
    assert r[1] > 1.0  # tf - 0.001 is infeasible for that index_m


def test_objective_terms_rank_constraints_and_bad_samples():
    from trajax.evaluators.direct import Summary
    from trajax.objectives import energy_terms, ratio_terms

    s = Summary(energy=jnp.array([1.0, 2.0, 3.0]), work=jnp.zeros(3), max_torque_ratio=jnp.array([0.5, 1.2, 0.9]),
                max_torque_joint=jnp.ones(3, int), max_speed_ratio=jnp.array([0.1, 0.1, 1.5]),
                max_speed_joint=jnp.ones(3, int), feasible=jnp.array([True, False, False]),
                ok=jnp.array([True, True, False]))
    obj, viol = energy_terms(s)
    np.testing.assert_allclose(obj, [1.0, 2.0, np.inf])
    np.testing.assert_allclose(viol, [-0.5, 0.2, np.inf])
    obj, viol = ratio_terms(s)
    np.testing.assert_allclose(obj, [0.5, 1.2, np.inf])
    np.testing.assert_allclose(viol, [0.0, 0.0, np.inf])


def test_infeasible_tf_gives_the_least_violating_answer(direct_summary):
    """Route 2 at tf = 0.5 s has no feasible index_m (N = 101): the GA says so and returns the trajectory
    that violates the limits least (compared with a 400-point grid)."""
    route = thesis_route(2)
    res = search("energy", route, 0.5)
    assert not bool(res.feasible) and float(res.best_violation) > 0
    m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 400)
    s = direct_summary(ROBOT, closed_form_path(ROBOT, route), m, 0.5, samples=N)
    least = float(np.min(np.asarray(max_ratio(s)))) - 1.0
    assert not np.any(s.feasible)
    assert float(res.best_violation) <= least + 1e-3
