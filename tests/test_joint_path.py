"""The joint-path sources against independent oracles: the numerical IK against the closed form, the
path-dynamics tables against the direct evaluator on the closed form (tests/test_path_dynamics.py), the
numerical IK (the UR5's line with a turn, tests/test_cli_urdf.py) and a joint-space move (here), and the
work-energy identity along a joint-space move."""
import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trajax.compiled import (CONTINUATION_CHUNK, PATH_POINTS, numerical_ik_path, path_points,
                             position_limit_violation, solve_path, solve_pose)
from trajax.dynamics import potential_energy
from trajax.errors import RouteError
from trajax.evaluators import batch_summary, evaluate_jit, make_path_evaluator
from trajax.joint_path import (IK_SINGULAR_SIGMA, IK_TOLERANCE, NumericalIKPath, closed_form_path,
                               joint_line_path, pose_residual, pose_residual_and_jacobian)
from trajax.parsers import builtin_robot, load_robot
from trajax.route import make_route, rotation_log, rpy_to_matrix, thesis_route
from trajax.xla_options import ONE_SHOT

ROBOT = builtin_robot()
N = 101  # samples per trajectory: the properties do not depend on the count
GRID = 1025  # table nodes: Hermite error ~1e-11 relative on these paths
S = 129  # points per path check: one shape, so that each path type's sample3 compiles once per session
sample3 = jax.jit(lambda path, s: path.sample(s, 3))
sample2 = jax.jit(lambda path, s: path.sample(s, 2))  # where the third derivative is not checked: a cheaper compile


def along(route) -> jnp.ndarray:
    """S arc lengths from 0 to the route's length."""
    return jnp.linspace(0.0, 1.0, S) * route.length


def start_of(closed, route, sample=sample3) -> np.ndarray:
    """q at s = 0 of a closed-form path [n] (sampled at the S points, the shape every test uses)."""
    return np.asarray(sample(closed, along(route)).q[0])


@jax.jit
def poses_along(route, q, s):
    """fk of q [N, n] and the route's own pose at s [N]: (position, rotation, route position, route rotation)."""
    from trajax.kinematics import fk
    from trajax.route import orientation, point

    pose = jax.vmap(lambda qi: fk(ROBOT, qi))(q)
    return (pose.position, pose.rotation, jax.vmap(lambda x: point(route, x))(s),
            jax.vmap(lambda x: orientation(route, x))(s))


@pytest.fixture(scope="module")
def route1_paths():
    route = thesis_route(1)
    closed = closed_form_path(ROBOT, route)
    return closed, numerical_ik_path(ROBOT, route, start_of(closed, route) + 0.1)  # seeded 0.1 rad off the solution


@pytest.mark.parametrize("number", [1, 3])
def test_numerical_ik_equals_the_closed_form(route1_paths, number):
    route = thesis_route(number)
    closed = closed_form_path(ROBOT, route) if number != 1 else route1_paths[0]
    numerical = route1_paths[1] if number == 1 else numerical_ik_path(
        ROBOT, route, start_of(closed, route) - 0.05)
    s = along(route)
    a, b = sample3(closed, s), sample3(numerical, s)
    assert bool(a.valid) and bool(b.valid)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-10)  # rad
    # derivatives by the implicit-function theorem vs nested forward mode of the closed form
    for got, want, tol in ((b.dq, a.dq, 1e-9), (b.ddq, a.ddq, 1e-8), (b.dddq, a.dddq, 1e-6)):
        np.testing.assert_allclose(got, want, rtol=0, atol=tol * max(1.0, float(np.max(np.abs(want)))))


def test_path_points_padded_are_the_path_at_its_points(route1_paths):
    """path_points (one program at PATH_POINTS points, fewer padded by repeating the last) against the path
    sampled at the S points alone, to third order, on the closed form and the numerical IK: the padding
    changes nothing but rounding."""
    for path in route1_paths:
        s = along(path.route)
        got, want = path_points(path, s), sample3(path, s)
        assert got.q.shape == want.q.shape and S < PATH_POINTS and bool(got.valid)
        for a, b in ((got.s, want.s), (got.q, want.q), (got.dq, want.dq), (got.ddq, want.ddq), (got.dddq, want.dddq)):
            b = np.asarray(b)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, float(np.abs(b).max())))


