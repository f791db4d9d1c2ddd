"""Work cycles (trajax.cycle): a cycle of rest-to-rest moves separates over its moves, so every cycle answer
has an oracle built from single-move answers or from brute force over the split.

Cheap by construction: the thesis robot (closed-form IK), the conftest's shared tables of route 1 (a
second move back along route 1 built here with the same compiled programs), N samples, EXACT_BITS
genomes, coarse grids.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.conftest import EXACT_BITS, EXACT_CHUNK
from trajax import cycle as C
from trajax.errors import RouteError
from trajax.evaluators.path_tables import DEFAULT_GRID, PathEvaluator, build_tables
from trajax.exact import exact_min_time
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN

M_GRID = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 33)
N = 51  # samples per move


@pytest.fixture(scope="module")
def there_and_back(robot, paths, tables):
    """Route 1 and the line back to its start, continued from route 1's end configuration."""
    out = paths[1]
    _, q_end = C.path_end_configurations(out)
    pos, rot = C.pose_of(robot, q_end)
    back_route = C.line_from(pos, rot, np.asarray(out.route.start))
    back = C.continue_line(robot, back_route, q_end)
    evs = (PathEvaluator(tables[1], robot, N), PathEvaluator(build_tables(robot, back, grid=DEFAULT_GRID),
                                                                  robot, N))
    cycle = C.CycleEvaluator(robot, evs, C.stack_tables([e.tables for e in evs]), N, "octic")
    return out, back, cycle


@pytest.fixture(scope="module")
def cycle_time(there_and_back):
    _, _, cycle = there_and_back
    return C.min_cycle_time_exact(cycle, [0.25, 0.0], bits=EXACT_BITS)


def test_moves_meet_and_a_jump_names_the_move(robot, there_and_back):
    out, back, _ = there_and_back
    meet = C.check_meeting(robot, [out, back], ["moves[1]", "moves[2]"])
    assert meet[0].position_gap < 1e-12 and meet[0].joint_gap < 1e-9
    # the same line on another IK branch starts in the same pose but another configuration: a jump
    from trajax.joint_path import closed_form_path
    from trajax.route import Branch

    other = closed_form_path(robot, back.route, Branch(1, 1, -1))
    with pytest.raises(RouteError) as exc:
        C.check_meeting(robot, [out, other], ["moves[1]", "moves[2]"])
    assert exc.value.field == "moves[2]" and "jump" in str(exc.value)
    with pytest.raises(RouteError) as exc:  # a gap: move 2 starting elsewhere
        C.check_meeting(robot, [out, out], ["moves[1]", "moves[2]"])
    assert exc.value.field == "moves[2]" and "gap" in str(exc.value)


def test_stacked_evaluator_is_the_single_move_evaluator(there_and_back):
    _, _, cycle = there_and_back
    m = jnp.asarray([[1.5, 2.0], [1.8, 1.9], [2.1, 1.46]])
    t = jnp.asarray([[0.8, 1.1], [1.0, 0.5], [0.4, 0.9]])
    s = cycle(m, t)
    for k, ev in enumerate(cycle.moves):
        single = ev(m[:, k], t[:, k])
        np.testing.assert_array_equal(np.asarray(s.energy[:, k]), np.asarray(single.energy))
        np.testing.assert_array_equal(np.asarray(s.max_torque_ratio[:, k]), np.asarray(single.max_torque_ratio))


def test_exact_min_cycle_time_is_the_sum_of_single_move_minima(there_and_back, cycle_time):
    _, _, cycle = there_and_back
    singles = [exact_min_time(ev, bits=EXACT_BITS, chunk=EXACT_CHUNK) for ev in cycle.moves]
    assert cycle_time.motion_time == pytest.approx(sum(s.tf for s in singles), rel=1e-14)
    assert cycle_time.cycle_time == pytest.approx(cycle_time.motion_time + 0.25, rel=1e-14)
    for mt, s in zip(cycle_time.moves, singles):
        assert mt.index_m == s.index_m and mt.ratio == pytest.approx(1.0, abs=1e-8) and mt.feasible


def test_min_plus_is_exact_on_the_grid(there_and_back):
    """The convolution equals brute force over every split j_1 + j_2 = j of the tables."""
    _, _, cycle = there_and_back
    tab = C.cycle_energy_tables(cycle, 0.02, 100, M_GRID, chunk=1024)
    split = C.min_plus_split(tab)
    e = tab.energy
    for j in range(0, 101):
        brute = min(e[0, i] + e[1, j - i] for i in range(j + 1))
        assert split.total[j] == brute
        if np.isfinite(brute):
            i0, i1 = split.steps[j]
            assert i0 + i1 == j and e[0, i0] + e[1, i1] == brute


