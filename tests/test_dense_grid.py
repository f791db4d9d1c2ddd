"""The dense-grid kernels (``trajax.evaluators.dense_grid``) against the gather kernel of the path evaluator,
their oracle. grid_energy: the same feasible and ok, the energy to round-off, on a sorted grid across a
feasibility boundary (blocks on one table interval, blocks across two, signs not certain, a ratio within the
margin of 1), on tables of random cubics, on an unsorted population with several travel times (every block
through the gather arithmetic), and through the exhaustive search. grid_tf_min and grid_ratio: tf_min and
the max ratio to KERNEL_RTOL, the same feasible and ok, on the same populations (and the ratio through the
exhaustive search). Kernels promise no common last bit: floats are held to a tolerance, the decisions
(feasible, ok), which the dense kernels take from the gather kernel where their bounds leave them open, to
equality."""

import jax.numpy as jnp
import numpy as np
import pytest

from trajax.evaluators.dense_grid import DENSE_BLOCK, MARGIN, grid_energy, grid_ratio, grid_tf_min
from trajax.evaluators.path_tables import path_summary, tf_min
from trajax.evaluators.population import make_grid_evaluator
from trajax.exact import exhaustive_search

N_FAST = 201
COUNT = 8 * DENSE_BLOCK  # one compiled shape for every test here
STEP = 1e-6  # the default exhaustive grid's
CENTRE = 1.6  # tf_min is monotone in index_m around it on all three routes
ENERGY_RTOL = 1e-13  # round-off (measured 6e-15 on route 1's whole default grid at N = 1001)
# On random cubics a table function changes by O(1) across an interval, so the rounding of the local coordinate
# t (~1e-12 at 4,096 intervals, in either kernel) moves it by ~1e-12 relative; a wrong row or sign by O(1).
ROUGH_RTOL = 1e-11
# tf_min and the max ratio (a maximum of per-sample values: the dense kernels evaluate the candidate samples
# with the gather kernel's arithmetic); a wrong row or sample is off by far more
KERNEL_RTOL = 1e-12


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


def _check(got, want, rtol=ENERGY_RTOL):
    np.testing.assert_array_equal(np.asarray(got.ok), np.asarray(want.ok))
    np.testing.assert_array_equal(np.asarray(got.feasible), np.asarray(want.feasible))
    np.testing.assert_allclose(np.asarray(got.energy), np.asarray(want.energy), rtol=rtol, atol=0)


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


def _rough_tables(tables, robot, seed: int = 3):
    """Route 1's tables with random cubics on its intervals, continuous nowhere: a block across a row boundary
    or with a sign change inside it is wrong by O(1) unless each trajectory gets its own row's values (the
    gather kernel reads any table the same way; the same shapes, so the same compiled programs)."""
    rng = np.random.default_rng(seed)
    n = robot.n_joints
    scale = np.concatenate([np.tile(0.1 * np.asarray(robot.tau_max), 4)] * 4) * np.repeat([1.0, 0.5, 0.3, 0.2], 4 * n)
    scale[np.arange(16 * n) % (4 * n) < n] = 2.0  # q' (rad/m)
    return tables[1]._replace(coeffs=jnp.asarray(rng.normal(size=tables[1].coeffs.shape) * scale))


def test_rough_tables_across_rows_and_sign_changes(robot, tables):
    rough = _rough_tables(tables, robot)
    m = _grid()
    tf = np.full(COUNT, _boundary_tf(rough, robot))
    want = _gather(rough, robot, m, tf)
    got = grid_energy(rough, robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST)
    _check(got, want, ROUGH_RTOL)
    assert 0 < np.asarray(want.feasible).sum() < COUNT


def test_unsorted_population_with_several_travel_times(robot, tables):
    rng = np.random.default_rng(4)
    tf = _boundary_tf(tables[1], robot) * rng.uniform(0.95, 1.3, COUNT)
    for m in (rng.permutation(_grid()), _grid()):  # unsorted; sorted but with several tf per block
        want = _gather(tables[1], robot, m, tf)
        got = grid_energy(tables[1], robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST)
        _check(got, want)
        assert 0 < np.asarray(want.feasible).sum() < COUNT


def test_exhaustive_search_with_the_dense_kernel(robot, paths, tables):
    full = _grid()
    grid = full[: COUNT - 37]  # the last chunk padded
    tf = _boundary_tf(tables[2], robot)
    dense = make_grid_evaluator(robot, paths[2], samples=N_FAST, tables=tables[2])
    got = exhaustive_search(dense, grid, tf=tf, chunk=COUNT, target="energy")
    want = _gather(tables[2], robot, full, np.full(COUNT, tf))
    feasible = np.asarray(want.feasible)[: grid.size]
    np.testing.assert_array_equal(got.feasible, feasible)
    np.testing.assert_allclose(got.values, np.asarray(want.energy)[: grid.size], rtol=ENERGY_RTOL, atol=0)
    best = int(np.argmin(np.where(feasible, np.asarray(want.energy)[: grid.size], np.inf)))
    assert got.best_index == best and 0 < feasible.sum() < grid.size