def test_solve_path_in_chunks_is_the_one_continuation(route1_paths):
    """solve_path runs the continuation in chunks of CONTINUATION_CHUNK samples (here three, the last one
    padded) and gives the q and diagnostics of one scan over every sample; a program that samples the path from such a
    solution gives the path's own points (what the table build and the answer's joint states do)."""
    numerical = route1_paths[1]
    s = jnp.linspace(0.0, 1.0, 2 * CONTINUATION_CHUNK + 7) * numerical.length
    solution = solve_path(numerical, s)
    np.testing.assert_array_equal(solution.s, s)
    q, diagnostics = jax.jit(lambda path, x: path.solve(x))(numerical, s)
    np.testing.assert_allclose(solution.q, q, rtol=0, atol=1e-15)
    for got, want in zip(solution.diagnostics, diagnostics):  # the jump at a chunk's start from the last one's end
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-15)
    s = along(numerical.route)
    solved = solve_path(numerical, s)
    given = (jax.jit(lambda path, sol: path.sample(sol.s, 2, solution=sol)).lower(numerical, solved)
             .compile(compiler_options=dict(ONE_SHOT))(numerical, solved))  # as the one-shot programs run it
    own = sample3(numerical, s)
    assert bool(given.valid) and bool(own.valid)
    for got, want in zip(given[1:4], own[1:4]):  # q and its first two s-derivatives
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, float(np.max(np.abs(want)))))


def test_numerical_ik_reports_the_wrist_singularity_of_route_2():
    route = thesis_route(2)
    start = start_of(closed_form_path(ROBOT, route), route)
    with pytest.raises(RouteError, match=r"cannot follow the route at s = 0\.0\d+ m .*singular") as info:
        numerical_ik_path(ROBOT, route, start, check_samples=4097)
    assert f"{IK_SINGULAR_SIGMA:g}" in str(info.value)


def test_solve_pose_reaches_the_closed_form_and_counts_its_iterations(route1_paths):
    """The start-pose solver (one compiled while loop) against the closed-form IK: from 0.1 rad off it lands
    on the closed-form start; from that start it stops at once (|F| < tol on the first check: 1 iteration,
    q unchanged); with tol = 0 it runs every one of max_iter iterations and never leaves the solution."""
    route = route1_paths[1].route
    want = start_of(route1_paths[0], route)
    q, norm, it = solve_pose(ROBOT, route.start, route.rotation, want + 0.1)
    assert norm < IK_TOLERANCE and 1 < it < 200
    np.testing.assert_allclose(q, want, rtol=0, atol=1e-10)
    assert norm == pytest.approx(float(jnp.linalg.norm(pose_residual(ROBOT, q, route.start, route.rotation))),
                                 rel=0, abs=1e-15)
    q1, norm1, it1 = solve_pose(ROBOT, route.start, route.rotation, want)
    assert it1 == 1 and np.array_equal(np.asarray(q1), want) and norm1 < IK_TOLERANCE
    q2, norm2, it2 = solve_pose(ROBOT, route.start, route.rotation, want + 0.1, tol=0.0)
    assert it2 == 200 and norm2 <= norm
    np.testing.assert_allclose(q2, want, rtol=0, atol=1e-10)


def _tilted_ur5():
    """The UR5 (axes along y and z in its joint frames) on a tilted base with a turned, offset tool."""
    ur5 = load_robot(str(Path(__file__).parent / "data" / "ur5.urdf"))
    return dataclasses.replace(ur5, base_rot=jnp.asarray(rpy_to_matrix([20.0, -35.0, 110.0])),
                               base_xyz=jnp.asarray([0.3, -0.2, 0.1]),
                               tool_rot=jnp.asarray(rpy_to_matrix([-60.0, 15.0, 45.0])),
                               tool_xyz=jnp.asarray([0.02, -0.05, 0.12]))


