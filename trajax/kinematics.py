"""Forward and closed-form inverse kinematics (thesis section 2.1: eq. 2.7, 2.8, 2.10, Table 2.2).

Conventions (``trajax.robot``): the general chain ^{i-1}T_i = (joint_rot_i, joint_xyz_i) Rot(axis_i, q_i +
theta_offset_i), radians, metres; a modified-DH robot is the special case joint_rot_i = Rx(alpha_{i-1}),
axis z (eq. 2.7). Link frames are in the base frame {0}; tool poses are in the world frame, where {0} sits at
(``robot.base_rot``, ``robot.base_xyz``); the tool frame is (``tool_rot``, ``tool_xyz``) in frame {n}, and a
pose's rotation is the tool frame's (frame {6} itself for every robot without a tool rotation). All
functions act on ONE sample; batch them with ``jax.vmap``.

Closed-form IK, PUMA class (alpha = 0, -90, 0, -90, 90, -90 deg; a_0 = a_4 = a_5 = d_5 = 0): the thesis's
Table 2.2 is the special case a_3 = d_1 = d_2 = d_3 = d_6 = 0. Derivation (Craig 1986 ch. 4, extended with
the shoulder offset a_1): with the wrist centre p = (p_x, p_y, p_z) in {0} (minus d_1 on z),
  theta_1 = atan2(p_y, p_x) - atan2(d_2 + d_3, sigma sqrt(p_x^2 + p_y^2 - (d_2 + d_3)^2)),
and in the arm plane X = c1 p_x + s1 p_y - a_1, Z = p_z:
  a_3 c_3 - d_4 s_3 = K = (X^2 + Z^2 - a_2^2 - a_3^2 - d_4^2) / (2 a_2),
  theta_3 = atan2(a_3, d_4) - atan2(K, e sqrt(a_3^2 + d_4^2 - K^2)),
  theta_2 = atan2(-Z, X) - atan2(a_3 s_3 + d_4 c_3, a_2 + a_3 c_3 - d_4 s_3).
Wrist: with a = z_6 expressed in {3}, A = s4 s5 = z_3 . a, B = c4 s5 = -x_3 . a, c5 = y_3 . a (Table 2.2),
theta_4 = atan2(A, B) (+ pi on the other wrist branch), s5 = s4 A + c4 B, theta_5 = atan2(s5, c5),
s6 = -s4 (x_3 . n) - c4 (z_3 . n), c6 = -s4 (x_3 . o) - c4 (z_3 . o).

Branches: the user's (shoulder, elbow, wrist) = +-1 are geometric and apply at the route's start
(``trajax.route.Branch``); along the route the *algebraic* signs (sigma, e) found at the start are kept, and
theta_4 follows a reference so that the wrist passes theta_5 = 0 by letting theta_5 change sign instead of
flipping theta_4 and theta_6 by 180 deg (section 5.2).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from trajax.errors import NoClosedFormIK
from trajax.robot import Robot
from trajax.route import orientation, point

# Below this |s5| the wrist is treated as exactly singular: theta_4 is then undetermined by the pose and is
# taken from the reference (the thesis's rule theta_4(i) = theta_4(i-1)). It only guards atan2(0, 0) and its
# derivative; any |s5| above it is resolved from the pose.
WRIST_SINGULAR_EPS = 1e-12


class Pose(NamedTuple):
    """A tool pose: position [3] m (world frame) and rotation [3, 3] of frame {6}."""

    position: jnp.ndarray
    rotation: jnp.ndarray


def link_transform(alpha, a, d, theta):
    """^{i-1}T_i of eq. 2.7 (modified DH) as (R [3, 3], p [3]): the closed form of one DH row, kept for
    callers that work from the table; the chain itself uses ``joint_transform``."""
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    zero = jnp.zeros_like(ct)
    one = jnp.ones_like(ct)
    rot = jnp.stack([
        jnp.stack([ct, -st, zero]),
        jnp.stack([ca * st, ca * ct, -sa * one]),
        jnp.stack([sa * st, sa * ct, ca * one]),
    ])
    pos = jnp.stack([a * one, -sa * d * one, ca * d * one])
    return rot, pos


def skew(u):
    """[u]x [3, 3] for u [3]."""
    zero = jnp.zeros_like(u[0])
    return jnp.stack([jnp.stack([zero, -u[2], u[1]]), jnp.stack([u[2], zero, -u[0]]),
                      jnp.stack([-u[1], u[0], zero])])


def joint_transform(robot: Robot, i: int, theta):
    """^{i-1}T_i = (joint_rot_i, joint_xyz_i) Rot(axis_i, theta) as (R [3, 3], p [3]) for joint index i
    (0-based, static) and the joint angle theta = q_i + theta_offset_i (rad).

    The translation does not depend on theta (the rotation comes after it). With every axis +z (static
    ``robot.z_axes``) R = R0 Rz(theta) is formed column by column (R0's third column is unchanged); otherwise
    by Rodrigues' formula Rot(u, theta) = I + sin(theta) [u]x + (1 - cos(theta)) [u]x^2.
    """
    r0 = robot.joint_rot[i]
    c, s = jnp.cos(theta), jnp.sin(theta)
    if robot.z_axes:
        rot = jnp.stack([c * r0[:, 0] + s * r0[:, 1], c * r0[:, 1] - s * r0[:, 0], r0[:, 2]], axis=1)
    else:
        k = skew(robot.axis[i])
        rot = r0 @ (jnp.eye(3, dtype=k.dtype) + s * k + (1.0 - c) * (k @ k))
    return rot, robot.joint_xyz[i]


def link_frames(robot: Robot, q):
    """Frames {1}..{n} in the base frame {0} (eq. 2.8). q [n] -> (R [n, 3, 3], p [n, 3]) (base frame, m)."""
    theta = q + robot.theta_offset
    rot = jnp.eye(3, dtype=q.dtype)
    pos = jnp.zeros(3, dtype=q.dtype)
    rots, poss = [], []
    for i in range(robot.n_joints):
        r_i, p_i = joint_transform(robot, i, theta[i])
        pos = pos + rot @ p_i
        rot = rot @ r_i
        rots.append(rot)
        poss.append(pos)
    return jnp.stack(rots), jnp.stack(poss)


def fk(robot: Robot, q) -> Pose:
    """Tool pose in the world frame for joint angles q [n] (eq. 2.9/2.10 for the thesis robot):
    position = base_xyz + base_rot (p_n + R_n tool_xyz), rotation = base_rot R_n tool_rot."""
    return tool_pose(robot, *link_frames(robot, q))


def tool_pose(robot: Robot, rots, poss) -> Pose:
    """``fk`` from the frames {1}..{n} of ``link_frames`` (R [n, 3, 3], p [n, 3], base frame)."""
    position = robot.base_rot @ (poss[-1] + rots[-1] @ robot.tool_xyz) + robot.base_xyz
    return Pose(position, robot.base_rot @ rots[-1] @ robot.tool_rot)


def chain_points(robot: Robot, q):
    """World positions of the base, each frame origin and the tool point: [n + 2, 3] m (for drawing)."""
    rots, poss = link_frames(robot, q)
    tool = poss[-1] + rots[-1] @ robot.tool_xyz
    pts = jnp.concatenate([jnp.zeros((1, 3), q.dtype), poss, tool[None]], axis=0)
    return pts @ robot.base_rot.T + robot.base_xyz


def require_closed_form(robot: Robot) -> None:
    """Raise NoClosedFormIK unless the robot is in the PUMA class handled here."""
    if robot.ik_family != "puma":
        raise NoClosedFormIK(
            f"robot {robot.name!r}: no closed-form IK for this geometry (needs alpha = 0, -90, 0, -90, 90, -90 "
            "deg with a_0 = a_4 = a_5 = d_5 = 0 and a_2 != 0; a numerical IK is not available yet)")


class ArmSolution(NamedTuple):
    """Intermediate IK quantities at one pose (all scalars unless stated)."""

    theta1: jnp.ndarray
    theta2: jnp.ndarray
    theta3: jnp.ndarray
    wrist_a: jnp.ndarray  # A = s4 s5
    wrist_b: jnp.ndarray  # B = c4 s5
    c5: jnp.ndarray
    x3: tuple  # axis x_3 in {0}: 3 scalars
    z3: tuple  # axis z_3 in {0}: 3 scalars
    rad1: jnp.ndarray  # p_x^2 + p_y^2 - d_off^2 (>= 0 when reachable)
    rad3: jnp.ndarray  # a_3^2 + d_4^2 - K^2 (>= 0 when reachable)
    elbow_height: jnp.ndarray  # > 0 when the elbow is above the shoulder-wrist line


def _components(v) -> tuple:
    """The 3 entries of a vector v [3] as scalars."""
    return (v[0], v[1], v[2])


def _dot3(a, b):
    """a . b of two 3-tuples of scalars."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _safe_sqrt(x):
    """sqrt that is finite (value and derivative) at and below 0; callers flag x < 0 as unreachable."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def flange_pose(robot: Robot, position, rotation):
    """The world tool pose as the pose of frame {6} in the base frame {0}: (p [3] m, R [3, 3]) with
    R = base_rot^T rotation tool_rot^T, p = base_rot^T (position - base_xyz) - R tool_xyz (exact identities,
    so robots without base or tool rotations see today's arithmetic)."""
    rot6 = robot.base_rot.T @ rotation @ robot.tool_rot.T
    pos6 = robot.base_rot.T @ (position - robot.base_xyz) - rot6 @ robot.tool_xyz
    return pos6, rot6


def wrist_centre(robot: Robot, position, rotation):
    """Wrist centre (origin of {4}, {5}) in the base frame {0}, m, for a world tool pose."""
    pos6, rot6 = flange_pose(robot, position, rotation)
    return pos6 - robot.d[5] * rot6[:, 2]


def arm_solution(robot: Robot, position, rotation, sigma, e) -> ArmSolution:
    """theta_1..3 and the wrist quantities for algebraic signs sigma (theta_1 root) and e (theta_3 root)."""
    a1, a2, a3 = robot.a[1], robot.a[2], robot.a[3]
    d_off = robot.d[1] + robot.d[2]
    d4 = robot.d[3]
    off = robot.theta_offset
    p = wrist_centre(robot, position, rotation)
    px, py, pz = p[0], p[1], p[2] - robot.d[0]
    rad1 = px**2 + py**2 - d_off**2
    theta1 = jnp.arctan2(py, px) - jnp.arctan2(d_off, sigma * _safe_sqrt(rad1))
    c1, s1 = jnp.cos(theta1), jnp.sin(theta1)
    big_x = c1 * px + s1 * py - a1
    big_z = pz
    k = (big_x**2 + big_z**2 - a2**2 - a3**2 - d4**2) / (2.0 * a2)
    rad3 = a3**2 + d4**2 - k**2
    theta3 = jnp.arctan2(a3, d4) - jnp.arctan2(k, e * _safe_sqrt(rad3))
    c3, s3 = jnp.cos(theta3), jnp.sin(theta3)
    theta2 = jnp.arctan2(-big_z, big_x) - jnp.arctan2(a3 * s3 + d4 * c3, a2 + a3 * c3 - d4 * s3)
    c2, s2 = jnp.cos(theta2), jnp.sin(theta2)
    c23, s23 = jnp.cos(theta2 + theta3), jnp.sin(theta2 + theta3)
    # The frame-{3} axes as tuples of 3 scalars: stacked into arrays [3], a batch of them (vmap) becomes
    # arrays [..., 3] built by strided copies, a third of a batched joint path's run time.
    x3 = (c1 * c23, s1 * c23, -s23)
    y3 = (-c1 * s23, -s1 * s23, -c23)
    z3 = (-s1, c1, jnp.zeros_like(c1))
    approach = _components(flange_pose(robot, position, rotation)[1][:, 2])
    # Elbow above the shoulder-wrist line, measured in the arm plane; the sign of X makes "above" mean
    # higher in the world whether the arm reaches forwards or backwards.
    elbow_x, elbow_z = a2 * c2, -a2 * s2
    cross = elbow_z * big_x - big_z * elbow_x
    height = cross * jnp.where(big_x >= 0, 1.0, -1.0)
    return ArmSolution(theta1 - off[0], theta2 - off[1], theta3 - off[2], _dot3(z3, approach),
                       -_dot3(x3, approach), _dot3(y3, approach), x3, z3, rad1, rad3, height)


def wrist_angles(arm: ArmSolution, rotation, theta4_ref):
    """theta_4, theta_5, theta_6 (DH angles) from the arm solution and ``rotation`` (frame {6} in {0}, as
    ``flange_pose`` gives it), with theta_4 = atan2(A, B) + k pi chosen nearest ``theta4_ref``; at an exactly
    singular wrist (|s5| < WRIST_SINGULAR_EPS) theta_4 = theta4_ref."""
    a_, b_ = arm.wrist_a, arm.wrist_b
    phi, singular = wrist_line_angle(arm)
    k = jax.lax.stop_gradient(jnp.round((theta4_ref - phi) / jnp.pi))
    theta4 = jnp.where(singular, jax.lax.stop_gradient(theta4_ref), phi + k * jnp.pi)
    s4, c4 = jnp.sin(theta4), jnp.cos(theta4)
    s5 = s4 * a_ + c4 * b_
    theta5 = jnp.arctan2(s5, arm.c5)
    n, o = _components(rotation[:, 0]), _components(rotation[:, 1])
    s6 = -s4 * _dot3(arm.x3, n) - c4 * _dot3(arm.z3, n)
    c6 = -s4 * _dot3(arm.x3, o) - c4 * _dot3(arm.z3, o)
    theta6 = jnp.arctan2(s6, c6)
    return theta4, theta5, theta6


def wrist_line_angle(arm: ArmSolution):
    """phi = atan2(A, B) (theta_4 modulo pi) and whether the wrist is singular there."""
    singular = arm.wrist_a**2 + arm.wrist_b**2 < WRIST_SINGULAR_EPS**2
    phi = jnp.arctan2(jnp.where(singular, 0.0, arm.wrist_a), jnp.where(singular, 1.0, arm.wrist_b))
    return phi, singular


class AlgebraicBranch(NamedTuple):
    """The algebraic signs that realise a geometric Branch at a given pose, and the start theta_4 (DH)."""

    sigma: jnp.ndarray
    e: jnp.ndarray
    theta4: jnp.ndarray


def resolve_branch(robot: Robot, position, rotation, branch) -> AlgebraicBranch:
    """Map the geometric branch (shoulder, elbow, wrist) at this pose to algebraic IK signs.

    shoulder = +1 is sigma = +1 (theta_1 within 90 deg of atan2(y, x) of the wrist centre); elbow = +1 picks
    the theta_3 root whose elbow lies above the shoulder-wrist line; wrist = +1 picks theta_5 >= 0.
    """
    sigma = jnp.asarray(float(branch.shoulder))
    up = arm_solution(robot, position, rotation, sigma, 1.0).elbow_height > 0
    e = jnp.where(up == (branch.elbow > 0), 1.0, -1.0)
    arm = arm_solution(robot, position, rotation, sigma, e)
    phi, singular = wrist_line_angle(arm)
    theta4 = jnp.where(singular, 0.0, phi if branch.wrist > 0 else wrap_angle(phi + jnp.pi))
    return AlgebraicBranch(sigma, e, theta4)


def ik_algebraic(robot: Robot, position, rotation, sigma, e, theta4_ref):
    """Joint angles q [6] (rad) for algebraic signs and a theta_4 reference (DH angle)."""
    arm = arm_solution(robot, position, rotation, sigma, e)
    t4, t5, t6 = wrist_angles(arm, flange_pose(robot, position, rotation)[1], theta4_ref)
    off = robot.theta_offset
    return jnp.stack([arm.theta1, arm.theta2, arm.theta3, t4 - off[3], t5 - off[4], t6 - off[5]])


def wrap_angle(x):
    """Map angles to (-pi, pi]."""
    return jnp.pi - jnp.mod(jnp.pi - x, 2.0 * jnp.pi)


def ik(robot: Robot, pose: Pose, branch) -> jnp.ndarray:
    """Closed-form IK of one pose for a geometric branch (``trajax.route.Branch``): q [6] rad in (-pi, pi].

    Unreachable poses give finite garbage; use ``reach_excess`` to test reachability.
    """
    require_closed_form(robot)
    alg = resolve_branch(robot, pose.position, pose.rotation, branch)
    q = ik_algebraic(robot, pose.position, pose.rotation, alg.sigma, alg.e, alg.theta4)
    return wrap_angle(q)


def reach_excess(robot: Robot, position, rotation):
    """Distance (m) by which the wrist centre of this pose lies beyond the arm's reach; 0 when reachable.

    Two limits: the lateral offset d_2 + d_3 (the wrist centre must lie outside the cylinder of that radius
    about axis 1) and the annulus |a_2 - rho| <= D <= a_2 + rho, rho = sqrt(a_3^2 + d_4^2), of shoulder-to-
    wrist distances D in the arm plane.
    """
    d_off = jnp.abs(robot.d[1] + robot.d[2])
    p = wrist_centre(robot, position, rotation)
    r = jnp.sqrt(p[0] ** 2 + p[1] ** 2)
    lateral = jnp.maximum(d_off - r, 0.0)
    reach_plane = jnp.sqrt(jnp.maximum(r**2 - d_off**2, 0.0))
    rho = jnp.sqrt(robot.a[3] ** 2 + robot.d[3] ** 2)
    a2 = jnp.abs(robot.a[2])
    z = p[2] - robot.d[0]
    best = jnp.inf
    for sign in (1.0, -1.0):  # either shoulder root: report the nearer miss
        dist = jnp.sqrt((sign * reach_plane - robot.a[1]) ** 2 + z**2)
        excess = jnp.maximum(jnp.maximum(dist - (a2 + rho), jnp.abs(a2 - rho) - dist), 0.0)
        best = jnp.minimum(best, excess)
    return lateral + best


def route_excess(robot: Robot, route, s):
    """``reach_excess`` [N] m at the route's path parameters s [N] (``trajax.compiled.check_route_reachable``
    runs it as one compiled program for every route)."""
    return jax.vmap(lambda si: reach_excess(robot, point(route, si), orientation(route, si)))(s)
