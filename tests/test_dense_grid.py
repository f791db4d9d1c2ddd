"""The dense-grid kernels (``trajax.evaluators.dense_grid``) against the gather kernel of the path evaluator,
their oracle. grid_energy: the same feasible and ok, the energy to round-off, on a sorted grid across a
feasibility boundary (blocks on one table interval, blocks across two, signs not certain, a ratio within the
margin of 1), on tables of random cubics, on an unsorted population with several travel times (every block
through the gather arithmetic), and through the exhaustive search. grid_tf_min: tf_min bit for bit on the
same populations."""

import jax.numpy as jnp
import numpy as np
import pytest

from trajax.evaluators.dense_grid import DENSE_BLOCK, MARGIN, grid_energy, grid_tf_min
from trajax.evaluators.path_tables import path_summary, tf_min
from trajax.evaluators.population import make_grid_energy_evaluator, make_population_evaluator
from trajax.exact import exhaustive_search

N_FAST = 201
COUNT = 8 * DENSE_BLOCK  # one compiled shape for every test here
STEP = 1e-6  # the default exhaustive grid's
CENTRE = 1.6  # tf_min is monotone in index_m around it on all three routes
ENERGY_RTOL = 1e-13  # round-off (measured 6e-15 on route 1's whole default grid at N = 1001)


MIDDLE = COUNT // 2 + 100  # the centre's place: inside a block, so that a bound at a block's first trajectory
# alone would not do


def _grid():
    return CENTRE + STEP * (np.arange(COUNT) - MIDDLE)


def _boundary_tf(tables, robot) -> float:
    """A tf at which the grid's centre is feasible by 1e-11 relative (inside MARGIN: only the gather kernel
    decides it) and the grid crosses the feasibility boundary."""
    t = float(tf_min(tables, robot, jnp.asarray([CENTRE]), samples=N_FAST)[0])
    return t * (1.0 + 1e-11)


def _gather(tables, robot, m, tf):
    return path_summary(tables, robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST, kernel="gather",
                        totals=("energy",))


def _check(got, want):
    np.testing.assert_array_equal(np.asarray(got.ok), np.asarray(want.ok))
    np.testing.assert_array_equal(np.asarray(got.feasible), np.asarray(want.feasible))
    np.testing.assert_allclose(np.asarray(got.energy), np.asarray(want.energy), rtol=ENERGY_RTOL, atol=0)


@pytest.mark.parametrize("number", [1, 2, 3])
def test_sorted_grid_across_the_feasibility_boundary(robot, tables, number):
    m = _grid()
    tf = np.full(COUNT, _boundary_tf(tables[number], robot))
    want = _gather(tables[number], robot, m, tf)
    got = grid_energy(tables[number], robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST)
    _check(got, want)
    feasible = np.asarray(want.feasible)
    assert 0 < feasible.sum() < COUNT  # both sides of the boundary
    ratio = np.maximum(np.asarray(want.max_torque_ratio), np.asarray(want.max_speed_ratio))
    assert feasible[MIDDLE] and abs(ratio[MIDDLE] - 1.0) < MARGIN  # the centre: the gather kernel decides


def _rough_tables(tables, robot, seed: int = 3, intervals: int = 64):
    """Route 1's tables with random cubics on 64 intervals, continuous nowhere: a block across a row boundary
    or with a sign change inside it is wrong by O(1) unless each trajectory gets its own row's values (the
    gather kernel reads any table the same way)."""
    rng = np.random.default_rng(seed)
    n = robot.n_joints
    scale = np.concatenate([np.tile(0.1 * np.asarray(robot.tau_max), 4)] * 4) * np.repeat([1.0, 0.5, 0.3, 0.2], 4 * n)
    scale[np.arange(16 * n) % (4 * n) < n] = 2.0  # q' (rad/m)
    return tables[1]._replace(coeffs=jnp.asarray(rng.normal(size=(intervals, 16 * n)) * scale))


def test_rough_tables_across_rows_and_sign_changes(robot, tables):
    rough = _rough_tables(tables, robot)
    m = CENTRE + 1e-4 * (np.arange(COUNT) - MIDDLE)  # blocks over 0.2 intervals, the grid over 1.5
    tf = np.full(COUNT, _boundary_tf(rough, robot))
    want = _gather(rough, robot, m, tf)
    got = grid_energy(rough, robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST)
    _check(got, want)
    assert 0 < np.asarray(want.feasible).sum() < COUNT


def test_unsorted_population_with_several_travel_times(robot, tables):
    rng = np.random.default_rng(4)
    m = rng.permutation(_grid())
    tf = _boundary_tf(tables[1], robot) * rng.uniform(0.95, 1.3, COUNT)
    want = _gather(tables[1], robot, m, tf)
    got = grid_energy(tables[1], robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST)
    _check(got, want)
    assert 0 < np.asarray(want.feasible).sum() < COUNT


def test_exhaustive_search_with_the_dense_kernel(robot, paths, tables):
    grid = _grid()[: COUNT - 37]  # the last chunk padded
    tf = _boundary_tf(tables[2], robot)
    dense = make_grid_energy_evaluator(robot, paths[2], samples=N_FAST, tables=tables[2])
    window = make_population_evaluator(robot, paths[2], samples=N_FAST, evaluator="path", tables=tables[2],
                                       kernel="window", totals=("energy",))
    got = exhaustive_search(dense, grid, tf=tf, chunk=COUNT, target="energy")
    want = exhaustive_search(window, grid, tf=tf, chunk=COUNT, target="energy")
    np.testing.assert_array_equal(got.feasible, want.feasible)
    np.testing.assert_allclose(got.values, want.values, rtol=ENERGY_RTOL, atol=0)
    assert got.best_index == want.best_index >= 0 and not want.feasible.all()


def _tf_min_gather(tables, robot, m):
    return np.asarray(tf_min(tables, robot, jnp.asarray(m), samples=N_FAST, kernel="gather"))


@pytest.mark.parametrize("number", [1, 2, 3])
def test_tf_min_on_a_sorted_grid_is_the_gather_kernels(robot, tables, number):
    m = _grid()
    got = np.asarray(grid_tf_min(tables[number], robot, jnp.asarray(m), samples=N_FAST))
    np.testing.assert_array_equal(got, _tf_min_gather(tables[number], robot, m))


def test_tf_min_on_rough_tables_and_unsorted_grids(robot, tables):
    rough = _rough_tables(tables, robot)
    m = CENTRE + 1e-4 * (np.arange(COUNT) - MIDDLE)
    wide = 35 / 24 + 3.5e-4 * np.arange(COUNT)  # blocks over up to one interval: bounds far apart
    for table, grid in ((rough, m), (rough, wide), (rough, np.random.default_rng(5).permutation(m)),
                        (tables[1], m[::-1])):
        got = np.asarray(grid_tf_min(table, robot, jnp.asarray(grid), samples=N_FAST))
        want = _tf_min_gather(table, robot, grid)
        np.testing.assert_array_equal(got, want)
        assert np.all(np.isfinite(want)) and np.ptp(want) > 0