@pytest.mark.parametrize("robot", [ROBOT, _tilted_ur5()], ids=["thesis", "tilted_ur5"])
def test_closed_form_pose_jacobian_is_the_autodiff_one(robot):
    """The geometric Jacobian of the pose residual against jax.jacfwd of pose_residual, at random joint
    angles and targets (both the z-axis fast path and general axes with a base and tool rotation)."""
    assert robot.z_axes == (robot is ROBOT)
    rng = np.random.default_rng(7)
    both = jax.jit(lambda q, p, r: (pose_residual_and_jacobian(robot, q, p, r),
                                    pose_residual(robot, q, p, r),
                                    jax.jacfwd(pose_residual, argnums=1)(robot, q, p, r)))
    for _ in range(8):
        q = jnp.asarray(rng.uniform(-np.pi, np.pi, 6))
        target = jnp.asarray(rpy_to_matrix(rng.uniform(-180.0, 180.0, 3)))
        (f, jac), f_ref, jac_ref = both(q, jnp.asarray(rng.normal(size=3)), target)
        assert jac.shape == (6, 6)
        np.testing.assert_allclose(f, f_ref, rtol=0, atol=1e-15)
        np.testing.assert_allclose(jac, jac_ref, rtol=0, atol=2e-15)


def test_unreachable_start_is_a_clear_error():
    route = make_route([1.5, 0.0, 0.5], [1.4, 0.0, 0.5])  # 1.5 m: beyond the arm's 0.6 m reach
    with pytest.raises(RouteError, match="no solution at the route's start"):
        numerical_ik_path(ROBOT, route, np.zeros(6))


@pytest.fixture(scope="module")
def turning_paths():
    """A line with a turn: the closed-form path and the numerical IK's (both sampled by sample2)."""
    route = make_route((0.4, 0.1, 0.45), (0.25, -0.1, 0.4), (180.0, 0.0, 0.0), (160.0, 20.0, 30.0))
    closed = closed_form_path(ROBOT, route)
    return route, closed, numerical_ik_path(ROBOT, route, start_of(closed, route, sample2) + 0.05)


PANDA = builtin_robot("panda")  # 7 joints: joint-space moves work for any n


@pytest.fixture(scope="module")
def joint_move():
    q0 = np.radians([10.0, -40.0, 20.0, -120.0, -50.0, 90.0, 15.0])  # inside Franka's joint limits
    q1 = np.radians([-70.0, 30.0, -35.0, -60.0, 40.0, 150.0, 120.0])
    return joint_line_path(PANDA, q0, q1)


