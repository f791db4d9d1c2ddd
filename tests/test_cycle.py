"""Work cycles (trajax.cycle): a cycle of rest-to-rest moves separates over its moves, so every cycle answer
has an oracle built from single-move answers or from brute force over the split.

Cheap by construction: the thesis robot (closed-form IK), two two-move cycles built once per module from
route 1 (there and back; a vertical lift then route 1), N = 51 samples, 2^10 genomes for the moves' minimum
times, a coarse 64-step t grid and 17 index_m values for the tables, and one population shape
(``C.POLISH_BATCH`` rows x 2 moves) for every batched call, so each program compiles once.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from tests.conftest import EXACT_CHUNK
from trajax import cycle as C
from trajax.cycle import meeting as CM, split as CS  # the modules behind C, for their private helpers
from trajax.errors import RouteError
from trajax.evaluators.path_tables import DEFAULT_GRID, PathEvaluator, build_tables
from trajax.exact import exact_min_time
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN

M_GRID = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 17)
N = 51  # samples per move
BITS = 10  # genomes of the moves' exact minimum times (the refinement between neighbours does not depend on it)
T_STEPS = 64
P = C.POLISH_BATCH


def _cycle(robot, paths):
    evs = tuple(PathEvaluator(build_tables(robot, p, grid=DEFAULT_GRID), robot, N) for p in paths)
    return C.CycleEvaluator(robot, evs, C.stack_tables([e.tables for e in evs]), N, "octic")


def _line_after(robot, path, end):
    _, q_end = C.path_end_configurations(path)
    pos, rot = C.pose_of(robot, q_end)
    return C.continue_line(robot, C.line_from(pos, rot, np.asarray(end, float)), q_end)


@pytest.fixture(scope="module")
def there_and_back(robot, paths):
    """Route 1 and a line on to (0.15, 0.25, 0.5), continued from route 1's end configuration (not the way
    back: a path and its reverse cost the same, and the optimum would be symmetric); its minimum time."""
    out = paths[1]
    back = _line_after(robot, out, (0.15, 0.25, 0.5))
    cycle = _cycle(robot, (out, back))
    return out, back, cycle, C.min_cycle_time_exact(cycle, [0.25, 0.0], bits=BITS, chunk=EXACT_CHUNK)


@pytest.fixture(scope="module")
def lift_then_route(robot, paths):
    """A vertical lift of 0.1 m onto route 1's start (its energy is the potential-energy gain, whatever its
    time: dE/dt = 0, so the optimum puts it at its bound tmin), then route 1; its minimum time."""
    from trajax.joint_path import closed_form_path
    from trajax.route import make_route

    start = np.asarray(paths[1].route.start) - [0.0, 0.0, 0.1]
    lift = closed_form_path(robot, make_route(start, paths[1].route.start, (180.0, 0.0, 0.0)))
    route = _line_after(robot, lift, paths[1].route.end)
    cycle = _cycle(robot, (lift, route))
    return cycle, C.min_cycle_time_exact(cycle, [0.0, 0.0], bits=BITS, chunk=EXACT_CHUNK)


def _batch(cycle, m, t):
    """Total energy of many splits (rows of m, t [R, 2]; +inf where infeasible), POLISH_BATCH rows a call."""
    return CS._candidate_energies(cycle, np.asarray(m, float), np.asarray(t, float))


def _move_energy(cycle, k, m, t):
    """E_k at (m [R], t [R]) for move k (R <= P), one call of the [P, 2] program."""
    mm, tt = np.full((P, 2), INDEX_M_MIN), np.full((P, 2), 1.0)
    mm[:len(m), k], tt[:len(t), k] = m, t
    return np.asarray(cycle(mm, tt).energy)[:len(m), k]


def _frontier(cycle, k, t, m_star, falling):
    """The index_m where move k's tf_min equals t [R], on its branch falling to index_m* (``falling``) or
    rising from it, by 60 bisections of tf_min (independent of the library's root finding)."""
    inside, outside = np.full(len(t), m_star), np.full(len(t), INDEX_M_MIN if falling else INDEX_M_MAX)
    for _ in range(60):
        mid = 0.5 * (inside + outside)
        mm = np.full((P, 2), m_star)
        mm[:len(t), k] = mid
        (tm,) = CS._rows(cycle, CS._tf_min_rows, mm)
        ok = tm[:len(t), k] <= t
        inside, outside = np.where(ok, mid, inside), np.where(ok, outside, mid)
    return inside


def _frontier_quotients(cycle, k, t0, m_star, falling, h):
    """E_k* on move k's frontier at t0 - h, t0, t0 + h (index_m by ``_frontier``) and the two one-sided
    difference quotients (J/s)."""
    t = t0 + np.array([-h, 0.0, h])
    e = _move_energy(cycle, k, _frontier(cycle, k, t, m_star, falling), t)
    return e, (e[1] - e[0]) / h, (e[2] - e[1]) / h


def test_moves_meet_and_a_jump_names_the_move(robot, there_and_back):
    out, back, _, _ = there_and_back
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


def test_branch_starts_and_path_ends_as_the_cycle_set_up_reads_them(robot, there_and_back):
    """The compiled IK on all eight branches is the closed-form IK of each branch; a path's end
    configurations are its continuation's first and last q, computed once per path value (an equal path,
    another object, shares them)."""
    from trajax.compiled import path_q
    from trajax.joint_path import closed_form_path
    from trajax.kinematics import Pose, ik
    from trajax.route import Branch

    out, back, _, _ = there_and_back
    starts = np.asarray(CM._branch_starts(robot, back.route.start, back.route.rotation))
    assert starts.shape == (8, 6)
    for b, q in zip(C.ALL_BRANCHES, starts):
        np.testing.assert_allclose(q, np.asarray(ik(robot, Pose(back.route.start, back.route.rotation), b)),
                                   rtol=0, atol=1e-12)
    other = closed_form_path(robot, back.route, Branch(1, 1, -1))  # a new object, not in the memo
    ends = C.path_end_configurations(other)
    assert C.path_end_configurations(other)[1] is ends[1] and not ends[1].flags.writeable
    assert C.path_end_configurations(closed_form_path(robot, back.route, Branch(1, 1, -1)))[1] is ends[1]
    q = np.asarray(path_q(other, np.linspace(0.0, 1.0, CM._PATH_NODES) * float(other.length)))
    np.testing.assert_array_equal(ends[0], q[0])
    np.testing.assert_array_equal(ends[1], q[-1])
    assert np.max(np.abs(C.wrapped(ends[0] - C.path_end_configurations(back)[0]))) > 0.1  # another path's


def test_stacked_evaluator_is_the_single_move_evaluator(there_and_back):
    _, _, cycle, _ = there_and_back
    rng = np.random.default_rng(0)
    m = rng.uniform(INDEX_M_MIN, INDEX_M_MAX, (P, 2))
    t = rng.uniform(0.4, 1.2, (P, 2))
    s = cycle(m, t)
    for k, ev in enumerate(cycle.moves):
        single = ev(m[:, k], t[:, k])
        np.testing.assert_array_equal(np.asarray(s.energy[:, k]), np.asarray(single.energy))
        np.testing.assert_array_equal(np.asarray(s.max_torque_ratio[:, k]), np.asarray(single.max_torque_ratio))


def test_exact_min_cycle_time_is_the_sum_of_single_move_minima(there_and_back):
    _, _, cycle, ct = there_and_back
    singles = [exact_min_time(ev, bits=BITS, chunk=EXACT_CHUNK) for ev in cycle.moves]
    assert ct.motion_time == pytest.approx(sum(s.tf for s in singles), rel=1e-14)
    assert ct.cycle_time == pytest.approx(ct.motion_time + 0.25, rel=1e-14)
    for mt, s in zip(ct.moves, singles):
        assert mt.index_m == s.index_m and mt.ratio == pytest.approx(1.0, abs=1e-8) and mt.feasible


@pytest.fixture(scope="module")
def energy_answers(there_and_back):
    _, _, cycle, ct = there_and_back
    total = 1.4 * ct.motion_time
    exact = C.exact_cycle_energy(cycle, total, ct, t_steps=T_STEPS, index_m_grid=M_GRID)
    ga = C.ga_cycle_energy(cycle, total, ct.moves, jax.random.PRNGKey(0), C.cycle_ga_config(2))
    return total, exact, ga


def test_min_plus_is_exact_on_the_grid(there_and_back, energy_answers):
    """The convolution equals brute force over every split j_1 + j_2 = j of the tables (the tables of the
    exact answer: same grid, same compiled program)."""
    _, _, cycle, _ = there_and_back
    total = energy_answers[0]
    tab = C.cycle_energy_tables(cycle, total / T_STEPS, T_STEPS, M_GRID)
    split = C.min_plus_split(tab)
    e = tab.energy
    assert np.isfinite(split.total[T_STEPS])
    for j in range(T_STEPS + 1):
        brute = min(e[0, i] + e[1, j - i] for i in range(j + 1))
        assert split.total[j] == brute
        if np.isfinite(brute):
            i0, i1 = split.steps[j]
            assert i0 + i1 == j and e[0, i0] + e[1, i1] == brute


def _zoom(cycle, best, dm=2e-3, dt=1e-3, t_lo=None):
    """Least energy of a brute force over (m_1, m_2, t_1), t_2 = T - t_1, in a box around ``best``."""
    total = float(np.sum(best.tf))
    m1 = np.clip(best.index_m[0] + np.linspace(-dm, dm, 7), INDEX_M_MIN, INDEX_M_MAX)
    m2 = np.clip(best.index_m[1] + np.linspace(-dm, dm, 9), INDEX_M_MIN, INDEX_M_MAX)
    t1 = best.tf[0] + np.linspace(-dt if t_lo is None else 0.0, dt, 17)
    a, b, c = (x.ravel() for x in np.meshgrid(m1, m2, t1, indexing="ij"))
    return _batch(cycle, np.stack([a, b], 1), np.stack([c, total - c], 1)).min()


def test_exact_split_beats_a_dense_grid_and_meets_the_kkt_condition(there_and_back, energy_answers):
    _, _, cycle, ct = there_and_back
    total, exact, _ = energy_answers
    best = exact.split
    assert best.feasible and np.sum(best.tf) == pytest.approx(total, rel=1e-13)
    assert best.total <= exact.grid_split.total
    # a dense brute force over (m_1, m_2, t_1), independent of the tables and the convolution
    m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 13)
    t1 = np.linspace(0.3, 0.7, 41) * total
    mm1, mm2, tt1 = (a.ravel() for a in np.meshgrid(m, m, t1, indexing="ij"))
    e = _batch(cycle, np.stack([mm1, mm2], 1), np.stack([tt1, total - tt1], 1))
    assert np.isfinite(e).any()
    assert best.total <= e.min() * (1 + 1e-12)
    # the polish is the continuous optimum: a zoomed brute force around it finds nothing better by 1e-7
    assert best.total <= _zoom(cycle, best) * (1 + 1e-7)
    # the optimality condition: both moves interior, off their limits, one common marginal dE_k*/dt_k
    mg = exact.marginals
    assert mg.interior.all() and not mg.at_bound.any() and not mg.limited.any() and not mg.kinked.any()
    assert mg.holds and mg.spread == 0.0 and mg.smooth_spread < 1e-9 and mg.common < 0
    # off the limits E_k* = E_k(index_m*_k, t): its marginal is dE_k/dt there (envelope theorem), here by a
    # central difference of the evaluator (h = 1e-5 t_k: truncation ~1e-10 relative)
    for k in range(2):
        h = 1e-5 * best.tf[k]
        e = _move_energy(cycle, k, np.full(2, best.index_m[k]), best.tf[k] + np.array([-h, h]))
        assert (e[1] - e[0]) / (2 * h) == pytest.approx(mg.dE_dt[k], rel=1e-7)
    inside = (best.index_m > INDEX_M_MIN) & (best.index_m < INDEX_M_MAX)  # else dE/dm points out of the range
    assert np.all(np.abs(mg.dE_dm[inside]) < 1e-5 * abs(mg.common))
    assert np.all(mg.dE_dm[best.index_m == INDEX_M_MIN] > 0) and np.all(mg.dE_dm[best.index_m == INDEX_M_MAX] < 0)