def _tf_min_gather(tables, robot, m):
    return np.asarray(tf_min(tables, robot, jnp.asarray(m), samples=N_FAST, kernel="gather"))


@pytest.mark.parametrize("number", [1, 2, 3])
def test_tf_min_on_a_sorted_grid_matches_the_gather_kernel(robot, tables, number):
    m = _grid()
    got = np.asarray(grid_tf_min(tables[number], robot, jnp.asarray(m), samples=N_FAST))
    np.testing.assert_allclose(got, _tf_min_gather(tables[number], robot, m), rtol=KERNEL_RTOL, atol=0)


def test_tf_min_on_rough_tables_and_unsorted_grids(robot, tables):
    rough = _rough_tables(tables, robot)
    m = _grid()
    wide = CENTRE + 8e-6 * (np.arange(COUNT) - MIDDLE)  # blocks over up to 0.99 intervals: bounds far apart
    wider = CENTRE + 1.2e-5 * (np.arange(COUNT) - MIDDLE)  # up to 1.5 intervals: straddles with much above
    for table, grid in ((rough, m), (rough, wide), (rough, wider), (rough, np.random.default_rng(5).permutation(m)),
                        (tables[1], m[::-1])):
        got = np.asarray(grid_tf_min(table, robot, jnp.asarray(grid), samples=N_FAST))
        want = _tf_min_gather(table, robot, grid)
        np.testing.assert_allclose(got, want, rtol=KERNEL_RTOL, atol=0)
        assert np.all(np.isfinite(want)) and np.ptp(want) > 0


def _ratio_gather(tables, robot, m, tf):
    s = path_summary(tables, robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST, kernel="gather", totals=())
    return np.maximum(np.asarray(s.max_torque_ratio), np.asarray(s.max_speed_ratio)), s


def _check_ratio(got, want_ratio, want):
    np.testing.assert_allclose(np.asarray(got.ratio), want_ratio, rtol=KERNEL_RTOL, atol=0)
    np.testing.assert_array_equal(np.asarray(got.feasible), np.asarray(want.feasible))
    np.testing.assert_array_equal(np.asarray(got.ok), np.asarray(want.ok))


@pytest.mark.parametrize("number", [1, 2, 3])
def test_ratio_on_a_sorted_grid_matches_the_gather_kernel(robot, tables, number):
    m = _grid()
    tf = np.full(COUNT, _boundary_tf(tables[number], robot))
    got = grid_ratio(tables[number], robot, jnp.asarray(m), jnp.asarray(tf), samples=N_FAST)
    want_ratio, want = _ratio_gather(tables[number], robot, m, tf)
    _check_ratio(got, want_ratio, want)
    assert 0 < np.asarray(want.feasible).sum() < COUNT


def test_ratio_on_rough_tables_unsorted_and_several_tf(robot, tables):
    rough = _rough_tables(tables, robot)
    m = _grid()
    wide = CENTRE + 8e-6 * (np.arange(COUNT) - MIDDLE)
    t = _boundary_tf(rough, robot)
    rng = np.random.default_rng(6)
    for grid, tf in ((m, np.full(COUNT, t)), (wide, np.full(COUNT, t)), (m, t * rng.uniform(0.5, 4.0, COUNT)),
                     (rng.permutation(m), t * rng.uniform(0.9, 1.2, COUNT))):
        got = grid_ratio(rough, robot, jnp.asarray(grid), jnp.asarray(tf), samples=N_FAST)
        want_ratio, want = _ratio_gather(rough, robot, grid, tf)
        _check_ratio(got, want_ratio, want)
        assert np.ptp(want_ratio) > 0


def test_exhaustive_search_of_the_ratio_with_the_dense_kernel(robot, paths, tables):
    full = _grid()
    grid = full[: COUNT - 37]
    tf = _boundary_tf(tables[3], robot)
    dense = make_grid_evaluator(robot, paths[3], target="ratio", samples=N_FAST, tables=tables[3])
    got = exhaustive_search(dense, grid, tf=tf, chunk=COUNT, target="ratio")
    want_ratio, want = _ratio_gather(tables[3], robot, full, np.full(COUNT, tf))
    np.testing.assert_allclose(got.values, want_ratio[: grid.size], rtol=KERNEL_RTOL, atol=0)
    np.testing.assert_array_equal(got.feasible, np.asarray(want.feasible)[: grid.size])
    assert got.best_index == int(np.argmin(want_ratio[: grid.size]))


def test_exhaustive_search_refuses_a_grid_evaluator_of_the_other_target(robot, paths, tables):
    dense = make_grid_evaluator(robot, paths[2], samples=N_FAST, tables=tables[2])  # the energy
    with pytest.raises(ValueError, match="target 'ratio' needs make_grid_evaluator"):
        exhaustive_search(dense, _grid(), tf=1.0, chunk=COUNT, target="ratio")
