"""Closed-form minimum time, exact optima on the genome grid, certificates and the exhaustive search."""

import jax.numpy as jnp
import numpy as np
import pytest

from trajax.exact import (TF_MARGIN, certificate, default_exhaustive_grid, exact_min_time, exhaustive_search,
                          genome_grid)
from trajax.evaluators.population import make_population_evaluator

N_FAST = 201  # samples for the exact searches here (the report uses N = 1001): the method, not the discretisation
BITS = 12  # genome grid of the shared exact optima (conftest EXACT_BITS); the refinement does not depend on it
CHUNK = 1025  # = the refinement's batch, so the grid scan and the refinement share one compiled shape
BATCH = 16  # the population shape of tf_min calls here (the conftest's direct_summary pads to it too)


def test_grids():
    grid = genome_grid(20)
    assert grid.size == 2**20 and grid[0] == 35 / 24 and abs(grid[-1] - 35 / 16) < 1e-15
    assert default_exhaustive_grid().size == 729_167


@pytest.mark.parametrize("number", [1, 2, 3])
def test_tf_min_is_where_the_binding_limit_becomes_active(robot, paths, path_evaluator, direct_summary, number):
    """By the DIRECT evaluator (same N): max ratio 1 within 1e-9 at tf_min, infeasible at 0.999 tf_min,
    feasible at tf_min (1 + TF_MARGIN); 16 index_m over the whole range, both ends included."""
    ev = path_evaluator(number, N_FAST)
    m = np.linspace(35 / 24, 35 / 16, BATCH)
    t = np.asarray(ev.tf_min(jnp.asarray(m)))
    at = direct_summary(robot, paths[number], m, t, samples=N_FAST)
    ratio = np.maximum(at.max_torque_ratio, at.max_speed_ratio)
    np.testing.assert_allclose(ratio, 1.0, rtol=0, atol=1e-9)  # tables vs direct: ~1e-13; margin for rounding
    below = direct_summary(robot, paths[number], m, 0.999 * t, samples=N_FAST)
    assert not np.any(below.feasible)
    above = direct_summary(robot, paths[number], m, t * (1 + TF_MARGIN), samples=N_FAST)
    assert np.all(above.feasible)


@pytest.mark.parametrize("number", [1, 2, 3])
def test_exact_min_time_feasible_and_minimal(robot, paths, path_evaluator, direct_summary, exact_optimum, number):
    ev = path_evaluator(number, N_FAST)
    res = exact_optimum("time", number)  # exact_min_time(ev, bits=BITS, chunk=CHUNK), shared with test_polish
    assert (res.bits, res.kind) == (BITS, "time")
    d = direct_summary(robot, paths[number], [res.index_m], [res.tf], samples=N_FAST)
    assert bool(d.feasible[0])
    assert abs(max(d.max_torque_ratio[0], d.max_speed_ratio[0]) - 1.0) < 1e-9
    # No genome of a 4x finer grid beats the refined optimum.
    finer = exact_min_time(ev, bits=BITS + 2, chunk=CHUNK)
    assert res.value <= finer.grid_value * (1 + 1e-14)
    assert res.value <= res.grid_value
    # Certificate of a slightly worse answer.
    cert = certificate(res, res.index_m + 1e-3, res.value * 1.01)
    assert abs(cert.index_m_gap - 1e-3) < 1e-12 and abs(cert.tf_rel_gap - 0.01) < 1e-12
    assert cert.value_gap > 0


@pytest.mark.parametrize("number", [1, 3])
def test_exact_min_energy_is_min_over_dense_direct_grid(robot, paths, direct_summary, exact_optimum, number):
    tf = 1.0
    res = exact_optimum("energy", number, tf)  # exact_min_energy(ev, tf, bits=BITS, chunk=CHUNK)
    assert (res.bits, res.kind, res.tf) == (BITS, "energy", tf)
    grid = np.linspace(35 / 24, 35 / 16, 4 * BATCH)
    d = direct_summary(robot, paths[number], grid, tf, samples=N_FAST)
    e = np.where(d.feasible, d.energy, np.inf)
    best = e.min()
    assert res.value <= best * (1 + 1e-9)
    d = direct_summary(robot, paths[number], [res.index_m], tf, samples=N_FAST)
    assert bool(d.feasible[0])
    np.testing.assert_allclose(d.energy[0], res.value, rtol=1e-9)
    cert = certificate(res, float(grid[np.argmin(e)]), tf, value=best)
    assert cert.value_gap >= -1e-9 * best


def test_exhaustive_search_equals_direct(robot, paths, direct_summary):
    """Chunked (padded last chunk) search with the direct evaluator, and the path one, on a small grid."""
    grid = np.linspace(1.5, 2.1, 2 * BATCH + 5)
    want = direct_summary(robot, paths[3], grid, 0.8, samples=N_FAST)
    direct_fn = make_population_evaluator(robot, paths[3], samples=N_FAST, evaluator="direct")
    got = exhaustive_search(direct_fn, grid, tf=0.8, chunk=BATCH, target="energy")
    np.testing.assert_allclose(got.values, want.energy, rtol=1e-13)
    np.testing.assert_array_equal(got.feasible, want.feasible)
    best = int(np.argmin(np.where(want.feasible, want.energy, np.inf)))
    assert got.best_index == best and got.best_index_m == grid[best]
    path_fn = make_population_evaluator(robot, paths[3], samples=N_FAST, evaluator="path")
    seen = []
    fast = exhaustive_search(path_fn, grid, tf=0.8, chunk=BATCH, target="ratio",
                             on_progress=lambda done, total: seen.append((done, total)),
                             on_start=lambda: seen.append("start"))
    ratio = np.maximum(want.max_torque_ratio, want.max_speed_ratio)
    np.testing.assert_allclose(fast.values, ratio, rtol=0, atol=1e-9)
    assert fast.best_index == int(np.argmin(ratio))
    # the start once, before the evaluation; one report per chunk, the padded last one included
    assert seen == ["start", (16, 37), (32, 37), (37, 37)]