def test_a_move_whose_energy_ignores_its_time_sits_at_its_bound(lift_then_route):
    """KKT with a bound: the lift's energy does not depend on its time (dE/dt = 0 >= -lambda), so the optimum
    gives it tmin and route 1 the rest; the grid cannot hit tmin, the polish must."""
    cycle, ct = lift_then_route
    total = 1.3 * ct.motion_time
    exact = C.exact_cycle_energy(cycle, total, ct, t_steps=T_STEPS, index_m_grid=M_GRID)
    best, mg = exact.split, exact.marginals
    assert best.feasible and np.sum(best.tf) == pytest.approx(total, rel=1e-13)
    assert best.tf[0] == pytest.approx(ct.moves[0].tf, rel=1e-9) and exact.grid_split.tf[0] > ct.moves[0].tf
    assert best.total < exact.grid_split.total
    assert mg.at_bound.tolist() == [True, False] and mg.interior.tolist() == [False, True]
    assert mg.bound_ok and mg.holds and mg.common < 0
    # the lift's E* hardly depends on its time (only through the trapezoid rule's error): its marginal from
    # above, along its frontier, against a one-sided difference quotient on a frontier found by bisection
    fl = C.move_floors(cycle, ct.moves)
    assert abs(mg.dE_dt_plus[0]) < 1e-5 * abs(mg.common) and mg.dE_dt_minus[0] == -np.inf
    falling = best.index_m[0] <= fl.index_m[0]
    h = 1e-6 * best.tf[0]
    _, _, above = _frontier_quotients(cycle, 0, best.tf[0] + h, fl.index_m[0], falling, h)
    assert above == pytest.approx(mg.dE_dt_plus[0], rel=1e-3)
    # the oracle: route 1 alone at T - tmin_lift (a brute force in its index_m) plus the lift's constant energy
    rest = total - ct.moves[0].tf
    m = np.linspace(max(best.index_m[1] - 2e-3, INDEX_M_MIN), min(best.index_m[1] + 2e-3, INDEX_M_MAX), 2 * P)
    e = _batch(cycle, np.stack([np.full(m.size, ct.moves[0].index_m), m], 1),
               np.stack([np.full(m.size, ct.moves[0].tf), np.full(m.size, rest)], 1))
    assert best.total <= e.min() * (1 + 1e-7)
    assert best.total <= _zoom(cycle, best, t_lo=True) * (1 + 1e-7)