@pytest.fixture(scope="module")
def energy_answers(there_and_back, cycle_time):
    _, _, cycle = there_and_back
    total = 1.4 * cycle_time.motion_time
    exact = C.exact_cycle_energy(cycle, total, cycle_time.motion_time, t_steps=128, index_m_grid=M_GRID)
    floors = [m.tf for m in cycle_time.moves]
    ga = C.ga_cycle_energy(cycle, total, floors, jax.random.PRNGKey(0),
                           C.cycle_ga_config(2, max_generations=150))
    return total, exact, ga


def test_exact_split_no_worse_than_a_dense_grid_and_equal_marginals(there_and_back, energy_answers):
    _, _, cycle = there_and_back
    total, exact, _ = energy_answers
    best = exact.split
    assert best.feasible and np.sum(best.tf) == pytest.approx(total, rel=1e-13)
    assert best.total <= exact.grid_split.total
    # a dense brute force over (m_1, m_2, t_1), t_2 = T - t_1, independent of the tables and the convolution
    m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 21)
    t1 = np.linspace(0.3, 0.7, 81) * total
    mm1, mm2, tt1 = (a.ravel() for a in np.meshgrid(m, m, t1, indexing="ij"))
    s = cycle(np.stack([mm1, mm2], 1), np.stack([tt1, total - tt1], 1))
    e = np.where(np.all(np.asarray(s.feasible), 1), np.sum(np.asarray(s.energy), 1), np.inf)
    assert np.isfinite(e).any()
    assert best.total <= e.min() * (1 + 1e-12)
    # the polish is a stationary point: a zoomed brute force around it finds nothing better by 1e-7
    dm = 2e-3
    zm1 = np.clip(best.index_m[0] + np.linspace(-dm, dm, 7), INDEX_M_MIN, INDEX_M_MAX)
    zm2 = np.clip(best.index_m[1] + np.linspace(-dm, dm, 7), INDEX_M_MIN, INDEX_M_MAX)
    zt1 = best.tf[0] + np.linspace(-1e-3, 1e-3, 21)
    a, b, c = (x.ravel() for x in np.meshgrid(zm1, zm2, zt1, indexing="ij"))
    s = cycle(np.stack([a, b], 1), np.stack([c, total - c], 1))
    ez = np.where(np.all(np.asarray(s.feasible), 1), np.sum(np.asarray(s.energy), 1), np.inf)
    assert best.total <= ez.min() * (1 + 1e-7)
    # the optimality condition: equal marginal energies dE_k/dt_k (both moves inside their limits)
    assert exact.marginals.interior.all()
    assert exact.marginals.spread < 1e-5


def test_ga_within_1e4_of_the_exact_split(energy_answers):
    total, exact, ga = energy_answers
    assert ga.feasible and np.sum(ga.split.tf) == pytest.approx(total, rel=1e-12)
    assert exact.split.total <= ga.split.total * (1 + 1e-12)
    assert ga.split.total <= exact.split.total * (1 + 1e-4)


def test_below_min_cycle_time_is_an_infeasible_answer(there_and_back, cycle_time):
    _, _, cycle = there_and_back
    res = C.exact_cycle_energy(cycle, 0.9 * cycle_time.motion_time, cycle_time.motion_time)
    assert not res.feasible and res.split is None and res.min_motion_time == cycle_time.motion_time


def test_stick_breaking_covers_the_simplex():
    floors = jnp.asarray([0.1, 0.2, 0.3])
    u = jnp.asarray([[0.5, 0.5, 0.5, 0.25, 0.5], [0.0, 1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])
    m, t = C.split_of_genes(u, floors, 1.6, INDEX_M_MIN, INDEX_M_MAX)
    np.testing.assert_allclose(np.asarray(jnp.sum(t, 1)), 1.6, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(t[0]), [0.1 + 0.25, 0.2 + 0.375, 0.3 + 0.375], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(t[1]), [1.1, 0.2, 0.3], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(t[2]), [0.1, 1.2, 0.3], rtol=1e-14)
    assert float(m[1, 1]) == INDEX_M_MAX and float(m[1, 0]) == INDEX_M_MIN
