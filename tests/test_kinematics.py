"""Forward kinematics against the thesis's closed form (eq. 2.10), IK round trips on every branch, the
continuous solution through the wrist singularity (section 5.2), and the IK's error cases."""
import copy
import itertools
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from trajax.compiled import check_route_reachable
from trajax.errors import NoClosedFormIK, UnreachableError
from trajax.evaluators.common import time_samples
from trajax.joint_path import closed_form_path
from trajax.kinematics import Pose, arm_solution, fk, ik, link_frames, resolve_branch, wrist_centre
from trajax.parsers import BUILTIN_DIR, builtin_robot, robot_from_dict
from trajax.route import Branch, make_route, thesis_route

ROBOT = builtin_robot()
BRANCHES = [Branch(*b) for b in itertools.product((1, -1), repeat=3)]
_POSE_TOL = 1e-10  # float64 round trip through atan2/sqrt chains


def eq_2_10(q, a1=0.138, a2=0.21, d4=0.215, as_printed=False):
    """The thesis's closed-form FK (eq. 2.10), in the base frame.

    eq. 2.10 prints o_x with -s1(-s4 c5 s6 - c4 c6); o_y's bracket (s4 c5 s6 - c4 c6) and the orthonormality of
    the rotation show the sign of s4 c5 s6 is a typo. ``as_printed`` keeps the typo (to show it is one).
    """
    c = np.cos(q); s = np.sin(q)
    c1, c2, c4, c5, c6 = c[0], c[1], c[3], c[4], c[5]
    s1, s2, s4, s5, s6 = s[0], s[1], s[3], s[4], s[5]
    c23, s23 = np.cos(q[1] + q[2]), np.sin(q[1] + q[2])
    n = [c1 * c23 * (c4 * c5 * c6 - s4 * s6) - c1 * s23 * s5 * c6 - s1 * (-s4 * c5 * c6 - c4 * s6),
         s1 * c23 * (c4 * c5 * c6 - s4 * s6) - s1 * s23 * s5 * c6 + c1 * (-s4 * c5 * c6 - c4 * s6),
         -s23 * (c4 * c5 * c6 - s4 * s6) - c23 * s5 * c6]
    ox_bracket = (-s4 * c5 * s6 - c4 * c6) if as_printed else (s4 * c5 * s6 - c4 * c6)
    o = [c1 * c23 * (-c4 * c5 * s6 - s4 * c6) + c1 * s23 * s5 * s6 - s1 * ox_bracket,
         s1 * c23 * (-c4 * c5 * s6 - s4 * c6) + s1 * s23 * s5 * s6 + c1 * (s4 * c5 * s6 - c4 * c6),
         -s23 * (-c4 * c5 * s6 - s4 * c6) + c23 * s5 * s6]
    a = [-c1 * c23 * c4 * s5 - c1 * s23 * c5 - s1 * s4 * s5,
         -s1 * c23 * c4 * s5 - s1 * s23 * c5 + c1 * s4 * s5,
         s23 * c4 * s5 - c23 * c5]
    p = [-c1 * s23 * d4 + c1 * (c2 * a2 + a1), -s1 * s23 * d4 + s1 * (c2 * a2 + a1), -c23 * d4 - s2 * a2]
    return np.array([n, o, a]).T, np.array(p)


fk_jit = jax.jit(lambda q: fk(ROBOT, q))


def test_fk_matches_eq_2_10():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        rot, pos = eq_2_10(q)
        pose = fk_jit(jnp.asarray(q))
        np.testing.assert_allclose(pose.rotation, rot, atol=1e-14)
        np.testing.assert_allclose(pose.position - ROBOT.base_xyz, pos, atol=1e-14)


def test_eq_2_10_as_printed_is_not_a_rotation():
    q = np.array([0.3, -0.7, 0.4, 0.9, 0.5, -0.6])
    rot, _ = eq_2_10(q, as_printed=True)
    assert np.max(np.abs(rot.T @ rot - np.eye(3))) > 1e-3
    rot, _ = eq_2_10(q)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-14)


PUMA560 = {  # Craig 1986, section 3.7: a2 = 0.4318, a3 = 0.0203, d3 = 0.1500, d4 = 0.4318 m
    "alpha_deg": [0, -90, 0, -90, 90, -90], "a": [0, 0, 0.4318, 0.0203, 0, 0],
    "d": [0, 0, 0.15, 0.4318, 0, 0],
}


def puma560(tool=(0.01, -0.02, 0.1), d1=0.05, offsets=(0, 5, -10, 0, 20, 30)):
    data = copy.deepcopy(tomllib.loads((BUILTIN_DIR / "thesis.toml").read_text()))
    data["name"] = "puma560"
    data["tool_xyz"] = list(tool)
    for i, joint in enumerate(data["joints"]):
        joint["alpha_deg"] = PUMA560["alpha_deg"][i]
        joint["a"] = PUMA560["a"][i]
        joint["d"] = PUMA560["d"][i] + (d1 if i == 0 else 0.0)
        joint["theta_offset_deg"] = offsets[i]
    return robot_from_dict(data, "puma560")