def test_an_optimum_on_a_kink_of_a_moves_frontier(there_and_back):
    """Close to the minimum cycle time both moves run on their limits (the minimiser of E_k*(t) on the
    frontier r = 1), and the optimum puts the second move where the sample that binds on its frontier changes:
    E_2*(t) has a kink there, its one-sided marginals differ and the common multiplier lies between them, while
    the first move's marginal is that multiplier. The marginals are checked against one-sided difference
    quotients of E* on a frontier found by bisection of tf_min (h = 1e-6 t: truncation ~1e-6 relative)."""
    _, _, cycle, ct = there_and_back
    total = 1.05 * ct.motion_time
    exact = C.exact_cycle_energy(cycle, total, ct, t_steps=T_STEPS, index_m_grid=M_GRID)
    best, mg = exact.split, exact.marginals
    assert best.feasible and np.sum(best.tf) == pytest.approx(total, rel=1e-13)
    assert best.total <= exact.grid_split.total and np.all(best.ratio == pytest.approx(1.0, abs=1e-9))
    assert best.total <= _zoom(cycle, best) * (1 + 1e-7)
    assert mg.limited.all() and mg.interior.all() and mg.kinked.tolist() == [False, True]
    assert mg.holds and mg.spread == 0.0 and mg.common < 0
    assert mg.dE_dt_minus[1] < mg.common < mg.dE_dt_plus[1]
    assert mg.dE_dt_plus[1] - mg.dE_dt_minus[1] > 1e-3 * abs(mg.common)
    assert mg.dE_dt[0] == pytest.approx(mg.common, rel=1e-9)
    fl = C.move_floors(cycle, ct.moves)
    for k in range(2):
        falling = best.index_m[k] <= fl.index_m[k]
        e, below, above = _frontier_quotients(cycle, k, best.tf[k], fl.index_m[k], falling, 1e-6 * best.tf[k])
        assert e[1] == pytest.approx(best.energy[k], rel=1e-9)
        assert below == pytest.approx(mg.dE_dt_minus[k], rel=1e-4)
        assert above == pytest.approx(mg.dE_dt_plus[k], rel=1e-4)


