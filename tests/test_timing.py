"""The timing seam and the best timing of a path (trajax.timing) against independent oracles: TOPP-RA with
Pinocchio's inverse dynamics for the least time, every octic as a feasible timing for the least energy, the
energy identities on sampled trajectories, grid refinement, and the solver's optimality conditions recomputed
from its vectors."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from trajax.compiled import path_points, trajectory_breakdown
from trajax.evaluators import evaluate_jit
from trajax.joint_path import joint_line_path
from trajax.profiles import INDEX_M_MAX, INDEX_M_MIN
from trajax.parsers import builtin_robot
from trajax.robot import with_drives
from trajax.timing import (GridScaling, ProfileScaling, Trajectory, evaluate_trajectory, optimal_timing,
                           path_dynamics)
from trajax.timing.conic import kkt_residuals

K = 400  # grid intervals of every program here (one path-tables program of 2 K + 1 nodes for all tests)
N = 1001  # samples of the resampled evaluations (evaluate_jit's reference count in the suite)
N_FINE = 4001
# The program (Simpson's rule in s) against its own trajectory sampled uniformly in time: the trapezoid rule
# across a jump of the piecewise-constant path acceleration errs by about half the jump in power times the
# step (a bang-bang start at ~100 W: ~0.02 J per jump at 1 ms). Measured on the thesis routes at K = 200 and
# 400: <= 3.9e-3 relative at N = 1001 and <= 8.1e-4 at N = 4001.
RESAMPLE_RTOL = 5e-3
RESAMPLE_RTOL_FINE = 1.5e-3
RATIO_SLACK = 1e-3  # the limits hold at the collocation points; between them, to this
KKT_TOL = 1e-6
DRIVES = dict(gear_ratio=[62.6, 107.8, 53.7, 76.0, 71.9, 76.7],
              rotor_inertia=[4.1e-5, 2.7e-5, 1.6e-5, 4.4e-7, 1.8e-6, 5.0e-7],
              coulomb=[5.3, 1.4, 0.50, 1.4e-2, 4.7e-2, 8.3e-3],
              resistance=[0.43, 0.28, 0.16, 0.088, 0.37, 0.10],
              torque_constant=[0.045, 0.030, 0.017, 1e-3, 4e-3, 1e-3])


@pytest.fixture(scope="module")
def dynamics(robot, paths):
    """{route: PathDynamics at K intervals} of the thesis routes."""
    return {n: path_dynamics(robot, paths[n], K) for n in (1, 2, 3)}


@pytest.fixture(scope="module")
def least_time(robot, paths, dynamics):
    return {n: optimal_timing(robot, paths[n], "time", dynamics=dynamics[n]) for n in (1, 2, 3)}


@pytest.fixture(scope="module")
def least_energy(robot, paths, dynamics):
    """{route: the least thesis energy at T = 1 s}."""
    return {n: optimal_timing(robot, paths[n], "thesis", 1.0, dynamics=dynamics[n]) for n in (1, 2, 3)}


def _resampled(robot, path, answer, samples=N):
    return evaluate_trajectory(robot, Trajectory(path, answer.scaling), samples=samples)


def _toppra_time(robot, path_s, path_q, gridpoints):
    """TOPP-RA's least time on the spline through (s, q) with Pinocchio's RNEA for the torque limits."""
    import pinocchio as pin
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    from trajax.pinocchio_model import build_model

    model = build_model(robot)
    data = model.createData()
    offset = np.asarray(robot.theta_offset, float)
    inv_dyn = lambda q, qd, qdd: pin.rnea(model, data, np.asarray(q) + offset, np.asarray(qd), np.asarray(qdd))
    tau_max, qd_max = np.asarray(robot.tau_max), np.asarray(robot.qd_max)
    torque = constraint.JointTorqueConstraint(inv_dyn, np.stack([-tau_max, tau_max], axis=1), np.zeros(6),
                                              discretization_scheme=constraint.DiscretizationType.Interpolation)
    speed = constraint.JointVelocityConstraint(np.stack([-qd_max, qd_max], axis=1))
    spline = toppra.SplineInterpolator(path_s, path_q)
    grid = np.linspace(0.0, float(path_s[-1]), gridpoints)
    instance = algo.TOPPRA([speed, torque], spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    return float(instance.compute_trajectory(0.0, 0.0).duration)


@pytest.mark.parametrize("route", [1, 2, 3])
def test_least_time_equals_toppra(robot, paths, least_time, route):
    """The cone program's least time equals TOPP-RA's on the same joint path and grid to 1e-3 relative
    (measured: <= 1.4e-5), and its resampled trajectory meets the limits."""
    from trajax.evaluators.path_tables import build_tables

    tables = build_tables(robot, paths[route], grid=2 * K + 1)
    topp = _toppra_time(robot, np.asarray(tables.s), np.asarray(tables.q), K + 1)
    answer = least_time[route]
    assert answer.feasible and answer.global_optimum
    assert answer.duration == pytest.approx(topp, rel=1e-3)
    assert answer.value == pytest.approx(answer.duration, rel=1e-6)  # the cones are tight at the optimum
    summary = _resampled(robot, paths[route], answer).summary
    assert bool(summary.ok)
    assert float(summary.max_torque_ratio) <= 1 + RATIO_SLACK
    assert float(summary.max_speed_ratio) <= 1 + RATIO_SLACK
    assert float(summary.max_torque_ratio) > 0.99  # time-optimal: a limit is active


@pytest.mark.parametrize("route", [1, 2, 3])
def test_least_energy_is_below_every_octic(robot, paths, least_energy, path_evaluator, route):
    """Every octic of duration T is a feasible timing of the path, so the least energy at T bounds the best
    octic from below (here by 7-42 %); the resampled energy agrees with the program's to RESAMPLE_RTOL, the
    motion lasts T (the duration bound is active) and meets the limits."""
    answer = least_energy[route]
    assert answer.feasible and answer.global_optimum
    ev = path_evaluator(route)
    m = np.linspace(INDEX_M_MIN, INDEX_M_MAX, 64)
    octic = ev(jnp.asarray(m), jnp.ones(64))
    best_octic = float(np.min(np.where(np.asarray(octic.feasible), np.asarray(octic.energy), np.inf)))
    summary = _resampled(robot, paths[route], answer).summary
    fine = _resampled(robot, paths[route], answer, N_FINE).summary
    assert answer.value < best_octic
    assert float(summary.energy) < best_octic
    assert float(summary.energy) == pytest.approx(answer.value, rel=RESAMPLE_RTOL)
    assert float(fine.energy) == pytest.approx(answer.value, rel=RESAMPLE_RTOL_FINE)
    assert answer.duration == pytest.approx(1.0, rel=1e-4)
    assert float(summary.max_torque_ratio) <= 1 + RATIO_SLACK
    assert float(summary.max_speed_ratio) <= 1 + RATIO_SLACK


def test_a_longer_duration_never_costs_more(robot, paths, dynamics, least_energy):
    """E*(T) is non-increasing in T (a motion that may end by T may end by any T' > T), and the octic's own
    least energy at T is above it, for several T."""
    values = [optimal_timing(robot, paths[1], "thesis", T, dynamics=dynamics[1]).value for T in (0.5, 0.7)]
    values.append(least_energy[1].value)
    assert values[0] >= values[1] >= values[2]


def test_kkt_conditions_recomputed(robot, dynamics, least_time, least_energy):
    """The optimality conditions from the returned primal and dual vectors (not the solver's own flag): primal
    and dual residuals, cone membership and duality gap are small; a perturbed primal point fails them."""
    from trajax.timing import optimal as opt

    for answer in (*least_time.values(), *least_energy.values()):
        assert max(answer.kkt) < KKT_TOL, answer.kkt
    prog, _ = opt._program(robot, dynamics[2], "thesis", 1.0, np.ones(2 * K + 1), sd_start=0.0, sd_end=0.0,
                           path_jerk_max=None, viscous=False)
    sol, data = prog.solve()
    assert max(kkt_residuals(sol, data)) < KKT_TOL
    worse = sol._replace(x=sol.x * (1 + 1e-3))
    assert kkt_residuals(worse, data).primal > 100 * KKT_TOL


def test_rows_left_out_cannot_bind(robot, dynamics):
    """The limit rows ``_binding_rows`` leaves out are implied by the others: the program with every row has the
    same optimum (both solved tightly), and the pruned program's solution meets every row it left out; on
    route 1 as it is (torque-limited) and with its speed limits tightened until they bind too."""
    from trajax.timing import optimal as opt

    common = dict(sd_start=0.0, sd_end=0.0, path_jerk_max=None, viscous=False)
    tau_max = np.tile(np.asarray(robot.tau_max, float), K) * (1.0 - opt.LIMIT_MARGIN)
    for pd in (dynamics[1], dynamics[1]._replace(speed_bound=0.05 * dynamics[1].speed_bound)):
        pruned, v = opt._program(robot, pd, "time", None, np.ones(2 * K + 1), **common)
        full, _ = opt._program(robot, pd, "time", None, np.ones(2 * K + 1), prune=False, **common)
        a, data_pruned = pruned.solve(tol=1e-10)
        b, data_full = full.solve(tol=1e-10)
        assert data_pruned.A.shape[0] < 0.5 * data_full.A.shape[0]
        assert a.objective == pytest.approx(b.objective, rel=1e-7)
        bb = a.x[v.b]
        alpha, beta, gamma = opt._limit_lines(pd, v, tau_max)
        assert np.max((alpha * bb[:-1, None] + beta * bb[1:, None] - gamma) / np.abs(gamma)) < 1e-9
        speed = pd.speed_bound * (1.0 - opt.LIMIT_MARGIN) ** 2
        assert np.all(bb <= speed[0::2] * (1 + 1e-9)) and np.all(0.5 * (bb[:-1] + bb[1:]) <= speed[1::2] * (1 + 1e-9))


def test_thesis_energy_identity_in_time_and_in_path(robot, paths, least_energy):
    """sum_i int |tau_i qd_i| dt = sum_i int |tau_i q'_i| ds on sampled trajectories (qd = q' s_dot, dt =
    ds / s_dot): the direct evaluator's eq. 5.2 against a quadrature in s of the same samples, for an octic
    and for the optimal timing."""
    path = paths[3]
    octic = Trajectory(path, ProfileScaling(jnp.asarray(path.length), jnp.asarray(1.7), jnp.asarray(1.2)))
    for traj, rtol in ((octic, 1e-5), (Trajectory(path, least_energy[3].scaling), 2e-3)):
        ev = evaluate_trajectory(robot, traj, samples=N_FINE)
        s = np.asarray(ev.s)
        qp = np.asarray(path_points(path, ev.s).dq)
        integrand = np.sum(np.abs(np.asarray(ev.tau) * qp), axis=1)
        in_s = float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(s)))
        assert float(ev.summary.energy) == pytest.approx(in_s, rel=rtol)


def test_profile_scaling_is_the_evaluators_trajectory(robot, paths):
    """The octic and trapezoid as ProfileScalings through evaluate_trajectory are evaluate_jit's trajectories."""
    path = paths[2]
    for profile, shape, tf in (("octic", 1.8, 0.9), ("trapezoid", 1.5, 1.1)):
        sc = ProfileScaling(jnp.asarray(path.length), jnp.asarray(shape), jnp.asarray(tf), profile)
        a = evaluate_trajectory(robot, Trajectory(path, sc), samples=N)
        b = evaluate_jit(robot, path, shape, tf, samples=N, profile=profile)
        np.testing.assert_allclose(np.asarray(a.tau), np.asarray(b.tau), rtol=1e-12, atol=1e-9)
        assert float(a.summary.energy) == pytest.approx(float(b.summary.energy), rel=1e-12)


def test_grid_scaling_is_exact_in_time():
    """A GridScaling's s(t) reaches every node at its node time with s_dot = sqrt(b), and its s_ddot is the
    derivative of s_dot (finite differences of the sampled scaling)."""
    s = jnp.linspace(0.0, 2.0, 6)
    b = jnp.asarray([0.0, 0.5, 1.5, 2.0, 0.3, 0.0])
    sc = GridScaling(s, b)
    tk = np.asarray(sc.node_times)
    at = sc.sample(jnp.asarray(tk))
    np.testing.assert_allclose(np.asarray(at.s), np.asarray(s), atol=1e-12)
    np.testing.assert_allclose(np.asarray(at.sd), np.sqrt(np.asarray(b)), atol=1e-12)
    t = jnp.linspace(0.0, float(sc.duration), 20001)
    x = sc.sample(t)
    dt = float(t[1] - t[0])
    np.testing.assert_allclose(np.gradient(np.asarray(x.s), dt)[1:-1], np.asarray(x.sd)[1:-1], atol=2e-3)


def test_too_short_a_duration_is_an_answer(robot, paths, dynamics, least_time):
    """Asked for less than the least time, the energy program is infeasible: an answer with the least time."""
    tmin = least_time[1].value
    answer = optimal_timing(robot, paths[1], "thesis", 0.9 * tmin, dynamics=dynamics[1])
    assert not answer.feasible and answer.scaling is None
    assert answer.min_time == pytest.approx(tmin, rel=1e-6)


def test_limits_no_timing_meets(robot, paths):
    """A torque limit below the static gravity torque: no timing exists, and that is an answer."""
    weak = dataclasses.replace(robot, tau_max=robot.tau_max * 1e-3)
    answer = optimal_timing(weak, paths[1], "time", intervals=K)
    assert not answer.feasible and answer.min_time is None


def test_end_speeds_and_the_path_jerk_bound(robot, paths, dynamics, least_time, least_energy):
    """Given end speeds are met and a flying start is faster than rest to rest; a path-jerk bound holds on the
    answer's accelerations and costs energy (the bounded problem's feasible set is a subset)."""
    flying = optimal_timing(robot, paths[1], "time", sd_start=0.3, sd_end=0.2, dynamics=dynamics[1])
    assert float(flying.scaling.b[0]) == pytest.approx(0.09, abs=1e-7)
    assert float(flying.scaling.b[-1]) == pytest.approx(0.04, abs=1e-7)
    assert flying.value < least_time[1].value
    jerk = 2000.0
    smooth = optimal_timing(robot, paths[1], "thesis", 1.0, path_jerk_max=jerk, dynamics=dynamics[1])
    a = np.concatenate([[0.0], np.asarray(smooth.scaling.acceleration), [0.0]])
    h = float(paths[1].length) / K
    assert np.max(np.abs(np.diff(a))) / h <= jerk * (1 + 1e-6)
    free = np.concatenate([[0.0], np.asarray(least_energy[1].scaling.acceleration), [0.0]])
    assert np.max(np.abs(np.diff(free))) / h > jerk  # the bound is active
    assert smooth.value > least_energy[1].value


def test_refining_the_grid_moves_the_energy_little(robot, paths, least_energy):
    """K = 200 against K = 400 on route 2: the programs' values within 2e-3 (measured 1.2e-3) and the answers'
    own trajectories sampled at N_FINE within 4e-3 (measured 2.3e-3). The optimum converges about linearly in
    1 / K (7.3457, 7.3367, 7.3315 J at K = 200, 400, 1000): a bang-bang motion's switching points are resolved
    to one interval."""
    coarse = optimal_timing(robot, paths[2], "thesis", 1.0, intervals=K // 2)
    fine = least_energy[2]
    assert coarse.value == pytest.approx(fine.value, rel=2e-3)
    e = [float(_resampled(robot, paths[2], a, N_FINE).summary.energy) for a in (coarse, fine)]
    assert e[0] == pytest.approx(e[1], rel=4e-3)


@pytest.fixture(scope="module")
def drive_arm(robot):
    """The thesis arm with PUMA-class drives without viscous friction (a convex problem) and eta = 1."""
    return with_drives(robot, **DRIVES, regen_efficiency=1.0)


def test_least_bus_energy_balances_its_own_trajectory(drive_arm, paths):
    """With eta = 1 the least bus energy E_elec equals dPE + friction + copper loss of its own sampled
    trajectory (rest to rest), and the program's value agrees with the sampled E_elec; with copper losses
    the cheapest motion ends before the duration allowed, and every octic at T costs more."""
    answer = optimal_timing(drive_arm, paths[1], "electrical", 1.0, intervals=K)
    assert answer.feasible and answer.global_optimum
    assert answer.duration < 0.9  # slow motion pays holding current: it ends early
    ev = _resampled(drive_arm, paths[1], answer, N_FINE)
    parts = trajectory_breakdown(drive_arm, ev.q, ev.qd, ev.tau, answer.duration / (N_FINE - 1))
    rhs = float(parts.delta_pe + parts.friction + parts.copper)
    assert float(ev.summary.energy_electrical) == pytest.approx(rhs, rel=1e-3)
    assert float(ev.summary.energy_electrical) == pytest.approx(answer.value, rel=RESAMPLE_RTOL)
    for m in (INDEX_M_MIN, 1.8, INDEX_M_MAX):
        octic = evaluate_jit(drive_arm, paths[1], m, 1.0, samples=N).summary
        assert float(octic.energy_electrical) > answer.value


def test_viscous_friction_by_sequential_convex_programming(drive_arm, paths):
    """Viscous friction: the iteration converges to a feasible local optimum, says it is local, and lies
    between the convex relaxation's lower bound and the same problem's octics."""
    viscous = with_drives(drive_arm, viscous=[1.19, 1.27, 0.31, 5.4e-3, 2.3e-2, 3.2e-3])
    answer = optimal_timing(viscous, paths[1], "thesis", 1.0, intervals=K // 2)
    assert answer.feasible and not answer.global_optimum and answer.iterations >= 3
    assert answer.lower_bound is not None and answer.lower_bound <= answer.value
    ev = _resampled(viscous, paths[1], answer).summary
    assert float(ev.max_torque_ratio) <= 1 + RATIO_SLACK
    assert float(ev.energy) == pytest.approx(answer.value, rel=RESAMPLE_RTOL)
    octic = evaluate_jit(viscous, paths[1], INDEX_M_MIN, 1.0, samples=N).summary
    assert float(octic.energy) > answer.value


def test_a_joint_move_of_another_arm(paths):
    """The same program on a 7-joint joint-space line (no IK): least time below the quintic's at its own
    least feasible duration, found by bisection of the evaluator."""
    panda = builtin_robot("panda")
    q0 = jnp.asarray(np.deg2rad([0, -30, 0, -120, 0, 90, 45]))
    q1 = jnp.asarray(np.deg2rad([60, 10, -20, -80, 30, 120, 0]))
    path = joint_line_path(panda, q0, q1)
    answer = optimal_timing(panda, path, "time", intervals=K)
    assert answer.feasible
    summary = evaluate_trajectory(panda, Trajectory(path, answer.scaling), samples=N).summary
    assert float(summary.max_torque_ratio) <= 1 + RATIO_SLACK and float(summary.max_speed_ratio) <= 1 + RATIO_SLACK
    lo, hi = 0.05, 10.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        ok = bool(evaluate_jit(panda, path, 0.0, mid, samples=N, profile="quintic").summary.feasible)
        lo, hi = (lo, mid) if ok else (mid, hi)
    assert answer.duration < hi


def test_a_cycles_best_timing_splits_its_time_exactly(robot, paths, dynamics, least_time, least_energy):
    """optimal_cycle over the three routes as one cycle: its least motion time is the sum of the moves' least
    times; at a motion time T its least energy is below the equal split's, each move re-solved alone at the
    duration the program gave it adds up to the same energy (the split is the program's, not a search's), and
    moving time from one move to another costs energy (E_k*(t) convex: no split does better)."""
    from trajax.timing import optimal_cycle

    pds = [dynamics[n] for n in (1, 2, 3)]
    moves = [paths[n] for n in (1, 2, 3)]
    fastest = optimal_cycle(robot, moves, "time", dynamics=pds)
    assert fastest.value == pytest.approx(sum(least_time[n].value for n in (1, 2, 3)), rel=1e-6)
    best = optimal_cycle(robot, moves, "thesis", 3.0, dynamics=pds)
    assert best.feasible and max(best.kkt) < KKT_TOL
    assert best.motion_time == pytest.approx(3.0, rel=1e-7) and best.motion_time <= 3.0 + 1e-12  # the bound binds
    equal = sum(least_energy[n].value for n in (1, 2, 3))  # each route at 1 s
    assert best.value < equal
    alone = [optimal_timing(robot, p, "thesis", T, dynamics=d).value for p, d, T in zip(moves, pds, best.durations)]
    assert sum(alone) == pytest.approx(best.value, rel=1e-6)
    d = 0.05
    shifted = (optimal_timing(robot, moves[1], "thesis", best.durations[1] + d, dynamics=pds[1]).value
               + optimal_timing(robot, moves[2], "thesis", best.durations[2] - d, dynamics=pds[2]).value
               + alone[0])
    assert shifted > best.value
    short = optimal_cycle(robot, moves, "thesis", 0.9 * fastest.value, dynamics=pds)
    assert not short.feasible and short.min_time == pytest.approx(fastest.value, rel=1e-6)


def test_a_cycle_with_viscous_friction_by_sequential_convex_programming(drive_arm, paths):
    """A cycle whose drives have viscous friction: sequential convex programming over both moves at once gives
    a feasible local optimum that says so, ends by the motion time, lies above the convex relaxation's lower
    bound, agrees with its moves' sampled energies and is below the octics' equal split."""
    from trajax.timing import optimal_cycle

    viscous = with_drives(drive_arm, viscous=[1.19, 1.27, 0.31, 5.4e-3, 2.3e-2, 3.2e-3])
    moves = [paths[1], paths[2]]
    best = optimal_cycle(viscous, moves, "thesis", 2.0, intervals=K // 2)
    assert best.feasible and not best.global_optimum and best.iterations >= 3
    assert best.lower_bound is not None and best.lower_bound <= best.value
    assert best.motion_time <= 2.0 + 1e-12
    sampled = [evaluate_trajectory(viscous, Trajectory(p, sc), samples=N).summary
               for p, sc in zip(moves, best.scalings)]
    assert max(float(s.max_torque_ratio) for s in sampled) <= 1 + RATIO_SLACK
    assert sum(float(s.energy) for s in sampled) == pytest.approx(best.value, rel=RESAMPLE_RTOL)
    octics = sum(float(evaluate_jit(viscous, p, INDEX_M_MIN, 1.0, samples=N).summary.energy) for p in moves)
    assert best.value < octics