PUMA = puma560()


@jax.jit
def _all_branches(robot, q0):
    """fk(q0), then for each of the 8 branches: its IK solution, fk of it, and the quantities that define the
    branch (reachability of the arm, elbow height), in one compiled call per robot structure."""
    pose = fk(robot, q0)
    rows = []
    for branch in BRANCHES:
        alg = resolve_branch(robot, pose.position, pose.rotation, branch)
        arm = arm_solution(robot, pose.position, pose.rotation, alg.sigma, alg.e)
        q = ik(robot, pose, branch)
        back = fk(robot, q)
        rows.append((q, back.position, back.rotation, arm.rad1, arm.rad3, arm.elbow_height))
    stacked = [jnp.stack(col) for col in zip(*rows)]
    return pose, wrist_centre(robot, pose.position, pose.rotation), stacked


# Joint angles away from the singularities where a branch is not defined (theta5 = 0: the wrist branches
# coincide; the wrist centre on the z0 axis: theta1 is free; the arm stretched: the elbow branches coincide).
_Q = st.lists(st.floats(-2.5, 2.5, allow_nan=False), min_size=6, max_size=6)
_SINGULAR_MARGIN = 1e-3


def _check_round_trip(robot, q0):
    q0 = np.asarray(q0)
    pose, wc, (qs, pos, rot, rad1, rad3, elbow) = _all_branches(robot, jnp.asarray(q0))
    theta0 = q0 + np.asarray(robot.theta_offset)
    assume(abs(np.sin(theta0[4])) > _SINGULAR_MARGIN)
    assume(np.hypot(float(wc[0]), float(wc[1])) > _SINGULAR_MARGIN)
    found_original, checked = False, 0
    for k, branch in enumerate(BRANCHES):
        if not (rad1[k] > 0 and rad3[k] > 0):
            continue  # this branch cannot reach the pose (e.g. the other shoulder with an offset arm)
        assume(abs(float(elbow[k])) > _SINGULAR_MARGIN)
        q = np.asarray(qs[k])
        np.testing.assert_allclose(pos[k], pose.position, atol=_POSE_TOL)
        np.testing.assert_allclose(rot[k], pose.rotation, atol=_POSE_TOL)
        checked += 1
        # branch semantics (route.Branch): shoulder, wrist from the solution's angles; elbow from the arm
        theta1 = float(q[0] + robot.theta_offset[0])
        front = np.cos(theta1 - np.arctan2(wc[1], wc[0])) > 0
        assert front == (branch.shoulder > 0)
        theta5 = float(q[4] + robot.theta_offset[4])
        assert (np.sin(theta5) >= -1e-12) == (branch.wrist > 0)
        assert (float(elbow[k]) > 0) == (branch.elbow > 0)
        if np.allclose(np.angle(np.exp(1j * (q - q0))), 0, atol=1e-8):
            found_original = True
    assert checked >= 2  # the original configuration's branch and its wrist flip at least
    assert found_original, "the configuration that made the pose is one of the 8 IK solutions"


_ROUND_TRIP = settings(max_examples=30, derandomize=True, deadline=None)  # fixed examples; one compile


@_ROUND_TRIP
@given(q0=_Q)
def test_ik_round_trip_every_branch_thesis(q0):
    _check_round_trip(ROBOT, q0)


@_ROUND_TRIP
@given(q0=_Q)
def test_ik_round_trip_every_branch_puma560_with_tool_and_offsets(q0):
    _check_round_trip(PUMA, q0)


def _elbow_is_up(robot, q):
    rots, poss = link_frames(robot, q)
    shoulder, elbow, wrist = poss[1], poss[2], poss[3]
    horizontal = lambda v: np.hypot(v[0], v[1])
    # height of the elbow above the shoulder-wrist line, measured in the arm's vertical plane
    t = (horizontal(elbow - 0 * shoulder) - horizontal(shoulder)) / (horizontal(wrist) - horizontal(shoulder))
    return elbow[2] > shoulder[2] + t * (wrist[2] - shoulder[2])


def test_elbow_up_is_geometric_for_thesis_robot():
    route = thesis_route(1)
    for elbow in (1, -1):
        q = ik(ROBOT, Pose(route.start, route.rotation), Branch(1, elbow, 1))
        assert _elbow_is_up(ROBOT, q) == (elbow > 0)