def test_panda_home_pose_is_the_published_one():
    """At q = 0 Franka's flange is at (0.088, 0, 0.926) m, pointing down."""
    from trajax.kinematics import fk

    pose = fk(PANDA, jnp.zeros(7))
    np.testing.assert_allclose(pose.position, [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(pose.rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-12)


def test_joint_move_work_equals_potential_energy_change(joint_move):
    """Rest to rest: int tau . qd dt = Delta PE (kinetic energy returns to 0)."""
    res = evaluate_jit(PANDA, joint_move, 1.8, 1.2, samples=2001)
    d_pe = float(potential_energy(PANDA, res.q[-1]) - potential_energy(PANDA, res.q[0]))
    np.testing.assert_allclose(float(res.summary.work), d_pe, rtol=1e-6)  # trapezoid rule at 2001 samples
    np.testing.assert_allclose(res.q[-1], joint_move.q_end, atol=1e-12)
    np.testing.assert_allclose(np.asarray(res.qd)[[0, -1]], 0.0, atol=1e-12)
    assert res.q.shape == (2001, 7)


def test_path_tables_equal_direct_on_a_joint_move(joint_move):
    m = jnp.array([1.5, 2.0])
    tf = jnp.array([0.8, 1.5])
    direct = batch_summary(PANDA, joint_move, m, tf, samples=N)
    tables = make_path_evaluator(PANDA, joint_move, samples=N, grid=GRID)(m, tf)
    for name in ("energy", "work", "max_torque_ratio", "max_speed_ratio"):
        np.testing.assert_allclose(getattr(tables, name), getattr(direct, name), rtol=1e-9, err_msg=name)


def test_joint_line_rejects_a_wrong_length():
    with pytest.raises(RouteError, match="expected 6 joint angles") as info:
        joint_line_path(ROBOT, np.zeros(5), np.zeros(6))
    assert info.value.field == "q_start"


def test_numerical_path_diagnostics_are_finite_off_the_route():
    """A path that leaves the workspace is invalid (never NaN in q)."""
    route = make_route([0.4, 0.0, 0.5], [0.9, 0.0, 0.5])  # ends beyond reach
    start = start_of(closed_form_path(ROBOT, thesis_route(1)), thesis_route(1))
    path = NumericalIKPath(ROBOT, route, jnp.asarray(start))
    pts = sample3(path, along(route))
    assert not bool(pts.valid)


def test_rotation_log_inverts_the_exponential():
    from trajax.route import _skew, rotation_log

    rng = np.random.default_rng(3)
    for angle in (1e-7, 0.3, 2.0, np.pi - 1e-6, np.pi):
        axis = rng.normal(size=3)
        w = axis / np.linalg.norm(axis) * angle
        k = np.asarray(_skew(jnp.asarray(w / angle)))
        r = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        got = rotation_log(r)
        if angle < np.pi:
            np.testing.assert_allclose(got, w, atol=1e-9)
        else:  # at pi the axis sign is free
            assert abs(np.linalg.norm(got) - np.pi) < 1e-9 and abs(abs(got @ w) - np.pi**2) < 1e-8


def test_orientation_change_round_trips_and_both_iks_agree(turning_paths):
    """fk(q(s)) is the interpolated pose R0 exp(sigma w) at the interpolated point, and the numerical IK
    (implicit-function derivatives with a turning target) follows the closed form."""
    route, closed, numerical = turning_paths
    assert route.motion == "turn" and float(route.length) > 0.2
    s = along(route)
    a = sample2(closed, s)
    assert bool(a.valid)
    position, rotation, want_p, want_r = poses_along(route, a.q, s)
    np.testing.assert_allclose(rotation, want_r, atol=1e-12)
    np.testing.assert_allclose(position, want_p, atol=1e-12)
    np.testing.assert_allclose(want_r[-1], rpy_to_matrix((160.0, 20.0, 30.0)), atol=1e-12)
    b = sample2(numerical, s)
    np.testing.assert_allclose(b.q, a.q, atol=1e-10)
    np.testing.assert_allclose(b.dq, a.dq, atol=1e-8)
    np.testing.assert_allclose(b.ddq, a.ddq, atol=1e-6 * max(1.0, float(np.max(np.abs(a.ddq)))))


def test_pure_reorientation_is_a_route():
    """start = end with a turn: the path parameter is sigma in [0, 1] and the tool point stays put."""
    route = make_route((0.35, 0.1, 0.4), (0.35, 0.1, 0.4), (180.0, 0.0, 0.0), (150.0, 10.0, 40.0))
    assert route.motion == "turn" and float(route.length) == 1.0
    s = along(route)  # length 1: s = sigma
    pts = sample2(closed_form_path(ROBOT, route), s)
    assert bool(pts.valid)
    position, rotation, _, _ = poses_along(route, pts.q, s)
    np.testing.assert_allclose(position, np.broadcast_to([0.35, 0.1, 0.4], (129, 3)), atol=1e-12)
    np.testing.assert_allclose(rotation[-1], rpy_to_matrix((150.0, 10.0, 40.0)), atol=1e-12)
    # the tool turns at a constant rate: the angle of R(0)^T R(sigma) is sigma |w|
    r0 = np.asarray(rotation[0])
    angles = [np.linalg.norm(rotation_log(r0.T @ np.asarray(r))) for r in rotation]
    np.testing.assert_allclose(angles, np.asarray(s) * np.linalg.norm(route.turn), atol=1e-9)


def test_position_limits_are_checked_along_the_path(joint_move):
    """Inside Franka's limits the move passes; a move through joint 4's upper limit (-4 deg) is reported with
    the joint and the fraction of the path where it leaves (q4 runs -120 -> +10 deg and crosses -4 deg at
    116/130 of the way: the line's own geometry is the oracle)."""
    assert position_limit_violation(PANDA, joint_move) is None
    q0 = np.asarray(joint_move.q_start)
    q1 = q0.copy()
    q1[3] = np.radians(10.0)
    v = position_limit_violation(PANDA, joint_line_path(PANDA, q0, q1), samples=1301)
    assert v is not None and v.joint == 4
    np.testing.assert_allclose(v.fraction, 116.0 / 130.0, atol=1.0 / 1300)
    np.testing.assert_allclose(v.bound, np.radians(-3.9992), atol=1e-9)