def test_ga_within_1e4_of_the_exact_split(energy_answers):
    total, exact, ga = energy_answers
    assert ga.feasible and np.sum(ga.split.tf) == pytest.approx(total, rel=1e-12)
    assert exact.split.total <= ga.split.total * (1 + 1e-12)
    assert ga.split.total <= exact.split.total * (1 + 1e-4)  # with the cycle GA's 2 elites (seed 0: 5.9e-10)


def test_below_min_cycle_time_is_an_infeasible_answer(there_and_back):
    _, _, cycle, ct = there_and_back
    res = C.exact_cycle_energy(cycle, 0.9 * ct.motion_time, ct)
    assert not res.feasible and res.split is None and res.min_motion_time == ct.motion_time
    ga = C.ga_cycle_energy(cycle, 0.9 * ct.motion_time, ct.moves, jax.random.PRNGKey(0))
    assert not ga.feasible and ga.split is None


def test_stick_breaking_covers_the_simplex():
    floors = np.asarray([0.1, 0.2, 0.3])
    u = np.asarray([[0.5, 0.5, 0.5, 0.25, 0.5], [0.0, 1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])
    m, t = (np.asarray(a) for a in C.split_of_genes(u, floors, 1.6, INDEX_M_MIN, INDEX_M_MAX))
    np.testing.assert_allclose(np.sum(t, 1), 1.6, rtol=1e-15)
    np.testing.assert_allclose(t[0], [0.1 + 0.25, 0.2 + 0.375, 0.3 + 0.375], rtol=1e-14)
    np.testing.assert_allclose(t[1], [1.1, 0.2, 0.3], rtol=1e-14)
    np.testing.assert_allclose(t[2], [0.1, 1.2, 0.3], rtol=1e-14)
    assert m[1, 1] == INDEX_M_MAX and m[1, 0] == INDEX_M_MIN


def test_holding_a_configuration_costs_the_copper_loss_against_gravity(robot):
    """A dwell on the PUMA 560 (drives): the holding torque is the gravity torque rnea(q, 0, 0), which is also
    the gradient of the potential energy (an identity), and the bus power is sum_i R_i (tau_i / (N_i k_t_i))^2
    by hand from the robot's drive constants; without drives (the thesis robot) holding costs nothing."""
    from trajax.dynamics import potential_energy, rnea
    from trajax.parsers import builtin_robot

    puma = builtin_robot("puma560")
    q = np.radians([10.0, -30.0, 40.0, 15.0, 20.0, -5.0])
    h = C.holding(puma, q)
    tau = np.asarray(rnea(puma, jax.numpy.asarray(q), jax.numpy.zeros(6), jax.numpy.zeros(6)))
    np.testing.assert_allclose(h.torque, tau, rtol=1e-14, atol=1e-12)
    grad_pe = jax.jit(jax.grad(lambda x: potential_energy(puma, x)))(q)  # jitted: op by op it takes 1.3 s
    np.testing.assert_allclose(h.torque, np.asarray(grad_pe), rtol=1e-10, atol=1e-10)
    current = tau / (np.asarray(puma.gear_ratio) * np.asarray(puma.torque_constant))
    np.testing.assert_allclose(h.current, current, rtol=1e-14, atol=1e-15)
    power = float(np.sum(np.asarray(puma.resistance) * current**2))
    assert h.power > 1.0 and h.power == pytest.approx(power, rel=1e-13)
    assert C.dwell_energy(puma, q, 0.4) == {"thesis": 0.0, "electrical": pytest.approx(0.4 * power, rel=1e-13)}
    assert not robot.has_drives and C.holding(robot, q).power == 0.0