def test_reference_start_configurations(reference):
    """tests/data/values.md: start configurations of the three routes, branch (+1, +1, +1)."""
    for n, q_ref in reference["start_q"].items():
        route = thesis_route(n)
        q = ik(ROBOT, Pose(route.start, route.rotation), Branch())
        np.testing.assert_allclose(q, q_ref, atol=5e-5)  # reference rounded to 4 decimals


@jax.jit
def path_jit(robot, route, index_m, tf):
    """The joint path at the 1001 samples of an octic trajectory."""
    path = closed_form_path(robot, route)
    _, s, _, _ = time_samples(path.length, index_m, tf, 1001, "octic")
    return path.sample(s)


def test_route_2_passes_the_wrist_singularity_continuously(reference):
    """values.md: theta5 changes sign twice (near the s/L given there), theta4 stays 0, theta6's ends."""
    route = thesis_route(2)
    path = path_jit(ROBOT, route, 1.8, 1.0)
    q = np.asarray(path.q)
    s = np.asarray(path.s) / float(route.length)
    np.testing.assert_allclose(q[:, 3], 0.0, atol=1e-12)  # theta4 kept at 0
    crossings = np.nonzero(np.diff(np.sign(q[:, 4])) != 0)[0]
    assert len(crossings) == 2
    np.testing.assert_allclose(s[crossings], reference["route2_crossings"], atol=2e-3)  # 3 decimals; 1 ms steps
    theta6_start, theta6_end = reference["route2_theta6"]
    assert q[0, 5] == pytest.approx(theta6_start, abs=1e-3) and q[-1, 5] == pytest.approx(theta6_end, abs=1e-3)
    for arr in (path.q, path.dq, path.ddq):
        assert np.all(np.isfinite(arr))
    # smooth: no jumps in q or in q' between neighbouring samples
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.02
    assert np.max(np.abs(np.diff(np.asarray(path.dq), axis=0))) < 0.5


def test_sample_exactly_on_the_singularity_gives_the_continuous_limit():
    """Put a sample exactly at theta5 = 0 (found by bisection on s) and compare its rates with neighbours."""
    route = thesis_route(2)
    alg = resolve_branch(ROBOT, route.start, route.rotation, Branch())
    from trajax.kinematics import ik_algebraic
    from trajax.route import point

    def q_at(s):
        return ik_algebraic(ROBOT, point(route, s), route.rotation, alg.sigma, alg.e, 0.0)

    def derivs(s):
        first = lambda x: jax.jvp(q_at, (x,), (1.0,))
        (q, dq), (_, ddq) = jax.jvp(first, (s,), (1.0,))
        return q, dq, ddq

    length = float(route.length)
    lo, hi = 0.01 * length, 0.1 * length
    s5 = lambda s: float(jnp.sin(q_at(jnp.asarray(s))[4]))
    sign_lo = np.sign(s5(lo))
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.sign(s5(mid)) == sign_lo:
            lo = mid
        else:
            hi = mid
    s_star = 0.5 * (lo + hi)
    dj = jax.jit(derivs)
    at = dj(jnp.asarray(s_star))
    for arr in at:
        assert np.all(np.isfinite(arr))
    for h in (1e-7, -1e-7):
        near = dj(jnp.asarray(s_star + h))
        np.testing.assert_allclose(at[1], near[1], atol=1e-5)
        np.testing.assert_allclose(at[2], near[2], atol=1e-3)


def test_unreachable_route_names_first_point_and_distance():
    route = make_route([0.4, 0.0, 0.5], [0.9, 0.0, 0.5])
    with pytest.raises(UnreachableError, match=r"out of reach by 0\.\d+ m") as info:
        check_route_reachable(ROBOT, route)
    msg = str(info.value)
    assert "first unreachable point" in msg
    # the reach of the thesis arm from the shoulder: a2 + d4 = 0.425 m; wrist centre = tool (tool_xyz = 0)
    x = float(msg.split("(")[1].split(",")[0])
    assert 0.4 < x < 0.9
    d_beyond = float(msg.split("by ")[1].split(" m")[0])
    shoulder_to_point = np.hypot(x - 0.138, 0.5 - 0.33)
    assert d_beyond == pytest.approx(shoulder_to_point - 0.425, abs=2e-3)


def test_reachable_routes_pass():
    for n in (1, 2, 3):
        check_route_reachable(ROBOT, thesis_route(n))


def test_no_closed_form_for_other_geometry():
    data = copy.deepcopy(tomllib.loads((BUILTIN_DIR / "thesis.toml").read_text()))
    data["joints"][3]["alpha_deg"] = 90.0
    robot = robot_from_dict(data, "other")
    with pytest.raises(NoClosedFormIK, match="no closed-form IK for this geometry"):
        ik(robot, Pose(jnp.zeros(3), jnp.eye(3)), Branch())
    with pytest.raises(NoClosedFormIK):
        check_route_reachable(robot, thesis_route(1))
